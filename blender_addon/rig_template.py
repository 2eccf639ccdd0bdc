"""The template every rig follows in Blender: one :class:`BlenderRig` record per rig kind.

A rig lives in ``blender_addon/rigs/<kind>/``:

- ``props.py``: Blender-only properties, added to the generated group ``scene.acqlab.<kind>``
  (the rig-file tables are generated from the engine's schema, :mod:`..schema_props`);
- ``ops.py``: its operators — job buttons are made by :func:`..ops.job_operator` (a
  :class:`..ops.RigJobOperator`), preset buttons by :func:`..ops.preset_operator`; every other
  operator is a thin call of a function in ``build*.py`` or the engine;
- ``panels.py``: its panels (subclass :class:`RigPanel`; :func:`draw_table` draws a schema
  table and greys out the keys the schema's ``active_when`` says are unused; :func:`draw_jobs`
  the job buttons and the run folder);
- ``build*.py``: Blender data from engine results (objects, meshes, lights, images);
- ``__init__.py``: ``RIG = BlenderRig.from_folder(kind, props, ops, panels, **hooks)``, the one
  thing the extension imports.

``blender_addon/rigs/__init__.py`` lists the records; registration loops over them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..engine.presets import in_group
from ..engine.rigfile import field_active
from . import jobs
from .schema_props import prop_name


@dataclass(frozen=True)
class BlenderRig:
    """What the extension needs to know about one rig kind.

    Hooks (all optional):

    - ``before_stage(context, group) -> list[str]``: objects → staged rig before a save or a
      job (warnings); may raise ``BadInput``;
    - ``after_load(context, group)``: after a rig file was loaded into the staging;
    - ``after_run(scene, group, verb, result) -> str``: in the main thread after a rig job
      (``run``, ``simulate``, ``fit``, ``validate``) succeeded; a message for the panel;
    - ``update_hooks``: ``{table: fn(table_group, context)}``, called when a staged value of
      that table changes;
    - ``register()`` / ``unregister()``: after the classes are registered / before they go.
    """

    kind: str
    property_classes: tuple[type, ...] = ()  # PropertyGroups the extra props point to
    extra_props: Mapping[str, Any] = field(default_factory=dict)  # on scene.acqlab.<kind>
    operator_classes: tuple[type, ...] = ()
    panel_classes: tuple[type, ...] = ()
    before_stage: Callable | None = None
    after_load: Callable | None = None
    after_run: Callable | None = None
    update_hooks: Mapping[str, Callable] = field(default_factory=dict)
    register: Callable | None = None
    unregister: Callable | None = None

    @classmethod
    def from_folder(cls, kind: str, props, ops, panels, **hooks) -> BlenderRig:
        """The record of a rig folder laid out as above: ``props.EXTRA_PROPS`` (and
        ``props.PROPERTY_CLASSES``, if any), ``ops.CLASSES``, ``panels.CLASSES``; ``hooks`` are
        the optional fields (``before_stage=...``, ``update_hooks=...``)."""
        return cls(
            kind=kind,
            property_classes=tuple(getattr(props, "PROPERTY_CLASSES", ())),
            extra_props=props.EXTRA_PROPS,
            operator_classes=tuple(ops.CLASSES),
            panel_classes=tuple(panels.CLASSES),
            **hooks,
        )

    @property
    def classes(self) -> list[type]:
        return [*self.property_classes, *self.operator_classes, *self.panel_classes]


def rig_group(context, kind: str):
    """The staging group ``scene.acqlab.<kind>``."""
    return getattr(context.scene.acqlab, kind)


class RigPanel:
    """Base of a rig's sidebar panels: shown while the Lab's rig kind is ``acqlab_kind``."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Acquisition Lab"
    acqlab_kind = ""

    @classmethod
    def poll(cls, context):
        scene = context.scene
        return (
            scene is not None and hasattr(scene, "acqlab") and scene.acqlab.kind == cls.acqlab_kind
        )


def staged_conditions(table_group, key: str) -> dict:
    """The staged values the ``active_when`` of ``key`` refers to, as a partial rig."""
    f = type(table_group).acqlab_fields[key]
    group = None
    values: dict[str, dict] = {}
    for path, _ in f.active_when or ():
        section, _, name = path.partition(".")
        if section == type(table_group).acqlab_section:
            sub = table_group
        else:
            group = group or getattr(table_group.id_data.acqlab, type(table_group).acqlab_kind)
            sub = getattr(group, section)
        values.setdefault(section, {})[name] = getattr(sub, prop_name(name))
    return values


def is_active(table_group, key: str) -> bool:
    """Whether the staged rig uses ``key`` of this table (the schema's ``active_when``)."""
    f = type(table_group).acqlab_fields[key]
    return f.active_when is None or field_active(f, staged_conditions(table_group, key))


def property_column(layout):
    """A column of properties with their labels beside them (property split, no decorators)."""
    col = layout.column()
    col.use_property_split = True
    col.use_property_decorate = False
    return col


def draw_table(layout, table_group, keys=None, exclude=()) -> None:
    """The keys of a staged rig table, greyed out where the staged rig does not use them."""
    fields = type(table_group).acqlab_fields
    col = property_column(layout)
    for key in keys or fields:
        if key in exclude:
            continue
        row = col.row()
        row.active = is_active(table_group, key)
        row.prop(table_group, prop_name(key))


def draw_jobs(layout, group, job_buttons, other_buttons=()) -> None:
    """A rig's row of job buttons (``(operator, icon)``; greyed out while a job runs), then
    ``other_buttons``, and the run folder of its last job with an Open Folder button."""
    row = layout.row(align=True)
    row.scale_y = 1.3
    sub = row.row(align=True)
    sub.enabled = not jobs.is_running()
    for op, icon in job_buttons:
        sub.operator(op, icon=icon)
    for op, icon in other_buttons:
        row.operator(op, icon=icon)
    if group.run_dir:
        row = layout.row()
        row.label(text=f"Run folder: {Path(group.run_dir).name}", icon="FILE_FOLDER")
        row.operator("acqlab.open_folder", text="", icon="FILEBROWSER").path = group.run_dir


def draw_rig_head(layout, context, kind: str, job_buttons, other_buttons=()):
    """The top of a rig's main panel: the rig's name and seed, then :func:`draw_jobs`.
    Returns the rig's staging group."""
    group = rig_group(context, kind)
    col = property_column(layout)
    col.prop(group, "rig_name")
    col.prop(group, "seed")
    draw_jobs(layout, group, job_buttons, other_buttons)
    return group


def draw_preset_buttons(layout, presets, group: str, operator: str, prop="preset", label=""):
    """A row of buttons, one per preset of ``group`` (labelled ``label`` in front, if given),
    each calling ``operator`` (a :func:`..ops.preset_operator`) with ``prop`` = its name."""
    row = layout.row(align=True)
    if label:
        row.label(text=label)
    for preset in in_group(presets, group):
        setattr(row.operator(operator, text=preset.label), prop, preset.name)
    return row


def stage_preset(group, preset) -> None:
    """Set the values of an engine preset (:class:`engine.presets.Preset`) in a staging group,
    as ``engine.presets.apply`` does on a rig dict."""
    from .rig_bridge import stage_table  # bpy-dependent; arrays of tables and lists

    for table, values in preset.values.items():
        sub = getattr(group, table)
        stage_table(sub, type(sub).acqlab_fields, values)


def preset_items(presets, groups: tuple[str, ...]) -> list[tuple[str, str, str]]:
    """EnumProperty items of the presets in ``groups``."""
    return [(p.name, p.label, p.doc) for p in presets.values() if p.group in groups]
