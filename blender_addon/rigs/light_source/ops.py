"""Operators of the light-source rig: luminaire export and presets, table 6.2 setups, the jobs
(Simulate, Reconstruct, Validate) and the light-field light (Import Light, Near / Far Field)."""

from __future__ import annotations

import json
from pathlib import Path

import bpy
from bpy.props import BoolProperty, StringProperty
from bpy.types import Operator

from ....engine.errors import BadInput
from ....engine.rigs.light_source.presets import PRESETS
from ...ops import job_operator, preset_operator, report_problems
from ...props import output_root
from ...rig_template import rig_group
from ...schema_props import prop_name
from . import build_light, build_luminaire, coverage

KIND = "light_source"
LUMINAIRE_GROUPS = ("luminaire", "known_answer_luminaire")


def run_folder(context) -> Path:
    group = rig_group(context, KIND)
    if group.run_dir:
        return Path(group.run_dir)
    return output_root(context.scene.acqlab) / "light_source"


class ACQLAB_OT_light_source_export_luminaire(Operator):
    """Export the luminaire collection (or the active object) to a luminaire file (JSON, mm)"""

    bl_idname = "acqlab.light_source_export_luminaire"
    bl_label = "Export Luminaire"
    bl_options = {"REGISTER"}

    filepath: StringProperty(
        name="File",
        description="Where to write (default: luminaire.json in the run folder)",
        subtype="FILE_PATH",
        default="",
    )

    def execute(self, context):
        group = rig_group(context, KIND)
        name, objects = build_luminaire.luminaire_objects(context, group)
        try:
            desc = build_luminaire.luminaire_description(
                name, objects, group.luminaire_frame, context.evaluated_depsgraph_get()
            )
        except BadInput as exc:
            return report_problems(self, exc)
        path = (
            Path(bpy.path.abspath(self.filepath))
            if self.filepath
            else (run_folder(context) / "luminaire.json")
        )
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(desc, indent=1))
        except OSError as exc:
            self.report({"ERROR"}, f"{path}: cannot write ({exc})")
            return {"CANCELLED"}
        group.luminaire_file = str(path)
        setattr(group.luminaire, prop_name("source"), "file")
        setattr(group.luminaire, prop_name("file"), str(path))
        self.report(
            {"INFO"},
            f"luminaire {name!r}: {len(desc['shapes'])} shape(s), "
            f"{len(desc['points'])} point(s) → {path}",
        )
        return {"FINISHED"}


def _preview(context, preset) -> None:
    build_luminaire.preset_preview(context, preset.name, preset.label)


ACQLAB_OT_light_source_preset = preset_operator(
    KIND,
    "acqlab.light_source_preset",
    "Luminaire Preset",
    "Use a built-in luminaire and make preview objects of it",
    PRESETS,
    LUMINAIRE_GROUPS,
    prop_doc="Built-in luminaire",
    message="luminaire preset {preset.label}",
    prepare=_preview,
)
ACQLAB_OT_light_source_setup = preset_operator(
    KIND,
    "acqlab.light_source_setup",
    "Setup Preset",
    "Set the acquisition geometry to a setup of the thesis (table 6.2)",
    PRESETS,
    ("setup",),
    prop="setup",
    prop_label="Setup",
    prop_doc="Geometry preset",
    message="setup {preset.name}",
)
ACQLAB_OT_light_source_simulate = job_operator(
    KIND,
    "simulate",
    "acqlab.light_source_simulate",
    "Simulate",
    "Simulate the filtered captures of the staged rig (python -m engine simulate)",
)
ACQLAB_OT_light_source_reconstruct = job_operator(
    KIND,
    "fit",
    "acqlab.light_source_reconstruct",
    "Reconstruct",
    "Reconstruct the light field of the last capture (python -m engine fit)",
)
ACQLAB_OT_light_source_validate = job_operator(
    KIND,
    "validate",
    "acqlab.light_source_validate",
    "Validate",
    "Compare the reconstructed light field and its far field with ground-truth renders of\n"
    "    the luminaire (python -m engine validate); Reconstruct first",
)


#: what a model folder that cannot be built into a light raises, besides BadInput
IMPORT_ERRORS = (OSError, RuntimeError, ValueError, KeyError, TypeError)


def _import_group_light(context, group, model_dir: str, **extra):
    """The model folder as the rig's light-field light, with the panel's import settings;
    recorded as the rig's light object."""
    empty = build_light.import_light(
        context,
        model_dir,
        mode=group.import_mode,
        far_field=group.far_field,
        strength=group.strength,
        **extra,
    )
    group.light_object = empty
    return empty


