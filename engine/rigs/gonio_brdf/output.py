"""Colour-managed output of an XYZ rendering (thesis §5.5, fig. 5.4).

The rig's renderings are HDR CIE XYZ relative to D50 (the ICC PCS, perfect diffuser Y = 1).
The thesis scaled and clamped them and sent them through the ICC profiles of a calibrated CRT
and a colour laser printer (fig. 5.5), and plotted the gamuts of camera, monitor and printer
(fig. 5.4). Here, with LittleCMS in floating point (lcms.py):

- :func:`to_display`: XYZ × ``exposure`` → sRGB (LittleCMS's built-in profile) or Display P3
  (built with ``cmsCreateRGBProfile``: P3 primaries, D65 white, the sRGB TRC), clipped in the
  display's RGB (the thesis' "clamping"), 8-bit.
- :func:`soft_proof`: the same through a CMYK printer profile
  (``cmsCreateProofingTransform`` + ``cmsFLAGS_SOFTPROOFING``) and LittleCMS's gamut check
  (``cmsFLAGS_GAMUTCHECK``): the proof image and the fraction of pixels out of the printer's
  gamut.
- :func:`printer_profile`: no CMYK profile is installed on these machines (Argyll's ref/ holds
  only RGB ones, no ghostscript, no icc-profiles package), and we do not download profiles: a
  **model printer** is built with ArgyllCMS ``colprof`` from a Yule-Nielsen modified
  Neugebauer model whose solids and overprints are the ISO 12647-2 (paper type 1, coated)
  CIELAB aims — an offset-like press on coated paper, not a measured device. Built once into
  the cache directory (``$XDG_CACHE_HOME/acquisition_lab/icc``), about 4 s.
- :func:`gamut_plot`: fig. 5.4 analogue in CIE xy (gamuts as seen in the D50 PCS).
- :func:`write_output_figures`: all of it as PNG files and numbers for the rig's report.

Intents: matrix/shaper displays have no perceptual tables, so LittleCMS uses the colorimetric
matrix for "perceptual" too (reported as ``perceptual_is_colorimetric``); the model printer's
Argyll profile has gamut-mapped perceptual tables, so a perceptual proof differs.
"""

from __future__ import annotations

import hashlib
import itertools
import os
from pathlib import Path
from typing import Any

import numpy as np

from ...atomic import atomic_path
from ...errors import BadInput
from . import icc, lcms

D50_XYZ = np.array([0.9642, 1.0, 0.8249])  # the ICC PCS white
SRGB_TRC = (2.4, 1 / 1.055, 0.055 / 1.055, 1 / 12.92, 0.04045)  # ICC parametric type 4
D65_XY = (0.3127, 0.3290)
P3_PRIMARIES_XY = ((0.680, 0.320), (0.265, 0.690), (0.150, 0.060))
TARGETS = ("srgb", "display_p3")

# The model printer: ISO 12647-2 (2004 amendment) aims for paper type 1 (coated), D50 2°,
# CIELAB of paper, the solids and the two-colour overprints; CMY overprint L* 23.
ISO12647_PT1_LAB = {
    "W": (95.0, 0.0, -2.0),
    "C": (55.0, -37.0, -50.0),
    "M": (48.0, 74.0, -3.0),
    "Y": (89.0, -5.0, 93.0),
    "MY": (47.0, 68.0, 48.0),
    "CY": (50.0, -65.0, 27.0),
    "CM": (24.0, 22.0, -46.0),
    "CMY": (23.0, 0.0, 0.0),
    "K": (16.0, 0.0, 0.0),
}
YULE_NIELSEN_N = 2.0
TOTAL_INK_LIMIT = 300.0
PRINTER_GRID_LEVELS = 5
PRINTER_MODEL_VERSION = 1


def _lab_to_xyz(lab: np.ndarray) -> np.ndarray:
    """CIELAB → XYZ relative to the D50 PCS white (Y = 1)."""
    lab = np.asarray(lab, dtype=float)
    fy = (lab[..., 0] + 16) / 116
    f = np.stack([fy + lab[..., 1] / 500, fy, fy - lab[..., 2] / 200], axis=-1)
    eps, kappa = 216 / 24389, 24389 / 27
    t = np.where(f**3 > eps, f**3, (116 * f - 16) / kappa)
    return t * D50_XYZ


