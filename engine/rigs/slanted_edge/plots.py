"""PNG plots of the slanted-edge MTF analysis, after the figures of thesis ch. 4.

* :func:`plot_profiles` — the superresolution and the perfect edge profile (fig. 4.3);
* :func:`plot_spectra` — odd and even Fourier coefficients and the MTF (fig. 4.5);
* :func:`plot_mtf` — the MTF with the Nyquist line and the regions of fig. 4.4;
* :func:`plot_series` — mean ± standard deviation of several MTFs (fig. 4.6), relative to each
  Nyquist frequency or in cycles/mm (fig. 4.11, §4.5.3).

matplotlib is imported inside the functions (Agg backend), so importing this module is cheap and
works without a display. Files are written atomically.
"""

from __future__ import annotations

import os

import numpy as np

from ...plotting import pyplot, save_png
from .mtf import MtfResult
from .synthetic import analytic_mtf

# The "sweet spot" of Burns & Williams (thesis fig. 4.4), drawn as the band between two
# Gaussian-shaped MTFs that fall to SWEET_LOW and SWEET_HIGH at the Nyquist frequency: the ideal
# MTF reaches about 0.1 there (the Rayleigh limit). The band's exact edges are an illustration,
# not a standard.
SWEET_LOW = 0.03
SWEET_HIGH = 0.3


def plot_profiles(result: MtfResult, path: str | os.PathLike) -> None:
    """The two edge profiles, as in thesis fig. 4.3.

    Top: the superresolution profile (the scan's points projected into the plane perpendicular
    to the edge, §4.2.2) with the perfect profile of the fitted planes and the binned scan.
    Bottom: both binned profiles after moving the ends to the axis, the Welch window and the
    180° rotation (§4.2.3), with an inset magnifying the positive peak.
    """
    plt = pyplot()
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8, 7.5))
    a = result.profile_abscissa_mm
    h = result.profile_ordinate_mm
    if a.size > 40000:
        pick = np.random.default_rng(0).choice(a.size, 40000, replace=False)
        a_s, h_s = a[pick], h[pick]
    else:
        a_s, h_s = a, h
    ax0.plot(a_s, h_s, ",", color="0.55", label=f"scan points ({a.size:,})")
    order = np.argsort(a)
    ax0.plot(a[order], result.perfect_ordinate_mm[order], "-", color="C3", lw=1.0, label="perfect")
    ax0.plot(result.bin_centers_mm, result.binned_scan_mm, "-", color="C0", lw=0.8, label="binned")
    ax0.set_xlabel("distance from the edge, perpendicular to the bisector (mm)")
    ax0.set_ylabel("along the bisector (mm)")
    ax0.set_title(
        f"superresolution profile: {result.edge_direction} edge, "
        f"angle {result.edge_angle_deg:.1f}°, slant {result.slant_deg:.2f}°"
    )
    ax0.legend(loc="lower center", fontsize=8)

    n = result.bins
    w = result.bin_width_mm
    ext_s = np.concatenate([result.windowed_scan, -result.windowed_scan[::-1]])
    ext_p = np.concatenate([result.windowed_perfect, -result.windowed_perfect[::-1]])
    x = (np.arange(2 * n) + 0.5) * w
    ax1.plot(x, ext_p, "-", color="C3", lw=1.0, label="perfect")
    ax1.plot(x, ext_s, "-", color="C0", lw=0.8, label="scan")
    ax1.axhline(0.0, color="0.7", lw=0.5)
    ax1.set_xlabel("position in the periodic profile (mm)")
    ax1.set_ylabel("mm")
    ax1.set_title(f"binned ({n} bins of {w:.4f} mm), windowed, continued by a 180° rotation")
    ax1.legend(loc="lower left", fontsize=8)
    ins = ax1.inset_axes([0.62, 0.55, 0.35, 0.4])
    half = max(6.0 * result.lsf_sigma_mm, 8.0 * w)
    centre = 0.5 * n * w
    sel = np.abs(x - centre) < half
    ins.plot(x[sel], ext_p[sel], "-", color="C3", lw=1.0)
    ins.plot(x[sel], ext_s[sel], ".-", color="C0", lw=0.8, ms=2)
    ins.set_title("positive peak", fontsize=7)
    ins.tick_params(labelsize=6)
    fig.tight_layout()
    save_png(fig, path, dpi=110)


