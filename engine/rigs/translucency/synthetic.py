"""The synthetic path of thesis §7.3: the hierarchical model's parameters from a given R_d.

- Global (§7.3.2): F_ij ≈ A_i / 3 · R_d(|v_i − v_j|) (hat ψ_i integrates to A_i / 3, its dual
  ψ̃_j to 1), diagonal set to zero (F⁰, §7.2.3), thresholded to a sparse matrix (§7.8.2):
  per output vertex the smallest entries are dropped while their sum stays below
  ``drop_fraction`` of that vertex's total, so the dropped energy is bounded for any
  irradiance ≥ 0 (not a fixed absolute threshold, which would bias dim channels).
- Local (§7.3.1): K(u,v)(s,t) = A R_d(x_c, x_c'); we integrate over the source texel's
  footprint with ``supersample``² points instead of one centre sample (the thesis' point
  sample errs by several % at the peak when a texel is not ≪ 1/σ'_t), then subtract the
  global part (§7.2.3).
- Blending weights from the 9×9 ring, modulation T_ρ = 1 (a homogeneous R_d has no detail).

``_dipole_Rd`` is a private stand-in for ``engine.rigs.translucency.dipole.dipole_Rd``
(written in parallel; same signature) — TODO: replace it by that function once it lands.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .hierarchy import (
    HierarchicalBSSRDF,
    assemble,
)
from .mesh_prep import PreparedMesh

RdFunction = Callable[[np.ndarray], np.ndarray]  # r (...) mm -> R_d (..., 3) 1/mm²


def _dipole_Rd(r, sigma_s_prime, sigma_a, eta):
    """Jensen et al. 2001 dipole diffuse reflectance R_d(r) (thesis §2.4.5, fig. 2.10), 1/mm².

    STAND-IN: to be replaced by ``engine.rigs.translucency.dipole.dipole_Rd`` (same signature:
    ``r`` in mm (...), coefficients per mm broadcast over the last axis of 3 channels)."""
    r = np.asarray(r, float)[..., None]
    ssp = np.asarray(sigma_s_prime, float)
    sa = np.asarray(sigma_a, float)
    st = sa + ssp
    alpha = ssp / st
    str_ = np.sqrt(3.0 * sa * st)
    fdr = -1.440 / eta**2 + 0.710 / eta + 0.668 + 0.0636 * eta
    a = (1.0 + fdr) / (1.0 - fdr)
    zr = 1.0 / st
    zv = zr * (1.0 + 4.0 / 3.0 * a)
    dr = np.sqrt(r * r + zr * zr)
    dv = np.sqrt(r * r + zv * zv)
    return (
        alpha
        / (4.0 * np.pi)
        * (
            zr * (1.0 + str_ * dr) * np.exp(-str_ * dr) / dr**3
            + zv * (1.0 + str_ * dv) * np.exp(-str_ * dv) / dv**3
        )
    )


def near_field_throughput(
    prep: PreparedMesh, rd: RdFunction, near_edges: float = 8.0, subdivisions: int = 4
) -> list:
    """F_ij = ∫ ψ_i(y) R_d(|v_j − y|) dy for pairs closer than ``near_edges`` mean edges,
    by an m²-subtriangle centroid rule over the fan of i: three (V_out j, V_in i) COO matrices.

    Every pair (j, i) with |v_i − v_j| below the radius gets the integral over i's *whole* fan
    (faces are gathered out to the radius plus the longest edge; an earlier version cut the fans
    of vertices near the radius and read −5 % on the known answer).

    Why it exists: the thesis' A_i/3 · R_d(v_i, v_j) samples a convex R_d at the input vertex,
    which underestimates the hat integral. Measured, the exact input side does *not* help
    inside the two-level model: the remaining bias of the known answer is on the output side
    (B^g0 sampled at the vertices and interpolated over the faces overestimates a convex
    response), and the two errors partly cancel. Known answer (tests/test_translucency_model.py,
    642 v): mean bias +1.0/0.7/0.3 % with the point formula, +1.0/0.7/0.3 % at 1.5 edges,
    +1.4/0.9/0.3 % at 3 edges, +1.8/1.3/0.7 % at 6 edges, so it is off by default."""
    import scipy.sparse as sp

    v, f = prep.vertices, prep.faces
    bary = _subtriangle_bary(subdivisions)  # (Q, 3)
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
    edges = np.linalg.norm(np.stack([p1 - p0, p2 - p1, p0 - p2]), axis=2)
    radius = near_edges * float(edges.mean())
    cen = (p0 + p1 + p2) / 3.0
    from scipy.spatial import cKDTree

    # every face of the fan of a vertex within the radius has its centroid within radius + edge
    pairs = cKDTree(cen).query_ball_point(v, radius + float(edges.max()))
    jf = np.repeat(np.arange(len(v)), [len(p) for p in pairs])
    ff = np.concatenate([np.asarray(p, np.int64) for p in pairs])
    rows, cols, vals = [], [], []
    for a in range(0, len(jf), 20000):
        j, t = jf[a : a + 20000], ff[a : a + 20000]
        q = np.einsum("qk,pkd->pqd", bary, v[f[t]])  # (P, Q, 3)
        r = rd(np.linalg.norm(q - v[j][:, None, :], axis=2))  # (P, Q, 3)
        c = np.einsum("qk,pqc->pkc", bary, r) * (area[t] / len(bary))[:, None, None]
        rows.append(np.repeat(j, 3))
        cols.append(f[t].ravel())
        vals.append(c.reshape(-1, 3))
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    keep = np.linalg.norm(v[rows] - v[cols], axis=1) < radius  # pairs with complete fans
    rows, cols, vals = rows[keep], cols[keep], vals[keep]
    n = len(v)
    return [sp.coo_matrix((vals[:, c], (rows, cols)), shape=(n, n)) for c in range(3)]


def global_matrix(
    prep: PreparedMesh,
    rd: RdFunction,
    drop_fraction: float = 1e-3,
    chunk: int = 256,
    near_edges: float = 0.0,
    subdivisions: int = 4,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Sparse F⁰ of §7.3.2 (zero diagonal) as CSR over the input vertex: (indptr, indices,
    data (nnz, 3) float32, info). Pairs closer than ``near_edges`` mean edges use
    :func:`near_field_throughput`; ``near_edges = 0`` gives the thesis' point formula."""
    import scipy.sparse as sp

    v = prep.vertices
    nv = len(v)
    coef = prep.fan_area / 3.0
    near = near_vals = None
    if near_edges > 0:
        near_vals = near_field_throughput(prep, rd, near_edges, subdivisions)
        near = (abs(near_vals[0]) + abs(near_vals[1]) + abs(near_vals[2])).tocsr()
        near.data[:] = 1.0
        near_vals = [m.tocsr() for m in near_vals]
    rows_out, cols_in, vals = [], [], []
    dropped = np.zeros(3)
    total = np.zeros(3)
    for j0 in range(0, nv, chunk):
        j = np.arange(j0, min(j0 + chunk, nv))
        dist = np.linalg.norm(v[j, None, :] - v[None, :, :], axis=2)
        f = rd(dist) * coef[None, :, None]  # (chunk, V_in, 3) = F[i, j] for output j
        if near is not None:
            jj, ii = np.nonzero(near[j0 : j0 + len(j)].toarray())
            f[jj, ii] = np.stack([m.tocsr()[j[jj], ii].A1 for m in near_vals], 1)
        f[np.arange(len(j)), j] = 0.0
        rowsum = f.sum(axis=1)  # (chunk, 3)
        keep = np.zeros(f.shape[:2], bool)
        for c in range(3):
            srt = np.sort(f[:, :, c], axis=1)
            cum = np.cumsum(srt, axis=1)
            n_drop = (cum < drop_fraction * rowsum[:, c : c + 1]).sum(axis=1)
            thr = srt[np.arange(len(j)), np.maximum(n_drop - 1, 0)]
            keep |= (f[:, :, c] > thr[:, None]) | (n_drop[:, None] == 0)
        keep[np.arange(len(j)), j] = False
        jj, ii = np.nonzero(keep)
        rows_out.append(j[jj])
        cols_in.append(ii)
        vals.append(f[jj, ii])
        total += rowsum.sum(axis=0)
        dropped += rowsum.sum(axis=0) - f[jj, ii].sum(axis=0)
    j = np.concatenate(rows_out)
    i = np.concatenate(cols_in)
    data = np.concatenate(vals)
    # CSR over the input vertex i, sorted column indices
    order = np.lexsort((j, i))
    i, j, data = i[order], j[order], data[order]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(i, minlength=nv))]).astype(np.int64)
    _ = sp  # CSR layout built by hand: one pattern for the three channels
    info = {
        "nnz": int(len(i)),
        "density": float(len(i) / nv**2),
        "dropped_energy_fraction": (dropped / np.maximum(total, 1e-300)).tolist(),
        "drop_fraction": float(drop_fraction),
    }
    return indptr, j.astype(np.int64), data.astype(np.float32), info


