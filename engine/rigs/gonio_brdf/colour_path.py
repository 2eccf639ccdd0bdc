"""From camera values to the model's XYZ: the chart characterisation and the HDR views (§5.3-5.4).

**Chart.** The chart's exposures are linearised with the calibrated response, merged per patch
into camera rates (``CameraModel.merge_hdr``) and divided by each patch's irradiance factor
relative to the chart centre (a point light: cos θ/r² varies over the board), so that every
patch stands as if lit like the centre. The targets are the patches' XYZ under D50 (what a
spectrophotometer reports; the ICC PCS), white Y = 1 — so the characterisation also carries
the adaptation from the rig's light to D50, as an ICC input profile does.

Paths (``fit.characterisation``):

- the float path: ``colour_chart.METHODS`` (Cheung 2004 3×3, Finlayson 2015 root-polynomial),
  fitted on the linear rates and applied to HDR values directly (both are homogeneous of
  degree 1, so they commute with the exposure scale);
- ``icc``: the thesis path, an ArgyllCMS input profile of the chart's best exposure (device
  values 0..1), applied per exposure with LittleCMS (``icc.py``) before the merge.

``fit.colour_management = "uncalibrated"`` (the thesis' fig. 5.1): camera RGB treated as
linear sRGB — the best version of that baseline: white-balanced and scaled on the chart's
white patch (per-channel gains), then sRGB → XYZ (D65) and Bradford to D50.

**Views.** :func:`merge_view` merges a view's exposures in XYZ by eq. 5.1-5.2
(``hdr.merge_device_images``): each exposure's device values go to XYZ scaled so that a
full-scale pixel has Y = 100 (the device range, where w(Y) is defined), the merge averages xy
and Y/T, and the result is rescaled to rates in the chart's units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...camera import CameraModel
from ...errors import BadInput
from . import colour_chart, hdr
from .poses import irradiance_factor

WHITE_PATCH = "white 9.5 (.05 D)"

# sRGB (IEC 61966-2-1) linear RGB -> XYZ (D65) and Bradford D65 -> D50 (ICC v4 Annex E values).
SRGB_TO_XYZ_D65 = np.array(
    [[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]
)
BRADFORD_D65_TO_D50 = np.array(
    [
        [1.0478112, 0.0228866, -0.0501270],
        [0.0295424, 0.9904844, -0.0170491],
        [-0.0092345, 0.0150436, 0.7521316],
    ]
)


def camera_model(calib: dict) -> CameraModel:
    c = calib["camera"]
    return CameraModel(c["full_well_e"], c["read_noise_e"], c["bit_depth"], None, c["response"])


def linearise(cam: CameraModel, dn: np.ndarray) -> np.ndarray:
    """DN → linear signal as a fraction of the full well (the calibrated response)."""
    return cam.to_electrons(dn) / cam.full_well_e


@dataclass
class ColourPath:
    """Camera rates (linear fraction of full well per second) → the model's XYZ."""

    name: str
    method: str
    to_xyz: Any  # callable (…, 3) rates -> XYZ
    chart_rates: np.ndarray  # (24, 3) corrected to the chart centre's irradiance
    chart_xyz: np.ndarray  # (24, 3) D50 targets
    patch_names: list[str]
    details: dict = field(default_factory=dict)

    def chart_delta_e2000(self) -> np.ndarray:
        white = colour_chart.white_xyz("D50")
        return colour_chart.delta_e2000(self.to_xyz(self.chart_rates), self.chart_xyz, white)


def robertson_response(series: list[list[np.ndarray]], times: list[float], calib: dict):
    """The inverse response recovered by Robertson et al. (2003) from exposure series (the
    chart's and the views': the lab's alternative to a calibrated response).

    The iteration runs on 8-bit codes (the top 8 bits of the camera's): with 2^12 levels
    and a chart's few thousand pixels most codes would see no sample and the recovered curve
    would be noise. The series' pixels are pooled per exposure; the 256-level inverse
    response is interpolated back to every code. Its per-channel scale is arbitrary (1 at the
    middle code); the chart characterisation absorbs it.
    """
    from . import robertson

    cam = camera_model(calib)
    shift = max(int(cam.bit_depth) - 8, 0)
    pooled = []
    for j in range(len(times)):
        parts = [np.asarray(s[j]).astype(np.int64).reshape(-1, 3) >> shift for s in series]
        pooled.append(np.concatenate(parts)[None].astype(np.uint16))
    rec = robertson.recover_response(pooled, times, levels=256, sample_pixels=300_000)
    codes = np.arange(cam.dn_max + 1) / float(1 << shift)
    centres = np.arange(256) + 0.5 - 0.5 / float(1 << shift) if shift else np.arange(256)
    inv = np.stack(
        [np.interp(codes, centres, rec.inverse_response[:, c]) for c in range(3)], axis=1
    )
    return inv


def robertson_rates(dn_images, times, inverse_response) -> tuple[np.ndarray, np.ndarray]:
    """Camera rates (H, W, 3; NaN unresolved) and the unresolved mask, by Robertson's merge."""
    from . import robertson

    codes = [np.asarray(d).astype(np.uint16) for d in dn_images]
    m = robertson.merge_known_response(codes, times, inverse_response)
    return m.radiance, m.unresolved


