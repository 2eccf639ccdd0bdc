"""Relight of a 10 k-vertex synthetic hierarchical BSSRDF (thesis §7.8) in frames/s.

Prints, for the model built at ``--drop-fraction`` (the reference) and for the same model
thresholded again at each ``--sparsify`` fraction (§7.8.2, per-output energy): the frame rate,
its ratio to a baseline (one one-channel sparse mat-vec of the reference F⁰, measured in the
same process) and the relit error against the reference (relative rms over texels, and the
largest |error| / peak). Usage: ``python benchmarks/bench_translucency_relight.py
[--vertices 10000] [--radius-mm 40] [--frames 30] [--sparsify 0.003 0.01 0.03]``
(2 threads: OMP/OPENBLAS_NUM_THREADS=2).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "2")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "2")

import numpy as np  # noqa: E402

from engine.rigs.translucency.mesh_prep import icosphere, prepare_mesh  # noqa: E402
from engine.rigs.translucency.relight import DirectionalLight, illumination_map, relight  # noqa: E402
from engine.rigs.translucency.synthetic import _dipole_Rd, synthetic_model  # noqa: E402

MARBLE = ((2.19, 2.62, 3.00), (0.0021, 0.0041, 0.0071), 1.5)  # Jensen et al. 2001


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--vertices", type=int, default=10000)
    ap.add_argument("--radius-mm", type=float, default=40.0)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--drop-fraction", type=float, default=1e-3)
    ap.add_argument("--sparsify", type=float, nargs="*", default=[3e-3, 1e-2, 3e-2])
    a = ap.parse_args()
    v, f = icosphere(a.radius_mm, 6)
    t = time.perf_counter()
    prep = prepare_mesh(v, f, target_vertices=a.vertices)
    m = synthetic_model(
        prep, lambda r: _dipole_Rd(r, *MARBLE), eta=MARBLE[2], drop_fraction=a.drop_fraction
    )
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
    mat @ x
    t = time.perf_counter()
    for _ in range(a.frames):
        mat @ x
    per_matvec = (time.perf_counter() - t) / a.frames
    print(f"baseline: one sparse F0 mat-vec (one channel) {per_matvec * 1e3:.2f} ms")

    def timed(model):
        relight(model, maps[0])  # warm caches (interleaved F0, local matrix, plan)
        t = time.perf_counter()
        out = [relight(model, e).texel for e in maps]
        return (time.perf_counter() - t) / a.frames, out

    per_frame, ref = timed(m)
    print(
        f"reference (drop {a.drop_fraction:g}): {1.0 / per_frame:.1f} frames/s "
        f"({per_frame * 1e3:.1f} ms per frame), ratio to the mat-vec {per_frame / per_matvec:.2f}"
    )
    for frac in a.sparsify:
        ms = m.sparsified(frac)
        si = ms.info["sparsified"]
        pf, out = timed(ms)
        rms = max(
            float(np.sqrt(((b - r) ** 2).mean()) / np.sqrt((r**2).mean()))
            for b, r in zip(out, ref, strict=True)
        )
        worst = max(float(np.abs(b - r).max() / r.max()) for b, r in zip(out, ref, strict=True))
        print(
            f"sparsified drop {frac:g}: nnz {si['nnz']} (density {si['density']:.3f}, dropped "
            f"energy {max(si['dropped_energy_fraction']):.2e}), {1.0 / pf:.1f} frames/s "
            f"({pf * 1e3:.1f} ms), ratio {pf / per_matvec:.2f}; error vs reference: rel rms "
            f"{rms:.2e}, max |err|/peak {worst:.2e}"
        )


if __name__ == "__main__":
    main()