def texel_jacobians(prep: PreparedMesh) -> np.ndarray:
    """(Ne, 3, 2) mm per texel step (column, row) of the face under each extended texel."""
    at = prep.atlas
    n = at.size
    x = at.uv[:, 0] * n - 0.5
    y = (1.0 - at.uv[:, 1]) * n - 0.5
    f = at.faces
    e = np.stack(
        [at.vertices[f[:, 1]] - at.vertices[f[:, 0]], at.vertices[f[:, 2]] - at.vertices[f[:, 0]]],
        2,
    )
    p = np.stack(
        [
            np.stack([x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]], 1),
            np.stack([y[f[:, 1]] - y[f[:, 0]], y[f[:, 2]] - y[f[:, 0]]], 1),
        ],
        1,
    )  # (F, 2, 2): rows (x, y), columns (edge 1, edge 2)
    det = p[:, 0, 0] * p[:, 1, 1] - p[:, 0, 1] * p[:, 1, 0]
    det = np.where(np.abs(det) < 1e-12, 1e-12, det)
    inv = (
        np.stack(
            [np.stack([p[:, 1, 1], -p[:, 0, 1]], 1), np.stack([-p[:, 1, 0], p[:, 0, 0]], 1)], 1
        )
        / det[:, None, None]
    )
    jac = np.einsum("fak,fkb->fab", e, inv)  # (F, 3, 2)
    return jac[prep.ext_face]


