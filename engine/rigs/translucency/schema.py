"""The translucency rig file (thesis ch. 7): object, medium, veins, crack, laser, camera, fit,
validation.

Units are in key names (``_mm``, ``_deg``, ``_per_mm``, ``_px``, ``_e``). Coefficients are the
reduced ones of Jensen et al. 2001 (σ′s = σs(1 − g), σa) at the thesis' three lasers, 635 /
532 / 476 nm (``media.LASER_WAVELENGTHS_NM``), one value per laser. docs/translucency.md lists
every key and what each scene sets.
"""

from __future__ import annotations

from ...rigfile import Field
from .dipole import media_names
from .objects import PRESETS as OBJECT_PRESETS

JENSEN = tuple(media_names())
MEDIUM_PRESETS = (*JENSEN, "custom")
VEIN_MEDIA = ("none", *JENSEN, "custom")
FRESNEL = ("schlick", "dielectric")
DUAL_METHODS = ("lumped", "dual")
THREE = {"min_len": 3, "max_len": 3}

_CUSTOM = (("medium.preset", ("custom",)),)
_VEINS = (("veins.medium", (*JENSEN, "custom")),)
_VEINS_CUSTOM = (("veins.medium", ("custom",)),)
_CRACK = (("crack.enabled", (True,)),)
_NOISE = (("camera.noise", (True,)),)

