"""Presets of the light-source rig: the acquisition setups of thesis table 6.2 and the built-in
luminaires (see :mod:`engine.presets`)."""

from __future__ import annotations

from ...presets import Preset, apply, table

_B = {"type": "B", "distance_mm": 750.0, "width_mm": 1200.0, "height_mm": 1200.0}


def _luminaire(name: str, label: str, group: str = "luminaire") -> Preset:
    return Preset(
        name,
        label,
        f"Use the built-in {label.lower()} luminaire",
        group,
        {"luminaire": {"source": "preset", "preset": name}},
    )


PRESETS: dict[str, Preset] = table(
    # Table 6.2: acquisition geometry of setups A and B.
    Preset(
        "A",
        "A",
        "Setup A: filter instead of the lens, 55 mm to the sensor (18 x 27 mm), 10 mm bellq filter",
        "setup",
        {
            "setup": {"type": "A", "distance_mm": 55.0, "width_mm": 18.0, "height_mm": 27.0},
            "filter": {"basis": "bellq", "width_mm": 10.0},
        },
    ),
    Preset(
        "B_bellq20",
        "B 20 mm",
        "Setup B: 750 mm to a 1.2 x 1.2 m screen, 20 mm bellq filter",
        "setup",
        {"setup": _B, "filter": {"basis": "bellq", "width_mm": 20.0}},
    ),
    Preset(
        "B_bellq30",
        "B 30 mm",
        "Setup B: 750 mm to a 1.2 x 1.2 m screen, 30 mm bellq filter",
        "setup",
        {"setup": _B, "filter": {"basis": "bellq", "width_mm": 30.0}},
    ),
    Preset(
        "B_bspline49",
        "B B-spline",
        "Setup B: 750 mm to a 1.2 x 1.2 m screen, 49 mm quadratic B-spline filter",
        "setup",
        {"setup": _B, "filter": {"basis": "bspline", "width_mm": 49.0}},
    ),
    # The luminaires of figs. 6.16-6.19, and the two known-answer ones.
    _luminaire("flashlight", "Flashlight"),
    _luminaire("bike_light", "Bike Light"),
    _luminaire("led_flashlight", "LED Flashlight"),
    _luminaire("headlight", "Car Headlight"),
    _luminaire("lambertian_disk", "Lambertian Disk", "known_answer_luminaire"),
    _luminaire("pinhole_point", "Pinhole Point", "known_answer_luminaire"),
)


def apply_preset(rig: dict, name: str) -> dict:
    """A copy of a light-source rig with preset ``name`` applied."""
    return apply(PRESETS, rig, name)
