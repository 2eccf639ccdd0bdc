"""Photon emission from the light field (thesis §6.6.1): alias tables, statistics, power, storage.

Statistical tests: photons are splatted on a plane into B bins; each bin's summed power is
compared with the deterministic irradiance of the *reconstructed* light field integrated over
the bin (``LightField.irradiance_parallel`` on 16 × 16 sub-samples per bin: midpoint error
< 1e-4 relative, below the ≈ 1 % Monte-Carlo noise per bin). Z-scores use the per-bin sample
variance of the photon powers; the threshold is Šidák-corrected for a family-wise false
alarm rate of 1e-3 over the B bins (|z| < 4.0 for B = 64). Seeds are fixed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from engine.rigs.light_source import bases as B
from engine.rigs.light_source import profiles as P
from engine.rigs.light_source import reconstruction as R
from engine.rigs.light_source import sampler as SM
from engine.rigs.light_source import synthetic as S
from engine.units import MM2_TO_M2

PLANE = R.MeasurementPlane.centred(750.0, (600.0, 600.0), (60, 60))
DISK = S.LambertianDisk(10.0, 30.0, 1000.0)
N = 1_000_000
ALPHA = 1e-3


@pytest.fixture(scope="module")
def fields():
    out = {}
    for kind in P.KINDS:
        grid = B.make_grid(kind, 30.0, (7, 7))
        out[kind] = R.LightField.from_measurements(
            grid, PLANE, DISK.measure(grid, PLANE, radial=8, angular=32)
        )
    return out


def _splat(pos, dirs, power, z, edges):
    k = (z - pos[:, 2].astype(np.float64)) / dirs[:, 2]
    x = pos[:, 0] + dirs[:, 0] * k
    y = pos[:, 1] + dirs[:, 1] * k
    w = power.astype(np.float64)
    h1 = np.histogram2d(x, y, [edges, edges], weights=w)[0]
    h2 = np.histogram2d(x, y, [edges, edges], weights=w * w)[0]
    return h1, h2


def _expected(lf, z, edges, interp, sub=16):
    nb = edges.size - 1
    width = edges[1] - edges[0]
    xs = edges[0] + (np.arange(nb * sub) + 0.5) * width / sub
    e = lf.irradiance_parallel(z, xs, xs, interp)
    return e.reshape(nb, sub, nb, sub).mean(axis=(1, 3)) * width**2 * MM2_TO_M2


def _max_z(h1, h2, expected, n):
    var = h2 - h1**2 / n
    ok = var > 0
    assert np.all(np.abs(h1[~ok] - expected[~ok]) < 1e-12)  # empty bins: nothing expected
    return float(np.max(np.abs(h1[ok] - expected[ok]) / np.sqrt(var[ok])))


def _z_threshold(bins: int) -> float:
    per_bin = 1 - (1 - ALPHA) ** (1 / bins)
    return float(stats.norm.ppf(1 - per_bin / 2))


CASES = [
    ("bellq", "filter", "signed", "bilinear", 750.0),
    ("bellq", "filter", "signed", "bilinear", 3000.0),
    ("bellq", "filter", "signed", "box", 750.0),
    ("bspline", "filter", "signed", "bilinear", 3000.0),
    ("bellq", "cell", "signed", "box", 3000.0),
    ("bspline", "cell", "signed", "box", 750.0),
]


@pytest.mark.parametrize("kind,strategy,negatives,interp,z", CASES)
def test_photons_reproduce_the_irradiance(fields, kind, strategy, negatives, interp, z):
    lf = fields[kind]
    tab = SM.build_photon_table(lf, strategy, negatives, interp=interp)
    pos, dirs, pw = tab.emit_photons(N, np.random.default_rng(11))
    ds = PLANE.pixel_size[0]
    reach = 300.0 + (ds / 2 if tab.interp == "bilinear" else 0.0)  # support of the M filter
    s_half = max(abs(b) for b in lf.grid.u.support())  # rays from the edge of S's grid
    half = reach * z / 750.0 + abs(1 - z / 750.0) * s_half
    if z == 750.0 and tab.interp == "box":
        half = 300.0  # bins aligned with the pixels of M: the box expectation is exact there
    edges = np.linspace(-half, half, 9)
    h1, h2 = _splat(pos, dirs, pw, z, edges)
    exp = _expected(lf, z, edges, tab.interp)
    assert _max_z(h1, h2, exp, N) < _z_threshold(64)
    # every photon crosses M within the support of its filter, so all land in the bins
    assert h1.sum() == pytest.approx(np.sum(pw, dtype=np.float64), rel=1e-9, abs=1e-12)


def test_the_test_can_fail(fields):
    """The same check rejects photons from the wrong light field (the clamped one)."""
    lf = fields["bspline"]
    tab = SM.build_photon_table(lf, "filter", "clamp", renormalise=True)
    pos, dirs, pw = tab.emit_photons(N, np.random.default_rng(12))
    edges = np.linspace(-1260, 1260, 9)
    h1, h2 = _splat(pos, dirs, pw, 3000.0, edges)
    assert _max_z(h1, h2, _expected(lf, 3000.0, edges, "bilinear"), N) > 10


@pytest.mark.parametrize("kind", P.KINDS)
def test_clamp_is_exact_for_the_clamped_field_and_reports_the_bias(fields, kind):
    lf = fields[kind]
    tab = SM.build_photon_table(lf, "filter", "clamp")
    d = lf.images
    pos_w, neg_w = np.maximum(d, 0).sum(), np.maximum(-d, 0).sum()
    assert tab.discarded_fraction == pytest.approx(neg_w / pos_w, rel=1e-12)
    # measured: bellq 10 % of the positive weight, bspline 44 % (its projection rings)
    assert (
        (0.05 < tab.discarded_fraction < 0.2)
        if kind == "bellq"
        else (0.3 < tab.discarded_fraction < 0.6)
    )
    pos, dirs, pw = tab.emit_photons(N, np.random.default_rng(13))
    assert np.all(pw > 0)
    clamped = R.LightField(lf.grid, lf.plane, np.maximum(d, 0))
    edges = np.linspace(-1260, 1260, 9)
    h1, h2 = _splat(pos, dirs, pw, 3000.0, edges)
    assert _max_z(h1, h2, _expected(clamped, 3000.0, edges, "bilinear"), N) < _z_threshold(64)
    # the bias on the 3 m plane (deterministic): the clamped field minus the signed one
    x = np.linspace(-600, 600, 61)
    e_s = lf.irradiance_parallel(3000.0, x, x)
    e_c = clamped.irradiance_parallel(3000.0, x, x)
    rel = np.abs(e_c - e_s).sum() / np.abs(e_s).sum()
    assert rel == pytest.approx(
        tab.discarded_fraction * tab.power[0] / lf.total_power(), rel=0.2
    )  # nearly all discarded energy lands in the window


@pytest.mark.parametrize("kind", P.KINDS)
def test_pointwise_clamp_of_the_cell_table(fields, kind):
    """cell + clamp removes only the negative radiance: less than the nodal clamp."""
    lf = fields[kind]
    nodal = SM.build_photon_table(lf, "filter", "clamp")
    tab = SM.build_photon_table(lf, "cell", "clamp", renormalise=True)
    # measured: bellq 6.1 % (nodal 10 %), bspline 14 % (nodal 44 %)
    assert 0.0 < tab.discarded_fraction < 0.75 * nodal.discarded_fraction
    _, _, pw = tab.emit_photons(N, np.random.default_rng(15))
    assert np.all(pw >= 0) and np.mean(pw == 0) > 0.005
    assert np.sum(pw, dtype=np.float64) == pytest.approx(lf.total_power(), rel=0.01)


def test_power_conservation(fields):
    lf = fields["bellq"]
    signed = SM.build_photon_table(lf)
    assert signed.power[0] == pytest.approx(lf.total_power(), rel=1e-12)
    _, _, pw = signed.emit_photons(N, np.random.default_rng(14))
    w = pw.astype(np.float64)
    sigma = math.sqrt(np.sum(w * w) - np.sum(w) ** 2 / N)
    assert abs(np.sum(w) - lf.total_power()) < 5 * sigma
    assert np.all(np.abs(np.abs(w) - signed.total_weight / N) < 1e-6 * signed.total_weight / N)
    clamp = SM.build_photon_table(lf, negatives="clamp")
    _, _, pw = clamp.emit_photons(N, np.random.default_rng(14))
    assert np.sum(pw, dtype=np.float64) == pytest.approx(clamp.power[0], rel=1e-6)
    ren = SM.build_photon_table(lf, negatives="clamp", renormalise=True)
    _, _, pw = ren.emit_photons(N, np.random.default_rng(14))
    assert np.sum(pw, dtype=np.float64) == pytest.approx(lf.total_power(), rel=1e-6)


def test_alias_table_is_exact():
    rng = np.random.default_rng(3)
    cases = [
        rng.lognormal(0, 3, 20000),
        np.where(rng.random(5000) < 0.2, rng.random(5000), 0.0),
        0.5 ** np.arange(200.0),
        np.ones(17),
        np.r_[np.zeros(10), 1.0, np.zeros(5)],
        np.r_[1e6, np.full(1000, 1e-6)],
    ]
    for w in cases:
        prob, alias = SM.build_alias_table(w)
        p = SM.alias_distribution(prob, alias)
        assert np.max(np.abs(p - w / w.sum())) * w.size < 1e-9
        table = SM.pack_alias_table(prob, alias, np.zeros(w.size, bool))
        p2 = SM.alias_distribution(*SM.unpack_alias_table(table)[:2])
        # 32-bit thresholds: each slot's split is rounded by ≤ 2⁻³³, and an entry that is
        # the alias of m slots collects m such errors
        m = np.bincount(alias, minlength=w.size)
        assert np.all(np.abs(p2 - w / w.sum()) * w.size <= (m + 1) * 2.0**-33 + 1e-9)
    with pytest.raises(ValueError):
        SM.build_alias_table(np.array([1.0, -1.0]))


def test_alias_sampling_frequencies():
    rng = np.random.default_rng(4)
    w = rng.random(40) ** 3
    neg = rng.random(40) < 0.3
    table = SM.pack_alias_table(*SM.build_alias_table(w), neg)
    idx, flag = SM.sample_alias(table, 2_000_000, np.random.default_rng(5))
    counts = np.bincount(idx, minlength=40)
    expected = w / w.sum() * idx.size
    chi2 = float(np.sum((counts - expected) ** 2 / expected))
    assert stats.chi2.sf(chi2, df=39) > 1e-3
    assert np.array_equal(flag, neg[idx])


def test_emitted_rays_geometry_and_transform(fields):
    lf = fields["bspline"]
    tab = SM.build_photon_table(lf)
    pos, dirs, pw = tab.emit_photons(200_000, np.random.default_rng(6))
    assert pos.shape == dirs.shape == (200_000, 3) and pw.shape == (200_000,)
    assert pos.dtype == dirs.dtype == pw.dtype == np.float32
    assert np.all(pos[:, 2] == 0) and np.all(dirs[:, 2] > 0)
    assert np.allclose(np.linalg.norm(dirs, axis=1), 1, atol=1e-6)
    lo, hi = lf.grid.u.support()
    assert pos[:, 0].min() >= lo - 1e-3 and pos[:, 0].max() <= hi + 1e-3
    s = pos[:, 0] + dirs[:, 0] * 750.0 / dirs[:, 2]
    ds = PLANE.pixel_size[0]
    assert s.min() >= -300 - ds / 2 - 1e-2 and s.max() <= 300 + ds / 2 + 1e-2
    c, sn = math.cos(0.7), math.sin(0.7)
    mat = np.array([[1, 0, 0, 10.0], [0, c, -sn, -20.0], [0, sn, c, 1500.0], [0, 0, 0, 1]])
    p2, d2, pw2 = tab.emit_photons(1000, np.random.default_rng(7), to_world=mat)
    p1, d1, pw1 = tab.emit_photons(1000, np.random.default_rng(7))
    assert np.allclose(p2, p1 @ mat[:3, :3].T + mat[:3, 3], atol=1e-3)
    assert np.allclose(d2, d1 @ mat[:3, :3].T, atol=1e-6) and np.array_equal(pw1, pw2)
    p64, d64, _ = tab.emit_photons(1000, np.random.default_rng(7), dtype=np.float64)
    assert p64.dtype == np.float64 and np.allclose(p64, p1, atol=1e-4)


def test_channels(fields):
    lf = fields["bellq"]
    rgb = R.LightField(lf.grid, lf.plane, lf.images[..., None] * np.array([1.0, 0.5, 2.0]))
    tab = SM.build_photon_table(rgb)
    _, _, pw = tab.emit_photons(N, np.random.default_rng(8))
    assert pw.shape == (N, 3)
    assert np.allclose(pw[:, 1], 0.5 * pw[:, 0], rtol=1e-6)
    assert np.allclose(pw[:, 2], 2.0 * pw[:, 0], rtol=1e-6)
    total = pw.astype(np.float64).sum(axis=0)
    assert np.allclose(total, rgb.total_power(), rtol=0.01)


@pytest.mark.parametrize("strategy", SM.STRATEGIES)
def test_table_round_trip(fields, tmp_path, strategy):
    tab = SM.build_photon_table(fields["bspline"], strategy)
    path = tab.save(tmp_path / f"t_{strategy}.npz")
    back = SM.PhotonTable.load(path)
    assert np.array_equal(back.table, tab.table)
    a = tab.emit_photons(5000, np.random.default_rng(9))
    b = back.emit_photons(5000, np.random.default_rng(9))
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    with np.load(path, allow_pickle=False) as z:  # loads without pickles
        assert "meta" in z.files
