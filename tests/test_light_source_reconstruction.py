"""Reconstruction, irradiance, E_r and direct illumination of the light-source rig (§6.3, §6.6.2).

Known-answer geometry ("setup B" scaled to test size): d = 750 mm, M 600 × 600 mm at 150 × 150
pixels (4 mm, the thesis' pitch: 1.2 m at 300 px), 7 × 7 views of a 30 mm acquisition filter.
Luminaires (``synthetic``): a Lambertian disk (r = 10 mm, 30 mm behind S, L0 = 1000 W/m²/sr) and
an isotropic point source (1 W/sr, 30 mm behind S) behind a 2 mm pinhole 20 mm behind S. The
tolerances are the errors measured with this geometry (``/tmp``-free: the numbers are in
``docs/light-source-math.md``) times about 1.5; their sources are the projection onto the basis
(the ``u`` resolution of the filters, largest for the point source) and the pixel filter on M.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from engine.rigs.light_source import bases as B
from engine.rigs.light_source import direct as D
from engine.rigs.light_source import profiles as P
from engine.rigs.light_source import reconstruction as R
from engine.rigs.light_source import synthetic as S
from engine.units import MM2_TO_M2

PLANE = R.MeasurementPlane.centred(750.0, (600.0, 600.0), (150, 150))
DISK = S.LambertianDisk(10.0, 30.0, 1000.0)
PINHOLE = S.PinholePointSource(1.0, 30.0, 20.0, 2.0)
DISTANCES = (375.0, 750.0, 1500.0, 3000.0)
RNG = np.random.default_rng(6)


@pytest.fixture(scope="module")
def raws():
    out = {}
    for kind in P.KINDS:
        grid = B.make_grid(kind, 30.0, (7, 7))
        out[kind, "disk"] = (grid, DISK.measure(grid, PLANE, radial=8, angular=32))
        out[kind, "pinhole"] = (grid, PINHOLE.measure(grid, PLANE))
    g_half = B.make_grid("bellq", 30.0, (7, 7), dual="half_knot")
    out["half_knot", "pinhole"] = (g_half, PINHOLE.measure(g_half, PLANE))
    return out


def _targets(lum: str, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Target grid whose rays all cross S inside the grid and M inside its extent."""
    if lum == "disk":
        x = np.linspace(-0.15 * z, 0.15 * z, 31)
        return x, np.ones((31, 31), bool)
    rc = PINHOLE.cone_radius(z)
    x = np.linspace(-0.6 * rc, 0.6 * rc, 31)  # inside the cone, away from its (blurred) edge
    return x, np.hypot(x[:, None], x[None, :]) <= 0.6 * rc


def _rel_err(lf, lum, z, interp="bilinear"):
    x, m = _targets(lum, z)
    ref = (DISK if lum == "disk" else PINHOLE).irradiance(x[:, None], x[None, :], z)
    e = lf.irradiance_parallel(z, x, x, interp)
    return float(np.max(np.abs(e / ref - 1)[m]))


# measured maxima (bilinear): bellq disk 1.1e-3, 3.5e-5 at z = d; pinhole 1.4e-2 (375 mm),
# 4.0e-3, 9.0e-3, 2.6e-5 at z = d. bspline (pad 3) disk 1.2e-3, 1.0e-3, 1.6e-3, 2.1e-3;
# pinhole 6.5e-3, 5.1e-3, 2.9e-3, 1.4e-3 (its z = d error is the padding's weight error).
TOL = {
    ("bellq", "disk"): {375.0: 2e-3, 750.0: 1e-4, 1500.0: 1e-3, 3000.0: 1.5e-3},
    ("bellq", "pinhole"): {375.0: 2.2e-2, 750.0: 1e-4, 1500.0: 6e-3, 3000.0: 1.4e-2},
    ("bspline", "disk"): {375.0: 2e-3, 750.0: 1.6e-3, 1500.0: 2.5e-3, 3000.0: 3.2e-3},
    ("bspline", "pinhole"): {375.0: 1e-2, 750.0: 8e-3, 1500.0: 4.5e-3, 3000.0: 2.2e-3},
}


@pytest.mark.parametrize("kind", P.KINDS)
@pytest.mark.parametrize("lum", ["disk", "pinhole"])
def test_known_answer_irradiance(raws, kind, lum):
    grid, raw = raws[kind, lum]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    for z in DISTANCES:
        assert _rel_err(lf, lum, z) < TOL[kind, lum][z], (kind, lum, z)


