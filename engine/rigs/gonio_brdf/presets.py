"""Presets of the gonio-BRDF rig: the thesis' objects with their materials (ch. 5: the painted
bird, the glossy two-colour carafe, the corroded bust), cameras and lights (see
:mod:`engine.presets`)."""

from __future__ import annotations

from ...presets import Preset, table
from .schema import BIRD_MATERIALS, BUST_MATERIALS, CARAFE_MATERIALS

OBJECT_MATERIALS = {"bird": BIRD_MATERIALS, "carafe": CARAFE_MATERIALS, "bust": BUST_MATERIALS}

PRESETS: dict[str, Preset] = table(
    *(
        Preset(
            f"object_{name}",
            name.capitalize(),
            f"The thesis' {name} with its materials ({len(mats)} regions)",
            "object",
            {"object": {"preset": name, "materials": [dict(m) for m in mats]}},
        )
        for name, mats in OBJECT_MATERIALS.items()
    ),
    Preset(
        "object_chart_only",
        "Chart only",
        "The colour path alone: the chart capture, no object",
        "object",
        {"object": {"preset": "chart_only", "materials": []}},
    ),
    Preset(
        "camera_nikon5100",
        "Nikon 5100 (NPL)",
        "Spectral sensitivities measured by NPL (colour-science)",
        "camera",
        {"camera": {"sensitivities": "Nikon 5100 (NPL)"}},
    ),
    Preset(
        "camera_sigma_sdmerill",
        "Sigma SD Merrill (NPL)",
        "Spectral sensitivities measured by NPL (colour-science)",
        "camera",
        {"camera": {"sensitivities": "Sigma SDMerill (NPL)"}},
    ),
    Preset(
        "light_hmi",
        "HMI (5600 K daylight)",
        "The thesis' lamp: a K5600 Joker-Bug 800 W HMI, as a daylight SPD at 5600 K",
        "light",
        {"light": {"spd": "hmi"}},
    ),
    Preset(
        "light_a",
        "Tungsten (illuminant A)",
        "CIE illuminant A",
        "light",
        {"light": {"spd": "A"}},
    ),
)