def _neugebauer_primaries() -> np.ndarray:
    """XYZ (16, 3) of the CMYK Neugebauer primaries, in itertools.product((0, 1), repeat=4)
    order (C, M, Y, K). Black over a colour: XYZ_K · sqrt(XYZ_colour / XYZ_paper) (a partly
    opaque black; the product of the two reflectances would give an unrealistic L* ≈ 1)."""
    xyz = {k: _lab_to_xyz(v) for k, v in ISO12647_PT1_LAB.items()}
    out = []
    for c, m, y, k in itertools.product((0, 1), repeat=4):
        key = "".join(s for s, b in zip("CMY", (c, m, y), strict=True) if b) or "W"
        base = xyz[key]
        if k:
            base = xyz["K"] * np.sqrt(base / xyz["W"])
        out.append(base)
    return np.array(out)


def model_printer_xyz(cmyk: np.ndarray) -> np.ndarray:
    """XYZ (…, 3) of CMYK fractions (…, 4) in 0..1 on the model printer (Yule-Nielsen
    modified Neugebauer, Demichel weights, n = :data:`YULE_NIELSEN_N`)."""
    cmyk = np.asarray(cmyk, dtype=float)
    weights = np.ones(cmyk.shape[:-1] + (16,))
    for j, bits in enumerate(itertools.product((0, 1), repeat=4)):
        for i, b in enumerate(bits):
            weights[..., j] *= cmyk[..., i] if b else 1.0 - cmyk[..., i]
    n = YULE_NIELSEN_N
    return (weights @ _neugebauer_primaries() ** (1 / n)) ** n


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache")
    return Path(base, "acquisition_lab", "icc")


def _model_key() -> str:
    text = repr(
        (
            ISO12647_PT1_LAB,
            YULE_NIELSEN_N,
            TOTAL_INK_LIMIT,
            PRINTER_GRID_LEVELS,
            PRINTER_MODEL_VERSION,
        )
    )
    return hashlib.sha1(text.encode()).hexdigest()[:10]


def build_model_printer_profile(out_path: str | Path, quality: str = "l") -> Path:
    """Build the model printer's CMYK output profile with ArgyllCMS ``colprof``.

    Patches: a regular CMYK grid of :data:`PRINTER_GRID_LEVELS` levels per ink within the total
    ink limit (590 patches), XYZ from :func:`model_printer_xyz`; ``colprof -q Q -k r -l 300``
    (ramp black generation, 300 % total ink). Argyll prints its own self-check (peak/avg ΔE of
    the A2B table against the patches; measured 0.81 / 0.27 at -ql).
    """
    icc.require_argyll("the soft proof's model printer profile")
    out_path = Path(out_path)
    levels = np.linspace(0.0, 1.0, PRINTER_GRID_LEVELS)
    grid = np.array(list(itertools.product(levels, repeat=4)))
    grid = grid[grid.sum(axis=1) * 100 <= TOTAL_INK_LIMIT + 1e-9]
    ti3 = out_path.with_name(f".{out_path.stem}.{os.getpid()}.ti3")
    icc.write_ti3(
        ti3,
        grid * 100,
        model_printer_xyz(grid) * 100,
        [f"P{i}" for i in range(len(grid))],
        device_class="OUTPUT",
        colour_rep="CMYK_XYZ",
        device_fields=("CMYK_C", "CMYK_M", "CMYK_Y", "CMYK_K"),
        extra_keywords={"TOTAL_INK_LIMIT": f"{TOTAL_INK_LIMIT:.1f}"},
    )
    desc = "Acquisition Lab model printer (ISO 12647-2 PT1 aims, YNSN n=2)"
    args = ["-q", quality, "-k", "r", "-l", f"{TOTAL_INK_LIMIT:g}", "-D", desc]
    try:
        icc.run_colprof(args, ti3, out_path)
    finally:
        ti3.unlink(missing_ok=True)
    return out_path


def printer_profile(path: str | Path | None = None) -> Path:
    """A CMYK printer profile: ``path`` (checked), else the cached model printer (built once)."""
    if path is not None:
        return check_printer_profile(path)
    target = _cache_dir() / f"model_printer_{_model_key()}.icc"
    if not target.is_file():
        build_model_printer_profile(target)  # written atomically
    return target


