"""Operators of the Lab panel (load/save rig scene files, run, doctor, cancel, images) and the
one path every rig job takes.

Operators stay thin: each calls the engine's API (``engine.rigfile``, ``engine.runs``) or starts
an engine job (:mod:`.jobs`), reports problems with ``self.report({"ERROR"}, ...)`` and returns
``{"CANCELLED"}``. Rig-specific steps come from the rig's record (:mod:`.rigs`): its
``before_stage`` (objects → rig, e.g. the slanted-edge target's placement), ``after_load`` and
``after_run`` hooks.

Every job button of every rig is a :class:`RigJobOperator` (made by :func:`job_operator`) and
goes through :func:`start_rig_job`: ``run`` and ``simulate`` stage the rig into its run folder
(:func:`prepare_run`, ``engine.runs.prepare_run``); ``fit`` and ``validate`` work on the last
capture of that folder, ``fit`` with the staged values of the kind's fit tables. A rig's
preset buttons are made by :func:`preset_operator` over its engine presets.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy.types import Operator
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..engine import rigs as engine_rigs
from ..engine import runs
from ..engine.errors import BadInput
from ..engine.rigfile import dumps_rig, load_rig, save_rig
from . import jobs, rig_bridge
from .props import EXTENSION_DIR, output_root
from .rig_template import preset_items, rig_group, stage_preset

SCENES_DIR = EXTENSION_DIR / "scenes"
slug = runs.slug


def record(kind: str):
    """The Blender record of a rig kind (None if the extension has none)."""
    from . import rigs  # the rig packages import this module

    return rigs.get(kind)


def report_problems(op: Operator, exc: BadInput) -> set[str]:
    for line in exc.problems:
        op.report({"ERROR"}, line)
    return {"CANCELLED"}


def active_group(context):
    settings = context.scene.acqlab
    return getattr(settings, settings.kind)


def sync_from_objects(context, group) -> list[str]:
    rec = record(type(group).acqlab_kind)
    return rec.before_stage(context, group) if rec and rec.before_stage else []


def job_settings(context) -> dict:
    """The lab settings every job takes (variant, threads, workers, Dask scheduler)."""
    s = context.scene.acqlab
    return {
        "variant": s.variant,
        "threads": s.threads,
        "workers": s.workers,
        "dask_scheduler": s.dask_scheduler,
        "scene_name": context.scene.name,
    }


def runs_synchronously() -> bool:
    return bool(bpy.app.background and jobs.SYNC_IN_BACKGROUND)


def start_job(op: Operator, spec: jobs.JobSpec) -> set[str]:
    """Start ``spec``; in background mode it has finished when this returns."""
    try:
        jobs.start(spec)
    except jobs.JobError as exc:
        op.report({"ERROR"}, str(exc))
        return {"CANCELLED"}
    if runs_synchronously():
        outcome = jobs.last_outcome()
        if outcome.get("status") != "DONE":
            op.report({"ERROR"}, f"{spec.title}: {outcome.get('error') or 'failed'}")
            return {"CANCELLED"}
        for w in outcome.get("warnings", []):
            op.report({"WARNING"}, w)
        op.report({"INFO"}, f"{spec.title}: done")
    else:
        op.report({"INFO"}, f"{spec.title}: started")
    return {"FINISHED"}


def prepare_run(context, group) -> tuple[dict, Path, list[str]]:
    """Stage the rig for a job: objects → rig, validate, then ``engine.runs.prepare_run`` (run
    folder ``<output folder>/<rig name>[-N]``, ``inputs/`` copies, ``rig.toml``)."""
    warnings = sync_from_objects(context, group)
    root = rig_bridge.rig_root(group)
    staged = rig_bridge.staged_rig(group, root=root)
    rig, run_dir, more = runs.prepare_run(staged, root, output_root(context.scene.acqlab))
    group.run_dir = str(run_dir)
    return rig, run_dir, warnings + more


def fit_tables(kind: str) -> tuple[str, ...]:
    """The tables a refit may take from the staging (the engine kind's fit tables)."""
    return engine_rigs.get_kind(kind).fit_tables


def _after_job(kind: str, verb: str, scene, result) -> str:
    rec = record(kind)
    if rec is None or rec.after_run is None or scene is None:
        return ""
    return rec.after_run(scene, getattr(scene.acqlab, kind), verb, result)


def start_rig_job(op, context, verb: str, *, group=None, title: str | None = None) -> set[str]:
    """Start the rig job ``verb`` (``run``, ``simulate``, ``fit``, ``validate``) of ``group``
    (default: the active rig); the one path every rig button takes.

    ``run``/``simulate`` stage the rig into its run folder first; ``fit``/``validate`` need the
    capture (and ``validate`` the model) of the last run folder.
    """
    group = group if group is not None else active_group(context)
    kind = type(group).acqlab_kind
    title = title or verb.capitalize()
    try:
        if verb in ("run", "simulate"):
            rig, run_dir, warnings = prepare_run(context, group)
            fit_rig = None
        else:
            run_dir = Path(group.run_dir) if group.run_dir else None
            if run_dir is None or not (run_dir / "capture" / "capture.json").is_file():
                op.report({"ERROR"}, "no capture of this rig yet: press Simulate first")
                return {"CANCELLED"}
            if verb == "validate" and not (run_dir / "model" / "model.json").is_file():
                op.report({"ERROR"}, "no model of this capture yet: fit it first")
                return {"CANCELLED"}
            rig, warnings, fit_rig = load_rig(run_dir / "rig.toml"), [], None
            if verb == "fit":
                # the staged values of the fit tables apply without simulating again
                staged = rig_bridge.staged_rig(group, root=rig_bridge.rig_root(group))
                fit_rig = runs.write_fit_rig(run_dir, staged, fit_tables(kind))
    except BadInput as exc:
        return report_problems(op, exc)
    for warning in warnings:
        op.report({"WARNING"}, warning)
    spec = jobs.rig_job_spec(
        verb,
        run_dir,
        title=f"{title} {rig['name']}",
        fit_rig=fit_rig,
        on_done=functools.partial(_after_job, kind, verb),
        **job_settings(context),
    )
    return start_job(op, spec)


class RigJobOperator:
    """Base of every rig job button: shown while no job runs; stages and starts ``acqlab_verb``
    on the rig ``acqlab_kind`` (empty: the Lab's active rig). Subclass with ``Operator``."""

    bl_options = {"REGISTER"}
    acqlab_verb = "run"
    acqlab_kind = ""
    acqlab_title = ""  # the job's title (default: the button's label)

    @classmethod
    def poll(cls, context):
        return not jobs.is_running()

    def execute(self, context):
        kind = self.acqlab_kind or context.scene.acqlab.kind
        group = getattr(context.scene.acqlab, kind)
        title = self.acqlab_title or self.bl_label
        return start_rig_job(self, context, self.acqlab_verb, group=group, title=title)


def _operator_class(idname: str, doc: str, bases: tuple[type, ...], attrs: dict) -> type:
    """An operator class named as Blender wants it (``acqlab.x`` → ``ACQLAB_OT_x``), defined
    in the module of the factory's caller (two frames up)."""
    prefix, _, name = idname.partition(".")
    namespace = {
        "__doc__": doc,  # Blender's tooltip, as a class docstring would give it
        "__module__": sys._getframe(2).f_globals.get("__name__", __name__),
        "bl_idname": idname,
        **attrs,
    }
    return type(f"{prefix.upper()}_OT_{name}", bases, namespace)


def job_operator(kind: str, verb: str, idname: str, label: str, doc: str, *, title: str = ""):
    """A job button: the :class:`RigJobOperator` that starts ``verb`` on the rig ``kind`` (empty:
    the Lab's active rig); ``doc`` is its tooltip, ``title`` the job's (default: ``label``)."""
    attrs = {"bl_label": label, "acqlab_kind": kind, "acqlab_verb": verb, "acqlab_title": title}
    return _operator_class(idname, doc, (RigJobOperator, Operator), attrs)


def preset_operator(
    kind: str,
    idname: str,
    label: str,
    doc: str,
    presets: Mapping,
    groups: tuple[str, ...],
    *,
    prop: str = "preset",
    prop_label: str = "Preset",
    prop_doc: str,
    message: str,
    prepare: Callable | None = None,
):
    """A preset button: sets the values of one of ``presets`` (an engine rig's ``PRESETS``) of
    ``groups`` in the staging of ``kind``, chosen by the enum property ``prop``.

    ``prepare(context, preset)`` runs first (it may raise ``BadInput``: nothing is staged);
    ``message`` is the INFO report, formatted with ``preset=``.
    """

    def execute(self, context):
        preset = presets[getattr(self, prop)]
        if prepare is not None:
            try:
                prepare(context, preset)
            except BadInput as exc:
                return report_problems(self, exc)
        stage_preset(rig_group(context, kind), preset)
        self.report({"INFO"}, message.format(preset=preset))
        return {"FINISHED"}

    enum = EnumProperty(name=prop_label, description=prop_doc, items=preset_items(presets, groups))
    attrs = {
        "bl_label": label,
        "bl_options": {"REGISTER", "UNDO"},
        "__annotations__": {prop: enum},
        "execute": execute,
    }
    return _operator_class(idname, doc, (Operator,), attrs)


# -- rig files -------------------------------------------------------------------------------


class ACQLAB_OT_load_rig(Operator, ImportHelper):
    """Load a rig scene file (TOML) into this scene's staging"""

    bl_idname = "acqlab.load_rig"
    bl_label = "Load Rig Scene File…"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".toml"
    filter_glob: StringProperty(
        default="*.toml", options={"HIDDEN"}, name="Filter", description="Show rig scene files only"
    )

    def invoke(self, context, event):
        if not self.filepath and SCENES_DIR.is_dir():
            self.filepath = str(SCENES_DIR) + os.sep
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        path = Path(bpy.path.abspath(self.filepath))
        try:
            rig = load_rig(path)
            settings = context.scene.acqlab
            group = getattr(settings, rig["kind"])
            rig_bridge.stage_rig(group, rig, filepath=path.resolve())
            settings.kind = rig["kind"]
            rec = record(rig["kind"])
            if rec is not None and rec.after_load is not None:
                rec.after_load(context, group)
        except BadInput as exc:
            return report_problems(self, exc)
        self.report({"INFO"}, f"loaded {rig['kind']} rig {rig['name']!r} from {path}")
        return {"FINISHED"}


class ACQLAB_OT_save_rig(Operator, ExportHelper):
    """Save this scene's staged rig as a rig scene file (TOML), placement of objects included"""

    bl_idname = "acqlab.save_rig"
    bl_label = "Save Rig Scene File…"
    bl_options = {"REGISTER"}

    filename_ext = ".toml"
    filter_glob: StringProperty(
        default="*.toml", options={"HIDDEN"}, name="Filter", description="Show rig scene files only"
    )

    def invoke(self, context, event):
        group = active_group(context)
        if group.filepath:
            self.filepath = bpy.path.abspath(group.filepath)
        else:
            self.filepath = slug(group.rig_name) + ".toml"
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        group = active_group(context)
        path = Path(bpy.path.abspath(self.filepath))
        if path.suffix.lower() != ".toml":
            path = path.with_suffix(".toml")
        try:
            for warning in sync_from_objects(context, group):
                self.report({"WARNING"}, warning)
            rig = rig_bridge.staged_rig(group, root=path.parent, source=str(path))
            save_rig(rig, path)
        except BadInput as exc:
            return report_problems(self, exc)
        except OSError as exc:
            self.report({"ERROR"}, f"{path}: cannot be written ({exc.strerror})")
            return {"CANCELLED"}
        rig_bridge.remember(group, rig, filepath=path.resolve())
        self.report({"INFO"}, f"saved {rig['name']!r} to {path}")
        return {"FINISHED"}


class ACQLAB_OT_reset_rig(Operator):
    """Reset the active rig's staging to the engine's defaults"""

    bl_idname = "acqlab.reset_rig"
    bl_label = "Reset to Defaults"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        from ..engine.rigfile import default_rig, validate_rig

        group = active_group(context)
        kind = type(group).acqlab_kind
        try:
            rig = validate_rig(default_rig(kind, name=group.rig_name or "untitled"))
            rig_bridge.stage_rig(group, rig)
            group.filepath = ""
        except BadInput as exc:
            return report_problems(self, exc)
        return {"FINISHED"}


class ACQLAB_OT_copy_rig(Operator):
    """Copy the staged rig as rig-file text (TOML) to the clipboard"""

    bl_idname = "acqlab.copy_rig"
    bl_label = "Copy Rig as TOML"
    bl_options = {"REGISTER"}

    def execute(self, context):
        group = active_group(context)
        try:
            sync_from_objects(context, group)
            rig = rig_bridge.staged_rig(group, root=rig_bridge.rig_root(group))
        except BadInput as exc:
            return report_problems(self, exc)
        context.window_manager.clipboard = dumps_rig(rig)
        self.report({"INFO"}, "rig copied to the clipboard")
        return {"FINISHED"}


# -- jobs ------------------------------------------------------------------------------------


ACQLAB_OT_run_rig = job_operator(
    "",
    "run",
    "acqlab.run_rig",
    "Run Rig",
    "Simulate, fit, validate and report the staged rig (python -m engine run)",
    title="Run",
)


class ACQLAB_OT_doctor(Operator):
    """Check what this machine offers the engine: Python, Mitsuba variants, LLVM, threads"""

    bl_idname = "acqlab.doctor"
    bl_label = "Check Engine (Doctor)"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return not jobs.is_running()

    def execute(self, context):
        s = context.scene.acqlab
        spec = jobs.JobSpec(
            title="Doctor",
            args=["doctor", "--json"],
            progress_json=False,
            variant=s.variant,
            threads=s.threads,
            scene_name=context.scene.name,
        )
        return start_job(self, spec)


class ACQLAB_OT_cancel_job(Operator):
    """Stop the running job; the frames it finished are kept and a new run resumes"""

    bl_idname = "acqlab.cancel_job"
    bl_label = "Cancel Job"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return jobs.is_running()

    def execute(self, context):
        if not jobs.cancel():
            self.report({"WARNING"}, "no job is running")
            return {"CANCELLED"}
        if runs_synchronously():
            jobs.wait()
        return {"FINISHED"}


class ACQLAB_OT_show_image(Operator):
    """Show an image (a plot) in an Image Editor, splitting the 3D viewport if there is none"""

    bl_idname = "acqlab.show_image"
    bl_label = "Show Image"
    bl_options = {"REGISTER"}

    image_name: StringProperty(name="Image", description="Name of the image to show")

    @classmethod
    def poll(cls, context):
        return context.window is not None and context.screen is not None

    def execute(self, context):
        image = bpy.data.images.get(self.image_name)
        if image is None:
            self.report({"ERROR"}, f"no image {self.image_name!r}")
            return {"CANCELLED"}
        area = next((a for a in context.screen.areas if a.type == "IMAGE_EDITOR"), None)
        if area is None and context.area is not None:
            before = {a.as_pointer() for a in context.screen.areas}
            with context.temp_override(area=context.area):
                bpy.ops.screen.area_split(direction="VERTICAL", factor=0.5)
            new = [a for a in context.screen.areas if a.as_pointer() not in before]
            area = new[0] if new else None
            if area is not None:
                area.type = "IMAGE_EDITOR"
        if area is None:
            self.report({"ERROR"}, "no area to show the image in")
            return {"CANCELLED"}
        area.spaces.active.image = image
        area.tag_redraw()
        return {"FINISHED"}


class ACQLAB_OT_open_folder(Operator):
    """Open a folder (the run folder) in the system's file browser"""

    bl_idname = "acqlab.open_folder"
    bl_label = "Open Folder"
    bl_options = {"REGISTER"}

    path: StringProperty(name="Folder", description="The folder to open", subtype="DIR_PATH")

    def execute(self, context):
        if not os.path.isdir(self.path):
            self.report({"ERROR"}, f"{self.path}: no such folder")
            return {"CANCELLED"}
        bpy.ops.wm.path_open(filepath=self.path)
        return {"FINISHED"}


CLASSES = [
    ACQLAB_OT_load_rig,
    ACQLAB_OT_save_rig,
    ACQLAB_OT_reset_rig,
    ACQLAB_OT_copy_rig,
    ACQLAB_OT_run_rig,
    ACQLAB_OT_doctor,
    ACQLAB_OT_cancel_job,
    ACQLAB_OT_show_image,
    ACQLAB_OT_open_folder,
]
