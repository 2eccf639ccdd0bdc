"""The spatially varying Lafortune fit (thesis §5.2.1-5.2.2 after Lensch et al. 2003).

Input: BRDF samples ``f`` (N, 3) in the model's XYZ (docs/gonio-brdf-interfaces.md) with their
local directions ``wi``, ``wo`` (N, 3) and the texel each belongs to. Steps:

1. **A Lafortune fit** of a set of samples (:func:`fit_lafortune`): first the luminance Y
   (``kd`` and isotropic lobes ``Cx = Cy``, ``Cz``, ``n``: non-linear least squares on the
   radiance residual (f − f̂)·cos θi), then the chromaticity apart (§5.2.2): X and Z are
   linear in the Y-fitted shapes (the diffuse term and each lobe), so their scales come from
   non-negative least squares, and each lobe keeps the exponent fitted on Y. The result is a
   Lafortune model per channel in pbrt's convention (``C_k = b_k^{1/n}·C_Y``).
2. **Split and recluster** (:func:`cluster`): one cluster of all texels; the cluster with the
   largest error is split in two by 2-means over per-texel scales of its model's diffuse and
   lobe shapes; then texels are reassigned to the model that explains their samples best and
   the clusters refitted, until ``k`` clusters; a few Lloyd rounds at the end.
3. **Projection** (:func:`project`): each texel's samples are fitted as a non-negative
   combination of the cluster models (Lensch's basis BRDFs), giving the weight textures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .lafortune import LafortuneLobe, LafortuneModel, evaluate

# Lobe signs by lobe index: forward (Cx = Cy < 0), a second forward lobe, a retro lobe.
LOBE_SIGNS = (-1.0, -1.0, 1.0)
START_EXPONENTS = (6.0, 25.0, 100.0)
N_MIN, N_MAX = 0.5, 5000.0


@dataclass(frozen=True)
class Samples:
    """BRDF samples: ``f`` (N, 3) XYZ, ``wi``/``wo`` (N, 3) local, ``texel`` (N,) int."""

    f: np.ndarray
    wi: np.ndarray
    wo: np.ndarray
    texel: np.ndarray

    @property
    def weight(self) -> np.ndarray:
        """cos θi: the residual weight that turns a BRDF error into a radiance error."""
        return np.clip(self.wi[:, 2], 0.0, 1.0)

    def subset(self, mask: np.ndarray) -> Samples:
        return Samples(self.f[mask], self.wi[mask], self.wo[mask], self.texel[mask])

    def __len__(self) -> int:
        return int(self.f.shape[0])


def _lobe_shape(p: np.ndarray, sign: float, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """Lobe value for parameters (log m, a, log n): m·(sign·(wi_x wo_x + wi_y wo_y) + a·wi_z
    wo_z)^n, i.e. pbrt's (C·…)^n with |Cxy| = m^{1/n}, Cz = a·|Cxy|."""
    logm, a, logn = p
    n = math.exp(logn)
    base = sign * (wi[:, 0] * wo[:, 0] + wi[:, 1] * wo[:, 1]) + a * wi[:, 2] * wo[:, 2]
    pos = base > 0
    out = np.zeros_like(base)
    out[pos] = np.exp(logm + n * np.log(base[pos]))
    return out


def _y_model(params: np.ndarray, lobes: int, wi, wo) -> np.ndarray:
    kd = math.exp(params[0])
    f = np.full(wi.shape[0], kd / math.pi)
    for j in range(lobes):
        f = f + _lobe_shape(params[1 + 3 * j : 4 + 3 * j], LOBE_SIGNS[j], wi, wo)
    return f


