"""Plane fits, the edge line and the profile frame of the slanted-edge analysis (thesis §4.2.2).

Two robust total-least-squares planes through the faces away from the edge, their intersection
line (the edge), the frame of the superresolution profile (abscissa across the edge,
perpendicular to the bisector; ordinate along the bisector), the LSF width from the area
between the scan and the perfect profile, and the edge's angle and slant. See
docs/slanted-edge.md ("Analysis") and docs/equations.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import BadInput

MIN_FACE_POINTS = 200  # points needed on each face for a plane fit
MIN_SEPARATION_DEG = 8.0  # two faces closer than this (interior angle > 172°) are one surface
TRIM_K = 3.5  # residual trimming in robust standard deviations
PLANE_ITERATIONS = 3
SCALE_FLOOR_MM = 1e-6  # robust scales below a nanometre are rounding: noise-free input


def fit_plane(p: np.ndarray) -> tuple[np.ndarray, float]:
    """Total-least-squares plane ``n·x = d`` (unit ``n`` with ``n_z >= 0``), §4.2.2."""
    m = p.mean(axis=0)
    q = p - m
    cov = q.T @ q
    _, vecs = np.linalg.eigh(cov)
    nrm = vecs[:, 0]
    if nrm[2] < 0:
        nrm = -nrm
    return nrm, float(nrm @ m)


@dataclass
class EdgeFrame:
    n1: np.ndarray
    d1: float
    n2: np.ndarray
    d2: float
    p0: np.ndarray  # point on the edge line
    d: np.ndarray  # edge direction (unit)
    e_a: np.ndarray  # abscissa axis (perpendicular to the bisector and the edge)
    e_h: np.ndarray  # ordinate axis (bisector, towards the outside of the roof)
    c: float  # face slope in the profile plane, cot(alpha/2)
    convex: bool
    kind: str


def make_frame(
    n1: np.ndarray, d1: float, n2: np.ndarray, d2: float, centre: np.ndarray, kind: str
) -> EdgeFrame:
    """The edge line (the planes' intersection) and the profile frame (§4.2.2, fig. 4.2).

    ``e_h`` is the bisector ``n1 + n2``, ``e_a = e_h × d`` the abscissa across the edge, and
    ``c = tan(ψ/2) = cot(α/2)`` (ψ between the normals, α the interior angle) the slope of the
    perfect profile ``h = −c·|a|``.
    """
    d = np.cross(n1, n2)
    sin_psi = float(np.linalg.norm(d))
    psi = math.degrees(math.atan2(sin_psi, float(n1 @ n2)))
    if psi < MIN_SEPARATION_DEG:
        raise BadInput(
            f"the two fitted planes are nearly parallel ({psi:.1f}° between their normals, "
            f"interior angle {180 - psi:.1f}°); scan an edge with interior angle 60-150°"
        )
    d = d / sin_psi
    if kind == "vertical" and d[1] < 0 or kind == "horizontal" and d[0] < 0:
        d = -d
    a_mat = np.vstack([n1, n2, d])
    p0 = np.linalg.solve(a_mat, np.array([d1, d2, float(d @ centre)]))
    e_h = n1 + n2
    e_h = e_h / np.linalg.norm(e_h)
    e_a = np.cross(e_h, d)
    e_a = e_a / np.linalg.norm(e_a)
    axis = 0 if kind == "vertical" else 1
    if e_a[axis] < 0:
        e_a = -e_a
    c = math.tan(math.radians(psi) / 2.0)
    return EdgeFrame(n1, d1, n2, d2, p0, d, e_a, e_h, c, True, kind)


def profile_coordinates(frame: EdgeFrame, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthogonal projection into the plane perpendicular to the edge: (abscissa, ordinate)."""
    q = p - frame.p0
    return q @ frame.e_a, q @ frame.e_h


def perfect_ordinate(frame: EdgeFrame, a: np.ndarray) -> np.ndarray:
    """The "perfect" profile of the fitted planes at the abscissae ``a`` (§4.2.2)."""
    s = -1.0 if frame.convex else 1.0
    return s * frame.c * np.abs(a)


def bin_medians(k: np.ndarray, r: np.ndarray, nb: int) -> np.ndarray:
    """Median of ``r`` per bin index ``k`` (``0 <= k < nb``); 0 for empty bins."""
    order = np.lexsort((r, k))
    ks, rs = k[order], r[order]
    cnt = np.bincount(ks, minlength=nb)
    start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    has = cnt > 0
    med = np.zeros(nb)
    med[has] = 0.5 * (rs[start[has] + (cnt[has] - 1) // 2] + rs[start[has] + cnt[has] // 2])
    return med


def lsf_width_from_area(
    frame: EdgeFrame, a: np.ndarray, h: np.ndarray, w: float, reach: float
) -> float:
    """RMS width of the LSF from the area between the scan and the perfect profile.

    For a roof ``−c|a|`` blurred by any zero-mean PSF, ``∫(h − h_perfect) da = −c·Var(PSF)``.
    The integrand is the median of each bin of width ``w`` over ``|a| < reach`` (robust to
    background points and spikes near the edge); empty bins count as zero.
    """
    sel = np.abs(a) < reach
    if not sel.any():
        return 0.0
    r = h[sel] - perfect_ordinate(frame, a[sel])
    nb = max(2, int(2 * reach / w))
    k = np.clip(((a[sel] + reach) / (2 * reach) * nb).astype(np.intp), 0, nb - 1)
    area = bin_medians(k, r, nb).sum() * (2 * reach / nb)
    if not frame.convex:
        area = -area
    var = -area / frame.c
    return math.sqrt(var) if var > 0 else 0.0


def normal_angle_deg(frame: EdgeFrame) -> float:
    """Angle between the two face normals in degrees (180° minus the interior angle)."""
    return math.degrees(math.acos(min(1.0, max(-1.0, float(frame.n1 @ frame.n2)))))


def _robust_keep(res: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, float]:
    r = res[keep]
    med = float(np.median(r))
    scale = max(1.4826 * float(np.median(np.abs(r - med))), SCALE_FLOOR_MM)
    keep = keep & (np.abs(res - med) < TRIM_K * scale)
    return keep, scale


def fit_faces(
    v1: np.ndarray,
    v2: np.ndarray,
    kind: str,
    p1: np.ndarray,
    p2: np.ndarray,
    spacing0: float,
    everything: np.ndarray,
) -> tuple[EdgeFrame, float, float, float, tuple[float, float]]:
    """Robust plane fits leaving out the edge band: (frame, side of face 1, band, σ_e, scales).

    ``everything`` are all valid points (of the decimated grid): the LSF width σ_e, which sets
    the band, comes from the area between them and the perfect profile.
    """
    n1, d1 = fit_plane(p1)
    n2, d2 = fit_plane(p2)
    if n1 @ v1 < 0:
        n1, d1 = -n1, -d1
    if n2 @ v2 < 0:
        n2, d2 = -n2, -d2
    centre = 0.5 * (p1.mean(axis=0) + p2.mean(axis=0))
    frame = make_frame(n1, d1, n2, d2, centre, kind)
    a1, _ = profile_coordinates(frame, p1)
    a2, _ = profile_coordinates(frame, p2)
    side1 = 1.0 if np.median(a1) > 0 else -1.0
    if np.median(a2) * side1 >= 0:
        raise BadInput(
            "the two faces found do not lie on opposite sides of their intersection line; "
            "the scan does not show one straight edge between two faces"
        )
    sigma_e = 0.0
    band = 8.0 * spacing0
    scales = (0.0, 0.0)
    for _ in range(PLANE_ITERATIONS):
        frame.convex = bool(np.sign(frame.n1 @ frame.e_a) == side1)
        a_b, h_b = profile_coordinates(frame, everything)
        reach = 20.0 * spacing0 + 12.0 * sigma_e
        sigma_e = lsf_width_from_area(frame, a_b, h_b, 0.5 * spacing0, reach)
        band = max(8.0 * spacing0, 6.0 * sigma_e)
        fits = []
        sc = []
        for k, (pp, side, nrm, dd) in enumerate(
            ((p1, side1, frame.n1, frame.d1), (p2, -side1, frame.n2, frame.d2))
        ):
            a_k, _ = profile_coordinates(frame, pp)
            keep = a_k * side > band
            if np.count_nonzero(keep) < MIN_FACE_POINTS:
                raise BadInput(
                    f"face {k + 1}: only {np.count_nonzero(keep)} reliable points beyond the edge "
                    f"band of ±{band:.3g} mm; need at least {MIN_FACE_POINTS}: the faces are too "
                    "narrow for this blur"
                )
            keep, scale = _robust_keep(pp @ nrm - dd, keep)
            nn, dn = fit_plane(pp[keep])
            if nn @ nrm < 0:
                nn, dn = -nn, -dn
            fits.append((nn, dn))
            sc.append(scale)
        (n1, d1), (n2, d2) = fits
        scales = (sc[0], sc[1])
        frame = make_frame(n1, d1, n2, d2, centre, kind)
    frame.convex = bool(np.sign(frame.n1 @ frame.e_a) == side1)
    return frame, side1, band, sigma_e, scales


@dataclass
class FacePlanes:
    """The final plane fit on the full grid: frame, reliable points, residuals, scales."""

    frame: EdgeFrame
    side1: float  # the side (sign of the abscissa) of face 1
    band_mm: float  # half-width of the edge band left out of the plane fits
    scales: tuple[float, float]  # robust residual scales of the faces (mm)
    rms: tuple[float, float]  # rms residuals of the reliable points (face 1, face 2)
    valid_index: np.ndarray  # flat indices of the valid grid cells
    reliable: np.ndarray  # per valid cell: on a face, outside the band, not trimmed
    abscissa: np.ndarray  # per valid cell, in the final frame
    ordinate: np.ndarray  # per valid cell, in the final frame; towards the outside of the roof
    residual: np.ndarray  # per valid cell: distance to the plane of its side's face


def refit_planes(
    pts: np.ndarray,
    frame: EdgeFrame,
    side1: float,
    band: float,
    scales: tuple[float, float],
) -> FacePlanes:
    """Refit both planes on every reliable point of the full grid (§4.2.2).

    Reliable: outside the edge band and within ``TRIM_K`` robust scales of the decimated fit.
    """
    flat = pts.reshape(-1, 3)
    idx = np.flatnonzero(np.isfinite(pts).all(axis=2).ravel())
    p = flat[idx]
    a, _ = profile_coordinates(frame, p)
    on1 = a * side1 > 0
    res = np.where(on1, p @ frame.n1 - frame.d1, p @ frame.n2 - frame.d2)
    scale = np.where(on1, scales[0], scales[1])
    reliable = (np.abs(a) > band) & (np.abs(res) < TRIM_K * scale)
    sel1, sel2 = reliable & on1, reliable & ~on1
    if np.count_nonzero(sel1) < MIN_FACE_POINTS or np.count_nonzero(sel2) < MIN_FACE_POINTS:
        raise BadInput("too few reliable points on one face outside the edge band")
    n1, d1 = fit_plane(p[sel1])
    n2, d2 = fit_plane(p[sel2])
    if n1 @ frame.n1 < 0:
        n1, d1 = -n1, -d1
    if n2 @ frame.n2 < 0:
        n2, d2 = -n2, -d2
    new = make_frame(n1, d1, n2, d2, frame.p0, frame.kind)
    new.convex = frame.convex
    r1, r2 = p @ n1 - d1, p @ n2 - d2
    rms = (float(np.sqrt(np.mean(r1[sel1] ** 2))), float(np.sqrt(np.mean(r2[sel2] ** 2))))
    a, h = profile_coordinates(new, p)
    if not new.convex:
        h = -h  # a valley is analysed as a ridge
    res = np.where(a * side1 > 0, r1, r2)
    return FacePlanes(new, side1, band, scales, rms, idx, reliable, a, h, res)


@dataclass
class EdgeGeometry:
    """Interior angle, signed slant and the planes in the order of the profile's sides."""

    edge_angle_deg: float
    slant_deg: float
    plane_fit_rms_mm: tuple[float, float]  # face at negative abscissa first
    plane_normals: np.ndarray


def edge_geometry(planes: FacePlanes) -> EdgeGeometry:
    """The edge's interior angle (180° − angle of the normals) and its slant against the sensor
    axis it runs along (vertical: ``atan(dx/dy)``, top leaning right positive; horizontal:
    ``atan(dy/dx)``, rising to the right positive)."""
    frame = planes.frame
    dd = frame.d
    if frame.kind == "vertical":
        slant = math.degrees(math.atan2(dd[0], dd[1]))
    else:
        slant = math.degrees(math.atan2(dd[1], dd[0]))
    rms = planes.rms
    if planes.side1 < 0:
        plane_rms, normals = rms, np.vstack([frame.n1, frame.n2])
    else:
        plane_rms, normals = (rms[1], rms[0]), np.vstack([frame.n2, frame.n1])
    return EdgeGeometry(180.0 - normal_angle_deg(frame), slant, plane_rms, normals)
