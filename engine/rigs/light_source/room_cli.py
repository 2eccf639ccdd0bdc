"""The ``render-room`` verb: a model folder's light field in a closed room (Mitsuba), as EXR."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ...atomic import write_json
from ...errors import BadInput
from ..contract import RigVerb


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="light-source model folder (with model.json)")
    p.add_argument("--out", required=True, help="EXR image of the room to write")
    p.add_argument("--integrator", choices=("path", "ptracer"), default="path")
    p.add_argument("--spp", type=int, default=64)
    p.add_argument("--width", type=int, default=160, help="image width (height = 3/4 of it)")
    p.add_argument(
        "--max-depth",
        type=int,
        default=None,
        help="2: direct light only (default 8; 24 with --validate)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", default=None, help="Mitsuba variant (a JIT one)")
    p.add_argument("--progress", choices=("auto", "bar", "json", "none"), default="none")
    p.add_argument(
        "--validate",
        metavar="CAPTURE_DIR",
        default=None,
        help="compare with the room lit by the capture's simulated luminaire (calibration "
        "simulated_truth): --out is then the JSON report, EXRs of the means beside it",
    )
    p.add_argument("--truth-spp", type=int, default=None, help="truth spp (default: --spp)")
    p.add_argument(
        "--integrators", default="path,ptracer", help="light-field integrators to validate"
    )
    p.add_argument(
        "--shade",
        choices=("both", "on", "off"),
        default="both",
        help="with --validate: the open room (off), the room with the black shade to M (on)",
    )
    p.add_argument(
        "--room-mm",
        type=float,
        nargs=3,
        metavar=("WIDTH", "DEPTH", "HEIGHT"),
        default=None,
        help="room size (default 3000 3000 2500; the box scales with the width)",
    )


def render_room_file(
    model, out, integrator="path", spp=64, width=160, max_depth=8, seed=0, variant=None
) -> dict:
    """Render the room lit by ``model`` and write ``out`` (EXR) and ``out``.json (settings)."""
    from .mitsuba_emitter import render_room
    from .model_io import write_exr

    if spp < 1 or width < 4:
        raise BadInput(f"--spp = {spp}, --width = {width}: expected spp >= 1 and width >= 4")
    res = (int(width), max(3, int(width) * 3 // 4))
    img = render_room(
        str(Path(model).resolve()),
        integrator=integrator,
        max_depth=max_depth,
        resolution=res,
        spp=spp,
        seed=seed,
        variant=variant,
    )
    out = Path(out)
    write_exr(out, img.astype("float32"))
    info = {
        "model": str(model),
        "image": str(out),
        "integrator": integrator,
        "spp": spp,
        "resolution": list(res),
        "max_depth": max_depth,
        "seed": seed,
        "mean_radiance": img.mean(axis=(0, 1)).tolist(),
    }
    write_json(out.with_suffix(".json"), info)
    return info


def _room(room_mm) -> "object":
    from .mitsuba_emitter import Room

    if room_mm is None:
        return Room()
    w, d, h = (float(x) for x in room_mm)
    if not (w > 0 and d > 0 and h > 0):
        raise BadInput(f"--room-mm = {w:g} {d:g} {h:g}: expected three sizes > 0 (mm)")
    return Room(w, d, h, w / 6, (0.15 * w, 0.1 * d))


def _capture_luminaire(capture_dir, model_dir) -> tuple[dict, tuple[float, float, float]]:
    """The capture's simulated luminaire (scaled to its power) and where it sat, checked
    against the model's frame."""
    from ...capture import Capture
    from .model_io import read_light_model
    from .stages import load_rig_luminaire, luminaire_position
    from .validation import _simulated_truth

    capture = Capture.open(capture_dir)
    marker = _simulated_truth(capture)
    rig = {**capture.rig, "luminaire": marker["luminaire"]}
    lum = load_rig_luminaire(rig, capture.rig_root)
    pos = tuple(float(x) for x in luminaire_position(rig))
    index, _ = read_light_model(model_dir)
    frame = (index.get("results") or {}).get("frame") or {}
    mpos = frame.get("luminaire_position_mm")
    if mpos is not None and (
        len(mpos) != 3 or any(abs(a - float(b)) > 1e-6 for a, b in zip(pos, mpos, strict=True))
    ):
        raise BadInput(
            f"{Path(model_dir) / 'model.json'}: results.frame.luminaire_position_mm = "
            f"{list(mpos)}, but {Path(capture_dir) / 'capture.json'} puts the luminaire at "
            f"{list(pos)}: expected the model fitted from this capture"
        )
    return lum, pos