def test_half_knot_dual_ripples_on_point_sources(raws):
    """Why the moment-matched dual is the default: 23 % against 1.4 % at 375 mm."""
    g, raw = raws["half_knot", "pinhole"]
    assert _rel_err(R.LightField.from_measurements(g, PLANE, raw), "pinhole", 375.0) > 0.15


def test_bspline_padding_removes_the_boundary_bias(raws):
    grid, raw = raws["bspline", "disk"]
    e0 = _rel_err(R.LightField.from_measurements(grid, PLANE, raw, pad=0), "disk", 3000.0)
    e3 = _rel_err(R.LightField.from_measurements(grid, PLANE, raw, pad=3), "disk", 3000.0)
    assert e0 > 0.01 and e3 < e0 / 5


def test_box_filter_costs_first_order_errors_on_m(raws):
    grid, raw = raws["bellq", "disk"]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    assert _rel_err(lf, "disk", 750.0, "box") > 20 * _rel_err(lf, "disk", 750.0, "bilinear")


def _profile_scalar(p: P.PiecewiseQuadratic, x: float) -> float:
    k = math.floor((x - p.left) / p.step)
    if k < 0 or k >= p.n:
        return 0.0
    c0, c1, c2 = p.coeffs[k]
    tau = x - (p.left + k * p.step)
    return c0 + tau * (c1 + tau * c2)


def test_disk_measurement_against_scipy():
    """synthetic.measure (polar Gauss × trapezoid) against scipy's nested adaptive quadrature.

    The scipy integral is Cartesian over the visible disk on S, split at every breakpoint of the
    filters so that each piece is smooth; scalar pure-Python integrand (fast enough: < 1 s).
    """
    grid = B.make_grid("bellq", 30.0, (3, 3))
    plane = R.MeasurementPlane.centred(750.0, (600.0, 600.0), (6, 6))
    raw = DISK.measure(grid, plane, radial=16, angular=64, pixel_samples=1)
    d = plane.distance
    prof = P.BELLQ_DUAL
    h = grid.u.spacing
    for m, n, i, j in [(1, 1, 2, 3), (0, 1, 4, 2)]:
        s, t = plane.s_centres[i], plane.t_centres[j]
        cu, cv = s * DISK.depth / (d + DISK.depth), t * DISK.depth / (d + DISK.depth)
        rho = DISK.radius * d / (d + DISK.depth)
        um, vn = grid.u.centres[m], grid.v.centres[n]
        knots_u = [um + h * k for k in prof.breakpoints()]
        knots_v = [vn + h * k for k in prof.breakpoints()]

        def inner(u, s=s, t=t, cu=cu, cv=cv, rho=rho, um=um, vn=vn, knots_v=knots_v):
            half = math.sqrt(max(rho * rho - (u - cu) ** 2, 0.0))
            lo, hi = cv - half, cv + half
            fu = _profile_scalar(prof, (u - um) / h)
            if fu == 0.0 or hi <= lo:
                return 0.0

            def fv(v):
                r2 = (s - u) ** 2 + (t - v) ** 2 + d * d
                return _profile_scalar(prof, (v - vn) / h) * d * d / (r2 * r2)

            pts = [k for k in knots_v if lo < k < hi]
            return (
                fu * integrate.quad(fv, lo, hi, points=pts or None, epsabs=1e-16, epsrel=1e-11)[0]
            )

        pts = [k for k in knots_u if cu - rho < k < cu + rho]
        ref = (
            integrate.quad(
                inner, cu - rho, cu + rho, points=pts, epsabs=1e-16, epsrel=1e-10, limit=200
            )[0]
            * DISK.radiance
        )
        # the filters' C¹ kinks inside the disk limit the polar rule (measured 2e-5 relative)
        assert raw[m, n, i, j] == pytest.approx(ref, rel=1e-4, abs=1e-9)


