"""The ``mtf`` verb of ``python -m engine``: the analysis of a real scan file (no capture)."""

from __future__ import annotations

import argparse
import json

from ..contract import RigVerb
from .api import mtf
from .schema import SCHEMA


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scan", help="scan file (.ply or .npy)")
    p.add_argument("--json", dest="json_out", default=None, help="write the report as JSON here")
    p.add_argument("--plot", dest="plot_out", default=None, help="write the MTF plot (PNG) here")
    p.add_argument("--edge", choices=("auto", "vertical", "horizontal"), default="auto")
    p.add_argument(
        "--estimator",
        choices=SCHEMA["analysis"]["estimator"].choices,
        default="lsf",
        help="lsf (default, bias measured away) or the thesis' ratio of spectra",
    )
    p.add_argument("--bins-log2", type=int, default=0, help="2^n bins (0: automatic)")
    p.add_argument("--progress", choices=("auto", "bar", "json", "none"), default="none")


def run(args: argparse.Namespace, progress) -> int:
    if not 0 <= args.bins_log2 <= 16:
        from ...errors import BadInput

        raise BadInput(f"--bins-log2 = {args.bins_log2}: expected an integer in [0, 16]")
    report = mtf(
        args.scan,
        edge=args.edge,
        estimator=args.estimator,
        bins_log2=args.bins_log2,
        json_out=args.json_out,
        plot_out=args.plot_out,
    )
    progress.done({k: report[k] for k in ("mtf50_cyc_per_mm", "nyquist_cyc_per_mm")})
    if progress.mode != "json":
        keys = (
            "mtf50_cyc_per_mm",
            "mtf10_cyc_per_mm",
            "mtf_at_nyquist",
            "nyquist_cyc_per_mm",
            "sample_spacing_mm",
            "points_used",
            "bins",
            "edge_angle_deg",
            "slant_deg",
            "edge_direction",
            "estimator",
        )
        print(json.dumps({k: report.get(k) for k in keys}, indent=2))
        for w in report.get("warnings", []):
            print(f"warning: {w}")
    return 0


MTF_VERB = RigVerb(
    name="mtf",
    help="MTF of a 3D scanner from one scan of a slanted edge (PLY range grid or .npy)",
    description="Analyse one scan of a slanted edge (thesis ch. 4): PLY range grid (ASCII or "
    "binary), PLY point list with obj_info num_cols/num_rows, or .npy HxWx3 in mm with "
    "NaN holes. Prints the main figures; --json writes the full report.",
    add_arguments=add_arguments,
    run=run,
    api=mtf,
)
