"""Presets of rig values: named sets of ``{table: {key: value}}`` that a rig kind offers.

Each kind lists its presets in ``engine/rigs/<kind>/presets.py`` (``PRESETS``, a dict of
:class:`Preset`, and ``apply_preset(rig, name)``) and hands them to the spine as
``RigKind.presets``. The Blender extension draws the buttons from
the same table, so a script gets exactly what a button does::

    from engine.presets import apply_preset
    rig = apply_preset(default_rig("light_source"), "B_bellq30")
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .errors import BadInput


@dataclass(frozen=True)
class Preset:
    """Values a preset sets. ``group`` gathers presets that one row of buttons offers."""

    name: str
    label: str
    doc: str
    group: str
    values: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)


def table(*presets: Preset) -> dict[str, Preset]:
    """``{name: preset}``, refusing two presets of one name."""
    out: dict[str, Preset] = {}
    for p in presets:
        if p.name in out:
            raise ValueError(f"preset {p.name!r} listed twice")
        out[p.name] = p
    return out


def in_group(presets: Mapping[str, Preset], group: str) -> list[Preset]:
    return [p for p in presets.values() if p.group == group]


def apply(presets: Mapping[str, Preset], rig: dict, name: str) -> dict:
    """A copy of ``rig`` with the values of preset ``name`` set (``rig`` is not changed)."""
    if name not in presets:
        raise BadInput(f"preset {name!r}: unknown; allowed: {', '.join(presets)}")
    out = copy.deepcopy(rig)
    for section, values in presets[name].values.items():
        out.setdefault(section, {}).update(copy.deepcopy(dict(values)))
    return out


def presets_of(kind: str) -> dict[str, Preset]:
    """The presets of a rig kind (``RigKind.presets``; empty when it has none)."""
    from .rigs import get_kind

    return dict(get_kind(kind).presets)


def apply_preset(rig: dict, name: str) -> dict:
    """Apply a preset of ``rig["kind"]`` (see :func:`apply`)."""
    return apply(presets_of(rig["kind"]), rig, name)
