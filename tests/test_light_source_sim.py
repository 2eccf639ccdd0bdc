"""Tests of the light-source rig simulation: luminaire files, photon pass, Mitsuba references.

Statistical tests use fixed seeds; comparisons of noisy images are per-pixel Z-tests with a
Šidák-corrected threshold (family level 1 %) plus a χ² check of the mean squared Z.
"""

from __future__ import annotations

import json
import math
from statistics import NormalDist

import numpy as np
import pytest

from engine.errors import BadInput, Interrupted
from engine.rigs.light_source import bases, luminaires, reference_renders, synthetic
from engine.rigs.light_source.photon_pass import photon_pass
from engine.rigs.light_source.reconstruction import LightField, MeasurementPlane
from engine.rigs.light_source.schema import LUMINAIRE_PRESETS, SCHEMA

ALPHA = 0.01


def _rig(**tables) -> dict:
    rig = {t: {k: f.default for k, f in tab.items()} for t, tab in SCHEMA.items()}
    for t, values in tables.items():
        rig[t].update(values)
    return rig


def _zcrit(n: int, alpha: float = ALPHA) -> float:
    return NormalDist().inv_cdf(1 - (1 - (1 - alpha) ** (1 / n)) / 2)


def _z_test(est: np.ndarray, ref: np.ndarray, sigma: np.ndarray, sel: np.ndarray) -> None:
    """Z-test with σ taken at the reference mean.

    ``sigma`` is estimated from the same photons (second moment); a pixel that happened to get
    few photons gets a too small σ, which inflates |Z| on the low side (seen: Z = −4.95 at
    300k photons, −3.5 at 3M, no bias growth). For a compound Poisson sum the variance is
    proportional to the mean, so ``σ·sqrt(ref/est)`` is σ at the expected value.
    """
    s = sigma[sel] * np.sqrt(np.abs(ref[sel]) / np.maximum(np.abs(est[sel]), 1e-300))
    z = (est[sel] - ref[sel]) / s
    n = int(sel.sum())
    assert n >= 50
    assert np.max(np.abs(z)) < _zcrit(n), float(np.max(np.abs(z)))
    # mean of z² ~ χ²_n / n: 4 standard deviations (sqrt(2/n)) plus the σ-estimate's scatter.
    assert abs(np.mean(z * z) - 1) < 4 * math.sqrt(2 / n) + 0.05


# ---------------------------------------------------------------------------------------------
# luminaire files


def test_presets_are_valid_and_scale_exactly():
    for name in LUMINAIRE_PRESETS:
        d = luminaires.preset_luminaire(name)
        s = luminaires.scale_to_power(d, 2.5)
        assert luminaires.emitted_power(s).mean() == pytest.approx(2.5, rel=1e-12)
        mesh = luminaires.luminaire_mesh(d)
        assert mesh["faces"].max() < len(mesh["vertices"])
        assert 10 < luminaires.luminaire_diameter_mm(d) < 100
        assert np.all(mesh["vertices"][:, 2] <= 1e-9)  # front at z = 0, emitting towards +z
    disk = luminaires.preset_luminaire("lambertian_disk")
    area = luminaires.triangle_areas(disk["shapes"][0]["vertices"], disk["shapes"][0]["faces"])[0]
    assert area.sum() == pytest.approx(math.pi * 100.0, rel=1e-9)  # vertices rounded to 1e-9 mm


def test_point_power_with_blend_matches_quadrature():
    c, b = 40.0, 15.0
    th = np.linspace(0, math.radians(c), 200001)
    w = np.clip((math.radians(c) - th) / math.radians(b), 0, 1)
    num = 2 * math.pi * np.trapz(w * np.sin(th), th)
    assert luminaires.point_solid_angle_factor(c, b) == pytest.approx(num, rel=1e-8)
    assert luminaires.point_solid_angle_factor(180.0, 0.0) == pytest.approx(4 * math.pi)


def test_validation_names_key_paths(tmp_path):
    bad = {
        "format": "acquisition_lab.luminaire",
        "schema": 1,
        "shapes": [
            {
                "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                "faces": [[0, 1, 5]],
                "material": {"type": "rough_conductor", "reflectance": [2, 0, 0], "alpha": 0},
            },
            {
                "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                "faces": [[0, 1, 2]],
                "material": {"type": "glass"},
            },
        ],
        "points": [{"position": [0, 0], "intensity": [1, 1, 1], "cone_deg": 30, "blend_deg": 40}],
    }
    path = tmp_path / "lum.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(BadInput) as e:
        luminaires.load_luminaire(path)
    msg = str(e.value)
    for key in (
        "shapes[0].faces",
        "shapes[0].material.reflectance",
        "shapes[0].material.alpha",
        "shapes[1].material.type",
        "points[0].position",
        "points[0].blend_deg",
    ):
        assert key in msg, key
    assert all(line.startswith(str(path)) for line in e.value.problems)
    good = luminaires.preset_luminaire("headlight")
    path.write_text(json.dumps(good))
    assert luminaires.load_luminaire(path)["name"] == "headlight"


