"""The measured path of thesis §7.5–7.7: the hierarchical model from laser impulse responses.

Input (what ``capture.py`` produces, §7.6.1):

- ``responses`` {k: (V, 3)}: for a laser spot whose nearest vertex is ``k``, the measured
  radiosity at every vertex per unit *entering* power (1/mm², hat-basis vertex values, the
  convention of ``transport.impulse_response`` divided by the entry transmittance), NaN where
  no camera saw the vertex. Row k of the area-normalised matrix R (R_kj ≈ R_d(v_k, v_j)).
- ``spot_patches`` {k: (point_mm (3,), texel_idx (n,), values (n, 3))} (optional): the laser
  spot's sub-texel surface point and the radiosity per unit entering power at the extended
  texels (indices into ``prep.ext_*``) of its 8×8 neighbourhood (§7.7.1).
- ``far_texels`` {k: (texel_idx (n,), values (n, 3))} (optional): texels far from spot k that
  were visible and smoothly lit, for the modulation texture T_ρ (§7.6.3).

Convention (one with ``synthetic.py``): F_kj = A_k / 3 · R_kj, row = input vertex k, column
= output vertex j, F⁰ = F with zero diagonal; R (the area-normalised F) is the symmetric
matrix (reciprocity) — the thesis symmetrises F itself, which is the same on its equal-area
mesh. All interpolation is done on R.

Global term (§7.6.2), in the order of the thesis, on log Y and the chromaticity (u′, v′) of
CIE 1976 (the thesis' "YU′V′"; RGB → XYZ by the Rec. 709/D65 primaries, a choice: the laser
primaries 635/532/476 nm are close to them):

1. symmetrise (NaN-aware: the mean where both (k, j) and (j, k) are observed, the one where
   only one is) — this alone fills most of an unlit column from the lit ones;
2. within-column fill of the lit columns: the Perona–Malik-like iteration
   F_r ← F_r + α(1 − c_r) Σ_n ψ((F_n − F_r)/e_nr, σ) over the one-ring with observations fixed
   (c = 1) and missing entries free (c = 0); ψ least squares (2x/σ², with α normalised per
   vertex, i.e. a Jacobi step towards the 1/e-weighted neighbour mean, to convergence) then a
   few median steps (ψ = sign, decreasing step) — started from a front-propagation fill so
   that large unseen areas converge in few iterations;
3. symmetrise; far interpolation of the entries still missing (both vertices unlit) from the
   one-ring of the unlit input vertex c (F_{k,c} ≈ F_{k,n}), same iteration;
4. diagonal interpolation: F_cc from the diagonal of the one-ring F_nn; close points (the
   one-ring of c) blended 50/50 in log space between the far value and the distance-weighted
   average of the diagonal neighbours' own one-ring responses at the same distance;
5. symmetrise; back to RGB; F = A/3 · R, zero diagonal, sparse by the per-output energy
   threshold (§7.8.2, :func:`sparse_F0`).

Modulation texture (§7.6.3): T_ρ(t) = Σ_k t_k(t) / Σ_k t_int,k(t) over the far texels
(the ratio weighted by the interpolated value t_int = Σ_ν β_ν R_kν), 1 where never seen;
``T_vertex`` = T_ρ at the core texel nearest each vertex, so vertex radiosity is unchanged.

Local term (§7.7): per spot m(d) = c₁ e^{α₁ d} + c₂ e^{α₂ d} (α shared by the channels,
c per channel) by the thesis' three steps (α₁, c₁ in log space on d > ξ₁; α₂, c₂ on the
residual at d < ξ₂; then c₁, c₂ by linear least squares on all points); the correction
texture C = data / m(d) on the patch texels. Deviation (documented): parameters are carried
to every core texel by a Gaussian-weighted mean of the nearest spots in 3D (not the atlas
vector filtering of §7.7.2 — 3D needs no cross-chart links); C is the geometric mean over the
spots covering a texel (clamped to [1/2, 2], 1 where uncovered). The texel-to-texel response
is C(o) ∫_{S(s)} m_o(|x_o − y|) dy (3×3 supersampled); the blending weights and the kernels
corrected by the global part come from ``hierarchy.fit_blending_weights`` and
``hierarchy.corrected_kernels``. Without ``spot_patches`` m(d) is fitted to each response's
vertex values near its spot (coarser).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ...errors import BadInput
from .hierarchy import (
    HierarchicalBSSRDF,
    assemble,
)
from .mesh_prep import PreparedMesh

# Rec. 709 / sRGB primaries, D65 (linear RGB -> XYZ)
RGB_TO_XYZ = np.array(
    [[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]
)
XYZ_TO_RGB = np.linalg.inv(RGB_TO_XYZ)


# --------------------------------------------------------------------------- colour space
def rgb_to_log_yuv(rgb: np.ndarray, floor: float) -> np.ndarray:
    """(..., 3) linear RGB → (..., 3) (log Y, u′, v′) (CIE 1976 UCS); RGB floored at ``floor``."""
    xyz = np.maximum(rgb, floor) @ RGB_TO_XYZ.T
    den = xyz[..., 0] + 15.0 * xyz[..., 1] + 3.0 * xyz[..., 2]
    return np.stack(
        [np.log(xyz[..., 1]), 4.0 * xyz[..., 0] / den, 9.0 * xyz[..., 1] / den], axis=-1
    )


def log_yuv_to_rgb(lyuv: np.ndarray) -> np.ndarray:
    y = np.exp(lyuv[..., 0])
    u, v = lyuv[..., 1], np.maximum(lyuv[..., 2], 1e-9)
    x = y * 9.0 * u / (4.0 * v)
    z = y * (12.0 - 3.0 * u - 20.0 * v) / (4.0 * v)
    return np.stack([x, y, z], axis=-1) @ XYZ_TO_RGB.T


# --------------------------------------------------------------------------- mesh graph
@dataclass(frozen=True)
class MeshGraph:
    """One-ring graph: ``W`` (V, V) CSR of 1/e_nr (edge lengths e in mm), ``edges`` (E, 2),
    ``edge_len`` (E,)."""

    W: sp.csr_matrix
    edges: np.ndarray
    edge_len: np.ndarray

    @classmethod
    def build(cls, vertices: np.ndarray, faces: np.ndarray) -> MeshGraph:
        e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        e = np.unique(np.sort(e, axis=1), axis=0)
        ln = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
        v = len(vertices)
        w = sp.coo_matrix(
            (np.concatenate([1 / ln, 1 / ln]), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])),
            shape=(v, v),
        ).tocsr()
        return cls(w, e, ln)

    @property
    def mean_normalised(self) -> sp.csr_matrix:
        """Row-normalised W: (W x)_r = the 1/e-weighted one-ring mean (the LS Jacobi step)."""
        d = np.asarray(self.W.sum(axis=1)).ravel()
        return sp.diags(1.0 / d) @ self.W


def _fill(
    x: np.ndarray,
    known: np.ndarray,
    graph: MeshGraph,
    axis: int,
    n_ls: int,
    n_median: int,
    tol: float = 1e-5,
) -> tuple[np.ndarray, dict]:
    """The §7.6.2 iteration on ``x`` (A, B, C) along ``axis`` (0 or 1: which index is the mesh
    vertex), entries with ``known`` (A, B) fixed (c = 1), the others free (c = 0).

    Front propagation first (each free entry next to a known one takes the 1/e-weighted mean of
    its known neighbours, repeated), then ``n_ls`` least-squares (Jacobi) steps until the
    largest change is below ``tol``, then ``n_median`` steps of ψ = sign with the step falling
    from a tenth of the mean absolute neighbour difference to zero."""
    x = np.where(known[..., None], x, 0.0)
    k = known.copy()
    free = ~known
    if not free.any():
        return x, {"front": 0, "ls": 0, "median": 0}
    wn = graph.mean_normalised
    W = graph.W

    def apply(m, arr):  # m (V, V) acting on the vertex axis of arr (A, B, ...)
        if axis == 0:
            return (m @ arr.reshape(arr.shape[0], -1)).reshape(arr.shape)
        a = np.moveaxis(arr, 1, 0)
        out = (m @ a.reshape(a.shape[0], -1)).reshape(a.shape)
        return np.moveaxis(out, 0, 1)

    fronts = 0
    while True:
        kf = k.astype(float)
        cnt = apply(W, kf)
        grow = (~k) & (cnt > 0)
        if not grow.any():
            break
        s = apply(W, x * kf[..., None])
        x[grow] = s[grow] / cnt[grow][:, None]
        k = k | grow
        fronts += 1
    n_it = 0
    while n_it < n_ls:
        n_it += 1
        new = apply(wn, x)
        change = np.abs(new[free] - x[free]).max() if free.any() else 0.0
        x[free] = new[free]
        if change < tol:
            break
    # median steps: ψ = sign (the edge length does not change a sign)
    e0, e1 = (graph.edges[:, 0], graph.edges[:, 1])
    if n_median > 0:
        xa = np.moveaxis(x, axis, 0)
        fa = np.moveaxis(free, axis, 0)
        diff = np.abs(xa[e1] - xa[e0]).mean(axis=(0, 1))
        nv, ne = xa.shape[0], len(e0)
        deg = np.bincount(np.r_[e0, e1], minlength=nv).astype(float)
        inc = sp.csr_matrix(
            (
                np.r_[np.ones(ne), -np.ones(ne)],
                (np.r_[e0, e1], np.r_[np.arange(ne), np.arange(ne)]),
            ),
            shape=(nv, ne),
        )  # vertex r gets +sign(x_b − x_a) as a, −sign as b
        shp = xa.shape
        for t in range(n_median):
            step = 0.1 * diff * (1.0 - t / n_median)
            sg = np.sign(xa[e1] - xa[e0]).reshape(ne, -1)  # (E, B·C)
            acc = (inc @ sg).reshape(shp)
            upd = step * acc / deg[:, None, None]
            xa = np.where(fa[..., None], xa + upd, xa)
        x = np.moveaxis(xa, 0, axis)
    return x, {"front": fronts, "ls": n_it, "median": n_median}


def _symmetrise(x: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """NaN-aware ½(F + Fᵀ) on (V, V, C) with a (V, V) mask."""
    kt = known.T
    xt = np.swapaxes(x, 0, 1)
    both = known & kt
    out = np.where(both[..., None], 0.5 * (x + xt), np.where(known[..., None], x, xt))
    k = known | kt
    out = np.where(k[..., None], out, 0.0)
    return out, k


# --------------------------------------------------------------------------- global term
def interpolate_R(
    prep: PreparedMesh,
    responses: dict[int, np.ndarray],
    *,
    n_ls: int = 400,
    n_median: int = 20,
    close_sigma_edges: float = 0.25,
    close_blend: float = 1.0,
    trend: SpotProfiles | None = None,
) -> tuple[np.ndarray, dict]:
    """The complete symmetric area-normalised matrix R (V, V, 3) (R_kj ≈ R_d(v_k, v_j), 1/mm²)
    from the measured rows, by §7.6.2 (see the module docstring). With ``trend`` (the spots'
    radial profiles) every step works on the residual x − T, T_ck the symmetrised log profile
    of c at distance |v_c − v_k| (:func:`trend_matrix`), and T is added back at the end: the
    filters then fill a smooth residual instead of a function that falls off by decades."""
    v = prep.n_vertices
    if not responses:
        raise BadInput("measured translucency: no responses (no laser spot was seen)")
    raw = np.full((v, v, 3), np.nan)
    for k, r in responses.items():
        r = np.asarray(r, float)
        if not (0 <= int(k) < v) or r.shape != (v, 3):
            raise BadInput(
                f"measured translucency: response {k!r}: shape {r.shape}, expected a vertex "
                f"index in 0..{v - 1} and ({v}, 3)"
            )
        raw[int(k)] = r
    lit = np.zeros(v, bool)
    lit[list(map(int, responses))] = True
    known = np.isfinite(raw).all(axis=2)
    peak = np.nanmax(np.where(known[..., None], raw, np.nan))
    floor = 1e-9 * peak
    x = np.where(known[..., None], rgb_to_log_yuv(np.nan_to_num(raw), floor), 0.0)
    tm = None
    if trend is not None:
        tm, spot_rows = trend_matrix(prep, trend, floor)
        base = tm.copy()
        for k, row in spot_rows.items():
            base[k] = row
        x = np.where(known[..., None], x - base, 0.0)
        del base
    graph = MeshGraph.build(prep.vertices, prep.faces)
    info: dict = {
        "lit_columns": int(lit.sum()),
        "observed_fraction_raw": float(known.mean()),
    }
    # 1. symmetrise
    x, known = _symmetrise(x, known)
    info["observed_fraction_symmetrised"] = float(known.mean())
    # 2. within-column fill of the lit columns (mesh index = the output vertex, axis 1)
    rows = np.nonzero(lit)[0]
    xr, it = _fill(x[rows], known[rows], graph, 1, n_ls, n_median)
    x[rows] = xr
    known[rows] = True
    info["within_column"] = it
    # 3. symmetrise, far interpolation over the input vertex (axis 0) for the unlit rows
    x, known = _symmetrise(x, known)
    if not known.all():
        xf, it = _fill(x, known, graph, 0, n_ls, 0)
        info["far"] = it
        # 4. diagonal and close points of the unlit vertices
        un = np.nonzero(~lit)[0]
        dg = np.arange(v)
        diag = x[dg, dg][None]  # (1, V, 3): the diagonal as one "column" over the mesh
        dk = lit[None].copy()
        dfill, _ = _fill(diag, dk, graph, 1, n_ls, 0)
        xf[un, un] = dfill[0, un]
        # close points: (c, j) for j in the one-ring of an unlit c, still unknown
        e, ln = graph.edges, graph.edge_len
        s = close_sigma_edges * ln.mean()
        pairs = np.concatenate([e, e[:, ::-1]])
        plen = np.r_[ln, ln]
        need = ~known[pairs[:, 0], pairs[:, 1]]
        # diagonal neighbours' one-ring responses (measured ones only): pairs (n, m) with
        # n in the one-ring of c, weighted by how close e_nm is to e_cj
        src = known[pairs[:, 0], pairs[:, 1]]
        src_val = xf[pairs[:, 0], pairs[:, 1]]  # (2E, 3)
        by_first = sp.csr_matrix(
            (src.astype(float), (pairs[:, 0], np.arange(len(pairs)))),
            shape=(v, len(pairs)),
        )
        adj = (graph.W > 0).astype(float).tocsr()
        reach = (adj @ by_first).tocsr()  # (c, pair p): p starts in the one-ring of c
        for p in np.nonzero(need)[0]:
            c, j, d = pairs[p, 0], pairs[p, 1], plen[p]
            sel = reach.indices[reach.indptr[c] : reach.indptr[c + 1]]
            sel = sel[pairs[sel, 1] != c]
            if not len(sel):
                continue
            wgt = np.exp(-0.5 * ((plen[sel] - d) / s) ** 2) + 1e-12
            dval = (wgt[:, None] * src_val[sel]).sum(0) / wgt.sum()
            xf[c, j] = (1.0 - close_blend) * xf[c, j] + close_blend * dval
        info["close_pairs"] = int(need.sum())
        x, known = _symmetrise(xf, np.ones_like(known))
    if tm is not None:
        x = x + tm
        info["trend"] = {"spots": len(trend.keys), "spot_spacing_mm": float(trend.spacing)}
    r = log_yuv_to_rgb(x)
    return np.maximum(r, 0.0), info


def sparse_F0(
    F: np.ndarray, drop_fraction: float = 1e-3
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """CSR (over the input vertex) of a dense F (V_in, V_out, 3) with its diagonal set to zero
    and, per output vertex and channel, the smallest entries dropped while their sum stays
    below ``drop_fraction`` of that output's total (§7.8.2, the synthetic path's rule)."""
    v = F.shape[0]
    f = np.array(F, np.float64)
    f[np.arange(v), np.arange(v)] = 0.0
    ft = np.swapaxes(f, 0, 1)  # (out j, in i, 3)
    tot = ft.sum(axis=1)  # (V, 3)
    keep = np.zeros((v, v), bool)
    for c in range(3):
        srt = np.sort(ft[:, :, c], axis=1)
        cum = np.cumsum(srt, axis=1)
        n_drop = (cum < drop_fraction * tot[:, c : c + 1]).sum(axis=1)
        thr = srt[np.arange(v), np.maximum(n_drop - 1, 0)]
        keep |= (ft[:, :, c] > thr[:, None]) | (n_drop[:, None] == 0)
    keep[np.arange(v), np.arange(v)] = False
    keep_in = keep.T  # (in i, out j)
    i, j = np.nonzero(keep_in)
    data = f[i, j].astype(np.float32)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(i, minlength=v))]).astype(np.int64)
    kept = f[i, j].sum(axis=0)
    info = {
        "nnz": int(len(i)),
        "density": float(len(i) / v**2),
        "dropped_energy_fraction": (1.0 - kept / np.maximum(tot.sum(0), 1e-300)).tolist(),
        "drop_fraction": float(drop_fraction),
    }
    return indptr, j.astype(np.int64), data, info


def modulation_texture(
    prep: PreparedMesh,
    R: np.ndarray,
    far_texels: dict[int, tuple[np.ndarray, np.ndarray]] | None,
    far_mm: float = 0.0,
    clamp: tuple[float, float] = (0.2, 5.0),
) -> tuple[np.ndarray, np.ndarray]:
    """T_ρ (Nc, 3) and T_vertex (V, 3) by §7.6.3 (module docstring); ones without data."""
    from scipy.spatial import cKDTree

    nc, nv = prep.n_core, prep.n_vertices
    num = np.zeros((nc, 3))
    den = np.zeros((nc, 3))
    fv = prep.ext_vertices
    for k, (idx, val) in (far_texels or {}).items():
        idx = np.asarray(idx, np.int64)
        val = np.asarray(val, float)
        ok = (idx < nc) & np.isfinite(val).all(axis=1)
        if far_mm > 0:
            ok &= np.linalg.norm(prep.ext_point[idx] - prep.vertices[int(k)], axis=1) >= far_mm
        idx, val = idx[ok], val[ok]
        t_int = np.einsum("na,nac->nc", prep.ext_bary[idx], R[int(k)][fv[idx]])
        np.add.at(num, idx, val)
        np.add.at(den, idx, t_int)
    t = np.where(den > 0, num / np.where(den > 0, den, 1.0), 1.0)
    t = np.clip(t, *clamp)
    _, vt = cKDTree(prep.ext_point[:nc]).query(prep.vertices)
    return t, t[vt].copy() if nv else np.ones((0, 3))


# --------------------------------------------------------------------------- local term
@dataclass(frozen=True)
class TwoExp:
    """m(d) = c1 e^{a1 d} + c2 e^{a2 d}; ``c1``, ``c2`` (3,), ``a1``, ``a2`` scalars (1/mm)."""

    c1: np.ndarray
    a1: float
    c2: np.ndarray
    a2: float

    def __call__(self, d: np.ndarray) -> np.ndarray:
        d = np.asarray(d, float)[..., None]
        return self.c1 * np.exp(self.a1 * d) + self.c2 * np.exp(self.a2 * d)


def fit_two_exponentials(
    d: np.ndarray, values: np.ndarray, xi1: float = 3.0, xi2: float = 1.0
) -> TwoExp:
    """The three-step fit of §7.7.1 to (n,) distances and (n, 3) values (thesis ξ₁ = 3 mm,
    ξ₂ = 1 mm; each set is widened to at least 4 points when the patch is too small)."""
    d = np.asarray(d, float)
    y = np.asarray(values, float)
    ok = np.isfinite(y).all(axis=1) & (y > 0).all(axis=1)
    d, y = d[ok], y[ok]
    if len(d) < 4:
        raise BadInput(f"measured translucency: {len(d)} valid texels near a spot: need >= 4")
    ds = np.sort(d)
    far = d > min(xi1, ds[-4] - 1e-9)
    near = d < max(xi2, ds[3] + 1e-9)

    def shared_slope(dd, ly):  # ly (n, 3): log y = log c_ch + a d, a shared
        n = len(dd)
        a = np.zeros((3 * n, 4))
        a[:, 0] = np.tile(dd, 3)
        for c in range(3):
            a[c * n : (c + 1) * n, 1 + c] = 1.0
        sol, *_ = np.linalg.lstsq(a, ly.T.ravel(), rcond=None)
        if not sol[0] <= 0.0:  # a falloff: a rising (or undetermined) slope is clamped to 0,
            sol[0] = 0.0  # the intercepts then the least squares with it (one constraint)
            sol[1:] = ly.mean(axis=0)
        return sol[0], np.exp(np.clip(sol[1:], -700.0, 700.0))

    a1, c1 = shared_slope(d[far], np.log(y[far]))
    a1 = min(a1, -1e-6)
    res = y - c1 * np.exp(a1 * d)[:, None]
    ok2 = near & (res > 0).all(axis=1)
    if ok2.sum() >= 2 and np.ptp(d[ok2]) > 1e-9:
        a2, c2 = shared_slope(d[ok2], np.log(res[ok2]))
        a2 = min(a2, 4.0 * a1)  # the near term decays faster than the far one
    else:
        a2, c2 = 4.0 * a1, np.zeros(3)
    basis = np.stack([np.exp(a1 * d), np.exp(a2 * d)], 1)
    for c in range(3):
        sol, *_ = np.linalg.lstsq(basis, y[:, c], rcond=None)
        if (sol >= 0).all():
            c1[c], c2[c] = sol
        else:  # keep the non-negative one-term fit
            c1[c] = max((basis[:, 0] @ y[:, c]) / (basis[:, 0] @ basis[:, 0]), 0.0)
            c2[c] = 0.0
    return TwoExp(np.asarray(c1, float), float(a1), np.asarray(c2, float), float(a2))


def _spot_fits(prep, responses, spot_patches, xi1, xi2):
    fits, points, corr = {}, {}, []
    if spot_patches:
        for k, (pt, idx, val) in spot_patches.items():
            pt = np.asarray(pt, float)
            idx = np.asarray(idx, np.int64)
            val = np.asarray(val, float)
            d = np.linalg.norm(prep.ext_point[idx] - pt, axis=1)
            try:
                m = fit_two_exponentials(d, val, xi1, xi2)
            except BadInput:  # too few texels lit in every channel (a dark spot): no m(d)
                continue
            fits[int(k)], points[int(k)] = m, pt
            ok = np.isfinite(val).all(axis=1) & (val > 0).all(axis=1)
            corr.append((idx[ok], val[ok] / np.maximum(m(d[ok]), 1e-300)))
    else:  # from the vertex responses around the spot
        v = prep.vertices
        for k, r in responses.items():
            d = np.linalg.norm(v - v[int(k)], axis=1)
            sel = (d < 6.0 * prep.texel_mm + 1e-9) | (np.argsort(np.argsort(d)) < 8)
            try:
                fits[int(k)] = fit_two_exponentials(d[sel], np.asarray(r, float)[sel], xi1, xi2)
            except BadInput:
                continue
            points[int(k)] = v[int(k)]
    return fits, points, corr


def _correction_texture(
    n_core: int, corrections: list[tuple[np.ndarray, np.ndarray]], clamp: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """C (Nc, 3): the geometric mean over the spots covering each core texel of the clamped
    data / fit ratios (1 where uncovered), and the number of spots covering each texel."""
    logc = np.zeros((n_core, 3))
    cnt = np.zeros(n_core)
    for idx, c in corrections:
        core = idx < n_core
        np.add.at(logc, idx[core], np.log(np.clip(c[core], *clamp)))
        np.add.at(cnt, idx[core], 1.0)
    return np.exp(logc / np.maximum(cnt, 1)[:, None]), cnt


def local_response(
    prep: PreparedMesh,
    fits: dict[int, TwoExp],
    points: dict[int, np.ndarray],
    corrections: list[tuple[np.ndarray, np.ndarray]],
    n_nearest: int = 4,
    supersample: int = 3,
    clamp: tuple[float, float] = (0.5, 2.0),
):
    """``(o, s) -> (P, 3)``: C(o) ∫_{S(s)} m_o(|x_o − y|) dy with m_o the Gaussian-weighted
    mean of the nearest spots' parameters (module docstring)."""
    from scipy.spatial import cKDTree

    from .synthetic import footprint_integrator

    keys = list(fits)
    pts = np.array([points[k] for k in keys])
    par = np.array([np.r_[fits[k].c1, fits[k].c2, fits[k].a1, fits[k].a2] for k in keys])  # (S, 8)
    nn = min(n_nearest, len(keys))
    tree = cKDTree(pts)
    dd, ii = tree.query(prep.ext_point[: prep.n_core], k=nn)
    dd, ii = dd.reshape(len(dd), -1), ii.reshape(len(ii), -1)
    spacing = np.median(tree.query(pts, k=2)[0][:, 1]) if len(keys) > 1 else 1.0
    wgt = np.exp(-0.5 * (dd / max(spacing, 1e-9)) ** 2) + 1e-30
    p_o = (wgt[..., None] * par[ii]).sum(1) / wgt.sum(1, keepdims=True)  # (Nc, 8)
    C, cnt = _correction_texture(prep.n_core, corrections, clamp)
    integrate = footprint_integrator(prep, supersample)

    def response(o: np.ndarray, s: np.ndarray) -> np.ndarray:
        q = p_o[o]

        def m_o(r):
            r = r[:, None]
            return q[:, 0:3] * np.exp(q[:, 6:7] * r) + q[:, 3:6] * np.exp(q[:, 7:8] * r)

        return integrate(o, s, m_o) * C[o]

    return response, {"spots": len(keys), "corrected_texels": int((cnt > 0).sum())}


