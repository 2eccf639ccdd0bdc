"""Blender-only properties of the translucency rig, added to ``scene.acqlab.translucency``: the
picked mesh object (exported as the rig's mesh file), what its last check found, the model
folder Import reads, the imported object and the last validation's figures. The rig's own
values (``[object]``, ``[medium]``, ``[veins]``, ``[crack]``, ``[laser]``, ``[camera]``,
``[fit]``, ``[validation]``) are the generated tables beside them."""

from __future__ import annotations

import bpy
from bpy.props import PointerProperty, StringProperty

from ...schema_props import prop_name


def _is_mesh(self, obj) -> bool:
    return obj.type == "MESH"


def _on_mesh_object(self, context) -> None:
    # picking a mesh makes it the rig's object; clearing it leaves the preset as it is
    self.mesh_report = ""
    if self.mesh_object is not None:
        setattr(self.object, prop_name("preset"), "mesh")


EXTRA_PROPS = {
    "mesh_object": PointerProperty(
        type=bpy.types.Object,
        name="Mesh object",
        description="A mesh of this scene as the rig's object: checked closed and 2-manifold, "
        "then exported (modifiers applied, triangulated, mm, centred) to "
        "<rig name>_translucent.obj beside the rig file on Simulate, Save or Run",
        poll=_is_mesh,
        update=_on_mesh_object,
    ),
    "mesh_report": StringProperty(
        name="Mesh check",
        description="What the last check or export of the picked mesh found",
        default="",
    ),
    "exported_mesh": StringProperty(
        name="Exported mesh",
        description="The OBJ file the picked mesh was last exported to",
        subtype="FILE_PATH",
        default="",
    ),
    "model_dir": StringProperty(
        name="Model folder",
        description="The translucency model folder Import reads (empty: the last run's model/)",
        subtype="DIR_PATH",
        default="",
    ),
    "imported_object": PointerProperty(
        type=bpy.types.Object,
        name="Imported object",
        description="The object the last Import made (atlas mesh with the hierarchical BSSRDF)",
    ),
    "validation_summary": StringProperty(
        name="Validation",
        description="The last validation's figures (relative RMS of the relit model and of "
        "the best-fit dipole against the path-traced truth), one light per line",
        default="",
    ),
}
