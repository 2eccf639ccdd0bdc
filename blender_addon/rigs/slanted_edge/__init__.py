"""The slanted-edge rig in Blender (thesis ch. 4): target object, scanner presets, Simulate /
Analyse / Import, the MTF results and plots. See :mod:`...rig_template` for the layout."""

from __future__ import annotations

from ...rig_template import BlenderRig
from . import build, ops, panels, props

RIG = BlenderRig.from_folder(
    build.KIND,
    props,
    ops,
    panels,
    before_stage=build.before_stage,
    after_load=build.after_load,
    after_run=build.after_run,
    update_hooks={"target": build.on_target_change},
)