def chart_rates(
    dn_images: list[np.ndarray], times: list[float], calib: dict, inverse_response=None
) -> np.ndarray:
    """(24, 3) camera rates of the patches, each corrected to the chart centre's irradiance;
    with ``inverse_response`` (Robertson) in its units, else the calibrated response's."""
    cam = camera_model(calib)
    chart = calib["chart"]
    if inverse_response is None:
        merged = cam.merge_hdr([np.asarray(d, float) for d in dn_images], list(times))
        rates = merged / cam.full_well_e  # fraction of full well per second
    else:
        rates, _ = robertson_rates(dn_images, times, inverse_response)
    out = []
    idx = chart["patch_index"]
    boxes = [chart["patch_boxes_px"][i] for i in idx]
    for name, (r0, r1, c0, c1) in zip(chart["patch_names"], boxes, strict=True):
        block = rates[r0:r1, c0:c1].reshape(-1, 3)  # end-exclusive boxes (chart_layout)
        if block.size == 0:
            raise BadInput(f"chart: patch {name!r} has no pixels in the chart capture")
        out.append(block.mean(axis=0))
    rates = np.asarray(out)
    centres = np.asarray(chart["patch_centres_mm"], float)[idx]
    normal = np.asarray(chart["normal"], float)
    g = irradiance_factor(centres, normal, chart["light_mm"])
    g0 = irradiance_factor(np.asarray(chart["centre_mm"], float), normal, chart["light_mm"])
    return rates * (g0 / g)[:, None]


def reference_xyz(calib: dict) -> np.ndarray:
    """The used patches' XYZ under D50 (the spectrophotometer's values), white Y = 1."""
    chart = calib["chart"]
    return np.asarray(chart["reference_xyz_d50"], float)[chart["patch_index"]]


def float_path(rates: np.ndarray, xyz: np.ndarray, key: str, names: list[str]) -> ColourPath:
    method, options = colour_chart.METHODS[key]
    char = colour_chart.characterise(rates, xyz, method, **options)
    return ColourPath(
        key,
        method,
        lambda rgb: colour_chart.apply_characterisation(char, rgb),
        rates,
        xyz,
        names,
        {"matrix": char.matrix.tolist(), "options": options},
    )


def uncalibrated_path(rates: np.ndarray, xyz: np.ndarray, names: list[str]) -> ColourPath:
    """Camera RGB as linear sRGB, white-balanced and scaled on the white patch (module doc)."""
    if WHITE_PATCH not in names:
        raise BadInput(f"chart: the uncalibrated path needs the white patch {WHITE_PATCH!r}")
    w = names.index(WHITE_PATCH)
    d50_white = colour_chart.white_xyz("D50")
    # gains that make the white patch neutral (sRGB (1,1,1)·Y) with its reference Y
    gains = xyz[w, 1] / np.maximum(rates[w], 1e-30)
    m = BRADFORD_D65_TO_D50 @ SRGB_TO_XYZ_D65
    # scale so that (1, 1, 1) maps to the D50 white (the adapted sRGB white)
    m = m * (d50_white[1] / (m @ np.ones(3))[1])

    def to_xyz(rgb):
        return np.asarray(rgb, float) * gains @ m.T

    return ColourPath(
        "uncalibrated",
        "camera RGB as sRGB",
        to_xyz,
        rates,
        xyz,
        names,
        {"gains": gains.tolist(), "matrix": m.tolist()},
    )


def full_scale_y(path: ColourPath) -> float:
    """Y of a full-scale device value (1, 1, 1): the device range's top, for w(Y)."""
    return float(np.asarray(path.to_xyz(np.ones((1, 3))))[0, 1])


def merge_view(
    dn_images: list[np.ndarray],
    times: list[float],
    calib: dict,
    path: ColourPath,
    saturation: float,
    dark: float,
    what: str,
) -> hdr.HdrMerge:
    """eq. 5.1-5.2 on one view; XYZ rates in the chart's units (NaN where unresolved)."""
    cam = camera_model(calib)
    top = full_scale_y(path)
    if not top > 0:
        raise BadInput(f"{what}: the colour path maps full scale to Y = {top}")

    def to_xyz(device01):
        lin = linearise(cam, device01 * cam.dn_max)
        return 100.0 * np.asarray(path.to_xyz(lin.reshape(-1, 3))).reshape(lin.shape) / top

    dev = [np.asarray(d, float) / cam.dn_max for d in dn_images]
    m = hdr.merge_device_images(dev, times, to_xyz, saturation, dark, what)
    return hdr.HdrMerge(m.xyz * top / 100.0, m.weight_sum, m.unresolved, m.too_bright, m.too_dark)


def robertson_view(dn_images, times, path: ColourPath, inverse_response, what: str):
    """A view merged by Robertson's estimator with the recovered response, then converted."""
    rates, unresolved = robertson_rates(dn_images, times, inverse_response)
    bad = ~np.all(np.isfinite(rates), axis=-1) | unresolved
    xyz = np.asarray(path.to_xyz(np.nan_to_num(rates).reshape(-1, 3))).reshape(rates.shape)
    xyz[bad] = np.nan
    return hdr.HdrMerge(xyz, np.where(bad, 0.0, 1.0), bad, None, None)


def white_y_check(path: ColourPath) -> float:
    """Y of the white patch through the path (≈ its reference Y if the path is sound)."""
    if WHITE_PATCH in path.patch_names:
        w = path.patch_names.index(WHITE_PATCH)
        return float(np.asarray(path.to_xyz(path.chart_rates[w : w + 1]))[0, 1])
    return math.nan
