"""The rigs the extension knows: every engine rig kind, with its folder ``rigs/<kind>/``.

The list is the engine's registry (``engine/rigs/__init__.py``), so adding a rig takes one
registry line in all. Each folder exports ``RIG``, a :class:`~..rig_template.BlenderRig` record
(see :mod:`..rig_template` for what goes where). A kind without a folder yet gets a bare record:
its staging properties (generated from the schema) and the Lab panel's Load / Save / Run work,
it has no panel or buttons of its own.
"""

from __future__ import annotations

import importlib
import importlib.util

from ...engine import rigs as engine_rigs
from ..rig_template import BlenderRig

REGISTRY = tuple(engine_rigs.kind_names())


def _record(kind: str) -> BlenderRig:
    if importlib.util.find_spec(f".{kind}", __name__) is None:
        return BlenderRig(kind=kind)
    return importlib.import_module(f".{kind}", __name__).RIG


RIGS: list[BlenderRig] = [_record(n) for n in REGISTRY]


def get(kind: str) -> BlenderRig | None:
    """The record of ``kind`` (None for a name that is not an engine kind)."""
    return next((r for r in RIGS if r.kind == kind), None)
