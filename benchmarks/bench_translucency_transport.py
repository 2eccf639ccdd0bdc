"""Throughput and cross-checks of the translucency transport simulator (issue 10).

Run from the repository root::

    .venv/bin/python benchmarks/bench_translucency_transport.py [--paths 200000]

Prints, each against a baseline measured in the same process (the numpy wavefront walk on the
same case, so numbers from different machines can be compared):

- paths/s and scattering steps/s of the numpy and the Dr.Jit walk (marble, skin1 on a sphere);
- the simulator against Mitsuba ``volpath`` on an index-matched slab (radiance straight up
  under unit irradiance), as a ratio;
- the simulator against the dipole on a semi-infinite slab, ``B / (T R_d)`` per annulus;
- energy balance and reciprocity on a small sphere.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from engine.rigs.gonio_brdf.objects import ellipsoid_part  # noqa: E402
from engine.rigs.translucency import checks  # noqa: E402
from engine.rigs.translucency.media import HomogeneousMedium, jensen_medium  # noqa: E402
from engine.rigs.translucency.transport import (  # noqa: E402
    impulse_response_detailed,
    prepare_mesh,
    response_to_irradiance_detailed,
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--paths", type=int, default=200_000)
    a = ap.parse_args()
    n = a.paths
    sphere = prepare_mesh(ellipsoid_part((0, 0, 0), (10, 10, 10), 24))
    print(f"variant {sphere.mi.variant()}, {n} paths per channel unless said")
    print("\n# throughput (sphere r = 10 mm, 3 channels, laser at the pole)")
    for name in ("skin1", "marble"):
        med = jensen_medium(name)
        base = impulse_response_detailed(sphere, med, (0, 0, 10), None, n // 4, 1, backend="numpy")
        impulse_response_detailed(sphere, med, (0, 0, 10), None, 1000, 2, backend="drjit")
        jit = impulse_response_detailed(sphere, med, (0, 0, 10), None, n, 3, backend="drjit")
        for lab, r in (("numpy", base), ("drjit", jit)):
            print(
                f"{name:7s} {lab:6s} {r.paths_per_s:10.0f} paths/s {r.steps / r.seconds:10.3g}"
                f" steps/s  {r.steps / r.n_paths:6.1f} steps/path  "
                f"ratio {r.paths_per_s / base.paths_per_s:5.2f}"
            )
    print("\n# vs volpath (η = 1 slab 80×80×40 mm, σ′s = 1, σa = 0.1 /mm)")
    half = (40, 40, 20)
    lv, sv = checks.volpath_normal_radiance(1.1, 1 / 1.1, half, spp=256, res=16)
    med = HomogeneousMedium((1.0, 1.0, 1.0), (0.1, 0.1, 0.1), 1.0)
    r = impulse_response_detailed(
        checks.box_mesh(half), med, (0, 0, 20), (0, 0, -1), n, 5, channels=(0,)
    )
    print(f"volpath L_n = {lv:.4f} ± {sv:.4f}")
    for cone in (10, 15, 20, 30):
        lo, so = checks.normal_radiance_per_irradiance(r, 0, cone)
        print(f"ours ({cone:2d}° cone) {lo:.4f} ± {so:.4f}  ratio {lo / lv:.4f}")
    print("\n# vs dipole (semi-infinite: 120×120×80 mm box, laser at normal incidence)")
    edges = np.array([0.25, 0.5, 1, 2, 3, 4, 6, 8, 10, 14])
    for name, c in (("marble", 2), ("skim_milk", 2), ("skim_milk", 1), ("whole_milk", 2)):
        med = jensen_medium(name)
        r = impulse_response_detailed(
            checks.box_mesh((60, 60, 40)), med, (0, 0, 40), (0, 0, -1), n, 6, channels=(c,)
        )
        rc, ratio, se = checks.dipole_ratio(r, med, edges, c, 40.0)
        st = med.sigma_t_per_mm[c]
        print(
            f"{name} ch{c} (1/σ′t = {1 / st:.2f} mm) {r.paths_per_s:.0f} paths/s; "
            f"r [mm]: B/(T R_d) ± se"
        )
        print(
            "   "
            + "  ".join(f"{x:.2f}:{q:.3f}±{s:.3f}" for x, q, s in zip(rc, ratio, se, strict=True))
        )
        from engine.rigs.translucency.dipole import total_diffuse_reflectance

        rd = float(total_diffuse_reflectance(med.albedo[c], med.eta))
        print(
            f"   total: exited/entered {r.tallies['exited'][c] / r.tallies['entered'][c]:.4f}"
            f"  dipole {rd:.4f}"
        )
    print("\n# energy and reciprocity (sphere r = 10 mm, skin2)")
    med = jensen_medium("skin2")
    t0 = time.perf_counter()
    r = impulse_response_detailed(sphere, med, (0, 0, 10), None, n, 7)
    t = r.tallies
    tot = (
        t["exited"]
        + t["absorbed"]
        + t["specular"]
        + t["paint"]
        + t["lost"]
        - t["rr_killed"]
        + t["rr_added"]
    )
    print(
        f"exited {t['exited'].round(4)} absorbed {t['absorbed'].round(4)} specular "
        f"{t['specular'].round(4)} lost {t['lost']} sum {tot.round(5)} "
        f"({time.perf_counter() - t0:.2f} s)"
    )
    ii, jj = int(np.argmax(sphere.vertices[:, 2])), int(np.argmax(sphere.vertices[:, 0]))
    vals = []
    for src, dst in ((ii, jj), (jj, ii)):
        e = np.zeros((sphere.n_vertices, 3))
        e[src] = 1.0 / sphere.vertex_areas[src]
        rr = response_to_irradiance_detailed(sphere, med, e, n, seed=src)
        vals.append((rr.radiosity[dst], rr.stderr[dst]))
    (b1, s1), (b2, s2) = vals
    print(
        "B_j(i) / B_i(j) per channel:",
        (b1 / b2).round(4),
        "± ",
        (np.hypot(s1 / b1, s2 / b2) * b1 / b2).round(4),
    )


if __name__ == "__main__":
    main()
