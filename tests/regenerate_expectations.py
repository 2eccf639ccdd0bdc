"""Regenerate ``tests/expected/<scene>.json``: every scene at test size, over several seeds.

    .venv/bin/python tests/regenerate_expectations.py [SCENE.toml ...] [--seeds 3]

The expected figure is the scene's own seed; its tolerance comes from the spread over the other
seeds, between the figure's floor and its cap (see ``scene_figures.tolerance_for`` and the
rig's ``FigureSpec``s).
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from scene_figures import scene_figures, tolerance_for  # noqa: E402

from engine.pipeline import resize, run, scene_files  # noqa: E402
from engine.progress import Progress  # noqa: E402
from engine.rigfile import load_rig  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes", nargs="*")
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    files = [Path(s) for s in args.scenes] or scene_files()
    for path in files:
        base = resize(load_rig(path), "test", path.parent)
        runs = []
        for k in range(args.seeds):
            rig = dict(base, seed=base["seed"] + 1000 * k)
            with tempfile.TemporaryDirectory() as tmp:
                runs.append(scene_figures(run(rig, tmp, Progress("auto"), rig_root=path.parent)))
        names = runs[0].keys()
        expected = {
            "scene": path.name,
            "size": "test",
            "seed": base["seed"],
            "generated": datetime.date.today().isoformat(),
            "figures": {n: runs[0][n] for n in names},
            "tolerances": {
                n: tolerance_for(base["kind"], n, [r[n] for r in runs if n in r]) for n in names
            },
        }
        out = HERE / "expected" / f"{path.stem}.json"
        out.write_text(json.dumps(expected, indent=2) + "\n")
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
