"""Presets of the gonio-BRDF rig: the thesis' objects with their materials (ch. 5: the painted
bird, the glossy two-colour carafe, the corroded bust), cameras and lights (see
:mod:`engine.presets`)."""

from __future__ import annotations

from ...presets import Preset, table


def _mat(name, region, reflectance, gloss="roughplastic", roughness=0.2, specular=0.5, **kw):
    m = {
        "name": name,
        "region": region,
        "gloss_model": gloss,
        "reflectance": reflectance,
        "roughness": roughness,
        "specular": specular,
    }
    m.update(kw)
    return m


# The bird (thesis fig. 5.3): paints from diffuse to glossy, one per region.
BIRD_MATERIALS = [
    _mat("body paint", "body", "colourchecker:orange yellow", roughness=0.35),
    _mat("head paint", "head", "colourchecker:moderate red", roughness=0.15),
    _mat("beak paint", "beak", "colourchecker:yellow", roughness=0.1),
    _mat("wing paint", "wings", "colourchecker:blue", gloss="diffuse"),
    _mat("tail paint", "tail", "colourchecker:dark skin", gloss="principled", roughness=0.3),
]
# The carafe: a glossy glaze in two colours.
CARAFE_MATERIALS = [
    _mat("blue glaze", "body", "colourchecker:purplish blue", roughness=0.08, specular=0.6),
    _mat("white glaze", "neck", "colourchecker:neutral 8 (.23 D)", roughness=0.08, specular=0.6),
]
# The bust: bronze, spatially mixed with a green patina by the object's corrosion weight.
BUST_MATERIALS = [
    _mat(
        "bronze",
        "bronze",
        "colourchecker:orange",
        gloss="principled",
        roughness=0.25,
        specular=0.5,
        blend_with="patina",
    ),
    _mat("patina", "", "colourchecker:bluish green", gloss="diffuse"),
]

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
