"""The gonio-BRDF rig file (thesis ch. 5): object and materials, light, camera, views, fit.

Units are in key names. Materials are an array of tables inside ``[object]``
(``[[object.materials]]``, each with its ``[[object.materials.lobes]]`` when the material is a
Lafortune model given in the file). docs/gonio-brdf.md lists every key.
"""

from __future__ import annotations

from ...rigfile import Field

GLOSS_MODELS = ("lafortune", "roughplastic", "principled", "diffuse")
PRESET_OBJECTS = ("bird", "carafe", "bust", "chart_only", "mesh")
CHARACTERISATIONS = ("icc", "cheung2004_3x3", "finlayson2015_rp2", "finlayson2015_rp3")
COLOUR_MANAGEMENT = ("calibrated", "uncalibrated")

_LAF = (("gloss_model", ("lafortune",)),)
_MICRO = (("gloss_model", ("roughplastic", "principled")),)

LOBE_FIELDS = {
    "cx": Field("float_list", min_len=3, max_len=3, doc="Cx per channel (R, G, B)"),
    "cy": Field("float_list", min_len=3, max_len=3, doc="Cy per channel (R, G, B)"),
    "cz": Field("float_list", min_len=3, max_len=3, doc="Cz per channel (R, G, B)"),
    "n": Field("float_list", min_len=3, max_len=3, min=0.0, doc="exponent per channel"),
}

MATERIAL_FIELDS = {
    "name": Field("str", doc="the material's name (reports, blend_with)"),
    "region": Field(
        "str",
        "",
        doc="the object's region it covers (a preset's region, an OBJ group, a Blender vertex "
        "group or face set); empty for a material that is only blended into another",
    ),
    "gloss_model": Field(
        "str",
        "roughplastic",
        choices=GLOSS_MODELS,
        doc="lafortune: the model itself, given here (known answer); roughplastic / "
        "principled: Mitsuba models the Lafortune fit can only approximate; diffuse: Lambertian",
    ),
    "reflectance": Field(
        "str",
        "colourchecker:dark skin",
        doc="spectral reflectance of the diffuse part: colourchecker:<patch> (BabelColor "
        "Average) or csv:<file> (nm, value)",
        active_when=(("gloss_model", ("roughplastic", "principled", "diffuse")),),
    ),
    "roughness": Field(
        "float", 0.2, 0.01, 1.0, doc="microfacet roughness (alpha)", active_when=_MICRO
    ),
    "specular": Field(
        "float",
        0.5,
        0.0,
        1.0,
        doc="specular level (principled) / Fresnel level of IOR 1 + 2·specular·0.5 (plastic)",
        active_when=_MICRO,
    ),
    "kd": Field(
        "float_list",
        [0.5, 0.5, 0.5],
        min=0.0,
        max=1.0,
        min_len=3,
        max_len=3,
        doc="Lafortune diffuse reflectance (linear Rec. 709 RGB; upsampled as Mitsuba does)",
        active_when=_LAF,
    ),
    "lobes": Field(
        "table_list",
        [],
        max_len=3,
        items=LOBE_FIELDS,
        doc="Lafortune lobes in pbrt's convention (a negative base gives 0)",
        active_when=_LAF,
    ),
    "blend_with": Field(
        "str",
        "",
        doc="another material's name mixed in by the object's spatial weight (the bust's "
        "patina); empty: uniform",
    ),
}


def _mat(name, region, reflectance, gloss="roughplastic", roughness=0.2, specular=0.5, **kw):
    """A complete material table (every key of MATERIAL_FIELDS, as a loaded rig has it)."""
    m = {k: f.default for k, f in MATERIAL_FIELDS.items() if not f.required}
    m.update(
        name=name,
        region=region,
        gloss_model=gloss,
        reflectance=reflectance,
        roughness=roughness,
        specular=specular,
    )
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