SCHEMA = {
    "object": {
        "preset": Field(
            "str",
            "sphere",
            choices=OBJECT_PRESETS,
            label="Object",
            doc="horse (alabaster-like, veins and a crack), duck (hollow, painted beak), "
            "starfruit (concave), sphere / slab (homogeneous known answers) or a mesh file",
        ),
        "mesh_file": Field(
            "str",
            "",
            doc="PLY or OBJ, relative to the rig file: one closed, consistently oriented "
            "2-manifold (the light walks inside its volume; an inside-out mesh is turned out)",
            active_when=(("object.preset", ("mesh",)),),
        ),
        "size_mm": Field("float", 50.0, 1.0, 2000.0, doc="largest extent of the object"),
        "subdivisions": Field(
            "int",
            5,
            1,
            7,
            doc="icosphere subdivisions of the preset shapes (10·4^s + 2 vertices before the "
            "simplification to target_vertices)",
            active_when=(("object.preset", ("horse", "duck", "starfruit", "sphere", "slab")),),
        ),
        "target_vertices": Field(
            "int",
            8000,
            100,
            20000,
            doc="vertices of the model mesh (§7.2.3: the thesis' objects have 5 000-9 000); the "
            "simulated object is this simplified mesh too",
        ),
        "painted_beak": Field(
            "bool",
            True,
            doc="the duck's beak painted opaque: its faces absorb from both sides (§7.9)",
            active_when=(("object.preset", ("duck",)),),
        ),
    },
    "medium": {
        "preset": Field(
            "str",
            "marble",
            choices=MEDIUM_PRESETS,
            label="Medium",
            doc="a medium of Jensen et al. 2001 (η = 1.3, marble 1.5) or custom (the three "
            "keys below)",
        ),
        "sigma_s_prime_per_mm": Field(
            "float_list",
            [1.0, 1.0, 1.0],
            min=0.0,
            **THREE,
            doc="reduced scattering coefficient σ′s at 635 / 532 / 476 nm",
            active_when=_CUSTOM,
        ),
        "sigma_a_per_mm": Field(
            "float_list",
            [0.01, 0.01, 0.01],
            min=0.0,
            **THREE,
            doc="absorption coefficient σa at 635 / 532 / 476 nm (> 0)",
            active_when=_CUSTOM,
        ),
        "eta": Field(
            "float",
            1.3,
            1.0,
            3.0,
            doc="relative index of refraction against air (> 1)",
            active_when=_CUSTOM,
        ),
        "shell_mm": Field(
            "float",
            0.0,
            0.0,
            1000.0,
            doc="0: solid; > 0: hollow, the medium only within this distance of the surface "
            "(the rubber duck)",
        ),
        "voxel_mm": Field(
            "float",
            0.0,
            0.0,
            100.0,
            doc="voxel size of a structured medium (veins, crack, shell); 0: the largest "
            "extent / 64",
        ),
    },
    "veins": {
        "medium": Field(
            "str",
            "none",
            choices=VEIN_MEDIA,
            label="Veins",
            doc="a second medium mixed in by smooth seeded noise (the thesis' marble mixed with "
            "a darker material, §7.3.4); none: a homogeneous object",
        ),
        "sigma_s_prime_per_mm": Field(
            "float_list",
            [2.19, 2.62, 3.0],
            min=0.0,
            **THREE,
            doc="σ′s of the veins' medium at 635 / 532 / 476 nm",
            active_when=_VEINS_CUSTOM,
        ),
        "sigma_a_per_mm": Field(
            "float_list",
            [0.05, 0.08, 0.12],
            min=0.0,
            **THREE,
            doc="σa of the veins' medium at 635 / 532 / 476 nm (> 0)",
            active_when=_VEINS_CUSTOM,
        ),
        "coverage": Field(
            "float", 0.3, 0.01, 0.99, doc="volume fraction of the veins", active_when=_VEINS
        ),
        "feature_mm": Field(
            "float", 10.0, 0.1, 1000.0, doc="size of the noise features", active_when=_VEINS
        ),
        "pattern_seed": Field(
            "int",
            1,
            0,
            2**31 - 1,
            doc="seed of the veins' noise (part of the object: the rig's seed leaves it)",
            active_when=_VEINS,
        ),
        "sharpness": Field(
            "float",
            0.25,
            0.01,
            10.0,
            doc="width of the transition between the media (noise standard deviations)",
            active_when=_VEINS,
        ),
    },
    "crack": {
        "enabled": Field(
            "bool", False, label="Crack", doc="a thin sheet of low-scattering medium inside"
        ),
        "point_mm": Field(
            "float_list",
            [0.0, 0.0, 0.0],
            **THREE,
            doc="a point of the crack's plane (object frame)",
            active_when=_CRACK,
        ),  # fmt: skip
        "normal": Field(
            "float_list",
            [1.0, 0.0, 0.0],
            **THREE,
            doc="the crack plane's normal",
            active_when=_CRACK,
        ),  # fmt: skip
        "thickness_mm": Field(
            "float", 0.5, 0.001, 100.0, doc="thickness of the sheet", active_when=_CRACK
        ),
        "radius_mm": Field(
            "float",
            0.0,
            0.0,
            1e4,
            doc="radius of the crack (a disc about point_mm); 0: the whole plane",
            active_when=_CRACK,
        ),
        "sigma_s_prime_per_mm": Field(
            "float_list",
            [0.05, 0.05, 0.05],
            min=0.0,
            **THREE,
            doc="σ′s of what fills the crack",
            active_when=_CRACK,
        ),  # fmt: skip
        "sigma_a_per_mm": Field(
            "float_list",
            [0.001, 0.001, 0.001],
            min=0.0,
            **THREE,
            doc="σa of what fills the crack (> 0)",
            active_when=_CRACK,
        ),  # fmt: skip
    },
    "laser": {
        "spot_spacing_mm": Field(
            "float",
            3.0,
            0.01,
            1000.0,
            doc="laser spot spacing on a surface facing the projector (§7.4: at least the "
            "mesh's edge length)",
        ),
        "turntable_positions": Field(
            "int", 4, 1, 360, doc="turntable angles 360·k/N; each sweeps the spot grid once"
        ),
        "projector_distance_mm": Field(
            "float", 400.0, 1.0, 1e5, doc="galvanometer projector to the turntable axis"
        ),
        "projector_elevation_deg": Field(
            "float", 10.0, -80.0, 80.0, doc="projector height above the object centre, as angle"
        ),
        "jitter": Field(
            "float", 0.5, 0.0, 1.0, doc="fraction of a grid cell each beam is displaced by"
        ),
        "paths_per_spot": Field(
            "int",
            20000,
            100,
            100_000_000,
            doc="paths traced per laser colour for each spot (its impulse response)",
        ),
    },
    "camera": {
        "views": Field("int", 24, 1, 200, doc="camera views (thesis table 7.1: 20-25)"),
        "width_px": Field("int", 256, 8, 4096),
        "height_px": Field("int", 256, 8, 4096),
        "fov_deg": Field("float", 12.0, 0.5, 120.0, doc="horizontal field of view"),
        "distance_mm": Field("float", 400.0, 1.0, 1e5, doc="camera to object centre"),
        "elevation_min_deg": Field("float", -20.0, -89.0, 89.0),
        "elevation_max_deg": Field("float", 60.0, -89.0, 89.0),
        "supersample": Field(
            "int", 1, 1, 8, doc="q×q rays per pixel, box filtered (anti-aliased silhouettes)"
        ),
        "noise": Field(
            "bool",
            True,
            doc="the HDR camera: shot and read noise, saturation and quantisation over an "
            "auto-exposed series; false: the noise-free radiance",
        ),
        "full_well_e": Field("float", 20000.0, 100.0, 1e7, active_when=_NOISE),
        "read_noise_e": Field("float", 5.0, 0.0, 1000.0, active_when=_NOISE),
        "bit_depth": Field("int", 12, 8, 16, active_when=_NOISE),
        "exposures": Field(
            "int",
            8,
            1,
            16,
            doc="exposures per image (the shortest fills 90 % of the full well at the "
            "brightest pixel of the spot)",
            active_when=_NOISE,
        ),
        "exposure_ratio": Field("float", 4.0, 1.1, 64.0, active_when=_NOISE),
        "speckle_contrast": Field(
            "float", 0.0, 0.0, 1.0, doc="laser speckle contrast (0: none; 1: fully developed)"
        ),
        "speckle_grain_px": Field("float", 1.0, 0.0, 100.0, doc="speckle grain (pixels)"),
    },
    "fit": {
        "fresnel": Field(
            "str",
            "schlick",
            choices=FRESNEL,
            doc="F_t of eq. 7.2 for the images and the entering beam (the thesis: Schlick)",
        ),
        "min_cos": Field(
            "float", 0.2, 0.0, 1.0, doc="grazing views rejected below this cos θ_o (§7.5)"
        ),
        "dark_as_zero": Field(
            "bool",
            True,
            doc="pixels inside the object's silhouette (registration image) that are too dark "
            "in every exposure count as 0 (below the camera's floor), not as holes",
        ),
        "patch_half": Field(
            "int", 3, 1, 6, doc="texels each side of a spot for the local term (§7.7.1)"
        ),
        "xi_far_mm": Field("float", 3.0, 0.01, 1000.0, doc="ξ₁ of the local fit (§7.7.1)"),
        "xi_near_mm": Field("float", 1.0, 0.01, 1000.0, doc="ξ₂ of the local fit (§7.7.1)"),
        "modulation_texture": Field(
            "bool",
            True,
            doc="the detail texture T_ρ from texels farther than xi_far_mm from a spot (§7.6.3)",
        ),
        "drop_fraction": Field(
            "float", 1e-3, 0.0, 0.5, doc="energy of F⁰ dropped per output vertex (§7.8.2)"
        ),
        "dual_method": Field("str", "lumped", choices=DUAL_METHODS, doc="eq. 7.14 weights"),
        "n_ls": Field(
            "int", 400, 1, 100000, doc="least-squares iterations of the interpolation (§7.6.2)"
        ),
        "n_median": Field(
            "int", 20, 0, 10000, doc="median iterations of the interpolation (§7.6.2)"
        ),
    },
    "validation": {
        "truth_paths": Field(
            "int",
            400000,
            1000,
            1_000_000_000,
            doc="paths per channel of each path-traced truth (two independent runs per light)",
        ),
        "shadow_azimuth_deg": Field(
            "float", -60.0, -360.0, 360.0, doc="direction to the slide projector (fig. 7.14)"
        ),
        "shadow_elevation_deg": Field("float", 30.0, -89.0, 89.0),
        "shadow_edge_angle_deg": Field(
            "float",
            90.0,
            -360.0,
            360.0,
            doc="angle of the shadow edge in the projector's image (0: horizontal)",
        ),
        "shadow_edge_offset_mm": Field(
            "float", 0.0, -1e4, 1e4, doc="the shadow edge's distance from the object centre"
        ),
        "back_azimuth_deg": Field(
            "float", 120.0, -360.0, 360.0, doc="direction to the back light (fig. 7.13)"
        ),
        "back_elevation_deg": Field("float", 15.0, -89.0, 89.0),
        "volpath_spp": Field(
            "int",
            64,
            1,
            65536,
            doc="samples per pixel of the Mitsuba volpath check (homogeneous media only)",
        ),
        "volpath_paths": Field(
            "int", 60000, 1000, 100_000_000, doc="paths per channel of the simulator's side"
        ),
        "image_px": Field("int", 128, 16, 2048, doc="size of the difference images"),
    },
}
