"""Operators of the translucency rig: presets (object, medium), Check Mesh, the jobs (Simulate,
Fit, Validate), Import, Relight, Live Relight, Output (model / Principled SSS).

Live mode (:func:`enable_live` / :func:`disable_live`, operator ``acqlab.translucency_live``):
a ``depsgraph_update_post`` handler notices a light object or light data that changed
(moved, power, colour) and *schedules* a relight with ``bpy.app.timers`` after
``DEBOUNCE_S``; while one is scheduled or running, further updates only set a "dirty" flag
(skip: never a second timer). When the timer fires it snapshots the lights on the main thread
and runs ``relight`` (bpy-free numpy/scipy) in a worker thread; a 20 ms poll timer writes the
pixels on the main thread when it is done, then, if a light moved meanwhile, schedules once
more. The UI thread never waits for a relight.
"""

from __future__ import annotations

import threading
from pathlib import Path

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy.types import Operator

from ....engine.errors import BadInput
from ....engine.rigs.translucency import blender_sss
from ....engine.rigs.translucency.presets import PRESETS
from ...ops import job_operator, preset_operator, report_problems
from . import build, staging

KIND = staging.KIND
PRESET_GROUPS = ("object", "medium")
DEBOUNCE_S = 0.15
POLL_S = 0.02


def _group(context):
    """The staging ``scene.acqlab.translucency`` (None where the extension's scene settings are
    not registered, e.g. when only these operators are)."""
    settings = getattr(context.scene, "acqlab", None)
    return getattr(settings, KIND, None) if settings is not None else None


def _prepare_preset(context, preset) -> None:
    # an object preset replaces the picked mesh as the rig's object
    if preset.group == "object":
        _group(context).mesh_object = None


ACQLAB_OT_translucency_preset = preset_operator(
    KIND,
    "acqlab.translucency_preset",
    "Translucency Preset",
    "Set the object (with its whole material: medium, veins, crack) or the medium to a preset "
    "of thesis ch. 7 / Jensen et al. 2001",
    PRESETS,
    PRESET_GROUPS,
    prop_doc="Preset",
    message="set to {preset.label}",
    prepare=_prepare_preset,
)


class ACQLAB_OT_translucency_check_mesh(Operator):
    """Check the picked mesh as the rig's object: one closed, consistently oriented 2-manifold
    without zero-area faces (nothing is written)"""

    bl_idname = "acqlab.translucency_check_mesh"
    bl_label = "Check Mesh"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        group = _group(context)
        return group is not None and group.mesh_object is not None

    def execute(self, context):
        group = _group(context)
        obj = group.mesh_object
        try:
            info = staging.check_mesh(obj, context.evaluated_depsgraph_get())
        except BadInput as exc:
            group.mesh_report = staging.problems_text(exc)
            return report_problems(self, exc)
        for w in info["warnings"]:
            self.report({"WARNING"}, w)
        group.mesh_report = staging.mesh_summary(obj, info)
        self.report({"INFO"}, group.mesh_report)
        return {"FINISHED"}


ACQLAB_OT_translucency_simulate = job_operator(
    KIND,
    "simulate",
    "acqlab.translucency_simulate",
    "Simulate",
    "Simulate the laser capture of the staged rig: registration images and one path-traced "
    "impulse response per laser spot (python -m engine simulate); a picked mesh is checked "
    "and exported first",
)
ACQLAB_OT_translucency_fit = job_operator(
    KIND,
    "fit",
    "acqlab.translucency_fit",
    "Fit",
    "Build the hierarchical BSSRDF from the last capture with the panel's [fit] settings "
    "(python -m engine fit)",
)
ACQLAB_OT_translucency_validate = job_operator(
    KIND,
    "validate",
    "acqlab.translucency_validate",
    "Validate",
    "Relight the model under the held-out lights (shadow edge, back light) against the "
    "path-traced truth and the best-fit dipole (python -m engine validate)",
)


def _import_name(group, folder: Path, explicit: bool) -> str:
    if group is not None and not explicit and group.rig_name:
        return group.rig_name
    return folder.parent.name if folder.name == "model" else folder.name


