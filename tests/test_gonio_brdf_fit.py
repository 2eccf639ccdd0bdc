"""The spatially varying Lafortune fit (svbrdf_fit.py) on samples of known BRDFs.

Samples are drawn from Lafortune models in pbrt's convention (lafortune.evaluate), so every
bound below is against an exact truth; noise is multiplicative Gaussian where a test says so.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.rigs.gonio_brdf import svbrdf_fit as S
from engine.rigs.gonio_brdf.lafortune import LafortuneModel, directional_albedo, evaluate

BLUE = LafortuneModel.from_table(
    {
        "kd": [0.3, 0.35, 0.5],
        "lobes": [{"cx": [-0.9, -0.92, -0.95], "cy": [-0.9, -0.92, -0.95],
                   "cz": [0.9, 0.92, 0.95], "n": [20, 20, 20]}],
    }
)  # fmt: skip
ORANGE = LafortuneModel.from_table(
    {
        "kd": [0.6, 0.5, 0.2],
        "lobes": [{"cx": [-0.7] * 3, "cy": [-0.7] * 3, "cz": [0.7] * 3, "n": [5.0] * 3}],
    }
)


def _hemi(rng, n):
    u, v = rng.random(n), rng.random(n)
    ct = np.sqrt(1 - 0.95 * u)
    st = np.sqrt(1 - ct**2)
    p = 2 * math.pi * v
    return np.stack([st * np.cos(p), st * np.sin(p), ct], 1)


def _pairs(rng, n, near_mirror=0.3):
    wi, wo = _hemi(rng, n), _hemi(rng, n)
    k = rng.random(n) < near_mirror
    wo[k] = np.stack([-wi[k, 0], -wi[k, 1], wi[k, 2]], 1) + 0.1 * rng.normal(size=(k.sum(), 3))
    wo[k, 2] = np.abs(wo[k, 2])
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    return wi, wo


def _rel_rms(a: LafortuneModel, b: LafortuneModel, rng) -> float:
    wi, wo = _pairs(rng, 20000)
    fa, fb = evaluate(a, wi, wo), evaluate(b, wi, wo)
    return float(np.sqrt(((fa - fb) ** 2).sum() / (fb**2).sum()))


def test_one_lobe_model_is_recovered_exactly_without_noise():
    rng = np.random.default_rng(0)
    wi, wo = _pairs(rng, 30000)
    s = S.Samples(evaluate(BLUE, wi, wo), wi, wo, np.zeros(len(wi), np.int64))
    fit = S.fit_lafortune(s, lobes=1)
    # noise-free samples of a model the fit can represent: only the optimiser's tolerance
    assert _rel_rms(fit, BLUE, np.random.default_rng(1)) < 1e-3
    assert np.allclose(fit.kd, BLUE.kd, rtol=1e-3)
    assert np.allclose(fit.lobes[0].n, 20.0, rtol=1e-3)


def test_two_materials_are_clustered_and_projected():
    rng = np.random.default_rng(1)
    n_tex, views = 2000, 16
    label = (np.arange(n_tex) >= n_tex // 2).astype(int)
    tex = np.repeat(np.arange(n_tex), views)
    wi, wo = _pairs(rng, n_tex * views)
    f = np.where(label[tex][:, None] == 0, evaluate(BLUE, wi, wo), evaluate(ORANGE, wi, wo))
    f *= 1 + 0.01 * rng.normal(size=f.shape)  # 1 % noise per sample
    s = S.Samples(f, wi, wo, tex)
    res = S.cluster(s, n_tex, 2, lobes=1)
    purity = max((res.assignment == label).mean(), (res.assignment != label).mean())
    assert purity == 1.0
    blue = 0 if res.assignment[0] == 0 else 1
    # 1 % noise over 16 000 samples per material: the models within 1 % relative RMS
    assert _rel_rms(res.models[blue], BLUE, rng) < 0.01
    assert _rel_rms(res.models[1 - blue], ORANGE, rng) < 0.01
    w = S.project(s, res.models, n_tex)
    # a pure texel keeps one weight (BIC); plain NNLS gives about half of them a positive
    # weight on the other material. Measured here: 6.9 % keep a cross weight, mean 4e-4.
    cross = np.concatenate([w[label == 0, 1 - blue], w[label == 1, blue]])
    assert (cross > 0).mean() < 0.15 and cross.mean() < 2e-3
    assert abs(w[label == 0, blue].mean() - 1) < 0.01


def test_a_real_mixture_keeps_both_weights():
    rng = np.random.default_rng(2)
    n_tex, views = 400, 16
    tex = np.repeat(np.arange(n_tex), views)
    wi, wo = _pairs(rng, n_tex * views)
    t = np.linspace(0, 1, n_tex)[tex][:, None]
    f = (1 - t) * evaluate(BLUE, wi, wo) + t * evaluate(ORANGE, wi, wo)
    f *= 1 + 0.005 * rng.normal(size=f.shape)
    s = S.Samples(f, wi, wo, tex)
    w = S.project(s, [BLUE, ORANGE], n_tex)
    truth = np.linspace(0, 1, n_tex)
    mid = (truth > 0.1) & (truth < 0.9)
    assert np.all(w[mid] > 0)
    # 0.5 % noise, 48 residuals per texel: weights within 0.03 of the true mix
    assert np.abs(w[mid, 1] - truth[mid]).max() < 0.03


def test_a_diffuse_material_gets_no_lobe():
    rng = np.random.default_rng(3)
    wi, wo = _pairs(rng, 20000)
    kd = np.array([0.2, 0.3, 0.6])
    f = np.broadcast_to(kd / math.pi, (len(wi), 3)) * (1 + 0.02 * rng.normal(size=(len(wi), 3)))
    fit = S.fit_lafortune(S.Samples(f, wi, wo, np.zeros(len(wi), np.int64)), lobes=1)
    # the model selection: a lobe fitted to 2 % noise removes < 5 % of the residual
    assert np.all(fit.lobes[0].cx == 0) or np.allclose(
        evaluate(fit, wi, wo), kd / math.pi, rtol=0.02
    )
    assert np.allclose(fit.kd, kd, rtol=0.01)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fitted_lobes_are_reciprocal_and_conserve_energy(seed):
    rng = np.random.default_rng(seed)
    wi, wo = _pairs(rng, 20000, near_mirror=0.5)
    # a glossy truth with a lobe brighter than the normalised bound: data the fit must not
    # follow into an albedo above 1
    f = evaluate(BLUE, wi, wo) * (1 + 0.05 * rng.normal(size=(len(wi), 3)))
    fit = S.fit_lafortune(S.Samples(f, wi, wo, np.zeros(len(wi), np.int64)), lobes=2, seed=seed)
    a, b = _hemi(rng, 5000), _hemi(rng, 5000)
    assert np.allclose(evaluate(fit, a, b), evaluate(fit, b, a), rtol=1e-12, atol=0)
    albedo = directional_albedo(fit, np.array([[0.0, 0.0, 1.0], [0.8, 0.0, 0.6]]))
    assert np.all(albedo <= 1.0 + 1e-6), albedo


def test_lobe_parameters_stay_in_the_normalised_range():
    rng = np.random.default_rng(4)
    wi, wo = _pairs(rng, 10000)
    s = S.Samples(evaluate(ORANGE, wi, wo), wi, wo, np.zeros(len(wi), np.int64))
    fit = S.fit_lafortune(s, lobes=1)
    lobe = fit.lobes[0]
    # Cz ≤ |Cxy| and C^n ≤ (n + 2)/(2π) per channel (chroma scales may lift one channel a
    # little above the Y-fitted ρs, hence the factor)
    assert np.all(lobe.cz <= np.abs(lobe.cx) + 1e-12)
    assert np.all(np.abs(lobe.cx) ** lobe.n <= 1.5 * (lobe.n + 2) / (2 * math.pi))