def check_printer_profile(path: str | Path) -> Path:
    """BadInput unless ``path`` is a readable ICC output ('prtr') profile with CMYK data."""
    path = Path(path)
    with lcms.Profile.open(path) as prof:
        cls, space = prof.device_class, prof.colour_space
    if cls != "prtr" or space != "CMYK":
        raise BadInput(
            f"{path}: an ICC profile of class '{cls}' and colour space '{space}'; the soft "
            "proof needs a printer profile (class 'prtr', CMYK)"
        )
    return path


def display_profile(target: str) -> lcms.Profile:
    """LittleCMS's sRGB, or Display P3 (P3 primaries, D65, the sRGB TRC)."""
    if target == "srgb":
        return lcms.Profile.srgb()
    if target == "display_p3":
        return lcms.Profile.rgb(D65_XY, P3_PRIMARIES_XY, SRGB_TRC, "Display P3 (built)")
    raise BadInput(f"display target {target!r}: allowed {list(TARGETS)}")


def _intent(intent: str) -> int:
    if intent not in lcms.INTENTS:
        raise BadInput(f"intent {intent!r}: allowed {list(lcms.INTENTS)}")
    return lcms.INTENTS[intent]


def _check_xyz(xyz: np.ndarray, exposure: float) -> np.ndarray:
    xyz = np.asarray(xyz, dtype=float)
    if xyz.shape[-1:] != (3,):
        raise BadInput(f"XYZ image: expected shape (..., 3), got {xyz.shape}")
    if not (np.isfinite(exposure) and exposure > 0):
        raise BadInput(f"exposure {exposure!r}: must be a finite number > 0")
    # NaN (pixels no exposure resolved, hdr.py) and negatives render black.
    return np.where(np.isfinite(xyz), np.maximum(xyz, 0.0), 0.0) * float(exposure)


def _quantise(rgb: np.ndarray) -> np.ndarray:
    return np.round(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)


def display_rgb(
    xyz_d50: np.ndarray, target: str = "srgb", intent: str = "relative", exposure: float = 1.0
) -> np.ndarray:
    """Unclipped display RGB (…, 3) float (TRC-encoded) of XYZ × exposure (LittleCMS float)."""
    xyz = _check_xyz(xyz_d50, exposure)
    with lcms.Profile.xyz() as src, display_profile(target) as dst:
        xf = lcms.Transform(src, lcms.TYPE_XYZ_DBL, dst, lcms.TYPE_RGB_DBL, _intent(intent))
        return xf(xyz)


def to_display(
    xyz_d50: np.ndarray, target: str = "srgb", intent: str = "relative", exposure: float = 1.0
) -> np.ndarray:
    """XYZ (D50 PCS, Y 0..1, HDR allowed) × ``exposure`` → 8-bit display RGB (…, 3).

    ``target``: ``"srgb"`` | ``"display_p3"``; ``intent``: ``"relative"`` (default),
    ``"perceptual"``, ``"saturation"``, ``"absolute"`` (for these matrix/shaper profiles all
    but absolute are the same matrix). Values beyond the display are clipped per channel
    after the transform (clamping, as the thesis does), then rounded to 0..255.
    """
    return _quantise(display_rgb(xyz_d50, target, intent, exposure))


def xyz_to_lab_d50(xyz: np.ndarray) -> np.ndarray:
    """CIELAB relative to the D50 PCS white (the closed form)."""
    t = np.asarray(xyz, dtype=float) / D50_XYZ
    eps, kappa = 216 / 24389, 24389 / 27
    f = np.where(t > eps, np.cbrt(t), (kappa * t + 16) / 116)
    return np.stack(
        [116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])],
        axis=-1,
    )


def _clamp_to_white(xyz: np.ndarray) -> np.ndarray:
    """Scale pixels with Y > 1 down to Y = 1 (chromaticity kept): nothing prints brighter
    than the paper."""
    y = xyz[..., 1:2]
    return np.where(y > 1.0, xyz / np.where(y > 0, y, 1.0), xyz)


