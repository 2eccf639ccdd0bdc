"""Presets of the slanted-edge rig: the scanners of thesis table 4.1 (values in
:data:`schema.SCANNER_PRESETS`) and the edge angles of the thesis (see :mod:`engine.presets`)."""

from __future__ import annotations

from ...presets import Preset, apply, table
from .schema import EDGE_ANGLE_PRESETS, SCANNER_PRESETS

SCANNER_LABELS = {"vi910": "VI-910-like", "vi700": "VI-700-like"}


def edge_angle_preset_name(angle_deg: float) -> str:
    return f"edge_{angle_deg:g}"


PRESETS: dict[str, Preset] = table(
    *(
        Preset(
            name,
            SCANNER_LABELS.get(name, name),
            "Scanner values: " + ", ".join(f"{k} = {v}" for k, v in values.items()),
            "scanner",
            {"scanner": dict(values)},
        )
        for name, values in SCANNER_PRESETS.items()
    ),
    *(
        Preset(
            edge_angle_preset_name(angle),
            f"{angle:g}°",
            f"Edge angle {angle:g}° (thesis ch. 4)",
            "edge_angle",
            {"target": {"edge_angle_deg": float(angle)}},
        )
        for angle in EDGE_ANGLE_PRESETS
    ),
)


def apply_preset(rig: dict, name: str) -> dict:
    """A copy of a slanted-edge rig with preset ``name`` applied."""
    return apply(PRESETS, rig, name)
