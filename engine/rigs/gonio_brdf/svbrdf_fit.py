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
LOBE_MIN_GAIN = 0.05  # fraction of the Lambertian residual a lobe must remove
CORE_RATIO = 0.5  # a core texel's error / the next best model's
CORE_TRIM = 0.1  # the worst-explained fraction of a cluster left out of its fit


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
    """Lobe value for parameters (log ρs, a, log n): ρs·(n+2)/(2π)·(sign·(wi_x wo_x + wi_y
    wo_y) + a·wi_z wo_z)^n — pbrt's (C·…)^n with |Cxy| = (ρs·(n+2)/(2π))^{1/n}, Cz = a·|Cxy|.

    With 0 ≤ a ≤ 1 the bracket is at most cos of the angle to the mirror direction, so the
    lobe's directional albedo is at most ρs ≤ 1 (a normalised Phong lobe, Lafortune 1997 §4):
    the fit cannot buy a closer match at the sampled angles with a lobe that explodes where
    the views did not look (a > 1 makes base^n grow without bound at normal incidence)."""
    logr, a, logn = p
    n = math.exp(logn)
    base = sign * (wi[:, 0] * wo[:, 0] + wi[:, 1] * wo[:, 1]) + a * wi[:, 2] * wo[:, 2]
    pos = base > 0
    out = np.zeros_like(base)
    logm = logr + math.log((n + 2.0) / (2.0 * math.pi))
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
            rho = min(0.9, peak / (j + 1) * 2.0 * math.pi / (nj + 2.0))
            p0 += [math.log(max(rho, 1e-6)), 0.95, math.log(nj)]
        lo = [math.log(1e-6)] + [math.log(1e-8), 0.0, math.log(N_MIN)] * lobes
        hi = [math.log(2.0)] + [0.0, 1.0, math.log(N_MAX)] * lobes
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
    # Model selection: lobes must explain a real part of what a Lambertian leaves over, or
    # they fit noise and stray mixed pixels (a narrow spike through a few outliers, which the
    # BRDF error over all directions then pays for); otherwise the material is diffuse.
    w2 = w * w
    kd_only = math.pi * float((w2 * fy).sum() / max(w2.sum(), 1e-300))
    cost0 = 0.5 * float((((kd_only / math.pi) - fy) * w) ** 2 @ np.ones_like(fy))
    if best.cost > (1.0 - LOBE_MIN_GAIN) * cost0:
        x = best.x.copy()
        x[0] = math.log(max(kd_only, 1e-6))
        for j in range(lobes):
            x[1 + 3 * j] = math.log(1e-8)
        return x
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
    # lobes the Y fit dropped (model selection) stay out of X and Z too: a vanishing column
    # would take any scale and fit the chroma's noise with a spike
    live = [0] + [1 + j for j in range(lobes) if p[1 + 3 * j] > math.log(1e-7)]
    scales = np.ones((3, 1 + lobes))
    scales[:, [c for c in range(1 + lobes) if c not in live]] = 0.0
    for k in (0, 2):
        scales[k, live], _ = nnls(shapes[:, live], sub.f[:, k] * sub.weight)
    kd_y = math.exp(p[0])
    kd = scales[:, 0] * kd_y
    out_lobes = []
    for j in range(lobes):
        logr, a, logn = p[1 + 3 * j : 4 + 3 * j]
        n = math.exp(logn)
        m = scales[:, 1 + j] * math.exp(logr) * (n + 2.0) / (2.0 * math.pi)  # per channel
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


def _refit(s: Samples, n_texels: int, models, assign, lobes: int, seed: int) -> list:
    """Each basis material refitted on its *core* texels: those it explains clearly better
    than any other model (error at most CORE_RATIO of the next best) and not among its
    worst-explained CORE_TRIM. Texels on a boundary between materials see mixed pixels and
    would pull both materials towards each other."""
    errs = np.stack([texel_errors(s, m, n_texels) for m in models], axis=1)
    out = []
    for c in range(len(models)):
        members = assign == c
        core = members.copy()
        if len(models) > 1:
            others = np.delete(errs, c, axis=1).min(axis=1)
            core &= errs[:, c] <= CORE_RATIO * others
        if core.sum() >= 10:
            core &= errs[:, c] <= np.quantile(errs[core, c], 1.0 - CORE_TRIM)
        if core.sum() < max(10, int(0.2 * members.sum())):
            core = members
        sel = core[s.texel]
        out.append(fit_lafortune(s.subset(sel), lobes, seed + c) if sel.sum() > 20 else models[c])
    return out


