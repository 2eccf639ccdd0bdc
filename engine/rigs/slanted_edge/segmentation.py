"""Segmentation of a slanted-edge scan into its two faces (thesis §4.2.2).

Local normals from grid neighbours, a histogram of their directions (stereographic
coordinates), its dominant peaks, and the pair of faces that meet along the edge asked for.
See docs/slanted-edge.md ("Analysis") and docs/equations.md.
"""

from __future__ import annotations

import math

import numpy as np

from ...errors import BadInput
from .planes import MIN_FACE_POINTS, MIN_SEPARATION_DEG, fit_plane

NORMAL_STEP = 2  # neighbour offset of the central differences for the local normals
HIST_CELLS = 128  # cells per axis of the stereographic histogram of normals


def _grid_normals(pts: np.ndarray, s: int) -> np.ndarray:
    """Unit normals from central differences ``s`` cells apart, NaN where a neighbour is missing.

    Oriented towards the scanner (+z). Shape ``(H, W, 3)``; the border of width ``s`` is NaN.
    """
    h, w, _ = pts.shape
    out = np.full((h, w, 3), np.nan)
    tx = pts[s:-s, 2 * s :] - pts[s:-s, : -2 * s]  # along +x (columns)
    ty = pts[: -2 * s, s:-s] - pts[2 * s :, s:-s]  # along +y (row 0 is the top)
    nx = tx[..., 1] * ty[..., 2] - tx[..., 2] * ty[..., 1]
    ny = tx[..., 2] * ty[..., 0] - tx[..., 0] * ty[..., 2]
    nz = tx[..., 0] * ty[..., 1] - tx[..., 1] * ty[..., 0]
    norm = np.sqrt(nx * nx + ny * ny + nz * nz)
    with np.errstate(invalid="ignore", divide="ignore"):
        sgn = np.where(nz < 0, -1.0, 1.0) / norm
    core = out[s:-s, s:-s]
    core[..., 0] = nx * sgn
    core[..., 1] = ny * sgn
    core[..., 2] = nz * sgn
    # the centre point must exist too
    core[~np.isfinite(pts[s:-s, s:-s, 0])] = np.nan
    return out


def _box3(a: np.ndarray) -> np.ndarray:
    p = np.pad(a, 1)
    return sum(p[i : i + a.shape[0], j : j + a.shape[1]] for i in range(3) for j in range(3))


