"""Relight of a 10 k-vertex synthetic hierarchical BSSRDF (thesis §7.8) in frames/s.

Prints, for the model built at ``--drop-fraction`` (the reference, relit with the scipy
interleaved products) and for the same model thresholded again at each ``--sparsify`` fraction
(§7.8.2, per-output energy): the F⁰ product alone, scipy interleaved against the shared-pattern
product (:mod:`engine.rigs.translucency.shared_pattern`, float32 and float16), and the frame
rate of ``relight`` with each (``backend="scipy"``: today's products), with ratios to the
baselines measured in the same process (one one-channel sparse mat-vec of the reference F⁰, the
scipy product / relight), the difference to the scipy relight and the relit error against the
reference (relative rms over texels, and the largest |error| / peak). Timings are the best of
``--rounds`` runs of ``--frames`` frames. Usage: ``python
benchmarks/bench_translucency_relight.py [--vertices 10000] [--radius-mm 40] [--frames 30]
[--sparsify 0.003 0.01 0.03] [--no-float16] [--cache DIR]`` (2 threads:
OMP/OPENBLAS_NUM_THREADS=2; Dr.Jit uses every core). ``--cache DIR`` reads the model there
when it exists, else builds it (~100 s) and writes it there.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "2")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "2")

import numpy as np  # noqa: E402

from engine.rigs.translucency.mesh_prep import icosphere, prepare_mesh  # noqa: E402
from engine.rigs.translucency.model_io import (  # noqa: E402
    read_translucency_model,
    write_translucency_model,
)
from engine.rigs.translucency.relight import DirectionalLight, illumination_map, relight  # noqa: E402
from engine.rigs.translucency.shared_pattern import drjit_llvm_available  # noqa: E402
from engine.rigs.translucency.synthetic import _dipole_Rd, synthetic_model  # noqa: E402

MARBLE = ((2.19, 2.62, 3.00), (0.0021, 0.0041, 0.0071), 1.5)  # Jensen et al. 2001


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--vertices", type=int, default=10000)
    ap.add_argument("--radius-mm", type=float, default=40.0)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--drop-fraction", type=float, default=1e-3)
    ap.add_argument("--sparsify", type=float, nargs="*", default=[3e-3, 1e-2, 3e-2])
    ap.add_argument("--rounds", type=int, default=2, help="timings: best of this many runs")
    ap.add_argument("--no-float16", dest="float16", action="store_false")
    ap.add_argument(
        "--cache",
        help="model folder: read it if it exists, else build the model and write it there "
        "(the folder does not record --vertices / --radius-mm / --drop-fraction: one per set)",
    )
    a = ap.parse_args()
    t = time.perf_counter()
    if a.cache and os.path.exists(os.path.join(a.cache, "model.json")):
        m = read_translucency_model(a.cache)
        prep = m.prep
    else:
        v, f = icosphere(a.radius_mm, 6)
        prep = prepare_mesh(v, f, target_vertices=a.vertices)
        m = synthetic_model(
            prep, lambda r: _dipole_Rd(r, *MARBLE), eta=MARBLE[2], drop_fraction=a.drop_fraction
        )
        if a.cache:
            write_translucency_model(a.cache, m)
    build = time.perf_counter() - t
    g = m.info["global"]
    print(
        f"model: {prep.n_vertices} vertices, {prep.n_core} core texels ({prep.atlas_px}² atlas), "
        f"F0 nnz {g['nnz']} (density {g['density']:.3f}), built in {build:.1f} s"
    )
    rng = np.random.default_rng(0)
    maps = []
    for _ in range(a.frames):
        d = rng.normal(size=3)
        maps.append(illumination_map(m, [DirectionalLight(tuple(d), (1.0, 0.9, 0.8))]))
    x = rng.random(prep.n_vertices).astype(np.float32)
    mat = m.F0T[0]

    def best(fn, rounds=a.rounds):  # seconds per call, best of ``rounds`` runs of a.frames
        fn(0)  # warm: builds the cached products, compiles the kernel
        per = []
        for _ in range(rounds):
            t = time.perf_counter()
            for k in range(a.frames):
                fn(k)
            per.append((time.perf_counter() - t) / a.frames)
        return min(per)

    per_matvec = best(lambda k: mat @ x)
    print(f"baseline: one sparse F0 mat-vec (one channel) {per_matvec * 1e3:.2f} ms")
    print(f"Dr.Jit llvm available: {drjit_llvm_available()} ({os.cpu_count()} cores)")
    variants = [("scipy", "float32"), ("auto", "float32")]
    if a.float16:
        variants.append(("auto", "float16"))

    def frames(model, backend, precision):
        out = [relight(model, e, precision, backend).texel for e in maps]
        pf = best(lambda k: relight(model, maps[k], precision, backend))
        return pf, out

    def err(out, ref):
        rms = max(
            float(np.sqrt(((b - r) ** 2).mean()) / np.sqrt((r**2).mean()))
            for b, r in zip(out, ref, strict=True)
        )
        worst = max(float(np.abs(b - r).max() / r.max()) for b, r in zip(out, ref, strict=True))
        return f"rel rms {rms:.2e}, max |err|/peak {worst:.2e}"

    per_frame, ref = frames(m, "scipy", "float32")
    print(
        f"reference (drop {a.drop_fraction:g}, scipy interleaved): {1.0 / per_frame:.1f} "
        f"frames/s ({per_frame * 1e3:.1f} ms per frame), ratio to the mat-vec "
        f"{per_frame / per_matvec:.2f}"
    )
    for frac in a.sparsify:
        ms = m.sparsified(frac)
        si = ms.info["sparsified"]
        print(
            f"sparsified drop {frac:g}: nnz {si['nnz']} (density {si['density']:.3f}, dropped "
            f"energy {max(si['dropped_energy_fraction']):.2e})"
        )
        eg = np.ascontiguousarray((ms.plan.dual @ maps[0][: prep.n_core]).astype(np.float32))
        inter = ms.F0T_interleaved
        t_inter = best(lambda k: inter @ eg.ravel())  # noqa: B023
        print(
            f"  F0 product, scipy interleaved (3 index reads a pair): {t_inter * 1e3:.2f} ms, "
            f"ratio to the mat-vec {t_inter / per_matvec:.2f}"
        )
        y_ref = (inter @ eg.ravel()).reshape(-1, 3)
        for backend, prec in variants[1:]:
            prod = ms.F0T_product(prec, backend)
            tp = best(lambda k: prod(eg))  # noqa: B023
            y = prod(eg)
            d = np.abs(y - y_ref)
            print(
                f"  F0 product, shared pattern ({prod.backend}, {prod.precision}): "
                f"{tp * 1e3:.2f} ms, ratio to interleaved {tp / t_inter:.2f}, to the mat-vec "
                f"{tp / per_matvec:.2f}; vs interleaved max |Δ|/peak "
                f"{d.max() / np.abs(y_ref).max():.2e}, rel rms "
                f"{np.sqrt((d**2).mean() / (y_ref**2).mean()):.2e}"
            )
        base_pf, base_out = None, None
        for backend, prec in variants:
            pf, out = frames(ms, backend, prec)
            line = (
                f"  relight {backend}/{prec}: {1.0 / pf:.1f} frames/s ({pf * 1e3:.1f} ms), "
                f"ratio to the mat-vec {pf / per_matvec:.2f}"
            )
            if base_pf is None:
                base_pf, base_out = pf, out
            else:
                line += f", to scipy {pf / base_pf:.2f}; vs scipy relight: {err(out, base_out)}"
            print(line + f"; error vs reference: {err(out, ref)}")


if __name__ == "__main__":
    main()
