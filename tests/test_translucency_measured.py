"""The measured path of the hierarchical BSSRDF (thesis §7.5–7.7): known answers.

Responses are rows of the dense synthetic R (a dipole R_d on a 642-vertex sphere) with 50 or
70 % of the spots removed, each remaining response seen by two cameras at ±60° from the spot
normal (the back of the sphere unseen), noise-free or with 2 % multiplicative noise; the
built model is relit under a smooth irradiance and compared with the full synthetic model.
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.rigs.translucency.measured import (
    MeshGraph,
    build_from_responses,
    fit_two_exponentials,
    interpolate_R,
    log_yuv_to_rgb,
    rgb_to_log_yuv,
)
from engine.rigs.translucency.mesh_prep import icosphere, prepare_mesh
from engine.rigs.translucency.relight import relight
from engine.rigs.translucency.synthetic import _dipole_Rd, synthetic_model

MEDIUM = ((0.25, 0.2, 0.15), (0.002, 0.004, 0.008), 1.3)
OMEGA = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])


def rd(r):
    return _dipole_Rd(r, *MEDIUM)


def smooth_light(p):
    return (0.5 + 0.5 * (p @ OMEGA) / np.linalg.norm(p, axis=1))[:, None] * np.ones(3)


@pytest.fixture(scope="module")
def setup():
    v, f = icosphere(15.0, 3)
    prep = prepare_mesh(v, f, target_vertices=10**6)
    # the reference is the synthetic model of the same discretisation (T_ρ = 1, as the thesis'
    # §7.3): the measured path shares its vertex-sampled, interpolated global term, so the
    # figures below are the measured path's own error (the discretisation's is the synthetic
    # test's, tests/test_translucency_model.py)
    syn = synthetic_model(prep, rd, eta=MEDIUM[2], drop_fraction=0.0, calibrate=False)
    e = smooth_light(prep.ext_point)
    return prep, syn, e, relight(syn, e).texel


def make_responses(prep, removed, noise, seed=0):
    rng = np.random.default_rng(seed)
    v = prep.n_vertices
    pts = prep.vertices
    R = rd(np.linalg.norm(pts[:, None] - pts[None], axis=2))
    lit = np.sort(rng.choice(v, int(round(v * (1 - removed))), replace=False))
    n = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    resp, patches = {}, {}
    for k in lit:
        r = R[k] * (1 + noise * rng.standard_normal((v, 3)))
        ax = np.cross(n[k], rng.normal(size=3))
        ax /= np.linalg.norm(ax)
        vis = np.zeros(v, bool)
        for a in np.deg2rad([60.0, -60.0]):
            vis |= n @ (n[k] * np.cos(a) + np.cross(ax, n[k]) * np.sin(a)) > 0.15
        r[~vis] = np.nan
        resp[int(k)] = r
        d = np.linalg.norm(prep.ext_point - pts[k], axis=1)
        idx = np.argsort(d)[:64]  # the 8×8 neighbourhood of the spot
        val = rd(d[idx]) * (1 + noise * rng.standard_normal((64, 3)))
        patches[int(k)] = (pts[k], idx, val)
    return resp, patches, R


@pytest.mark.parametrize(
    "removed, noise, local, bound_rms, bound_mean",
    # measured (642-vertex sphere, 60 % of the surface unseen per response), R / G / B:
    # default (spot profiles, residual interpolation): rms 0.89 / 0.72 / 0.57 % and 0.91 /
    # 0.73 / 0.59 %, mean +0.70 / +0.59 / +0.47 % and +0.72 / +0.59 / +0.46 %; the thesis'
    # m(d) alone: rms 1.2 / 1.3 / 1.9 % and 3.5 / 4.5 / 4.9 %, mean −1.6 / −2.9 / −3.5 % at
    # (0.7, 2 %) — the bounds sit just above each
    [
        (0.5, 0.0, "profile", 0.012, 0.009),
        (0.7, 0.02, "profile", 0.012, 0.009),
        (0.5, 0.0, "two_exponential", 0.025, 0.015),
        (0.7, 0.02, "two_exponential", 0.055, 0.04),
    ],
)  # fmt: skip
def test_known_answer_measured_relight_matches_the_synthetic_model(
    setup, removed, noise, local, bound_rms, bound_mean
):
    prep, _, e, ref = setup
    resp, patches, _ = make_responses(prep, removed, noise)
    m = build_from_responses(prep, resp, patches, eta=MEDIUM[2], drop_fraction=0.0, local=local)
    rel = relight(m, e).texel / ref - 1.0
    rms = np.sqrt((rel**2).mean(axis=0))
    assert (rms < bound_rms).all(), rms
    assert (np.abs(rel.mean(axis=0)) < bound_mean).all(), rel.mean(axis=0)


@pytest.fixture(scope="module")
def built(setup):
    prep = setup[0]
    resp, patches, R_true = make_responses(prep, 0.6, 0.0, seed=3)
    nc = prep.n_core
    t_true = 1.0 + 0.3 * np.sin(prep.ext_point[:nc, :1] / 3.0) * np.ones(3)
    fv = prep.ext_vertices[:nc]
    far = {}
    for k in list(resp)[:40]:
        t_int = np.einsum("na,nac->nc", prep.ext_bary[:nc], R_true[k][fv])
        far[k] = (np.arange(nc), t_true * t_int)
    m = build_from_responses(prep, resp, patches, far_texels=far, eta=1.3, drop_fraction=1e-3)
    R, info = interpolate_R(prep, resp)
    return resp, R_true, R, info, m, t_true


def test_F0_is_symmetric_with_zero_diagonal_and_interpolation_errors(setup, built):
    prep = setup[0]
    resp, R_true, R, info, m, _ = built
    assert np.isfinite(R).all() and (R > 0).all()
    np.testing.assert_allclose(R, np.swapaxes(R, 0, 1), rtol=1e-6)
    for c in range(3):
        f = m.F0(c).toarray()
        assert np.all(np.diag(f) == 0)
        r = f * (3.0 / prep.fan_area)[:, None]
        both = (f > 0) & (f.T > 0)
        np.testing.assert_allclose(r[both], r.T[both], rtol=1e-5)
    # close points (one-ring pairs of two unlit vertices) by the diagonal neighbours: measured
    # log error mean +0.5 %, rms 3 %; the unseen back side of lit responses +11 % (rms 14 %)
    v = prep.n_vertices
    lit = np.zeros(v, bool)
    lit[list(resp)] = True
    g = MeshGraph.build(prep.vertices, prep.faces)
    a, b = g.edges[:, 0], g.edges[:, 1]
    close = ~lit[a] & ~lit[b]
    err = np.log(R[a[close], b[close], 1] / R_true[a[close], b[close], 1])
    assert abs(err.mean()) < 0.02 and np.sqrt((err**2).mean()) < 0.06, (err.mean(), err.std())
    assert info["observed_fraction_symmetrised"] > info["observed_fraction_raw"]


def test_modulation_texture_is_recovered_from_far_texels(built):
    *_, m, t_true = built
    # t_int comes from the interpolated R, the far texels from the true one: measured median
    # |error| ≈ 0.1 %, max 2.2 % (texels whose face touches unseen entries)
    rel = np.abs(m.T_rho / t_true - 1.0)
    assert np.median(rel) < 0.005 and rel.max() < 0.04, (np.median(rel), rel.max())


def test_colour_space_round_trip_and_two_exponential_fit():
    rgb = np.random.default_rng(0).random((50, 3)) + 0.01
    np.testing.assert_allclose(log_yuv_to_rgb(rgb_to_log_yuv(rgb, 1e-12)), rgb, rtol=1e-9)
    d = np.linspace(0.2, 5.0, 60)
    y = 0.01 * np.exp(-0.3 * d)[:, None] * [1.0, 0.8, 0.5] + 0.05 * np.exp(-2.0 * d)[:, None]
    m = fit_two_exponentials(d, y)
    np.testing.assert_allclose(m(d), y, rtol=0.03)


def test_monte_carlo_responses_give_a_finite_positive_model_ordered_by_absorption():
    from engine.rigs.translucency.media import homogeneous
    from engine.rigs.translucency.transport import impulse_response
    from engine.rigs.translucency.transport import prepare_mesh as tprep

    v, f = icosphere(8.0, 2)
    prep = prepare_mesh(v, f, target_vertices=10**6)
    tm = tprep((prep.vertices, prep.faces))
    rng = np.random.default_rng(0)
    spots = rng.choice(prep.n_vertices, 12, replace=False)
    e = smooth_light(prep.ext_point)
    means = []
    for sa in (0.01, 0.1):
        med = homogeneous((1.0, 1.0, 1.0), (sa, sa, sa), 1.3)
        resp = {
            int(k): impulse_response(tm, med, prep.vertices[k], None, 3000, int(k)) for k in spots
        }
        m = build_from_responses(prep, resp, None, eta=1.3, drop_fraction=1e-3)
        b = relight(m, e).texel
        assert np.isfinite(b).all() and (b > 0).mean() > 0.99
        assert np.isfinite(m.kernels).all() and np.isfinite(m.F0_data).all()
        means.append(b.mean())
    assert means[1] < 0.8 * means[0], means
