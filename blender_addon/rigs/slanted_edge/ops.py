"""Operators of the slanted-edge rig: target object, presets, jobs, import."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import FloatProperty, StringProperty
from bpy.types import Operator

from ....engine.errors import BadInput
from ....engine.rigs.slanted_edge.presets import PRESETS
from ...ops import job_operator, preset_operator, report_problems
from ...rig_template import rig_group
from . import build

KIND = build.KIND


class ACQLAB_OT_slanted_edge_create_target(Operator):
    """Make or update the target mesh (and the scanner empty) from the [target] values"""

    bl_idname = "acqlab.slanted_edge_create_target"
    bl_label = "Create Target"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        group = rig_group(context, KIND)
        obj = build.create_target(context, group)
        self.report({"INFO"}, f"target {obj.name!r} placed at {group.target.distance_mm:g} mm")
        return {"FINISHED"}


class ACQLAB_OT_slanted_edge_edge_angle(Operator):
    """Set the target's edge angle to a preset of the thesis (80°, 90° or 100°)"""

    bl_idname = "acqlab.slanted_edge_edge_angle"
    bl_label = "Edge Angle Preset"
    bl_options = {"REGISTER", "UNDO"}

    angle_deg: FloatProperty(
        name="Edge angle (°)",
        description="Interior angle of the edge",
        default=90.0,
        min=60.0,
        max=150.0,
    )

    def execute(self, context):
        rig_group(context, KIND).target.edge_angle_deg = self.angle_deg
        return {"FINISHED"}


ACQLAB_OT_slanted_edge_preset = preset_operator(
    KIND,
    "acqlab.slanted_edge_preset",
    "Scanner Preset",
    "Set the scanner to a preset resembling a Minolta VI-910 or VI-700 (thesis table 4.1)",
    PRESETS,
    ("scanner",),
    prop_doc="Scanner preset",
    message="scanner set to {preset.label}",
)
ACQLAB_OT_slanted_edge_simulate = job_operator(
    KIND,
    "simulate",
    "acqlab.slanted_edge_simulate",
    "Simulate",
    "Simulate a capture of the staged rig (python -m engine simulate)",
)
ACQLAB_OT_slanted_edge_analyse = job_operator(
    KIND,
    "fit",
    "acqlab.slanted_edge_analyse",
    "Analyse",
    "Fit the MTF of the last simulated capture with the panel's [analysis] settings\n"
    "    (python -m engine fit)",
)


class ACQLAB_OT_slanted_edge_import(Operator):
    """Import the analysed scan as a mesh, the plots as images and the MTF figures"""

    bl_idname = "acqlab.slanted_edge_import"
    bl_label = "Import"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(
        name="Model folder",
        description="Model folder to import (default: the last run's model/)",
        subtype="DIR_PATH",
        default="",
    )

    def execute(self, context):
        group = rig_group(context, KIND)
        folder = self.directory or (str(Path(group.run_dir) / "model") if group.run_dir else "")
        if not folder:
            self.report({"ERROR"}, "nothing to import yet: press Simulate and Analyse first")
            return {"CANCELLED"}
        try:
            text = build.import_results(context.scene, bpy.path.abspath(folder), meshes=True)
        except BadInput as exc:
            return report_problems(self, exc)
        except (OSError, ValueError, KeyError) as exc:
            self.report({"ERROR"}, f"{folder}: cannot import ({exc})")
            return {"CANCELLED"}
        self.report({"INFO"}, text)
        return {"FINISHED"}


CLASSES = (
    ACQLAB_OT_slanted_edge_create_target,
    ACQLAB_OT_slanted_edge_edge_angle,
    ACQLAB_OT_slanted_edge_preset,
    ACQLAB_OT_slanted_edge_simulate,
    ACQLAB_OT_slanted_edge_analyse,
    ACQLAB_OT_slanted_edge_import,
)
