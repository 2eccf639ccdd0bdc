"""The simulated scanner camera's optics: the lens PSF and the laser speckle (physical mode).

Both act on the stripe image at the sensor, in pixels of ``pixel_pitch_um``:

* :func:`apply_lens` — the lens' point spread function: a Gaussian of ``lens_sigma_um``, or
  the diffraction-limited Airy pattern ``[2 J1(v)/v]²``, ``v = π r / (λ N)``, of a circular
  aperture at f-number ``N`` and the laser's wavelength ``λ`` (Born & Wolf §8.5.2,
  :func:`airy_psf`), applied as its MTF (:func:`lens_mtf`) to the image's spectrum.
* :func:`speckle_pattern` — static, fully developed speckle of the laser on the diffuse target
  as the lens images it: circular complex Gaussian noise low-passed by the pupil (a disc of
  radius ``1/(2 λ N)`` cycles/µm in the amplitude spectrum), intensity ``|·|²`` normalised to
  mean 1 — exponential statistics, contrast 1, grain (full width at half maximum of the
  intensity autocorrelation) ``≈ 1.03 λ N`` (Goodman, *Speckle Phenomena in Optics*, §4.4,
  §5.6). ``contrast < 1`` mixes it with an unspeckled part; integrating over each pixel
  lowers the contrast further when the grain is smaller than a pixel.

See docs/slanted-edge.md ("The simulated scanner") and docs/equations.md. numpy only.
"""

from __future__ import annotations

import math

import numpy as np

LENS_PSFS = ("none", "gaussian", "airy")
_AIRY_RADIUS_ZEROS = 8.0  # the Airy kernel reaches this many first-zero radii (1.22 λN)
_GAUSS_RADIUS_SIGMAS = 4.0


def bessel_j1(x: np.ndarray) -> np.ndarray:
    """J1(x) from Bessel's integral ``(1/π) ∫₀^π cos(τ − x sin τ) dτ`` (trapezoid rule on the
    periodic integrand: spectrally accurate, ~1e-15 for |x| < 60 with 160 nodes)."""
    x = np.asarray(x, dtype=np.float64)
    tau = (np.arange(160) + 0.5) * (math.pi / 160)
    flat = x.ravel()
    out = np.empty_like(flat)
    for i in range(0, flat.size, 32768):  # bounded memory: 160 nodes per value
        out[i : i + 32768] = np.cos(tau - flat[i : i + 32768, None] * np.sin(tau)).mean(axis=-1)
    return out.reshape(x.shape)


def airy_psf(r_um: np.ndarray, wavelength_nm: float, f_number: float) -> np.ndarray:
    """The diffraction-limited PSF of a circular aperture, ``[2 J1(v)/v]²`` with
    ``v = π r/(λN)``, normalised to 1 at the centre (not to unit area)."""
    lam_n = wavelength_nm * 1e-3 * f_number
    v = math.pi * np.asarray(r_um, dtype=np.float64) / lam_n
    out = np.ones_like(v)
    nz = v > 1e-9
    out[nz] = (2.0 * bessel_j1(v[nz]) / v[nz]) ** 2
    return out


def lens_mtf(
    f_cyc_per_mm: np.ndarray,
    psf: str,
    *,
    sigma_um: float = 0.0,
    wavelength_nm: float = 690.0,
    f_number: float = 8.0,
) -> np.ndarray:
    """The closed-form MTF of the lens PSF at image-plane frequencies (cycles/mm at the sensor).

    Gaussian: ``exp(−2π²σ²f²)``. Airy: ``(2/π)(acos ν − ν √(1 − ν²))`` for ``ν = f λ N ≤ 1``,
    0 beyond the cut-off ``1/(λN)``.
    """
    f = np.abs(np.asarray(f_cyc_per_mm, dtype=np.float64)) * 1e-3  # cycles/µm
    if psf == "none":
        return np.ones_like(f)
    if psf == "gaussian":
        return np.exp(-2.0 * math.pi**2 * sigma_um**2 * f**2)
    nu = np.clip(f * wavelength_nm * 1e-3 * f_number, 0.0, 1.0)
    return (2.0 / math.pi) * (np.arccos(nu) - nu * np.sqrt(1.0 - nu * nu))


