"""Fit time per view of the gonio-BRDF rig (issue 9: "fit time per view").

Run from the repository root::

    .venv/bin/python benchmarks/bench_gonio_fit.py [--scene scenes/brdf_known_answer.toml]
        [--size test|demo|full]

Simulates the scene once (not timed), then times the fit's parts per fit view: the HDR merge
(eq. 5.2) of the view's exposures, the resampling onto the atlas (projection, ray-cast
visibility and shadows), and — per fit — the clustering and projection. Every line gives the
ratio to a baseline measured in the same process: the thesis merge of one view, the cheapest
step every HDR pipeline has, so numbers from different machines can be compared.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from engine.capture import Capture  # noqa: E402
from engine.pipeline import simulate  # noqa: E402
from engine.progress import Progress  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="scenes/brdf_known_answer.toml")
    ap.add_argument("--size", default="demo", choices=("test", "demo", "full"))
    args = ap.parse_args(argv)

    from engine.rigs.gonio_brdf import atlas as atlas_mod
    from engine.rigs.gonio_brdf import colour_path as cp
    from engine.rigs.gonio_brdf import fitting, objects, poses, resample, svbrdf_fit
    from engine.rigs.gonio_brdf.stages import read_frame_images
    from engine.sim.runtime import mitsuba

    with tempfile.TemporaryDirectory() as tmp:
        cap_dir = simulate(args.scene, Path(tmp) / "capture", progress=Progress("none"),
                           size=args.size)  # fmt: skip
        capture = Capture.open(cap_dir)
        rig, calib = capture.rig, capture.index["calibration"]
        times = calib["exposure_times_s"]
        dn = read_frame_images(capture, "chart")
        rates = cp.chart_rates(dn, times, calib)
        path = cp.float_path(rates, cp.reference_xyz(calib), "finlayson2015_rp2",
                             calib["chart"]["patch_names"])  # fmt: skip
        mesh = objects.build_object(rig, capture.rig_root, segments=rig["object"]["segments"])
        t0 = time.perf_counter()
        at = atlas_mod.unwrap(mesh.vertices, mesh.faces, rig["fit"]["atlas_px"],
                              corner_normals=fitting.corner_normals(mesh))  # fmt: skip
        t_atlas = time.perf_counter() - t0
        mi, _ = mitsuba(None, "spectral")
        geo = resample.geometry_scene(mi, mesh.vertices, mesh.faces)
        ch = calib["chart"]
        g_ref = float(poses.irradiance_factor(np.asarray(ch["centre_mm"]),
                                              np.asarray(ch["normal"]), ch["light_mm"]))  # fmt: skip
        views = [v for v in calib["views"] if not v["holdout"]]
        t_merge = t_resample = 0.0
        vs_all, imgs = [], []
        for view in views:
            frames = read_frame_images(capture, view["id"])
            t0 = time.perf_counter()
            m = cp.merge_view(frames, times, calib, path, 0.98, 0.002, view["id"])
            t1 = time.perf_counter()
            vs = resample.view_samples(geo, at, view, g_ref, ~m.unresolved)
            t2 = time.perf_counter()
            t_merge += t1 - t0
            t_resample += t2 - t1
            vs_all.append(vs)
            imgs.append(m.xyz)
        samples = resample.brdf_samples(vs_all, imgs)
        n_tex = at.size * at.size
        t0 = time.perf_counter()
        res = svbrdf_fit.cluster(samples, n_tex, max(1, len(rig["object"]["materials"])), 1)
        t_cluster = time.perf_counter() - t0
        t0 = time.perf_counter()
        svbrdf_fit.project(samples, res.models, n_tex)
        t_project = time.perf_counter() - t0
    n = len(views)
    base = t_merge / n
    h, w = calib["views"][0]["camera"]["height_px"], calib["views"][0]["camera"]["width_px"]
    print(f"scene {args.scene} at {args.size} size: {n} fit views of {w}×{h} px, "
          f"{len(times)} exposures, atlas {at.size}², {len(samples)} samples")  # fmt: skip
    print(f"baseline: thesis HDR merge of one view      {base * 1e3:8.1f} ms   ratio 1")
    rows = [
        ("resampling onto the atlas, per view", t_resample / n),
        ("clustering (split and recluster), per view", t_cluster / n),
        ("projection onto the basis, per view", t_project / n),
        ("whole SVBRDF fit (merge + all), per view",
         (t_merge + t_resample + t_cluster + t_project) / n),
        ("atlas (xatlas + rasterisation), once", t_atlas),
    ]  # fmt: skip
    for label, t in rows:
        print(f"{label:44s} {t * 1e3:8.1f} ms   ratio {t / base:6.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
