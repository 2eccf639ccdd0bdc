"""The thesis' colour-managed HDR merge in CIEXYZ (§5.3, eq. 5.1-5.2).

For one view, images I_j with exposure times T_j (seconds):

1. **Validity** (§5.3, first step): a pixel of I_j is invalid if *at least one* channel is
   overexposed or if *all* channels are underexposed (below a threshold). The rule is applied
   to the device values, before colour conversion (:func:`validity_mask`).
2. The valid pixels are converted to CIEXYZ (the thesis: an ICC input profile through Little
   CMS, relative colorimetric; here any ``to_xyz`` callable — a profile or the float
   characterisation of :mod:`.colour_chart`), Y on the [0..100] scale of a standard image
   (thesis footnote to §5.3).
3. **eq. 5.1**: XYZ → xyY; **w(Y)** (:func:`thesis_weight`); **eq. 5.2**: x and y are the
   w-weighted means, Y the w-weighted mean of Y_j / T_j; then xyY → XYZ by the inverse of 5.1,
   without clipping (:func:`merge_xyz`).

A pixel valid in no exposure (or whose valid samples all have w = 0) has Σ w = 0 and eq. 5.2
is undefined. The thesis does not merge such pixels: it requires an exposure series "ensuring
that at least one meaningful digital value is available for each pixel" (§3.2, HDR imaging).
So :func:`merge_xyz` returns NaN there and reports them in ``HdrMerge.unresolved`` (with
``too_bright`` / ``too_dark`` saying why, when the device images are known), and the caller
decides (a capture plans a longer or shorter exposure; a fit leaves the texel out).

All numpy: the engine runs in Blender's Python.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ...errors import BadInput

# w(Y) = 5/sqrt(8π) · exp(−0.5·(Y−55)²/400) · {0 invalid; Y²/900 on [0, 30]; 1 on (30, 80];
# (100−Y)²/400 on (80, 100]} — thesis §5.3, fig. 5.2. Outside [0, 100] the thesis defines no
# value; such a Y cannot come from a valid standard image, so it gets 0.
_W_SCALE = 5.0 / math.sqrt(8.0 * math.pi)


def thesis_weight(Y: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """The modified Gaussian w(Y) of §5.3 (Y on 0..100); 0 where ``valid`` is False."""
    Y = np.asarray(Y, dtype=float)
    gauss = _W_SCALE * np.exp(-0.5 * (Y - 55.0) ** 2 / 400.0)
    ramp = np.select(
        [(Y >= 0) & (Y <= 30), (Y > 30) & (Y <= 80), (Y > 80) & (Y <= 100)],
        [Y**2 / 900.0, np.ones_like(Y), (100.0 - Y) ** 2 / 400.0],
        default=0.0,
    )
    w = gauss * ramp
    if valid is not None:
        w = np.where(valid, w, 0.0)
    return w


def XYZ_to_xyY(XYZ: np.ndarray) -> np.ndarray:
    """eq. 5.1; where X+Y+Z = 0 the chromaticity is set to 0 (its weight is 0 anyway: Y = 0)."""
    XYZ = np.asarray(XYZ, dtype=float)
    s = XYZ.sum(axis=-1)
    safe = np.where(s != 0, s, 1.0)
    x = np.where(s != 0, XYZ[..., 0] / safe, 0.0)
    y = np.where(s != 0, XYZ[..., 1] / safe, 0.0)
    return np.stack([x, y, XYZ[..., 1]], axis=-1)


def xyY_to_XYZ(xyY: np.ndarray) -> np.ndarray:
    """The inverse of eq. 5.1, unclipped: X = x·Y/y, Z = (1−x−y)·Y/y (NaN stays NaN)."""
    x, y, Y = xyY[..., 0], xyY[..., 1], xyY[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        X = x * Y / y
        Z = (1.0 - x - y) * Y / y
    return np.stack([X, Y, Z], axis=-1)


def validity_mask(
    device: np.ndarray, saturation: float = 1.0, dark: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(overexposed, underexposed) masks of one device image (H, W, C) (§5.3's rule).

    Overexposed: at least one channel ≥ ``saturation``. Underexposed: all channels ≤ ``dark``
    (the thesis' "below a certain threshold"). A pixel is valid if it is neither.
    """
    device = np.asarray(device, dtype=float)
    return (device >= saturation).any(axis=-1), (device <= dark).all(axis=-1)


