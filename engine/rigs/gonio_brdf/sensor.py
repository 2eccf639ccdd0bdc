"""The gonio rig's camera sensor: exposure series of a rendered signal, Bayer and demosaic.

``render_view`` gives a camera signal in specfilm units (∫ L·S_c dλ, L in the renderer's
units: intensity scale / mm²·sr); :func:`signal_scale` converts it to e⁻/s, and
:func:`expose_series` applies :class:`engine.camera.CameraModel` (shot noise, full well, read
noise, response, quantisation) at each exposure time.

Bayer (``bayer=True``): an RGGB mosaic (row 0: R G R G …, row 1: G B G B …) is exposed pixel
by pixel, then demosaiced by bilinear interpolation (:func:`demosaic_bilinear`: normalised
3×3 convolution of each channel's samples, which is the classic bilinear kernel inside the
image and stays exact on flat fields at the borders) and rounded to integer DN. Without Bayer
each pixel has all three channels (an ideal three-sensor camera).
"""

from __future__ import annotations

import math

import numpy as np

from . import spectra


def signal_scale(
    spd: np.ndarray,
    sensitivities: np.ndarray,
    distance_mm: float,
    full_well_e: float,
    fraction: float,
    exposure_s: float,
    intensity_scale: float = 1.0,
) -> float:
    """e⁻/s per specfilm unit: a white diffuser facing the light reaches ``fraction`` of full well.

    The white diffuser (ρ = 1) at ``distance_mm`` from a point light of intensity
    ``intensity_scale·spd(λ)`` (per sr) has radiance ``I(λ)/(π r²)``; its brightest channel
    reads ``max_c ∫ I S_c dλ / (π r²)`` specfilm units, which this scale maps to
    ``fraction·full_well_e`` electrons in ``exposure_s`` seconds.
    """
    white = intensity_scale * spectra.integrate(np.asarray(spd), np.asarray(sensitivities))
    white = np.max(white) / (math.pi * float(distance_mm) ** 2)
    return float(fraction) * float(full_well_e) / (float(exposure_s) * float(white))


def bayer_mask(height: int, width: int) -> np.ndarray:
    """(H, W, 3) bool: which channel each pixel of an RGGB mosaic samples."""
    r = np.zeros((height, width), bool)
    b = np.zeros_like(r)
    r[0::2, 0::2] = True
    b[1::2, 1::2] = True
    g = ~(r | b)
    return np.stack([r, g, b], axis=-1)


def _conv3(img: np.ndarray, k: np.ndarray) -> np.ndarray:
    p = np.pad(img, 1)
    h, w = img.shape
    out = np.zeros_like(img, dtype=float)
    for i in range(3):
        for j in range(3):
            if k[i, j]:
                out += k[i, j] * p[i : i + h, j : j + w]
    return out


_K_G = np.array([[0, 1, 0], [1, 4, 1], [0, 1, 0]], float) / 4.0
_K_RB = np.array([[1, 2, 1], [2, 4, 2], [1, 2, 1]], float) / 4.0


def demosaic_bilinear(mosaic: np.ndarray) -> np.ndarray:
    """(H, W) RGGB mosaic → (H, W, 3) by bilinear interpolation (module doc)."""
    m = np.asarray(mosaic, float)
    mask = bayer_mask(*m.shape)
    out = np.empty(m.shape + (3,))
    for c, k in enumerate((_K_RB, _K_G, _K_RB)):
        mc = mask[..., c].astype(float)
        out[..., c] = _conv3(m * mc, k) / _conv3(mc, k)
    return out


def expose_series(
    signal: np.ndarray, camera_model, times_s, rng: np.random.Generator, bayer: bool = False
) -> list[np.ndarray]:
    """DN images (H, W, 3), float of integer values, one per exposure time.

    ``signal`` (H, W, 3) in e⁻/s (a render × :func:`signal_scale`); ``camera_model`` an
    :class:`engine.camera.CameraModel`; ``rng`` draws every exposure's noise in turn.
    """
    s = np.maximum(np.asarray(signal, float), 0.0)
    if s.ndim != 3 or s.shape[2] != 3:
        raise ValueError("signal must be (H, W, 3)")
    out = []
    if bayer:
        mosaic = (s * bayer_mask(*s.shape[:2])).sum(axis=-1)
        for t in times_s:
            dn = camera_model.expose(mosaic, float(t), rng)
            out.append(np.clip(np.round(demosaic_bilinear(dn)), 0, camera_model.dn_max))
    else:
        for t in times_s:
            out.append(camera_model.expose(s, float(t), rng))
    return out
