"""Filter bases and duals of the light-source rig (thesis §6.3-6.4, eq. 6.2, 6.8).

Tolerances: the bases and duals are piecewise quadratics, so every product is a piecewise
quartic that scipy's adaptive quadrature (given the breakpoints) and Gauss-Legendre per piece
integrate to rounding error (~1e-16 per piece); 1e-12 leaves room for the accumulated rounding
of the SVD / Gram inversions that built the duals.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from engine.rigs.light_source import bases as B
from engine.rigs.light_source import profiles as P

RNG = np.random.default_rng(20040601)
DUALS = ("moment", "half_knot")


def _quad(f, lo, hi, breaks):
    pts = [b for b in breaks if lo < b < hi]
    val, err = integrate.quad(f, lo, hi, points=pts or None, epsabs=1e-13, epsrel=1e-13, limit=400)
    assert err < 1e-12
    return val


def test_bellq_is_eq_6_8():
    x = RNG.uniform(-1.5, 1.5, 2000)
    a = np.abs(x)
    ref = np.where(a <= 0.5, 1 - 2 * x**2, np.where(a <= 1, 2 * (a - 1) ** 2, 0.0))
    assert np.allclose(P.phi_bellq(x), ref, atol=1e-15)


def test_bspline_is_the_thesis_form():
    y = RNG.uniform(-1.3, 1.3, 2000)
    assert np.allclose(P.phi_bspline(1.5 * y), P.phi_bspline_thesis(y), atol=1e-15)


@pytest.mark.parametrize("kind", P.KINDS)
def test_partition_of_unity_and_unit_integral(kind):
    x = RNG.uniform(-3, 3, 5000)
    s = sum(P.profile(kind)(x - m) for m in range(-6, 7))
    assert np.max(np.abs(s - 1)) < 1e-14
    assert P.profile(kind).total == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("dual", DUALS)
def test_bellq_dual_biorthogonality_by_quadrature(dual):
    """eq. 6.2: ∫ φ'(x) φ_bellq(x − j) dx = δ_0j for all j (only |j| ≤ 2 can be non-zero)."""
    f = P.BELLQ_DUALS[dual]
    breaks = list(np.arange(-3, 3.01, 0.25))
    for j in range(-4, 5):
        val = _quad(lambda x, j=j: float(f(x) * P.BELLQ(x - j)), -3.0, 3.0, breaks)
        assert val == pytest.approx(1.0 if j == 0 else 0.0, abs=1e-12), j


@pytest.mark.parametrize("dual", DUALS)
def test_bellq_dual_support_and_c1(dual):
    f = P.BELLQ_DUALS[dual]
    out = np.concatenate([np.linspace(-4, -2, 50), np.linspace(2, 4, 50)])
    assert np.all(f(out) == 0)
    assert f.left == -2 and f.right == 2  # 4 spacings: the acquisition width of table 6.2
    eps = 1e-7
    for b in f.breakpoints():
        left, right = float(f(b - eps)), float(f(b + eps))
        assert abs(left - right) < 1e-6  # continuous
        dl = (f(b - eps) - f(b - 2 * eps)) / eps
        dr = (f(b + 2 * eps) - f(b + eps)) / eps
        assert abs(dl - dr) < 1e-5  # C¹
    assert np.allclose(f(-f.breakpoints()), f(f.breakpoints()), atol=1e-15)  # even


@pytest.mark.parametrize("dual", DUALS)
def test_dual_partition_of_unity(dual):
    """Σ_m φ'(x − m) = 1: the adjoint reproduces constants (power conservation)."""
    x = RNG.uniform(-2, 2, 5000)
    s = sum(P.BELLQ_DUALS[dual](x - m) for m in range(-6, 7))
    assert np.max(np.abs(s - 1)) < 1e-13


def test_first_moment_only_for_the_moment_dual():
    x = RNG.uniform(-2, 2, 5000)
    lin = {d: sum(m * P.BELLQ_DUALS[d](x - m) for m in range(-6, 7)) for d in DUALS}
    assert np.max(np.abs(lin["moment"] - x)) < 1e-12
    assert np.max(np.abs(lin["half_knot"] - x)) > 0.01  # the reason it is not the default


