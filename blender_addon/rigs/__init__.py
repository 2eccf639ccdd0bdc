"""The registry of the rigs the extension knows: one folder per rig, one line here.

Each folder ``rigs/<kind>/`` exports ``RIG``, a :class:`~..rig_template.BlenderRig` record (see
:mod:`..rig_template` for what goes where). The extension registers whatever this list holds.
"""

from __future__ import annotations

import importlib

from ..rig_template import BlenderRig

REGISTRY = ("slanted_edge", "light_source")  # adding a rig: its folder name here

RIGS: list[BlenderRig] = [importlib.import_module(f".{n}", __name__).RIG for n in REGISTRY]


def get(kind: str) -> BlenderRig | None:
    """The record of ``kind`` (None for an engine kind without a Blender rig)."""
    return next((r for r in RIGS if r.kind == kind), None)