def _reassign(s: Samples, n_texels: int, models, has: np.ndarray):
    errs = np.stack([texel_errors(s, m, n_texels) for m in models], axis=1)
    return np.where(has, np.argmin(errs, axis=1), -1), errs


def _total(errs: np.ndarray, assign: np.ndarray) -> float:
    ok = assign >= 0
    return float(errs[np.flatnonzero(ok), assign[ok]].sum())


def cluster(
    s: Samples,
    n_texels: int,
    k: int,
    lobes: int = 1,
    seed: int = 0,
    rounds: int = 3,
    progress=None,
) -> ClusterResult:
    """Lensch's split-and-recluster into ``k`` basis materials (module doc, step 2).

    The cluster with the largest error is split two ways and the better result (lower total
    error after refitting and reassigning) is kept: 2-means over its texels' diffuse and
    glossy scales (splits a cluster that holds two similar materials), and its
    worst-explained quarter of texels (splits off a small material that no model explains,
    such as a little glossy region inside a large diffuse one).
    """
    rng = np.random.default_rng(seed)
    has = np.bincount(s.texel, minlength=n_texels) > 0
    assign = np.where(has, 0, -1)
    models = [fit_lafortune(s, lobes, seed)]
    counts = np.bincount(s.texel, minlength=n_texels)

    def settle(models, assign):
        models = _refit(s, n_texels, models, assign, lobes, seed)
        for _ in range(rounds):
            new, _ = _reassign(s, n_texels, models, has)
            if np.array_equal(new, assign):
                break
            assign = new
            models = _refit(s, n_texels, models, assign, lobes, seed)
        new, errs = _reassign(s, n_texels, models, has)
        return models, new, _total(errs, new)

    while len(models) < k:
        errs_all = np.stack([texel_errors(s, m, n_texels) for m in models], axis=1)
        per_cluster = [errs_all[assign == c, c].sum() for c in range(len(models))]
        worst = int(np.argmax(per_cluster))
        members = np.flatnonzero(assign == worst)
        if members.size < 4:
            break
        candidates = []
        lab = _two_means(_texel_features(s, models[worst], n_texels)[members], rng)
        per_sample = errs_all[members, worst] / np.maximum(counts[members], 1)
        lab_worst = (per_sample >= np.quantile(per_sample, 0.75)).astype(int)
        for labels in (lab, lab_worst):
            if labels.min() == labels.max():
                continue
            a = assign.copy()
            a[members[labels == 1]] = len(models)
            candidates.append(settle(models + [models[worst]], a))
        if not candidates:
            break
        models, assign, _ = min(candidates, key=lambda c: c[2])
        if progress is not None:
            progress(len(models) / max(k, 1), f"{len(models)} of {k} basis materials")
    final, errs = _reassign(s, n_texels, models, has)
    if not np.array_equal(final, assign):
        assign = final
        models = _refit(s, n_texels, models, assign, lobes, seed)
        _, errs = _reassign(s, n_texels, models, has)
    totals = [float(errs[assign == c, c].sum()) for c in range(len(models))]
    return ClusterResult(models, assign, totals)


def project(s: Samples, models: list[LafortuneModel], n_texels: int) -> np.ndarray:
    """Non-negative weights (n_texels, K) of every texel on the basis models (step 3).

    Per texel, the non-negative least-squares combination of all basis models competes with
    the best single model (scaled) by the Bayesian information criterion, n·ln(RSS/n) +
    k·ln(n) with n residuals and k non-zero weights: a texel of one material keeps one weight,
    instead of small positive weights on the others that the non-negativity turns from
    zero-mean noise into a bias (a few per cent of every neighbour's colour on each region);
    a real mixture (the bust's patina, a pixel that straddles two materials) lowers the
    residual by far more than the penalty and keeps its weights.
    """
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
        w_full, r_full = nnls(A, y)
        if K == 1:
            weights[t] = w_full
            continue
        aa = (A * A).sum(axis=0)
        ay = A.T @ y
        single = np.maximum(ay / np.maximum(aa, 1e-300), 0.0)
        rss_single = (y * y).sum() - 2 * single * ay + single**2 * aa
        j = int(np.argmin(rss_single))
        n = y.size
        k_full = int((w_full > 0).sum())
        tiny = 1e-300
        bic_full = n * math.log(max(r_full**2, tiny) / n) + k_full * math.log(n)
        bic_one = n * math.log(max(rss_single[j], tiny) / n) + math.log(n)
        if k_full > 1 and bic_one <= bic_full:
            weights[t, j] = single[j]
        else:
            weights[t] = w_full
    return weights
