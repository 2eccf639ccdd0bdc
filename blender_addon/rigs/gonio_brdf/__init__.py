"""The gonio-BRDF rig in Blender (thesis ch. 5): the object (a picked mesh, exported with its
regions, or a preset), its materials, the rig tables, Simulate / Fit / Validate and Import of
the fitted SVBRDF. See :mod:`...rig_template` for the layout; ``build.py`` imports a model
folder, ``mesh_export.py`` writes a mesh as the rig's OBJ, ``staging.py`` holds the hooks."""

from __future__ import annotations

from ...rig_template import BlenderRig
from . import ops, panels, props, staging

RIG = BlenderRig.from_folder(
    staging.KIND,
    props,
    ops,
    panels,
    before_stage=staging.before_stage,
    after_run=staging.after_run,
)
