"""The thesis' HDR merge in CIEXYZ (§5.3, eq. 5.1-5.2): hand-computed cases and exact recovery."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.gonio_brdf.hdr import (
    XYZ_to_xyY,
    merge_device_images,
    merge_xyz,
    thesis_weight,
    xyY_to_XYZ,
)

K = 5.0 / math.sqrt(8.0 * math.pi)  # 0.997355701...


def xyz_from_xyY(x, y, Y):
    return [x * Y / y, Y, (1 - x - y) * Y / y]


def test_weight_function_pieces():
    # Values of §5.3's w(Y) worked by hand: gauss(Y) = K·exp(−(Y−55)²/800).
    Y = np.array([0.0, 15.0, 30.0, 55.0, 80.0, 90.0, 100.0, 101.0, -1.0])
    expected = [
        0.0,  # Y²/900 = 0
        K * math.exp(-1600 / 800) * 225 / 900,  # 15: ramp 0.25
        K * math.exp(-625 / 800) * 1.0,  # 30: ramp 900/900 = 1 (continuous)
        K,  # the peak
        K * math.exp(-625 / 800),  # 80: still 1
        K * math.exp(-1225 / 800) * 100 / 400,  # 90: (100−90)²/400 = 0.25
        0.0,  # 100: (100−100)² = 0
        0.0,  # above the standard range: undefined in the thesis → 0
        0.0,  # below 0: undefined → 0
    ]
    np.testing.assert_allclose(thesis_weight(Y), expected, rtol=1e-14, atol=0)
    assert np.all(thesis_weight(Y, valid=np.zeros(Y.shape, bool)) == 0)


def test_eq_5_2_hand_computed_two_pixels():
    # Two exposures T = (0.5 s, 2 s), a 1×2 image.
    # Pixel 0: image 0 xyY = (0.30, 0.40, 55) → w0 = K; image 1 xyY = (0.34, 0.36, 90)
    #   → w1 = K·exp(−1225/800)·0.25. x = (0.30·w0 + 0.34·w1)/(w0+w1), likewise y;
    #   Y = (55/0.5·w0 + 90/2·w1)/(w0+w1) = (110·w0 + 45·w1)/(w0+w1).
    # Pixel 1: image 0 Y = 15 (w = K·e^−2·0.25), image 1 invalid (saturated) → Y = 15/0.5 = 30.
    w0, w1 = K, K * math.exp(-1225 / 800) * 0.25
    img0 = np.array([[xyz_from_xyY(0.30, 0.40, 55.0), xyz_from_xyY(0.25, 0.30, 15.0)]])
    img1 = np.array([[xyz_from_xyY(0.34, 0.36, 90.0), xyz_from_xyY(0.60, 0.30, 99.0)]])
    valid = [np.array([[True, True]]), np.array([[True, False]])]
    out = merge_xyz([img0, img1], [0.5, 2.0], valid)
    x = (0.30 * w0 + 0.34 * w1) / (w0 + w1)
    y = (0.40 * w0 + 0.36 * w1) / (w0 + w1)
    Y = (110 * w0 + 45 * w1) / (w0 + w1)
    np.testing.assert_allclose(out.xyz[0, 0], xyz_from_xyY(x, y, Y), rtol=1e-13)
    np.testing.assert_allclose(out.xyz[0, 1], xyz_from_xyY(0.25, 0.30, 30.0), rtol=1e-13)
    np.testing.assert_allclose(out.weight_sum[0], [w0 + w1, K * math.exp(-2) * 0.25], rtol=1e-14)
    assert not out.unresolved.any()
    # the averaging is in xyY (eq. 5.1), not in XYZ: the plain XYZ mean differs here
    xyz_mean = (img0[0, 0] / 0.5 * w0 + img1[0, 0] / 2.0 * w1) / (w0 + w1)
    assert np.abs(out.xyz[0, 0] - xyz_mean).max() > 1e-3


def test_invalid_pixel_rule_on_device_values():
    # Device images are the XYZ themselves (to_xyz scales 0..1 → 0..100).
    # p0: channel X saturated in the long exposure only → that sample is dropped.
    # p1: all channels at/below the dark threshold in the short exposure → dropped there.
    # p2: one channel dark but not all → still valid (the thesis' "all channels").
    # p3: saturated in both → valid in no exposure; p4: dark in both → valid in none.
    T = [1.0, 4.0]
    short = np.array(
        [[[0.20, 0.20, 0.20], [0.001, 0.001, 0.0], [0.0, 0.3, 0.1], [1.0, 0.5, 0.5], [0, 0, 0]]]
    )
    long_ = np.array(
        [[[1.00, 0.80, 0.80], [0.40, 0.40, 0.40], [0.0, 0.9, 0.4], [1.0, 1.0, 1.0], [0.001, 0, 0]]]
    )
    out = merge_device_images(
        [short, long_], T, to_xyz=lambda d: 100.0 * d, saturation=1.0, dark=0.002
    )
    # p0 from the short image alone: Y = 20/1; p1 from the long image alone: Y = 40/4
    np.testing.assert_allclose(out.xyz[0, 0], [20.0, 20.0, 20.0], rtol=1e-13)
    np.testing.assert_allclose(out.xyz[0, 1], [10.0, 10.0, 10.0], rtol=1e-13)
    assert np.isfinite(out.xyz[0, 2]).all() and out.weight_sum[0, 2] > 0
    # valid nowhere: NaN, flagged, with the reason (the thesis plans the series so that this
    # does not happen; the merge does not invent a value)
    assert list(out.unresolved[0]) == [False, False, False, True, True]
    assert np.isnan(out.xyz[0, 3:]).all()
    assert list(out.too_bright[0]) == [False, False, False, True, False]
    assert list(out.too_dark[0]) == [False, False, False, False, True]


def test_exact_recovery_linear_camera_with_saturation():
    # Synthetic radiance with chromaticity and luminance varying over 4 decades; a linear
    # camera whose device values are XYZ·T/100, clipped at 1 (saturation). Every valid sample
    # has Y_j/T_j = Y exactly and the same (x, y), so eq. 5.2 returns the truth up to
    # rounding (weighted means of equal numbers: a few ulps).
    rng = np.random.default_rng(3)
    h, w = 40, 50
    Y = 10.0 ** rng.uniform(-1.0, 3.0, size=(h, w))
    x = rng.uniform(0.2, 0.45, size=(h, w))
    y = rng.uniform(0.25, 0.45, size=(h, w))
    truth = xyY_to_XYZ(np.stack([x, y, Y], axis=-1))
    T = [0.01, 0.04, 0.16, 0.64, 2.56, 10.24]
    device = [np.minimum(truth * t / 100.0, 1.0) for t in T]
    out = merge_device_images(device, T, to_xyz=lambda d: 100.0 * d, saturation=1.0, dark=1e-4)
    assert not out.unresolved.any()
    np.testing.assert_allclose(out.xyz, truth, rtol=1e-12)
    # ... and without the validity rule the clipped samples bias the result (the rule matters)
    biased = merge_xyz([100.0 * d for d in device], T)
    assert np.nanmax(np.abs(biased.xyz / truth - 1)) > 0.01


def test_xyY_round_trip():
    xyz = np.array([[0.2, 0.3, 0.4], [5.0, 1.0, 0.1], [0.0, 0.0, 0.0]])
    back = xyY_to_XYZ(XYZ_to_xyY(xyz))
    np.testing.assert_allclose(back[:2], xyz[:2], rtol=1e-14)
    assert np.isnan(back[2, [0, 2]]).all() or np.allclose(back[2], 0)


def test_bad_inputs_name_the_offender():
    a = np.zeros((4, 5, 3))
    b = np.zeros((4, 6, 3))
    with pytest.raises(BadInput, match=r"image 1 is 6×4 pixels but image 0 is 5×4"):
        merge_xyz([a, b], [1.0, 2.0])
    with pytest.raises(BadInput, match=r"time 2 = 1.5 s follows time 1 = 2.0 s"):
        merge_xyz([a, a, a], [1.0, 2.0, 1.5])
    with pytest.raises(BadInput, match=r"exposure time 0 is -1.0 s; it must be finite and > 0"):
        merge_xyz([a, a], [-1.0, 2.0])
    with pytest.raises(BadInput, match=r"exposure time 1 is 0.0 s"):
        merge_xyz([a, a], [1.0, 0.0])
    with pytest.raises(BadInput, match=r"2 images but 3 exposure times"):
        merge_xyz([a, a], [1.0, 2.0, 3.0])
    with pytest.raises(BadInput, match=r"image 0 has shape \(4, 5\)"):
        merge_xyz([np.zeros((4, 5))], [1.0])
