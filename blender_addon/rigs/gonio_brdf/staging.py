"""The gonio-BRDF rig's Blender staging: the picked mesh → ``[object]`` (before a job or a
save), materials from the mesh's regions, and the hooks of the rig's record."""

from __future__ import annotations

from pathlib import Path

import bpy

from ....engine import runs
from ....engine.errors import BadInput
from ...props import output_root
from ...rig_bridge import rig_root
from ...schema_props import prop_name
from . import mesh_export

KIND = "gonio_brdf"
SIZE_RANGE_MM = (1.0, 5000.0)  # the schema's object.size_mm


def material_defaults() -> dict:
    """The schema's defaults of a ``[[object.materials]]`` table."""
    from ....engine.rigs.gonio_brdf.schema import MATERIAL_FIELDS

    return {k: f.default for k, f in MATERIAL_FIELDS.items() if k != "lobes" and not f.required}


def add_material(group, name: str, region: str = ""):
    """Append a material row with the schema's defaults; the new item."""
    from ...rig_bridge import stage_table

    item = group.object.materials.add()
    sub_fields = type(item).acqlab_fields
    stage_table(item, sub_fields, {**material_defaults(), "name": name, "region": region})
    group.material_index = len(group.object.materials) - 1
    return item


def regions_from_mesh(group) -> tuple[list[str], list[str]]:
    """One material per region of the picked mesh that no material covers yet: the regions
    found and those added."""
    obj = group.mesh_object
    if obj is None:
        raise BadInput("pick a mesh object first")
    regions = mesh_export.mesh_regions(obj)
    have = {getattr(m, prop_name("region")) for m in group.object.materials}
    added = []
    for r in regions:
        if r not in have:
            add_material(group, r, r)
            added.append(r)
    return regions, added


def export_path(context, group) -> Path:
    """``<rig name>_object.obj`` beside the rig file (no rig file: in the output folder)."""
    folder = rig_root(group) or output_root(context.scene.acqlab)
    return Path(folder) / f"{runs.slug(group.rig_name)}_object.obj"


def before_stage(context, group) -> list[str]:
    """With a picked mesh and ``object.preset = "mesh"``: export it and point the rig at the
    file (``mesh_file``, absolute; ``size_mm`` = its largest extent, so the engine keeps its
    size). Warnings: regions without a material."""
    obj = group.mesh_object
    if obj is None or getattr(group.object, prop_name("preset")) != "mesh":
        return []
    path = export_path(context, group)
    try:
        info = mesh_export.export_obj(obj, path, context.evaluated_depsgraph_get())
    except (OSError, ValueError) as exc:
        raise BadInput(f"{obj.name}: cannot export the mesh to {path} ({exc})") from None
    group.exported_mesh = str(path)
    setattr(group.object, prop_name("mesh_file"), str(path))
    warnings = []
    size = info["size_mm"]
    lo, hi = SIZE_RANGE_MM
    if not lo <= size <= hi:
        warnings.append(f"{obj.name}: {size:.4g} mm across; the rig takes {lo:g}-{hi:g} mm")
        size = min(max(size, lo), hi)
    setattr(group.object, prop_name("size_mm"), size)
    have = {getattr(m, prop_name("region")) for m in group.object.materials}
    missing = [r for r in info["regions"] if r not in have]
    if missing:
        warnings.append(
            f"{obj.name}: regions without a material: {', '.join(missing)} "
            "(press Regions from Mesh)"
        )
    return warnings


def after_run(scene, group, verb, result) -> str:
    """After a job that wrote the model (Fit, Validate, Run): Import finds it."""
    if verb not in ("fit", "validate", "run") or not group.run_dir:
        return ""
    group.model_dir = str(Path(group.run_dir) / "model")
    return f"model written to {group.model_dir}: press Import"


def model_folder(group) -> str:
    """The folder Import reads: the panel's field, else the last run's ``model/``."""
    if group.model_dir:
        return bpy.path.abspath(group.model_dir)
    return str(Path(group.run_dir) / "model") if group.run_dir else ""
