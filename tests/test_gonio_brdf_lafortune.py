"""Known-answer tests of the Lafortune BRDF in pbrt's convention (engine/rigs/gonio_brdf)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.gonio_brdf.lafortune import (
    PBRT_V1_BLUEPAINT,
    LafortuneLobe,
    LafortuneModel,
    directional_albedo,
    evaluate,
    normalised_phong_lobe,
)

# Float64 arithmetic on O(1) values: a few ulps of 2.2e-16 after ~10 operations.
RTOL_ROUNDING = 1e-13


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_upper_directions(rng, n):
    v = rng.normal(size=(n, 3))
    v[:, 2] = np.abs(v[:, 2]) + 1e-3  # above the surface
    return unit(v)


def one_lobe_model(kd, cx, cy, cz, n):
    lobe = LafortuneLobe(*(np.asarray(v, dtype=float) for v in (cx, cy, cz, n)))
    return LafortuneModel(np.asarray(kd, dtype=float), (lobe,))


def test_hand_computed_value():
    # wi = (0.6, 0, 0.8), wo = (-0.6, 0, 0.8): the mirror pair in the x-z plane.
    # base = Cx·(0.6·−0.6) + Cy·0 + Cz·0.64 = −0.36·Cx + 0.64·Cz.
    # Channel 0: Cx = −1, Cz = 1, n = 2 → base = 1.0, lobe = 1; kd/π = 0.5/π.
    # Channel 1: Cx = −0.5, Cz = 0.5, n = 3 → base = 0.5, lobe = 0.125; kd/π = 0.25/π.
    # Channel 2: Cx = 0, Cz = 2, n = 0.5 → base = 1.28, lobe = sqrt(1.28); kd = 0.
    m = one_lobe_model(
        [0.5, 0.25, 0.0], [-1.0, -0.5, 0.0], [7.0, 7.0, 7.0], [1.0, 0.5, 2.0], [2.0, 3.0, 0.5]
    )
    f = evaluate(m, np.array([0.6, 0.0, 0.8]), np.array([-0.6, 0.0, 0.8]))
    expected = [0.5 / math.pi + 1.0, 0.25 / math.pi + 0.125, math.sqrt(1.28)]
    np.testing.assert_allclose(f, expected, rtol=RTOL_ROUNDING)


def test_negative_base_gives_zero():
    # A forward lobe (Cx = Cy = −1, Cz = 1) asked for the retro direction wo = wi:
    # base = −wx² − wy² + wz² < 0 for θ > 45°, so the lobe adds exactly 0 (pbrt's Pow), not
    # NaN (fractional n) and not |base|^n or a sign-flipped value (integer n).
    wi = unit([0.9, 0.1, 0.3])
    for n in (2.0, 3.0, 2.5):
        m = one_lobe_model([0.0] * 3, [-1.0] * 3, [-1.0] * 3, [1.0] * 3, [n] * 3)
        assert np.all(evaluate(m, wi, wi) == 0.0)
    # Base exactly 0 also gives 0, even for n = 0 (pbrt: c > 0 ? pow(c, e) : 0).
    m0 = one_lobe_model([0.0] * 3, [0.0] * 3, [0.0] * 3, [1.0] * 3, [0.0] * 3)
    assert np.all(evaluate(m0, unit([1, 0, 1e-300]), unit([0, 1, 0])) == 0.0)


def test_one_sided_and_pbrt_raw():
    m = LafortuneModel.from_table(PBRT_V1_BLUEPAINT)
    below = np.array([0.3, 0.0, -0.95])
    above = unit([0.2, 0.1, 0.9])
    assert np.all(evaluate(m, below, above) == 0.0)
    assert np.all(evaluate(m, below, above, one_sided=False) > 0.0)  # pbrt's BxDF::f


def test_reciprocity_vectorised():
    rng = np.random.default_rng(9)
    wi = random_upper_directions(rng, 2000)
    wo = random_upper_directions(rng, 2000)
    m = LafortuneModel.from_table(PBRT_V1_BLUEPAINT)
    # The base is symmetric in (wi, wo) term by term: equal bit for bit, not just close.
    assert np.array_equal(evaluate(m, wi, wo), evaluate(m, wo, wi))
    # Vectorised over pairs and broadcasting one wo against many wi.
    assert evaluate(m, wi, wo[0]).shape == (2000, 3)
    np.testing.assert_array_equal(
        evaluate(m, wi[:5], wo[0]), [evaluate(m, w, wo[0]) for w in wi[:5]]
    )


def test_pure_diffuse_albedo_closed_form():
    # ρ(wo) = ∫ kd/π cos θ dω = kd for every wo. Gauss-Legendre in cos θ is exact for a
    # polynomial of degree 1, the φ rule for a constant: only rounding is left.
    m = LafortuneModel(np.array([0.2, 0.5, 0.9]), ())
    th = np.radians([0.0, 30.0, 60.0, 89.0])
    wo = np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], axis=-1)
    np.testing.assert_allclose(directional_albedo(m, wo), np.tile(m.kd, (4, 1)), rtol=1e-13)


def test_normalised_lobe_albedo_closed_form_and_bound():
    # −Cx = −Cy = Cz = C, C^n = ρs(n+2)/(2π): at normal incidence ρ = kd + ρs exactly
    # (∫ (n+2)/(2π) cos^(n+1) θ dω = 1; degree n+1 = 11 ≤ 2·64−1 for the quadrature: exact).
    kd = np.array([0.3, 0.2, 0.1])
    rho_s = np.array([0.6, 0.7, 0.8])
    m = LafortuneModel(kd, (normalised_phong_lobe(rho_s, 10.0),))
    np.testing.assert_allclose(directional_albedo(m, np.array([0, 0, 1.0])), kd + rho_s, rtol=1e-12)
    # Elsewhere part of the lobe falls below the horizon: ρ ≤ kd + ρs ≤ 1 (physically plausible).
    th = np.radians(np.arange(0.0, 90.0, 5.0))
    wo = np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], axis=-1)
    rho = directional_albedo(m, wo, n_theta=128, n_phi=256)
    assert np.all(rho <= kd + rho_s + 1e-12) and np.all(rho <= 1.0)
    assert np.all(np.diff(rho[:, 0]) < 1e-12)  # decreases towards grazing


def test_published_pbrt_v1_bluepaint_round_trip():
    table = PBRT_V1_BLUEPAINT
    m = LafortuneModel.from_table(table)
    assert m.to_table() == table  # the rig-file table comes back unchanged
    assert LafortuneModel.from_table(m.to_table()).to_table() == table

    def pbrt_f(wo, wi):
        # A line-by-line transcription of pbrt-v1 core/reflection.cpp Lafortune::f with
        # bluepaint.cpp's arguments (x = y = xy, z, e): one channel at a time, scalars.
        out = []
        for c in range(3):
            ret = table["kd"][c] / math.pi
            for lobe in table["lobes"]:
                v = (
                    lobe["cx"][c] * wo[0] * wi[0]
                    + lobe["cy"][c] * wo[1] * wi[1]
                    + lobe["cz"][c] * wo[2] * wi[2]
                )
                ret += v ** lobe["n"][c] if v > 0 else 0.0
            out.append(ret)
        return out

    rng = np.random.default_rng(5)
    wi = random_upper_directions(rng, 200)
    wo = random_upper_directions(rng, 200)
    # include exact mirror pairs (the sharp third lobe, n ≈ 60, peaks there)
    wo[:20] = wi[:20] * [-1, -1, 1]
    ours = evaluate(m, wi, wo)
    ref = np.array([pbrt_f(b, a) for a, b in zip(wi, wo, strict=True)])
    np.testing.assert_allclose(ours, ref, rtol=RTOL_ROUNDING)


def test_published_bluepaint_albedo_below_one():
    # Converged: 64×128 and 128×256 nodes agree to < 1e-8 (measured), so a 1e-6 margin is safe.
    m = LafortuneModel.from_table(PBRT_V1_BLUEPAINT)
    th = np.radians(np.arange(0.0, 90.0, 5.0))
    wo = np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], axis=-1)
    a = directional_albedo(m, wo)
    b = directional_albedo(m, wo, n_theta=128, n_phi=256)
    np.testing.assert_allclose(a, b, atol=1e-6)
    assert a.max() < 1.0  # measured 0.771 (blue channel, grazing)


def test_bad_tables_report_every_problem():
    with pytest.raises(BadInput) as err:
        LafortuneModel.from_table(
            {
                "kd": [0.1, 0.2],
                "lobes": [
                    {"cx": [1, 1, 1], "cy": [1, 1, 1], "cz": [1, 1, 1], "n": [-1, 2, 2], "q": 1}
                ],
            },
            where="materials.paint",
        )
    text = str(err.value)
    assert "materials.paint.kd" in text and "three finite numbers" in text
    assert "materials.paint.lobes[0].n" in text and ">= 0" in text
    assert "unknown keys ['q']" in text
    assert len(err.value.problems) == 3