def soft_proof(
    xyz_d50: np.ndarray,
    printer_profile: str | Path | None = None,
    *,
    display: str = "srgb",
    intent: str = "relative",
    proof_intent: str = "relative",
    exposure: float = 1.0,
) -> tuple[np.ndarray, float]:
    """Soft proof of XYZ × ``exposure`` on a CMYK printer, shown on ``display``.

    Returns the 8-bit proof (…, 3) (how the print looks on the display: XYZ → printer at
    ``intent`` → display at ``proof_intent``; "absolute" simulates the paper white) and the
    fraction of pixels LittleCMS's gamut check (``cmsFLAGS_GAMUTCHECK`` against the printer)
    marks out of the printer's gamut. ``printer_profile`` None: the model printer
    (:func:`printer_profile`). Highlights above Y = 1 are scaled to Y = 1 first.
    """
    prn_path = globals()["printer_profile"](printer_profile)
    lab = xyz_to_lab_d50(_clamp_to_white(_check_xyz(xyz_d50, exposure)))
    with (
        lcms.Profile.lab() as src,
        display_profile(display) as dst,
        lcms.Profile.open(prn_path) as prn,
    ):
        args = (src, lcms.TYPE_LAB_DBL, dst, lcms.TYPE_RGB_DBL, _intent(intent))
        proof = lcms.Transform(
            *args, lcms.FLAGS_SOFTPROOFING, proof=prn, proof_intent=_intent(proof_intent)
        )
        check = lcms.Transform(
            *args,
            lcms.FLAGS_SOFTPROOFING | lcms.FLAGS_GAMUTCHECK,
            proof=prn,
            proof_intent=_intent(proof_intent),
        )
        image = proof(lab)
        flagged = check(lab)
    out = _gamut_alarm(flagged)
    frac = float(out.mean()) if out.size else 0.0
    return _quantise(image), frac


def _gamut_alarm(flagged: np.ndarray) -> np.ndarray:
    """LittleCMS's float transforms write -1 in every channel of an out-of-gamut pixel.

    The check is fed CIELAB (cmsCreateLab4Profile), not XYZ: with an XYZ input profile
    LittleCMS 2.14's gamut check flagged the D50 white and an 18 % grey as out of gamut (float
    and 16-bit alike, measured), while Lab input gives the expected answer."""
    return np.all(flagged < -0.5, axis=-1)


def out_of_printer_gamut(
    xyz_d50: np.ndarray, printer_profile: str | Path | None = None, exposure: float = 1.0
) -> np.ndarray:
    """Boolean mask (…) of pixels out of the printer's gamut (LittleCMS gamut check)."""
    prn_path = globals()["printer_profile"](printer_profile)
    lab = xyz_to_lab_d50(_clamp_to_white(_check_xyz(xyz_d50, exposure)))
    with (
        lcms.Profile.lab() as src,
        lcms.Profile.srgb() as dst,
        lcms.Profile.open(prn_path) as prn,
    ):
        check = lcms.Transform(
            src,
            lcms.TYPE_LAB_DBL,
            dst,
            lcms.TYPE_RGB_DBL,
            lcms.INTENT_RELATIVE_COLORIMETRIC,
            lcms.FLAGS_SOFTPROOFING | lcms.FLAGS_GAMUTCHECK,
            proof=prn,
        )
        return _gamut_alarm(check(lab))


# --- gamuts (fig. 5.4) ---------------------------------------------------------------------


def _cube_surface(channels: int, steps: int) -> np.ndarray:
    levels = np.linspace(0.0, 1.0, steps)
    grid = np.array(list(itertools.product(levels, repeat=channels)))
    on_face = np.any((grid == 0.0) | (grid == 1.0), axis=1)
    return grid[on_face]


def _xy(xyz: np.ndarray) -> np.ndarray:
    s = xyz.sum(axis=-1, keepdims=True)
    return xyz[..., :2] / np.where(s > 0, s, 1.0)


