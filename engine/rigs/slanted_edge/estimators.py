"""The two MTF estimators of the slanted-edge rig behind one front door, :func:`estimate_mtf`.

``ESTIMATORS`` maps a method name to its function (as colour-science's ``method=``); the rig
schema's ``analysis.estimator`` choices are its keys. Both read the same
:class:`~.binning.EdgeProfile` and report on the same frequencies, the odd coefficients ``m/N``
cycles per sample of the thesis' 2N-point FFT. What each does and its measured bias:
docs/mtf-estimators.md; equations: docs/equations.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ...errors import BadInput
from .binning import Bins, EdgeProfile, bin_profile

LSF_FLAT_SIGMAS = 4.0  # the LSF window is flat to this many rms widths of the LSF ...
LSF_FLAT_MIN_SAMPLES = 2.0  # ... but at least this many samples, then tapers to twice that


def welch_window(n: int) -> np.ndarray:
    """The modified Welch window of Numerical Recipes (Press et al., 2nd ed., §13.4).

    ``w_j = 1 − ((j − (N−1)/2) / ((N+1)/2))²`` for ``j = 0..N−1`` (the form of the book's
    ``spctrm`` routine): its zeros lie one sample beyond each end, so no sample is wasted,
    whereas the textbook Welch window ``1 − ((j − N/2)/(N/2))²`` is zero at ``j = 0``.
    """
    j = np.arange(n, dtype=np.float64)
    return 1.0 - ((j - 0.5 * (n - 1)) / (0.5 * (n + 1))) ** 2


def _thesis_spectrum(binned: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ends to the axis, Welch window, 180° rotation about the end, FFT (§4.2.3).

    Returns the processed profile and the magnitudes of the odd and even coefficients (odd
    ``m = 1, 3, .., N−1``; even ``m = 2, 4, .., N``), scaled by the bin width.
    """
    n = binned.size
    j = np.arange(n, dtype=np.float64)
    line = binned[0] + (binned[-1] - binned[0]) * j / (n - 1)
    g = (binned - line) * welch_window(n)
    ext = np.concatenate([g, -g[::-1]])
    spec = np.abs(np.fft.rfft(ext)) * w
    return g, spec[1:n:2], spec[2 : n + 1 : 2]


@dataclass
class ThesisSpectra:
    """The binned scan and perfect profiles and their odd/even spectra (§4.2.3, fig. 4.5)."""

    bins: Bins
    windowed_scan: np.ndarray
    windowed_perfect: np.ndarray
    odd_scan: np.ndarray
    odd_perfect: np.ndarray
    even_scan: np.ndarray
    even_perfect: np.ndarray
    frequency_cyc_per_sample: np.ndarray  # odd m: m / N
    even_frequency_cyc_per_sample: np.ndarray


