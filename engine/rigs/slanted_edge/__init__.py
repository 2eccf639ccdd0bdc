"""Slanted-edge rig: the MTF of a 3D laser range scanner from one scan of a slanted edge (ch. 4).

Stages (see ``engine/pipeline.py``): a capture is one range scan per frame (a series varies the
target or scanner between frames), stored as Stanford PLY range grids; fitting is the MTF
analysis of every scan (``mtf.py``), grouped per setting of the series into mean ± std;
validation compares against the independent truth: the analytic MTF in known-answer mode, the
true target geometry (edge angle, slant, planes) in every mode.
"""

from __future__ import annotations

from ..contract import RigKind
from .cli import MTF_VERB
from .figures import FIGURE_SPECS, scene_figures
from .presets import PRESETS
from .schema import SCHEMA
from .stages import (
    calibration,
    check_rig,
    fit,
    plan_frames,
    report,
    resize,
    simulate_frame,
    validate,
)

KIND = RigKind(
    name="slanted_edge",
    schema=SCHEMA,
    doc="MTF of a 3D range scanner from a scan of a slanted edge (thesis ch. 4).",
    label="Slanted Edge",
    check=check_rig,
    fit_tables=("analysis",),
    figures=scene_figures,
    figure_specs=FIGURE_SPECS,
    verbs=(MTF_VERB,),
    presets=PRESETS,
)

__all__ = [
    "KIND",
    "plan_frames",
    "calibration",
    "simulate_frame",
    "fit",
    "validate",
    "report",
    "resize",
]