def lens_reach_px(
    psf: str, pixel_pitch_um: float, *, sigma_um: float, wavelength_nm: float, f_number: float
) -> int:
    """How far (pixels) the PSF spreads light: 4σ (Gaussian), 8 first-zero radii (Airy)."""
    if psf == "gaussian":
        return math.ceil(_GAUSS_RADIUS_SIGMAS * sigma_um / pixel_pitch_um)
    if psf == "airy":
        return math.ceil(
            _AIRY_RADIUS_ZEROS * 1.22 * wavelength_nm * 1e-3 * f_number / pixel_pitch_um
        )
    return 0


def apply_lens(
    img: np.ndarray,
    psf: str,
    pixel_pitch_um: float,
    *,
    sigma_um: float = 0.0,
    wavelength_nm: float = 690.0,
    f_number: float = 8.0,
) -> np.ndarray:
    """The stripe image seen through the lens: its spectrum times the lens MTF (both PSFs are
    symmetric, so the OTF is the MTF), zero-padded by the PSF's reach so nothing wraps around.

    The renderer's pixels already integrate over the pixel (box filter); multiplying their
    spectrum by the continuous OTF at the pixel lattice's frequencies gives box × PSF for what
    the lattice carries, where a kernel sampled on the lattice would alias the PSF's spectrum
    (a sub-pixel Airy PSF, sampled, loses a third of its blur at Nyquist).
    """
    if psf == "none" or (psf == "gaussian" and sigma_um <= 0.0):
        return img
    if psf not in LENS_PSFS:
        raise ValueError(f"lens_psf = {psf!r}: expected one of {', '.join(LENS_PSFS)}")
    pad = lens_reach_px(
        psf, pixel_pitch_um, sigma_um=sigma_um, wavelength_nm=wavelength_nm, f_number=f_number
    )
    h, w = img.shape
    shape = (h + 2 * pad, w + 2 * pad)
    fy = np.fft.fftfreq(shape[0])[:, None]
    fx = np.fft.rfftfreq(shape[1])[None, :]
    f_mm = np.hypot(fx, fy) / (pixel_pitch_um * 1e-3)  # cycles/pixel -> cycles/mm at the sensor
    otf = lens_mtf(f_mm, psf, sigma_um=sigma_um, wavelength_nm=wavelength_nm, f_number=f_number)
    padded = np.zeros(shape)
    padded[pad : pad + h, pad : pad + w] = img
    out = np.fft.irfft2(np.fft.rfft2(padded) * otf, shape)
    return out[pad : pad + h, pad : pad + w]


def speckle_subsamples(pixel_pitch_um: float, wavelength_nm: float, f_number: float) -> int:
    """Sub-pixels per axis so that the speckle grain ``λN`` spans at least 3 of them (1-8)."""
    grain = wavelength_nm * 1e-3 * f_number
    return int(min(8, max(1, math.ceil(3.0 * pixel_pitch_um / grain))))


def speckle_pattern(
    shape_px: tuple[int, int],
    pixel_pitch_um: float,
    wavelength_nm: float,
    f_number: float,
    contrast: float,
    rng: np.random.Generator,
    *,
    subsamples: int | None = None,
    integrate: bool = True,
) -> np.ndarray:
    """A static multiplicative speckle pattern over the sensor (mean 1).

    Fully developed speckle on a grid of ``subsamples`` sub-pixels per axis: complex white
    Gaussian noise, its spectrum cut to the pupil's disc of radius ``1/(2λN)`` cycles/µm,
    intensity ``|·|²``, normalised to mean 1 (exponential statistics, contrast 1); mixed as
    ``1 + contrast·(S − 1)``; averaged over each pixel when ``integrate`` (else the sub-pixel
    pattern is returned, for tests). The grid is periodic (no seams matter: one pattern per
    scan).
    """
    s = subsamples or speckle_subsamples(pixel_pitch_um, wavelength_nm, f_number)
    h, w = shape_px[0] * s, shape_px[1] * s
    step_um = pixel_pitch_um / s
    fy = np.fft.fftfreq(h, step_um)[:, None]
    fx = np.fft.fftfreq(w, step_um)[None, :]
    pupil = (fx * fx + fy * fy) <= (0.5 / (wavelength_nm * 1e-3 * f_number)) ** 2
    noise = rng.standard_normal((h, w)) + 1j * rng.standard_normal((h, w))
    field = np.fft.ifft2(np.fft.fft2(noise) * pupil)
    intensity = field.real**2 + field.imag**2
    speckle = 1.0 + contrast * (intensity / intensity.mean() - 1.0)
    if not integrate or s == 1:
        return speckle
    return speckle.reshape(shape_px[0], s, shape_px[1], s).mean(axis=(1, 3))