def _hull(xy: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull

    h = ConvexHull(xy)
    pts = xy[h.vertices]
    return np.vstack([pts, pts[:1]])


def display_gamut_xy(target: str) -> np.ndarray:
    """Closed polygon (K, 2) of a display's gamut in the D50 PCS (xy of its RGB cube)."""
    rgb = _cube_surface(3, 9)
    with display_profile(target) as src, lcms.Profile.xyz() as dst:
        xf = lcms.Transform(src, lcms.TYPE_RGB_DBL, dst, lcms.TYPE_XYZ_DBL, 1)
        return _hull(_xy(xf(rgb))[rgb.sum(axis=1) > 0])


def printer_gamut_xy(printer_profile_path: str | Path | None = None) -> np.ndarray:
    """Closed polygon of a CMYK printer's gamut in xy (its ink-limited CMYK grid, relative
    colorimetric to the D50 PCS)."""
    path = printer_profile(printer_profile_path)
    levels = np.linspace(0.0, 1.0, 7)
    cmyk = np.array(list(itertools.product(levels, repeat=4)))
    cmyk = cmyk[cmyk.sum(axis=1) * 100 <= TOTAL_INK_LIMIT + 1e-9]
    with lcms.Profile.open(path) as src, lcms.Profile.xyz() as dst:
        xf = lcms.Transform(src, lcms.TYPE_CMYK_DBL, dst, lcms.TYPE_XYZ_DBL, 1)
        return _hull(_xy(xf(cmyk * 100.0)))  # LittleCMS float CMYK is 0..100 %


def camera_gamut_xy(
    camera_rgb_to_xyz: np.ndarray | None = None, input_profile: str | Path | None = None
) -> np.ndarray:
    """The camera's gamut in xy: the primaries' triangle of a 3×3 RGB → XYZ (D50) matrix, or
    the hull of an ICC input profile's RGB cube surface."""
    if input_profile is not None:
        rgb = _cube_surface(3, 9)
        rgb = rgb[rgb.sum(axis=1) > 0]
        return _hull(_xy(icc.device_to_pcs_xyz(input_profile, rgb)))
    m = np.asarray(camera_rgb_to_xyz, dtype=float)
    if m.shape != (3, 3):
        raise BadInput(f"camera matrix: expected a 3×3 RGB → XYZ matrix, got shape {m.shape}")
    prim = _xy(m.T)
    return np.vstack([prim, prim[:1]])


def gamut_plot(
    path: str | Path,
    camera_rgb_to_xyz: np.ndarray | None = None,
    *,
    input_profile: str | Path | None = None,
    chart_xyz: np.ndarray | None = None,
    printer_profile_path: str | Path | None = None,
    title: str = "Gamuts in the D50 PCS (fig. 5.4 analogue)",
) -> dict[str, Any]:
    """Fig. 5.4 analogue: spectral locus, camera (black), sRGB / Display P3 (greens), printer
    (red), chart patches, in CIE 1931 xy. Returns the path and each gamut's xy area."""
    from ...plotting import pyplot, save_png

    gamuts: dict[str, tuple[np.ndarray, str, str]] = {}
    if camera_rgb_to_xyz is not None or input_profile is not None:
        label = "camera (ICC input profile)" if input_profile is not None else "camera (3×3)"
        gamuts["camera"] = (camera_gamut_xy(camera_rgb_to_xyz, input_profile), "k", label)
    gamuts["srgb"] = (display_gamut_xy("srgb"), "tab:green", "sRGB display")
    gamuts["display_p3"] = (display_gamut_xy("display_p3"), "lime", "Display P3")
    gamuts["printer"] = (printer_gamut_xy(printer_profile_path), "tab:red", "printer (CMYK)")

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 6))
    locus = _spectral_locus_xy()
    ax.plot(*np.vstack([locus, locus[:1]]).T, color="0.5", lw=1, label="spectral locus")
    for poly, colour_, label in gamuts.values():
        ax.plot(poly[:, 0], poly[:, 1], color=colour_, lw=1.5, label=label)
    if chart_xyz is not None:
        cxy = _xy(np.asarray(chart_xyz, dtype=float))
        ax.scatter(cxy[:, 0], cxy[:, 1], s=10, color="tab:blue", label="chart patches", zorder=3)
    ax.set_xlim(-0.05, 0.85)
    ax.set_ylim(-0.1, 0.95)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    out = save_png(fig, path)
    return {"path": out, "xy_area": {k: _area(v[0]) for k, v in gamuts.items()}}


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * abs(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1])))


