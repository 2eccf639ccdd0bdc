"""The ``ies`` verb of ``python -m engine``: the photometric summary and polar curves of an IES file.

``python -m engine ies FILE --json`` prints :func:`ies.summary` (``total_lumens`` by the
zonal-lumen method, ``rated_lumens``, the difference in %); ``--plot OUT.png`` draws the polar
curves of up to four planes (:func:`plot_polar`).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from ..contract import RigVerb
from . import ies as IES


def ies_summary(
    path: str | Path, tilt_deg: float = 0.0, plot_out: str | Path | None = None
) -> dict:
    """Read an IES LM-63 file; its photometric summary, and the polar plot if asked for.

    Parameters
    ----------
    path : str or Path
    tilt_deg : float
        The luminaire's installed tilt for the file's TILT factor (0 = as photometered).
    plot_out : str or Path, optional
        PNG of the polar curves.

    Returns
    -------
    dict
        :func:`ies.summary`, with ``plot`` when one was written.
    """
    data = IES.read_ies(path, tilt_deg=tilt_deg)
    out = IES.summary(data)
    if plot_out is not None:
        out["plot"] = str(plot_polar(data, plot_out))
    return out


def _plane_angles(d: IES.IESData) -> list[float]:
    """Up to four planes of the file's own horizontal angles (type C) or planes (A/B)."""
    pa = np.asarray(d.grid()[0], float)
    if d.photometric_type == 1:
        pa = pa[pa < 360.0 - 1e-6] if pa.size > 1 else pa
        want = [0.0, 90.0, 180.0, 270.0]
    else:
        want = [0.0, 45.0, -45.0, 90.0]
    picks = []
    for w in want:
        k = int(np.argmin(np.abs(pa - w)))
        if float(pa[k]) not in picks:
            picks.append(float(pa[k]))
    return picks


def plot_polar(d: IES.IESData, path: str | Path) -> Path:
    """Polar curves of a few planes, nadir (γ = 0) pointing down.

    Type C: the pairs of C-planes (C, C + 180°) for C = 0° and 90° (the one plane of a
    rotationally symmetric file), γ drawn to the right for C and to the left for C + 180°.
    Types A/B: up to four of the file's planes, the in-plane angle from −90° to 90°.
    """
    from ...plotting import pyplot, save_png

    plt = pyplot()
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("S")
    g = np.linspace(0.0, 180.0, 721)
    if d.photometric_type == 1:
        pairs = [0.0] if np.asarray(d.horizontal_angles).size == 1 else [0.0, 90.0]
        for c in pairs:
            right = d(g, np.full_like(g, c))
            left = d(g, np.full_like(g, c + 180.0))
            theta = np.radians(np.concatenate([-g[::-1], g]))
            ax.plot(theta, np.concatenate([left[::-1], right]), label=f"C {c:g}/{c + 180:g}")
    else:
        q = np.linspace(-90.0, 90.0, 361)
        for pl in _plane_angles(d):
            dirs = IES._pq_to_direction(d.photometric_type, np.full_like(q, pl), q)
            name = "V" if d.photometric_type == 2 else "H"
            ax.plot(np.radians(q), d.intensity(dirs), label=f"{name} = {pl:g}")
    kind = IES.TYPE_NAMES[d.photometric_type]
    title = d.keywords.get("LUMINAIRE") or d.keywords.get("TEST") or Path(d.source).name
    ax.set_title(f"{title[:60]}\ntype {kind}, cd (all factors applied)", fontsize=9)
    ax.legend(loc="upper right", fontsize=8, bbox_to_anchor=(1.12, 1.1))
    return save_png(fig, path)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="IES LM-63 file (any revision, 1986 to 2019)")
    p.add_argument("--json", dest="json", action="store_true", help="print the summary as JSON")
    p.add_argument("--plot", dest="plot_out", default=None, help="write the polar curves (PNG)")
    p.add_argument(
        "--tilt-deg",
        type=float,
        default=0.0,
        help="installed tilt of the luminaire for the file's TILT factor (default 0)",
    )
    p.add_argument("--progress", choices=("auto", "bar", "json", "none"), default="none")


def run(args: argparse.Namespace, progress) -> int:
    if not math.isfinite(args.tilt_deg):
        from ...errors import BadInput

        raise BadInput(f"--tilt-deg = {args.tilt_deg}: expected a finite angle in degrees")
    out = ies_summary(args.file, tilt_deg=args.tilt_deg, plot_out=args.plot_out)
    progress.done({k: out[k] for k in ("total_lumens", "rated_lumens")})
    if progress.mode == "json":
        return 0
    if args.json:
        print(json.dumps(out, indent=2, ensure_ascii=False))
    else:
        rated = out["rated_lumens"]
        print(f"{out['file']}: {out['version']}, type {out['photometric_type']}, {out['symmetry']}")
        print(f"total_lumens: {out['total_lumens']:.6g} lm ({out['total_lumens_method']})")
        if rated is None:
            print("rated_lumens: none (absolute photometry)")
        else:
            print(f"rated_lumens: {rated:.6g} lm (table {out['flux_vs_rated_percent']:+.3f} %)")
        if "plot" in out:
            print(f"plot: {out['plot']}")
    return 0


IES_VERB = RigVerb(
    name="ies",
    help="photometric summary, luminous flux and polar curves of an IES LM-63 file",
    description="Read an IES LM-63 file (1986, 1991, 1995, 2002, 2019; types A, B, C; every "
    "symmetry; TILT=NONE/INCLUDE/<file>) and report its data, its luminous flux integrated from "
    "the table (zonal-lumen method) against the rated lamp lumens; --plot draws polar curves.",
    add_arguments=add_arguments,
    run=run,
    api=ies_summary,
)