class ACQLAB_OT_translucency_import(Operator):
    """Import a translucency model folder (mesh, atlas UVs, relit radiance, materials); from the
    panel: the panel's model folder, else the last run's model/"""

    bl_idname = "acqlab.translucency_import"
    bl_label = "Import Translucency Model"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(  # type: ignore[valid-type]
        name="Model folder",
        description="Translucency model folder to import (model.json, arrays.npz, "
        "atlas_mesh.obj); empty: the panel's model folder, else the last run's model/",
        subtype="DIR_PATH",
        default="",
    )

    def _default_folder(self, context) -> str:
        group = _group(context)
        folder = staging.model_folder(group) if group is not None else ""
        return folder if folder and (Path(folder) / "model.json").is_file() else ""

    def invoke(self, context, event):
        if not self.directory and self._default_folder(context):
            return self.execute(context)
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        group = _group(context)
        explicit = bool(self.directory)
        folder = bpy.path.abspath(self.directory) if explicit else self._default_folder(context)
        if not folder or not (Path(folder) / "model.json").is_file():
            self.report(
                {"ERROR"},
                f"{folder}: no model.json"
                if explicit
                else "no translucency model yet: press "
                "Simulate and Fit first (or set the model folder)",
            )
            return {"CANCELLED"}
        folder = Path(folder)
        try:
            obj = build.import_translucency(folder, context, _import_name(group, folder, explicit))
        except BadInput as e:
            return report_problems(self, e)
        except (OSError, ValueError, KeyError) as e:
            self.report({"ERROR"}, f"{folder}: cannot import ({e})")
            return {"CANCELLED"}
        if group is not None:
            group.imported_object = obj
        lights, _ = build.scene_lights(context.scene, obj)
        if not lights:
            self.report(
                {"WARNING"},
                "no point, sun or spot light in the scene: the radiosity image stays black "
                "until you add one and press Relight (or turn on Live Relight)",
            )
        self.report({"INFO"}, f"imported {obj.name}")
        return {"FINISHED"}


class ACQLAB_OT_translucency_relight(Operator):
    """Relight the translucency objects for the scene's point, sun and spot lights"""

    bl_idname = "acqlab.translucency_relight"
    bl_label = "Relight"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return bool(build.translucency_objects(context.scene))

    def execute(self, context):
        notes = []
        for obj in build.translucency_objects(context.scene):
            try:
                info = build.relight_object(obj, context.scene)
            except BadInput as e:
                self.report({"ERROR"}, str(e))
                return {"CANCELLED"}
            notes += info["notes"]
        for n in dict.fromkeys(notes):
            self.report({"WARNING"}, n)
        return {"FINISHED"}


class ACQLAB_OT_translucency_output(Operator):
    """Switch the active object between the model's material and the Principled SSS fit"""

    bl_idname = "acqlab.translucency_output"
    bl_label = "Translucency Output"
    bl_options = {"REGISTER", "UNDO"}

    output: EnumProperty(  # type: ignore[valid-type]
        name="Output",
        description="What the object's material shows: the relit model or the Principled SSS fit",
        items=[
            ("MODEL", "Hierarchical BSSRDF", "Emission of the relit model + specular layer"),
            ("PRINCIPLED_SSS", "Principled SSS", "Random-walk subsurface fitted to R_d"),
        ],
    )

    @classmethod
    def poll(cls, context):
        o = context.active_object
        return o is not None and bool(o.get("acqlab_materials"))

    def execute(self, context):
        build.set_output(context.active_object, self.output)
        return {"FINISHED"}


class ACQLAB_OT_translucency_live(Operator):
    """Toggle live relighting: re-relight (debounced, in a worker thread) when a light changes"""

    bl_idname = "acqlab.translucency_live"
    bl_label = "Live Relight"
    bl_options = {"REGISTER"}

    def execute(self, context):
        if is_live():
            disable_live()
        else:
            enable_live()
        self.report({"INFO"}, f"live relight {'on' if is_live() else 'off'}")
        return {"FINISHED"}


