"""Chart ΔE2000 of ArgyllCMS input profiles vs the float characterisations (gonio BRDF rig).

    .venv/bin/python tools/measure_gonio_icc.py [ALGORITHMS] [QUALITY]

e.g. ``s,m,g m`` (under a second) or ``l,x m`` (colprof cLUT at -qm: about 40 s each on 2
cores). Camera: Nikon 5100 under D65 and D50; reference XYZ under D50; device values scaled
so the brightest channel is 0.95. docs/gonio-brdf-colour.md has the results.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from engine.rigs.gonio_brdf import colour_chart as cc  # noqa: E402
from engine.rigs.gonio_brdf import icc  # noqa: E402


def main() -> None:
    algorithms = (sys.argv[1] if len(sys.argv) > 1 else "s,m,g").split(",")
    quality = sys.argv[2] if len(sys.argv) > 2 else "m"
    xyz, white = cc.chart_xyz("D50"), cc.white_xyz("D50")
    with tempfile.TemporaryDirectory() as tmp:
        for ill in ("D65", "D50"):
            rgb = cc.camera_rgb(ill)
            dev = rgb * (0.95 / rgb.max())
            for alg in algorithms:
                t = time.perf_counter()
                path = icc.build_input_profile(
                    dev,
                    xyz,
                    cc.patch_names(),
                    Path(tmp, f"{ill}_{alg}.icc"),
                    algorithm=alg,
                    quality=quality,
                )
                dt = time.perf_counter() - t
                de = cc.delta_e2000(icc.device_to_pcs_xyz(path, dev), xyz, white)
                print(
                    f"{ill} colprof -a {alg} -q{quality}: mean {de.mean():.3f} max "
                    f"{de.max():.3f} (build {dt:.1f} s)"
                )
            for key, (method, options) in cc.METHODS.items():
                char = cc.characterise(dev, xyz, method, **options)
                de = cc.delta_e2000(cc.apply_characterisation(char, dev), xyz, white)
                print(f"{ill} float {key}: mean {de.mean():.3f} max {de.max():.3f}")


if __name__ == "__main__":
    main()