# ---------------------------------------------------------------------------------------------
# photon pass against the closed forms of synthetic.py


def _disk_case(kind: str, photons: int, seed: int = 1):
    rig = _rig(luminaire={"distance_mm": 50.0, "power_w": 1.0})
    grid = bases.make_grid(kind, 30.0, (3, 3))
    plane = MeasurementPlane.centred(750.0, (600.0, 600.0), (12, 12))
    res = photon_pass(
        rig,
        luminaires.preset_luminaire("lambertian_disk"),
        grid,
        plane,
        np.random.default_rng(seed),
        photons=photons,
    )
    l0 = 1.0 / (math.pi * math.pi * luminaires.DISK_RADIUS_MM**2 * 1e-6)  # P = π L π r²
    ref = synthetic.LambertianDisk(luminaires.DISK_RADIUS_MM, 50.0, l0).measure(
        grid, plane, pixel_samples=4
    )
    return res, ref, grid, plane


def _lit(ref: np.ndarray, frac: float = 0.2) -> np.ndarray:
    peak = np.abs(ref).reshape(ref.shape[0], ref.shape[1], -1).max(axis=2)[:, :, None, None]
    return np.abs(ref) > frac * peak


@pytest.mark.parametrize("kind", ["bellq", "bspline"])
def test_photon_pass_matches_lambertian_disk(kind):
    res, ref, grid, plane = _disk_case(kind, 1_000_000)
    raw = res["raw"]
    assert raw.shape == (*grid.shape, *plane.shape, 3)
    # the per-pixel σ comes from the photons' second moment; it is reliable where a pixel gets
    # many photons, hence pixels above 20 % of their image's peak (≥ ~100 photons each).
    _z_test(raw.mean(axis=-1), ref, res["sigma"], _lit(ref))
    if kind == "bellq":
        comb = bases.combine_exposures(res["positive"], res["negative"], res["scale"])
        np.testing.assert_allclose(comb, raw, rtol=1e-12, atol=1e-15)
        # Two physical exposures (§6.4.1): films transmit, so both images are non-negative;
        # the negative film passes about a third of what the positive one does (measured 0.33).
        assert res["negative"].max() > 0
        assert res["positive"].min() >= 0 and res["negative"].min() >= 0
        assert res["negative"].sum() < 0.5 * res["positive"].sum()
    lf = LightField.from_measurements(grid, plane, raw)
    assert lf.total_power().shape == (3,)


def test_photon_pass_matches_pinhole_point_source():
    rig = _rig(luminaire={"distance_mm": 30.0, "power_w": 4 * math.pi})  # I0 = 1 W/sr
    grid = bases.make_grid("bellq", 30.0, (3, 3))
    plane = MeasurementPlane.centred(750.0, (600.0, 600.0), (12, 12))
    res = photon_pass(
        rig,
        luminaires.preset_luminaire("pinhole_point"),
        grid,
        plane,
        np.random.default_rng(5),
        photons=1_500_000,
    )
    p = luminaires.PINHOLE
    src = synthetic.PinholePointSource(
        1.0, 30.0 + p["source_depth"], 30.0 + p["plate_depth"], p["radius"]
    )
    ref = src.measure(grid, plane, pixel_samples=8)
    # the cone's hard edge cuts pixels: Gauss points there are not a box average, so compare
    # inner pixels only (ref > 20 % of the peak and fully inside the cone).
    s, t = np.meshgrid(plane.s_centres, plane.t_centres, indexing="ij")
    inner = np.hypot(np.abs(s) + 25, np.abs(t) + 25) < src.cone_radius(750.0)
    sel = _lit(ref) & inner[None, None]
    _z_test(res["raw"].mean(axis=-1), ref, res["sigma"], sel)


def test_photon_pass_is_deterministic_and_cancellable():
    rig = _rig()
    grid = bases.make_grid("bellq", 30.0, (5, 5))
    plane = MeasurementPlane.centred(750.0, (1200.0, 1200.0), (16, 16))
    lum = luminaires.preset_luminaire("headlight")
    calls = []
    a = photon_pass(
        rig,
        lum,
        grid,
        plane,
        np.random.default_rng(9),
        photons=60_000,
        batch=20_000,
        progress=lambda f, m: calls.append(f),
    )
    b = photon_pass(rig, lum, grid, plane, np.random.default_rng(9), photons=60_000, batch=20_000)
    assert np.array_equal(a["positive"], b["positive"])
    assert np.array_equal(a["negative"], b["negative"])
    assert calls == pytest.approx([1 / 3, 2 / 3, 1.0])
    assert 0.5 < a["crossed"] <= 1.0
    with pytest.raises(Interrupted):
        photon_pass(
            rig, lum, grid, plane, np.random.default_rng(9), photons=60_000, cancelled=lambda: True
        )