def test_derivation_reproduces_the_rational_dual_and_norms():
    half = P.derive_bellq_dual(0.5, 0)
    x = np.linspace(-2.5, 2.5, 2001)
    assert half.free == 0 and half.residual < 1e-13
    assert np.max(np.abs(half.profile(x) - P.BELLQ_DUAL_HALF_KNOT(x))) < 1e-13
    assert half.coeffs == pytest.approx([7 / 416, -189 / 416, 23 / 16], abs=1e-14)
    mom = P.derive_bellq_dual(0.25, 1)
    assert mom.free == 1 and mom.residual < 1e-13
    assert np.max(np.abs(mom.profile(x) - P.BELLQ_DUAL(x))) == 0
    # noise gain: the documented norms, both above the infinite orthogonal dual (1.1702)
    assert half.norm == pytest.approx(1.18369, abs=1e-5)
    assert mom.norm == pytest.approx(1.17325, abs=1e-5)
    xs = np.linspace(-2, 2, 400001)
    norm = math.sqrt(np.trapz(P.BELLQ_DUAL(xs) ** 2, xs))
    assert norm == pytest.approx(mom.norm, abs=1e-6)


def test_piecewise_quadratic_antiderivatives():
    p = P.BELLQ_DUAL
    xs = np.linspace(-2.5, 2.5, 50001)
    f = p(xs)
    c1 = np.concatenate([[0], np.cumsum((f[1:] + f[:-1]) / 2 * np.diff(xs))])
    assert np.max(np.abs(p.integral(xs) - c1)) < 1e-8
    c2 = np.concatenate([[0], np.cumsum((c1[1:] + c1[:-1]) / 2 * np.diff(xs))])
    assert np.max(np.abs(p.integral2(xs) - c2)) < 1e-8
    assert p.integral(10.0) == pytest.approx(p.total, abs=1e-15)


def test_gram_matrices():
    assert P.gram_toeplitz("bspline") == pytest.approx([11 / 20, 13 / 60, 1 / 120], abs=1e-15)
    assert P.gram_toeplitz("bellq") == pytest.approx([23 / 30, 7 / 60], abs=1e-15)
    g01 = _quad(
        lambda x: float(P.BSPLINE(x) * P.BSPLINE(x - 1)), -2, 3, [-1.5, -0.5, 0.5, 1.5, 2.5]
    )
    assert g01 == pytest.approx(13 / 60, abs=1e-14)
    g = P.gram_matrix("bspline", 6)
    assert g.shape == (6, 6) and np.allclose(g, g.T) and g[0, 3] == 0


def _gl_nodes(lo, hi, step, order=4):
    gx, gw = np.polynomial.legendre.leggauss(order)
    e = np.arange(lo, hi + 1e-9, step)
    mid, half = (e[:-1] + e[1:]) / 2, step / 2
    return (mid[:, None] + half * gx).ravel(), np.tile(half * gw, mid.size)


@pytest.mark.parametrize("kind", P.KINDS)
def test_finite_grid_duals_are_biorthogonal(kind):
    """eq. 6.2 on a finite grid, edge filters included (bspline: through the inverse Gram)."""
    b = B.FilterBasis1D(kind, 2.5, 7, offset=1.0)
    # node pieces of h/4 starting at a centre: aligned with every breakpoint of Φ and Φ'
    x, w = _gl_nodes(b.centres[0] - 20.0, b.centres[-1] + 20.0, 2.5 / 4)
    m = (b.dual_functions(x) * w[:, None]).T @ b.phi(x)
    assert np.max(np.abs(m - np.eye(7))) < 1e-12


def test_2d_tensor_biorthogonality():
    g = B.make_grid("bellq", 12.0, (4, 3), offset=(1.5, -2.0))
    x, wx = _gl_nodes(g.u.centres[0] - 9, g.u.centres[-1] + 9, 0.75)
    y, wy = _gl_nodes(g.v.centres[0] - 9, g.v.centres[-1] + 9, 0.75)
    uu, vv = np.meshgrid(x, y, indexing="ij")
    ww = np.outer(wx, wy)
    dual = g.dual_functions(uu, vv).reshape(-1, 12)
    phi = g.phi(uu, vv).reshape(-1, 12)
    m = (dual * ww.reshape(-1, 1)).T @ phi
    assert np.max(np.abs(m - np.eye(12))) < 1e-12


def test_reproduction_of_constants_bellq():
    """Σ_m ⟨Φ'_m, 1⟩ Φ_m = 1 on the grid's span, and the adjoint weight h·Σ_m Φ'_m = 1 inside."""
    b = B.FilterBasis1D("bellq", 5.0, 9)
    x = np.linspace(b.centres[0], b.centres[-1], 1001)
    assert np.max(np.abs(b.phi(x).sum(axis=1) - 1)) < 1e-14
    inner = np.linspace(b.centres[1], b.centres[-2], 1001)  # all duals overlapping present
    assert np.max(np.abs(5.0 * b.dual_functions(inner).sum(axis=1) - 1)) < 1e-13