@pytest.mark.parametrize("kind", P.KINDS)
def test_exact_reconstruction_of_the_span(kind):
    """eq. 6.4-6.6: L = f(u, v)·c(s, t)/g with f in span{Φ_mn}, c box on M, is reproduced exactly."""
    grid = B.make_grid(kind, 12.0, (4, 5), offset=(1.0, -2.0))
    plane = R.MeasurementPlane((100.0), (-40.0, 40.0, -30.0, 30.0), (8, 6))
    a = RNG.normal(size=grid.shape)
    c = RNG.normal(size=plane.shape)
    gx, gw = np.polynomial.legendre.leggauss(4)

    def nodes(b):
        h = b.spacing / 4  # aligned with every breakpoint of Φ and the filters
        e = b.centres[0] - 3 * b.spacing + h * np.arange(4 * (b.count + 5) + 1)
        mid = (e[:-1] + e[1:]) / 2
        return (mid[:, None] + h / 2 * gx).ravel(), np.tile(h / 2 * gw, mid.size)

    xu, wu = nodes(grid.u)
    xv, wv = nodes(grid.v)
    fu, fv = grid.u.filter_transmittance(xu), grid.v.filter_transmittance(xv)
    pu, pv = grid.u.phi(xu), grid.v.phi(xv)
    f = pu @ a @ pv.T  # f(u, v) on the nodes
    # Ê_ij = ∫ F_ij L g du dv = c(pixel) ∫ F_ij f du dv
    proj = np.einsum("a,b,ai,bj,ab->ij", wu, wv, fu, fv, f)
    raw = proj[:, :, None, None] * c[None, None]
    lf = R.LightField.from_measurements(grid, plane, raw, pad=0)
    u = RNG.uniform(*grid.u.support(), 500)
    v = RNG.uniform(*grid.v.support(), 500)
    s = RNG.uniform(-39.9, 39.9, 500)
    t = RNG.uniform(-29.9, 29.9, 500)
    i, j, _ = plane.pixel_index(s, t)
    truth = (grid.u.phi(u) * (grid.v.phi(v) @ a.T)).sum(axis=1) * c[i, j]
    truth = truth / R.geometric_term(u, v, s, t, plane.distance)
    got = lf.radiance(u, v, s, t, interp="box")
    assert np.max(np.abs(got - truth)) < 1e-10 * np.max(np.abs(truth))


def test_radiance_along_rays_matches_two_plane_form(raws):
    grid, raw = raws["bellq", "disk"]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    u, v = RNG.uniform(-20, 20, (2, 300))
    s, t = RNG.uniform(-250, 250, (2, 300))
    ref = lf.radiance(u, v, s, t)
    o = np.stack([u, v, np.zeros_like(u)], 1)
    w = np.stack([s - u, t - v, np.full_like(u, 750.0)], 1)
    k = RNG.uniform(-2, 3, (300, 1))
    assert np.allclose(lf.radiance_rays(o + k * w, 5 * w), ref, rtol=1e-12, atol=1e-9)
    assert np.all(lf.radiance_rays(o, -w) == 0)


def test_radiance_integral_at_a_point_of_m(raws):
    """∫∫ L̃(u, v, s, t) du dv at fixed (s, t) is the true ∫∫ L du dv = L0·(visible disk area):
    the dual's partition of unity makes the u-projection flux-preserving (bases docstring);
    what remains is the smoothing of the bilinear filter on M and the variation of g across
    the filter supports (measured 2e-4)."""
    grid, raw = raws["bellq", "disk"]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    x = np.linspace(-40, 40, 321)
    uu, vv = np.meshgrid(x, x, indexing="ij")
    for s, t in ((0.0, 0.0), (62.0, -30.0)):
        val = lf.radiance(uu, vv, s, t) * R.geometric_term(uu, vv, s, t, 750.0)
        got = np.trapz(np.trapz(val, x, axis=1), x)
        d = 750.0
        rho = DISK.radius * d / (d + DISK.depth)
        cu, cv = s * DISK.depth / (d + DISK.depth), t * DISK.depth / (d + DISK.depth)
        gx, gw = np.polynomial.legendre.leggauss(16)
        r = rho * (gx + 1) / 2
        phi = 2 * math.pi * np.arange(64) / 64
        g = R.geometric_term(cu + r[:, None] * np.cos(phi), cv + r[:, None] * np.sin(phi), s, t, d)
        ref = DISK.radiance * np.sum(g * (gw * r * rho / 2)[:, None]) * 2 * math.pi / 64
        assert got == pytest.approx(ref, rel=5e-4)