# --------------------------------------------------------------------------- spot profiles
@dataclass(frozen=True)
class SpotProfiles:
    """Radial profiles of the measured responses about their sub-vertex spot points.

    ``points`` (S, 3) mm, ``keys`` (S,) the spots' vertex indices, ``grid`` (G,) mm,
    ``log_values`` (S, G, 3) log radiosity per unit entering power (1/mm²), ``spacing`` the
    median distance between neighbouring spots (mm). Built by :func:`spot_profiles`.
    """

    keys: np.ndarray
    points: np.ndarray
    grid: np.ndarray
    log_values: np.ndarray
    spacing: float

    def at(self, query: np.ndarray, n_nearest: int = 4) -> np.ndarray:
        """(Q, G, 3) log profiles carried to ``query`` points (Q, 3): the Gaussian-weighted
        mean (σ = half the spot spacing, in log space) of the nearest spots' profiles."""
        from scipy.spatial import cKDTree

        nn = min(n_nearest, len(self.keys))
        d, i = cKDTree(self.points).query(np.asarray(query, float), k=nn)
        d, i = d.reshape(len(d), -1), i.reshape(len(i), -1)
        w = np.exp(-0.5 * (d / max(0.5 * self.spacing, 1e-9)) ** 2) + 1e-30
        w /= w.sum(1, keepdims=True)
        return np.einsum("qn,qngc->qgc", w, self.log_values[i])

    def evaluate(self, table: np.ndarray, rows, d: np.ndarray) -> np.ndarray:
        """(Q, 3) values of the log profiles ``table[rows]`` ((R, G, 3) indexed by ``rows``
        (Q,), or ``None`` for a (Q, G, 3) table) at distances ``d`` (Q,), linear in log."""
        g = self.grid
        t = np.clip(np.asarray(d, float), g[0], g[-1])
        j = np.clip(np.searchsorted(g, t) - 1, 0, len(g) - 2)
        f = ((t - g[j]) / (g[j + 1] - g[j]))[:, None]
        q = np.arange(len(t)) if rows is None else np.asarray(rows)
        return np.exp((1 - f) * table[q, j] + f * table[q, j + 1])


