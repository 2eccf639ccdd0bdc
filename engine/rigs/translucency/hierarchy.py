"""The hierarchical BSSRDF model (thesis §7.2): a global vertex-to-vertex throughput matrix F⁰,
local 7×7 texel kernels, the modulation texture T_ρ and the blending weights w.

Conventions (all lengths mm, radiosity per unit irradiance, three channels R, G, B):

- Global term (§7.2.3, eq. 7.6, 7.10): ``F⁰[i, j]`` carries vertex irradiance E_i^g (the dual
  projection, eq. 7.14) to vertex radiosity B_j^g0 = Σ_i E_i^g F⁰_ij; zero diagonal. Stored
  sparse (§7.8.2) as one CSR pattern over (input i, output j) with ``F0_data`` (nnz, 3). For
  R_d-like data F_ij = A_i / 3 · R_ij with R symmetric (reciprocity), so F⁰ itself is
  symmetric exactly when the vertex areas are equal (the thesis' equal-area mesh); the
  area-normalised ``R0 = diag(3 / A) F⁰`` is symmetric always.
- Local term (§7.2.3, §7.8.2): for every core texel o a 7×7 kernel in *gather* form,
  B^l(o) = Σ_{s in 7×7(o)} K_o(s) E(s), K_o(s) = ∫_{S(s)} R_d(x_o, y) dy minus the part the
  global term already delivers from s to o ("the blue area of fig. 7.3 d"), so the model is
  exact inside the kernel window; window entries outside the chart (and its border) are 0.
- Blending (§7.2.3): B_ν^d = Σ_s E(s) β_ν(s) w_ν(s) over the three vertices ν of the face
  under texel s; ``w`` (Nc, 3, 3) = [texel, corner, channel], fitted on the 9×9 ring.
- Modulation (§7.2.2, eq. 7.12–7.13): B^g(x) = T_ρ(x) Σ_ν β_ν(x) B_ν / T_ρ(v_ν), applied to
  B^g0 + B^d; ``T_rho`` (Nc, 3) per core texel, ``T_vertex`` (V, 3) its value at the vertices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import scipy.sparse as sp

from .mesh_prep import PreparedMesh
from .shared_pattern import SharedPatternProduct, interleaved_csr

KERNEL = 7
HALF = KERNEL // 2
RING = HALF + 1  # the 9×9 boundary Γ of §7.2.3


def window_offsets(half: int = HALF) -> np.ndarray:
    """(K², 2) (drow, dcol) of a (2·half+1)² window, row-major."""
    d = np.arange(-half, half + 1)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    return np.stack([dr.ravel(), dc.ravel()], axis=1)


def ring_offsets(radius: int = RING) -> np.ndarray:
    """(8·radius, 2) offsets at Chebyshev distance ``radius`` (the 9×9 boundary for 4)."""
    o = window_offsets(radius)
    return o[np.abs(o).max(axis=1) == radius]


def neighbour_ext(prep: PreparedMesh, offsets: np.ndarray) -> np.ndarray:
    """(Nc, K) extended-texel index of each core texel's neighbour at ``offsets``, −1 where
    that texel is outside every chart and border or belongs to another chart."""
    n = prep.atlas_px
    img = prep.ext_index_image
    r, c = np.divmod(prep.core, n)
    rr = r[:, None] + offsets[None, :, 0]
    cc = c[:, None] + offsets[None, :, 1]
    inside = (rr >= 0) & (rr < n) & (cc >= 0) & (cc < n)
    idx = np.where(inside, img[np.clip(rr, 0, n - 1), np.clip(cc, 0, n - 1)], -1)
    chart = prep.ext_chart
    same = idx >= 0
    same[same] = (
        chart[idx[same]]
        == np.repeat(chart[: prep.n_core], offsets.shape[0]).reshape(idx.shape)[same]
    )
    return np.where(same, idx, -1)


@dataclass
class HierarchicalBSSRDF:
    """The model (see the module docstring for every convention)."""

    prep: PreparedMesh
    F0_indptr: np.ndarray  # (V + 1,) int64, CSR over input vertex i
    F0_indices: np.ndarray  # (nnz,) int64, output vertex j
    F0_data: np.ndarray  # (nnz, 3) float32
    kernels: np.ndarray  # (Nc, 7, 7, 3) float32, gather form
    w: np.ndarray  # (Nc, 3, 3) float32
    T_rho: np.ndarray  # (Nc, 3) float32
    T_vertex: np.ndarray  # (V, 3) float32
    eta: float = 1.3
    dual_method: str = "lumped"
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_vertices(self) -> int:
        return self.prep.n_vertices

    def F0(self, channel: int) -> sp.csr_matrix:
        """F⁰ of one channel as a (V, V) CSR matrix (row = input vertex i)."""
        v = self.n_vertices
        return sp.csr_matrix(
            (self.F0_data[:, channel], self.F0_indices, self.F0_indptr), shape=(v, v)
        )

    @cached_property
    def F0T(self) -> list[sp.csr_matrix]:
        """F⁰ᵀ per channel (row = output vertex), float32: the relight's mat-vecs."""
        return [self.F0(c).T.tocsr().astype(np.float32) for c in range(3)]

    def _F0T_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(output j, input i, F⁰_ij (nnz, 3) float32) of every stored pair."""
        i = np.repeat(np.arange(self.n_vertices, dtype=np.int64), np.diff(self.F0_indptr))
        return self.F0_indices.astype(np.int64), i, self.F0_data.astype(np.float32)

    @cached_property
    def F0T_interleaved(self) -> sp.csr_matrix:
        """F⁰ᵀ of the three channels as one (3V, 3V) float32 CSR with int32 indices, entry
        (3j + c, 3i + c) = F⁰_ij[c]: the scipy form of :meth:`F0T_product` (its fallback and
        the benchmark's baseline), on the (V, 3) vertex irradiance flattened row-major."""
        v = self.n_vertices
        return interleaved_csr(*self._F0T_pairs(), v, v)

    def F0T_product(
        self, precision: str = "float32", backend: str = "auto"
    ) -> SharedPatternProduct:
        """F⁰ᵀ as one three-channel product on (V, 3) (:mod:`.shared_pattern`: each pair's
        column index read once; Dr.Jit llvm where available, else :attr:`F0T_interleaved`),
        built once per ``precision`` and ``backend``."""
        cache = self.__dict__.setdefault("_products", {})
        key = ("F0T", precision, backend)
        if key not in cache:
            v = self.n_vertices
            cache[key] = SharedPatternProduct(
                *self._F0T_pairs(), v, v, backend=backend, precision=precision
            )
        return cache[key]

    def _local_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        nc = self.prep.n_core
        win = self.plan.window
        o, slot = np.nonzero(win >= 0)
        s = win[o, slot]
        return o, s, self.kernels.reshape(nc, -1, 3)[o, slot].astype(np.float32)

    @cached_property
    def local_matrix(self) -> sp.csr_matrix:
        """The 7×7 gather kernels as one (3 Nc, 3 Ne) float32 CSR (interleaved channels)."""
        return interleaved_csr(*self._local_pairs(), self.prep.n_core, len(self.prep.ext_point))

    def sparsified(self, drop_fraction: float) -> HierarchicalBSSRDF:
        """The same model with F⁰ thresholded again (§7.8.2, :func:`sparsify_F0`)."""
        from dataclasses import replace

        indptr, indices, data, info = sparsify_F0(
            self.F0_indptr, self.F0_indices, self.F0_data, self.n_vertices, drop_fraction
        )
        new_info = dict(self.info)
        new_info["sparsified"] = info
        return replace(self, F0_indptr=indptr, F0_indices=indices, F0_data=data, info=new_info)

    @cached_property
    def prep_bary32(self) -> np.ndarray:
        return self.prep.ext_bary[: self.prep.n_core].astype(np.float32)

    @cached_property
    def plan(self) -> RelightPlan:
        return RelightPlan.build(self.prep, self.dual_method)


@dataclass
class RelightPlan:
    """Everything the renderer precomputes from the mesh and atlas (§7.8.1)."""

    dual: sp.csr_matrix  # (V, Nc): ψ̃_i(s) A(s), eq. 7.14
    corner: sp.csr_matrix  # (V, 3 Nc): scatter of E β w to the three vertices, B^d
    interp: sp.csr_matrix  # (Nc, V): β_ν(o), vertex → texel (Gouraud)
    window: np.ndarray  # (Nc, 49) extended index, −1 → the zero slot
    vertex_texel: np.ndarray  # (V,) core texel nearest each vertex

    @classmethod
    def build(cls, prep: PreparedMesh, dual_method: str = "lumped") -> RelightPlan:
        from scipy.spatial import cKDTree

        nc, v = prep.n_core, prep.n_vertices
        fv = prep.ext_vertices[:nc]
        b = prep.ext_bary[:nc]
        rows = np.repeat(np.arange(nc), 3)
        d = dual_weights(prep, dual_method)[:nc]
        dual = sp.csr_matrix((d.ravel(), (fv.ravel(), rows)), shape=(v, nc))
        corner = sp.csr_matrix(
            (np.ones(3 * nc), (fv.ravel(), np.arange(3 * nc))), shape=(v, 3 * nc)
        )
        interp = sp.csr_matrix((b.ravel(), (rows, fv.ravel())), shape=(nc, v))
        win = neighbour_ext(prep, window_offsets())
        _, vt = cKDTree(prep.ext_point[:nc]).query(prep.vertices)
        return cls(
            dual.astype(np.float32),
            corner.astype(np.float32),
            interp.astype(np.float32),
            win,
            vt,
        )


def assemble(
    prep: PreparedMesh,
    F0: tuple[np.ndarray, np.ndarray, np.ndarray],
    resp: Callable,
    T_rho: np.ndarray,
    T_vertex: np.ndarray,
    *,
    eta: float,
    dual_method: str,
    info: dict,
) -> HierarchicalBSSRDF:
    """The model from its global part ``F0`` = (indptr, indices, data), the correct texel
    response ``resp(o, s)`` and the modulation: the blending weights w from the 9×9 boundary
    (§7.2.3), then the 7×7 kernels corrected by the global part (the synthetic §7.3 and the
    measured §7.7 paths share this tail). ``info`` gets ``"blending"``."""
    indptr, indices, data = F0
    lookup = F0Lookup(indptr, indices, data.astype(np.float64), prep.n_vertices)
    dual = dual_weights(prep, dual_method)
    w, winfo = fit_blending_weights(prep, lookup, resp, T_rho, T_vertex, dual=dual)
    k = corrected_kernels(prep, lookup, resp, T_rho, T_vertex, w.astype(np.float64), dual=dual)
    return HierarchicalBSSRDF(
        prep=prep,
        F0_indptr=indptr,
        F0_indices=indices,
        F0_data=data,
        kernels=k,
        w=w,
        T_rho=np.asarray(T_rho, np.float32),
        T_vertex=np.asarray(T_vertex, np.float32),
        eta=eta,
        dual_method=dual_method,
        info={**info, "blending": winfo},
    )


def dual_weights(prep: PreparedMesh, method: str = "lumped") -> np.ndarray:
    """(Ne, 3) weights d_ν(s) with E_ν^g = Σ_s d_ν(s) E(s) for the face corners ν (eq. 7.14).

    ``"dual"``: the thesis' ψ̃_ν(x_s) A(s) = 3 / A_ν (4 β_ν − 1) A(s) (§7.3.2), rescaled per
    vertex so that its texel quadrature integrates to 1 (a constant E stays exact).
    ``"lumped"`` (default): β_ν(s) A(s) / Σ_s' β_ν(s') A(s'), the row-normalised load vector.
    With texels about half an edge (a few texels per triangle) the dual's quadrature is poor
    and its weights change sign: measured on the known answer (docs/translucency-model.md),
    the lumped weights are more accurate there; both conserve ∫E.
    """
    nc = prep.n_core
    fv = prep.ext_vertices
    if method == "dual":
        raw = 3.0 / prep.fan_area[fv] * (4.0 * prep.ext_bary - 1.0) * prep.ext_area[:, None]
    elif method == "lumped":
        raw = prep.ext_bary * prep.ext_area[:, None]
    else:
        raise ValueError(f"dual_weights method {method!r}: expected 'lumped' or 'dual'")
    tot = np.bincount(fv[:nc].ravel(), raw[:nc].ravel(), minlength=prep.n_vertices)
    if method == "dual":
        tot = np.where(np.abs(tot) > 0.25, tot, 1.0)  # poorly sampled fans: keep the raw dual
    tot = np.where(tot == 0, 1.0, tot)
    out = raw / tot[fv]
    if method == "lumped":
        # border texels are inputs of the local gather only (the relight's global branch sees
        # their core twins): their weight is the hat's exact share β A(s) / (A_ν / 3), not one
        # normalised by the fan's few core texels — on a sliver fan (the duck's beak) that
        # normalisation made the border weights, and the global part the kernels subtract for
        # them, many times too large (kernels of −5, negative radiosity)
        out[nc:] = raw[nc:] / np.maximum(prep.fan_area[fv[nc:]] / 3.0, 1e-300)
    return out


class F0Lookup:
    """Entries F⁰[i, j] for arrays of (i, j) from the CSR pattern (0 where absent)."""

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, v: int):
        rows = np.repeat(np.arange(v, dtype=np.int64), np.diff(indptr))
        self.keys = rows * v + indices.astype(np.int64)
        order = np.argsort(self.keys, kind="stable")
        self.keys = self.keys[order]
        self.data = data[order]
        self.v = v

    def __call__(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        k = i.astype(np.int64) * self.v + j
        pos = np.clip(np.searchsorted(self.keys, k), 0, len(self.keys) - 1)
        hit = self.keys[pos] == k
        return np.where(hit[..., None], self.data[pos], 0.0)


def global_pair_response(
    prep: PreparedMesh,
    lookup: F0Lookup,
    o: np.ndarray,
    s: np.ndarray,
    T_rho: np.ndarray,
    T_vertex: np.ndarray,
    w: np.ndarray | None = None,
    dual: np.ndarray | None = None,
) -> np.ndarray:
    """(P, 3) radiosity at core texel ``o`` per unit irradiance on extended texel ``s`` that the
    global part delivers: B^g0 (+ B^d when ``w`` is given and s is a core texel), modulated."""
    fv = prep.ext_vertices
    dw = dual_weights(prep) if dual is None else dual
    out = np.zeros((len(o), 3))
    for a in range(3):  # corner of o's face (output vertex ν)
        nu = fv[o, a]
        scale = prep.ext_bary[o, a][:, None] / T_vertex[nu]
        acc = np.zeros((len(o), 3))
        for k in range(3):  # corner of s's face (input vertex i)
            acc += dw[s, k][:, None] * lookup(fv[s, k], nu)
            if w is not None:
                hit = (fv[s, k] == nu) & (s < prep.n_core)
                sc = np.where(hit, s, 0)
                acc += np.where(hit[:, None], prep.ext_bary[sc, k][:, None] * w[sc, k], 0.0)
        out += scale * acc
    return out * T_rho[o]


def fit_blending_weights(
    prep: PreparedMesh,
    lookup: F0Lookup,
    true_response,
    T_rho: np.ndarray,
    T_vertex: np.ndarray,
    ridge: float = 1e-2,
    dual: np.ndarray | None = None,
) -> tuple[np.ndarray, dict]:
    """w from the 9×9 boundary least squares of §7.2.3.

    For each core texel s (unit irradiance), over the ring texels o of its 9×9 window in the
    same chart: minimise Σ_o [K⁹ˣ⁹_s(o) − B^g0(o) − Σ_ν T_ρ(o) β_ν(o)/T_ρ(v_ν) β_ν(s) w_ν(s)]²
    per channel; ``true_response(o, s) -> (P, 3)`` gives K⁹ˣ⁹ (the correct radiosity).
    A small ridge keeps w at 0 for corners whose hat the ring never sees.
    """
    nc = prep.n_core
    ring = neighbour_ext(prep, ring_offsets())  # (Nc, 32) around s
    ring = np.where(ring < nc, ring, -1)  # outputs are core texels only
    s_idx, slot = np.nonzero(ring >= 0)
    o_idx = ring[s_idx, slot]
    target = true_response(o_idx, s_idx) - global_pair_response(
        prep, lookup, o_idx, s_idx, T_rho, T_vertex, None, dual
    )
    fv = prep.ext_vertices
    design = np.zeros((len(o_idx), 3, 3))  # [pair, corner k of s, channel]
    for k in range(3):
        nu = fv[s_idx, k]
        for a in range(3):
            hit = fv[o_idx, a] == nu
            design[:, k] += np.where(
                hit[:, None],
                (prep.ext_bary[o_idx, a] * prep.ext_bary[s_idx, k])[:, None]
                * T_rho[o_idx]
                / T_vertex[nu],
                0.0,
            )
    ata = np.zeros((nc, 3, 3, 3))  # [s, k, l, channel]
    atb = np.zeros((nc, 3, 3))
    for k in range(3):
        atb[:, k] = _sum_by(s_idx, design[:, k] * target, nc)
        for m in range(3):
            ata[:, k, m] = _sum_by(s_idx, design[:, k] * design[:, m], nc)
    # the ridge is relative to the typical (median) normal-equation scale, not to the
    # texel's own: a texel whose ring barely sees a hat would otherwise get a huge w
    tr = np.trace(ata, axis1=1, axis2=2)
    scale = np.maximum(np.median(tr, axis=0), tr.mean(axis=0))  # (3,)
    scale = np.where(scale > 0, scale, 1.0)
    reg = ata + (ridge * scale + 1e-30)[None, None, None, :] * np.eye(3)[None, :, :, None]
    w = np.linalg.solve(np.moveaxis(reg, 3, 1), np.moveaxis(atb, 2, 1)[..., None])[..., 0]
    w = np.moveaxis(w, 1, 2)  # (nc, k, channel)
    resid = target - np.einsum("pkc,pkc->pc", design, w[s_idx])
    info = {
        "ring_pairs": int(len(o_idx)),
        "ring_rel_rms_before": _rel_rms(target, true_response(o_idx, s_idx)),
        "ring_rel_rms_after": _rel_rms(resid, true_response(o_idx, s_idx)),
    }
    return w.astype(np.float32), info


def corrected_kernels(
    prep: PreparedMesh,
    lookup: F0Lookup,
    true_response,
    T_rho: np.ndarray,
    T_vertex: np.ndarray,
    w: np.ndarray,
    chunk: int = 200_000,
    dual: np.ndarray | None = None,
) -> np.ndarray:
    """(Nc, 7, 7, 3) gather kernels: the correct radiosity inside the window minus what the
    global part (B^g0 + B^d, modulated) delivers there (§7.2.3, fig. 7.3 d)."""
    nc = prep.n_core
    win = neighbour_ext(prep, window_offsets())
    o_idx, slot = np.nonzero(win >= 0)
    s_idx = win[o_idx, slot]
    k = np.zeros((nc, KERNEL * KERNEL, 3))
    for a in range(0, len(o_idx), chunk):
        o, s = o_idx[a : a + chunk], s_idx[a : a + chunk]
        k[o, slot[a : a + chunk]] = true_response(o, s) - global_pair_response(
            prep, lookup, o, s, T_rho, T_vertex, w, dual
        )
    return k.reshape(nc, KERNEL, KERNEL, 3).astype(np.float32)


def sparsify_F0(
    indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, v: int, drop_fraction: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Threshold a CSR F⁰ (over the input vertex, (nnz, 3) data) per *output* vertex j: in each
    channel the smallest entries F⁰_ij are dropped while their sum stays below
    ``drop_fraction`` of Σ_i F⁰_ij, so ≥ 1 − drop_fraction of every output's energy stays
    (exact bound for a uniform irradiance; an entry is kept if any channel keeps it)."""
    i = np.repeat(np.arange(v, dtype=np.int64), np.diff(indptr))
    j = indices.astype(np.int64)
    d = np.asarray(data, np.float64)
    keep = np.zeros(len(j), bool)
    tot = np.stack([np.bincount(j, d[:, c], minlength=v) for c in range(3)], 1)
    for c in range(3):
        rel = d[:, c] / np.where(tot[j, c] > 0, tot[j, c], 1.0)  # in [0, 1]
        order = np.argsort(j + 0.999 * np.clip(rel, 0.0, 1.0), kind="stable")
        cum = np.cumsum(rel[order])
        first = np.searchsorted(j[order], np.arange(v))
        base = np.concatenate([[0.0], cum])[first]
        cum_row = cum - base[j[order]]
        keep[order[cum_row >= drop_fraction]] = True
    kept = d[keep].sum(0)
    new_indptr = np.concatenate([[0], np.cumsum(np.bincount(i[keep], minlength=v))]).astype(
        np.int64
    )
    info = {
        "nnz": int(keep.sum()),
        "density": float(keep.sum() / v**2),
        "dropped_energy_fraction": (1.0 - kept / np.maximum(d.sum(0), 1e-300)).tolist(),
        "drop_fraction": float(drop_fraction),
    }
    return new_indptr, indices[keep], np.asarray(data)[keep], info


def _sum_by(idx: np.ndarray, vals: np.ndarray, n: int) -> np.ndarray:
    flat = vals.reshape(len(vals), -1)
    out = np.stack([np.bincount(idx, flat[:, c], minlength=n) for c in range(flat.shape[1])], 1)
    return out.reshape((n,) + vals.shape[1:])


def _rel_rms(err: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean(err**2)) / max(np.sqrt(np.mean(ref**2)), 1e-300))
