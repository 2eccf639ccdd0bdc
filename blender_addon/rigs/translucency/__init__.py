"""The translucency rig in Blender (thesis ch. 7, §7.8): Import of a hierarchical-BSSRDF model
folder, Relight (the scene's lights → ``relight.relight`` → the radiance image), live relight
(debounced, worker thread) and the Principled random-walk SSS alternative. ``build.py`` makes the
Blender data, ``ops.py`` the operators; no panel or Blender-only properties yet. The record
below is picked up once the engine registers the kind ``translucency``."""

from __future__ import annotations

from ...rig_template import BlenderRig
from . import ops

RIG = BlenderRig(
    kind="translucency",
    operator_classes=tuple(ops.CLASSES),
    unregister=ops.disable_live,
)