def footprint_integrator(prep: PreparedMesh, supersample: int = 3) -> Callable:
    """``(o, s, f) -> (P, 3)``: ∫ over texel s's footprint of f(|x_o − y|) dy, with ``f`` mapping
    (P,) distances (mm) to (P, 3) values, by an m×m midpoint rule on the footprint's face
    (:func:`texel_jacobians`); the quadrature of every texel-to-texel response."""
    jac = texel_jacobians(prep)
    m = int(supersample)
    t = (np.arange(m) + 0.5) / m - 0.5
    sub = np.stack(np.meshgrid(t, t, indexing="xy"), -1).reshape(-1, 2)  # (m², (dx, dy))
    pts, area = prep.ext_point, prep.ext_area

    def integrate(o: np.ndarray, s: np.ndarray, f: Callable) -> np.ndarray:
        acc = np.zeros((len(o), 3))
        base = pts[s] - pts[o]
        for dx, dy in sub:
            y = base + jac[s, :, 0] * dx + jac[s, :, 1] * dy
            acc += f(np.linalg.norm(y, axis=1))
        return acc * (area[s] / len(sub))[:, None]

    return integrate


def texel_response(prep: PreparedMesh, rd: RdFunction, supersample: int = 3) -> Callable:
    """``(o, s) -> (P, 3)``: ∫ over texel s's footprint of R_d(|x_o − y|) dy, the correct
    radiosity at core texel o per unit irradiance on s (§7.3.1, with supersampling)."""
    integrate = footprint_integrator(prep, supersample)
    return lambda o, s: integrate(o, s, rd)


