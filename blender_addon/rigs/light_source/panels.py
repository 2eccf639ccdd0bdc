"""The "Light Source" panel (sidebar, Acquisition Lab tab): luminaire, setup, the rig tables,
the jobs and the light-field light. Greyed-out keys follow the schema's ``active_when``."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.types import Panel

from ....engine.rigs.light_source.presets import PRESETS
from ...rig_template import RigPanel, draw_jobs, draw_preset_buttons, draw_table, rig_group
from . import coverage

KIND = "light_source"
TABLE_ICONS = (
    ("filter", "MOD_LATTICE"),
    ("camera", "CAMERA_DATA"),
    ("simulation", "PHYSICS"),
    ("validation", "CHECKMARK"),
)
JOB_BUTTONS = (
    ("acqlab.light_source_simulate", "RENDER_STILL"),
    ("acqlab.light_source_reconstruct", "GRAPH"),
    ("acqlab.light_source_validate", "CHECKMARK"),
)


def is_eevee(scene) -> bool:
    return scene.render.engine.startswith("BLENDER_EEVEE")


def coverage_folder(group) -> str:
    """The model folder the coverage note reads: the one Import Light would take, else the
    folder of the last imported light."""
    folder = coverage.default_model_folder(group)
    if not folder and group.light_object is not None:
        folder = str(group.light_object.get("acqlab_model_dir", ""))
    return bpy.path.abspath(folder) if folder else ""


def draw_coverage(layout, group) -> None:
    """The light is clipped to the measured cone; its captured power fraction, where known."""
    col = layout.column(align=True)
    col.label(text=coverage.CONE_LABEL, icon="INFO")
    share = coverage.fraction_text(coverage.captured_power_fraction(coverage_folder(group)))
    if share:
        col.label(text=share)


def draw_import(layout, context, group) -> None:
    box = layout.box()
    box.label(text="Import", icon="IMPORT")
    col = box.column()
    col.prop(group, "model_dir")
    col.prop(group, "import_mode")
    col.prop(group, "far_field")
    col.prop(group, "strength")
    if is_eevee(context.scene):
        warn = box.column(align=True)
        warn.label(text="EEVEE ignores light node trees (no gobos):", icon="ERROR")
        warn.label(text="use Plain spots here, or render with Cycles")
        if group.import_mode == "gobo":
            warn.prop(group, "import_mode", text="Import as")
    draw_coverage(box, group)
    box.operator("acqlab.light_source_import", icon="LIGHT")
    box.operator("acqlab.light_source_import_ray_file", icon="LIGHT_AREA")
    if group.light_object is not None:
        box.label(text=group.light_object.name, icon="EMPTY_AXIS")
        row = box.row(align=True)
        row.operator("acqlab.light_source_far_field", text="Near Field").far = False
        row.operator("acqlab.light_source_far_field", text="Far Field").far = True


class VIEW3D_PT_acqlab_light_source(RigPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_light_source"
    bl_label = "Light Source"
    bl_order = 2
    acqlab_kind = KIND

    def draw(self, context):
        layout = self.layout
        group = rig_group(context, KIND)
        box = layout.box()
        box.label(text="Luminaire", icon="LIGHT_SPOT")
        draw_preset_buttons(box, PRESETS, "luminaire", "acqlab.light_source_preset")
        col = box.column()
        col.prop(group, "luminaire_collection")
        col.prop(group, "luminaire_frame")
        col.operator("acqlab.light_source_export_luminaire", icon="EXPORT")
        if group.luminaire_file:
            col.label(text=f"Exported: {Path(group.luminaire_file).name}", icon="FILE")
        draw_table(box, group.luminaire)
        box = layout.box()
        box.label(text="Setup", icon="MESH_PLANE")
        draw_preset_buttons(box, PRESETS, "setup", "acqlab.light_source_setup", "setup")
        draw_table(box, group.setup)
        for table, icon in TABLE_ICONS:
            box = layout.box()
            box.label(text=table.capitalize(), icon=icon)
            draw_table(box, getattr(group, table))
        draw_jobs(layout, group, JOB_BUTTONS)
        draw_import(layout, context, group)


CLASSES = (VIEW3D_PT_acqlab_light_source,)
