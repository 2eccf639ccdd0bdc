"""The translucency rig's ground truth: the dipole, the media, the transport simulator.

Tolerances come from measurements written beside them (2-core machine, llvm_ad_rgb); the
heavier cross-checks are in benchmarks/bench_translucency_transport.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from engine.errors import BadInput
from engine.rigs.gonio_brdf.objects import ellipsoid_part
from engine.rigs.translucency import checks
from engine.rigs.translucency.dipole import (
    JENSEN_MEDIA,
    Fdr,
    dipole_Rd,
    total_diffuse_reflectance,
)
from engine.rigs.translucency.media import (
    Crack,
    HomogeneousMedium,
    NoiseMix,
    build_grid_medium,
    homogeneous,
    jensen_medium,
)
from engine.rigs.translucency.transport import (
    fresnel_dielectric,
    impulse_response_detailed,
    prepare_mesh,
    response_to_irradiance_detailed,
)

# ------------------------------------------------------------------------------ dipole


def test_dipole_against_hand_computation():
    # σ′s = 1, σa = 0.01, η = 1.3, r = 1 mm, step by step from thesis fig. 2.10
    fdr = -1.440 / 1.69 + 0.710 / 1.3 + 0.668 + 0.0636 * 1.3
    a = (1 + fdr) / (1 - fdr)
    st = 1.01
    zr, zv = 1 / st, 1 / st + 4 * a / (3 * st)
    s_tr = math.sqrt(3 * 0.01 * st)
    dr, dv = math.hypot(1, zr), math.hypot(1, zv)
    rd = (
        (1 / st)
        / (4 * math.pi)
        * (
            zr * (1 + s_tr * dr) * math.exp(-s_tr * dr) / dr**3
            + zv * (1 + s_tr * dv) * math.exp(-s_tr * dv) / dv**3
        )
    )
    assert float(Fdr(1.3)) == pytest.approx(fdr, rel=1e-12)
    assert float(dipole_Rd(1.0, 1.0, 0.01, 1.3)) == pytest.approx(rd, rel=1e-12)


def test_dipole_broadcasts_three_channels():
    m = JENSEN_MEDIA["marble"]
    r = np.linspace(0.1, 10, 7)
    out = dipole_Rd(r[:, None], m["sigma_s_prime"], m["sigma_a"], m["eta"])
    assert out.shape == (7, 3) and np.all(np.diff(out, axis=0) < 0)
    assert out[3, 1] == pytest.approx(
        float(dipole_Rd(r[3], m["sigma_s_prime"][1], m["sigma_a"][1], m["eta"]))
    )


@pytest.mark.parametrize("name", sorted(JENSEN_MEDIA))
def test_dipole_integral_is_the_closed_form(name):
    # ∫ R_d 2πr dr is exactly the closed form (the integrand is a total derivative); adaptive
    # quadrature in log r reaches ~1e-10 here, so 1e-7 leaves room
    m = JENSEN_MEDIA[name]
    for c in range(3):
        sp, sa = m["sigma_s_prime"][c], m["sigma_a"][c]

        def f(u, sp=sp, sa=sa):
            r = math.exp(u)
            return float(dipole_Rd(r, sp, sa, m["eta"])) * 2 * math.pi * r * r

        total = quad(f, math.log(1e-7), math.log(1e5), limit=400, epsabs=0, epsrel=1e-11)[0]
        closed = float(total_diffuse_reflectance(sp / (sp + sa), m["eta"]))
        assert total == pytest.approx(closed, rel=1e-7)


def test_jensen_table_values():
    assert JENSEN_MEDIA["skim_milk"]["sigma_s_prime"] == (0.70, 1.22, 1.90)
    assert JENSEN_MEDIA["ketchup"]["sigma_a"] == (0.061, 0.97, 1.45)
    assert JENSEN_MEDIA["apple"]["eta"] == 1.3 and JENSEN_MEDIA["marble"]["eta"] == 1.5


# ------------------------------------------------------------------------------ media


def test_bad_media_are_refused_with_key_value_and_rule():
    with pytest.raises(BadInput) as e:
        homogeneous((1, 1, 1), (0.1, 0.0, -1), 1.0)
    msg = str(e.value)
    assert "medium.sigma_a_per_mm[1] = 0" in msg and "must be > 0" in msg
    assert "medium.sigma_a_per_mm[2] = -1" in msg
    assert "medium.eta = 1.0: must be a number > 1" in msg
    with pytest.raises(BadInput, match="three values"):
        homogeneous((1, 1), (0.1, 0.1, 0.1), 1.3)
    with pytest.raises(BadInput, match="medium.preset"):
        jensen_medium("granite")


def test_grid_medium_structures():
    v, f = checks.box_mesh((10, 10, 10))
    base = jensen_medium("marble")
    dark = homogeneous((0.5, 0.5, 0.5), (0.5, 0.5, 0.5), 1.5)
    void = homogeneous((0.01, 0.01, 0.01), (0.001, 0.001, 0.001), 1.5)
    hom = build_grid_medium(v, f, base)
    assert hom.shape == (1, 1, 1)
    assert np.allclose(hom.majorant, base.sigma_t_per_mm)
    mix = build_grid_medium(v, f, base, 0.5, mix=NoiseMix(dark, 4.0, seed=3, coverage=0.3))
    assert 0.2 < mix.notes["mix_fraction_mean"] < 0.4
    again = build_grid_medium(v, f, base, 0.5, mix=NoiseMix(dark, 4.0, seed=3, coverage=0.3))
    assert np.array_equal(mix.sigma_t, again.sigma_t)  # seeded
    crack = build_grid_medium(v, f, base, 0.25, cracks=(Crack((0, 0, 0), (1, 0, 0), 0.5, void),))
    st, _ = crack.lookup(np.array([[0.1, 0, 0], [3.0, 0, 0]]), np.array([0, 0]))
    assert st[0] < 0.05 and st[1] == pytest.approx(base.sigma_t_per_mm[0])
    shell = build_grid_medium(v, f, base, 0.5, shell_mm=2.0)
    st, _ = shell.lookup(np.array([[0, 0, 0], [0, 0, 9.0]]), np.array([1, 1]))
    assert st[0] == 0 and st[1] > 2
    with pytest.raises(BadInput, match="thickness_mm"):
        build_grid_medium(v, f, base, 0.5, cracks=(Crack((0, 0, 0), (1, 0, 0), 0.0, void),))


# ------------------------------------------------------------------------------ transport


def test_fresnel_limits():
    r, ct = fresnel_dielectric(np.array([1.0, 0.0, 0.5]), 1.5)
    assert r[0] == pytest.approx(0.04) and r[1] == pytest.approx(1.0)
    r_in, _ = fresnel_dielectric(np.array([0.5]), 1 / 1.5)  # sin θ = 0.87 > 1/1.5: TIR
    assert r_in[0] == 1.0


@pytest.fixture(scope="module")
def sphere():
    v, f = ellipsoid_part((0, 0, 0), (5, 5, 5), 16)
    return prepare_mesh((v, f))


def _energy(t):
    return (
        t["exited"]
        + t["absorbed"]
        + t["specular"]
        + t["paint"]
        + t["lost"]
        - (t["rr_killed"] - t["rr_added"])
    )


@pytest.mark.parametrize("backend", ["drjit", "numpy"])
def test_energy_is_conserved(sphere, backend):
    # every unit of incident power is reflected, exits, or is absorbed; Russian roulette is
    # unbiased: its net (killed − added) over 20k paths was ≤ 4e-4 here (its std ≈ 2e-4)
    r = impulse_response_detailed(
        sphere, jensen_medium("skin1"), (0, 0, 5), None, 20000, 1, backend=backend
    )
    assert np.allclose(_energy(r.tallies), 1.0, atol=1.5e-3)
    assert np.all(r.tallies["lost"] < 1e-4)
    assert r.tallies["specular"][0] == pytest.approx(((1.3 - 1) / 2.3) ** 2, rel=1e-3)


def test_without_absorption_everything_that_enters_leaves(sphere):
    m = HomogeneousMedium((1.0, 1.0, 1.0), (1e-7, 1e-7, 1e-7), 1.3)
    r = impulse_response_detailed(sphere, m, (0, 0, 5), None, 5000, 2)
    assert np.allclose(r.tallies["exited"], r.tallies["entered"], atol=1e-3)


def test_numpy_and_drjit_walks_agree(sphere):
    # same physics, independent random numbers: exited fractions agree to a few standard
    # errors (std of the exited fraction at 20k paths ≈ 0.3 %)
    med = jensen_medium("skin1")
    a = impulse_response_detailed(sphere, med, (0, 0, 5), None, 20000, 3, backend="numpy")
    b = impulse_response_detailed(sphere, med, (0, 0, 5), None, 20000, 4, backend="drjit")
    assert np.allclose(a.tallies["exited"], b.tallies["exited"], atol=0.012)
    assert b.extra["backend"] == "drjit" and a.extra["backend"] == "numpy"


def test_reciprocity_on_a_sphere(sphere):
    # hat-shaped diffuse irradiance of unit power at vertex i, radiosity at j, and back: exact
    # reciprocity of the BSSRDF makes B_j(i) = B_i(j); at 60k paths the relative standard
    # error of each value was 3-6 % for vertices 3-7 mm apart, so 4σ of the difference
    tm = sphere
    med = jensen_medium("skin2")
    ii, jj = int(np.argmax(tm.vertices[:, 2])), int(np.argmax(tm.vertices[:, 0]))
    vals = []
    for src, dst in ((ii, jj), (jj, ii)):
        e = np.zeros((tm.n_vertices, 3))
        e[src, 0] = 1.0 / tm.vertex_areas[src]
        r = response_to_irradiance_detailed(tm, med, e, 60000, seed=src)
        vals.append((r.radiosity[dst, 0], r.stderr[dst, 0]))
    (a, sa), (b, sb) = vals
    assert a > 0 and b > 0
    assert abs(a - b) < 4 * math.hypot(sa, sb), (a, sa, b, sb)


def test_against_volpath_on_a_slab():
    # η = 1 (index-matched null boundary, the case volpath can render with a delta light),
    # σ′s = 1, σa = 0.1 per mm, 80×80×40 mm slab. Radiance straight up under unit irradiance:
    # volpath 0.1281 ± 0.0004 (16², 256 spp); ours 0.1297 ± 0.0015 in a 15° cone at 200k paths
    # (the cone's own bias < 1 %: 10°..30° gave 0.1299..0.1308). Here fewer samples: 5σ + 1 %
    half = (40, 40, 20)
    lv, sv = checks.volpath_normal_radiance(1.1, 1 / 1.1, half, spp=64, res=8)
    med = HomogeneousMedium((1.0, 1.0, 1.0), (0.1, 0.1, 0.1), 1.0)
    r = impulse_response_detailed(
        checks.box_mesh(half), med, (0, 0, 20), (0, 0, -1), 60000, 5, channels=(0,)
    )
    lo, so = checks.normal_radiance_per_irradiance(r, 0, 20.0)
    assert abs(lo - lv) < 5 * math.hypot(sv, so) + 0.01 * lv, (lo, so, lv, sv)


def test_against_the_dipole_far_from_the_spot():
    # skim milk at 476 nm (σ′t = 1.91 /mm), semi-infinite (120×120×80 mm box), 3-10 mm from
    # the spot (≥ 6/σ′t): at 100k paths B/(T R_d) was 0.95-1.04 (± 0.012-0.024); nearer
    # (0.5-1 mm) the dipole is 20 % off, as Jensen 2001 fig. 4 shows. Tolerance 12 % at 40k.
    med = jensen_medium("skim_milk")
    r = impulse_response_detailed(
        checks.box_mesh((60, 60, 40)), med, (0, 0, 40), (0, 0, -1), 40000, 6, channels=(2,)
    )
    _, ratio, se = checks.dipole_ratio(r, med, np.array([3.0, 4.0, 6.0, 10.0]), 2, 40.0)
    assert np.all(np.abs(ratio - 1) < 0.12), (ratio, se)
