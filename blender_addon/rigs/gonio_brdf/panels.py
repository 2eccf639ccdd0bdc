"""The "Gonio BRDF" panel (sidebar, Acquisition Lab tab): the object (a picked mesh or a
preset), its materials (a list over the staged ``[[object.materials]]``), the light, camera,
views, chart, fit and validation tables, the jobs and Import. Greyed-out keys follow the
schema's ``active_when`` (for a material's keys: its own gloss model)."""

from __future__ import annotations

from bpy.types import Panel, UIList

from ....engine.rigs.gonio_brdf.presets import PRESETS
from ...rig_template import (
    RigPanel,
    draw_preset_buttons,
    draw_rig_head,
    draw_table,
    property_column,
    rig_group,
)
from ...schema_props import prop_name

KIND = "gonio_brdf"
PARENT = "VIEW3D_PT_acqlab_gonio_brdf"
LIST_ID = "ACQLAB_UL_gonio_brdf_materials"
JOB_BUTTONS = (
    ("acqlab.gonio_brdf_simulate", "RENDER_STILL"),
    ("acqlab.gonio_brdf_fit", "GRAPH"),
    ("acqlab.gonio_brdf_validate", "CHECKMARK"),
)
TABLES = (
    ("light", "LIGHT", "light"),
    ("camera", "CAMERA_DATA", "camera"),
    ("views", "VIEW_CAMERA", None),
    ("chart", "COLOR", None),
    ("fit", "GRAPH", None),
    ("validation", "CHECKMARK", None),
)


def item_active(item, key: str) -> bool:
    """Whether a material uses ``key``: its ``active_when`` names keys of the material."""
    f = type(item).acqlab_fields[key]
    for path, allowed in f.active_when or ():
        if "." not in path and getattr(item, prop_name(path)) not in allowed:
            return False
    return True


def draw_item_fields(layout, item, keys) -> None:
    col = property_column(layout)
    for key in keys:
        row = col.row()
        row.active = item_active(item, key)
        row.prop(item, prop_name(key))


class ACQLAB_UL_gonio_brdf_materials(UIList):
    """The object's materials: name, region and gloss model."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.prop(item, prop_name("name"), text="", emboss=False, icon="MATERIAL")
        row.label(text=getattr(item, prop_name("region")) or "(blend only)")
        row.label(text=getattr(item, prop_name("gloss_model")))


class _Panel(RigPanel):
    acqlab_kind = KIND


class _SubPanel(_Panel):
    bl_parent_id = PARENT


class VIEW3D_PT_acqlab_gonio_brdf(_Panel, Panel):
    bl_idname = PARENT
    bl_label = "Gonio BRDF"
    bl_order = 3

    def draw(self, context):
        group = draw_rig_head(
            self.layout, context, KIND, JOB_BUTTONS, [("acqlab.gonio_brdf_import", "IMPORT")]
        )
        layout = self.layout
        col = layout.column()
        col.prop(group, "model_dir")
        if group.imported_object is not None:
            col.label(text=f"Imported: {group.imported_object.name}", icon="OBJECT_DATA")


class VIEW3D_PT_acqlab_gonio_brdf_object(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_gonio_brdf_object"
    bl_label = "Object"

    def draw(self, context):
        group = rig_group(context, KIND)
        obj = group.object
        layout = self.layout
        draw_preset_buttons(layout, PRESETS, "object", "acqlab.gonio_brdf_preset", label="Preset")
        box = layout.box()
        box.label(text="Or a mesh of this scene", icon="MESH_DATA")
        box.prop(group, "mesh_object")
        row = box.row()
        row.enabled = group.mesh_object is not None
        row.operator("acqlab.gonio_brdf_regions_from_mesh", icon="GROUP_VERTEX")
        if group.mesh_object is not None and getattr(obj, prop_name("preset")) != "mesh":
            box.label(text="Object is a preset: the mesh is not used", icon="INFO")
        if group.exported_mesh:
            box.label(text=f"Exported: {group.exported_mesh}", icon="FILE")
        draw_table(layout, obj, exclude=("materials",))


class VIEW3D_PT_acqlab_gonio_brdf_materials(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_gonio_brdf_materials"
    bl_label = "Materials"

    def draw(self, context):
        group = rig_group(context, KIND)
        layout = self.layout
        row = layout.row()
        row.template_list(LIST_ID, "", group.object, "materials", group, "material_index", rows=4)
        side = row.column(align=True)
        side.operator("acqlab.gonio_brdf_material_add", text="", icon="ADD")
        side.operator("acqlab.gonio_brdf_material_remove", text="", icon="REMOVE")
        side.separator()
        side.operator("acqlab.gonio_brdf_material_move", text="", icon="TRIA_UP").direction = "UP"
        down = side.operator("acqlab.gonio_brdf_material_move", text="", icon="TRIA_DOWN")
        down.direction = "DOWN"
        mats = group.object.materials
        if not 0 <= group.material_index < len(mats):
            layout.label(text="No material: add one, or Regions from Mesh", icon="INFO")
            return
        m = mats[group.material_index]
        draw_item_fields(layout, m, ("name", "region", "gloss_model"))
        row = layout.row(align=True)
        row.active = item_active(m, "reflectance")
        row.prop(m, prop_name("reflectance"))
        row.operator_menu_enum(
            "acqlab.gonio_brdf_reflectance", "reflectance", text="", icon="COLOR"
        )
        draw_item_fields(layout, m, ("roughness", "specular", "kd"))
        if item_active(m, "lobes"):
            box = layout.box()
            head = box.row()
            head.label(text=f"Lafortune lobes ({len(m.lobes)})", icon="LIGHT_SUN")
            head.operator("acqlab.gonio_brdf_lobe_add", text="", icon="ADD")
            for i, lobe in enumerate(m.lobes):
                sub = box.box()
                r = sub.row()
                r.label(text=f"Lobe {i + 1}")
                r.operator("acqlab.gonio_brdf_lobe_remove", text="", icon="X").index = i
                draw_table(sub, lobe)
        draw_item_fields(layout, m, ("blend_with",))


class VIEW3D_PT_acqlab_gonio_brdf_tables(_SubPanel, Panel):
    bl_idname = "VIEW3D_PT_acqlab_gonio_brdf_tables"
    bl_label = "Light, Camera, Views, Fit"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        group = rig_group(context, KIND)
        layout = self.layout
        for table, icon, presets in TABLES:
            box = layout.box()
            box.label(text=table.capitalize(), icon=icon)
            if presets:
                draw_preset_buttons(box, PRESETS, presets, "acqlab.gonio_brdf_preset")
            draw_table(box, getattr(group, table))


CLASSES = (
    ACQLAB_UL_gonio_brdf_materials,
    VIEW3D_PT_acqlab_gonio_brdf,
    VIEW3D_PT_acqlab_gonio_brdf_object,
    VIEW3D_PT_acqlab_gonio_brdf_materials,
    VIEW3D_PT_acqlab_gonio_brdf_tables,
)