def spot_profiles(
    prep: PreparedMesh,
    responses: dict[int, np.ndarray],
    spot_patches: dict | None,
    fits: dict[int, TwoExp],
    r_max: float,
    step: float | None = None,
) -> SpotProfiles:
    """The radial profile of every spot (§7.7.1, fig. 7.10 right, non-parametric).

    Data per spot: its patch texels (3D distance to the sub-texel spot point) and its
    response's vertex values (distance to the same point; the vertex itself where no patch
    gives the point). Per grid distance g the profile is the Gaussian-kernel mean of the
    values (bandwidth max(½ texel, 0.1 g)) — the radial average, taken linearly, then in log.
    Below the nearest datum the profile is held at its value there (m(d) extrapolated to d = 0
    can exceed any datum many times); beyond the last datum the spot's two-exponential m(d)
    gives the shape, scaled to meet the data (the thesis: "we can interpolate them using
    m(d)"); interior gaps are linear in log."""
    tex = prep.texel_mm
    step = 0.25 * tex if step is None else step
    grid = np.arange(0.0, r_max + step, step)
    keys = np.array(sorted(int(k) for k in responses), np.int64)
    pts = np.empty((len(keys), 3))
    logs = np.empty((len(keys), len(grid), 3))
    h = np.maximum(0.5 * tex, 0.1 * grid)
    for n, k in enumerate(keys):
        r = np.asarray(responses[k], float)
        if spot_patches and k in spot_patches:
            pt, idx, val = spot_patches[k]
            pt = np.asarray(pt, float)
            dp = np.linalg.norm(prep.ext_point[np.asarray(idx, np.int64)] - pt, axis=1)
            vp = np.asarray(val, float)
        else:
            pt = prep.vertices[k]
            dp, vp = np.zeros(0), np.zeros((0, 3))
        dv = np.linalg.norm(prep.vertices - pt, axis=1)
        d = np.r_[dp, dv]
        y = np.concatenate([vp, r])
        ok = np.isfinite(y).all(axis=1) & (d <= r_max + 3 * h[-1])
        d, y = d[ok], y[ok]
        pts[n] = pt
        m = fits.get(int(k))
        model = np.log(np.maximum(m(grid), 1e-300)) if m is not None else None
        if len(d) == 0:
            logs[n] = model if model is not None else np.log(1e-300)
            continue
        w = np.exp(-0.5 * ((d[None] - grid[:, None]) / h[:, None]) ** 2)  # (G, n)
        sw = w.sum(1)
        mean = (w @ y) / np.maximum(sw, 1e-300)[:, None]
        reach = (sw > 0.05) & (mean > 0).all(axis=1) & (grid >= d.min())
        prof = np.log(np.where(reach[:, None], np.maximum(mean, 1e-300), 1.0))
        if model is not None and reach.any():
            # shape from m(d) where the data do not reach, joined at the nearest reached point
            first, last = np.flatnonzero(reach)[[0, -1]]
            prof[:first] = prof[first]
            prof[last + 1 :] = model[last + 1 :] + (prof[last] - model[last])
            gaps = ~reach
            gaps[:first] = gaps[last + 1 :] = False
            if gaps.any():  # interior gaps: linear in log between reached neighbours
                for c in range(3):
                    prof[gaps, c] = np.interp(grid[gaps], grid[reach], prof[reach, c])
        elif reach.any():
            for c in range(3):
                prof[~reach, c] = np.interp(grid[~reach], grid[reach], prof[reach, c])
        logs[n] = prof
    if len(keys) > 1:
        from scipy.spatial import cKDTree

        spacing = float(np.median(cKDTree(pts).query(pts, k=2)[0][:, 1]))
    else:
        spacing = float(r_max)
    return SpotProfiles(keys, pts, grid, logs, spacing)