def validate_room_file(
    model,
    capture,
    out,
    spp=64,
    truth_spp=None,
    width=160,
    max_depth=24,
    integrators="path,ptracer",
    room_mm=None,
    variant=None,
    shade="both",
) -> dict:
    """:func:`mitsuba_emitter.validate_room` of ``model`` against the luminaire of
    ``capture``; writes ``out`` (JSON: figures, settings) and the means as EXRs beside it."""
    from .mitsuba_emitter import validate_room
    from .model_io import write_exr

    integ = tuple(x.strip() for x in str(integrators).split(",") if x.strip())
    bad = [x for x in integ if x not in ("path", "ptracer")] or ([] if integ else [""])
    if bad:
        raise BadInput(f"--integrators = {integrators!r}: allowed a list of path, ptracer")
    if spp < 1 or width < 4 or (truth_spp is not None and truth_spp < 1) or max_depth < 2:
        raise BadInput(
            f"--spp = {spp}, --truth-spp = {truth_spp}, --width = {width}, --max-depth = "
            f"{max_depth}: expected spp >= 1, width >= 4, max depth >= 2"
        )
    lum, pos = _capture_luminaire(capture, model)
    room = _room(room_mm)
    res = (int(width), max(3, int(width) * 3 // 4))
    r = validate_room(
        str(Path(model).resolve()),
        lum,
        pos,
        room=room,
        resolution=res,
        spp=spp,
        truth_spp=truth_spp,
        max_depth=max_depth,
        integrators=integ,
        variant=variant,
        shades={"both": (False, True), "on": (True,), "off": (False,)}[shade],
    )
    out = Path(out)
    images = {}
    for name, parts in r.items():
        if name.startswith(("truth", "lightfield_")):
            for part in ("direct", "all"):
                path = out.with_name(f"{out.stem}_{name}_{part}.exr")
                write_exr(path, parts[part].astype("float32"))
                images[f"{name}_{part}"] = path.name
    info = {
        "model": str(model),
        "capture": str(capture),
        "luminaire": lum.get("name"),
        "figures": r["figures"],
        "opening": r["opening"],
        "settings": r["settings"],
        "images": images,
    }
    write_json(out, info)
    return info


def run(args: argparse.Namespace, progress) -> int:
    if args.validate:
        info = validate_room_file(
            args.model,
            args.validate,
            args.out,
            args.spp,
            args.truth_spp,
            args.width,
            24 if args.max_depth is None else args.max_depth,
            args.integrators,
            args.room_mm,
            args.variant,
            args.shade,
        )
        progress.done({"report": str(args.out), "figures": info["figures"]})
        if progress.mode != "json":
            print(json.dumps(info["figures"], indent=2))
        return 0
    info = render_room_file(
        args.model,
        args.out,
        args.integrator,
        args.spp,
        args.width,
        8 if args.max_depth is None else args.max_depth,
        args.seed,
        args.variant,
    )
    progress.done(info)
    if progress.mode != "json":
        print(json.dumps(info, indent=2))
    return 0


ROOM_VERB = RigVerb(
    name="render-room",
    help="render a light-source model's light field in a closed room (Mitsuba, EXR)",
    description="The fitted light field as Mitsuba's 'lightfield' emitter (photons for "
    "ptracer, the eq. 6.13 spot sum for path) in a closed diffuse room with a box, the "
    "luminaire recessed in the ceiling: docs/light-source.md, 'The measured light in Mitsuba'.",
    add_arguments=add_arguments,
    run=run,
    api=render_room_file,
)
