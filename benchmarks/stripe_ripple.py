"""Pixel locking of the stripe-centre estimators (docs/slanted-edge.md, "Stripe-centre estimators").

Run from the repository root (145 s on 2 shared cores; ``--mitsuba`` adds noisy Mitsuba scans,
about a minute more)::

    .venv/bin/python benchmarks/stripe_ripple.py

1. Ripple, noise off: a Gaussian stripe of the VI-910 preset's width (σ_laser / pixel footprint,
   1.47 rows) at 101 sub-pixel positions over one pixel, integrated over each pixel's area
   (erf), optionally through the preset's f/5.6 Airy lens; the rms and largest error of each
   estimator's position in pixels and in mm of range (× the range per pixel of disparity at the
   working distance, 0.68 mm on the VI-910).
2. The mid-band MTF bump, noise off: the vertical edge of the VI-910 preset at 0.3 of its field
   (the scenes' test size) through the analytic chain (:func:`chain_model.model_scan`, no
   Mitsuba); the largest excess of the MTF over the linear model (pixel sinc × lens MTF × the
   laser line's aperture along the slant) between 0.3 and 0.8 × Nyquist, where it is, and the
   "noise floor" a noise-free scan shows (the locking's spurious spectrum).
3. ``--mitsuba``: the same scan rendered by Mitsuba with the preset's camera noise and speckle;
   rms of the plane fit and the number of points (robustness).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.special import erf

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine.rigfile import default_rig  # noqa: E402
from engine.rigs.slanted_edge.chain_model import linear_mtf_model, model_scan  # noqa: E402
from engine.rigs.slanted_edge.mtf import analyse_scan  # noqa: E402
from engine.rigs.slanted_edge.optics import apply_lens  # noqa: E402
from engine.rigs.slanted_edge.scanner import ScannerGeometry  # noqa: E402
from engine.rigs.slanted_edge.stages import crop_to_roi  # noqa: E402
from engine.rigs.slanted_edge.stripe import STRIPE_ESTIMATORS, stripe_rows  # noqa: E402


def stripe_profiles(
    centres: np.ndarray, sigma_px: float, rows: int = 40, lens: dict | None = None
) -> np.ndarray:
    """(rows, len(centres)) pixel-area-integrated Gaussian stripes, peak 1000 DN, centred at
    ``centres`` (pixel-edge coordinates), each through ``lens`` (apply_lens kwargs) if given."""
    edges = np.arange(rows + 1)[:, None] - centres[None, :]
    cdf = 0.5 * (1.0 + erf(edges / (math.sqrt(2.0) * sigma_px)))
    prof = np.diff(cdf, axis=0) * math.sqrt(2.0 * math.pi) * sigma_px * 1000.0
    if lens is None:
        return prof
    # The lens acts in 2-D: a stripe constant along x, one image per position.
    out = np.empty_like(prof)
    for i in range(prof.shape[1]):
        img = apply_lens(np.repeat(prof[:, i : i + 1], 32, axis=1), **lens)
        out[:, i] = img[:, 16]
    return out


def ripple(estimator: str, sigma_px: float, lens: dict | None = None, n: int = 101):
    """(rms, max |error|) in pixels of ``estimator`` over ``n`` sub-pixel positions."""
    centres = 20.0 + np.arange(n) / n
    dn = stripe_profiles(centres, sigma_px, lens=lens)
    got = stripe_rows(dn, estimator, 2.0, int(math.ceil(4.0 * sigma_px + 1.5)), 65535.0)
    err = got - centres
    return float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err)))


def vi910_rig(estimator: str, lens_psf: str = "airy", quiet: bool = True) -> dict:
    rig = default_rig("slanted_edge", "ripple", seed=1)
    rig["scanner"].update(roi_fraction=0.3, lens_psf=lens_psf, stripe_estimator=estimator)
    rig["target"]["face_width_mm"] = 40.0
    if quiet:
        rig["scanner"].update(speckle_contrast=0.0, read_noise_e=0.0, full_well_e=1e7, bit_depth=16)
    return crop_to_roi(rig)


def mid_band_bump(estimator: str, lens_psf: str):
    """(largest excess over the linear model in 0.3-0.8 Nyquist, its frequency, the MTF and the
    model there, noise floor) of the analytic chain's vertical edge, noise off."""
    rig = vi910_rig(estimator, lens_psf)
    r = analyse_scan(model_scan(rig))
    f = r.frequency_cyc_per_mm
    lin = linear_mtf_model(rig, f)
    sel = (f >= 0.3 * r.nyquist_cyc_per_mm) & (f <= 0.8 * r.nyquist_cyc_per_mm)
    i = np.flatnonzero(sel)[np.argmax((r.mtf - lin)[sel])]
    return float(r.mtf[i] - lin[i]), float(f[i]), float(r.mtf[i]), float(lin[i]), r.noise_floor


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mitsuba", action="store_true", help="also noisy Mitsuba scans")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rig = vi910_rig("center_of_mass")
    geom = ScannerGeometry.from_rig(rig)
    sigma_px = float(rig["scanner"]["laser_sigma_mm"]) / geom.pixel_pitch_mm
    mm_per_px = geom.distance**2 / (geom.f_px * geom.baseline)
    lens = {
        "psf": "airy",
        "pixel_pitch_um": rig["scanner"]["pixel_pitch_um"],
        "sigma_um": 0.0,
        "wavelength_nm": rig["scanner"]["laser_wavelength_nm"],
        "f_number": rig["scanner"]["f_number"],
    }
    print(f"### Ripple, noise off (σ = {sigma_px:.2f} rows, {mm_per_px:.3f} mm per row)\n")
    print(
        "| estimator | no lens: rms px | rms mm | max mm | Airy f/5.6: rms px | rms mm | max mm |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for est in STRIPE_ESTIMATORS:
        cells = []
        for ln in (None, lens):
            rms, mx = ripple(est, sigma_px, ln)
            cells += [f"{rms:.4f}", f"{rms * mm_per_px:.4f}", f"{mx * mm_per_px:.4f}"]
        print(f"| {est} | " + " | ".join(cells) + " |")

    print("\n### Mid-band MTF bump, noise off (analytic chain, VI-910 at 0.3 of its field)\n")
    print("| estimator | lens | excess over linear model | at cyc/mm | MTF | model | noise floor |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for est in STRIPE_ESTIMATORS:
        for lens_psf in ("none", "airy"):
            ex, f, m, lin, nf = mid_band_bump(est, lens_psf)
            print(f"| {est} | {lens_psf} | {ex:+.3f} | {f:.2f} | {m:.3f} | {lin:.3f} | {nf:.3f} |")

    if args.mitsuba:
        from engine.rigs.slanted_edge.scanner import scan_physical

        print("\n### Mitsuba, the preset's noise and speckle (one scan each, seed 3)\n")
        print("| estimator | plane-fit rms mm | points | MTF50 cyc/mm |")
        print("|---|---:|---:|---:|")
        for est in STRIPE_ESTIMATORS:
            rig = vi910_rig(est, "airy", quiet=False)
            pts = scan_physical(rig, None, np.random.default_rng(3))
            r = analyse_scan(pts)
            points = int(np.isfinite(pts[..., 2]).sum())
            rms = float(np.sqrt(np.mean(np.square(r.plane_fit_rms_mm))))
            print(f"| {est} | {rms:.4f} | {points} | {r.mtf50_cyc_per_mm:.2f} |")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
