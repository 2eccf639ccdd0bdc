"""Blender-only properties of the gonio-BRDF rig, added to ``scene.acqlab.gonio_brdf``: the
picked mesh object, the active row of the materials list, the model folder to import and the
imported object. The rig's own values (``[object]`` with its ``[[object.materials]]``,
``[light]``, ``[camera]`` ...) are the generated tables beside them."""

from __future__ import annotations

import bpy
from bpy.props import IntProperty, PointerProperty, StringProperty

from ...schema_props import prop_name


def _is_mesh(self, obj) -> bool:
    return obj.type == "MESH"


def _on_mesh_object(self, context) -> None:
    # picking a mesh makes it the rig's object; clearing it leaves the preset as it is
    if self.mesh_object is not None:
        setattr(self.object, prop_name("preset"), "mesh")


EXTRA_PROPS = {
    "mesh_object": PointerProperty(
        type=bpy.types.Object,
        name="Mesh object",
        description="A mesh of this scene as the rig's object: exported (modifiers applied, "
        "triangulated, mm, centred) to <rig name>_object.obj beside the rig file on Simulate "
        "or Run, its vertex groups / face sets as regions",
        poll=_is_mesh,
        update=_on_mesh_object,
    ),
    "material_index": IntProperty(
        name="Active material",
        description="The row of the materials list being edited",
        default=0,
        min=0,
    ),
    "model_dir": StringProperty(
        name="Model folder",
        description="The fitted model folder Import reads (empty: the last run's model/)",
        subtype="DIR_PATH",
        default="",
    ),
    "imported_object": PointerProperty(
        type=bpy.types.Object,
        name="Imported object",
        description="The object the last Import made (atlas mesh with the fitted material)",
    ),
    "exported_mesh": StringProperty(
        name="Exported mesh",
        description="The OBJ file the picked mesh was last exported to",
        subtype="FILE_PATH",
        default="",
    ),
}
