"""Known-answer tests of the slanted-edge MTF analysis (thesis ch. 4, §4.2.2-4.2.3).

Synthetic roof edges (``engine.rigs.slanted_edge.synthetic``) blurred by a Gaussian of known σ
have the MTF ``exp(−2π²σ²f²)`` (times the cell aperture's transfer for area sampling). The grid
spacing is the VI-910's 0.17 mm (thesis table 4.1); σ = 0.068 … 0.132 mm spans MTF(Nyquist) =
0.45 … 0.05. Tolerances come from ``benchmarks/mtf_bias_table.py`` (docs/mtf-estimators.md);
each assertion says what was measured.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.special import erf as scipy_erf

from engine.errors import BadInput
from engine.rigs.slanted_edge import plots
from engine.rigs.slanted_edge.mtf import analyse_scan, welch_window
from engine.rigs.slanted_edge.synthetic import (
    analytic_mtf,
    blurred_abs,
    cell_average_blurred_abs,
    erf,
    roof_scan,
)

SPACING = 0.17
SIGMAS = (0.068, 0.1, 0.132)  # MTF at Nyquist 0.45, 0.18, 0.05


def _truth(sigma: float, area: bool, slant: float):
    ap = SPACING if area else 0.0
    f = np.linspace(0.0, 2.0 / SPACING, 40001)
    m = analytic_mtf(f, sigma, aperture_mm=ap, slant_deg=slant)
    f50 = float(f[np.argmax(m < 0.5)])
    return f50, lambda x: analytic_mtf(x, sigma, aperture_mm=ap, slant_deg=slant)


def _scan(sigma, slant, orientation="vertical", area=False, noise=0.0, seed=0, angle=90.0):
    along, across = 400, 300  # 400 scan lines along the edge, 300 samples across
    rows, cols = (along, across) if orientation == "vertical" else (across, along)
    return roof_scan(
        rows=rows,
        cols=cols,
        spacing_mm=SPACING,
        edge_angle_deg=angle,
        slant_deg=slant,
        orientation=orientation,
        psf_sigma_mm=sigma,
        noise_mm=noise,
        area_sampling=area,
        seed=seed,
    )


def _errors(res, sigma, area, slant):
    f50, truth = _truth(sigma, area, slant)
    e50 = 100.0 * (res.mtf50_cyc_per_mm / f50 - 1.0)
    sel = res.frequency_cyc_per_sample <= 0.5
    mean_abs = float(np.mean(np.abs(res.mtf - truth(res.frequency_cyc_per_mm))[sel]))
    return e50, mean_abs


# ---------------------------------------------------------------------------------------------
# the synthetic generator itself


def test_erf_matches_reference():
    x = np.linspace(-7.0, 7.0, 20001)
    # measured 1.3e-15 against math.erf; the generator's accuracy rests on it
    assert np.max(np.abs(erf(x) - scipy_erf(x))) < 1e-14
    assert np.max(np.abs(erf(x) - np.array([math.erf(v) for v in x]))) < 1e-14


def test_blurred_roof_and_cell_average_match_quadrature():
    sigma = 0.08
    u = np.linspace(-0.6, 0.6, 25)
    g = np.linspace(-10 * sigma, 10 * sigma, 40001)
    wg = np.exp(-0.5 * (g / sigma) ** 2)
    wg /= wg.sum()
    quad = np.array([(np.abs(ui + g) * wg).sum() for ui in u])
    # the 40001-point quadrature itself is off by 1.3e-9 mm where |u + g| has its kink on the grid
    assert np.max(np.abs(blurred_abs(u, sigma) - quad)) < 1e-8
    for slant in (0.0, 4.0):
        t = math.radians(slant)
        a, b = 0.5 * SPACING * math.cos(t), 0.5 * SPACING * math.sin(t)
        s = (np.arange(250) + 0.5) / 250 - 0.5
        offs = (s[:, None] * 2 * a - s[None, :] * 2 * b).ravel()
        brute = np.array([blurred_abs(ui + offs, sigma).mean() for ui in u])
        exact = cell_average_blurred_abs(u, sigma, a, b)
        # the midpoint rule on 250² points is good to ~1.6e-7 mm (measured 1.6e-8 at 801²)
        assert np.max(np.abs(brute - exact)) < 5e-7


def test_roof_scan_geometry():
    pts = roof_scan(rows=41, cols=61, spacing_mm=0.2, slant_deg=0.0, hole_fraction=0.1, seed=2)
    assert pts.shape == (41, 61, 3)
    ok = np.isfinite(pts).all(axis=2)
    assert 0.8 < ok.mean() < 0.97
    assert np.array_equal(np.isnan(pts).any(axis=2), np.isnan(pts).all(axis=2))
    p = roof_scan(rows=41, cols=61, spacing_mm=0.2, slant_deg=0.0)
    assert p[0, 0, 1] > p[-1, 0, 1]  # row 0 is the top
    assert p[0, 0, 0] < p[0, -1, 0]  # x grows with the column
    # the ridge at x = 0 is nearest to the scanner, faces fall off as cot(45°) = 1
    assert p[20, 30, 2] == pytest.approx(-600.0)
    assert p[20, 40, 2] == pytest.approx(-600.0 - 2.0)


# ---------------------------------------------------------------------------------------------
# default estimator: noise-free known answers


@pytest.mark.parametrize("sigma", SIGMAS)
@pytest.mark.parametrize("slant", (3.0, 5.0, 7.0))
@pytest.mark.parametrize("area", (False, True))
def test_lsf_noise_free(sigma, slant, area):
    orientation = "vertical" if slant != 5.0 else "horizontal"
    res = analyse_scan(_scan(sigma, slant, orientation, area), edge="auto")
    assert res.estimator == "lsf"
    assert res.edge_direction == orientation
    assert res.slant_deg == pytest.approx(slant, abs=1e-6)
    assert res.edge_angle_deg == pytest.approx(90.0, abs=1e-6)
    # the step across the edge of an orthographic grid: spacing · cos(slant)
    step = SPACING * math.cos(math.radians(slant))
    assert res.sample_spacing_mm == pytest.approx(step, rel=1e-9)
    assert res.nyquist_cyc_per_mm == pytest.approx(0.5 / step, rel=1e-9)
    e50, mean_abs = _errors(res, sigma, area, slant)
    # measured over σ 0.06-0.132, slant 3-7°, point/area: |MTF50 error| <= 0.16 %,
    # mean |ΔMTF| up to Nyquist <= 0.0004
    assert abs(e50) < 0.5
    assert mean_abs < 0.002


@pytest.mark.parametrize("angle", (80.0, 100.0))
@pytest.mark.parametrize("orientation", ("vertical", "horizontal"))
def test_lsf_edge_angles(angle, orientation):
    sigma, slant = 0.085, 4.3
    res = analyse_scan(_scan(sigma, slant, orientation, angle=angle, noise=0.005, seed=7))
    assert res.edge_angle_deg == pytest.approx(angle, abs=0.05)
    assert res.edge_direction == orientation
    e50, mean_abs = _errors(res, sigma, False, slant)
    # noise 0.005 mm: per-scan MTF50 scatter about 1 % (std) at σ = 0.085 mm
    assert abs(e50) < 3.0
    assert mean_abs < 0.03


# ---------------------------------------------------------------------------------------------
# default estimator: realistic noise


@pytest.mark.parametrize("sigma", SIGMAS)
@pytest.mark.parametrize("slant", (3.0, 5.0, 7.0))
@pytest.mark.parametrize("area", (False, True))
def test_lsf_with_noise(sigma, slant, area):
    """Range noise 0.005 mm rms; the mean of three scans (as the thesis averages, fig. 4.6)."""
    e50s, means = [], []
    for seed in range(3):
        orientation = ("vertical", "horizontal")[(seed + int(slant)) % 2]
        res = analyse_scan(_scan(sigma, slant, orientation, area, noise=0.005, seed=seed))
        e50, mean_abs = _errors(res, sigma, area, slant)
        e50s.append(e50)
        means.append(mean_abs)
        # per scan: measured mean |ΔMTF| <= 0.008 up to Nyquist at this noise
        assert mean_abs < 0.03
        # per scan: measured |MTF50 error| <= 4.2 % (std 1.4 % at σ = 0.068, point sampling)
        assert abs(e50) < 7.0
    # mean of three: std about 0.8 % at worst, measured bias <= +0.8 %
    assert abs(float(np.mean(e50s))) < 3.0


def test_noise_floor_tracks_noise():
    quiet = analyse_scan(_scan(0.1, 5.0, noise=0.002, seed=1))
    loud = analyse_scan(_scan(0.1, 5.0, noise=0.02, seed=1))
    # the floor is linear in the noise: measured ratio 10.0 for a tenfold noise
    assert 6.0 < loud.noise_floor / quiet.noise_floor < 15.0
    assert 0.0 < quiet.noise_floor < 0.01


# ---------------------------------------------------------------------------------------------
# the thesis estimator and its measured bias


def _ratio_in_band(res, sigma, lo, hi):
    truth = analytic_mtf(res.frequency_cyc_per_mm, sigma)
    f = res.frequency_cyc_per_sample
    return float(np.median((res.mtf / truth)[(f > lo) & (f < hi)]))


@pytest.mark.parametrize("sigma", (0.05, 0.068))
@pytest.mark.parametrize("slant", (3.0, 5.0, 6.5))
def test_thesis_estimator_overestimates_where_the_mtf_is_small(sigma, slant):
    """The ratio of binned spectra (§4.2.3) divides the scan's coefficients, which carry an
    additive floor (the phase pattern's lines and the binned scan's aliases), by the perfect
    profile's: the bias is an excess that grows as the true MTF falls, i.e. with frequency. The
    lsf estimator has no such floor (exact normalisation) and stays on the truth."""
    pts = _scan(sigma, slant)
    th = analyse_scan(pts, estimator="thesis")
    ls = analyse_scan(pts)
    low, mid, high = ((0.05, 0.25), (0.25, 0.5), (0.5, 0.75))
    th_r = [_ratio_in_band(th, sigma, *band) for band in (low, mid, high)]
    ls_r = [_ratio_in_band(ls, sigma, *band) for band in (low, mid, high)]
    # Measured (.venv/bin/python benchmarks/mtf_bias_table.py --bands: median MTF/truth per band, σ 0.05-0.1 mm,
    # slant 3-7°): thesis 1.000-1.002, 1.001-1.010, 1.009-1.111; lsf 1.000, 1.000, 0.995-1.005.
    assert th_r[2] > th_r[1] > 0.999 and th_r[2] > 1.02
    assert max(abs(r - 1.0) for r in ls_r) < 0.005
    # so the thesis' MTF50 sits at or above the truth here, the lsf's on it (measured <= 0.03 %)
    f50, _ = _truth(sigma, False, slant)
    assert th.mtf50_cyc_per_mm > f50 * (1 - 0.005)
    assert abs(ls.mtf50_cyc_per_mm / f50 - 1.0) < 0.005


@pytest.mark.parametrize("sigma", (0.068, 0.132))
@pytest.mark.parametrize("slant", (3.0, 7.0))
def test_thesis_estimator_within_measured_bias(sigma, slant):
    res = analyse_scan(_scan(sigma, slant), estimator="thesis")
    e50, mean_abs = _errors(res, sigma, False, slant)
    # measured noise-free for these four cases: MTF50 error +1.6, +3.7, +0.4, +0.4 %, mean
    # |ΔMTF| up to Nyquist <= 0.012 (over the whole table up to 17.6 % and 0.038: spikes of the
    # point phase pattern at 5°, docs/mtf-estimators.md)
    assert abs(e50) < 6.0
    assert mean_abs < 0.02
    assert res.odd_perfect.shape == res.odd_scan.shape == res.mtf.shape
    # the even coefficients of the perfect profile are orders of magnitude below the odd ones
    assert np.median(res.even_perfect) < 1e-2 * np.median(res.odd_perfect)


def test_estimators_share_the_frequency_grid():
    pts = _scan(0.1, 5.0, noise=0.005)
    a = analyse_scan(pts)
    b = analyse_scan(pts, estimator="thesis")
    assert np.array_equal(a.frequency_cyc_per_sample, b.frequency_cyc_per_sample)
    assert a.frequency_cyc_per_sample[-1] < 1.0 < 2 * a.frequency_cyc_per_sample[-1]
    assert np.array_equal(a.odd_scan, b.odd_scan)


# ---------------------------------------------------------------------------------------------
# robustness


def test_holes_offset_and_background():
    pts = roof_scan(
        rows=300,
        cols=500,
        spacing_mm=SPACING,
        slant_deg=-4.0,
        psf_sigma_mm=0.1,
        noise_mm=0.005,
        hole_fraction=0.15,
        edge_offset_mm=6.0,
        seed=4,
    )
    # a wall 40 mm behind the block beyond 22 mm from the edge: a third surface orientation
    t = math.radians(-4.0)
    u = pts[..., 0] * math.cos(t) - pts[..., 1] * math.sin(t) - 6.0
    wall = np.abs(u) > 22.0
    pts[wall, 2] = -640.0
    res = analyse_scan(pts)
    assert res.slant_deg == pytest.approx(-4.0, abs=0.01)
    e50, mean_abs = _errors(res, 0.1, False, -4.0)
    assert abs(e50) < 4.0  # one noisy scan with 15 % holes; measured -0.3 %
    assert mean_abs < 0.03
    assert res.bins * res.bin_width_mm <= 44.0  # the bins stay on the block


def test_valley_is_analysed_with_a_warning():
    pts = _scan(0.1, 5.0)
    pts[..., 2] = -1200.0 - pts[..., 2]
    res = analyse_scan(pts)
    assert not res.convex
    assert any("concave" in w for w in res.warnings)
    e50, _ = _errors(res, 0.1, False, 5.0)
    assert abs(e50) < 0.5


def test_warnings_slant_and_angle():
    r0 = analyse_scan(_scan(0.1, 1.0))
    assert any("below 2°" in w for w in r0.warnings)
    r1 = analyse_scan(_scan(0.1, 12.0))
    assert any("above 10°" in w for w in r1.warnings)
    r2 = analyse_scan(_scan(0.1, 5.0, angle=160.0))
    assert any("outside 60-150" in w for w in r2.warnings)
    r3 = analyse_scan(_scan(0.0, 5.0))  # a perfectly sharp edge never reaches MTF 0.5
    assert r3.mtf50_cyc_per_mm is None
    assert any("0.5" in w for w in r3.warnings)
    assert json.loads(json.dumps(r3.to_json(), allow_nan=False))["mtf50_cyc_per_mm"] is None


def test_to_json_keys_and_safety():
    res = analyse_scan(_scan(0.1, 5.0, noise=0.01))
    js = json.loads(json.dumps(res.to_json(), allow_nan=False))
    for key in (
        "estimator",
        "frequency_cyc_per_sample",
        "frequency_cyc_per_mm",
        "mtf",
        "odd_scan",
        "odd_perfect",
        "even_scan",
        "even_perfect",
        "noise_floor",
        "mtf50_cyc_per_mm",
        "mtf10_cyc_per_mm",
        "mtf_at_nyquist",
        "nyquist_cyc_per_mm",
        "sample_spacing_mm",
        "points_used",
        "bins",
        "edge_angle_deg",
        "slant_deg",
        "edge_direction",
        "plane_fit_rms_mm",
        "warnings",
    ):
        assert key in js, key
    assert len(js["mtf"]) == len(js["frequency_cyc_per_sample"]) == js["bins"] // 2
    assert len(js["plane_fit_rms_mm"]) == 2
    # the plane fit sees the range noise (0.01 mm along z, faces at 45°: 0.0071 normal)
    assert all(0.006 < v < 0.008 for v in js["plane_fit_rms_mm"])
    assert js["mtf10_cyc_per_mm"] > js["mtf50_cyc_per_mm"] > 0


def test_bins_log2_explicit_and_too_many():
    pts = _scan(0.1, 5.0)
    res = analyse_scan(pts, bins_log2=7)
    assert res.bins == 128
    e50, _ = _errors(res, 0.1, False, 5.0)
    assert abs(e50) < 0.5
    with pytest.raises(BadInput, match="bins_log2"):
        analyse_scan(pts, bins_log2=12)


def test_edge_choice_must_match():
    pts = _scan(0.1, 5.0, orientation="horizontal")
    with pytest.raises(BadInput, match="horizontal"):
        analyse_scan(pts, edge="vertical")
    assert analyse_scan(pts, edge="horizontal").edge_direction == "horizontal"


def test_welch_window_form():
    w = welch_window(7)
    # Numerical Recipes' form: zeros one sample outside, 1 at the centre, symmetric
    assert w[3] == 1.0
    assert w[0] == pytest.approx(1.0 - (3.0 / 4.0) ** 2)
    assert np.allclose(w, w[::-1])


# ---------------------------------------------------------------------------------------------
# unusable input


def test_bad_inputs():
    good = _scan(0.1, 5.0)
    with pytest.raises(BadInput, match="every cell is NaN"):
        analyse_scan(np.full((50, 50, 3), np.nan))
    flat = good.copy()
    flat[..., 2] = -600.0 + 0.001 * np.random.default_rng(0).normal(size=flat.shape[:2])
    with pytest.raises(BadInput, match="no edge found"):
        analyse_scan(flat)
    with pytest.raises(BadInput, match="only .* valid points"):
        analyse_scan(good[:20, :20])
    with pytest.raises(BadInput, match=r"shape \(400, 300\)"):
        analyse_scan(good[..., 2])
    with pytest.raises(BadInput, match="shape"):
        analyse_scan(good.reshape(-1, 3))
    with pytest.raises(BadInput, match="nearly parallel|no edge found"):
        analyse_scan(_scan(0.1, 5.0, angle=178.0))
    with pytest.raises(BadInput, match="numpy array"):
        analyse_scan([[1.0, 2.0, 3.0]])
    with pytest.raises(BadInput, match="estimator"):
        analyse_scan(good, estimator="iso")
    with pytest.raises(BadInput, match="edge"):
        analyse_scan(good, edge="diagonal")
    with pytest.raises(BadInput, match="bins_log2"):
        analyse_scan(good, bins_log2=2)
    inf = good.copy()
    inf[3, 3, 2] = np.inf
    with pytest.raises(BadInput, match="inf"):
        analyse_scan(inf)
    for exc_case in (np.full((50, 50, 3), np.nan), flat):
        try:
            analyse_scan(exc_case)
        except BadInput as exc:
            assert len(exc.problems) == 1 and "\n" not in exc.problems[0]


# ---------------------------------------------------------------------------------------------
# plots (smoke)


def test_plots_write_png(tmp_path):
    res = analyse_scan(_scan(0.1, 5.0, noise=0.005))
    th = analyse_scan(_scan(0.1, 5.0, noise=0.005), estimator="thesis")
    plots.plot_profiles(res, tmp_path / "p.png")
    plots.plot_spectra(th, tmp_path / "s.png")
    plots.plot_mtf(res, tmp_path / "m.png", analytic_sigma_mm=0.1)
    curves = [
        {
            "label": "a",
            "frequency_cyc_per_sample": res.frequency_cyc_per_sample,
            "frequency_cyc_per_mm": res.frequency_cyc_per_mm,
            "mtf": res.mtf,
            "mtf_std": np.full_like(res.mtf, 0.02),
        },
        {
            "label": "b",
            "frequency_cyc_per_sample": th.frequency_cyc_per_sample,
            "frequency_cyc_per_mm": th.frequency_cyc_per_mm,
            "mtf": th.mtf,
        },
    ]
    plots.plot_series(curves, tmp_path / "r.png", title="relative")
    plots.plot_series(curves, tmp_path / "a.png", title="absolute", absolute=True)
    for name in ("p", "s", "m", "r", "a"):
        data = (tmp_path / f"{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    assert not list(tmp_path.glob("*.tmp"))


# ---------------------------------------------------------------------------------------------
# the sample spacing across the edge (Δ, which sets the Nyquist frequency and the bins)


@pytest.mark.parametrize("slant", (2.0, 5.0, 8.5))
@pytest.mark.parametrize("orientation", ("vertical", "horizontal"))
@pytest.mark.parametrize("shift", (0.0, 0.25))
def test_sample_spacing_is_the_step_across_the_edge(slant, orientation, shift):
    """A slanted orthographic grid of step Δ: neighbours along a scan line are Δ·cos(slant)
    apart across the edge. ``shift`` moves every point along the edge by ``shift`` times its
    depth below the ridge, as a triangulation scanner's tilted laser plane does (points stay on
    their faces, the planes contain the edge): the step across the edge must not change."""
    step = 0.2
    pts = roof_scan(
        rows=220 if orientation == "vertical" else 160,
        cols=160 if orientation == "vertical" else 220,
        spacing_mm=step,
        slant_deg=slant,
        orientation=orientation,
        psf_sigma_mm=0.08,
        noise_mm=0.002,
        seed=4,
    )
    t = math.radians(slant)
    # the edge direction of roof_scan: (sin t, cos t) for vertical, (cos t, sin t) horizontal
    d = np.array([math.sin(t), math.cos(t), 0.0] if orientation == "vertical" else
                 [math.cos(t), math.sin(t), 0.0])  # fmt: skip
    depth = -600.0 - pts[..., 2]
    pts = pts + shift * depth[..., None] * d
    res = analyse_scan(pts)
    assert res.edge_direction == orientation
    truth = step * math.cos(t)
    # measured: relative error below 2e-5 at 0.002 mm noise for all 12 cases (the faces' noise
    # moves neighbours across the edge by ~noise·sin(45°)/Δ, averaged over ~15 k pairs)
    assert res.sample_spacing_mm == pytest.approx(truth, rel=2e-4)
    # the old rule (only the bisector component removed) fails this: it kept the shift along
    # the edge, Δ·sin(slant) plus the laser-plane-like shift (measured +0.06 % at 2°, 0 shift)
    axis = 1 if orientation == "vertical" else 0
    v = np.diff(pts, axis=axis).reshape(-1, 3)
    v = v[np.isfinite(v).all(axis=1) & (np.abs(v @ res.bisector_vector) < 0.5)]
    old = float(np.mean(np.sqrt((v * v).sum(axis=1) - (v @ res.bisector_vector) ** 2)))
    assert old > truth * (1.0 + 5e-4)


def test_first_crossing_rule():
    from engine.rigs.slanted_edge.curves import first_crossing

    f = np.array([1.0, 2.0, 3.0, 4.0])
    # plain: linear interpolation between the samples around the level
    assert first_crossing(f, np.array([0.9, 0.7, 0.3, 0.1]), 0.5) == pytest.approx(2.5)
    # the first downward crossing counts, not a later one after a rise (noise)
    assert first_crossing(f, np.array([0.9, 0.4, 0.6, 0.2]), 0.5) == pytest.approx(1.8)
    # never below the level: None
    assert first_crossing(f, np.array([0.9, 0.8, 0.7, 0.6]), 0.5) is None
    # starts below: the MTF is 1 at f = 0, so it crossed between 0 and the first sample
    assert first_crossing(f, np.array([0.25, 0.2, 0.1, 0.0]), 0.5) == pytest.approx(2.0 / 3.0)
    # ... unless told the curve has no known value at 0: then a later downward crossing
    m = np.array([0.4, 0.7, 0.3, 0.1])
    assert first_crossing(f, m, 0.5, at_zero=None) == pytest.approx(2.5)
    assert first_crossing(f, np.array([0.4, 0.3, 0.2, 0.1]), 0.5, at_zero=None) is None
    # a curve given at f = 0 below the level crossed it there; NaN samples are skipped
    assert first_crossing(np.array([0.0, 1.0]), np.array([0.3, 0.2]), 0.5) == 0.0
    assert first_crossing(f, np.array([0.9, np.nan, 0.3, 0.1]), 0.5) == pytest.approx(1 + 0.8 / 0.6)
    # exactly at the level is not below it
    assert first_crossing(f, np.array([0.9, 0.5, 0.5, 0.1]), 0.5) == pytest.approx(3.0)


def test_measured_and_true_mtf50_follow_one_rule():
    from engine.rigs.slanted_edge import curves, mtf, stages

    assert stages.first_crossing is curves.first_crossing is mtf.first_crossing
    # a truth below 0.5 from its first sample (σ large for the grid) still has an MTF50
    f = np.linspace(0.1, 2.0, 20)
    truth = analytic_mtf(f, 2.0)
    assert truth[0] < 0.5
    got = curves.first_crossing(f, truth, 0.5)
    assert 0.0 < got < f[0]


# ---------------------------------------------------------------------------------------------
# the estimator registry


def test_estimator_registry_is_the_front_door(monkeypatch):
    from engine.rigs.slanted_edge import estimators
    from engine.rigs.slanted_edge.schema import SCHEMA

    assert SCHEMA["analysis"]["estimator"].choices == tuple(estimators.ESTIMATORS)
    assert set(estimators.ESTIMATORS) == {"lsf", "thesis"}
    pts = _scan(0.1, 5.0, noise=0.005)
    for name in estimators.ESTIMATORS:
        res = analyse_scan(pts, estimator=name)
        assert res.estimator == name

    # a method added to the mapping is usable at once, and its MTF is what analyse_scan reports
    def half(profile, spectra):
        est = estimators.lsf_estimator(profile, spectra)
        est.mtf = 0.5 * est.mtf
        return est

    monkeypatch.setitem(estimators.ESTIMATORS, "half_lsf", half)
    got = analyse_scan(pts, estimator="half_lsf")
    np.testing.assert_allclose(got.mtf, 0.5 * analyse_scan(pts).mtf)
    with pytest.raises(BadInput, match="half_lsf"):
        analyse_scan(pts, estimator="nope")


@pytest.mark.parametrize(
    ("sampling", "sigma", "slant_index"), [("area", "0.068", 2), ("point", "0.085", 2)]
)
def test_bias_table_in_the_docs_is_the_measured_one(sampling, sigma, slant_index):
    """docs/mtf-estimators.md's noise-free table states what benchmarks/mtf_bias_table.py
    measures now (the tables made before the sample-spacing fix showed −17.6 % for the thesis
    estimator at area sampling, σ 0.068 mm, 5°, where it now reads +0.15 %)."""
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    spec = importlib.util.spec_from_file_location("bias", root / "benchmarks/mtf_bias_table.py")
    bias = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bias)
    slant = (3.0, 4.1, 5.0, 6.5, 7.0)[slant_index]
    got = bias._case(float(sigma), slant, area=sampling == "area")
    doc = (root / "docs/mtf-estimators.md").read_text(encoding="utf-8")
    row = next(
        line.split("|") for line in doc.splitlines() if line.startswith(f"| {sampling} | {sigma} |")
    )
    thesis = float(row[4].split("/")[slant_index].replace("−", "-"))
    assert got["thesis"][0] == pytest.approx(thesis, abs=0.02)
    assert abs(got["lsf"][0]) <= float(row[6]) + 0.005
