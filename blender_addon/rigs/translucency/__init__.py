"""The translucency rig in Blender (thesis ch. 7, §7.8): the "Laser Translucency" panel (the
object: a preset or a picked closed mesh; the medium; the laser projector; the camera views;
fit and validation), Simulate / Fit / Validate, Import of the hierarchical-BSSRDF model folder,
Relight (the scene's lights → ``relight.relight`` → the radiance image), live relight
(debounced, worker thread) and the Principled random-walk SSS alternative. See
:mod:`...rig_template` for the layout; ``build.py`` makes the Blender data, ``staging.py``
checks and exports the picked mesh and holds the hooks."""

from __future__ import annotations

from ...rig_template import BlenderRig
from . import ops, panels, props, staging

RIG = BlenderRig.from_folder(
    staging.KIND,
    props,
    ops,
    panels,
    before_stage=staging.before_stage,
    after_load=staging.after_load,
    after_run=staging.after_run,
    unregister=ops.disable_live,
)
