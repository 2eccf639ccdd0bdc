"""Presets of the translucency rig: the thesis' objects with their media (§7.9: an alabaster
horse with veins and a crack, a hollow rubber duck with a painted beak, a concave starfruit),
the homogeneous known answers, and the media of Jensen et al. 2001 (see :mod:`engine.presets`).

Object presets set the whole material (``[medium]``, ``[veins]``, ``[crack]``), so choosing one
never leaves another object's veins behind; sizes are in mm and the crack's plane is placed in
the object's frame at that size.
"""

from __future__ import annotations

from ...presets import Preset, table
from .dipole import JENSEN_MEDIA

_SOLID = {"shell_mm": 0.0, "voxel_mm": 0.0}
_NO_VEINS = {"medium": "none"}
_NO_CRACK = {"enabled": False}

# The alabaster horse (§7.9, fig. 7.13): marble-like, mixed with a darker, more absorbing
# variety by smooth noise (the thesis' "regions with varied translucency", cf. fig. 7.4's
# veined marble), and a crack running top to bottom through the neck.
HORSE = {
    "object": {"preset": "horse", "size_mm": 60.0},
    "medium": {"preset": "marble", **_SOLID, "voxel_mm": 1.0},
    "veins": {
        "medium": "custom",
        "sigma_s_prime_per_mm": [2.19, 2.62, 3.0],
        "sigma_a_per_mm": [0.04, 0.07, 0.11],
        "coverage": 0.3,
        "feature_mm": 12.0,
        "pattern_seed": 1,
        "sharpness": 0.25,
    },
    "crack": {
        "enabled": True,
        "point_mm": [14.0, 0.0, 14.0],
        "normal": [1.0, 0.0, 0.2],
        "thickness_mm": 1.0,
        "radius_mm": 11.0,
        "sigma_s_prime_per_mm": [0.05, 0.05, 0.05],
        "sigma_a_per_mm": [0.002, 0.002, 0.002],
    },
}
# The rubber duck (§7.9, figs. 7.15-7.16): a strongly scattering yellow rubber, hollow (the
# light travels in the shell), the beak painted with opaque paint.
DUCK = {
    "object": {"preset": "duck", "size_mm": 60.0, "painted_beak": True},
    "medium": {
        "preset": "custom",
        "sigma_s_prime_per_mm": [3.0, 3.0, 2.5],
        "sigma_a_per_mm": [0.01, 0.02, 0.25],
        "eta": 1.5,
        "shell_mm": 3.0,
        "voxel_mm": 1.0,
    },
    "veins": _NO_VEINS,
    "crack": _NO_CRACK,
}
# The starfruit (carambola, §7.9, fig. 7.17): a translucent fruit with five deep ridges (the
# concave case); Jensen's apple as its flesh.
STARFRUIT = {
    "object": {"preset": "starfruit", "size_mm": 60.0},
    "medium": {"preset": "apple", **_SOLID},
    "veins": _NO_VEINS,
    "crack": _NO_CRACK,
}
SPHERE = {
    "object": {"preset": "sphere", "size_mm": 40.0},
    "medium": {"preset": "skin1", **_SOLID},
    "veins": _NO_VEINS,
    "crack": _NO_CRACK,
}
SLAB = {
    # a flat grid is not decimated (its faces would degenerate): 6146 vertices as built
    "object": {"preset": "slab", "size_mm": 60.0, "subdivisions": 6, "target_vertices": 6200},
    "medium": {"preset": "skim_milk", **_SOLID},
    "veins": _NO_VEINS,
    "crack": _NO_CRACK,
}

PRESETS: dict[str, Preset] = table(
    Preset(
        "object_horse",
        "Alabaster horse",
        "Marble-like horse with darker veins and a crack through the neck (§7.9)",
        "object",
        HORSE,
    ),
    Preset(
        "object_duck",
        "Rubber duck",
        "Hollow duck of scattering rubber (3 mm shell), beak painted opaque (§7.9)",
        "object",
        DUCK,
    ),
    Preset(
        "object_starfruit",
        "Starfruit",
        "A concave fruit with five ridges, Jensen's apple as its flesh (§7.9)",
        "object",
        STARFRUIT,
    ),
    Preset(
        "object_sphere",
        "Sphere (homogeneous)",
        "A homogeneous sphere of skin: the dipole's favourable case",
        "object",
        SPHERE,
    ),
    Preset(
        "object_slab",
        "Slab (homogeneous)",
        "A homogeneous slab of skim milk (2 × 2 × 1)",
        "object",
        SLAB,
    ),
    *(
        Preset(
            f"medium_{name}",
            name.replace("_", " ").capitalize(),
            f"Jensen et al. 2001: σ′s {m['sigma_s_prime']}, σa {m['sigma_a']} mm⁻¹, η {m['eta']}",
            "medium",
            {"medium": {"preset": name}},
        )
        for name, m in JENSEN_MEDIA.items()
    ),
)
