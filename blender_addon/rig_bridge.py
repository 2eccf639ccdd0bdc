"""Rig dict ↔ Blender staging properties.

Exactness. Blender keeps floats in single precision and ints in 32 bits, so the staging keeps
the rig as last loaded or saved (``source_json``): a float whose single-precision value is
unchanged is written back with its original double value, a changed one with the shortest
decimal that Blender's value rounds to. Seeds of 2^31 and more are kept as negative int32
(two's complement). Lists are comma-separated text (see :mod:`.schema_props`). So loading a rig
file and saving it again gives the same TOML tables.

Units: Blender metres ↔ rig millimetres (one Blender unit is one metre; the scene's unit
scale is not applied). Object placement of a rig lives with the rig
(``rigs/slanted_edge/placement.py``).
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import bpy

from ..engine.errors import BadInput
from ..engine.rigfile import SCHEMA_VERSION, validate_rig
from .schema_props import INT32_MAX, prop_name

MM_PER_M = 1000.0


# -- scalar conversions ----------------------------------------------------------------------


def f32(x: float) -> float:
    """``x`` rounded to single precision, as Blender stores it."""
    return struct.unpack("f", struct.pack("f", float(x)))[0]


def shortest_f32(x: float) -> float:
    """The shortest decimal whose single-precision value equals Blender's ``x``."""
    target = f32(x)
    for digits in range(1, 10):
        candidate = float(f"{target:.{digits}g}")
        if f32(candidate) == target:
            return candidate
    return target


def seed_to_blender(seed: int) -> int:
    return seed - 2**32 if seed > INT32_MAX else seed


def seed_from_blender(value: int) -> int:
    return value + 2**32 if value < 0 else value


def _list_problem(values: list) -> str | None:
    for v in values:
        text = str(v)
        if "," in text or text != text.strip() or not text:
            return (
                f"{v!r}: Blender stages lists as comma-separated text, so items may not be "
                "empty, contain commas or start or end with spaces"
            )
    return None


def _split(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


# -- rig dict <-> staging properties ---------------------------------------------------------


def sections(group) -> list[str]:
    return list(type(group).acqlab_sections)


def _list_problems(fields: dict, table: dict, where: str, problems: list[str]) -> None:
    for key, field in fields.items():
        if field.kind == "table_list":
            for j, item in enumerate(table.get(key, [])):
                _list_problems(field.items or {}, item, f"{where} {key}[{j}]", problems)
        elif field.kind.endswith("_list"):
            why = _list_problem(table.get(key, []))
            if why:
                problems.append(f"{where} {key}: {why}")


def _stage_table(sub, fields: dict, table: dict) -> None:
    """Set the properties of one staged table (or one item of an array of tables)."""
    for key, field in fields.items():
        if key not in table:
            continue
        value = table[key]
        if field.kind == "table_list":
            coll = getattr(sub, prop_name(key))
            coll.clear()
            for item in value:
                _stage_table(coll.add(), field.items or {}, item)
            continue
        if field.kind == "float_list":
            value = ", ".join(repr(float(v)) for v in value)
        elif field.kind == "str_list":
            value = ", ".join(value)
        elif field.kind == "float":
            value = float(value)
        setattr(sub, prop_name(key), value)


stage_table = _stage_table  # public: presets stage their tables with it


def stage_rig(group, rig: dict, filepath: str | os.PathLike | None = None) -> None:
    """Copy a validated rig into its kind's staging group (``scene.acqlab.<kind>``)."""
    problems: list[str] = []
    for section in sections(group):
        sub = getattr(group, section)
        _list_problems(type(sub).acqlab_fields, rig[section], f"[{section}]", problems)
    if problems:
        raise BadInput([f"{filepath or '<rig>'}: {p}" for p in problems])
    for section in sections(group):
        sub = getattr(group, section)
        _stage_table(sub, type(sub).acqlab_fields, rig[section])
    group.rig_name = rig["name"]
    group.seed = seed_to_blender(rig["seed"])
    group.source_json = json.dumps(rig)
    if filepath is not None:
        group.filepath = str(filepath)


def _path_value(text: str, root: Path | None) -> str:
    """A path property as the rig file wants it: relative to the rig file's folder."""
    if not text.startswith("//") and not os.path.isabs(text):
        return text.replace("\\", "/")
    absolute = Path(bpy.path.abspath(text)).resolve()
    if root is None:
        return str(absolute)
    try:
        return os.path.relpath(absolute, root.resolve()).replace("\\", "/")
    except ValueError:  # another drive on Windows
        return str(absolute)


def rig_dict(group, root: str | os.PathLike | None = None) -> dict:
    """The staged rig as a plain (unvalidated) dict; ``root``: folder paths are relative to."""
    kind = type(group).acqlab_kind
    root_path = Path(root) if root is not None else None
    try:
        original = json.loads(group.source_json) if group.source_json else {}
    except ValueError:
        original = {}
    if original.get("kind") != kind:
        original = {}
    rig = {
        "schema": SCHEMA_VERSION,
        "kind": kind,
        "name": group.rig_name,
        "seed": seed_from_blender(group.seed),
    }
    for section in sections(group):
        sub = getattr(group, section)
        before = original.get(section, {})
        rig[section] = _table_dict(sub, type(sub).acqlab_fields, before, root_path)
    return rig


def _table_dict(sub, fields: dict, before: dict, root_path: Path | None) -> dict:
    """One staged table (or item of an array of tables) as rig-file values."""
    table = {}
    if not isinstance(before, dict):
        before = {}
    for key, field in fields.items():
        value = getattr(sub, prop_name(key))
        if field.kind == "table_list":
            old = before.get(key)
            old = old if isinstance(old, list) else []
            value = [
                _table_dict(item, field.items or {}, old[j] if j < len(old) else {}, root_path)
                for j, item in enumerate(value)
            ]
        elif field.kind == "float":
            old = before.get(key)
            exact = isinstance(old, (int, float)) and not isinstance(old, bool)
            value = float(old) if exact and f32(old) == f32(value) else shortest_f32(value)
        elif field.kind == "float_list":
            try:
                value = [float(v) for v in _split(value)]
            except ValueError:
                value = _split(value)  # validation names the bad entry
        elif field.kind == "str_list":
            value = _split(value)
        elif field.kind == "path":
            value = _path_value(value, root_path)
        table[key] = value
    return table


def staged_rig(group, root: str | os.PathLike | None = None, source: str | None = None) -> dict:
    """The staged rig, validated (raises :class:`BadInput` naming every problem)."""
    where = source or f"Blender staging of the {type(group).acqlab_kind} rig"
    return validate_rig(rig_dict(group, root), source=where, root=root)


def remember(group, rig: dict, filepath: str | os.PathLike | None = None) -> None:
    """After a save: the file's values become the reference for exact floats."""
    group.source_json = json.dumps(rig)
    if filepath is not None:
        group.filepath = str(filepath)


def rig_root(group) -> Path | None:
    """The folder the staged rig's relative paths start from (the rig file's folder)."""
    if group.filepath:
        return Path(bpy.path.abspath(group.filepath)).resolve().parent
    return None
