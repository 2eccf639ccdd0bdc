"""engine/rigs/gonio_brdf/sensor.py: exposure series, Bayer mosaic and bilinear demosaic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.camera import CameraModel
from engine.rigs.gonio_brdf import sensor, spectra


def test_demosaic_flat_field_is_exact_everywhere():
    mosaic = (np.array([10.0, 20.0, 30.0]) * sensor.bayer_mask(7, 9)).sum(-1)
    out = sensor.demosaic_bilinear(mosaic)
    assert np.allclose(out, [10, 20, 30])


def test_demosaic_vertical_edge():
    img = np.zeros((8, 12, 3))
    img[:, 6:] = [100.0, 200.0, 50.0]
    out = sensor.demosaic_bilinear((img * sensor.bayer_mask(8, 12)).sum(-1))
    # away from the edge exact; in the two columns beside it, between the two sides
    assert np.allclose(out[:, :4], 0) and np.allclose(out[:, 8:], [100, 200, 50])
    band = out[:, 4:8]
    assert np.all(band >= -1e-12) and np.all(band <= np.array([100, 200, 50]) + 1e-9)
    assert np.all(np.diff(out[..., 1].mean(0)) >= -1e-9)  # monotone across the edge


def test_expose_series_mean_and_noise():
    cam = CameraModel(full_well_e=20000, read_noise_e=5, bit_depth=12)
    sig = np.full((64, 64, 3), [1000.0, 4000.0, 2000.0])
    rng = np.random.default_rng(3)
    for bayer in (False, True):
        dns = sensor.expose_series(sig, cam, [0.5, 2.0], rng, bayer)
        assert len(dns) == 2 and dns[0].shape == (64, 64, 3)
        assert np.all(dns[1] == np.round(dns[1]))
        mean = dns[1].mean((0, 1)) * cam.e_per_dn
        assert np.allclose(mean, sig[0, 0] * 2.0, rtol=0.01)
    # without Bayer, shot noise: var(e) ≈ mean
    d = sensor.expose_series(sig, cam, [2.0], rng, False)[0] * cam.e_per_dn
    assert np.var(d[..., 1]) == pytest.approx(8000 + 25 + cam.e_per_dn**2 / 12, rel=0.1)


def test_signal_scale_reaches_the_fraction():
    spd = spectra.light_spd("hmi")
    s = spectra.camera_sensitivities("Nikon 5100 (NPL)")
    k = sensor.signal_scale(spd, s, 500.0, 30000, 0.8, 0.01, intensity_scale=2.0)
    white = 2.0 * spectra.integrate(spd, s) / (math.pi * 500.0**2)
    assert k * white.max() * 0.01 == pytest.approx(0.8 * 30000)