def thesis_spectra(profile: EdgeProfile) -> ThesisSpectra:
    """``2^n`` bins of ``Δ/2`` centred on the peak, each profile's ends to the axis, the Welch
    window, the 180° rotation and the FFT (§4.2.3). Frequencies ``f = m/(2Nw)`` = ``m/N`` cycles
    per sample (``Δ = 2w``)."""
    nb, w = profile.bins, profile.bin_width_mm
    tb = bin_profile(profile.abscissa_mm, profile.ordinate_mm, profile.slope, w, -nb // 2, nb)
    g_scan, odd_s, even_s = _thesis_spectrum(tb.mean_h, w)
    g_perf, odd_p, even_p = _thesis_spectrum(tb.mean_p, w)
    f_sample = np.arange(1, nb, 2) / nb
    f_even = np.arange(2, nb + 1, 2) / nb
    return ThesisSpectra(tb, g_scan, g_perf, odd_s, odd_p, even_s, even_p, f_sample, f_even)


@dataclass
class MtfEstimate:
    """One estimator's MTF at the spectra's odd frequencies and its noise curve."""

    mtf: np.ndarray
    noise_curve: np.ndarray
    noise_frequency_cyc_per_sample: np.ndarray
    lsf: np.ndarray  # the LSF as the estimator used it (windowed for lsf), on the fine bins
    window: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def noise_floor(self) -> float:
        """The noise level at Nyquist: median of the noise curve over 0.4-0.6 cycles/sample
        (it grows with frequency for both estimators, like f² over the processing's transfer)."""
        f, n = self.noise_frequency_cyc_per_sample, self.noise_curve
        near = n[(np.abs(f - 0.5) <= 0.1) & np.isfinite(n)]
        return float(np.median(near)) if near.size else float("nan")


def _tukey(absx: np.ndarray, flat: float, end: float) -> np.ndarray:
    out = np.zeros_like(absx)
    out[absx <= flat] = 1.0
    taper = (absx > flat) & (absx < end)
    out[taper] = 0.5 * (1.0 + np.cos(math.pi * (absx[taper] - flat) / (end - flat)))
    return out


def lsf_estimator(profile: EdgeProfile, spectra: ThesisSpectra) -> MtfEstimate:
    """MTF = |DFT of the windowed LSF| / (2c · sinc(fw) · sinc²(fw)) (docs/mtf-estimators.md).

    The perfect roof's LSF is an impulse of weight −2c whose transform is the constant 2c;
    ``sinc(fw)`` is the bin average's transfer and ``sinc²(fw)`` the second difference's (the
    finite-difference correction of ISO 12233's derivative). A Tukey window centred on the
    peak, flat to ``max(4σ_e, 2Δ)`` and tapering to twice that, keeps the noise far from the
    edge out; the noise curve is the same transform of the windowed LSF's antisymmetric part.
    """
    fine = profile.fine
    c, wl = profile.slope, fine.bin_width_mm
    f_mm = spectra.frequency_cyc_per_sample / profile.spacing_mm
    warnings = []
    flat = max(LSF_FLAT_SIGMAS * fine.sigma_mm, LSF_FLAT_MIN_SAMPLES * profile.spacing_mm)
    end = min(2.0 * flat, fine.reach_mm - 2.0 * wl)
    if end < 2.0 * flat:
        warnings.append(
            f"the profile (±{profile.half_width_mm:.3g} mm) is short for the LSF of rms width "
            f"{fine.sigma_mm:.3g} mm: its window is truncated and the low frequencies are biased"
        )
    flat = min(flat, 0.5 * end)
    centres = fine.bins.centres
    win = _tukey(np.abs(centres), flat, end)
    lsf_w = fine.lsf * win
    nz = win > 0
    kern = np.exp(-2j * math.pi * np.outer(f_mm, centres[nz]))
    norm = wl / (2.0 * c * np.sinc(f_mm * wl) ** 3)  # bin average × second difference
    mtf = np.abs(kern @ lsf_w[nz]) * norm
    anti = 0.5 * (lsf_w - lsf_w[::-1])
    noise = np.abs(kern @ anti[nz]) * norm
    if fine.bins.empty:
        warnings.append(
            f"{fine.bins.empty} of {centres.size} fine bins near the edge are empty (interpolated)"
        )
    return MtfEstimate(mtf, noise, spectra.frequency_cyc_per_sample, lsf_w, win, warnings)


def thesis_estimator(profile: EdgeProfile, spectra: ThesisSpectra) -> MtfEstimate:
    """MTF = |odd coefficients of the scan| / |odd coefficients of the perfect profile| (§4.2.3);
    the noise curve is the scan's even coefficients over the perfect profile's odd ones."""
    f_odd, f_even = spectra.frequency_cyc_per_sample, spectra.even_frequency_cyc_per_sample
    with np.errstate(divide="ignore", invalid="ignore"):
        mtf = spectra.odd_scan / spectra.odd_perfect
        noise = spectra.even_scan / np.interp(f_even, f_odd, spectra.odd_perfect)
    return MtfEstimate(mtf, noise, f_even, profile.fine.lsf)


Estimator = Callable[[EdgeProfile, ThesisSpectra], MtfEstimate]

ESTIMATORS: dict[str, Estimator] = {"lsf": lsf_estimator, "thesis": thesis_estimator}
"""The MTF estimators by name; ``lsf`` is the default (docs/mtf-estimators.md)."""


def estimate_mtf(
    profile: EdgeProfile, *, method: str = "lsf", spectra: ThesisSpectra | None = None
) -> MtfEstimate:
    """The MTF of a superresolution edge profile by the estimator ``method`` (a key of
    :data:`ESTIMATORS`). ``spectra``: the profile's :func:`thesis_spectra`, if already made."""
    try:
        estimator = ESTIMATORS[method]
    except KeyError:
        raise BadInput(
            f"estimator = {method!r}; use one of {', '.join(repr(k) for k in ESTIMATORS)}"
        ) from None
    return estimator(profile, spectra if spectra is not None else thesis_spectra(profile))
