"""Rig-file tables of the slanted-edge rig (thesis ch. 4) and the scanner presets."""

from __future__ import annotations

from ...rigfile import Field
from .estimators import ESTIMATORS as _ESTIMATOR_METHODS
from .optics import LENS_PSFS
from .stripe import STRIPE_ESTIMATORS as _STRIPE_METHODS

ESTIMATORS = tuple(_ESTIMATOR_METHODS)  # the analysis' registry decides the choices
STRIPE_ESTIMATORS = tuple(_STRIPE_METHODS)  # the scanner's registry decides the choices
SERIES_TYPES = ("single", "repeatability", "sweep")
# Parameters a "sweep" series may vary, as "table.key" (or scanner_preset, which swaps presets).
SWEEP_PARAMETERS = (
    "target.edge_angle_deg",
    "target.slant_deg",
    "target.orientation",
    "scanner.laser_sigma_mm",
    "scanner.sweep_positions",
    "scanner.lens_psf",
    "scanner.f_number",
    "scanner.speckle_contrast",
    "postprocess.smoothing_iterations",
    "postprocess.noise_filter",
    "known_answer.psf_sigma_mm",
    "scanner_preset",
)

SCHEMA: dict[str, dict[str, Field]] = {
    "target": {
        "edge_angle_deg": Field(
            "float",
            90.0,
            60.0,
            150.0,
            label="Edge angle",
            doc="Interior angle between the two faces of the block at the edge.",
        ),
        "slant_deg": Field(
            "float",
            5.0,
            0.0,
            20.0,
            label="Slant",
            doc="Rotation of the edge against the scanner's sensor axis (2-10 deg is usual).",
        ),
        "orientation": Field(
            "str",
            "vertical",
            choices=("vertical", "horizontal"),
            label="Edge direction",
            doc="Edge along the sensor columns (vertical) or rows (horizontal).",
        ),
        "edge_length_mm": Field(
            "float", 80.0, 5.0, 1000.0, label="Edge length", doc="Length of the edge."
        ),
        "face_width_mm": Field(
            "float",
            30.0,
            2.0,
            500.0,
            label="Face width",
            doc="Width of each face seen from the edge.",
        ),
        "distance_mm": Field(
            "float",
            600.0,
            50.0,
            5000.0,
            label="Distance",
            doc="Distance from the scanner to the edge.",
        ),
        "albedo": Field(
            "float", 0.25, 0.01, 1.0, label="Albedo", doc="Diffuse reflectance of the grey target."
        ),
        "offset_x_mm": Field(
            "float",
            0.0,
            -1000.0,
            1000.0,
            label="Offset X",
            doc="Lateral shift of the target (viewport placement).",
        ),
        "offset_y_mm": Field(
            "float",
            0.0,
            -1000.0,
            1000.0,
            label="Offset Y",
            doc="Vertical shift of the target (viewport placement).",
        ),
        "yaw_deg": Field(
            "float",
            0.0,
            -30.0,
            30.0,
            label="Yaw",
            doc="Turn of the target about the vertical axis (viewport placement).",
        ),
    },
    "scanner": {
        "mode": Field(
            "str",
            "physical",
            choices=("physical", "known_answer", "file"),
            label="Mode",
            doc="physical: Mitsuba renders the laser stripe per sweep position and the stripe is "
            "triangulated; known_answer: ray-cast depth blurred by a Gaussian PSF of known sigma; "
            "file: analyse a real scan given by scan_file.",
        ),
        "baseline_mm": Field(
            "float",
            150.0,
            10.0,
            2000.0,
            label="Baseline",
            doc="Distance between laser and camera centres.",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "camera_width_px": Field(
            "int",
            640,
            16,
            4096,
            label="Camera width",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "camera_height_px": Field(
            "int",
            480,
            16,
            4096,
            label="Camera height",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "fov_deg": Field(
            "float",
            10.4,
            0.5,
            90.0,
            label="Field of view",
            doc="Horizontal field of view of the camera.",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "laser_sigma_mm": Field(
            "float",
            0.25,
            0.005,
            10.0,
            label="Laser line width (sigma)",
            doc="Gaussian sigma of the laser line's profile at the target. "
            "Below about one pixel pitch the stripe peak locks to pixels.",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "sweep_positions": Field(
            "int",
            480,
            8,
            4096,
            label="Sweep positions",
            doc="Number of laser-plane positions over the camera's vertical field (grid rows).",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "stripe_estimator": Field(
            "str",
            "center_of_mass",
            choices=STRIPE_ESTIMATORS,
            label="Stripe-centre estimator",
            doc="Sub-pixel estimator of the laser stripe's centre per camera column: "
            "center_of_mass, gaussian (3-point log-parabola), parabolic (3-point parabola), "
            "blais_rioux (4th-order derivative zero crossing). Their ripple: "
            "docs/slanted-edge.md.",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "full_well_e": Field(
            "float",
            20000.0,
            100.0,
            1e7,
            label="Full well",
            doc="Electrons at saturation (shot noise follows from it).",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "exposure": Field(
            "float",
            0.8,
            0.001,
            100.0,
            label="Exposure",
            doc="Stripe peak on a white target as a fraction of full well.",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "read_noise_e": Field(
            "float",
            10.0,
            0.0,
            1e5,
            label="Read noise",
            doc="Read noise in electrons (rms).",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "speckle_contrast": Field(
            "float",
            0.05,
            0.0,
            1.0,
            label="Speckle contrast",
            doc="Std/mean of the multiplicative speckle of the laser.",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "bit_depth": Field(
            "int", 10, 1, 16, label="Bit depth", active_when=(("scanner.mode", ("physical",)),)
        ),
        "pixel_pitch_um": Field(
            "float",
            7.4,
            0.5,
            100.0,
            label="Pixel pitch",
            doc="Size of a camera pixel on the sensor (sets the lens PSF and the speckle grain "
            "in pixels).",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "lens_psf": Field(
            "str",
            "airy",
            choices=LENS_PSFS,
            label="Lens PSF",
            doc="Blur of the camera lens on the stripe image: none, gaussian (lens_sigma_um) or "
            "airy (diffraction-limited at f_number and laser_wavelength_nm).",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "lens_sigma_um": Field(
            "float",
            3.0,
            0.0,
            1000.0,
            label="Lens PSF sigma",
            doc="lens_psf = gaussian: sigma of the PSF on the sensor.",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "f_number": Field(
            "float",
            5.6,
            0.5,
            64.0,
            label="F-number",
            doc="Lens aperture: the Airy PSF's size and the speckle grain (about wavelength x "
            "f-number on the sensor).",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "laser_wavelength_nm": Field(
            "float",
            690.0,
            300.0,
            2000.0,
            label="Laser wavelength",
            doc="Wavelength of the laser (690 nm for the Minolta VI-910).",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "roi_fraction": Field(
            "float",
            1.0,
            0.05,
            1.0,
            label="Region of interest",
            doc="Fraction of the camera's width, height and sweep positions (or "
            "of the known-answer grid) scanned, centred on the axis; the point "
            "spacing stays, so the MTF does too. Demo and tests use it.",
            active_when=(("scanner.mode", ("physical", "known_answer")),),
        ),
        "spp": Field(
            "int",
            16,
            1,
            1024,
            label="Samples per pixel",
            doc="Mitsuba samples per pixel per stripe image.",
            active_when=(("scanner.mode", ("physical",)),),
        ),
        "grid_cols": Field(
            "int",
            400,
            8,
            4096,
            label="Grid columns",
            doc="known_answer mode: columns of the range grid.",
            active_when=(("scanner.mode", ("known_answer",)),),
        ),
        "grid_rows": Field(
            "int",
            400,
            8,
            4096,
            label="Grid rows",
            doc="known_answer mode: rows of the range grid.",
            active_when=(("scanner.mode", ("known_answer",)),),
        ),
        "spacing_mm": Field(
            "float",
            0.17,
            0.001,
            100.0,
            label="Point spacing",
            doc="known_answer mode: grid spacing at the edge.",
            active_when=(("scanner.mode", ("known_answer",)),),
        ),
        "scan_file": Field(
            "path",
            "scan.ply",
            label="Scan file",
            doc="file mode: a PLY range grid or .npy HxWx3 array (mm, NaN holes).",
            active_when=(("scanner.mode", ("file",)),),
        ),
    },
    "known_answer": {
        "psf_sigma_mm": Field(
            "float",
            0.1,
            0.0,
            100.0,
            label="PSF sigma",
            doc="Lateral Gaussian PSF; the true MTF is exp(-2 pi^2 sigma^2 f^2).",
            active_when=(("scanner.mode", ("known_answer",)),),
        ),
        "noise_mm": Field(
            "float",
            0.005,
            0.0,
            100.0,
            label="Range noise",
            doc="Gaussian range noise (rms) added after the blur.",
            active_when=(("scanner.mode", ("known_answer",)),),
        ),
        "area_sampling": Field(
            "bool",
            False,
            label="Area sampling",
            doc="Average depth over each grid cell instead of point sampling.",
            active_when=(("scanner.mode", ("known_answer",)),),
        ),
    },
    "postprocess": {
        "noise_filter": Field(
            "bool",
            False,
            label="Noise filter",
            doc="Spike removal + 3x3 binomial range smoothing, like the scanner "
            "software's noise filter (suppresses a band around Nyquist).",
        ),
        "smoothing_iterations": Field(
            "int",
            0,
            0,
            100,
            label="Smoothing iterations",
            doc="How often Laplacian smoothing is applied.",
        ),
        "smoothing_weight": Field(
            "float", 0.5, 0.0, 1.0, label="Smoothing weight", doc="Weight w of each smoothing step."
        ),
    },
    "analysis": {
        "estimator": Field(
            "str",
            "lsf",
            choices=ESTIMATORS,
            label="MTF estimator",
            doc="lsf: line spread from the profile's second derivative (default, "
            "bias measured away); thesis: ratio of binned spectra (sec. 4.2.3).",
        ),
        "edge": Field("str", "auto", choices=("auto", "vertical", "horizontal"), label="Edge"),
        "bins_log2": Field(
            "int",
            0,
            0,
            16,
            label="Bins (log2)",
            doc="2^n bins; 0 picks n from the number of points.",
        ),
    },
    "series": {
        "type": Field(
            "str",
            "single",
            choices=SERIES_TYPES,
            label="Series",
            doc="single scan; repeatability (N scans with random pose changes); sweep "
            "(one parameter over a list of values).",
        ),
        "scans": Field(
            "int",
            1,
            1,
            200,
            label="Scans per setting",
            doc="Scans per setting (repeatability: N).",
            active_when=(("series.type", ("repeatability", "sweep")),),
        ),
        "jitter_deg": Field(
            "float",
            0.5,
            0.0,
            5.0,
            label="Pose jitter (deg)",
            doc="Std of random rotation changes between repeated scans.",
            active_when=(("series.type", ("repeatability", "sweep")),),
        ),
        "jitter_mm": Field(
            "float",
            1.0,
            0.0,
            50.0,
            label="Pose jitter (mm)",
            doc="Std of random position changes between repeated scans.",
            active_when=(("series.type", ("repeatability", "sweep")),),
        ),
        "parameter": Field(
            "str",
            "target.edge_angle_deg",
            choices=SWEEP_PARAMETERS,
            label="Sweep parameter",
            active_when=(("series.type", ("sweep",)),),
        ),
        "values": Field(
            "str_list",
            [],
            label="Sweep values",
            doc='Values of the sweep parameter, written as strings (e.g. "80").',
            active_when=(("series.type", ("sweep",)),),
        ),
    },
}

# Two scanners resembling the thesis' Minolta VI-910 (about 0.17 mm point spacing at the
# working distance) and VI-700 (about 0.44 mm), table 4.1. The laser line is about 1.4 pixel
# pitches wide (sigma), so the stripe is resolved on the sensor (no peak locking). Optics
# (assumed, not from the thesis): both a red 690 nm laser; the VI-910's 640x480 1/3" CCD has
# 7.4 um pixels, the VI-700's 400x300 sensor on a 1/2" format about 16 um; f/5.6, diffraction
# limited (Airy first zero 1.22 lambda N = 4.7 um: MTF 0.67 at the VI-910's pixel Nyquist, 0.84
# at the VI-700's).
SCANNER_PRESETS: dict[str, dict] = {
    "vi910": {
        "baseline_mm": 150.0,
        "camera_width_px": 640,
        "camera_height_px": 480,
        "fov_deg": 10.4,
        "laser_sigma_mm": 0.25,
        "sweep_positions": 480,
        "pixel_pitch_um": 7.4,
        "lens_psf": "airy",
        "f_number": 5.6,
        "laser_wavelength_nm": 690.0,
    },
    "vi700": {
        "baseline_mm": 150.0,
        "camera_width_px": 400,
        "camera_height_px": 300,
        "fov_deg": 16.8,
        "laser_sigma_mm": 0.6,
        "sweep_positions": 300,
        "pixel_pitch_um": 16.0,
        "lens_psf": "airy",
        "f_number": 5.6,
        "laser_wavelength_nm": 690.0,
    },
}

EDGE_ANGLE_PRESETS = (80.0, 90.0, 100.0)