SCHEMA = {
    "object": {
        "preset": Field(
            "str",
            "bird",
            choices=PRESET_OBJECTS,
            label="Object",
            doc="thesis objects (bird, carafe, bust), chart_only (the colour path alone) or "
            "a mesh file",
        ),
        "mesh_file": Field(
            "str",
            "",
            doc="PLY or OBJ, relative to the rig file (regions: OBJ groups / PLY face region)",
            active_when=(("object.preset", ("mesh",)),),
        ),
        "size_mm": Field("float", 150.0, 1.0, 5000.0, doc="largest extent of the object"),
        "segments": Field(
            "int", 32, 8, 256, doc="tessellation of the preset objects (segments around)"
        ),
        "materials": Field(
            "table_list",
            BIRD_MATERIALS,
            items=MATERIAL_FIELDS,
            doc="one table per material region ([[object.materials]]); default: the bird's",
        ),
    },
    "light": {
        "spd": Field(
            "str",
            "hmi",
            doc="hmi (a daylight SPD at 5600 K, the thesis' HMI lamp) or a colour-science "
            "illuminant name (D50, D65, A, FL2, ...)",
        ),
        "distance_mm": Field("float", 1000.0, 50.0, 1e5, doc="light to object centre"),
        "elevation_min_deg": Field("float", 15.0, 0.0, 89.0),
        "elevation_max_deg": Field("float", 70.0, 1.0, 90.0),
    },
    "camera": {
        "sensitivities": Field(
            "str", "Nikon 5100 (NPL)", doc="colour.MSDS_CAMERA_SENSITIVITIES key"
        ),
        "response": Field("str", "linear", choices=("linear", "gamma2.2")),
        "bit_depth": Field("int", 12, 8, 16),
        "full_well_e": Field("float", 20000.0, 100.0, 1e7),
        "read_noise_e": Field("float", 5.0, 0.0, 1000.0),
        "bayer": Field("bool", False, doc="RGGB mosaic and bilinear demosaic"),
        "width_px": Field("int", 160, 16, 4096),
        "height_px": Field("int", 160, 16, 4096),
        "fov_deg": Field("float", 20.0, 1.0, 120.0, doc="horizontal field of view"),
        "distance_mm": Field("float", 700.0, 10.0, 1e5, doc="camera to object centre"),
        "elevation_min_deg": Field("float", 10.0, 0.0, 89.0),
        "elevation_max_deg": Field("float", 60.0, 1.0, 90.0),
        "spp": Field("int", 16, 1, 4096, doc="samples per pixel of the renders"),
    },
    "views": {
        "count": Field("int", 24, 2, 200, doc="camera × light positions (Lensch et al.: 20-40)"),
        "holdout": Field("int", 1, 1, 10, doc="views kept out of the fit (fig. 5.3 analogue)"),
        "exposures": Field("int", 5, 1, 12),
        "exposure_base_s": Field("float", 0.01, 1e-6, 100.0),
        "exposure_ratio": Field("float", 4.0, 1.1, 64.0),
        "white_level": Field(
            "float",
            0.5,
            0.01,
            10.0,
            doc="full-well fraction a white diffuser facing the light reaches in the "
            "shortest exposure (sets the light's power)",
        ),
    },
    "chart": {
        "chart": Field("str", "BabelColor Average", doc="colour.SDS_COLOURCHECKERS key"),
        "patch_mm": Field("float", 20.0, 1.0, 500.0),
        "spp": Field(
            "int",
            256,
            1,
            65536,
            doc="samples per pixel of the chart render (a spectral render's colour noise "
            "averages out only slowly over a patch's pixels, and the chart sets every colour)",
        ),
        "patches": Field(
            "str_list",
            [],
            doc="patch names to use (empty: all 24); fewer than the chart has is refused",
        ),
    },
    "fit": {
        "characterisation": Field(
            "str", "finlayson2015_rp2", choices=CHARACTERISATIONS, doc="icc: ArgyllCMS profile"
        ),
        "colour_management": Field(
            "str",
            "calibrated",
            choices=COLOUR_MANAGEMENT,
            doc="uncalibrated: camera RGB treated as sRGB (the thesis' fig. 5.1)",
        ),
        "hdr_method": Field("str", "thesis", choices=("thesis", "robertson")),
        "saturation": Field("float", 0.98, 0.5, 1.0, doc="fraction of DN_max: over-exposed"),
        "dark": Field("float", 0.002, 0.0, 0.5, doc="fraction of DN_max: under-exposed"),
        "clusters": Field("int", 0, 0, 16, doc="basis materials (0: as many as regions)"),
        "lobes": Field("int", 1, 1, 3),
        "atlas_px": Field("int", 256, 32, 4096),
        "min_samples": Field("int", 3, 1, 100, doc="views a texel needs to be fitted"),
    },
    "validation": {
        "brdf_pairs": Field("int", 4096, 64, 1 << 20, doc="direction pairs of brdf_rel_rms"),
        "holdout_spp": Field("int", 32, 1, 4096),
    },
}