def trend_matrix(
    prep: PreparedMesh, profiles: SpotProfiles, floor: float
) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """The log-YU′V′ trend: T (V, V, 3), T_ck = ½(G_c + G_k)(|v_c − v_k|) with G_c the spots'
    radial profiles carried to vertex c (:meth:`SpotProfiles.at`), and per spot k the same
    about its sub-vertex spot point p_k, ½(G_k + G_j)(|p_k − v_j|) (V, 3): what the measured
    row of spot k is divided by, so that its residual is centred where the light entered."""
    v = prep.vertices
    nv = len(v)
    prof = profiles.at(v)  # (V, G, 3)
    t = np.empty((nv, nv, 3))
    for c in range(nv):
        d = np.linalg.norm(v - v[c], axis=1)
        t[c] = rgb_to_log_yuv(profiles.evaluate(prof, np.full(nv, c), d), floor)
    t = 0.5 * (t + np.swapaxes(t, 0, 1))
    spot_rows = {}
    for k, p in zip(profiles.keys, profiles.points, strict=True):
        d = np.linalg.norm(v - p, axis=1)
        own = rgb_to_log_yuv(profiles.evaluate(prof, np.full(nv, k), d), floor)
        other = rgb_to_log_yuv(profiles.evaluate(prof, None, d), floor)
        spot_rows[int(k)] = 0.5 * (own + other)
    return t, spot_rows


