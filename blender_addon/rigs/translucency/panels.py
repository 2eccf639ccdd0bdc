"""The "Laser Translucency" panel (sidebar, Acquisition Lab tab): the jobs, Import, Relight and
live relight; sub-panels for the object (a preset or a picked mesh), the medium (Jensen
presets, custom coefficients at the three lasers, veins, crack, shell), the laser projector,
the camera views, and the fit and validation. Every rig key is drawn from the generated schema
properties (:func:`...rig_template.draw_table`), greyed out where the schema's ``active_when``
says the staged rig does not use it."""

from __future__ import annotations

from bpy.types import Panel

from ....engine.presets import in_group
from ....engine.rigs.translucency.dipole import JENSEN_MEDIA
from ....engine.rigs.translucency.presets import PRESETS
from ... import jobs
from ...rig_template import (
    RigPanel,
    draw_rig_head,
    draw_table,
    rig_group,
)
from ...schema_props import prop_name
from . import build, ops, staging

KIND = "translucency"
PARENT = "VIEW3D_PT_acqlab_translucency"
PRESET_OP = "acqlab.translucency_preset"
JOB_BUTTONS = (
    ("acqlab.translucency_simulate", "RENDER_STILL"),
    ("acqlab.translucency_fit", "GRAPH"),
    ("acqlab.translucency_validate", "CHECKMARK"),
)
LASERS_NM = "635 / 532 / 476 nm"
# Keys drawn together (title, keys); keys of a table not listed here are drawn after them, so
# a key the schema gains still shows.
_GEOMETRY = ("views", "width_px", "height_px", "fov_deg", "distance_mm")
_ORBIT = ("elevation_min_deg", "elevation_max_deg", "supersample")
_HDR = ("noise", "full_well_e", "read_noise_e", "bit_depth", "exposures", "exposure_ratio")
CAMERA_GROUPS = (
    ("", _GEOMETRY + _ORBIT),
    ("HDR camera", _HDR),
    ("Laser speckle", ("speckle_contrast", "speckle_grain_px")),
)
MEDIUM_GROUPS = (
    ("", ("preset", "sigma_s_prime_per_mm", "sigma_a_per_mm", "eta")),
    ("Structure", ("shell_mm", "voxel_mm")),
)


def draw_groups(layout, table_group, groups) -> None:
    """A table's keys in titled groups (a box each; untitled: straight in ``layout``), then the
    keys no group names."""
    fields = type(table_group).acqlab_fields
    listed = set()
    for title, keys in groups:
        keys = [k for k in keys if k in fields]
        listed.update(keys)
        if not keys:
            continue
        where = layout
        if title:
            where = layout.box()
            where.label(text=title)
        draw_table(where, table_group, keys)
    rest = [k for k in fields if k not in listed]
    if rest:
        draw_table(layout, table_group, rest)


def draw_preset_grid(layout, group: str, columns: int = 2):
    """One button per preset of ``group`` in a grid (labels too long for one row)."""
    grid = layout.grid_flow(row_major=True, columns=columns, even_columns=True, align=True)
    for preset in in_group(PRESETS, group):
        grid.operator(PRESET_OP, text=preset.label).preset = preset.name
    return grid


def jensen_line(name: str) -> str:
    m = JENSEN_MEDIA.get(name)
    if m is None:
        return ""
    sp = " / ".join(f"{x:g}" for x in m["sigma_s_prime"])
    sa = " / ".join(f"{x:g}" for x in m["sigma_a"])
    return f"σs′ {sp}, σa {sa} per mm, η {m['eta']:g}"


class _Panel(RigPanel):
    acqlab_kind = KIND


class _SubPanel(_Panel):
    bl_parent_id = PARENT


class VIEW3D_PT_acqlab_translucency(_Panel, Panel):
    bl_idname = PARENT
    bl_label = "Laser Translucency"
    bl_order = 4

    def draw(self, context):
        group = draw_rig_head(self.layout, context, KIND, JOB_BUTTONS)
        layout = self.layout
        job = context.window_manager.acqlab_job
        if jobs.is_running():
            box = layout.box()
            box.label(text=job.title or "Job", icon="SORTTIME")
            box.progress(factor=job.fraction, type="BAR", text=job.message or job.stage)
            box.operator("acqlab.cancel_job", icon="CANCEL")
        box = layout.box()
        box.label(text="Model", icon="IMPORT")
        box.prop(group, "model_dir")
        box.operator("acqlab.translucency_import", text="Import", icon="IMPORT")
        if group.imported_object is not None:
            box.label(text=f"Imported: {group.imported_object.name}", icon="OBJECT_DATA")
        for line in group.validation_summary.splitlines():
            box.label(text=line, icon="CHECKMARK")
        box = layout.box()
        box.label(text="Relight (the scene's point, sun and spot lights)", icon="LIGHT")
        row = box.row(align=True)
        row.operator("acqlab.translucency_relight", icon="FILE_REFRESH")
        live = ops.is_live()
        row.operator(
            "acqlab.translucency_live",
            text="Live Relight: On" if live else "Live Relight: Off",
            icon="PAUSE" if live else "PLAY",
            depress=live,
        )
        obj = context.active_object
        if obj is not None and obj.get("acqlab_materials"):
            current = obj.get("acqlab_output", "MODEL")
            row = box.row(align=True)
            for value, text in (
                ("MODEL", "Hierarchical BSSRDF"),
                ("PRINCIPLED_SSS", "Principled SSS"),
            ):
                op = row.operator("acqlab.translucency_output", text=text, depress=current == value)
                op.output = value
        elif build.translucency_objects(context.scene):
            box.label(text="Select an imported object to switch its material", icon="INFO")


