"""Lab settings and job state.

- ``scene.acqlab`` (:func:`make_scene_class`): output folder, Mitsuba variant, threads,
  workers, Dask scheduler, the active rig kind and one staging group per rig kind (``scene.acqlab.slanted_edge`` ...; see
  :mod:`.schema_props`). Saved with the .blend.
- ``window_manager.acqlab_job`` (:class:`ACQLAB_PG_job`): the running or last job, as the
  panel shows it. Window-manager properties are not saved in .blend files, which is right for
  state that belongs to this Blender session.
- :class:`ACQLAB_AP_preferences`: the add-on preferences (version, engine location).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..engine import __version__, rigs

# The extension's package (``bl_ext.<repo>.acquisition_lab``): the preferences' bl_idname.
ADDON_PACKAGE = __package__.rpartition(".")[0] or __package__
EXTENSION_DIR = Path(__file__).resolve().parent.parent

VARIANTS = [
    ("auto", "Auto", "CUDA where a GPU exists, else LLVM, else scalar; each is probed first"),
    ("llvm", "LLVM", "Mitsuba's llvm_ad_rgb variant (needs libLLVM >= 16), falling back to scalar"),
    ("scalar", "Scalar", "Mitsuba's scalar_rgb variant: slower, needs nothing else"),
    ("cuda", "CUDA", "Mitsuba's cuda_ad_rgb variant on an NVIDIA GPU, falling back to LLVM"),
]

JOB_STATUS = [
    ("IDLE", "Idle", "No job has run in this Blender session"),
    ("RUNNING", "Running", "A job is running"),
    ("DONE", "Done", "The last job finished"),
    ("FAILED", "Failed", "The last job failed"),
    ("CANCELLED", "Cancelled", "The last job was cancelled; its finished frames are kept"),
]


_KIND_ITEMS = [
    (k, k.replace("_", " ").title(), rigs.get_kind(k).doc or k) for k in rigs.kind_names()
]


def make_scene_class(kind_classes: dict[str, type]) -> type:
    """``scene.acqlab``: the lab settings plus one staging group per rig kind."""
    annotations = {
        "kind": EnumProperty(
            name="Rig",
            description="The rig kind that Load, Save and Run work on",
            items=_KIND_ITEMS,
            default=_KIND_ITEMS[0][0],
        ),
        "output_dir": StringProperty(
            name="Output folder",
            description="Where jobs write their rig file, capture, model and report, one "
            "folder per rig name (// is the .blend file's folder; unsaved: the temp folder)",
            subtype="DIR_PATH",
            default="//acquisition_lab",
        ),
        "variant": EnumProperty(
            name="Mitsuba variant",
            description="The Mitsuba variant the simulation asks for",
            items=VARIANTS,
            default="auto",
        ),
        "threads": IntProperty(
            name="Threads",
            description="Worker threads of the engine (0: all cores)",
            default=0,
            min=0,
            max=1024,
        ),
        "workers": IntProperty(
            name="Workers",
            description="Local worker processes that simulate frames (1: in the engine's own "
            "process); passed to the engine as --workers when more than 1",
            default=1,
            min=1,
            max=1024,
        ),
        "dask_scheduler": StringProperty(
            name="Dask scheduler",
            description="Address of a Dask distributed scheduler that simulates frames (e.g. "
            "tcp://host:8786; the capture folder must be on a filesystem its workers share); "
            "empty: no cluster. Passed to the engine as --dask-scheduler",
            default="",
        ),
    }
    for kind, cls in kind_classes.items():
        annotations[kind] = PointerProperty(
            type=cls,
            name=kind.replace("_", " ").title(),
            description=f"The staged {kind} rig",
        )
    return type(
        "ACQLAB_PG_scene",
        (bpy.types.PropertyGroup,),
        {"__annotations__": annotations, "__doc__": "Acquisition Lab settings of a scene"},
    )


class ACQLAB_PG_job(bpy.types.PropertyGroup):
    """The running or last job (mirrors jobs.RUNNER; drawn by the Jobs box)."""

    status: EnumProperty(
        name="Status", description="State of the job", items=JOB_STATUS, default="IDLE"
    )
    title: StringProperty(name="Job", description="What the job does", default="")
    stage: StringProperty(name="Stage", description="The job's current stage", default="")
    fraction: FloatProperty(
        name="Progress",
        description="Fraction of the whole job done",
        default=0.0,
        min=0.0,
        max=1.0,
        subtype="FACTOR",
    )
    message: StringProperty(name="Message", description="The latest progress message", default="")
    error: StringProperty(name="Error", description="Why the last job failed", default="")
    exit_code: IntProperty(name="Exit code", description="The engine's exit code", default=0)
    result: StringProperty(
        name="Result", description="What the last job produced (a folder or a summary)", default=""
    )
    warnings: StringProperty(
        name="Warnings", description="Warnings of the last job, one per line", default=""
    )
    log_path: StringProperty(
        name="Log",
        description="The engine's output of the last job",
        default="",
        subtype="FILE_PATH",
    )
    cancel_requested: BoolProperty(
        name="Cancel requested",
        description="Cancel was pressed; waiting for the engine to stop",
        default=False,
    )


class ACQLAB_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_PACKAGE

    def draw(self, context):
        layout = self.layout
        col = layout.column(align=True)
        col.label(text=f"Acquisition Lab {__version__}", icon="INFO")
        col.label(text=f"Engine: {EXTENSION_DIR / 'engine'}")
        col.label(text="Settings per scene: 3D Viewport › Sidebar › Acquisition Lab")
        layout.operator("acqlab.doctor", icon="CHECKMARK")


def output_root(settings) -> Path:
    """The absolute output folder of a scene's settings."""
    raw = settings.output_dir or "//acquisition_lab"
    if raw.startswith("//") and not bpy.data.filepath:
        return Path(tempfile.gettempdir()) / (raw[2:].strip("/\\") or "acquisition_lab")
    return Path(os.path.normpath(bpy.path.abspath(raw)))


CLASSES = [ACQLAB_PG_job, ACQLAB_AP_preferences]
