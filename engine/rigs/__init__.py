"""The registry of rig kinds: one line per kind.

Each kind is a subpackage exposing ``KIND`` (a :class:`~engine.rigs.contract.RigKind`) and the
stage functions of :class:`~engine.rigs.contract.RigModule`. A kind is imported on first use
and checked against the contract then (:func:`~engine.rigs.contract.check_rig_module`); the
spine (CLI, API, pipeline, demo, tests) loops over :func:`kind_names` and never names a kind.
See ``docs/adding-a-rig.md``.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .contract import RigKind, RigVerb, check_rig_module

# kind name -> module path (relative to this package); imported lazily so that `--help` and
# the Blender add-on's registration import a rig's numerics only when they are used.
_KINDS = {
    "slanted_edge": ".slanted_edge",
    "light_source": ".light_source",
    "gonio_brdf": ".gonio_brdf",
    "translucency": ".translucency",
}
_checked: dict[str, ModuleType] = {}


class RigContractError(TypeError):
    """A registered rig kind breaks the rig contract (a programming error, not bad input)."""


def kind_names() -> list[str]:
    return list(_KINDS)


def get_module(name: str) -> ModuleType:
    """The rig package of kind ``name``, checked against the contract on first use."""
    if name not in _checked:
        module = importlib.import_module(_KINDS[name], __name__)
        problems = check_rig_module(module, name)
        if problems:
            raise RigContractError("; ".join(problems))
        _checked[name] = module
    return _checked[name]


def get_kind(name: str) -> RigKind:
    return get_module(name).KIND


def all_verbs() -> list[tuple[str, RigVerb]]:
    """Every rig-specific CLI verb as ``(kind, verb)``, in registry order."""
    return [(k, v) for k in kind_names() for v in get_kind(k).verbs]


def api_functions() -> dict[str, object]:
    """Rig-specific API functions by name (``engine.mtf`` ...)."""
    return {v.api.__name__: v.api for _, v in all_verbs() if v.api is not None}