def _spectral_locus_xy() -> np.ndarray:
    try:
        import colour

        cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
        xyz = np.asarray(cmfs.values)[(cmfs.wavelengths >= 380) & (cmfs.wavelengths <= 700)]
    except ImportError:  # colour-science is a dev requirement: fall back to a coarse locus
        xyz = np.array(
            [
                [0.1741, 0.0050, 0.8209],
                [0.1440, 0.0297, 0.8263],
                [0.0913, 0.1327, 0.7760],
                [0.0082, 0.5384, 0.4534],
                [0.0743, 0.8338, 0.0919],
                [0.3731, 0.6245, 0.0024],
                [0.6270, 0.3725, 0.0005],
                [0.7347, 0.2653, 0.0],
            ]
        )
    return _xy(xyz)


# --- files for the report ------------------------------------------------------------------


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """An 8-bit RGB PNG, written atomically (Pillow)."""
    from PIL import Image

    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise BadInput(f"PNG: expected a uint8 (H, W, 3) image, got {image.dtype} {image.shape}")
    with atomic_path(path) as tmp:
        Image.fromarray(image, "RGB").save(tmp, format="PNG")
    return Path(path)


def write_output_figures(
    xyz_d50: np.ndarray,
    out_dir: str | Path,
    *,
    exposure: float = 1.0,
    camera_rgb_to_xyz: np.ndarray | None = None,
    input_profile: str | Path | None = None,
    chart_xyz: np.ndarray | None = None,
    printer_profile_path: str | Path | None = None,
    mask: np.ndarray | None = None,
) -> dict[str, Any]:
    """§5.5 output of one XYZ (H, W, 3) rendering: sRGB, Display P3, soft proof, gamut
    warning image and the gamut plot as PNG files under ``out_dir``, with the numbers.

    ``mask`` (H, W): the pixels the fractions count (the object's; a black background is
    outside every printer's gamut, whose black is not L* = 0); default every pixel."""
    out_dir = Path(out_dir)
    xyz = np.asarray(xyz_d50, dtype=float)
    if xyz.ndim != 3 or xyz.shape[2] != 3:
        raise BadInput(f"XYZ rendering: expected shape (H, W, 3), got {xyz.shape}")
    sel = np.ones(xyz.shape[:2], bool) if mask is None else np.asarray(mask, bool)
    if sel.shape != xyz.shape[:2]:
        raise BadInput(f"XYZ rendering: mask is {sel.shape}, the image {xyz.shape[:2]}")
    files: dict[str, str] = {}
    numbers: dict[str, Any] = {"exposure": float(exposure), "pixels_counted": int(sel.sum())}
    for target in TARGETS:
        rgb = display_rgb(xyz, target, "relative", exposure)
        files[target] = str(write_png(out_dir / f"render_{target}.png", _quantise(rgb)))
        numbers[f"{target}_out_of_gamut_fraction"] = float((rgb < -1e-6).any(axis=-1)[sel].mean())
        numbers[f"{target}_clipped_high_fraction"] = float(
            (rgb > 1 + 1e-6).any(axis=-1)[sel].mean()
        )
    prn = printer_profile(printer_profile_path)
    proof, frac = soft_proof(xyz, prn, exposure=exposure)
    files["soft_proof"] = str(write_png(out_dir / "soft_proof_cmyk.png", proof))
    oog = out_of_printer_gamut(xyz, prn, exposure)
    warn = proof.copy()
    warn[oog] = (255, 0, 255)
    files["gamut_warning"] = str(write_png(out_dir / "soft_proof_gamut_warning.png", warn))
    numbers["printer_out_of_gamut_fraction"] = frac if mask is None else float(oog[sel].mean())
    plot = gamut_plot(
        out_dir / "gamut_plot.png",
        camera_rgb_to_xyz,
        input_profile=input_profile,
        chart_xyz=chart_xyz,
        printer_profile_path=prn,
    )
    files["gamut_plot"] = str(plot["path"])
    numbers["gamut_xy_area"] = plot["xy_area"]
    with display_profile("srgb") as s, lcms.Profile.open(prn) as p:
        numbers["perceptual_is_colorimetric"] = {
            "srgb": not s.has_clut(lcms.INTENT_PERCEPTUAL, lcms.LCMS_USED_AS_OUTPUT),
            "printer": not p.has_clut(lcms.INTENT_PERCEPTUAL, lcms.LCMS_USED_AS_OUTPUT),
        }
    return {"files": files, "numbers": numbers, "printer_profile": str(prn)}
