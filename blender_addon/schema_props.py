"""PropertyGroups generated from the engine's rig schemas.

For every rig kind and every table of its schema one PropertyGroup is made whose properties are
the table's keys (same names), with the Field's label, doc, min/max and choices. Panels grey
out the keys that the Field's ``active_when`` says the staged rig does not use
(:func:`..rig_template.draw_table`). So the Blender
staging of a rig and its rig file hold the same keys by construction; :mod:`.rig_bridge` moves
values between them.

Field kinds map to properties as follows:

- ``float`` → FloatProperty, ``int`` → IntProperty, ``bool`` → BoolProperty;
- ``str`` with choices → EnumProperty, ``str`` → StringProperty, ``path`` → StringProperty
  (a file path, relative to the rig file's folder);
- ``float_list`` and ``str_list`` → StringProperty holding the values separated by commas
  (e.g. ``0.07, 0.09``); list items may therefore not contain commas.

Blender stores floats in single precision and ints in 32 bits; :mod:`.rig_bridge` restores the
exact rig-file values (see there). A key that clashes with a name Blender reserves on
PropertyGroups gets a ``_value`` suffix (:func:`prop_name`).

Layout on the Scene (``scene.acqlab.<kind>``)::

    scene.acqlab.slanted_edge                 ACQLAB_PG_rig_slanted_edge
        .rig_name, .seed                      the rig file's name and seed
        .filepath                             the rig file last loaded or saved
        .run_dir                              the last job's folder (capture/, model/ ...)
        .target.edge_angle_deg ...            one PointerProperty per schema table
"""

from __future__ import annotations

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..engine import rigs
from ..engine.rigfile import Field

INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1
# Names that a PropertyGroup already has (or Python needs).
RESERVED = {"name", "rna_type", "bl_rna", "id_data", "keys", "values", "items", "get", "bl_idname"}
# Non-schema properties of each kind's group; schema sections may not use these names.
KIND_GROUP_KEYS = ("rig_name", "seed", "filepath", "run_dir", "source_json")
UNITS = {
    "_mm": "mm",
    "_deg": "°",
    "_px": "px",
    "_nm": "nm",
    "_e": "e⁻",
    "_s": "s",
}


def prop_name(key: str) -> str:
    """The property name of a rig key (the key itself unless Blender reserves it)."""
    return f"{key}_value" if key in RESERVED else key


def _unit(key: str) -> str:
    for suffix, unit in UNITS.items():
        if key.endswith(suffix):
            return unit
    return ""


def display_name(key: str, field: Field) -> str:
    text = field.label or key.replace("_", " ").capitalize()
    unit = _unit(key)
    return f"{text} ({unit})" if unit and unit not in text else text


def _description(key: str, field: Field, section: str) -> str:
    doc = field.doc or (field.label or key.replace("_", " ")).capitalize() + "."
    return f"{doc} Rig file: [{section}] {key} ({field.allowed()})"


def _choice_name(choice: str) -> str:
    return choice if "." in choice else choice.replace("_", " ").capitalize()


def _precision(field: Field) -> int:
    default = field.default if isinstance(field.default, float) else 0.0
    text = repr(default)
    decimals = len(text.split(".")[1]) if "." in text and "e" not in text else 2
    return max(2, min(5, decimals + 1))


def _on_update(self, context) -> None:
    # A staged value changed: the rig's update hook for this table (e.g. the slanted-edge
    # target object follows its placement), looked up in the rig's record.
    from .rigs import get

    rec = get(type(self).acqlab_kind)
    hook = rec.update_hooks.get(type(self).acqlab_section) if rec is not None else None
    if hook is not None:
        hook(self, context)


def field_property(section: str, key: str, field: Field):
    """The bpy property (deferred annotation) for one schema field."""
    name = display_name(key, field)
    desc = _description(key, field, section)
    kind = field.kind
    common = {"name": name, "description": desc, "update": _on_update}
    if kind == "float":
        kw = dict(common, precision=_precision(field))
        kw["default"] = 0.0 if field.required else float(field.default)
        if field.min is not None:
            kw["min"] = float(field.min)
        if field.max is not None:
            kw["max"] = float(field.max)
        return FloatProperty(**kw)
    if kind == "int":
        kw = dict(common)
        kw["default"] = 0 if field.required else int(field.default)
        kw["min"] = max(INT32_MIN, int(field.min)) if field.min is not None else INT32_MIN
        kw["max"] = min(INT32_MAX, int(field.max)) if field.max is not None else INT32_MAX
        kw["default"] = min(max(kw["default"], kw["min"]), kw["max"])
        return IntProperty(**kw)
    if kind == "bool":
        return BoolProperty(**common, default=bool(field.default is True))
    if kind == "str" and field.choices is not None:
        items = [(str(c), _choice_name(str(c)), f"{desc}: {c}") for c in field.choices]
        default = str(field.choices[0]) if field.required else str(field.default)
        return EnumProperty(**common, items=items, default=default)
    if kind == "str":
        return StringProperty(**common, default="" if field.required else str(field.default))
    if kind == "path":
        return StringProperty(
            **common, subtype="FILE_PATH", default="" if field.required else str(field.default)
        )
    if kind in ("float_list", "str_list"):
        default = [] if field.required else field.default
        return StringProperty(
            name=name,
            description=desc + ". Separate the values with commas",
            update=_on_update,
            default=", ".join(repr(v) if kind == "float_list" else str(v) for v in default),
        )
    raise ValueError(f"[{section}] {key}: unknown field kind {kind!r}")