def _fit_y(s: Samples, lobes: int, rng: np.random.Generator, max_samples: int) -> np.ndarray:
    from scipy.optimize import least_squares

    if len(s) > max_samples:
        s = s.subset(rng.choice(len(s), max_samples, replace=False))
    w = s.weight
    fy = s.f[:, 1]
    kd0 = max(float(np.percentile(fy, 30)) * math.pi, 1e-4)
    peak = max(float(fy.max()) - kd0 / math.pi, 1e-4)
    best = None
    for n0 in START_EXPONENTS[: max(2, lobes + 1)]:
        p0 = [math.log(kd0)]
        for j in range(lobes):
            nj = n0 * (4.0**j)
            p0 += [math.log(peak / (j + 1)), 1.0, math.log(nj)]
        lo = [math.log(1e-6)] + [-60.0, 0.0, math.log(N_MIN)] * lobes
        hi = [math.log(2.0)] + [20.0, 3.0, math.log(N_MAX)] * lobes
        p0 = np.clip(p0, np.array(lo) + 1e-9, np.array(hi) - 1e-9)

        def resid(p):
            return (_y_model(p, lobes, s.wi, s.wo) - fy) * w

        try:
            r = least_squares(resid, p0, bounds=(lo, hi), x_scale="jac", max_nfev=400)
        except ValueError:
            continue
        if best is None or r.cost < best.cost:
            best = r
    if best is None:
        raise RuntimeError("the Lafortune fit failed on every start")
    return best.x


def _shapes(params: np.ndarray, lobes: int, wi, wo) -> np.ndarray:
    """(N, 1 + lobes): the Y-fitted diffuse term and each lobe."""
    cols = [np.full(wi.shape[0], math.exp(params[0]) / math.pi)]
    for j in range(lobes):
        cols.append(_lobe_shape(params[1 + 3 * j : 4 + 3 * j], LOBE_SIGNS[j], wi, wo))
    return np.stack(cols, axis=1)


def fit_lafortune(
    s: Samples, lobes: int = 1, seed: int = 0, max_samples: int = 40000
) -> LafortuneModel:
    """A Lafortune model (X, Y, Z) of the samples ``s`` (module doc, step 1)."""
    from scipy.optimize import nnls

    rng = np.random.default_rng(seed)
    p = _fit_y(s, lobes, rng, max_samples)
    sub = s if len(s) <= max_samples else s.subset(rng.choice(len(s), max_samples, replace=False))
    shapes = _shapes(p, lobes, sub.wi, sub.wo) * sub.weight[:, None]
    scales = np.ones((3, 1 + lobes))
    for k in (0, 2):
        scales[k], _ = nnls(shapes, sub.f[:, k] * sub.weight)
    kd_y = math.exp(p[0])
    kd = scales[:, 0] * kd_y
    out_lobes = []
    for j in range(lobes):
        logm, a, logn = p[1 + 3 * j : 4 + 3 * j]
        n = math.exp(logn)
        m = scales[:, 1 + j] * math.exp(logm)  # per channel
        cxy = np.power(np.maximum(m, 0.0), 1.0 / n)
        sign = LOBE_SIGNS[j]
        nn = np.full(3, n)
        out_lobes.append(LafortuneLobe(sign * cxy, sign * cxy, a * cxy, nn))
    return LafortuneModel(kd=np.asarray(kd, float), lobes=tuple(out_lobes))


def texel_errors(s: Samples, model: LafortuneModel, n_texels: int) -> np.ndarray:
    """Σ over each texel's samples of the squared radiance residual (all three channels)."""
    r = (evaluate(model, s.wi, s.wo) - s.f) * s.weight[:, None]
    return np.bincount(s.texel, weights=(r * r).sum(axis=1), minlength=n_texels)


def _texel_features(s: Samples, model: LafortuneModel, n_texels: int) -> np.ndarray:
    """Per texel, the least-squares scale of the model's diffuse and glossy parts per channel."""
    diffuse = np.broadcast_to(model.kd / math.pi, s.f.shape)
    glossy = evaluate(model, s.wi, s.wo) - diffuse
    w2 = s.weight**2
    feats = []
    for part in (diffuse, glossy):
        num = np.stack(
            [np.bincount(s.texel, part[:, k] * s.f[:, k] * w2, n_texels) for k in range(3)], 1
        )
        den = np.stack([np.bincount(s.texel, part[:, k] ** 2 * w2, n_texels) for k in range(3)], 1)
        feats.append(num / np.maximum(den, 1e-30))
    return np.concatenate(feats, axis=1)


