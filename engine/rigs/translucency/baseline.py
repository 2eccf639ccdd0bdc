"""The baseline the measured model is judged against: the best-fit homogeneous dipole.

Per laser channel, the two coefficients ``σ′s``, ``σa`` of Jensen et al. 2001's dipole
(:func:`.dipole.dipole_Rd`, the object's η) that best explain the *measured* columns — the
capture, not the truth: a lab that fits a homogeneous material to its own laser data gets
this. What is compared is what the columns hold: vertex radiosity per unit entering power,
the hat-basis average ``∫ψ_j B / ∫ψ_j`` of the exitant radiosity (the transport's and the
resampling's convention). Far from the spot (beyond ``NEAR_EDGES`` edges) the point value
``R_d(|v_j − x_k|)`` is that average; nearer, the hat average of ``R_d`` is integrated over the
vertex's fan (9 points per face).

The fit: the (spot, vertex) pairs binned by distance (log-spaced; the nearest bin starts at 0),
per bin the mean measured value against the mean predicted one *over the same pairs* (zeros
and all: unbiased for Monte Carlo noise), residuals ``log(pred/measured)`` weighted by the
bin's relative standard error (floor 5 %); a coarse grid over ``log σ′s × log σa`` then
``scipy.optimize.least_squares`` from its best point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dipole import dipole_Rd

NEAR_EDGES = 2.5
MAX_SPOTS = 32
BINS = 14
SE_FLOOR = 0.05
_Q = np.array(
    [((a + 1 / 3) / 3, (b + 1 / 3) / 3) for a in range(3) for b in range(3 - a)]
    + [((a + 2 / 3) / 3, (b + 2 / 3) / 3) for a in range(3) for b in range(3 - a) if a + b < 2]
)  # 9 centroids of the 3×3 subdivision of a triangle (barycentric u, v)


@dataclass
class _Spot:
    point: np.ndarray  # (3,)
    far_idx: np.ndarray  # vertices scored with the point value
    far_r: np.ndarray
    near_r: np.ndarray  # (P,) distances of the quadrature points of the near fans
    near_w: np.ndarray  # (P,) their weights (β·A_f/Q)
    near_owner: np.ndarray  # (P,) index into near_idx
    near_idx: np.ndarray  # vertices scored with the fan average
    near_norm: np.ndarray  # A_fan / 3 of those
    measured: np.ndarray  # (V, 3)


def _spots(vertices, faces, fan_area, columns, edge) -> list[_Spot]:
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    bu, bv = _Q[:, 0], _Q[:, 1]
    lam = np.stack([1 - bu - bv, bu, bv], axis=1)  # (Q, 3)
    qpts = np.einsum("qa,fad->fqd", lam, tri)  # (F, Q, 3)
    vf: list[list[int]] = [[] for _ in range(len(vertices))]
    for fi, fa in enumerate(faces):
        for a, j in enumerate(fa):
            vf[j].append(fi * 3 + a)
    out = []
    for point, col in columns:
        p = np.asarray(point, float)
        r = np.linalg.norm(vertices - p, axis=1)
        near = np.flatnonzero(r <= NEAR_EDGES * edge)
        far = np.flatnonzero(r > NEAR_EDGES * edge)
        pr, pw, po = [], [], []
        for n, j in enumerate(near):
            fa = np.asarray(vf[j], np.int64)
            f, a = fa // 3, fa % 3
            pr.append(np.linalg.norm(qpts[f] - p, axis=-1).ravel())
            pw.append((lam[:, a].T * (area[f] / len(_Q))[:, None]).ravel())
            po.append(np.full(len(f) * len(_Q), n))
        out.append(
            _Spot(
                p,
                far,
                r[far],
                np.concatenate(pr) if pr else np.zeros(0),
                np.concatenate(pw) if pw else np.zeros(0),
                np.concatenate(po) if po else np.zeros(0, np.int64),
                near,
                fan_area[near] / 3.0,
                np.asarray(col, float),
            )
        )
    return out


class _Pairs:
    """All spots' scoring at once: point values far, fan averages near, in one flat array
    (spot-major, ``S·V``)."""

    def __init__(self, spots: list[_Spot], n_vertices: int):
        off = np.arange(len(spots)) * n_vertices
        self.size = len(spots) * n_vertices
        self.far_at = np.concatenate([o + s.far_idx for o, s in zip(off, spots, strict=True)])
        self.far_r = np.concatenate([s.far_r for s in spots])
        near_at = [o + s.near_idx for o, s in zip(off, spots, strict=True)]
        starts = np.cumsum([0] + [len(x) for x in near_at])[:-1]
        self.near_at = np.concatenate(near_at)
        self.near_norm = np.concatenate([s.near_norm for s in spots])
        self.near_owner = np.concatenate(
            [st + s.near_owner for st, s in zip(starts, spots, strict=True)]
        ).astype(np.int64)
        self.near_r = np.concatenate([s.near_r for s in spots])
        self.near_w = np.concatenate([s.near_w for s in spots])

    def predict(self, sp: float, sa: float, eta: float) -> np.ndarray:
        pred = np.zeros(self.size)
        pred[self.far_at] = dipole_Rd(self.far_r, sp, sa, eta)
        acc = np.bincount(
            self.near_owner, self.near_w * dipole_Rd(self.near_r, sp, sa, eta),
            minlength=len(self.near_at),
        )  # fmt: skip
        pred[self.near_at] = acc / self.near_norm
        return pred


def fit_dipole(
    vertices: np.ndarray,
    faces: np.ndarray,
    fan_area: np.ndarray,
    columns: list[tuple[np.ndarray, np.ndarray]],
    eta: float,
    objective: str = "energy",
) -> dict:
    """The best-fit homogeneous dipole to measured ``columns`` [(spot point (3,), column
    (V, 3) per unit entering power, NaN unseen)] (module docstring). Returns
    ``sigma_s_prime_per_mm``, ``sigma_a_per_mm`` (3 each), ``eta``, ``spots_used``, the binned
    curves ``r_mm``, ``measured``, ``dipole`` (bins × 3, NaN where a bin is empty) and the
    weighted RMS of the log residuals per channel (``log_rms``)."""
    from scipy.optimize import least_squares

    from .stages import median_edge_mm

    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    if len(columns) > MAX_SPOTS:
        pick = np.unique(np.linspace(0, len(columns) - 1, MAX_SPOTS).round().astype(int))
        columns = [columns[i] for i in pick]
    edge = median_edge_mm(vertices, faces)
    spots = _spots(vertices, faces, np.asarray(fan_area, float), columns, edge)
    nv = len(vertices)
    r_all = np.concatenate([np.linalg.norm(vertices - s.point, axis=1) for s in spots])
    edges = np.concatenate([[0.0], np.geomspace(0.5 * edge, max(r_all.max(), edge) * 1.001, BINS)])
    centres = 0.5 * (edges[1:] + edges[:-1])
    bin_of = np.clip(np.digitize(r_all, edges) - 1, 0, BINS - 1)
    meas_all = np.concatenate([s.measured for s in spots])  # (S·V, 3)
    pairs = _Pairs(spots, nv)
    area = np.tile(np.asarray(fan_area, float) / 3.0, len(spots))  # the hat's area per pair

    sp_out, sa_out, log_rms = [], [], []
    meas_curve = np.full((BINS, 3), np.nan)
    dip_curve = np.full((BINS, 3), np.nan)
    for c in range(3):
        ok = np.isfinite(meas_all[:, c])
        b = bin_of[ok]
        y = meas_all[ok, c]
        cnt = np.bincount(b, minlength=BINS).astype(float)
        s1 = np.bincount(b, y, minlength=BINS)
        s2 = np.bincount(b, y * y, minlength=BINS)
        mean = np.where(cnt > 0, s1 / np.maximum(cnt, 1), 0.0)
        var = np.where(cnt > 1, (s2 - cnt * mean**2) / np.maximum(cnt - 1, 1), 0.0)
        se = np.sqrt(np.maximum(var, 0) / np.maximum(cnt, 1)) / np.maximum(mean, 1e-300)
        use = (cnt >= 5) & (mean > 0)
        if use.sum() < 3:
            raise ValueError(f"dipole fit: channel {c}: fewer than 3 distance bins with data")
        wgt = 1.0 / np.sqrt(se[use] ** 2 + SE_FLOOR**2)
        meas_curve[use, c] = mean[use]

        a_ok = area[ok]
        e_meas = np.bincount(b, y * a_ok, minlength=BINS)
        e_tot = max(float(e_meas.sum()), 1e-300)

        def residual(
            theta,
            ok=ok,
            b=b,
            cnt=cnt,
            use=use,
            wgt=wgt,
            mean=mean,
            a_ok=a_ok,
            e_meas=e_meas,
            e_tot=e_tot,
        ):
            sp, sa = np.exp(theta)
            pred = pairs.predict(sp, sa, eta)[ok]
            if objective == "energy":
                return (np.bincount(b, pred * a_ok, minlength=BINS) - e_meas) / e_tot
            pm = np.bincount(b, pred, minlength=BINS) / np.maximum(cnt, 1)
            return wgt * (np.log(np.maximum(pm[use], 1e-300)) - np.log(mean[use]))

        grid = [
            (np.log(sp), np.log(sa))
            for sp in np.geomspace(0.05, 30.0, 12)
            for sa in np.geomspace(1e-4, 3.0, 12)
        ]
        costs = [float(np.sum(residual(np.array(g)) ** 2)) for g in grid]
        start = np.array(grid[int(np.argmin(costs))])
        sol = least_squares(
            residual, start, bounds=([np.log(1e-3), np.log(1e-6)], [np.log(1e3), np.log(1e2)])
        )
        sp, sa = np.exp(sol.x)
        sp_out.append(float(sp))
        sa_out.append(float(sa))
        pred = pairs.predict(sp, sa, eta)[ok]
        pm = np.bincount(b, pred, minlength=BINS) / np.maximum(cnt, 1)
        dip_curve[use, c] = pm[use]
        log_rms.append(float(np.sqrt(np.mean(np.log(pm[use] / mean[use]) ** 2))))
    return {
        "sigma_s_prime_per_mm": sp_out,
        "sigma_a_per_mm": sa_out,
        "eta": float(eta),
        "spots_used": len(spots),
        "r_mm": centres.tolist(),
        "measured": _nan_to_none(meas_curve),
        "dipole": _nan_to_none(dip_curve),
        "log_rms": log_rms,
    }


def _nan_to_none(a: np.ndarray) -> list:
    return [[None if not np.isfinite(x) else float(x) for x in row] for row in a]