def section_class_name(kind: str, section: str) -> str:
    return f"ACQLAB_PG_{kind}_{section}"


def make_section_class(
    kind: str, section: str, fields: dict[str, Field], _items: list[type] | None = None
) -> type:
    """The property group of one table; the item groups of its arrays of tables (``table_list``
    fields, each a ``CollectionProperty``) are made first and appended to ``_items`` so that
    they are registered before the group that holds them."""
    items = _items if _items is not None else []
    annotations = {}
    for k, f in fields.items():
        if f.kind == "table_list":
            item_cls = make_section_class(kind, f"{section}_{k}", f.items or {}, items)
            items.append(item_cls)
            annotations[prop_name(k)] = CollectionProperty(
                type=item_cls, name=display_name(k, f), description=_description(k, f, section)
            )
        else:
            annotations[prop_name(k)] = field_property(section, k, f)
    return type(
        section_class_name(kind, section),
        (bpy.types.PropertyGroup,),
        {
            "__annotations__": annotations,
            "__doc__": f"The [{section}] table of a {kind} rig file",
            "acqlab_kind": kind,
            "acqlab_section": section,
            "acqlab_fields": dict(fields),
        },
    )


def make_kind_class(kind: str, section_classes: dict[str, type], extra: dict | None = None):
    """The group ``scene.acqlab.<kind>``: name, seed and one pointer per schema table."""
    annotations = {
        "rig_name": StringProperty(
            name="Rig name", description="The rig file's name (its `name` key)", default="untitled"
        ),
        "seed": IntProperty(
            name="Seed",
            description="The rig file's random seed (0 to 4294967295; Blender shows seeds of "
            "2147483648 and more as negative numbers, two's complement)",
            default=0,
            min=INT32_MIN,
            max=INT32_MAX,
        ),
        "filepath": StringProperty(
            name="Rig file",
            description="The rig scene file last loaded or saved; its folder is where the rig's "
            "relative paths start",
            subtype="FILE_PATH",
            default="",
        ),
        "run_dir": StringProperty(
            name="Run folder",
            description="The folder of this rig's last job: rig.toml, capture/, model/, report/",
            subtype="DIR_PATH",
            default="",
        ),
        "source_json": StringProperty(
            name="Rig as loaded",
            description="The rig as last loaded or saved (JSON), so that values Blender stores "
            "in single precision are written back exactly when unchanged",
            default="",
            options={"HIDDEN"},
        ),
    }
    for section, cls in section_classes.items():
        if section in annotations or section in RESERVED:
            raise ValueError(f"{kind}: schema table name {section!r} clashes with a property name")
        annotations[section] = PointerProperty(
            type=cls,
            name=section.replace("_", " ").capitalize(),
            description=f"The [{section}] table of the rig file",
        )
    for key, prop in (extra or {}).items():
        if key in annotations:
            raise ValueError(f"{kind}: extra property {key!r} clashes with a rig table")
        annotations[key] = prop
    return type(
        f"ACQLAB_PG_rig_{kind}",
        (bpy.types.PropertyGroup,),
        {
            "__annotations__": annotations,
            "__doc__": f"Blender staging of a {kind} rig file",
            "acqlab_kind": kind,
            "acqlab_sections": list(section_classes),
        },
    )


def build_classes(extras: dict[str, dict] | None = None) -> tuple[list[type], dict[str, type]]:
    """All generated classes in registration order, and ``{kind: kind group class}``.

    ``extras`` adds Blender-only properties to a kind's group (``{kind: {name: property}}``),
    e.g. the slanted-edge target object and the imported results.
    """
    classes: list[type] = []
    kind_classes: dict[str, type] = {}
    for kind in rigs.kind_names():
        schema = rigs.get_kind(kind).schema
        items: list[type] = []
        sections = {s: make_section_class(kind, s, fields, items) for s, fields in schema.items()}
        classes += items + list(sections.values())
        kind_cls = make_kind_class(kind, sections, (extras or {}).get(kind))
        classes.append(kind_cls)
        kind_classes[kind] = kind_cls
    return classes, kind_classes
