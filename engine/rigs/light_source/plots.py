"""Plots of the light-source rig: the light-field mosaic (fig. 6.18), projections beside the
ground truth (figs. 6.16/6.17) and the error over distance (the five-times rule)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...plotting import pyplot, save_png


def _grey(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, float)
    return a.mean(axis=-1) if a.ndim == 3 else a


def _show(ax, img: np.ndarray, extent, vmax=None, cmap="inferno", vmin=0.0):
    # (s, t) arrays: s along x (columns), t up (rows): transpose, origin lower
    return ax.imshow(
        _grey(img).T,
        origin="lower",
        extent=extent,
        cmap=cmap,
        vmin=vmin,
        vmax=vmax,
        interpolation="nearest",
    )


def plot_mosaic(lf, path: str | Path, title: str = "") -> Path:
    """The shift-invariant images E'_mn of every filter position, each normalised for display
    (thesis fig. 6.18); grey = 0, since the dual makes some values negative."""
    plt = pyplot()
    imgs = np.asarray(lf.shift_invariant_images()).reshape(*lf.images.shape[:4], -1).mean(-1)
    nu, nv = imgs.shape[:2]
    fig, axes = plt.subplots(nv, nu, figsize=(1.2 * nu + 0.5, 1.2 * nv + 0.6), squeeze=False)
    for m in range(nu):
        for n in range(nv):
            ax = axes[nv - 1 - n, m]
            im = imgs[m, n]
            lim = float(np.max(np.abs(im))) or 1.0
            ax.imshow(im.T, origin="lower", cmap="gray", vmin=-lim, vmax=lim)
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(f"{title}: E'_mn per filter position (u →, v ↑), each normalised")
    fig.tight_layout()
    return save_png(fig, path, dpi=90)


def plot_comparison(
    truth,
    near,
    far,
    path: str | Path,
    title: str,
    extent_mm: float,
    truth_label: str = "ground truth (Mitsuba)",
) -> Path:
    """Ground truth, near-field reconstruction, far field (IES) and their differences."""
    plt = pyplot()
    h = extent_mm / 2
    ext = (-h, h, -h, h)
    vmax = float(np.percentile(_grey(truth), 99.5)) or 1.0
    fig, axes = plt.subplots(2, 3, figsize=(11, 7))
    for ax, img, name in zip(
        axes[0],
        (truth, near, far),
        (truth_label, "near field (light field)", "far field (IES)"),
        strict=True,
    ):
        im = _show(ax, img, ext, vmax)
        ax.set_title(name)
        ax.set_xlabel("x (mm)")
    fig.colorbar(im, ax=axes[0].tolist(), label="irradiance (W/m²)", shrink=0.8)
    lim = 0.25 * vmax
    for ax, img, name in zip(
        axes[1][1:], (near, far), ("near − truth", "far − truth"), strict=True
    ):
        im2 = _show(ax, np.asarray(img) - np.asarray(truth), ext, lim, cmap="RdBu_r", vmin=-lim)
        ax.set_title(name)
    axes[1][0].axis("off")
    axes[1][0].text(0.0, 0.5, "difference images\n(±25 % of the 99.5th percentile)", fontsize=10)
    fig.colorbar(im2, ax=axes[1].tolist(), label="difference (W/m²)", shrink=0.8)
    fig.suptitle(title)
    return save_png(fig, path, dpi=90)


def plot_error_over_distance(
    rows: list[dict], path: str | Path, title: str, diameter_mm: float | None
) -> Path:
    """Relative RMS error over distance inside the window: the near field (exact model), the
    spot sum Blender renders, the far field from the luminaire front and from its photometric
    centre; the near field over the whole lit plane; the five-times rule."""
    plt = pyplot()
    d = np.array([r["distance_mm"] for r in rows]) / 1000
    fig, ax = plt.subplots(figsize=(7, 4.5))
    series = (
        ("near_field_rel_rms", "o-", "near field (light field), window"),
        ("near_field_rel_rms_noise_corrected", "o:", "near field, truth noise removed"),
        ("spot_sum_rel_rms_window", "^-", "spot sum (Blender, eq. 6.13)"),
        ("far_field_rel_rms", "s-", "far field (IES) from the front"),
        ("far_field_rel_rms_best", "s--", "far field from the photometric centre"),
        ("near_field_rel_rms_plane", "x-", "near field, whole lit plane"),
    )
    for key, style, label in series:
        if all(r.get(key) is not None for r in rows):
            ax.plot(d, [max(100 * r[key], 1e-3) for r in rows], style, label=label)
    if diameter_mm:
        ax.axvline(
            5 * diameter_mm / 1000,
            color="k",
            ls="--",
            lw=0.8,
            label=f"5 × luminaire diameter ({5 * diameter_mm / 1000:.2f} m)",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import FormatStrFormatter

    for axis in (ax.xaxis, ax.yaxis):  # plain numbers (0.5, 3, 20), not 5×10⁻¹
        axis.set_major_formatter(FormatStrFormatter("%g"))
        axis.set_minor_formatter(FormatStrFormatter("%g"))
    ax.set_xlabel("distance of the plane from the luminaire (m)")
    ax.set_ylabel("relative RMS error vs ground truth (%)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_png(fig, path, dpi=100)
