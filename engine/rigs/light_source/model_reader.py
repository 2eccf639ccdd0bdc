"""What a light-field light is built from: a light-source model folder read without numerics.

:func:`read_light_index` checks ``model.json`` of a model folder (written by
``model_io.write_light_model``) for the parts an importer needs — the spots, each with its
position, cone, tangent extent, gobo file and power, and the far-field IES file — and returns
them with absolute file paths. It reads no arrays, so a user interface can call it before it
builds anything (the Blender extension turns the result into lights).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ...errors import BadInput

SPOT_KEYS = ("position_mm", "cone_half_angle_deg", "tan_extent", "gobo", "power_w")


@dataclass(frozen=True)
class LightModelIndex:
    """The importable parts of a light-source model folder."""

    model_dir: Path
    name: str
    spots: list[dict]  # as in model.json, each with "gobo_path" (absolute) added
    ies_path: Path | None  # the far-field IES file, when the folder has one
    index: dict  # all of model.json


def read_light_index(model_dir: str | Path) -> LightModelIndex:
    """Read and check ``model.json`` of a light-source model folder (raises BadInput)."""
    model_dir = Path(model_dir)
    path = model_dir / "model.json"
    try:
        index = json.loads(path.read_text())
    except OSError as exc:
        raise BadInput(f"{path}: cannot read ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise BadInput(f"{path}: not JSON ({exc})") from None
    if not isinstance(index, dict) or index.get("kind") != "light_source":
        kind = index.get("kind") if isinstance(index, dict) else None
        raise BadInput(f"{path}: kind = {kind!r}: expected 'light_source'")
    res = index.get("results") or {}
    spots = res.get("spots")
    if not isinstance(spots, list) or not spots:
        raise BadInput(f"{path}: results.spots: missing or empty")
    problems = []
    out = []
    for i, s in enumerate(spots):
        missing = [k for k in SPOT_KEYS if not isinstance(s, dict) or k not in s]
        if missing:
            problems += [f"{path}: results.spots[{i}].{k}: missing" for k in missing]
            continue
        gobo = model_dir / s["gobo"]
        if not gobo.is_file():
            problems.append(f"{path}: results.spots[{i}].gobo: {s['gobo']} does not exist")
            continue
        out.append(dict(s, gobo_path=str(gobo.resolve())))
    if problems:
        raise BadInput(problems)
    ies_rel = (res.get("files") or {}).get("ies")
    ies = (model_dir / ies_rel).resolve() if ies_rel else None
    return LightModelIndex(
        model_dir=model_dir.resolve(),
        name=str(index.get("name") or model_dir.resolve().name),
        spots=out,
        ies_path=ies if ies is not None and ies.is_file() else None,
        index=index,
    )