def test_kernel_irradiance_matches_quadrature(raws):
    """irradiance_parallel (closed form) against irradiance_at_points (quadrature over S)."""
    grid, raw = raws["bspline", "disk"]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    for z, interp in ((375.0, "bilinear"), (1500.0, "bilinear"), (3000.0, "box")):
        x = np.array([-0.1 * z, 0.02 * z, 0.13 * z])
        y = np.array([0.05 * z, -0.11 * z])
        e = lf.irradiance_parallel(z, x, y, interp)
        pts = np.stack(np.meshgrid(x, y, indexing="ij") + [np.full((3, 2), z)], -1)
        q = lf.irradiance_at_points(pts.reshape(-1, 3), interp=interp, per_half_cell=8)
        # box: the integrand's steps limit the Gauss quadrature (measured 9e-4)
        assert np.allclose(q.reshape(3, 2), e, rtol=2e-3 if interp == "box" else 2e-6)


@pytest.mark.parametrize("z", [375.0, 750.0, 3000.0])
def test_power_is_the_same_on_every_plane(raws, z):
    grid, raw = raws["bellq", "disk"]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    half = (300 + 40) * z / 750 + 40 * abs(1 - 750 / z)  # covers every ray through M
    x = np.linspace(-half, half, 801)
    e = lf.irradiance_parallel(z, x, x)
    power = np.trapz(np.trapz(e, x, axis=1), x) * MM2_TO_M2
    assert power == pytest.approx(lf.total_power(), rel=2e-4)  # trapezoid rule on kinks


def test_geometric_term_error_thesis_claim():
    """§6.3.3 / fig. 6.3: E_r < 4 % at w/d = 0.02 over setup B's field of view."""
    fov = math.atan(600 / 750)
    th = np.linspace(0, fov, 500)
    assert np.max(R.geometric_relative_error(th, 0.02)) < 0.04
    full = np.linspace(0, math.radians(80), 4001)
    peak = R.geometric_relative_error(full, 0.02, support="interval")
    assert np.degrees(full[np.argmax(peak)]) == pytest.approx(45, abs=0.5)
    assert np.max(peak) == pytest.approx(0.040, abs=2e-4)  # first order: 2·(w/d)·sin 2θ
    assert np.allclose(
        R.geometric_relative_error(th, 0.02, support="interval"), 0.04 * np.sin(2 * th), atol=2e-4
    )
    # brute force over the support square
    for t0, az in ((0.3, 0.0), (0.6, 0.4), (0.0, 0.0)):
        xs = np.linspace(-0.01, 0.01, 201)
        px, py = np.meshgrid(xs, xs)
        fx, fy = math.tan(t0) * math.cos(az), math.tan(t0) * math.sin(az)
        c4 = 1 / (1 + (px - fx) ** 2 + (py - fy) ** 2) ** 2
        ref = (c4.max() - c4.min()) * (1 + math.tan(t0) ** 2) ** 2
        assert R.geometric_relative_error(t0, 0.02, azimuth=az) == pytest.approx(ref, rel=1e-3)


def test_plot_geometric_error(tmp_path):
    p = R.plot_geometric_error(tmp_path / "er.png")
    assert p.exists() and p.stat().st_size > 5000


def test_shift_invariant_model_error_is_bounded_by_e_r(raws):
    """eq. 6.7 against eq. 6.6 for the disk at 3 m: within the E_r of setup B's geometry."""
    grid, raw = raws["bellq", "disk"]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    z = 3000.0
    x = np.linspace(-0.1 * z, 0.1 * z, 5)
    pts = np.stack(np.meshgrid(x, x, indexing="ij") + [np.full((5, 5), z)], -1).reshape(-1, 3)
    ex = lf.irradiance_at_points(pts)
    si = lf.irradiance_at_points(pts, model="shift_invariant")
    theta = math.atan(0.1 * z * math.sqrt(2) * (750 + 30) / (z + 30) / 750)
    bound = R.geometric_relative_error(theta, grid.u.reconstruction_width / 750)
    assert np.max(np.abs(si / ex - 1)) < bound


def test_save_and_load_light_field(raws, tmp_path):
    grid, raw = raws["bspline", "pinhole"]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    p = R.save_light_field(tmp_path / "lf.npz", lf)
    back = R.load_light_field(p)
    assert back.grid == lf.grid and back.plane == lf.plane
    assert np.array_equal(back.images, lf.images)


