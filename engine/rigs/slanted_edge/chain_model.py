"""The physical scanner's chain without Mitsuba: the model its measured MTF is checked against.

:func:`model_scan` renders the stripe images of the ideal roof analytically — every camera
ray meets the nearer-facing of the two face planes (``max`` of the two plane distances, the
roof being convex towards the scanner), the projector's Gaussian line in angle, Lambert
shading, ``1/r²`` — integrated over each pixel's area by ``sx × sy`` sub-samples, then runs the
scanner's own lens (:func:`.optics.apply_lens`), stripe estimator (:func:`.stripe.stripe_rows`)
and triangulation, noise-free. What it leaves out is what the comparison tests: Mitsuba's
rendering (its pixel integration, projector, sampler), the camera noise and the speckle.

Why a chain and not a product of closed forms: the vertical edge's MTF is the pixel aperture's
``sinc`` times the lens MTF only for an estimator that is linear in the image (a centroid over
the whole column); the estimators are not (thresholds, windows, 3-point fits, a 4th-order
filter's zero crossing), and with the lens they transfer the lens' long Airy tails differently
(docs/slanted-edge.md, "The vertical edge's MTF against a model"). numpy only.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from .optics import apply_lens, lens_mtf, lens_reach_px
from .scanner import (
    ScannerGeometry,
    _plane_row_range,
    detection_params,
    lens_params,
)
from .stripe import stripe_rows
from .target import Pose, edge_line, face_normals, target_mesh


def _render_band(
    geom: ScannerGeometry,
    target: dict,
    pose: Pose | None,
    theta: float,
    top: int,
    band: int,
    sx: int,
    sy: int,
) -> np.ndarray:
    """Radiance (relative to a white fronto-parallel target at the line's peak on the axis) of
    rows ``top .. top + band`` of the stripe image of plane ``theta``, pixel-area integrated."""
    p0, u = edge_line(target, pose)
    n = face_normals(target, pose)
    half_len = 0.5 * float(target["edge_length_mm"])
    width = float(target["face_width_mm"])
    albedo = float(target["albedo"])
    laser = geom.laser_origin
    ox = (np.arange(sx) + 0.5) / sx
    oy = (np.arange(sy) + 0.5) / sy
    xs = (np.arange(geom.width)[:, None] + ox[None, :]).ravel()  # pixel-edge coordinates
    dx = (xs - geom.width / 2.0) / geom.f_px
    # The calibration of the scanner: a white plane facing +z at (0, 0, -D), lit on the axis.
    r_cal = math.hypot(geom.distance, geom.baseline)
    white = (geom.distance / r_cal) / r_cal**2
    ys = (top + np.arange(band)[:, None] + oy[None, :]).ravel()
    dy = (geom.height / 2.0 - ys) / geom.f_px
    d = np.stack(np.broadcast_arrays(dx[None, :], dy[:, None], -1.0), axis=-1)  # (B*sy, W*sx, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (n @ p0)[None, None, :] / (d @ n.T)  # distance along each ray to both planes
    t_hit = np.max(t, axis=-1)
    normal = n[np.argmax(t, axis=-1)]
    pts = d * t_hit[..., None]
    rel = pts - p0
    along = rel @ u
    # Distance from the ridge within the face (rel lies in the face's plane).
    lat = np.linalg.norm(rel - along[..., None] * u, axis=-1)
    on = (t_hit > 0) & (np.abs(along) <= half_len) & (lat <= width)
    v = pts - laser
    r2 = np.einsum("...i,...i->...", v, v)
    elev = np.arctan2(v[..., 1], -v[..., 2])
    # The projector's texture is Gaussian in the angle across the line, measured in the
    # projector's frame (turned about x by theta): the elevation difference.
    prof = np.exp(-0.5 * ((elev - theta) / geom.sigma_theta) ** 2)
    # Off-axis: a perspective projector's intensity is its irradiance image / cos³.
    cos_axis = (-v[..., 2] * math.cos(theta) + v[..., 1] * math.sin(theta)) / np.sqrt(r2)
    cos_in = np.clip(-np.einsum("...i,...i->...", v, normal) / np.sqrt(r2), 0.0, None)
    rad = np.where(on, albedo * prof * cos_in / (r2 * cos_axis**3) / white, 0.0)
    return rad.reshape(band, sy, geom.width, sx).mean(axis=(1, 3))


def model_scan(
    rig: dict,
    pose: Pose | None = None,
    *,
    estimator: str | None = None,
    sx: int = 8,
    sy: int = 4,
    positions: slice | None = None,
) -> np.ndarray:
    """A noise-free scan of the ideal roof by the physical scanner's chain, Mitsuba replaced by
    the analytic render of :func:`_render_band`.

    Parameters
    ----------
    rig
        A physical-mode slanted-edge rig (cropped to its region of interest already).
    pose
        Pose jitter of the target.
    estimator
        Stripe estimator (default: the rig's ``scanner.stripe_estimator``).
    sx, sy
        Sub-samples per pixel along columns and rows (the pixel-area integration).
    positions
        Which sweep positions to scan (default: all); the others stay holes.

    Returns
    -------
    numpy.ndarray
        (sweep_positions, camera_width_px, 3) float64 points in mm, NaN for holes.
    """
    sc = rig["scanner"]
    geom = ScannerGeometry.from_rig(rig)
    est = estimator or str(sc["stripe_estimator"])
    lens = lens_params(sc)
    dark_thr, half_window, sat_code = detection_params(sc, geom)
    dn_per_white = float(sc["exposure"]) * sat_code
    thetas = geom.thetas()
    vertices, faces = target_mesh(rig["target"], pose)
    half = math.atan(math.tan(6.0 * geom.sigma_theta))
    rmin, rmax = _plane_row_range(geom, vertices, faces, thetas, half)
    margin = half_window + 2 + lens_reach_px(**lens)
    out = np.full((geom.positions, geom.width, 3), np.nan)
    cols = np.arange(geom.width)
    for k in range(geom.positions)[positions or slice(None)]:
        if not np.isfinite(rmin[k]) or rmax[k] < 0.0 or rmin[k] > geom.height:
            continue
        top = int(max(0, math.floor(rmin[k]) - margin))
        bottom = int(min(geom.height, math.ceil(rmax[k]) + margin))
        rad = _render_band(geom, rig["target"], pose, float(thetas[k]), top, bottom - top, sx, sy)
        dn = np.clip(apply_lens(rad, **lens), 0.0, None) * dn_per_white
        dn = np.minimum(dn, sat_code)
        rows = stripe_rows(dn, est, dark_thr, half_window, sat_code)
        good = np.isfinite(rows)
        if good.any():
            out[k, good] = geom.triangulate(cols[good], top + rows[good], float(thetas[k]))
    return out


def model_rig(rig: dict, **scanner_keys) -> dict:
    """A copy of ``rig`` with scanner keys replaced (for what-if models: another estimator, no
    lens)."""
    out = copy.deepcopy(rig)
    out["scanner"].update(scanner_keys)
    return out


def linear_mtf_model(rig: dict, f_cyc_per_mm: np.ndarray, pose: Pose | None = None) -> np.ndarray:
    """The vertical edge's MTF if the stripe estimator were linear in the image (a centroid over
    the whole column): the pixel aperture ``|sinc(f p cos t)·sinc(f p sin t)|`` (``p`` the
    pixel's footprint at the working distance, ``t`` the slant), the lens MTF at the sensor
    frequency ``f p / pitch``, and the laser line's Gaussian along the edge seen across it,
    ``exp(−2π² (σ_laser sin t)² f²)`` (the stripe's centroid averages the depth over the lit
    band). The analytic chain with the centroid's threshold at 0 and a ±20-row window meets it
    within 0.01 up to Nyquist (docs/slanted-edge.md)."""
    sc = rig["scanner"]
    geom = ScannerGeometry.from_rig(rig)
    p = geom.pixel_pitch_mm
    t = math.radians(abs(float(rig["target"]["slant_deg"])))
    f = np.abs(np.asarray(f_cyc_per_mm, dtype=np.float64))
    aperture = np.abs(np.sinc(f * p * math.cos(t)) * np.sinc(f * p * math.sin(t)))
    lens = lens_params(sc)
    pitch_mm = lens.pop("pixel_pitch_um") * 1e-3
    lens_part = lens_mtf(f * p / pitch_mm, **lens)
    laser = np.exp(-2.0 * math.pi**2 * (float(sc["laser_sigma_mm"]) * math.sin(t) * f) ** 2)
    return aperture * lens_part * laser
