"""Speed of the light-source rig's numerics on one core (thesis §6.6.1 and table 6.3 sizes).

Usage::

    .venv/bin/python benchmarks/bench_light_sampler.py [--photons 10000000] [--quick]

Prints, for the bike light (bellq, 9 × 7 views, 30 mm, 300² on a 1.2 m screen at 750 mm) and the
car headlight (bspline, 13 × 9 views, 49 mm, 300² on 1.22 × 1.07 m, padded to 19 × 15): the
time to apply the dual, the irradiance on a 300² plane at 0.75 m and 3 m, the far field, the
alias-table build, and ``emit_photons`` in photons per second, each with its ratio to a baseline
measured in the same process (``rng.random(n)`` for the same ``n``: the cost of drawing one
float64 per photon). The synthetic luminaire is a point source behind a pinhole (closed form,
fast to measure), 40 mm behind S.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine.rigs.light_source import bases as B  # noqa: E402
from engine.rigs.light_source import farfield as FF  # noqa: E402
from engine.rigs.light_source import reconstruction as R  # noqa: E402
from engine.rigs.light_source import sampler as SM  # noqa: E402
from engine.rigs.light_source import synthetic as S  # noqa: E402


@dataclass(frozen=True)
class Dataset:
    """Acquisition geometry of one data set of thesis tables 6.2 and 6.3."""

    name: str
    setup: str
    kind: str
    views: tuple[int, int]
    acquisition_width: float  # mm
    distance: float  # d, S to M, mm
    plane_size: tuple[float, float]  # size of M, mm

    def grid(self) -> B.FilterGrid:
        """The filter grid of this data set."""
        return B.make_grid(self.kind, self.acquisition_width, self.views)


#: Tables 6.2/6.3, the two largest data sets (the others are the scenes/light_*.toml).
DATASETS = {
    d.name: d
    for d in (
        Dataset("bike_light", "B", "bellq", (9, 7), 30.0, 750.0, (1200.0, 1200.0)),
        Dataset("car_headlight", "B (ACME)", "bspline", (13, 9), 49.0, 750.0, (1220.0, 1070.0)),
    )
}


def best_of(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--photons", type=int, default=10_000_000)
    ap.add_argument("--chunk", type=int, default=1_000_000)
    ap.add_argument("--quick", action="store_true", help="100 × 100 pixels, 2 M photons")
    args = ap.parse_args()
    res = 100 if args.quick else 300
    n_total = 2_000_000 if args.quick else args.photons
    chunk = min(args.chunk, n_total)
    src = S.PinholePointSource(1.0, 40.0, 25.0, 6.0)
    cases = [
        ("bike light", DATASETS["bike_light"]),
        ("car headlight", DATASETS["car_headlight"]),
    ]
    rng = np.random.default_rng(1)
    t_base = best_of(lambda: rng.random(chunk))
    print(f"baseline rng.random({chunk}): {t_base * 1e3:.1f} ms ({chunk / t_base / 1e6:.0f} M/s)")
    for name, ds in cases:
        grid = ds.grid()
        plane = R.MeasurementPlane.centred(ds.distance, ds.plane_size, (res, res))
        raw = src.measure(grid, plane, pixel_samples=2)
        t_dual = best_of(
            lambda grid=grid, plane=plane, raw=raw: R.LightField.from_measurements(grid, plane, raw)
        )
        lf = R.LightField.from_measurements(grid, plane, raw)
        x = np.linspace(-600, 600, res)
        t_e750 = best_of(lambda lf=lf, x=x: lf.irradiance_parallel(750.0, x, x), 2)
        x3 = 4 * x
        t_e3000 = best_of(lambda lf=lf, x3=x3: lf.irradiance_parallel(3000.0, x3, x3), 2)
        t_ff = best_of(lambda lf=lf: FF.far_field(lf), 1)
        t_copy = best_of(lambda lf=lf: lf.images.copy())  # baseline: one pass over the images
        print(
            f"\n{name}: {grid.kind}, {ds.views[0]}x{ds.views[1]} views "
            f"(stored {lf.grid.shape[0]}x{lf.grid.shape[1]}), {res}² pixels, "
            f"images {lf.images.nbytes / 2**20:.0f} MiB"
        )
        print(f"  baseline: copy of the images {t_copy * 1e3:8.1f} ms")
        for label, t in (
            ("apply dual (reconstruction)", t_dual),
            (f"irradiance {res}² at 0.75 m", t_e750),
            (f"irradiance {res}² at 3 m", t_e3000),
            ("far field (tangent grid)", t_ff),
        ):
            print(f"  {label:29s}{t * 1e3:8.1f} ms = {t / t_copy:6.1f} × copy")
        for strategy in SM.STRATEGIES:
            t0 = time.perf_counter()
            tab = SM.build_photon_table(lf, strategy=strategy)
            t_build = time.perf_counter() - t0
            print(
                f"  [{strategy:6s}] table {tab.size / 1e6:5.1f} M entries "
                f"({tab.table.nbytes / 2**20:.0f} MiB), build {t_build:5.2f} s"
            )
            for rng_name, rng in (
                ("PCG64", np.random.default_rng(2)),
                ("SFC64", np.random.Generator(np.random.SFC64(2))),
            ):
                tab.emit_photons(chunk, rng)  # warm-up
                t_chunk = best_of(lambda tab=tab, rng=rng: tab.emit_photons(chunk, rng))
                n_done, t0 = 0, time.perf_counter()
                while n_done < n_total:
                    tab.emit_photons(min(chunk, n_total - n_done), rng)
                    n_done += chunk
                t_all = time.perf_counter() - t0
                print(
                    f"           {rng_name}: {n_total / t_all / 1e6:5.1f} M photons/s over "
                    f"{n_total / 1e6:.0f} M ({chunk / t_chunk / 1e6:.1f} M/s best chunk of "
                    f"{chunk / 1e6:.0f} M) = {t_chunk / t_base:4.1f} × rng.random(n)"
                )


if __name__ == "__main__":
    main()