def test_channels_ride_along(raws):
    grid, raw = raws["bellq", "disk"]
    rgb = raw[..., None] * np.array([1.0, 0.5, 2.0])
    lf1 = R.LightField.from_measurements(grid, PLANE, raw)
    lf3 = R.LightField.from_measurements(grid, PLANE, rgb)
    x = np.linspace(-200, 200, 7)
    e1, e3 = lf1.irradiance_parallel(1500.0, x, x), lf3.irradiance_parallel(1500.0, x, x)
    assert e3.shape == (7, 7, 3) and np.allclose(e3, e1[..., None] * [1.0, 0.5, 2.0])
    assert np.allclose(lf3.total_power(), lf1.total_power() * np.array([1.0, 0.5, 2.0]))
    pts = np.array([[10.0, 20.0, 900.0]])
    assert np.allclose(
        D.direct_irradiance(lf3, pts)[0],
        D.direct_irradiance(lf1, pts)[0] * np.array([1.0, 0.5, 2.0]),
    )


# ------------------------------------------------------------------------------------------
# direct illumination: textured spot lights (eq. 6.13)
# ------------------------------------------------------------------------------------------


def test_spotlights_equal_the_reconstruction_on_m(raws):
    grid, raw = raws["bellq", "disk"]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    x = np.linspace(-250, 250, 11)
    pts = np.stack(np.meshgrid(x, x, indexing="ij") + [np.full((11, 11), 750.0)], -1)
    e = D.direct_irradiance(lf, pts.reshape(-1, 3)).reshape(11, 11)
    assert np.allclose(e, lf.irradiance_parallel(750.0, x, x), rtol=1e-12)


# measured (bilinear gobos): spot sum vs the true disk 2.5e-4 (1500 mm), 6.7e-4 (3000 mm);
# with the support average (3 nodes) 2.6e-4, 6.3e-4; with box gobos 2.0e-2, 1.1e-2. The
# central-ray error is that of eq. 6.7 plus the missing blur of each spot by its support.
@pytest.mark.parametrize("z,tol", [(1500.0, 5e-4), (3000.0, 1.2e-3)])
def test_spotlight_sum_known_answer(raws, z, tol):
    grid, raw = raws["bellq", "disk"]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    x = np.linspace(-0.15 * z, 0.15 * z, 13)
    pts = np.stack(np.meshgrid(x, x, indexing="ij") + [np.full((13, 13), z)], -1).reshape(-1, 3)
    ref = DISK.irradiance(pts[:, 0], pts[:, 1], z)
    assert np.max(np.abs(D.direct_irradiance(lf, pts) / ref - 1)) < tol
    assert np.max(np.abs(D.direct_irradiance(lf, pts, support_samples=3) / ref - 1)) < tol
    assert np.max(np.abs(D.direct_irradiance(lf, pts, interp="box") / ref - 1)) > 8 * tol


def test_spot_gobos_carry_the_total_power(raws):
    grid, raw = raws["bspline", "disk"]
    lf = R.LightField.from_measurements(grid, PLANE, raw)
    nu, nv = lf.grid.shape
    total = sum(D.spot_gobo(lf, m, n)["power"] for m in range(nu) for n in range(nv))
    assert total == pytest.approx(lf.total_power(), rel=1e-10)
    gobo = D.spot_gobo(lf, nu // 2, nv // 2)
    tx0, tx1, ty0, ty1 = gobo["tan_extent"]
    dirs = np.array([[tx0 + 0.3 * (tx1 - tx0), ty0 + 0.6 * (ty1 - ty0), 1.0]])
    i = D.spot_intensity(lf, dirs)[0, nu // 2, nv // 2]
    fx = (0.3 * PLANE.shape[0]) - 0.5
    fy = (0.6 * PLANE.shape[1]) - 0.5
    img = gobo["intensity"]
    i0, j0 = int(fx), int(fy)
    a, b = fx - i0, fy - j0
    # the gobo image is the intensity on the pixel-centre directions: bilinear between them
    # up to the cos³θ factor's curvature
    ref = (
        (1 - a) * (1 - b) * img[i0, j0]
        + a * (1 - b) * img[i0 + 1, j0]
        + (1 - a) * b * img[i0, j0 + 1]
        + a * b * img[i0 + 1, j0 + 1]
    )
    assert i == pytest.approx(ref, rel=1e-3)
    assert gobo["cone_half_angle"] == pytest.approx(math.atan(300 * math.sqrt(2) / 750), rel=1e-2)
