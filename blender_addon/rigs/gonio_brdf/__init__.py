"""The gonio-BRDF rig in Blender (thesis ch. 5): import of a fitted SVBRDF model folder.

``build.py`` holds :func:`build.import_svbrdf` (call it from an "Import BRDF model" operator).
Until the rig has ``ops.py``/``panels.py``/``props.py``, the record is a bare one (staging
properties and the Lab panel only); replace it with ``BlenderRig.from_folder(...)`` then.
"""

from __future__ import annotations

from ...rig_template import BlenderRig

RIG = BlenderRig(kind="gonio_brdf")