class VIEW3D_PT_acqlab_translucency_object(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_translucency_object"
    bl_label = "Object"

    def draw(self, context):
        group = rig_group(context, KIND)
        obj = group.object
        layout = self.layout
        draw_preset_grid(layout, "object")
        box = layout.box()
        box.label(text="Or a mesh of this scene (closed, 2-manifold)", icon="MESH_DATA")
        box.prop(group, "mesh_object")
        row = box.row()
        row.enabled = group.mesh_object is not None
        row.operator("acqlab.translucency_check_mesh", icon="CHECKMARK")
        if group.mesh_object is not None and getattr(obj, prop_name("preset")) != "mesh":
            box.label(text="Object is a preset: the mesh is not used", icon="INFO")
        if group.mesh_report:
            failed = not group.mesh_report.startswith(staging.REPORT_OK)
            sub = box.column()
            sub.alert = failed
            sub.label(text=group.mesh_report, icon="ERROR" if failed else "CHECKMARK")
        if group.exported_mesh:
            box.label(text=f"Exported: {group.exported_mesh}", icon="FILE")
        draw_table(layout, obj)


class VIEW3D_PT_acqlab_translucency_medium(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_translucency_medium"
    bl_label = "Medium"

    def draw(self, context):
        group = rig_group(context, KIND)
        medium = group.medium
        layout = self.layout
        layout.label(text="Jensen et al. 2001")
        draw_preset_grid(layout, "medium", columns=3)
        preset = getattr(medium, prop_name("preset"))
        line = jensen_line(preset)
        if line:
            layout.label(text=f"{preset.replace('_', ' ')} at {LASERS_NM}:", icon="INFO")
            layout.label(text=line)
        else:
            layout.label(text=f"Custom coefficients at {LASERS_NM}:", icon="INFO")
        draw_groups(layout, medium, MEDIUM_GROUPS)
        box = layout.box()
        box.label(text="Heterogeneity (veins)", icon="MOD_NOISE")
        draw_table(box, group.veins)
        box = layout.box()
        box.label(text="Crack", icon="MOD_EDGESPLIT")
        draw_table(box, group.crack)


class VIEW3D_PT_acqlab_translucency_laser(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_translucency_laser"
    bl_label = "Laser Projector"

    def draw(self, context):
        group = rig_group(context, KIND)
        laser = group.laser
        layout = self.layout
        n = laser.turntable_positions
        layout.label(
            text=f"Turntable: {n} position{'s' if n != 1 else ''}, every {360.0 / n:.4g}°",
            icon="LIGHT_SPOT",
        )
        draw_table(layout, laser)


class VIEW3D_PT_acqlab_translucency_camera(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_translucency_camera"
    bl_label = "Camera Views"

    def draw(self, context):
        draw_groups(self.layout, rig_group(context, KIND).camera, CAMERA_GROUPS)


class VIEW3D_PT_acqlab_translucency_fit(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_translucency_fit"
    bl_label = "Fit and Validation"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        group = rig_group(context, KIND)
        layout = self.layout
        layout.label(text="Fit takes both from the panel (no new capture)", icon="INFO")
        layout.label(text="Validate uses the values of the last Fit")
        for table, icon in (("fit", "GRAPH"), ("validation", "CHECKMARK")):
            box = layout.box()
            box.label(text=table.capitalize(), icon=icon)
            draw_table(box, getattr(group, table))


CLASSES = (
    VIEW3D_PT_acqlab_translucency,
    VIEW3D_PT_acqlab_translucency_object,
    VIEW3D_PT_acqlab_translucency_medium,
    VIEW3D_PT_acqlab_translucency_laser,
    VIEW3D_PT_acqlab_translucency_camera,
    VIEW3D_PT_acqlab_translucency_fit,
)