def synthetic_model(
    prep: PreparedMesh,
    rd: RdFunction,
    *,
    eta: float = 1.3,
    drop_fraction: float = 1e-3,
    supersample: int = 3,
    dual_method: str = "lumped",
    near_edges: float = 0.0,
    calibrate: bool = True,
) -> HierarchicalBSSRDF:
    """All model parameters of §7.3 from ``rd(r_mm) -> (…, 3)`` (e.g. the dipole).

    ``calibrate``: the global term's radiosity is sampled at the vertices and interpolated
    over the faces (eq. 7.12); for a convex R_d that overestimates what arrives from outside
    the 7×7 window (measured on the known answer: a mean bias of +1.0 / 0.7 / 0.3 %). With
    ``calibrate`` the modulation texture T_ρ (§7.2.2, 1 in the thesis' synthetic path) is set
    per core texel so that the model is exact under uniform irradiance:
    T_ρ(o) = (B(o) − W(o)) / G_out(o), with B = ∫R_d (:func:`uniform_radiosity`), W the window's
    exact share and G_out what the global term delivers from outside the window; the blending
    weights and kernels are then refitted with it (T_ρ(v) = 1 at the vertices, where the
    interpolation is exact). Known answer: rms 1.15 / 0.80 / 0.41 % → 0.40 / 0.28 / 0.15 %."""
    indptr, indices, data, ginfo = global_matrix(prep, rd, drop_fraction, near_edges=near_edges)
    nv, nc = prep.n_vertices, prep.n_core
    T_vertex = np.ones((nv, 3))
    resp = texel_response(prep, rd, supersample)

    def build(T_rho: np.ndarray, info: dict) -> HierarchicalBSSRDF:
        return assemble(
            prep, (indptr, indices, data), resp, T_rho, T_vertex, eta=eta,
            dual_method=dual_method,
            info={"source": "synthetic (thesis §7.3)", "global": ginfo, **info},
        )  # fmt: skip

    model = build(np.ones((nc, 3)), {})
    if not calibrate:
        return model
    T_rho, cinfo = _calibrated_modulation(prep, rd, model, resp)
    return build(T_rho, {"calibration": cinfo})


def _calibrated_modulation(
    prep: PreparedMesh, rd: RdFunction, model: HierarchicalBSSRDF, resp: Callable
) -> tuple[np.ndarray, dict]:
    """T_ρ (Nc, 3) making ``model`` (built with T_ρ = 1) exact under uniform irradiance."""
    from .relight import relight

    nc = prep.n_core
    r1 = relight(model, np.ones((len(prep.ext_point), 3)))
    win = model.plan.window
    o, slot = np.nonzero(win >= 0)
    inside = np.zeros((nc, 3))
    np.add.at(inside, o, resp(o, win[o, slot]))
    exact = uniform_radiosity(prep, rd, prep.ext_point[:nc])
    outside = r1.global_ + r1.local - inside  # what the global term brings from outside
    ok = outside > 1e-3 * exact
    T = np.where(ok, (exact - inside) / np.where(ok, outside, 1.0), 1.0)
    T = np.clip(T, 0.5, 2.0)
    before = float(np.abs(r1.texel / exact - 1.0).max())
    return T, {
        "T_rho_min": T.min(axis=0).round(5).tolist(),
        "T_rho_mean": T.mean(axis=0).round(5).tolist(),
        "T_rho_max": T.max(axis=0).round(5).tolist(),
        "uniform_max_rel_error_before": round(before, 6),
    }


def _radial_table(rd: RdFunction, r_max: float, n: int = 8192) -> Callable:
    """``rd`` tabulated on a geometric grid of radii (ratio 1.0015 per step: the linear
    interpolation's relative error is below 1e-6 for the dipole) and read by ``np.interp``."""
    r = np.geomspace(1e-3, max(r_max, 1e-2), n)
    tab = np.asarray(rd(r), float).reshape(n, -1)

    def lookup(d: np.ndarray) -> np.ndarray:
        d = np.clip(d, r[0], r[-1])
        return np.stack([np.interp(d, r, tab[:, c]) for c in range(tab.shape[1])], -1)

    return lookup


