"""Operators of the gonio-BRDF rig: presets, the materials list (add / remove / move, lobes,
reflectance), Regions from Mesh, the jobs (Simulate, Fit, Validate) and Import."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty
from bpy.types import Operator

from ....engine.errors import BadInput
from ....engine.rigs.gonio_brdf.presets import PRESETS
from ...ops import job_operator, preset_operator, report_problems
from ...rig_bridge import stage_table
from ...rig_template import rig_group
from ...schema_props import prop_name
from . import staging

KIND = staging.KIND
PRESET_GROUPS = ("object", "camera", "light")
CSV_ITEM = "CSV"
# The 24 patches of the BabelColor Average chart, in chart order: the names of
# engine.rigs.gonio_brdf.colour_chart.patch_names() (which needs colour-science; the extension
# does not ship it, so they are listed here and a test checks that both agree).
PATCH_NAMES = (
    "dark skin", "light skin", "blue sky", "foliage", "blue flower", "bluish green",
    "orange", "purplish blue", "moderate red", "purple", "yellow green", "orange yellow",
    "blue", "green", "red", "yellow", "magenta", "cyan",
    "white 9.5 (.05 D)", "neutral 8 (.23 D)", "neutral 6.5 (.44 D)", "neutral 5 (.70 D)",
    "neutral 3.5 (1.05 D)", "black 2 (1.5 D)",
)  # fmt: skip
REFLECTANCE_ITEMS = [
    *(
        (f"colourchecker:{n}", n, f"ColorChecker patch {n!r} (BabelColor Average)")
        for n in PATCH_NAMES
    ),
    (CSV_ITEM, "CSV file…", "A spectral reflectance file: two columns nm, value"),
]


def _prepare_preset(context, preset) -> None:
    # an object preset replaces the picked mesh as the rig's object
    if preset.group == "object":
        rig_group(context, KIND).mesh_object = None


ACQLAB_OT_gonio_brdf_preset = preset_operator(
    KIND,
    "acqlab.gonio_brdf_preset",
    "Gonio BRDF Preset",
    "Set the object (with its materials), the camera or the light to a preset of thesis ch. 5",
    PRESETS,
    PRESET_GROUPS,
    prop_doc="Preset",
    message="set to {preset.label}",
    prepare=_prepare_preset,
)


def _active(group):
    mats = group.object.materials
    i = group.material_index
    return mats[i] if 0 <= i < len(mats) else None


class ACQLAB_OT_gonio_brdf_material_add(Operator):
    """Add a material (the schema's defaults) to the object's materials"""

    bl_idname = "acqlab.gonio_brdf_material_add"
    bl_label = "Add Material"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        group = rig_group(context, KIND)
        staging.add_material(group, f"material {len(group.object.materials) + 1}")
        return {"FINISHED"}


class ACQLAB_OT_gonio_brdf_material_remove(Operator):
    """Remove the active material from the object's materials"""

    bl_idname = "acqlab.gonio_brdf_material_remove"
    bl_label = "Remove Material"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _active(rig_group(context, KIND)) is not None

    def execute(self, context):
        group = rig_group(context, KIND)
        group.object.materials.remove(group.material_index)
        group.material_index = max(0, min(group.material_index, len(group.object.materials) - 1))
        return {"FINISHED"}


class ACQLAB_OT_gonio_brdf_material_move(Operator):
    """Move the active material up or down the list"""

    bl_idname = "acqlab.gonio_brdf_material_move"
    bl_label = "Move Material"
    bl_options = {"REGISTER", "UNDO"}

    direction: EnumProperty(
        name="Direction",
        description="Where to move the active material",
        items=[("UP", "Up", "One row up"), ("DOWN", "Down", "One row down")],
    )

    def execute(self, context):
        group = rig_group(context, KIND)
        i = group.material_index
        j = i - 1 if self.direction == "UP" else i + 1
        if not (0 <= i < len(group.object.materials) and 0 <= j < len(group.object.materials)):
            return {"CANCELLED"}
        group.object.materials.move(i, j)
        group.material_index = j
        return {"FINISHED"}


class ACQLAB_OT_gonio_brdf_lobe_add(Operator):
    """Add a Lafortune lobe to the active material (up to 3)"""

    bl_idname = "acqlab.gonio_brdf_lobe_add"
    bl_label = "Add Lobe"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        m = _active(rig_group(context, KIND))
        return m is not None and len(m.lobes) < 3

    def execute(self, context):
        m = _active(rig_group(context, KIND))
        lobe = m.lobes.add()
        # a forward lobe (pbrt's convention: Cx = Cy = −Cz mirrors), exponent 20
        values = {"cx": [-0.9] * 3, "cy": [-0.9] * 3, "cz": [0.9] * 3, "n": [20.0] * 3}
        stage_table(lobe, type(lobe).acqlab_fields, values)
        return {"FINISHED"}


class ACQLAB_OT_gonio_brdf_lobe_remove(Operator):
    """Remove a Lafortune lobe of the active material"""

    bl_idname = "acqlab.gonio_brdf_lobe_remove"
    bl_label = "Remove Lobe"
    bl_options = {"REGISTER", "UNDO"}

    index: IntProperty(name="Lobe", description="The lobe to remove", default=0, min=0)

    def execute(self, context):
        m = _active(rig_group(context, KIND))
        if m is None or self.index >= len(m.lobes):
            return {"CANCELLED"}
        m.lobes.remove(self.index)
        return {"FINISHED"}


class ACQLAB_OT_gonio_brdf_reflectance(Operator):
    """Set the active material's reflectance: a ColorChecker patch or a CSV file"""

    bl_idname = "acqlab.gonio_brdf_reflectance"
    bl_label = "Reflectance"
    bl_options = {"REGISTER", "UNDO"}
    bl_property = "reflectance"

    reflectance: EnumProperty(
        name="Reflectance",
        description="A ColorChecker patch (BabelColor Average) or a CSV file",
        items=REFLECTANCE_ITEMS,
    )
    filepath: StringProperty(
        name="CSV file",
        description="Spectral reflectance: two columns nm, value (relative to the rig file)",
        subtype="FILE_PATH",
        default="",
    )
    filter_glob: StringProperty(
        default="*.csv;*.txt", options={"HIDDEN"}, name="Filter", description="CSV files"
    )

    def invoke(self, context, event):
        if self.reflectance == CSV_ITEM and not self.filepath:
            context.window_manager.fileselect_add(self)
            return {"RUNNING_MODAL"}
        return self.execute(context)

    def execute(self, context):
        group = rig_group(context, KIND)
        m = _active(group)
        if m is None:
            self.report({"ERROR"}, "no material: add one first")
            return {"CANCELLED"}
        if self.reflectance == CSV_ITEM:
            if not self.filepath:
                self.report({"ERROR"}, "pick a CSV file")
                return {"CANCELLED"}
            path = Path(bpy.path.abspath(self.filepath)).resolve()
            root = staging.rig_root(group)
            try:
                text = str(path.relative_to(root)) if root is not None else str(path)
            except ValueError:
                text = str(path)
            value = "csv:" + text.replace("\\", "/")
        else:
            value = self.reflectance
        setattr(m, prop_name("reflectance"), value)
        return {"FINISHED"}


class ACQLAB_OT_gonio_brdf_regions_from_mesh(Operator):
    """List the picked mesh's vertex groups and face sets; add one material per region that
    has none yet"""

    bl_idname = "acqlab.gonio_brdf_regions_from_mesh"
    bl_label = "Regions from Mesh"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return rig_group(context, KIND).mesh_object is not None

    def execute(self, context):
        group = rig_group(context, KIND)
        try:
            regions, added = staging.regions_from_mesh(group)
        except BadInput as exc:
            return report_problems(self, exc)
        self.report(
            {"INFO"},
            f"{len(regions)} region(s): {', '.join(regions) or '—'}; "
            f"{len(added)} material(s) added",
        )
        return {"FINISHED"}


ACQLAB_OT_gonio_brdf_simulate = job_operator(
    KIND,
    "simulate",
    "acqlab.gonio_brdf_simulate",
    "Simulate",
    "Simulate the capture of the staged rig: chart and views (python -m engine simulate);\n"
    "    a picked mesh is exported first",
)
ACQLAB_OT_gonio_brdf_fit = job_operator(
    KIND,
    "fit",
    "acqlab.gonio_brdf_fit",
    "Fit",
    "Fit the SVBRDF of the last capture with the panel's [fit] settings (python -m engine fit)",
)
ACQLAB_OT_gonio_brdf_validate = job_operator(
    KIND,
    "validate",
    "acqlab.gonio_brdf_validate",
    "Validate",
    "Validate the fitted model against the truth and the held-out views "
    "(python -m engine validate)",
)


class ACQLAB_OT_gonio_brdf_import(Operator):
    """Import the fitted model: the atlas mesh, the weight images and the material (node group
    "Lafortune BRDF (fitted)", an approximation of the model with Blender BSDFs)"""

    bl_idname = "acqlab.gonio_brdf_import"
    bl_label = "Import"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(
        name="Model folder",
        description="Model folder to import (default: the panel's, else the last run's model/)",
        subtype="DIR_PATH",
        default="",
    )

    def execute(self, context):
        from . import build

        group = rig_group(context, KIND)
        folder = bpy.path.abspath(self.directory) if self.directory else staging.model_folder(group)
        if not folder or not (Path(folder) / "model.json").is_file():
            self.report({"ERROR"}, "no fitted model yet: press Simulate and Fit first")
            return {"CANCELLED"}
        try:
            obj = build.import_svbrdf(folder, context, name=group.rig_name or None)
        except BadInput as exc:
            return report_problems(self, exc)
        except (OSError, ValueError, KeyError) as exc:
            self.report({"ERROR"}, f"{folder}: cannot import ({exc})")
            return {"CANCELLED"}
        group.imported_object = obj
        rms = ", ".join(f"{r:.2f}" for r in obj.get("acqlab_fit_rel_rms", []))
        self.report({"INFO"}, f"imported {obj.name} (Blender fit rel. RMS per cluster: {rms})")
        return {"FINISHED"}


CLASSES = (
    ACQLAB_OT_gonio_brdf_preset,
    ACQLAB_OT_gonio_brdf_material_add,
    ACQLAB_OT_gonio_brdf_material_remove,
    ACQLAB_OT_gonio_brdf_material_move,
    ACQLAB_OT_gonio_brdf_lobe_add,
    ACQLAB_OT_gonio_brdf_lobe_remove,
    ACQLAB_OT_gonio_brdf_reflectance,
    ACQLAB_OT_gonio_brdf_regions_from_mesh,
    ACQLAB_OT_gonio_brdf_simulate,
    ACQLAB_OT_gonio_brdf_fit,
    ACQLAB_OT_gonio_brdf_validate,
    ACQLAB_OT_gonio_brdf_import,
)
