"""Robertson et al. 2003 HDR (engine/rigs/gonio_brdf/robertson.py): weights, the merge formula by
hand, recovery of a known response and radiance on synthetic stacks, masks, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.gonio_brdf.robertson import (
    merge,
    merge_known_response,
    recover_response,
    robertson_weights,
)


def gamma_stack(seed=0, h=200, w=300, noise=0.002, gamma=2.2, bits=8, ratio=2.0, n=7):
    """Radiance E (H, W, 3) spanning 200:1, a gamma camera, Gaussian read noise (linear)."""
    rng = np.random.default_rng(seed)
    E = np.exp(rng.uniform(math.log(0.3), math.log(60), (h, w, 1))) * np.array([1.0, 0.7, 0.4])
    times = 0.02 * ratio ** np.arange(n)
    top = 2**bits - 1
    dtype = np.uint8 if bits == 8 else np.uint16
    imgs = [
        np.round(top * np.clip(E * t + rng.normal(0, noise, E.shape), 0, 1) ** (1 / gamma)).astype(
            dtype
        )
        for t in times
    ]
    return E, times, imgs


def test_weights_are_opencvs():
    w = robertson_weights(256)
    assert w[0] == pytest.approx(0, abs=1e-15) and w[255] == pytest.approx(0, abs=1e-15)
    # OpenCV RobertsonWeights at code 64: v = 64/63.75 − 2, e⁴/(e⁴−1)·exp(−v²) + 1/(1−e⁴)
    e4 = math.exp(4)
    v = 64 / 63.75 - 2
    assert w[64] == pytest.approx(e4 / (e4 - 1) * math.exp(-v * v) + 1 / (1 - e4), rel=1e-14)
    assert w.max() < 1 and w[127] == pytest.approx(1, abs=1e-4)  # peak 1 at 127.5
    assert np.all(np.diff(w[:128]) > 0) and np.all(np.diff(w[128:]) < 0)
    w16 = robertson_weights(65536)
    assert w16[0] == pytest.approx(0, abs=1e-12) and w16[32767] == pytest.approx(1, abs=1e-8)


def test_merge_formula_by_hand():
    # One pixel, one channel, codes 64 and 200 at t = 1 s and 2 s, inverse response I(m) = m:
    # x = (w64·1·64 + w200·2·200) / (w64·1 + w200·4).
    w = robertson_weights(256)
    imgs = [np.full((1, 1), 64, np.uint8), np.full((1, 1), 200, np.uint8)]
    out = merge_known_response(imgs, [1.0, 2.0], np.arange(256.0))
    expected = (w[64] * 64 + w[200] * 2 * 200) / (w[64] + w[200] * 4)
    # float32 tables and sums (the merge's working precision): 1e-6 relative
    assert out.radiance[0, 0, 0] == pytest.approx(expected, rel=1e-6)
    assert out.weight_sum[0, 0, 0] == pytest.approx(w[64] + 4 * w[200], rel=1e-6)


def test_unresolved_masks():
    # p0 saturated everywhere, p1 black everywhere, p2 fine; channel 1 of p3 saturated only
    a = np.array([[[255, 255, 255], [0, 0, 0], [100, 100, 100], [100, 255, 100]]], np.uint8)
    b = np.array([[[255, 255, 255], [0, 0, 0], [180, 180, 180], [180, 255, 180]]], np.uint8)
    out = merge_known_response([a, b], [1.0, 2.0], np.arange(256) / 255.0)
    assert out.unresolved.tolist() == [[True, True, False, True]]
    assert out.too_bright.tolist() == [[True, False, False, True]]
    assert out.too_dark.tolist() == [[False, True, False, False]]
    assert np.isnan(out.radiance[0, 0]).all() and np.isnan(out.radiance[0, 3, 1])
    assert np.isfinite(out.radiance[0, 2]).all() and np.isfinite(out.radiance[0, 3, [0, 2]]).all()


def test_validity_masks_drop_samples():
    # a valid=False sample is left out: only the second exposure counts
    imgs = [np.full((1, 2, 1), 100, np.uint8), np.full((1, 2, 1), 150, np.uint8)]
    valid = [np.array([[False, True]]), np.array([[True, True]])]
    inv = np.arange(256) / 255.0
    out = merge_known_response(imgs, [1.0, 2.0], inv, valid=valid)
    assert out.radiance[0, 0, 0] == pytest.approx(150 / 255 / 2, rel=1e-6)
    assert out.radiance[0, 1, 0] != pytest.approx(150 / 255 / 2, rel=1e-3)


@pytest.mark.parametrize("seed", [0, 1])
def test_recovers_a_gamma_response_and_the_radiance(seed):
    E, times, imgs = gamma_stack(seed)
    out, rec = merge(imgs, times)
    assert rec.converged and rec.iterations <= 10  # measured: 6
    inv = rec.inverse_response
    assert inv.shape == (256, 3)
    assert np.all(inv[128] == 1.0) and np.all(np.diff(inv, axis=0) >= 0)
    m = np.arange(256)
    true = (m / 255) ** 2.2 / (128 / 255) ** 2.2  # normalised at 128 as the recovery is
    err = np.abs(inv[1:] / true[1:, None] - 1)  # code 0: true value 0
    # codes 32..250: measured max 2.8-3.3 % over seeds 0-2; the iteration starts linear and
    # converges slowly along the response's exponent, so a few % remain. Below code 32 the
    # recovered value is the mean exposure of a code under 0.002 read noise (≈ code 16's
    # own level), which is not f⁻¹ itself: no bound there.
    assert err[31:250].max() < 0.04
    x_true = np.broadcast_to(E / (128 / 255) ** 2.2, out.radiance.shape)
    ok = ~out.unresolved
    rel = out.radiance[ok] / x_true[ok] - 1
    # measured 1.16-1.22 % (the true response gives 0.49 %: quantisation and noise)
    assert np.sqrt(np.mean(rel**2)) < 0.015
    # the unresolved pixels are the ones saturated even at the shortest time (E·t ≥ 1)
    assert out.too_bright[out.unresolved].all()
    assert (E[..., 0] * times[0] > 0.9)[out.unresolved].all()


def test_known_linear_response_recovers_radiance():
    E, times, imgs = gamma_stack(3, gamma=1.0, noise=0.0)
    out = merge_known_response(imgs, times, np.arange(256) / 255.0)
    ok = ~out.unresolved
    rel = out.radiance[ok] / np.broadcast_to(E, out.radiance.shape)[ok] - 1
    # quantisation alone (half a code in the best-weighted samples): measured 0.26 % RMS
    assert np.sqrt(np.mean(rel**2)) < 0.004


def test_sixteen_bit_codes_and_sampling():
    E, times, imgs = gamma_stack(4, h=60, w=80, bits=16, noise=0.0005)
    rec = recover_response(imgs, times, max_iter=8, sample_pixels=3000)
    assert rec.inverse_response.shape == (65536, 3)
    assert np.all(np.diff(rec.inverse_response, axis=0) >= 0)
    m = np.arange(65536)
    true = (m / 65535) ** 2.2 / (32768 / 65535) ** 2.2
    sel = slice(8192, 64000)
    err = np.median(np.abs(rec.inverse_response[sel] / true[sel, None] - 1))
    # 16-bit codes: ~0.5 samples per code, so each code's value is noisy; the interpolated,
    # monotonic curve is right to a few % in the median (measured 1.1 %)
    assert err < 0.03


def test_bad_input():
    img = np.zeros((4, 5, 3), np.uint8)
    with pytest.raises(BadInput, match="increase strictly"):
        merge_known_response([img, img], [2.0, 1.0], np.arange(256.0))
    with pytest.raises(BadInput, match="one size"):
        merge_known_response([img, img[:3]], [1.0, 2.0], np.arange(256.0))
    with pytest.raises(BadInput, match="integer codes"):
        recover_response([img.astype(float)] * 2, [1.0, 2.0])
    with pytest.raises(BadInput, match="2 images but 3 exposure times"):
        recover_response([img, img], [1.0, 2.0, 3.0])
    with pytest.raises(BadInput, match="channel 0 has usable samples at 0"):
        recover_response([img, img], [1.0, 2.0])  # all black: nothing to recover from
    with pytest.raises(BadInput, match="codes span 300..300"):
        merge_known_response([np.full((2, 2, 3), 300, np.uint16)] * 2, [1, 2], np.arange(256.0))