class ACQLAB_OT_light_source_import(Operator):
    """Import a light-source model as a light-field light (textured spot lights). It is lit only
    inside the measured cone: the spots carry only the light that crossed the filter grid and
    reached the measurement plane M"""

    bl_idname = "acqlab.light_source_import"
    bl_label = "Import Light"
    bl_description = (
        "Import a light-source model as a light-field light (textured spot lights). "
        + coverage.CONE_NOTE
    )
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(
        name="Model folder",
        description="Model folder (default: the panel's model folder, or the last run's model/)",
        subtype="DIR_PATH",
        default="",
    )

    def execute(self, context):
        group = rig_group(context, KIND)
        folder = self.directory or coverage.default_model_folder(group)
        if not folder:
            self.report({"ERROR"}, "no model folder: choose one, or Reconstruct first")
            return {"CANCELLED"}
        try:
            empty = _import_group_light(context, group, bpy.path.abspath(folder))
        except BadInput as exc:
            return report_problems(self, exc)
        except IMPORT_ERRORS as exc:
            self.report({"ERROR"}, f"{folder}: cannot import ({exc})")
            return {"CANCELLED"}
        n = len(build_light.light_parts(empty)["spot"])
        share = coverage.fraction_text(coverage.captured_power_fraction(empty["acqlab_model_dir"]))
        extra = f"; {share.lower()}" if share else ""
        self.report(
            {"INFO"}, f"{empty.name}: {n} spot light(s), lit only inside the measured cone{extra}"
        )
        return {"FINISHED"}


class ACQLAB_OT_light_source_import_ray_file(Operator):
    """Import an IES TM-25 ray file as a light-field light: its rays binned into the staged
    rig's filter grid and onto M (no smoothing), reconstructed (eq. 6.6) and built as the same
    gobo spot lights as Import Light"""

    bl_idname = "acqlab.light_source_import_ray_file"
    bl_label = "Import Ray File"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(
        name="Ray file",
        description="IES TM-25 ray file (default: the staged rig's luminaire ray file)",
        subtype="FILE_PATH",
        default="",
    )

    def execute(self, context):
        from ....engine.rigs.light_source.tm25 import ray_file_to_model
        from ...rig_bridge import rig_root, staged_rig

        group = rig_group(context, KIND)
        root = rig_root(group)
        path = self.filepath or getattr(group.luminaire, prop_name("ray_file"), "")
        if not path:
            self.report({"ERROR"}, "no ray file: choose one")
            return {"CANCELLED"}
        path = Path(bpy.path.abspath(path))
        if not path.is_absolute() and root is not None:
            path = root / path
        model_dir = run_folder(context) / "ray_file_model" / path.stem
        try:
            rig = staged_rig(group, root)
            results = ray_file_to_model(path, rig, model_dir)
            empty = _import_group_light(context, group, str(model_dir), name=path.stem)
        except BadInput as exc:
            return report_problems(self, exc)
        except IMPORT_ERRORS as exc:
            self.report({"ERROR"}, f"{path}: cannot import ({exc})")
            return {"CANCELLED"}
        group.model_dir = str(model_dir)
        n = len(build_light.light_parts(empty)["spot"])
        self.report(
            {"INFO"},
            f"{empty.name}: {n} spot light(s) from {results['ray_file_rays_binned']:,} of "
            f"{results['ray_file_rays']:,} rays of {path.name}, lit only inside the measured cone",
        )
        return {"FINISHED"}


class ACQLAB_OT_light_source_far_field(Operator):
    """Render the light-field light's near field (spots) or its far field (IES light)"""

    bl_idname = "acqlab.light_source_far_field"
    bl_label = "Near / Far Field"
    bl_options = {"REGISTER", "UNDO"}

    far: BoolProperty(
        name="Far field", description="Show the IES light instead of the spots", default=True
    )

    def execute(self, context):
        empty = rig_group(context, KIND).light_object
        if empty is None:
            self.report({"ERROR"}, "no light-field light: press Import Light first")
            return {"CANCELLED"}
        if self.far and not build_light.light_parts(empty)["far_field"]:
            self.report({"ERROR"}, f"{empty.name} has no far-field light")
            return {"CANCELLED"}
        build_light.show_far_field(empty, self.far)
        return {"FINISHED"}


def after_run(scene, group, verb, result) -> str:
    """After a job that wrote the model (Reconstruct, Validate, Run): Import Light finds it."""
    if verb not in ("fit", "validate", "run") or not group.run_dir:
        return ""
    group.model_dir = str(Path(group.run_dir) / "model")
    return f"model written to {group.model_dir}: press Import Light"


CLASSES = (
    ACQLAB_OT_light_source_export_luminaire,
    ACQLAB_OT_light_source_preset,
    ACQLAB_OT_light_source_setup,
    ACQLAB_OT_light_source_simulate,
    ACQLAB_OT_light_source_reconstruct,
    ACQLAB_OT_light_source_validate,
    ACQLAB_OT_light_source_import,
    ACQLAB_OT_light_source_import_ray_file,
    ACQLAB_OT_light_source_far_field,
)
