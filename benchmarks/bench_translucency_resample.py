"""§7.6.1 resampling throughput (translucency rig): HDR laser images → vertex radiosity, images/s.

The thesis resampled 50 images/s (Table 7.1: 1.07 M images, 7.8 h); the issue's goal is ≥ 500.
A horse preset simplified to ~5 k vertices, ``--views`` cameras of 256 × 256 pixels, one laser
position's images rendered once (HDR camera, speckle) and resampled ``--repeats`` times with the
per-view mapping of §7.5 precomputed (its cost is printed separately: once per view for the
whole acquisition). One "image" is one view's RGB HDR frame (the three laser colours' images
stacked); the per-colour count, the thesis' unit, is three times that and is printed too.

Baseline in the same process: a plain bilinear lookup (``engine.camera._bilinear``) of the same
image at every vertex's projection, without visibility, validity, Fresnel or view weights.

Usage: ``python benchmarks/bench_translucency_resample.py [--vertices 5000] [--views 24]
[--size 256] [--repeats 20]`` (2 threads: OMP/OPENBLAS_NUM_THREADS=2).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "2")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "2")

import numpy as np  # noqa: E402

from engine.camera import CameraModel, _bilinear, exposure_series  # noqa: E402
from engine.rigs.translucency import capture as C  # noqa: E402
from engine.rigs.translucency.mesh_prep import simplify  # noqa: E402
from engine.rigs.translucency.objects import horse, normalise  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--vertices", type=int, default=5000)
    ap.add_argument("--views", type=int, default=24)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=20)
    a = ap.parse_args()
    v, f = horse(5)
    v, f = simplify(normalise(v, 80.0), f, a.vertices)
    geo = C.geometry(v, f)
    cams = C.camera_views(a.views, 220.0, a.size, a.size, 25.0, seed=3)
    p0 = geo.vertices[int(np.argmax(geo.vertices[:, 2]))]
    d = np.linalg.norm(geo.vertices - p0, axis=1)
    b = 1e-3 * np.stack([np.exp(-d / 8), np.exp(-d / 10), np.exp(-d / 6)], axis=1)
    cm = CameraModel(20000, 5, 12)
    t = time.perf_counter()
    imgs = C.render_laser_images(
        geo, None, b, cams, cm, exposure_series(6, 1e-3, 4), np.random.default_rng(0),
        speckle=C.Speckle(0.2, 1.0), registration=False,
    )  # fmt: skip
    t_render = time.perf_counter() - t
    t = time.perf_counter()
    mapping = C.prepare_views(cams, geo)
    t_prep = time.perf_counter() - t
    C.resample_to_vertices(imgs, cams, geo, mapping=mapping)  # warm-up
    t = time.perf_counter()
    for _ in range(a.repeats):
        r = C.resample_to_vertices(imgs, cams, geo, mapping=mapping)
    t_res = time.perf_counter() - t
    n_img = a.repeats * a.views
    # baseline: plain bilinear lookup at every vertex's projection (no visibility etc.)
    proj = [C._camera(c).project(geo.vertices)[0] for c in cams]
    t = time.perf_counter()
    for _ in range(a.repeats):
        for img, pix in zip(imgs, proj, strict=True):
            _bilinear(img["hdr"], pix[:, 1] - 0.5, pix[:, 0] - 0.5)
    t_base = time.perf_counter() - t
    seen = np.isfinite(r).all(axis=1)
    print(f"mesh {len(v)} vertices, {a.views} views of {a.size}×{a.size}, {a.repeats} repeats")
    print(f"render (HDR camera, 6 exposures, speckle): {t_render / a.views * 1e3:.1f} ms/view")
    print(f"per-view mapping (§7.5, once per view): {t_prep / a.views * 1e3:.1f} ms/view")
    print(f"vertices seen by >= 1 view: {seen.mean():.3f}")
    rate, base = n_img / t_res, n_img / t_base
    print(f"resampling: {rate:.0f} RGB images/s = {3 * rate:.0f} single-colour images/s")
    print(f"baseline plain bilinear lookup: {base:.0f} RGB images/s; ratio {rate / base:.2f}")
    print(f"vs the thesis' 50 images/s: {3 * rate / 50:.0f}× (single-colour images)")


if __name__ == "__main__":
    main()