# ---------------------------------------------------------------------------------------------
# Mitsuba references


def test_ground_truth_matches_closed_form_disk():
    rig = _rig(luminaire={"distance_mm": 50.0, "offset_x_mm": 100.0, "offset_y_mm": -50.0})
    lum = luminaires.preset_luminaire("lambertian_disk")
    n = 32
    runs = [
        reference_renders.ground_truth_irradiance(
            rig, lum, 400.0, 600.0, n, n * n * 256, np.random.default_rng(k)
        )
        for k in (0, 1)
    ]
    l0 = 1.0 / (math.pi * math.pi * 100e-6)
    disk = synthetic.LambertianDisk(10.0, 50.0, l0, (100.0, -50.0))
    x = (np.arange(n) + 0.5) / n * 600 - 300
    # box average over the 18.75 mm pixels by 4 × 4 Gauss points (smooth field: < 1e-4)
    gx, gw = np.polynomial.legendre.leggauss(4)
    xs = (x[:, None] + 0.5 * 600 / n * gx).ravel()
    e = disk.irradiance(xs[:, None], xs[None, :], 400.0).reshape(n, 4, n, 4)
    ref = np.einsum("iajb,a,b->ij", e, gw / 2, gw / 2)
    a, b = (r.mean(axis=-1) for r in runs)
    # the noise of one render, measured from the two seeds: σ = std(a − b)/√2 (relative)
    noise = np.std((a - b) / ref) / math.sqrt(2)
    assert noise < 0.2
    err = np.sqrt(np.mean(((a + b) / 2 / ref - 1) ** 2))
    assert err < 1.3 * noise / math.sqrt(2)  # the mean of two renders has σ/√2
    assert (a + b).sum() / 2 / ref.sum() == pytest.approx(1.0, abs=4 * noise / n)
    xx, yy = np.meshgrid(x, x, indexing="ij")
    w = (a + b) / 2
    assert (w * xx).sum() / w.sum() == pytest.approx((ref * xx).sum() / ref.sum(), abs=2.0)
    assert (w * yy).sum() / w.sum() == pytest.approx((ref * yy).sum() / ref.sum(), abs=2.0)


@pytest.mark.parametrize("setup", ["A", "B"])
def test_reference_render_matches_photon_pass(setup):
    res_m = 32
    rig = _rig(
        setup={"type": setup},
        filter={"resolution": res_m},
        camera={"width_px": 96, "height_px": 96, "height_mm": 600.0, "tilt_deg": 30.0},
    )
    grid = bases.make_grid("bellq", 30.0, (5, 5))
    plane = MeasurementPlane.centred(750.0, (1200.0, 1200.0), (res_m, res_m))
    lum = luminaires.preset_luminaire("lambertian_disk")
    pp = photon_pass(rig, lum, grid, plane, np.random.default_rng(2), photons=1_000_000)
    m, n = 2, 1
    renders = [
        reference_renders.reference_position_render(rig, lum, grid, m, n, "positive", 64, seed=k)
        for k in (0, 1)
    ]
    a = pp["positive"][m, n].mean(axis=-1)
    r1, r2 = (r["irradiance"].mean(axis=-1) for r in renders)
    # interior of the lit area: the rectification's bilinear lookup blurs the cone's edge
    lit = a > 0.3 * a.max()
    noise_ref = np.std((r1 - r2)[lit] / a[lit]) / math.sqrt(2)
    noise_pp = np.median(pp["sigma"][m, n][lit] / pp["scale"] / a[lit])
    rel = ((r1 + r2) / 2 - a)[lit] / a[lit]
    expect = math.sqrt(noise_pp**2 + noise_ref**2 / 2)
    # what differs: ptracer also follows light the black board/film/screen cannot return
    # (nothing: all black) and screen→luminaire→screen inter-reflection (disk: none), so the
    # two agree within the noise; measured rms/expect ≈ 1.0.
    assert np.sqrt(np.mean(rel**2)) < 1.4 * expect
    total = ((r1 + r2) / 2).sum() / a.sum()
    assert total == pytest.approx(1.0, abs=4 * expect / math.sqrt(lit.sum()) + 0.01)


def test_measured_cone_size():
    rig = _rig()
    d = rig["setup"]["distance_mm"]
    assert reference_renders.measured_cone_size_mm(rig, d) == pytest.approx(
        rig["setup"]["width_mm"]
    )
    grid = bases.make_grid("bellq", 30.0, (5, 5))
    u = grid.u.centres[-1] + grid.u.acquisition_width / 2
    assert reference_renders.measured_cone_size_mm(rig, 0.0) == pytest.approx(2 * u)
    assert reference_renders.measured_cone_size_mm(rig, 3 * d) == pytest.approx(
        3 * 1200 + 2 * 2 * u
    )
