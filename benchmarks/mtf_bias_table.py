"""Measured bias of the two MTF estimators on synthetic slanted roof edges (docs/mtf-estimators.md).

Run from the repository root (about two minutes on one core; ``--quick``: about 30 s)::

    .venv/bin/python benchmarks/mtf_bias_table.py > /tmp/bias.md

Truth: a roof blurred by a Gaussian PSF of σ has the MTF ``exp(−2π²σ²f²)``, times the cell
aperture's ``sinc(fΔ cos θ)·sinc(fΔ sin θ)`` for area sampling. Grid: 0.17 mm spacing (the
VI-910 of thesis table 4.1), 400 scan lines along the edge × 300 samples across, 90° edge.
Reported per case: the MTF50 error in % of the true MTF50 and the mean |MTF − truth| over the
frequencies up to Nyquist, for ``lsf`` (default) and ``thesis``. With noise: mean ± standard
deviation over seeds (the slant cycles through 3, 5, 7° and the edge direction alternates).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine.rigs.slanted_edge.mtf import analyse_scan  # noqa: E402
from engine.rigs.slanted_edge.synthetic import analytic_mtf, roof_scan  # noqa: E402

SPACING = 0.17


def _truth(sigma: float, area: bool, slant: float):
    ap = SPACING if area else 0.0
    f = np.linspace(0.0, 2.0 / SPACING, 40001)
    m = analytic_mtf(f, sigma, aperture_mm=ap, slant_deg=slant)
    return float(f[np.argmax(m < 0.5)]), lambda x: analytic_mtf(
        x, sigma, aperture_mm=ap, slant_deg=slant
    )


def _case(sigma, slant, area=False, noise=0.0, seed=0, orientation="vertical", angle=90.0):
    along, across = 400, 300
    rows, cols = (along, across) if orientation == "vertical" else (across, along)
    pts = roof_scan(
        rows=rows,
        cols=cols,
        spacing_mm=SPACING,
        edge_angle_deg=angle,
        slant_deg=slant,
        orientation=orientation,
        psf_sigma_mm=sigma,
        noise_mm=noise,
        area_sampling=area,
        seed=seed,
    )
    f50, truth = _truth(sigma, area, slant)
    out = {}
    for est in ("lsf", "thesis"):
        r = analyse_scan(pts, estimator=est)
        sel = r.frequency_cyc_per_sample <= 0.5
        e50 = (
            100.0 * (r.mtf50_cyc_per_mm / f50 - 1.0) if r.mtf50_cyc_per_mm is not None else math.nan
        )
        out[est] = (e50, float(np.mean(np.abs(r.mtf - truth(r.frequency_cyc_per_mm))[sel])))
    return out


def _nyq(sigma: float) -> float:
    return float(analytic_mtf(0.5 / SPACING, sigma))


BANDS = ((0.05, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0))  # cycles per sample


def bands_table() -> None:
    """Median MTF / truth per frequency band, noise-free point sampling: the direction of each
    estimator's bias (tests/test_mtf_known_answer.py)."""
    print("| σ mm | slant ° | estimator | " + " | ".join(f"{a}-{b}" for a, b in BANDS) + " |")
    print("|---:|---:|---|" + "---:|" * len(BANDS))
    for sigma in (0.05, 0.068, 0.1):
        for slant in (3.0, 4.1, 5.0, 6.5, 7.0):
            pts = roof_scan(rows=400, cols=300, spacing_mm=SPACING, slant_deg=slant,
                            psf_sigma_mm=sigma)  # fmt: skip
            for est in ("thesis", "lsf"):
                r = analyse_scan(pts, estimator=est)
                ratio = r.mtf / analytic_mtf(r.frequency_cyc_per_mm, sigma)
                f = r.frequency_cyc_per_sample
                cells = [np.median(ratio[(f > a) & (f < b)]) for a, b in BANDS]
                print(f"| {sigma} | {slant} | {est} | " + " | ".join(f"{c:.3f}" for c in cells))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer cases and seeds")
    ap.add_argument("--seeds", type=int, default=9, help="noisy scans per case (default 9)")
    ap.add_argument("--bands", action="store_true", help="only the MTF/truth ratio per band")
    args = ap.parse_args(argv)
    if args.bands:
        bands_table()
        return 0
    t0 = time.perf_counter()
    sigmas = (0.068, 0.1, 0.132) if args.quick else (0.068, 0.085, 0.1, 0.115, 0.132)
    slants = (3.0, 5.0, 7.0) if args.quick else (3.0, 4.1, 5.0, 6.5, 7.0)
    seeds = 3 if args.quick else args.seeds

    print("### Noise-free (400 × 300 grid, 0.17 mm, 90° vertical edge)\n")
    print("| σ mm | MTF(Nyq) | slant ° | sampling | lsf MTF50 % | lsf mean abs | "
          "thesis MTF50 % | thesis mean abs |")  # fmt: skip
    print("|---:|---:|---:|---|---:|---:|---:|---:|")
    worst = {"lsf": [0.0, 0.0], "thesis": [0.0, 0.0]}
    for area in (False, True):
        for sigma in sigmas:
            for slant in slants:
                r = _case(sigma, slant, area)
                for est in worst:
                    worst[est][0] = max(worst[est][0], abs(r[est][0]))
                    worst[est][1] = max(worst[est][1], r[est][1])
                print(
                    f"| {sigma:.3f} | {_nyq(sigma):.2f} | {slant:g} | {'area' if area else 'point'} "
                    f"| {r['lsf'][0]:+.2f} | {r['lsf'][1]:.4f} | {r['thesis'][0]:+.2f} "
                    f"| {r['thesis'][1]:.4f} |"
                )
    print(
        f"\nWorst noise-free: lsf |MTF50 error| {worst['lsf'][0]:.2f} %, mean abs "
        f"{worst['lsf'][1]:.4f}; thesis {worst['thesis'][0]:.2f} %, {worst['thesis'][1]:.4f}\n"
    )

    print("### The colleague's cases (σ = 0.06 mm, noise-free, point sampling)\n")
    print("| slant ° | lsf MTF50 % | thesis MTF50 % |")
    print("|---:|---:|---:|")
    for slant in (4.1, 5.0, 6.5):
        r = _case(0.06, slant)
        print(f"| {slant:g} | {r['lsf'][0]:+.2f} | {r['thesis'][0]:+.2f} |")

    print(
        f"\n### Range noise ({seeds} scans per row: slant 3/5/7°, vertical/horizontal alternating)\n"
    )
    print("| σ mm | MTF(Nyq) | noise mm | sampling | lsf MTF50 % | lsf mean abs | "
          "thesis MTF50 % | thesis mean abs |")  # fmt: skip
    print("|---:|---:|---:|---|---:|---:|---:|---:|")
    noises = (0.005, 0.02) if args.quick else (0.005, 0.01, 0.02)
    for noise in noises:
        for area in (False, True) if noise == 0.01 or args.quick else (False,):
            for sigma in (0.068, 0.1, 0.132):
                acc = {"lsf": ([], []), "thesis": ([], [])}
                for seed in range(seeds):
                    slant = (3.0, 5.0, 7.0)[seed % 3]
                    ori = ("vertical", "horizontal")[seed % 2]
                    r = _case(sigma, slant, area, noise, seed=seed, orientation=ori)
                    for est in acc:
                        acc[est][0].append(r[est][0])
                        acc[est][1].append(r[est][1])
                cells = []
                for est in ("lsf", "thesis"):
                    e = np.array(acc[est][0])
                    cells.append(f"{np.nanmean(e):+.2f} ± {np.nanstd(e):.2f}")
                    cells.append(f"{np.mean(acc[est][1]):.4f}")
                print(
                    f"| {sigma:.3f} | {_nyq(sigma):.2f} | {noise:g} | {'area' if area else 'point'} "
                    f"| " + " | ".join(cells) + " |"
                )

    print("\n### Edge angle and direction (σ = 0.085 mm, slant 4.3°, noise-free and 0.005 mm)\n")
    print("| angle ° | direction | noise mm | lsf MTF50 % | lsf mean abs | thesis MTF50 % | "
          "thesis mean abs |")  # fmt: skip
    print("|---:|---|---:|---:|---:|---:|---:|")
    for angle in (80.0, 90.0, 100.0):
        for ori in ("vertical", "horizontal"):
            for noise in (0.0, 0.005):
                r = _case(0.085, 4.3, False, noise, seed=11, orientation=ori, angle=angle)
                print(
                    f"| {angle:g} | {ori} | {noise:g} | {r['lsf'][0]:+.2f} | {r['lsf'][1]:.4f} "
                    f"| {r['thesis'][0]:+.2f} | {r['thesis'][1]:.4f} |"
                )
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
