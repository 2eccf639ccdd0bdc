"""The hierarchical BSSRDF model (thesis §7.2–7.3, §7.8): known answer, structure, I/O."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.translucency.mesh_prep import check_closed_manifold, icosphere, prepare_mesh
from engine.rigs.translucency.model_io import read_translucency_model, write_translucency_model
from engine.rigs.translucency.relight import DirectionalLight, relight
from engine.rigs.translucency.shared_pattern import SharedPatternProduct, drjit_llvm_available
from engine.rigs.translucency.synthetic import _dipole_Rd, direct_radiosity, synthetic_model

# a homogeneous medium whose transport length 1/σ't (4–6.7 mm) is about twice the edge
# (2.3 mm): the accuracy of the two-level model scales with edge · σ't (docs)
MEDIUM = ((0.25, 0.2, 0.15), (0.002, 0.004, 0.008), 1.3)
OMEGA = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])


def rd(r):
    return _dipole_Rd(r, *MEDIUM)


def smooth_light(p):
    return (0.5 + 0.5 * (p @ OMEGA) / np.linalg.norm(p, axis=1))[:, None] * np.ones(3)


@pytest.fixture(scope="module")
def model():
    v, f = icosphere(15.0, 3)
    prep = prepare_mesh(v, f, target_vertices=10**6)
    return synthetic_model(prep, rd, eta=MEDIUM[2])


def test_known_answer_synthetic_relight_reproduces_the_Rd_integral(model):
    prep = model.prep
    b = relight(model, smooth_light(prep.ext_point)).texel
    sel = np.random.default_rng(0).choice(prep.n_core, 60, replace=False)
    ref = direct_radiosity(prep, rd, smooth_light, prep.ext_point[sel], subdivisions=10)
    rel = b[sel] / ref - 1.0
    rms = np.sqrt((rel**2).mean(axis=0))
    # measured (642-vertex sphere r = 15 mm, texel 1 mm, these 60 texels), R / G / B: rms
    # 0.40 / 0.28 / 0.15 %, median |error| 0.20 / 0.14 / 0.07 %, mean −0.05 / −0.04 / −0.03 %,
    # max 1.2 / 0.9 / 0.5 % (another 100 texels: rms 0.48 / 0.34 / 0.18 %, max 1.8 %). Without
    # the T_ρ calibration (the thesis' T_ρ = 1): rms 1.15 / 0.80 / 0.41 %, mean +1.05 / +0.70 /
    # +0.31 % — the interpolated global term's bias, asserted below. The bounds sit just above
    # the measurement so that a regression shows; the goal is 1 %.
    assert (rms < 0.006).all(), rms
    assert (np.median(np.abs(rel), axis=0) < 0.003).all(), np.median(np.abs(rel), axis=0)
    assert (np.abs(rel.mean(axis=0)) < 0.002).all(), rel.mean(axis=0)
    assert (np.abs(rel).max(axis=0) < 0.02).all(), np.abs(rel).max(axis=0)


def test_uncalibrated_global_term_overestimates_by_interpolation(model):
    """The thesis' T_ρ = 1: B^g0 sampled at the vertices and interpolated over the faces
    overestimates a convex response from outside the window — the bias the calibration of
    ``synthetic_model`` removes (docs/translucency-model.md)."""
    prep = model.prep
    plain = synthetic_model(prep, rd, eta=MEDIUM[2], calibrate=False)
    b = relight(plain, smooth_light(prep.ext_point)).texel
    sel = np.random.default_rng(0).choice(prep.n_core, 60, replace=False)
    ref = direct_radiosity(prep, rd, smooth_light, prep.ext_point[sel], subdivisions=10)
    mean = (b[sel] / ref - 1.0).mean(axis=0)
    # measured +1.05 / +0.70 / +0.31 %: positive, largest for the widest R_d (red)
    assert (mean > 0.002).all() and mean[0] > mean[1] > mean[2], mean
    assert model.info["calibration"]["T_rho_mean"][0] < 1.0, model.info["calibration"]


def test_F0_has_zero_diagonal_and_is_reciprocal(model):
    for c in range(3):
        f = model.F0(c).toarray()
        assert np.all(np.diag(f) == 0)
        r = f * (3.0 / model.prep.fan_area)[:, None]  # area-normalised: R_d(v_i, v_j)
        both = (f > 0) & (f.T > 0)
        assert both.sum() > 0.9 * (f > 0).sum()
        np.testing.assert_allclose(r[both], r.T[both], rtol=1e-5)


def test_relight_is_linear(model):
    rng = np.random.default_rng(1)
    ne = len(model.prep.ext_point)
    e1, e2 = rng.random((ne, 3)), rng.random((ne, 3))
    b = relight(model, 2.0 * e1 + 0.5 * e2).texel
    b12 = 2.0 * relight(model, e1).texel + 0.5 * relight(model, e2).texel
    np.testing.assert_allclose(b, b12, rtol=1e-4, atol=1e-6 * np.abs(b).max())


@pytest.mark.skipif(not drjit_llvm_available(), reason="no Dr.Jit LLVM backend")
def test_shared_pattern_product_equals_the_scipy_interleaved_product(model):
    v = model.n_vertices
    x = np.random.default_rng(2).random((v, 3)).astype(np.float32)
    ref = (model.F0T_interleaved @ x.ravel()).reshape(v, 3)
    prod = model.F0T_product(backend="drjit")
    assert prod.backend == "drjit" and prod.precision == "float32"
    y = prod(x)
    np.testing.assert_allclose(y, ref, rtol=1e-5, atol=1e-6 * np.abs(ref).max())
    # float16 values: at most 2⁻¹¹ relative per entry, far less on the sums
    half = model.F0T_product("float16", backend="drjit")
    assert half.precision == "float16"
    np.testing.assert_allclose(half(x), ref, rtol=0, atol=5e-4 * np.abs(ref).max())
    # whole frames against today's scipy product
    ne = len(model.prep.ext_point)
    e = np.random.default_rng(3).random((ne, 3)).astype(np.float32)
    a, b = relight(model, e, backend="drjit").texel, relight(model, e, backend="scipy").texel
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6 * np.abs(b).max())


def test_shared_pattern_product_scipy_fallback_and_padding():
    rng = np.random.default_rng(4)
    rows = np.concatenate([np.zeros(150, int), rng.integers(0, 7, 40)])  # a row of 3 segments
    cols = rng.integers(0, 11, len(rows))
    vals = rng.normal(size=(len(rows), 3)).astype(np.float32)  # duplicates are summed
    x = rng.normal(size=(11, 3)).astype(np.float32)
    ref = np.stack(
        [np.bincount(rows, vals[:, c] * x[cols, c], minlength=7) for c in range(3)], axis=1
    )
    sc = SharedPatternProduct(rows, cols, vals, 7, 11, backend="scipy", precision="float16")
    assert sc.backend == "scipy" and sc.precision == "float32"
    np.testing.assert_allclose(sc(x), ref, rtol=1e-5, atol=1e-5)
    if drjit_llvm_available():
        dr_ = SharedPatternProduct(rows, cols, vals, 7, 11, backend="drjit")
        np.testing.assert_allclose(dr_(x), ref, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(dr_._scipy(x), ref, rtol=1e-5, atol=1e-5)  # read back


def test_lights_give_fresnel_weighted_irradiance(model):
    light = DirectionalLight((0.0, 0.0, 1.0), (1.0, 1.0, 1.0))
    b = relight(model, [light])
    assert b.vertex.shape == (model.n_vertices, 3)
    top = model.prep.vertices[:, 2] > 14.0
    bottom = model.prep.vertices[:, 2] < -14.0
    assert (b.vertex[top] > 10 * b.vertex[bottom]).all()


def test_model_folder_round_trip_and_broken_folder(model, tmp_path):
    write_translucency_model(tmp_path / "m", model)
    back = read_translucency_model(tmp_path / "m")
    e = smooth_light(model.prep.ext_point)
    np.testing.assert_allclose(relight(back, e).texel, relight(model, e).texel, rtol=1e-6)
    assert (tmp_path / "m" / "atlas_mesh.obj").exists()
    with pytest.raises(BadInput, match="not a model folder"):
        read_translucency_model(tmp_path / "nothing")
    import json

    idx = json.loads((tmp_path / "m" / "model.json").read_text())
    idx["arrays"]["kernels"]["shape"] = [1, 2]
    (tmp_path / "m" / "model.json").write_text(json.dumps(idx))
    with pytest.raises(BadInput, match="kernels"):
        read_translucency_model(tmp_path / "m")


def test_open_and_non_manifold_meshes_are_refused():
    v, f = icosphere(10.0, 1)
    with pytest.raises(BadInput, match="open mesh"):
        check_closed_manifold(v, f[1:])
    with pytest.raises(BadInput, match="open mesh"):
        prepare_mesh(v, f[1:])
    extra = np.vstack([f, [[f[0, 0], f[0, 1], len(v)]]])
    with pytest.raises(BadInput, match="non-manifold"):
        check_closed_manifold(np.vstack([v, [[0, 0, 20.0]]]), extra)
    with pytest.raises(BadInput, match="orientation"):
        check_closed_manifold(v, np.vstack([f[:1, ::-1], f[1:]]))


def test_atlas_borders_cover_the_kernel_windows(model):
    prep = model.prep
    win = model.plan.window
    # every core texel's 7×7 window lies in its chart or the chart's dilated border, except
    # where the atlas' own edge cuts it: a few % of entries at most
    assert (win >= 0).mean() > 0.97
    np.testing.assert_allclose(prep.ext_area[: prep.n_core].sum(), 4 * np.pi * 15.0**2, rtol=0.01)
