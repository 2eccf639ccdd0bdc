"""Gonio-BRDF rig: colour-managed HDR imaging and a spatially varying Lafortune BRDF (ch. 5).

A capture is a colour-chart series and, per view (a camera and a point-light position), an
exposure series of the object rendered spectrally by Mitsuba through the camera's spectral
sensitivities; the fit characterises the camera on the chart (float paths and an ArgyllCMS
ICC profile), merges every view in CIE XYZ (eq. 5.1-5.2), resamples the views onto the
object's texture atlas and fits basis Lafortune BRDFs with per-texel weights (Lensch et al.
2003); validation compares against the spectral truth (docs/gonio-brdf.md).
"""

from __future__ import annotations

from ..contract import RigKind
from .figures import FIGURE_SPECS, scene_figures
from .hdr_cli import HDR_VERB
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
    name="gonio_brdf",
    schema=SCHEMA,
    doc="Colour-managed HDR imaging and a spatially varying Lafortune BRDF (thesis ch. 5).",
    label="Gonio BRDF",
    check=check_rig,
    fit_tables=("fit", "validation"),
    figures=scene_figures,
    figure_specs=FIGURE_SPECS,
    verbs=(HDR_VERB,),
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
