"""Acquisition Lab's Blender user interface: properties, operators, panels and the job runner.

The rigs come from the registry :data:`.rigs.RIGS` (one :class:`.rig_template.BlenderRig` per
kind); nothing here names a rig. Everything is registered from the module-level
:data:`CLASSES` list, in order; :func:`register` and :func:`unregister` may be called any number
of times in turn and leave no classes, timers, properties or hooks behind (the job runner's
timer is stopped and its process ended).
"""

from __future__ import annotations

import bpy
from bpy.props import PointerProperty

from . import jobs, ops, panels, props, schema_props
from .rigs import RIGS

GENERATED_CLASSES, KIND_CLASSES = schema_props.build_classes(
    {rig.kind: dict(rig.extra_props) for rig in RIGS}
)
SCENE_CLASS = props.make_scene_class(KIND_CLASSES)

CLASSES = [
    *(cls for rig in RIGS for cls in rig.property_classes),
    *GENERATED_CLASSES,
    SCENE_CLASS,
    *props.CLASSES,
    *ops.CLASSES,
    *(cls for rig in RIGS for cls in rig.operator_classes),
    *panels.CLASSES,
    *(cls for rig in RIGS for cls in rig.panel_classes),
]


def register() -> None:
    for cls in CLASSES:
        if not getattr(cls, "is_registered", False):
            bpy.utils.register_class(cls)
    bpy.types.Scene.acqlab = PointerProperty(
        type=SCENE_CLASS, name="Acquisition Lab", description="Acquisition Lab settings and rigs"
    )
    bpy.types.WindowManager.acqlab_job = PointerProperty(
        type=props.ACQLAB_PG_job,
        name="Acquisition Lab job",
        description="The running or last Acquisition Lab job",
    )
    for rig in RIGS:
        if rig.register is not None:
            rig.register()


def unregister() -> None:
    jobs.shutdown()
    for rig in reversed(RIGS):
        if rig.unregister is not None:
            rig.unregister()
    for owner, name in ((bpy.types.WindowManager, "acqlab_job"), (bpy.types.Scene, "acqlab")):
        if hasattr(owner, name):
            delattr(owner, name)
    for cls in reversed(CLASSES):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