def plot_spectra(result: MtfResult, path: str | os.PathLike) -> None:
    """Odd and even Fourier coefficients of both profiles (log scale) and the MTF (fig. 4.5)."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    f = result.frequency_cyc_per_sample * 2.0  # multiples of the Nyquist frequency
    fe = result.even_frequency_cyc_per_sample * 2.0
    tiny = np.finfo(float).tiny
    ax = axes[0]
    ax.semilogy(f, np.maximum(result.odd_perfect, tiny), "-", color="C3", lw=0.8, label="perfect")
    ax.semilogy(f, np.maximum(result.odd_scan, tiny), "-", color="C0", lw=0.8, label="scan")
    ax.set_ylabel("|odd coefficients| (mm²)")
    ax.legend(fontsize=8)
    ax.set_title("Fourier coefficients of the periodic profiles")
    ax = axes[1]
    ax.semilogy(fe, np.maximum(result.even_perfect, tiny), "-", color="C3", lw=0.8, label="perfect")
    ax.semilogy(fe, np.maximum(result.even_scan, tiny), "-", color="C0", lw=0.8, label="scan")
    ax.set_ylabel("|even coefficients| (mm²)")
    ax.legend(fontsize=8)
    ax = axes[2]
    ax.plot(f, result.mtf, "-", color="k", lw=0.9, label=f"MTF ({result.estimator})")
    nf_x = result.noise_floor_frequency_cyc_per_sample * 2.0
    ax.plot(nf_x, result.noise_floor_curve, ":", color="0.5", lw=0.8, label="noise floor")
    ax.axvline(1.0, color="C2", ls="--", lw=0.8, label="Nyquist")
    ax.set_ylim(-0.05, 1.3)
    ax.set_xlabel("frequency (multiples of the estimated Nyquist frequency)")
    ax.set_ylabel("MTF")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, path, dpi=110)


def _sweet_curve(f_sample: np.ndarray, at_nyquist: float) -> np.ndarray:
    return at_nyquist ** ((f_sample / 0.5) ** 2)


def plot_mtf(
    result: MtfResult, path: str | os.PathLike, analytic_sigma_mm: float | None = None
) -> None:
    """The MTF against cycles per sample with the regions of thesis fig. 4.4.

    The Nyquist frequency (0.5 cycles/sample) is marked; below it the sweet spot (an MTF
    reaching about 0.1 at Nyquist, after Burns & Williams) separates "sharpening / ringing"
    above from "blurry" below; beyond it signal means "aliasing". With ``analytic_sigma_mm`` the
    known-answer MTF ``exp(−2π²σ²f²)`` is drawn too.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    f = result.frequency_cyc_per_sample
    fs = np.linspace(0.0, 0.5, 200)
    lo, hi = _sweet_curve(fs, SWEET_LOW), _sweet_curve(fs, SWEET_HIGH)
    ax.fill_between(fs, lo, hi, color="C2", alpha=0.15, lw=0, label="sweet spot")
    ax.fill_between(fs, hi, 1.3, color="C1", alpha=0.08, lw=0)
    ax.fill_between(fs, -0.05, lo, color="C0", alpha=0.06, lw=0)
    ax.axvspan(0.5, max(1.0, float(f[-1])), color="C3", alpha=0.06, lw=0)
    ax.text(0.05, 1.2, "sharpening / ringing", fontsize=8, color="C1")
    ax.text(0.05, 0.05, "blurry", fontsize=8, color="C0")
    ax.text(0.7, 1.2, "aliasing", fontsize=8, color="C3")
    ax.axvline(0.5, color="C2", ls="--", lw=0.9, label="Nyquist")
    ax.plot(f, result.mtf, "-", color="k", lw=1.0, label=f"MTF ({result.estimator})")
    ax.plot(
        result.noise_floor_frequency_cyc_per_sample,
        result.noise_floor_curve,
        ":",
        color="0.5",
        lw=0.8,
        label="noise floor",
    )
    if analytic_sigma_mm is not None:
        ax.plot(
            f,
            analytic_mtf(result.frequency_cyc_per_mm, analytic_sigma_mm),
            "--",
            color="C3",
            lw=0.9,
            label=f"analytic, σ = {analytic_sigma_mm:g} mm",
        )
    ax.set_xlim(0.0, max(1.0, float(f[-1])))
    ax.set_ylim(-0.05, 1.3)
    ax.set_xlabel(
        f"cycles per sample (Δ = {result.sample_spacing_mm:.4f} mm, Nyquist "
        f"{result.nyquist_cyc_per_mm:.2f} cycles/mm)"
    )
    ax.set_ylabel("MTF")
    m50 = result.mtf50_cyc_per_mm
    ax.set_title(
        "MTF50 "
        + (f"{m50:.3f} cycles/mm" if m50 is not None else "not reached")
        + f", MTF at Nyquist {result.mtf_at_nyquist:.3f}"
    )
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    save_png(fig, path, dpi=110)


def plot_series(
    curves: list[dict], path: str | os.PathLike, *, title: str, absolute: bool = False
) -> None:
    """Mean ± standard deviation of several MTF curves (thesis figs. 4.6-4.11).

    Parameters
    ----------
    curves : list of dict
        Each with ``label``, ``frequency_cyc_per_sample``, ``frequency_cyc_per_mm``, ``mtf`` and
        optionally ``mtf_std`` (drawn as a band) and ``nyquist_cyc_per_mm``.
    path : str or os.PathLike
        PNG file.
    title : str
        Plot title.
    absolute : bool
        False: frequencies relative to each curve's Nyquist frequency (a *relative* comparison,
        §4.5.3); True: cycles per mm (*absolute*), with each curve's Nyquist frequency marked.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    for k, cv in enumerate(curves):
        colour = f"C{k % 10}"
        fsam = np.asarray(cv["frequency_cyc_per_sample"], dtype=float)
        fmm = np.asarray(cv["frequency_cyc_per_mm"], dtype=float)
        m = np.asarray(cv["mtf"], dtype=float)
        x = fmm if absolute else fsam / 0.5
        ax.plot(x, m, "-", color=colour, lw=1.0, label=str(cv.get("label", f"curve {k + 1}")))
        std = cv.get("mtf_std")
        if std is not None:
            s = np.asarray(std, dtype=float)
            if s.shape == m.shape and np.any(s > 0):
                ax.fill_between(x, m - s, m + s, color=colour, alpha=0.2, lw=0)
        if absolute:
            nyq = cv.get("nyquist_cyc_per_mm")
            if nyq is None and fsam.size and fsam[-1] > 0:
                nyq = 0.5 * fmm[-1] / fsam[-1]
            if nyq is not None:
                ax.axvline(float(nyq), color=colour, ls="--", lw=0.8)
    if not absolute:
        ax.axvline(1.0, color="0.3", ls="--", lw=0.8, label="Nyquist")
        ax.set_xlabel("frequency relative to the Nyquist frequency")
    else:
        ax.set_xlabel("cycles per mm (dashed: Nyquist frequency of each)")
    ax.set_ylabel("MTF")
    ax.set_ylim(-0.05, 1.3)
    ax.set_xlim(left=0.0)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, path, dpi=110)