@dataclass(frozen=True)
class HdrMerge:
    """The merged view: XYZ (H, W, 3, NaN where unresolved), Σw (H, W), masks (H, W)."""

    xyz: np.ndarray
    weight_sum: np.ndarray
    unresolved: np.ndarray
    too_bright: np.ndarray | None = None  # unresolved and overexposed in every image
    too_dark: np.ndarray | None = None  # unresolved and underexposed in every image


def check_series(images: Sequence[np.ndarray], times_s: Sequence[float], what: str) -> None:
    """BadInput unless the images share one (H, W, 3) shape and the times increase, > 0."""
    problems: list[str] = []
    if len(images) == 0:
        problems.append(f"{what}: no images given")
    if len(images) != len(times_s):
        problems.append(
            f"{what}: {len(images)} images but {len(times_s)} exposure times; give one per image"
        )
    shapes = [np.shape(im) for im in images]
    for j, shape in enumerate(shapes):
        if len(shape) != 3 or shape[-1] != 3:
            problems.append(f"{what}: image {j} has shape {shape}; expected (height, width, 3)")
        elif shape != shapes[0]:
            problems.append(
                f"{what}: image {j} is {shape[1]}×{shape[0]} pixels but image 0 is "
                f"{shapes[0][1]}×{shapes[0][0]}; all exposures of a view must have one size"
            )
    times = [float(t) for t in times_s]
    for j, t in enumerate(times):
        if not math.isfinite(t) or t <= 0:
            problems.append(f"{what}: exposure time {j} is {t!r} s; it must be finite and > 0")
    for j in range(1, len(times)):
        if times[j] <= times[j - 1]:
            problems.append(
                f"{what}: exposure times must increase strictly; time {j} = {times[j]!r} s "
                f"follows time {j - 1} = {times[j - 1]!r} s"
            )
    if problems:
        raise BadInput(problems)


def merge_xyz(
    xyz_images: Sequence[np.ndarray],
    times_s: Sequence[float],
    valid: Sequence[np.ndarray] | None = None,
    what: str = "HDR merge",
) -> HdrMerge:
    """eq. 5.1-5.2 on XYZ images (Y on 0..100), with per-image validity masks (H, W)."""
    check_series(xyz_images, times_s, what)
    stack = np.stack([np.asarray(im, dtype=float) for im in xyz_images])  # (J, H, W, 3)
    if valid is None:
        valid_stack = np.ones(stack.shape[:-1], dtype=bool)
    else:
        if len(valid) != len(xyz_images):
            raise BadInput(f"{what}: {len(valid)} validity masks for {len(xyz_images)} images")
        valid_stack = np.stack([np.asarray(v, dtype=bool) for v in valid])
        if valid_stack.shape != stack.shape[:-1]:
            raise BadInput(
                f"{what}: validity masks are {valid_stack.shape[1:]}, images {stack.shape[1:3]}"
            )
    xyY = XYZ_to_xyY(stack)
    w = thesis_weight(xyY[..., 2], valid_stack)  # (J, H, W)
    t = np.asarray(times_s, dtype=float)[:, None, None]
    wsum = w.sum(axis=0)
    unresolved = ~(wsum > 0)
    safe = np.where(unresolved, 1.0, wsum)
    x = (xyY[..., 0] * w).sum(axis=0) / safe
    y = (xyY[..., 1] * w).sum(axis=0) / safe
    Y = (xyY[..., 2] / t * w).sum(axis=0) / safe
    merged = np.stack([x, y, Y], axis=-1)
    merged[unresolved] = np.nan
    return HdrMerge(xyY_to_XYZ(merged), wsum, unresolved)


def merge_device_images(
    device_images: Sequence[np.ndarray],
    times_s: Sequence[float],
    to_xyz: Callable[[np.ndarray], np.ndarray],
    saturation: float = 1.0,
    dark: float = 0.0,
    what: str = "HDR merge",
) -> HdrMerge:
    """The whole §5.3 path: validity on device values, ``to_xyz`` (→ Y on 0..100), eq. 5.2."""
    check_series(device_images, times_s, what)
    over, under = zip(*(validity_mask(im, saturation, dark) for im in device_images), strict=True)
    valid = [~(o | u) for o, u in zip(over, under, strict=True)]
    xyz = [np.asarray(to_xyz(np.asarray(im, dtype=float)), dtype=float) for im in device_images]
    out = merge_xyz(xyz, times_s, valid, what)
    return HdrMerge(
        out.xyz,
        out.weight_sum,
        out.unresolved,
        too_bright=out.unresolved & np.all(over, axis=0),
        too_dark=out.unresolved & np.all(under, axis=0),
    )
