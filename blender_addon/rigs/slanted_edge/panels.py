"""Panels of the slanted-edge rig (sidebar, Acquisition Lab tab): rig, target, scanner,
post-processing and analysis, series, results, plots. Which keys are greyed out follows the
schema's ``active_when`` (:func:`...rig_template.draw_table`)."""

from __future__ import annotations

import math

from bpy.types import Panel

from ....engine.presets import in_group
from ....engine.rigs.slanted_edge.presets import PRESETS
from ...rig_template import (
    RigPanel,
    draw_preset_buttons,
    draw_rig_head,
    draw_table,
    rig_group,
)

KIND = "slanted_edge"
PARENT = "VIEW3D_PT_acqlab_slanted_edge"
JOB_BUTTONS = (
    ("acqlab.slanted_edge_simulate", "RENDER_STILL"),
    ("acqlab.slanted_edge_analyse", "GRAPH"),
)


class _Panel(RigPanel):
    acqlab_kind = KIND


class _SubPanel(_Panel):
    """A sub-panel of the Slanted Edge panel."""

    bl_parent_id = PARENT


class _ClosedSubPanel(_SubPanel):
    """A sub-panel of the Slanted Edge panel, closed at first."""

    bl_options = {"DEFAULT_CLOSED"}


class VIEW3D_PT_acqlab_slanted_edge(_Panel, Panel):
    bl_idname = PARENT
    bl_label = "Slanted Edge"
    bl_order = 1

    def draw(self, context):
        draw_rig_head(
            self.layout, context, KIND, JOB_BUTTONS, [("acqlab.slanted_edge_import", "IMPORT")]
        )


class VIEW3D_PT_acqlab_slanted_edge_target(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_slanted_edge_target"
    bl_label = "Target"

    def draw(self, context):
        group = rig_group(context, KIND)
        target = group.target
        layout = self.layout
        row = layout.row(align=True)
        row.label(text="Edge angle")
        for preset in in_group(PRESETS, "edge_angle"):
            angle = preset.values["target"]["edge_angle_deg"]
            op = row.operator(
                "acqlab.slanted_edge_edge_angle",
                text=preset.label,
                depress=abs(target.edge_angle_deg - angle) < 1e-4,
            )
            op.angle_deg = angle
        layout.row().prop(target, "orientation", expand=True)
        draw_table(
            layout,
            target,
            [
                "edge_angle_deg",
                "slant_deg",
                "edge_length_mm",
                "face_width_mm",
                "distance_mm",
                "albedo",
            ],
        )
        box = layout.box()
        box.label(text="Placement (follows the target object)", icon="OBJECT_ORIGIN")
        draw_table(box, target, ["offset_x_mm", "offset_y_mm", "yaw_deg"])
        col = layout.column()
        col.prop(group, "target_object")
        col.prop(group, "scanner_object")
        text = "Update Target" if group.target_object is not None else "Create Target"
        layout.operator("acqlab.slanted_edge_create_target", text=text, icon="MESH_DATA")


class VIEW3D_PT_acqlab_slanted_edge_scanner(_ClosedSubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_slanted_edge_scanner"
    bl_label = "Scanner"

    def draw(self, context):
        group = rig_group(context, KIND)
        scanner = group.scanner
        layout = self.layout
        draw_preset_buttons(
            layout, PRESETS, "scanner", "acqlab.slanted_edge_preset", label="Preset"
        )
        layout.row().prop(scanner, "mode", expand=True)
        draw_table(layout, scanner, exclude=("mode",))
        box = layout.box()
        box.label(text="Known answer (Gaussian PSF)", icon="MOD_SMOOTH")
        draw_table(box, group.known_answer)


class VIEW3D_PT_acqlab_slanted_edge_analysis(_ClosedSubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_slanted_edge_analysis"
    bl_label = "Post-processing and Analysis"

    def draw(self, context):
        group = rig_group(context, KIND)
        layout = self.layout
        layout.label(text="Post-processing", icon="MODIFIER")
        draw_table(layout, group.postprocess)
        layout.label(text="Analysis", icon="GRAPH")
        draw_table(layout, group.analysis)


class VIEW3D_PT_acqlab_slanted_edge_series(_ClosedSubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_slanted_edge_series"
    bl_label = "Series"

    def draw(self, context):
        series = rig_group(context, KIND).series
        layout = self.layout
        layout.row().prop(series, "type", expand=True)
        draw_table(layout, series, exclude=("type",))


def _fmt(value: float, unit: str = "") -> str:
    if not math.isfinite(value):
        return "—"
    return f"{value:.4g}{(' ' + unit) if unit else ''}"


class VIEW3D_PT_acqlab_slanted_edge_results(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_slanted_edge_results"
    bl_label = "Results"

    def draw(self, context):
        group = rig_group(context, KIND)
        res = group.results
        layout = self.layout
        if not res.has_results:
            layout.label(text="Simulate and Analyse, then Import", icon="INFO")
            layout.prop(group, "import_all_scans")
            return
        grid = layout.grid_flow(columns=2, even_columns=False, align=True)
        rows = [
            ("MTF50", _fmt(res.mtf50_cyc_per_mm, "cycles/mm")),
            ("MTF10", _fmt(res.mtf10_cyc_per_mm, "cycles/mm")),
            ("MTF at Nyquist", _fmt(res.mtf_at_nyquist)),
            ("Nyquist", _fmt(res.nyquist_cyc_per_mm, "cycles/mm")),
            ("Point spacing", _fmt(res.sample_spacing_mm, "mm")),
            ("Points used", str(res.points_used)),
            ("Scans", str(res.scans)),
            ("Estimator", res.estimator or "—"),
        ]
        for name, value in rows:
            grid.label(text=name)
            grid.label(text=value)
        if res.scan_objects:
            layout.label(text=f"Mesh: {res.scan_objects}", icon="MESH_GRID")
        layout.prop(group, "import_all_scans")


class VIEW3D_PT_acqlab_slanted_edge_plots(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_slanted_edge_plots"
    bl_label = "Plots"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and len(rig_group(context, KIND).results.plots) > 0

    def draw(self, context):
        layout = self.layout
        for item in rig_group(context, KIND).results.plots:
            box = layout.box()
            row = box.row()
            row.label(text=item.name.replace("_", " ").capitalize(), icon="IMAGE_DATA")
            if item.image is None:
                row.label(text="(image removed)")
                continue
            op = row.operator("acqlab.show_image", text="", icon="ZOOM_IN")
            op.image_name = item.image.name
            preview = item.image.preview
            if preview is not None:
                box.template_icon(icon_value=preview.icon_id, scale=10.0)


CLASSES = (
    VIEW3D_PT_acqlab_slanted_edge,
    VIEW3D_PT_acqlab_slanted_edge_target,
    VIEW3D_PT_acqlab_slanted_edge_scanner,
    VIEW3D_PT_acqlab_slanted_edge_analysis,
    VIEW3D_PT_acqlab_slanted_edge_series,
    VIEW3D_PT_acqlab_slanted_edge_results,
    VIEW3D_PT_acqlab_slanted_edge_plots,
)
