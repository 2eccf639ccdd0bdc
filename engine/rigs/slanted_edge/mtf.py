"""MTF of a 3D range scanner from one scan of a slanted roof edge (thesis ch. 4, §4.2.2-4.2.3).

:func:`analyse_scan` runs the steps, each in its own module: segmentation into two faces
(``segmentation.py``), robust plane fits and the edge line (``planes.py``), the superresolution
profile, its sample spacing and bins (``binning.py``), one of the estimators of
``estimators.py`` behind :func:`~.estimators.estimate_mtf`, and MTF50/MTF10 by
:func:`~.curves.first_crossing`. The method, the estimators and their measured bias:
docs/slanted-edge.md ("Analysis"), docs/mtf-estimators.md; thesis equation → function:
docs/equations.md.

All numpy, no scipy (the engine runs in Blender's Python).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...errors import BadInput
from .binning import (
    MAX_BINS_LOG2,
    MIN_BINS_LOG2,
    EdgeProfile,
    bins_log2_for,
    profile_points,
    sample_spacing,
)
from .curves import first_crossing
from .estimators import (
    ESTIMATORS,
    MtfEstimate,
    ThesisSpectra,
    estimate_mtf,
    thesis_spectra,
    welch_window,
)
from .mtf_result import MtfResult
from .planes import FacePlanes, edge_geometry, fit_faces, refit_planes
from .segmentation import NORMAL_STEP, segment_faces

__all__ = ["ESTIMATORS", "EDGES", "MtfResult", "analyse_scan", "welch_window"]

EDGES = ("auto", "vertical", "horizontal")
MIN_POINTS = 1000  # valid points needed at all
SEGMENT_POINTS = 250_000  # the segmentation and the first plane fits use a grid decimated to this


def _validate(points: Any) -> np.ndarray:
    if not isinstance(points, np.ndarray):
        raise BadInput(
            f"points: got {type(points).__name__}; need a numpy array of shape (H, W, 3) in mm"
        )
    if points.ndim != 3 or points.shape[2] != 3:
        raise BadInput(
            f"points: shape {points.shape}; need a range grid of shape (H, W, 3) "
            "(rows, columns, xyz in mm), not a point list or a depth image"
        )
    if not (np.issubdtype(points.dtype, np.floating) or np.issubdtype(points.dtype, np.integer)):
        raise BadInput(f"points: dtype {points.dtype}; need floating-point coordinates in mm")
    h, w, _ = points.shape
    if h < 4 * NORMAL_STEP + 1 or w < 4 * NORMAL_STEP + 1:
        raise BadInput(
            f"points: grid of {h}x{w} cells; need at least {4 * NORMAL_STEP + 1} rows and "
            "columns (the local normals use neighbours two cells apart)"
        )
    pts = np.asarray(points, dtype=np.float64)
    if np.isinf(pts).any():
        raise BadInput("points: contains ±inf; coordinates must be finite (NaN marks holes)")
    return pts


def _check_options(edge: str, estimator: str, bins_log2: int) -> None:
    if edge not in EDGES:
        raise BadInput(f"edge = {edge!r}; use one of 'auto', 'vertical', 'horizontal'")
    if estimator not in ESTIMATORS:
        names = ", ".join(repr(k) for k in ESTIMATORS)
        raise BadInput(f"estimator = {estimator!r}; use one of {names}")
    if not isinstance(bins_log2, (int, np.integer)) or isinstance(bins_log2, bool):
        raise BadInput(f"bins_log2 = {bins_log2!r}; use an integer, 0 for automatic")
    if bins_log2 != 0 and not (MIN_BINS_LOG2 <= bins_log2 <= MAX_BINS_LOG2):
        raise BadInput(
            f"bins_log2 = {bins_log2}; use 0 (automatic) or {MIN_BINS_LOG2}..{MAX_BINS_LOG2}"
        )


def _count_valid(pts: np.ndarray, warnings: list[str]) -> int:
    n_valid = int(np.count_nonzero(np.isfinite(pts).all(axis=2)))
    if n_valid == 0:
        raise BadInput("points: every cell is NaN (no valid point); the scan holds no data")
    if n_valid < MIN_POINTS:
        raise BadInput(
            f"points: only {n_valid} valid points; need at least {MIN_POINTS} (a few hundred on "
            "each face plus the edge)"
        )
    if n_valid < 10000:
        warnings.append(
            f"only {n_valid} valid points: the MTF will be noisy (the thesis used 19 k-160 k)"
        )
    return n_valid


def _rough_spacing(pts: np.ndarray) -> float:
    """The median lateral (image-plane) step of sampled rows and columns: the scale of the
    thresholds of the segmentation and the plane fits, before Δ is measured."""
    hgt, wid, _ = pts.shape
    steps = [
        np.diff(pts[:: max(1, hgt // 64)], axis=1),
        np.diff(pts[:, :: max(1, wid // 64)], axis=0),
    ]
    lat = np.concatenate([np.hypot(s_[..., 0], s_[..., 1]).ravel() for s_ in steps])
    lat = lat[np.isfinite(lat)]
    if lat.size == 0:
        raise BadInput("points: no two neighbouring valid points; cannot measure the spacing")
    spacing0 = float(np.median(lat))
    if not spacing0 > 0:
        raise BadInput("points: neighbouring points coincide (spacing 0); not a range grid")
    return spacing0


def _find_planes(
    pts: np.ndarray, n_valid: int, edge: str, spacing0: float, warnings: list[str]
) -> tuple[FacePlanes, float]:
    """Segmentation (histogram of local normals) and robust plane fits on a decimated grid,
    then the final fit on every reliable point of the full grid (§4.2.2)."""
    dec = max(1, math.ceil(math.sqrt(n_valid / SEGMENT_POINTS)))
    sub = pts[::dec, ::dec] if dec > 1 else pts
    v1, v2, kind, p1, p2, seg_warn = segment_faces(sub, edge, spacing0 * dec)
    warnings.extend(seg_warn)
    sub_valid = sub[np.isfinite(sub).all(axis=2)]
    frame, side1, band, sigma_e, scales = fit_faces(v1, v2, kind, p1, p2, spacing0, sub_valid)
    planes = refit_planes(pts, frame, side1, band, scales)
    if not planes.frame.convex:
        warnings.append("the edge is concave (a valley), not a ridge pointing at the scanner")
    return planes, sigma_e


def _edge_profile(
    planes: FacePlanes,
    spacing: float,
    spacing0: float,
    sigma_e: float,
    bins_log2: int,
    warnings: list[str],
) -> EdgeProfile:
    """The superresolution profile (§4.2.2) inside the ``2^n`` bins of ``Δ/2`` (§4.2.3)."""
    use, warn = profile_points(planes, spacing0)
    warnings.extend(warn)
    a_use, h_use = planes.abscissa[use], planes.ordinate[use]
    w = 0.5 * spacing
    nb = 2 ** bins_log2_for(a_use, w, bins_log2)
    inside = np.abs(a_use) < nb * w / 2.0
    return EdgeProfile(a_use[inside], h_use[inside], planes.frame.c, spacing, nb, sigma_e)


def _curve_warnings(
    mtf50: float | None, mtf10: float | None, mtf_nyq: float, noise_floor: float
) -> list[str]:
    out = []
    if mtf50 is None:
        out.append("the MTF does not fall below 0.5 within twice the Nyquist frequency")
    if mtf10 is None:
        out.append("the MTF does not fall below 0.1 within twice the Nyquist frequency")
    if mtf_nyq < noise_floor:
        out.append(f"MTF at Nyquist ({mtf_nyq:.3f}) is below the noise floor ({noise_floor:.3f})")
    return out


def _geometry_warnings(slant: float, edge_angle: float) -> list[str]:
    out = []
    if abs(slant) < 2.0:
        out.append(
            f"slant {slant:.2f}° is below 2°: too few phases of the scan lines fill the bins"
        )
    elif abs(slant) > 10.0:
        out.append(f"slant {slant:.2f}° is above 10° (2-10° is the usual range)")
    if not (60.0 - 0.05 <= edge_angle <= 150.0 + 0.05):
        out.append(f"edge angle {edge_angle:.1f}° is outside 60-150°")
    return out


def analyse_scan(
    points: np.ndarray,
    *,
    edge: str = "auto",
    estimator: str = "lsf",
    bins_log2: int = 0,
) -> MtfResult:
    """Estimate the MTF of a range scanner from one scan of a slanted roof edge.

    Thesis §4.2.2 (segmentation, plane fit, registration, superresolution profile) and §4.2.3
    (binning, windowing, periodic continuation, FFT); the steps: docs/equations.md.

    Parameters
    ----------
    points : numpy.ndarray
        Range grid ``(H, W, 3)`` in mm, NaN for holes; scanner frame (x right, y up, row 0 at
        the top, the scanner looks along −z).
    edge : {"auto", "vertical", "horizontal"}
        Which edge to analyse: ``auto`` takes the two strongest faces; ``vertical`` (along the
        grid columns) or ``horizontal`` picks the pair of faces meeting along such an edge.
    estimator : str
        A key of :data:`~.estimators.ESTIMATORS`: ``lsf`` (default), the line spread function
        normalised by the exact impulse of the perfect roof; ``thesis``, the ratio of the odd
        Fourier coefficients of the binned scan and perfect profiles (docs/mtf-estimators.md).
    bins_log2 : int
        ``n`` of the ``2^n`` bins (4..16); 0 takes the largest power of two that the profile
        covers on both sides of the peak, with at least 8 points per bin on average.

    Returns
    -------
    MtfResult

    Raises
    ------
    BadInput
        For input that cannot be analysed (not a grid, too few points, no edge, planes nearly
        parallel, a profile too short for the bins asked for, ...).
    """
    _check_options(edge, estimator, bins_log2)
    pts = _validate(points)
    warnings: list[str] = []
    n_valid = _count_valid(pts, warnings)
    spacing0 = _rough_spacing(pts)
    planes, sigma_e = _find_planes(pts, n_valid, edge, spacing0, warnings)
    spacing = sample_spacing(pts, planes)
    profile = _edge_profile(planes, spacing, spacing0, sigma_e, bins_log2, warnings)
    spectra = thesis_spectra(profile)
    if spectra.bins.empty:
        warnings.append(
            f"{spectra.bins.empty} of {profile.bins} bins are empty (interpolated): the slant is "
            "too small to spread the scan lines' phases over the bins"
        )
    est = estimate_mtf(profile, method=estimator, spectra=spectra)
    warnings.extend(est.warnings)
    return _result(estimator, planes, profile, spectra, est, warnings)


def _result(
    estimator: str,
    planes: FacePlanes,
    profile: EdgeProfile,
    spectra: ThesisSpectra,
    est: MtfEstimate,
    warnings: list[str],
) -> MtfResult:
    """MTF50, MTF10, MTF at Nyquist, the geometry and its warnings, gathered into the result."""
    f_sample = spectra.frequency_cyc_per_sample
    f_mm = f_sample / profile.spacing_mm
    mtf50 = first_crossing(f_mm, est.mtf, 0.5)
    mtf10 = first_crossing(f_mm, est.mtf, 0.1)
    mtf_nyq = float(np.interp(0.5, f_sample, est.mtf))
    noise_floor = est.noise_floor
    geo = edge_geometry(planes)
    warnings += _curve_warnings(mtf50, mtf10, mtf_nyq, noise_floor)
    warnings += _geometry_warnings(geo.slant_deg, geo.edge_angle_deg)
    frame, a_b = planes.frame, profile.abscissa_mm
    return MtfResult(
        estimator=estimator,
        edge_direction=frame.kind,
        frequency_cyc_per_sample=f_sample,
        frequency_cyc_per_mm=f_mm,
        mtf=est.mtf,
        odd_scan=spectra.odd_scan,
        odd_perfect=spectra.odd_perfect,
        even_frequency_cyc_per_sample=spectra.even_frequency_cyc_per_sample,
        even_scan=spectra.even_scan,
        even_perfect=spectra.even_perfect,
        noise_floor_curve=est.noise_curve,
        noise_floor_frequency_cyc_per_sample=est.noise_frequency_cyc_per_sample,
        noise_floor=noise_floor,
        mtf50_cyc_per_mm=mtf50,
        mtf10_cyc_per_mm=mtf10,
        mtf_at_nyquist=mtf_nyq,
        nyquist_cyc_per_mm=0.5 / profile.spacing_mm,
        sample_spacing_mm=profile.spacing_mm,
        bin_width_mm=profile.bin_width_mm,
        points_used=int(a_b.size),
        bins=profile.bins,
        edge_angle_deg=geo.edge_angle_deg,
        slant_deg=geo.slant_deg,
        plane_fit_rms_mm=geo.plane_fit_rms_mm,
        convex=frame.convex,
        lsf_sigma_mm=profile.fine.sigma_mm,
        warnings=warnings,
        edge_point_mm=frame.p0,
        edge_direction_vector=frame.d,
        bisector_vector=frame.e_h,
        plane_normals=geo.plane_normals,
        profile_abscissa_mm=a_b,
        profile_ordinate_mm=profile.ordinate_mm,
        perfect_ordinate_mm=-frame.c * np.abs(a_b),
        bin_centers_mm=spectra.bins.centres,
        binned_scan_mm=spectra.bins.mean_h,
        binned_perfect_mm=spectra.bins.mean_p,
        windowed_scan=spectra.windowed_scan,
        windowed_perfect=spectra.windowed_perfect,
        lsf_abscissa_mm=profile.fine.bins.centres,
        lsf=est.lsf,
        extra={"lsf_window": est.window} if est.window is not None else {},
    )