CLASSES = (
    ACQLAB_OT_translucency_preset,
    ACQLAB_OT_translucency_check_mesh,
    ACQLAB_OT_translucency_simulate,
    ACQLAB_OT_translucency_fit,
    ACQLAB_OT_translucency_validate,
    ACQLAB_OT_translucency_import,
    ACQLAB_OT_translucency_relight,
    ACQLAB_OT_translucency_output,
    ACQLAB_OT_translucency_live,
)


# ---------------------------------------------------------------------------------------------
# live mode


class LiveState:
    """Module state of live mode (not saved). ``scheduled``: a debounce timer is registered;
    ``running``: a worker thread computes; ``dirty``: a light changed since the snapshot."""

    scheduled = False
    running = False
    dirty = False
    thread: threading.Thread | None = None
    results: list = []
    relights = 0  # completed live relights (for tests and the status line)
    skipped = 0  # updates that found a relight already pending


def _light_changed(depsgraph) -> bool:
    for u in depsgraph.updates:
        idb = u.id
        if isinstance(idb, bpy.types.Light):
            return True
        if isinstance(idb, bpy.types.Object) and idb.type == "LIGHT":
            return True
    return False


@bpy.app.handlers.persistent
def on_depsgraph_update(scene, depsgraph) -> None:
    """``depsgraph_update_post``: schedule one debounced relight when a light changed."""
    if not _light_changed(depsgraph) or not build.translucency_objects(scene):
        return
    schedule()


def schedule() -> bool:
    """Register the debounce timer unless one is pending or running (then mark dirty and skip);
    True when a timer was registered."""
    if LiveState.scheduled or LiveState.running:
        LiveState.dirty = True
        LiveState.skipped += 1
        return False
    LiveState.scheduled = True
    bpy.app.timers.register(_fire, first_interval=DEBOUNCE_S)
    return True


def _fire():
    """Debounce timer: snapshot lights (main thread), start the worker, then poll."""
    LiveState.scheduled = False
    LiveState.dirty = False
    scene = bpy.context.scene
    jobs = []
    for obj in build.translucency_objects(scene):
        try:
            model = build.load_model(obj["acqlab_model_dir"])
        except BadInput:
            continue
        lights, _ = build.scene_lights(scene, obj)
        jobs.append((obj.name, model, lights))
    LiveState.results = []
    LiveState.running = True

    def work():
        out = []
        for name, model, lights in jobs:
            out.append((name, model, blender_sss.relight_lights(model, lights).texel))
        LiveState.results = out

    LiveState.thread = threading.Thread(target=work, name="acqlab-relight", daemon=True)
    LiveState.thread.start()
    bpy.app.timers.register(_poll, first_interval=POLL_S)
    return None


def _poll():
    """Poll timer: when the worker is done, write the images (main thread)."""
    t = LiveState.thread
    if t is not None and t.is_alive():
        return POLL_S
    for name, model, texel in LiveState.results:
        obj = bpy.data.objects.get(name)
        if obj is None:
            continue
        image = bpy.data.images.get(obj["acqlab_radiosity_image"])
        if image is not None:
            build.write_radiance(image, model, texel)
    LiveState.running = False
    LiveState.thread = None
    LiveState.relights += 1
    if LiveState.dirty:
        LiveState.dirty = False
        schedule()
    return None


def is_live() -> bool:
    return on_depsgraph_update in bpy.app.handlers.depsgraph_update_post


def enable_live() -> None:
    if not is_live():
        bpy.app.handlers.depsgraph_update_post.append(on_depsgraph_update)


def disable_live() -> None:
    while on_depsgraph_update in bpy.app.handlers.depsgraph_update_post:
        bpy.app.handlers.depsgraph_update_post.remove(on_depsgraph_update)
    for fn in (_fire, _poll):
        if bpy.app.timers.is_registered(fn):
            bpy.app.timers.unregister(fn)
    LiveState.scheduled = LiveState.dirty = False
