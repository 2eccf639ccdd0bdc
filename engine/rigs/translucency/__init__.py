"""Laser translucency rig: the hierarchical BSSRDF from laser impulse responses (thesis ch. 7).

A capture is one frame per laser spot — the spot's impulse response, path traced in the
object's own (heterogeneous) volume, imaged by every camera through an HDR camera with speckle
— plus the registration images. The fit finds each spot, resamples the images to the vertices
(columns of the throughput factor matrix F) and the texels around the spot, and builds the
measured hierarchical model (global F interpolated, 7×7 local kernels, modulation texture,
§7.5–7.7); validation relights it under two held-out lights (a slide projector's shadow edge,
a back light) against the path-traced truth, beside a best-fit homogeneous dipole
(docs/translucency.md).

The foundation's modules (``transport``, ``capture``, ``measured``, ``relight`` ...) are
imported only where a stage uses them.
"""

from __future__ import annotations

from ..contract import RigKind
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
    name="translucency",
    schema=SCHEMA,
    doc="Laser translucency: a hierarchical BSSRDF from laser impulse responses (thesis ch. 7).",
    label="Laser Translucency",
    check=check_rig,
    fit_tables=("fit", "validation"),
    figures=scene_figures,
    figure_specs=FIGURE_SPECS,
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
