"""The "Acquisition Lab" sidebar tab of the 3D viewport: the Lab panel and its Jobs box.

Rig panels (``rigs/<kind>/panels.py``) follow it in the same tab.
"""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.types import Panel

from ..engine import __version__
from . import jobs
from .rig_template import property_column

STATUS_ICONS = {
    "IDLE": "CHECKBOX_DEHLT",
    "RUNNING": "SORTTIME",
    "DONE": "CHECKMARK",
    "FAILED": "ERROR",
    "CANCELLED": "CANCEL",
}


def draw_jobs_box(layout, context) -> None:
    job = context.window_manager.acqlab_job
    box = layout.box()
    row = box.row()
    row.label(text="Jobs", icon="PREFERENCES")
    row.label(text=job.status.capitalize(), icon=STATUS_ICONS.get(job.status, "NONE"))
    if job.status == "RUNNING" and jobs.is_running():
        box.label(text=job.title)
        if job.stage:
            box.label(text=f"Stage: {job.stage}")
        box.progress(factor=job.fraction, type="BAR", text=f"{job.fraction * 100:.0f} %")
        if job.message:
            box.label(text=job.message)
        box.operator("acqlab.cancel_job", icon="CANCEL")
        return
    if job.status == "IDLE":
        box.label(text="No job has run yet")
    else:
        box.label(text=job.title)
        if job.status == "DONE":
            if job.result:
                box.label(text=job.result)
            if job.message and job.message != "done":
                box.label(text=job.message)
        else:
            col = box.column()
            col.alert = job.status == "FAILED"
            for line in _wrap(job.error, 48):
                col.label(text=line)
        for line in job.warnings.splitlines()[-3:]:
            box.label(text=line, icon="ERROR")
        if job.log_path:
            box.label(text=f"Log: {Path(job.log_path).name}", icon="TEXT")
    box.operator("acqlab.doctor", icon="CHECKMARK")


def _wrap(text: str, width: int) -> list[str]:
    lines: list[str] = []
    for paragraph in text.splitlines() or [""]:
        line = ""
        for word in paragraph.split():
            if line and len(line) + 1 + len(word) > width:
                lines.append(line)
                line = word
            else:
                line = f"{line} {word}" if line else word
        lines.append(line)
    return lines[:8]


class VIEW3D_PT_acqlab_lab(Panel):
    bl_idname = "VIEW3D_PT_acqlab_lab"
    bl_label = "Lab"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Acquisition Lab"
    bl_order = 0

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "acqlab")

    def draw_header(self, context):
        self.layout.label(text=f"v{__version__}")

    def draw(self, context):
        settings = context.scene.acqlab
        group = getattr(settings, settings.kind)
        layout = self.layout

        col = property_column(layout)
        col.prop(settings, "kind")
        col.prop(settings, "output_dir")
        col.prop(settings, "variant")
        col.prop(settings, "threads")
        col.prop(settings, "workers")
        col.prop(settings, "dask_scheduler")

        box = layout.box()
        box.label(text="Rig scene file", icon="FILE")
        row = box.row(align=True)
        row.operator("acqlab.load_rig", icon="FILE_FOLDER", text="Load…")
        row.operator("acqlab.save_rig", icon="FILE_TICK", text="Save…")
        if group.filepath:
            box.label(text=Path(bpy.path.abspath(group.filepath)).name, icon="FILE_TEXT")
        row = box.row(align=True)
        row.operator("acqlab.reset_rig", icon="LOOP_BACK")
        row.operator("acqlab.copy_rig", icon="COPYDOWN", text="Copy TOML")
        sub = box.row()
        sub.enabled = not jobs.is_running()
        sub.operator("acqlab.run_rig", icon="PLAY")

        draw_jobs_box(layout, context)


CLASSES = [VIEW3D_PT_acqlab_lab]