def test_bspline_boundary_weight_and_padding():
    """The documented adjoint weights of the finite-grid B-spline projection (bases docstring)."""

    def weight(count, pad, x_in_spacings):
        b = B.FilterBasis1D("bspline", 1.0, count).padded(pad)
        a = b.dual_matrix[:, pad : pad + count]  # only the measured filters carry data
        meas = B.FilterBasis1D("bspline", 1.0, count)
        return meas.phi(x_in_spacings) @ a.sum(axis=0)

    c0 = -3.0  # first centre of a 7-grid
    assert weight(7, 0, np.array([c0]))[0] == pytest.approx(1.2184, abs=1e-4)
    x = np.linspace(c0 + 2.5, -c0 - 2.5, 201)
    err0 = np.max(np.abs(weight(7, 0, x) - 1))
    assert err0 == pytest.approx(0.0323, abs=5e-4)
    err3 = np.max(np.abs(weight(7, 3, x) - 1))
    assert err3 < 0.43**3 * err0 * 1.2
    assert np.max(np.abs(weight(7, 8, x) - 1)) < 1e-3


@pytest.mark.parametrize("kind", P.KINDS)
def test_overlapping_matches_dense_evaluation(kind):
    b = B.FilterBasis1D(kind, 3.0, 6, offset=-1.0)
    x = RNG.uniform(-20, 20, 3000)
    idx, val = b.overlapping(x)
    dense = np.zeros((x.size, b.count))
    np.add.at(dense, (np.repeat(np.arange(x.size), idx.shape[1]), idx.ravel()), val.ravel())
    assert np.allclose(dense, b.phi(x), atol=1e-15)


def test_grid_geometry_follows_table_6_2():
    g = B.make_grid("bellq", 30.0, (9, 7))
    assert g.u.spacing == 7.5 and g.u.reconstruction_width == 15.0
    assert g.u.acquisition_width == 30.0
    assert np.allclose(g.u.centres, 7.5 * np.arange(-4, 5))
    assert np.allclose(g.v.centres, 7.5 * np.arange(-3, 4))
    gc = B.make_grid("bspline", 49.0, (13, 9))  # table 6.3, car headlight (ACME)
    assert gc.kind == "bspline" and gc.shape == (13, 9)
    assert gc.u.spacing == pytest.approx(49 / 3) and gc.u.reconstruction_width == pytest.approx(49)
    assert B.make_grid("bellq", 10.0, (9, 9)).u.spacing == 2.5  # 10 mm filter, setup A
    assert g.u.cell_count == 10 and gc.u.cell_count == 15  # 1/4 resp. 1/9 cells (fig. 6.12)


def test_split_exposures_and_film_images():
    g = B.make_grid("bellq", 30.0, (5, 5))
    u = RNG.uniform(-20, 20, 500)
    v = RNG.uniform(-20, 20, 500)
    f = g.filter_transmittance(u, v)
    pos, neg = B.split_filter(f)
    assert np.all(pos >= 0) and np.all(neg >= 0) and np.allclose(pos - neg, f)
    assert np.allclose(B.combine_exposures(pos, neg), f)
    film = g.film_images(128)
    # sampled at pixel centres, which miss the peak at 0 by half a pixel
    assert film["scale"] == pytest.approx(float(P.BELLQ_DUAL(0.0)) ** 2, rel=5e-3)
    assert max(film["positive"].max(), film["negative"].max()) == pytest.approx(1.0)
    assert film["negative"].max() > 0.1
    fb = B.make_grid("bspline", 49.0, (3, 3)).film_images(64)
    assert fb["negative"].max() == 0.0


def test_apply_dual_recovers_span_coefficients():
    """B-spline grid, f = Σ c_ij Φ_ij: measured through Φ_ij, the dual gives D = h_u h_v c."""
    g = B.FilterGrid(B.FilterBasis1D("bspline", 2.0, 5), B.FilterBasis1D("bspline", 3.0, 4))
    c = RNG.normal(size=(5, 4))
    xu, wu = _gl_nodes(-12, 12, 1.0)
    xv, wv = _gl_nodes(-12, 12, 1.5)
    pu, pv = g.u.phi(xu), g.v.phi(xv)  # (Nu, 5), (Nv, 4)
    f = pu @ c @ pv.T  # f on the node grid
    raw = np.einsum("a,b,ai,bj,ab->ij", wu, wv, pu, pv, f)
    d = g.apply_dual(raw[:, :, None, None] * np.ones((1, 1, 2, 3)))
    assert np.allclose(d[:, :, 1, 2], 2.0 * 3.0 * c, atol=1e-12)
