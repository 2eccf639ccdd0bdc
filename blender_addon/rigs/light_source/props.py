"""Blender-only properties of the light-source rig, added to ``scene.acqlab.light_source``
(luminaire export, the light-field light import)."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, PointerProperty, StringProperty

MODE_ITEMS = [
    (
        "gobo",
        "Textured spots (Cycles)",
        "One spot light per filter centre projecting its gobo "
        "through a light node tree (eq. 6.13); Cycles only. Lit only inside the measured cone "
        "(the light that crossed the filter grid and reached M)",
    ),
    (
        "plain",
        "Plain spots (EEVEE)",
        "One plain spot light per filter centre with its power "
        "and mean colour, no gobo: a coarse stand-in for EEVEE, which ignores light node trees",
    ),
]


def _on_strength(self, context) -> None:
    if self.light_object is not None:
        from .build_light import set_strength

        set_strength(self.light_object, self.strength)


EXTRA_PROPS = {
    "luminaire_collection": PointerProperty(
        type=bpy.types.Collection,
        name="Luminaire",
        description="Collection whose objects make up the luminaire (emissive meshes, "
        "reflectors, lenses, Blender lights); empty: the active object",
    ),
    "luminaire_frame": PointerProperty(
        type=bpy.types.Object,
        name="Luminaire frame",
        description="Object (an empty) whose local frame is the luminaire frame: the luminaire "
        "emits towards its +Z; empty: the light's own frame (emits along -Z, turned to +Z) or "
        "the first object's",
    ),
    "model_dir": StringProperty(
        name="Model folder",
        description="Light-source model folder to import (default: the last run's model/); "
        "its validation.json, if any, gives the captured fraction of the forward power",
        subtype="DIR_PATH",
        default="",
    ),
    "import_mode": EnumProperty(
        name="Import as",
        description="How the light field becomes Blender lights",
        items=MODE_ITEMS,
        default="gobo",
    ),
    "far_field": BoolProperty(
        name="Far-field light",
        description="Also make a point light with the model's IES file (hidden from renders "
        "until Far Field is switched on)",
        default=True,
    ),
    "strength": FloatProperty(
        name="Strength",
        description="Scale of the light-field light's power (1 = as measured): sets the "
        "acqlab_strength property of the last imported light's empty, which drives every light",
        default=1.0,
        soft_min=0.0,
        soft_max=10.0,
        update=_on_strength,
    ),
    "light_object": PointerProperty(
        type=bpy.types.Object,
        name="Light-field light",
        description="The empty of the last imported light-field light",
    ),
    "luminaire_file": StringProperty(
        name="Luminaire file",
        description="The last exported luminaire file",
        subtype="FILE_PATH",
        default="",
    ),
}
