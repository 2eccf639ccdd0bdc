"""Setup A (thesis §6.5.1, table 6.2): the camera — filter and sensor together — moves to each
vertex of the filter grid, so view ``(m, n)`` records the rays through its filter that reach
*its own* sensor, M moved by the filter centre ``(u_m, v_n)``.

The photon pass is checked ray for ray against the closed-form luminaires of ``synthetic.py``
measured through each view's own sensor (a simulation with one fixed sensor for all views
measures another set of rays and fails), and the reconstruction from such per-view planes
against the closed-form irradiance, with the far field, the gobos and the sampler that fit
builds from it.
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np
import pytest

from engine.rigs.light_source import bases, direct, farfield, luminaires, sampler, synthetic
from engine.rigs.light_source.luminaire_geometry import sensor_follows_filter
from engine.rigs.light_source.photon_pass import photon_pass
from engine.rigs.light_source.reconstruction import LightField, MeasurementPlane
from engine.rigs.light_source.schema import SCHEMA

# Table 6.2, Setup A: 55 mm from the filter to the sensor, 18 × 27 mm, a 10 mm bellq filter
# (spacing 2.5 mm); 5 × 5 of the thesis' 9 × 9 views keep the test short.
D_MM, SENSOR_MM, FILTER_MM, VIEWS = 55.0, (18.0, 27.0), 10.0, (5, 5)


def _rig(**tables) -> dict:
    rig = {t: {k: f.default for k, f in tab.items()} for t, tab in SCHEMA.items()}
    rig["setup"].update(type="A", distance_mm=D_MM, width_mm=SENSOR_MM[0], height_mm=SENSOR_MM[1])
    for t, values in tables.items():
        rig[t].update(values)
    return rig


def _per_view(grid, plane: MeasurementPlane, measure) -> np.ndarray:
    """``measure(grid, plane)[m, n]`` on view (m, n)'s own sensor, stacked (nu, nv, ns, nt)."""
    nu, nv = grid.shape
    rows = []
    for m in range(nu):
        row = []
        for n in range(nv):
            own = plane.shifted(float(grid.u.centres[m]), float(grid.v.centres[n]))
            row.append(measure(grid, own)[m, n])
        rows.append(row)
    return np.array(rows)