def _normal_peaks(n: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """Dominant normal directions: local maxima of a smoothed stereographic histogram.

    Returns ``[(unit normal, support), ...]`` strongest first; the support is the number of
    normals within 4° of the refined peak direction.
    """
    sx = n[:, 0] / (1.0 + n[:, 2])
    sy = n[:, 1] / (1.0 + n[:, 2])
    cells = HIST_CELLS
    ix = np.clip(((sx + 1.0) * 0.5 * cells).astype(np.intp), 0, cells - 1)
    iy = np.clip(((sy + 1.0) * 0.5 * cells).astype(np.intp), 0, cells - 1)
    hist = np.bincount(ix * cells + iy, minlength=cells * cells).reshape(cells, cells)
    sm = _box3(hist.astype(np.float64))
    # local maxima over a 5x5 neighbourhood
    p = np.pad(sm, 2, constant_values=-1.0)
    mx = np.max(
        [p[i : i + cells, j : j + cells] for i in range(5) for j in range(5)],
        axis=0,
    )
    cand = np.argwhere((sm >= mx) & (sm > 0))
    order = np.argsort(-sm[cand[:, 0], cand[:, 1]])
    cand = cand[order][:8]
    peaks: list[tuple[np.ndarray, int]] = []
    cos4 = math.cos(math.radians(4.0))
    for cx, cy in cand:
        s_x = (cx + 0.5) / cells * 2.0 - 1.0
        s_y = (cy + 0.5) / cells * 2.0 - 1.0
        r2 = s_x * s_x + s_y * s_y
        v = np.array([2 * s_x, 2 * s_y, 1.0 - r2]) / (1.0 + r2)  # inverse stereographic
        for _ in range(3):  # refine: mean of the normals within 4 degrees
            near = n @ v > cos4
            if not near.any():
                break
            m = n[near].mean(axis=0)
            v = m / np.linalg.norm(m)
        support = int(np.count_nonzero(n @ v > cos4))
        if any(float(v @ q) > math.cos(math.radians(MIN_SEPARATION_DEG / 2)) for q, _ in peaks):
            continue
        peaks.append((v, support))
    peaks.sort(key=lambda t: -t[1])
    return peaks


def _edge_kind(d: np.ndarray) -> str:
    return "vertical" if abs(d[1]) >= abs(d[0]) else "horizontal"


def _assign(n: np.ndarray, peaks: list[tuple[np.ndarray, int]]) -> np.ndarray:
    """Label each normal with its nearest peak if within that peak's acceptance angle, else −1.

    The acceptance angle is three times the median angle of the normals around the peak
    (at least 1°), and at most 40 % of the angle to the nearest other peak.
    """
    v = np.array([p[0] for p in peaks])
    cos = n @ v.T  # (points, peaks)
    best = np.argmax(cos, axis=1)
    cbest = cos[np.arange(n.shape[0]), best]
    label = np.full(n.shape[0], -1, dtype=np.intp)
    gram = np.clip(v @ v.T, -1.0, 1.0)
    np.fill_diagonal(gram, -1.0)
    for k in range(v.shape[0]):
        sep = math.acos(float(gram[k].max())) if v.shape[0] > 1 else math.pi / 2
        mine = (best == k) & (cbest > math.cos(0.5 * sep))
        spread = math.acos(min(1.0, float(np.median(cbest[mine])))) if mine.any() else 0.0
        tau = min(0.4 * sep, max(3.0 * spread, math.radians(1.0)))
        label[(best == k) & (cbest > math.cos(tau))] = k
    return label


def _faces_reach_their_line(
    pi: np.ndarray, pj: np.ndarray, spacing: float, rng: np.random.Generator
) -> bool | None:
    """Whether both faces reach the intersection line of their quick planes (None: the planes
    are too close to parallel to have one).

    Quick planes from at most 20 000 points each; a face reaches the line when the 1st
    percentile of its points' distances to it is below 10 samples plus 10 % of the face's
    extent (99th percentile). A face and a background wall behind it do not.
    """
    qi = pi[rng.choice(pi.shape[0], 20000, replace=False)] if pi.shape[0] > 20000 else pi
    qj = pj[rng.choice(pj.shape[0], 20000, replace=False)] if pj.shape[0] > 20000 else pj
    ni, di = fit_plane(qi)
    nj, dj = fit_plane(qj)
    d = np.cross(ni, nj)
    if np.linalg.norm(d) < math.sin(math.radians(MIN_SEPARATION_DEG)):
        return None
    d /= np.linalg.norm(d)
    p0 = np.linalg.solve(np.vstack([ni, nj, d]), np.array([di, dj, 0.0]))
    adjacent = True
    for q in (qi, qj):
        r = q - p0
        dist = np.sqrt(np.maximum((r * r).sum(axis=1) - (r @ d) ** 2, 0.0))
        near, far = np.percentile(dist, [1.0, 99.0])
        adjacent &= bool(near < 10.0 * spacing + 0.1 * far)
    return adjacent


def _choose_faces(
    peaks: list[tuple[np.ndarray, int]],
    n: np.ndarray,
    p: np.ndarray,
    edge: str,
    spacing: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """The pair of faces that meet at the edge: (v1, v2, points of 1, points of 2, warnings).

    Candidates are pairs of strong peaks at least ``MIN_SEPARATION_DEG`` apart whose edge runs
    in the direction asked for. A pair qualifies when both faces reach their intersection line
    (1st percentile of the points' distance to it below 10 samples plus 10 % of the face's
    extent); a face and a background wall behind it do not. The best pair has the largest
    smaller face.
    """
    min_support = max(MIN_FACE_POINTS, int(0.02 * n.shape[0]))
    strong = [(v, s) for v, s in peaks if s >= min_support]
    if len(strong) < 2:
        v = peaks[0][0] if peaks else np.array([0.0, 0.0, 1.0])
        raise BadInput(
            "no edge found: the histogram of local normals has one dominant surface orientation "
            f"(normal {v[0]:+.2f}, {v[1]:+.2f}, {v[2]:+.2f}), a flat surface or two faces "
            f"nearly parallel (interior angle above {180 - MIN_SEPARATION_DEG:.0f}°); scan a "
            "straight edge between two faces meeting at 60-150°"
        )
    label = _assign(n, strong)
    rng = np.random.default_rng(12345)
    found_kinds = []
    scored = []
    for i in range(len(strong)):
        for j in range(i + 1, len(strong)):
            vi, vj = strong[i][0], strong[j][0]
            sep = math.degrees(math.acos(min(1.0, max(-1.0, float(vi @ vj)))))
            if sep < MIN_SEPARATION_DEG:
                continue
            kind = _edge_kind(np.cross(vi, vj))
            found_kinds.append(kind)
            if edge != "auto" and kind != edge:
                continue
            pi, pj = p[label == i], p[label == j]
            if min(pi.shape[0], pj.shape[0]) < MIN_FACE_POINTS:
                continue
            adjacent = _faces_reach_their_line(pi, pj, spacing, rng)
            if adjacent is None:
                continue
            scored.append((adjacent, min(pi.shape[0], pj.shape[0]), vi, vj, pi, pj))
    if not scored:
        if edge != "auto" and found_kinds:
            other = "horizontal" if edge == "vertical" else "vertical"
            raise BadInput(
                f"edge = {edge!r}, but the faces found in the scan meet along a {other} edge; "
                f"use edge = {other!r} or 'auto'"
            )
        raise BadInput(
            "no edge found: no two well-populated surface orientations at least "
            f"{MIN_SEPARATION_DEG:.0f}° apart; scan an edge with interior angle 60-150°"
        )
    scored.sort(key=lambda t: (not t[0], -t[1]))
    adjacent, _, v1, v2, p1, p2 = scored[0]
    warn = []
    if not adjacent:
        warn.append(
            "the two faces found do not reach their intersection line (no sharp edge between "
            "them in the scan?); the result may be meaningless"
        )
    return v1, v2, p1, p2, warn


def segment_faces(
    sub: np.ndarray, edge: str, spacing: float
) -> tuple[np.ndarray, np.ndarray, str, np.ndarray, np.ndarray, list[str]]:
    """Faces from the histogram of local normals: (v1, v2, kind, points 1, points 2, warnings)."""
    normals = _grid_normals(sub, NORMAL_STEP)
    nmask = np.isfinite(normals[..., 0]) & (normals[..., 2] > 0.05)
    nlist = normals[nmask]
    if nlist.shape[0] < 2 * MIN_FACE_POINTS:
        raise BadInput(
            f"points: only {nlist.shape[0]} points have all four grid neighbours; the scan is "
            "too sparse or too full of holes to estimate local normals"
        )
    peaks = _normal_peaks(nlist)
    v1, v2, p1, p2, warn = _choose_faces(peaks, nlist, sub[nmask], edge, spacing)
    kind = _edge_kind(np.cross(v1, v2))
    return v1, v2, kind, p1, p2, warn