def uniform_radiosity(
    prep: PreparedMesh,
    rd: RdFunction,
    points: np.ndarray,
    near_edges: float = 6.0,
    subdivisions: int = 4,
    chunk: int = 64,
) -> np.ndarray:
    """B(x) = ∫_A R_d(|x − y|) dy (eq. 7.3 under unit irradiance) at ``points`` (n, 3): the faces
    within ``near_edges`` mean edges of a point by a centroid rule on ``subdivisions``²
    sub-triangles, the rest by the face centroid (measured on the known answer's mesh: within
    0.02 % of :func:`direct_radiosity` with 10² sub-triangles everywhere)."""
    from scipy.spatial import cKDTree

    v, f = prep.vertices, prep.faces
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
    cen = (p0 + p1 + p2) / 3.0
    edge = float(np.linalg.norm(p1 - p0, axis=1).mean())
    table = _radial_table(rd, float(np.linalg.norm(v.max(0) - v.min(0))) * 1.01)
    sub = _subtriangle_points(prep, subdivisions)  # (F, Q, 3)
    tree = cKDTree(cen)
    pts = np.asarray(points, float)
    out = np.zeros((len(pts), 3))
    for a in range(0, len(pts), chunk):
        x = pts[a : a + chunk]
        far = table(np.linalg.norm(x[:, None, :] - cen[None, :, :], axis=2))  # (n, F, 3)
        acc = (far * area[None, :, None]).sum(axis=1)
        for k, near in enumerate(tree.query_ball_point(x, near_edges * edge)):
            near = np.asarray(near, np.int64)
            if len(near) == 0:
                continue
            fine = table(np.linalg.norm(sub[near] - x[k], axis=2))  # (m, Q, 3)
            acc[k] += ((fine.mean(axis=1) - far[k, near]) * area[near, None]).sum(axis=0)
        out[a : a + chunk] = acc
        del far
    return out


def _subtriangle_points(prep: PreparedMesh, subdivisions: int) -> np.ndarray:
    """(F, m², 3) centroids of the m² sub-triangles of every face."""
    return np.einsum("qk,fkd->fqd", _subtriangle_bary(subdivisions), prep.vertices[prep.faces])


def _subtriangle_bary(subdivisions: int) -> np.ndarray:
    """(m², 3) barycentric centroids of the m² sub-triangles of a triangle (centroid rule)."""
    m = int(subdivisions)
    uu, vv = [], []
    for a in range(m):
        for b in range(m - a):
            uu.append((a + 1 / 3) / m)
            vv.append((b + 1 / 3) / m)
            if a + b < m - 1:
                uu.append((a + 2 / 3) / m)
                vv.append((b + 2 / 3) / m)
    bu, bv = np.array(uu), np.array(vv)
    return np.stack([1 - bu - bv, bu, bv], 1)


def direct_radiosity(
    prep: PreparedMesh,
    rd: RdFunction,
    irradiance: Callable[[np.ndarray], np.ndarray],
    points: np.ndarray,
    subdivisions: int = 12,
) -> np.ndarray:
    """The known answer B(x_o) = ∫_A R_d(|x_o − y|) E(y) dy (eq. 7.3) over the prepared
    mesh, by a centroid rule on ``subdivisions``² sub-triangles per face; ``irradiance(y)``
    -> (n, 3) is evaluated at the quadrature points (independent of the atlas)."""
    v, f = prep.vertices, prep.faces
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    sub = _subtriangle_points(prep, subdivisions)  # (F, Q, 3)
    nq = sub.shape[1]
    area = 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
    q = sub.reshape(-1, 3)
    we = irradiance(q) * np.repeat(area / nq, nq)[:, None]
    out = np.zeros((len(points), 3))
    for k, x in enumerate(np.asarray(points, float)):
        out[k] = (rd(np.linalg.norm(q - x, axis=1)) * we).sum(axis=0)
    return out