def _z_scores(est: np.ndarray, ref: np.ndarray, sigma: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Per-pixel Z with σ taken at the reference mean (``test_light_source_sim._z_test``)."""
    s = sigma[sel] * np.sqrt(np.abs(ref[sel]) / np.maximum(np.abs(est[sel]), 1e-300))
    return (est[sel] - ref[sel]) / s


def _assert_z_test(est: np.ndarray, ref: np.ndarray, sigma: np.ndarray, sel: np.ndarray) -> None:
    """Šidák-corrected max |Z| at a 1 % family level and the mean Z² of a χ²_n/n."""
    z = _z_scores(est, ref, sigma, sel)
    n = z.size
    assert n >= 50
    crit = NormalDist().inv_cdf(1 - (1 - 0.99 ** (1 / n)) / 2)
    assert np.max(np.abs(z)) < crit, float(np.max(np.abs(z)))
    assert abs(np.mean(z * z) - 1) < 4 * math.sqrt(2 / n) + 0.05, float(np.mean(z * z))


def test_setup_a_is_the_rig_whose_sensor_follows_the_filter():
    assert sensor_follows_filter(_rig())
    assert not sensor_follows_filter(_rig(setup={"type": "B"}))


@pytest.fixture(scope="module")
def disk_pass():
    """The Lambertian disk preset (r 10 mm, 20 mm in front of S) in Setup A, 2 M photons on
    a 6 × 9 pixel sensor (per-pixel noise ≈ 20 %)."""
    rig = _rig(luminaire={"distance_mm": 20.0, "power_w": 1.0})
    grid = bases.make_grid("bellq", FILTER_MM, VIEWS)
    plane = MeasurementPlane.centred(D_MM, SENSOR_MM, (6, 9))
    res = photon_pass(
        rig,
        luminaires.preset_luminaire("lambertian_disk"),
        grid,
        plane,
        np.random.default_rng(3),
        photons=2_000_000,
    )
    r = luminaires.DISK_RADIUS_MM
    disk = synthetic.LambertianDisk(r, 20.0, 1.0 / (math.pi * math.pi * r * r * 1e-6))
    return res, disk, grid, plane


def test_setup_a_photon_pass_measures_the_rays_of_each_views_own_sensor(disk_pass):
    """Every view's image is the disk measured through its filter onto the sensor centred
    behind that filter (§6.5.1), pixel for pixel within the photon noise, and so is the power
    each view records. With one sensor for all views (the old simulation) the outer views
    record other rays: the corner views' power is then the fixed sensor's, 1.7 × the moving
    sensor's here, far outside the noise."""
    res, disk, grid, plane = disk_pass
    own = _per_view(grid, plane, lambda g, p: disk.measure(g, p, pixel_samples=4))
    fixed = disk.measure(grid, plane, pixel_samples=4)
    est = res["raw"].mean(axis=-1)
    peak = np.abs(own).reshape(*grid.shape, -1).max(axis=2)[:, :, None, None]
    _assert_z_test(est, own, res["sigma"], np.abs(own) > 0.2 * peak)
    # per view: the recorded power (sum over the sensor) against both sets of rays
    got = est.sum(axis=(2, 3))
    sigma = np.sqrt((res["sigma"] ** 2).sum(axis=(2, 3)))
    z_own = (got - own.sum(axis=(2, 3))) / sigma
    z_fixed = (got - fixed.sum(axis=(2, 3))) / sigma
    n = z_own.size
    crit = NormalDist().inv_cdf(1 - (1 - 0.99 ** (1 / n)) / 2)
    assert np.max(np.abs(z_own)) < crit, z_own
    assert np.max(np.abs(z_fixed)) > 3 * crit, z_fixed  # measured: 30 σ in the corners
    # the central view's sensor is the same in both: there the two measurements agree
    c = (VIEWS[0] // 2, VIEWS[1] // 2)
    np.testing.assert_allclose(own[c], fixed[c], rtol=1e-12)


def test_setup_a_photon_pass_point_source_rays():
    """A point source behind a pinhole: each view's pixel (s, t) of its own sensor sees the
    one ray from the source to (u_m + s, v_n + t, d) (``PinholePointSource.measure`` on the
    shifted plane); the power each view records is the source's power through its filter
    onto its sensor."""
    rig = _rig(luminaire={"distance_mm": 5.0, "power_w": 4 * math.pi})  # I0 = 1 W/sr
    grid = bases.make_grid("bellq", FILTER_MM, (3, 3))
    plane = MeasurementPlane.centred(D_MM, SENSOR_MM, (12, 18))
    res = photon_pass(
        rig,
        luminaires.preset_luminaire("pinhole_point"),
        grid,
        plane,
        np.random.default_rng(11),
        photons=1_500_000,
    )
    p = luminaires.PINHOLE
    src = synthetic.PinholePointSource(
        1.0, 5.0 + p["source_depth"], 5.0 + p["plate_depth"], p["radius"]
    )
    own = _per_view(grid, plane, lambda g, pl: src.measure(g, pl, pixel_samples=8))
    est = res["raw"].mean(axis=-1)
    # inner pixels of the cone only (its hard edge cuts pixels; see test_light_source_sim)
    ds, dt = plane.pixel_size
    s, t = np.meshgrid(plane.s_centres, plane.t_centres, indexing="ij")
    inner = np.zeros(own.shape, bool)
    for m in range(3):
        for n in range(3):
            x, y = s + grid.u.centres[m], t + grid.v.centres[n]
            inner[m, n] = np.hypot(np.abs(x) + ds, np.abs(y) + dt) < src.cone_radius(D_MM)
    peak = np.abs(own).reshape(3, 3, -1).max(axis=2)[:, :, None, None]
    _assert_z_test(est, own, res["sigma"], inner & (np.abs(own) > 0.2 * peak))


# ---------------------------------------------------------------------------------------------
# reconstruction from per-view planes


@pytest.fixture(scope="module")
def small_disk_field():
    """A disk (r 3 mm, 20 mm behind S) that the 9 × 9 Setup A grid covers, measured exactly
    (quadrature) on each view's own sensor and reconstructed with the per-view planes."""
    grid = bases.make_grid("bellq", FILTER_MM, (9, 9))
    plane = MeasurementPlane.centred(D_MM, SENSOR_MM, (24, 36))
    disk = synthetic.LambertianDisk(3.0, 20.0, 1000.0)
    raw = _per_view(grid, plane, disk.measure)
    lf = LightField.from_measurements(grid, plane, raw, sensor_follows_filter=True)
    return lf, disk, raw


@pytest.mark.parametrize("z", [D_MM, 200.0, 750.0])
def test_setup_a_reconstruction_matches_the_closed_form(small_disk_field, z):
    """Irradiance of the reconstruction (eq. 6.6 with each view's own M) on planes parallel
    to S against the disk's configuration factor: 0.47 % at z = d (the 0.75 mm pixels),
    0.12 % at 200 mm, 0.10 % at 750 mm (measured). The same images read as one fixed M
    (what a fit that ignores the moving sensor would do) are off by tens of per cent."""
    lf, disk, raw = small_disk_field
    x = np.linspace(-0.1 * z, 0.1 * z, 21)
    ref = disk.irradiance(x[:, None], x[None, :], z)
    err = np.max(np.abs(lf.irradiance_parallel(z, x, x) / ref - 1))
    assert err < {D_MM: 7e-3, 200.0: 2e-3, 750.0: 2e-3}[z]
    wrong = LightField.from_measurements(lf.grid, lf.plane, raw)
    assert np.max(np.abs(wrong.irradiance_parallel(z, x, x) / ref - 1)) > 0.1


def test_setup_a_radiance_paths_agree(small_disk_field):
    """The exact kernels (irradiance_parallel) and quadrature over S of the per-ray radiance
    (irradiance_at_points, through each view's own sensor) give the same irradiance."""
    lf, disk, _ = small_disk_field
    x = np.array([-7.0, 0.0, 4.0])
    pts = np.stack([x, np.array([3.0, 0.0, -6.0]), np.full(3, 200.0)], axis=1)
    quad = lf.irradiance_at_points(pts, per_half_cell=6)
    exact = np.array(
        [lf.irradiance_parallel(200.0, x[k : k + 1], pts[k : k + 2, 1][:1])[0, 0] for k in range(3)]
    )
    np.testing.assert_allclose(quad, exact, rtol=2e-3)


def test_setup_a_far_field_gobos_and_sampler(small_disk_field):
    """What fit builds from a Setup A light field: the far field is the disk's
    I(0) = L0 π r² (0.3 %), the gobos' powers sum to the total power (each gobo is its own
    sensor's image seen from its filter centre), and the sampler's photons carry the
    reconstruction's power onto a plane in front of it."""
    lf, disk, _ = small_disk_field
    ff = farfield.far_field(lf)
    assert float(ff(np.array([[0.0, 0.0, 1.0]]))[0]) == pytest.approx(disk.intensity(0.0), rel=5e-3)
    total = float(lf.total_power())
    gobos = [direct.spot_gobo(lf, m, n) for m in range(9) for n in range(9)]
    assert sum(float(g["power"]) for g in gobos) == pytest.approx(total, rel=1e-9)
    g = direct.spot_gobo(lf, 0, 8)  # a corner view: its sensor straight behind its filter
    assert g["tan_extent"] == pytest.approx(
        (-9.0 / D_MM, 9.0 / D_MM, -13.5 / D_MM, 13.5 / D_MM), rel=1e-12
    )
    tab = sampler.build_photon_table(lf)
    pos, dirs, power = tab.emit_photons(2_000_000, np.random.default_rng(1), dtype=np.float64)
    z = 200.0
    k = (z - pos[:, 2]) / dirs[:, 2]
    hx, hy = pos[:, 0] + k * dirs[:, 0], pos[:, 1] + k * dirs[:, 1]
    sel = (np.abs(hx) < 10) & (np.abs(hy) < 10)
    c = np.linspace(-9.95, 9.95, 200)
    expect = float(lf.irradiance_parallel(z, c, c).mean()) * 400e-6  # W on the 20 mm square
    sigma = math.sqrt(float(np.sum(power[sel] ** 2)))
    assert abs(float(power[sel].sum()) - expect) < 4 * sigma
    with pytest.raises(ValueError, match="cell"):
        sampler.build_photon_table(lf, strategy="cell")


def test_setup_a_light_field_file_keeps_the_moving_sensor(small_disk_field, tmp_path):
    from engine.rigs.light_source.reconstruction import load_light_field, save_light_field

    lf, _, _ = small_disk_field
    back = load_light_field(save_light_field(tmp_path / "lf.npz", lf))
    assert back.sensor_follows_filter
    x = np.linspace(-20, 20, 5)
    np.testing.assert_allclose(
        back.irradiance_parallel(200.0, x, x), lf.irradiance_parallel(200.0, x, x)
    )


def test_setup_a_measured_cone_follows_the_sensors():
    """The rays Setup A measures join each filter to the sensor behind it: at z = d they cover
    the outer sensors, ``2·(max|c| + H/2)`` along the sensor's long side (27 mm)."""
    from engine.rigs.light_source import reference_renders

    rig = _rig(filter={"basis": "bellq", "width_mm": FILTER_MM, "views_u": 9, "views_v": 9})
    c = 4 * FILTER_MM / 4  # outer centre of 9 views at a 2.5 mm spacing
    assert reference_renders.measured_cone_size_mm(rig, D_MM) == pytest.approx(2 * (c + 13.5))
    z = 3 * D_MM
    want = 2 * (c + 13.5 * 3 + 0.5 * FILTER_MM * 2)
    assert reference_renders.measured_cone_size_mm(rig, z) == pytest.approx(want)


def test_photon_budget_counts_what_setup_a_views_record():
    """Issue 8 §1 under Setup A: the captured power is what some view's own sensor records,
    counted by the capture's own splat; with one fixed sensor (the former accounting) the
    corner views' light off that sensor would be missed or miscounted."""
    from engine.rigs.light_source.validation_math import trace_budget

    rig = _rig(luminaire={"distance_mm": 30.0, "power_w": 1.0})
    assert sensor_follows_filter(rig)
    grid = bases.make_grid("bellq", FILTER_MM, VIEWS)
    plane = MeasurementPlane.centred(D_MM, SENSOR_MM, (12, 18))
    lum = luminaires.preset_luminaire("lambertian_disk")
    per_view = trace_budget(rig, lum, grid, plane, 200_000, np.random.default_rng(3), signed=True)
    fixed = dict(rig, setup=dict(rig["setup"], type="B"))  # one sensor for every view
    one_m = trace_budget(fixed, lum, grid, plane, 200_000, np.random.default_rng(3))
    assert per_view.forward_w == pytest.approx(one_m.forward_w)
    # every view sees the rays through its filter that reach its own 18 × 27 mm sensor: more
    # than the rays all views would share on the one sensor behind the grid's centre
    assert per_view.captured_w > 1.5 * one_m.captured_w  # measured 0.0398 vs 0.0207 W
    assert per_view.captured_w <= per_view.forward_w
    assert per_view.noise_light_field().sensor_follows_filter
    # the signed splat's images have the variance their photons give them: E[raw²] = Σ (w F)²
    # = sigma² (random signs). A colour normalised by a signed sum (the first version) blew
    # them up by ~10^290.
    img = per_view.splat.images()
    ratio = float(np.mean(img["raw"].mean(axis=-1) ** 2) / np.mean(img["sigma"] ** 2))
    assert 0.8 < ratio < 1.25, ratio
