"""The filter/screen light-source rig in Blender (thesis ch. 6): luminaire export and presets,
the table 6.2 setups, Simulate / Reconstruct / Validate, and the reconstructed light field as a
"light-field light". See :mod:`...rig_template` for the layout."""

from __future__ import annotations

from ...rig_template import BlenderRig
from . import ops, panels, props

RIG = BlenderRig.from_folder(ops.KIND, props, ops, panels, after_run=ops.after_run)
