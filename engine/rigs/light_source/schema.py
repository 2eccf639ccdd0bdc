"""Rig-file tables of the filter/screen light-source rig (thesis ch. 6).

Frames of the light-field frame (mm): the filter plane S is z = 0, the measurement plane M is
z = ``setup.distance_mm``, light travels towards +z; the luminaire's front (its own z = 0; it
emits towards +z) sits at z = −``luminaire.distance_mm``, moved by the offsets across the axis.
Validation distances are measured from the luminaire's front, not from S.
"""

from __future__ import annotations

from ...rigfile import Field

LUMINAIRE_PRESETS = (
    "flashlight",  # bulb + parabolic reflector: a bright ring around a dark centre (fig. 6.16)
    "bike_light",  # elongated reflector: narrow vertical stripes (fig. 6.17)
    "led_flashlight",  # three LEDs: a roughly triangular cone (fig. 6.19)
    "headlight",  # strong central peak + wide dim spread (fig. 6.19 right)
    "lambertian_disk",  # known answer: closed-form irradiance
    "pinhole_point",  # known answer: a point source behind a circular aperture
)
BASES = ("bellq", "bspline")
SETUPS = ("A", "B")

SCHEMA: dict[str, dict[str, Field]] = {
    "luminaire": {
        "source": Field(
            "str",
            "preset",
            choices=("preset", "file", "ray_file", "ies"),
            label="Source",
            doc="preset: one of the built-in luminaires; file: a luminaire description (JSON, "
            "see docs/light-source.md) such as Blender's export of a collection or light; "
            "ray_file: an IES TM-25 ray file (a vendor's measured LED), photons drawn from its "
            'rays with a smoothing kernel (docs/light-source.md, "TM-25 ray files"); '
            "ies: a point emitter with the distribution of an IES LM-63 file.",
        ),
        "preset": Field(
            "str",
            "flashlight",
            choices=LUMINAIRE_PRESETS,
            label="Preset",
            active_when=(("luminaire.source", ("preset",)),),
        ),
        "file": Field(
            "path",
            "luminaire.json",
            label="Luminaire file",
            doc="source = file: the luminaire description, relative to the rig file.",
            active_when=(("luminaire.source", ("file",)),),
        ),
        "ray_file": Field(
            "path",
            "luminaire.ray",
            label="Ray file",
            doc="source = ray_file: the IES TM-25 ray file, relative to the rig file; its "
            "frame is the luminaire frame (mm, front at z = 0, light towards +z).",
            active_when=(("luminaire.source", ("ray_file",)),),
        ),
        "ray_kernel_mm": Field(
            "float",
            0.0,
            0.0,
            100.0,
            label="Ray kernel (position)",
            doc="source = ray_file: standard deviation of the Gaussian smoothing of the ray "
            "start points across each ray (mm); 0 = Scott's rule from the ray set.",
            active_when=(("luminaire.source", ("ray_file",)),),
        ),
        "ray_kernel_deg": Field(
            "float",
            0.0,
            0.0,
            30.0,
            label="Ray kernel (direction)",
            doc="source = ray_file: standard deviation of the Gaussian smoothing of the ray "
            "directions (degrees); 0 = Scott's rule from the ray set.",
            active_when=(("luminaire.source", ("ray_file",)),),
        ),
        "ies_file": Field(
            "path",
            "luminaire.ies",
            label="IES file",
            doc="source = ies: the IES LM-63 file (any revision, type A/B/C), relative to the "
            "rig file; its nadir is the luminaire's +z, its shape is kept, power_w sets its size.",
            active_when=(("luminaire.source", ("ies",)),),
        ),
        "ies_tilt_deg": Field(
            "float",
            0.0,
            -90.0,
            90.0,
            label="IES installed tilt",
            doc="source = ies: the tilt at which the file's TILT table factor is read "
            "(0 = as photometered; files with TILT=NONE ignore it).",
            active_when=(("luminaire.source", ("ies",)),),
        ),
        "power_w": Field(
            "float",
            1.0,
            1e-6,
            1e6,
            label="Power",
            doc="Radiant power the emitters give off (W), before reflectors.",
        ),
        "distance_mm": Field(
            "float",
            5.0,
            0.0,
            5000.0,
            label="Distance to the filter plane",
            doc="From the luminaire's front (its z = 0) to the filter plane S.",
        ),
        "offset_x_mm": Field("float", 0.0, -1000.0, 1000.0, label="Offset X"),
        "offset_y_mm": Field("float", 0.0, -1000.0, 1000.0, label="Offset Y"),
    },
    "setup": {
        "type": Field(
            "str",
            "B",
            choices=SETUPS,
            label="Setup",
            doc="A (§6.5.1): the filter replaces the camera lens and the camera, filter and "
            "sensor together, moves to each filter position: every view is recorded on its "
            "own sensor (M) centred behind its filter, at distance d; "
            "B: the filter in an opaque board, a diffuse screen at d, a camera above.",
        ),
        "distance_mm": Field(
            "float",
            750.0,
            1.0,
            10000.0,
            label="Distance S–M",
            doc="Filter plane to measurement plane (table 6.2: A 55, B 750).",
        ),
        "width_mm": Field(
            "float",
            1200.0,
            1.0,
            10000.0,
            label="Width of M",
            doc="Along u (table 6.2: A the 18 mm sensor, centred behind each filter; B the "
            "1.2 m screen).",
        ),
        "height_mm": Field(
            "float",
            1200.0,
            1.0,
            10000.0,
            label="Height of M",
            doc="Along v (table 6.2: A the 27 mm sensor; B the 1.2 m screen).",
        ),
        "screen_albedo": Field(
            "float",
            0.9,
            0.01,
            1.0,
            label="Screen albedo",
            doc="Setup B: the diffuse screen's reflectance.",
            active_when=(("setup.type", ("B",)),),
        ),
    },
    "filter": {
        "basis": Field(
            "str",
            "bellq",
            choices=BASES,
            label="Basis",
            doc="bellq: piecewise quadratic (eq. 6.8) measured with its finite dual, "
            "split into + and − exposures; bspline: quadratic B-spline measured with "
            "the basis itself, dual applied through the inverted Gram matrix.",
        ),
        "width_mm": Field(
            "float",
            30.0,
            0.1,
            1000.0,
            label="Filter width",
            doc="Width of the acquisition filter; spacing = 1/4 (bellq) or 1/3 (bspline) of it.",
        ),
        "views_u": Field("int", 5, 1, 64, label="Views (u)"),
        "views_v": Field("int", 5, 1, 64, label="Views (v)"),
        "resolution": Field(
            "int",
            300,
            8,
            2048,
            label="Resolution on M",
            doc="Pixels of the measurement plane along each axis.",
        ),
    },
    "camera": {
        "width_px": Field(
            "int",
            1024,
            16,
            8192,
            label="Camera width",
            doc="Setup B: the camera above the screen (Setup A: each view's sensor is M, "
            "centred behind its filter).",
            active_when=(("setup.type", ("B",)),),
        ),
        "height_px": Field(
            "int", 1024, 16, 8192, label="Camera height", active_when=(("setup.type", ("B",)),)
        ),
        "height_mm": Field(
            "float",
            600.0,
            10.0,
            20000.0,
            label="Camera height above M",
            doc="Setup B: distance of the camera from the screen's centre.",
            active_when=(("setup.type", ("B",)),),
        ),
        "tilt_deg": Field(
            "float",
            30.0,
            0.0,
            80.0,
            label="Camera tilt",
            doc="Setup B: the camera looks at the screen from above at this angle "
            "off the screen normal.",
            active_when=(("setup.type", ("B",)),),
        ),
        "exposures": Field(
            "int",
            3,
            1,
            12,
            label="HDR exposures",
            doc="Exposures of the HDR series, each 4x the previous.",
        ),
        "full_well_e": Field("float", 30000.0, 100.0, 1e7, label="Full well"),
        "read_noise_e": Field("float", 8.0, 0.0, 1e5, label="Read noise"),
        "bit_depth": Field("int", 12, 1, 16, label="Bit depth"),
        "median_filter": Field(
            "bool",
            False,
            label="Median filter",
            doc="5x5 median of the rectified images (thesis §6.7.1).",
        ),
    },
    "simulation": {
        "photons": Field(
            "int",
            4_000_000,
            1000,
            2_000_000_000,
            label="Photons",
            doc="Photons of the photon pass that fills every filter position.",
        ),
        "engine": Field(
            "str",
            "drjit",
            choices=("drjit", "numpy"),
            label="Photon engine",
            doc="drjit: emission, transport and splat of the photon pass as Dr.Jit kernels "
            "(needs an llvm/cuda Mitsuba variant; otherwise numpy runs); numpy: the "
            "reference implementation (same expected frames, other random numbers).",
        ),
        "reference_spp": Field(
            "int",
            0,
            0,
            1_000_000,
            label="Reference spp",
            doc="If > 0: also render filter positions with Mitsuba's "
            "ptracer at this spp per pixel, as the reference of the shortcut.",
        ),
    },
    "validation": {
        "distances_mm": Field(
            "float_list",
            [750.0, 3000.0],
            10.0,
            1e5,
            label="Distances",
            doc="Distances of the diffuse validation planes from the luminaire's front (its "
            "z = 0), not from the filter plane; each must exceed luminaire.distance_mm.",
            min_len=1,
            max_len=16,
        ),
        "plane_size_mm": Field(
            "float",
            0.0,
            0.0,
            1e5,
            label="Plane size",
            doc="Side of the validation plane; 0 = the completely measured window at that "
            "distance: the centred square every point of which the luminaire reaches only by "
            "rays that were measured (through the filter grid onto M).",
        ),
        "resolution": Field("int", 128, 8, 2048, label="Validation resolution"),
        "far_field_baseline": Field(
            "str",
            "model",
            choices=("model", "ies"),
            label="Far-field baseline",
            doc="model: the far field of the reconstructed light field; ies: also an IES file "
            "(far_field_ies) as a further far-field baseline, e.g. the maker's photometry.",
        ),
        "far_field_ies": Field(
            "path",
            "far_field.ies",
            label="Far-field IES file",
            doc="far_field_baseline = ies: the IES file whose point source (at the luminaire's "
            "front, nadir +z, scaled to luminaire.power_w) is compared with the truth.",
            active_when=(("validation.far_field_baseline", ("ies",)),),
        ),
        "truth_photons": Field(
            "int",
            8_000_000,
            1000,
            2_000_000_000,
            label="Truth photons",
            doc="Photons of the ground-truth render of the luminaire.",
        ),
    },
}