def profile_response(
    prep: PreparedMesh,
    profiles: SpotProfiles,
    corrections: list[tuple[np.ndarray, np.ndarray]],
    supersample: int = 3,
    clamp: tuple[float, float] = (0.5, 2.0),
):
    """``(o, s) -> (P, 3)``: C(o) ∫_{S(s)} G_o(|x_o − y|) dy, the texel-to-texel response of
    the local term, with G_o the spots' radial profiles carried to texel o
    (:meth:`SpotProfiles.at`) and C the correction texture (the geometric mean over the spots
    covering a texel of data / profile, clamped, 1 where uncovered; none: C = 1)."""
    from .synthetic import footprint_integrator

    nc = prep.n_core
    prof = profiles.at(prep.ext_point[:nc])  # (Nc, G, 3)
    C, cnt = _correction_texture(nc, corrections, clamp)
    integrate = footprint_integrator(prep, supersample)

    def response(o: np.ndarray, s: np.ndarray) -> np.ndarray:
        return integrate(o, s, lambda r: profiles.evaluate(prof, o, r)) * C[o]

    return response, {"spots": len(profiles.keys), "corrected_texels": int((cnt > 0).sum())}


def _profile_corrections(prep, profiles: SpotProfiles, spot_patches) -> list:
    """Per spot patch: (texel indices, data / own profile) for the correction texture C."""
    out = []
    row = {int(k): n for n, k in enumerate(profiles.keys)}
    for k, (pt, idx, val) in (spot_patches or {}).items():
        idx = np.asarray(idx, np.int64)
        val = np.asarray(val, float)
        ok = np.isfinite(val).all(axis=1) & (val > 0).all(axis=1)
        d = np.linalg.norm(prep.ext_point[idx[ok]] - np.asarray(pt, float), axis=1)
        n = row[int(k)]
        g = profiles.evaluate(profiles.log_values, np.full(len(d), n), d)
        out.append((idx[ok], val[ok] / np.maximum(g, 1e-300)))
    return out