def _two_means(x: np.ndarray, rng: np.random.Generator, rounds: int = 20) -> np.ndarray:
    """Labels 0/1 of a 2-means split, started along the first principal component."""
    xs = (x - x.mean(0)) / np.maximum(x.std(0), 1e-12)
    _, _, vt = np.linalg.svd(xs - xs.mean(0), full_matrices=False)
    proj = xs @ vt[0]
    lab = (proj > np.median(proj)).astype(int)
    for _ in range(rounds):
        c = np.stack(
            [
                xs[lab == g].mean(0) if (lab == g).any() else xs[rng.integers(len(xs))]
                for g in (0, 1)
            ]
        )
        new = np.argmin(((xs[:, None, :] - c[None]) ** 2).sum(-1), axis=1)
        if np.array_equal(new, lab):
            break
        lab = new
    return lab


@dataclass
class ClusterResult:
    models: list[LafortuneModel]
    assignment: np.ndarray  # (n_texels,) cluster of each texel, −1 without samples
    errors: list[float]  # total radiance residual per cluster


def cluster(
    s: Samples,
    n_texels: int,
    k: int,
    lobes: int = 1,
    seed: int = 0,
    rounds: int = 3,
    progress=None,
) -> ClusterResult:
    """Lensch's split-and-recluster into ``k`` basis materials (module doc, step 2)."""
    rng = np.random.default_rng(seed)
    has = np.bincount(s.texel, minlength=n_texels) > 0
    assign = np.where(has, 0, -1)
    models = [fit_lafortune(s, lobes, seed)]

    def refit(assign):
        out = []
        for c in range(len(models)):
            texels = assign == c
            sel = texels[s.texel]
            out.append(
                fit_lafortune(s.subset(sel), lobes, seed + c) if sel.sum() > 20 else models[c]
            )
        return out

    def reassign():
        errs = np.stack([texel_errors(s, m, n_texels) for m in models], axis=1)
        return np.where(has, np.argmin(errs, axis=1), -1), errs

    while len(models) < k:
        errs = [texel_errors(s, m, n_texels)[assign == c].sum() for c, m in enumerate(models)]
        worst = int(np.argmax(errs))
        members = np.flatnonzero(assign == worst)
        if members.size < 4:
            break
        feats = _texel_features(s, models[worst], n_texels)[members]
        lab = _two_means(feats, rng)
        new_id = len(models)
        assign[members[lab == 1]] = new_id
        models.append(models[worst])
        models = refit(assign)
        for _ in range(rounds):
            new, _ = reassign()
            if np.array_equal(new, assign):
                break
            assign = new
            models = refit(assign)
        if progress is not None:
            progress(len(models) / max(k, 1), f"{len(models)} of {k} basis materials")
    final, errs = reassign()
    if not np.array_equal(final, assign):
        assign = final
        models = refit(assign)
        _, errs = reassign()
    totals = [float(errs[assign == c, c].sum()) for c in range(len(models))]
    return ClusterResult(models, assign, totals)


def project(s: Samples, models: list[LafortuneModel], n_texels: int) -> np.ndarray:
    """Non-negative weights (n_texels, K) of every texel on the basis models (step 3)."""
    from scipy.optimize import nnls

    K = len(models)
    basis = np.stack([evaluate(m, s.wi, s.wo) for m in models], axis=-1)  # (N, 3, K)
    basis = basis * s.weight[:, None, None]
    target = s.f * s.weight[:, None]
    order = np.argsort(s.texel, kind="stable")
    tex_sorted = s.texel[order]
    starts = np.searchsorted(tex_sorted, np.arange(n_texels + 1))
    weights = np.zeros((n_texels, K))
    for t in range(n_texels):
        a, b = starts[t], starts[t + 1]
        if b == a:
            continue
        idx = order[a:b]
        A = basis[idx].reshape(-1, K)
        y = target[idx].reshape(-1)
        weights[t], _ = nnls(A, y)
    return weights