# --------------------------------------------------------------------------- the model
def build_from_responses(
    prep: PreparedMesh,
    responses: dict[int, np.ndarray],
    spot_patches: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None,
    *,
    far_texels: dict[int, tuple[np.ndarray, np.ndarray]] | None = None,
    eta: float = 1.3,
    drop_fraction: float = 1e-3,
    dual_method: str = "lumped",
    xi_mm: tuple[float, float] = (3.0, 1.0),
    n_ls: int = 400,
    n_median: int = 20,
    local: str = "profile",
    correction_texture: bool = False,
) -> HierarchicalBSSRDF:
    """The hierarchical BSSRDF from measured responses (module docstring for every input and
    convention). ``info["global"]`` holds the interpolation and sparsity figures.

    ``local``: ``"profile"`` (default) — the near field of every row and the texel response of
    the local term from the spots' non-parametric radial profiles (:func:`spot_profiles`;
    m(d) fills below and beyond the data); ``"two_exponential"`` — the thesis' m(d) alone, with
    the rows' near field left to the §7.6.2 interpolation (a lower accuracy where the data are
    not continuous below the vertex spacing: docs/translucency-model.md).

    ``correction_texture``: the thesis' multiplicative texture C (data / profile on the patch
    texels) on the local term. It holds surface detail the profile cannot; it also holds every
    per-spot measurement error (speckle, resampling, the spot's offset), and on the simulated
    objects (no surface detail) it doubled the relit error (docs/translucency-model.md), so it
    is off by default."""
    if eta <= 1.0:
        raise BadInput(f"measured translucency: eta = {eta}: expected > 1")
    if local not in ("profile", "two_exponential"):
        raise BadInput(f"measured translucency: local = {local!r}: 'profile' or 'two_exponential'")
    fits, points, corr = _spot_fits(prep, responses, spot_patches, *xi_mm)
    profiles = None
    if local == "profile":
        ext = prep.vertices.max(0) - prep.vertices.min(0)
        profiles = spot_profiles(prep, responses, spot_patches, fits, float(np.linalg.norm(ext)))
    R, ginfo = interpolate_R(prep, responses, n_ls=n_ls, n_median=n_median, trend=profiles)
    F = R * (prep.fan_area / 3.0)[:, None, None]  # F_kj = A_k/3 R_kj (row = input)
    indptr, indices, data, sinfo = sparse_F0(F, drop_fraction)
    ginfo.update(sinfo)
    T_rho, T_vertex = modulation_texture(prep, R, far_texels)
    if profiles is not None:
        corrections = (
            _profile_corrections(prep, profiles, spot_patches) if correction_texture else []
        )
        resp, linfo = profile_response(prep, profiles, corrections)
    else:
        resp, linfo = local_response(prep, fits, points, corr if correction_texture else [])
    linfo["mode"] = local
    linfo["correction_texture"] = bool(correction_texture)
    return assemble(
        prep,
        (indptr, indices, data),
        resp,
        T_rho,
        T_vertex,
        eta=eta,
        dual_method=dual_method,
        info={
            "source": "measured (thesis §7.5–7.7)",
            "global": ginfo,
            "local": linfo,
            "fits": {
                int(k): {"c1": f.c1.tolist(), "a1": f.a1, "c2": f.c2.tolist(), "a2": f.a2}
                for k, f in fits.items()
            },
        },
    )
