"""Blender data of the slanted-edge rig: the target object and the imported scan.

- **Target**: "Create Target" builds the prism of ``engine/rigs/slanted_edge/target.py`` as a
  mesh (metres) with a diffuse grey material of the target's albedo, placed relative to the
  scanner empty by ``target_to_scanner``. The scanner empty's local frame is the scanner frame
  (camera at the origin looking along −z, y up, like a Blender camera). Editing the ``[target]``
  values moves and reshapes the object; moving or rotating the object in the viewport is taken
  back into ``offset_x_mm/offset_y_mm/distance_mm/yaw_deg/slant_deg`` when the rig is saved or
  simulated (a tilt the rig cannot express is dropped, with a warning).
- **Import**: the scan as a mesh (range grid triangulated; only quads/triangles whose corners
  are all valid, so holes stay holes), the plots as images, the MTF figures as numbers in
  ``scene.acqlab.slanted_edge.results``.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

from ... import rig_bridge
from ...lab_objects import lab_collection
from . import placement

KIND = "slanted_edge"
SUMMARY_KEYS = (
    "mtf50_cyc_per_mm",
    "mtf10_cyc_per_mm",
    "mtf_at_nyquist",
    "nyquist_cyc_per_mm",
    "sample_spacing_mm",
)


def target_table(group) -> dict:
    """The staged ``[target]`` values (no validation: Blender clamps to the schema's ranges)."""
    return rig_bridge.rig_dict(group)["target"]


# -- target object ---------------------------------------------------------------------------


def ensure_scanner(scene, group) -> bpy.types.Object:
    obj = group.scanner_object
    if obj is not None and obj.name in scene.objects:
        return obj
    obj = bpy.data.objects.new("AcqLab Scanner", None)
    obj.empty_display_type = "ARROWS"
    obj.empty_display_size = 0.05
    lab_collection(scene).objects.link(obj)
    # Look along world +Y with +Z up (the scanner's -z is the viewing direction). Setting the
    # world matrix (not rotation_euler) makes it valid at once, before any depsgraph update.
    obj.matrix_world = Matrix.Rotation(math.pi / 2, 4, "X")
    group.scanner_object = obj
    return obj


def _grey_material(albedo: float) -> bpy.types.Material:
    mat = bpy.data.materials.get("AcqLab Target Grey") or bpy.data.materials.new(
        "AcqLab Target Grey"
    )
    if mat.node_tree is None:  # Blender < 5 makes node trees on request only
        mat.use_nodes = True
    nodes = mat.node_tree.nodes
    diffuse = next((n for n in nodes if n.bl_idname == "ShaderNodeBsdfDiffuse"), None)
    output = next((n for n in nodes if n.bl_idname == "ShaderNodeOutputMaterial"), None)
    if diffuse is None or output is None:
        nodes.clear()
        diffuse = nodes.new("ShaderNodeBsdfDiffuse")
        output = nodes.new("ShaderNodeOutputMaterial")
        output.location = (250, 0)
        mat.node_tree.links.new(diffuse.outputs["BSDF"], output.inputs["Surface"])
    diffuse.inputs["Color"].default_value = (albedo, albedo, albedo, 1.0)
    diffuse.inputs["Roughness"].default_value = 1.0
    mat.diffuse_color = (albedo, albedo, albedo, 1.0)
    return mat


def _set_mesh(mesh: bpy.types.Mesh, vertices_m: np.ndarray, faces: np.ndarray) -> None:
    """Set a mesh's geometry; keeps the mesh when only vertex positions change."""
    if len(mesh.vertices) == len(vertices_m) and len(mesh.polygons) == len(faces):
        mesh.vertices.foreach_set("co", vertices_m.astype(np.float32).ravel())
    else:
        mesh.clear_geometry()
        mesh.from_pydata(vertices_m.tolist(), [], faces.tolist())
    mesh.update()


def place_target(group, obj=None) -> None:
    """Shape and place the target object from the staged ``[target]`` table."""
    from ....engine.rigs.slanted_edge.target import local_mesh, target_to_scanner

    obj = obj or group.target_object
    if obj is None or obj.type != "MESH":
        return
    target = target_table(group)
    vertices, faces = local_mesh(target)
    _set_mesh(obj.data, np.asarray(vertices) / rig_bridge.MM_PER_M, np.asarray(faces))
    scanner = group.scanner_object
    base = scanner.matrix_world if scanner is not None else Matrix.Identity(4)
    obj.matrix_world = base @ placement.scanner_matrix_m(target_to_scanner(target))
    mat = _grey_material(float(target["albedo"]))
    if not obj.data.materials:
        obj.data.materials.append(mat)
    else:
        obj.data.materials[0] = mat


def create_target(context, group) -> bpy.types.Object:
    scene = context.scene
    ensure_scanner(scene, group)
    obj = group.target_object
    if obj is None or obj.type != "MESH" or obj.name not in scene.objects:
        mesh = bpy.data.meshes.new("AcqLab Target")
        obj = bpy.data.objects.new("AcqLab Target", mesh)
        lab_collection(scene).objects.link(obj)
        group.target_object = obj
    place_target(group, obj)
    return obj


def on_target_change(section_group, context) -> None:
    """Update hook of every ``[target]`` value: keep the object in step with the numbers."""
    scene = section_group.id_data
    group = getattr(scene.acqlab, KIND, None) if hasattr(scene, "acqlab") else None
    if group is not None and group.target_object is not None:
        place_target(group)


def before_stage(context, group) -> list[str]:
    """Objects → rig before a save or a job: the target's viewport placement wins if moved."""
    obj, scanner = group.target_object, group.scanner_object
    if obj is None or scanner is None or obj.name not in context.scene.objects:
        return []
    context.view_layer.update()  # matrix_world is stale after scripted moves until an update
    changed, tilt = placement.sync_placement(group.target, scanner, obj)
    warnings = []
    if tilt > 0.01:
        warnings.append(
            f"target object {obj.name!r}: a tilt of {tilt:.2f}° about the scanner's x axis is "
            "not part of the rig and was dropped"
        )
    if changed or tilt > 0.01:
        place_target(group)  # snap the object to what the rig says
    return warnings


def after_load(context, group) -> None:
    if group.target_object is not None:
        place_target(group)


# -- scan import -----------------------------------------------------------------------------


def grid_faces(valid: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Vertex indices of the valid grid points and the faces of the range grid.

    Returns ``(index, [quads (Q,4), triangles (T,3)])`` where ``index`` is (H, W) with −1 at
    holes. A cell becomes a quad when its four corners are valid and a triangle when exactly
    three are; other cells stay open.
    """
    h, w = valid.shape
    index = np.full((h, w), -1, dtype=np.int64)
    index[valid] = np.arange(int(valid.sum()))
    if h < 2 or w < 2:
        return index, [np.zeros((0, 4), np.int64), np.zeros((0, 3), np.int64)]
    corners = np.stack(
        [index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]], axis=-1
    ).reshape(-1, 4)
    ok = corners >= 0
    count = ok.sum(axis=1)
    quads = corners[count == 4]
    tris = []
    for missing in range(4):
        sel = (count == 3) & ~ok[:, missing]
        keep = [k for k in (0, 1, 2, 3) if k != missing]
        tris.append(corners[sel][:, keep])
    return index, [quads, np.concatenate(tris, axis=0)]


def build_scan_mesh(name: str, points_mm: np.ndarray) -> bpy.types.Mesh:
    """A mesh of a range grid (H, W, 3) in mm with NaN holes: vertices in metres."""
    points_mm = np.asarray(points_mm, dtype=np.float64)
    valid = np.isfinite(points_mm).all(axis=-1)
    _, (quads, tris) = grid_faces(valid)
    verts = (points_mm[valid] / rig_bridge.MM_PER_M).astype(np.float32)
    # Face the scanner (+z of the scanner frame): flip the winding if the grid runs the other way.
    if len(quads):
        a, b, d = verts[quads[:, 0]], verts[quads[:, 1]], verts[quads[:, 3]]
        if np.cross(b - a, d - a)[:, 2].mean() < 0:
            quads = quads[:, ::-1]
            tris = tris[:, ::-1]
    elif len(tris):
        a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
        if np.cross(b - a, c - a)[:, 2].mean() < 0:
            tris = tris[:, ::-1]
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(verts))
    mesh.vertices.foreach_set("co", verts.ravel())
    loops = np.concatenate([quads.ravel(), tris.ravel()]).astype(np.int32)
    sizes = np.concatenate([np.full(len(quads), 4), np.full(len(tris), 3)]).astype(np.int32)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int32)
    mesh.loops.add(len(loops))
    mesh.loops.foreach_set("vertex_index", loops)
    mesh.polygons.add(len(sizes))
    if len(sizes):
        mesh.polygons.foreach_set("loop_start", starts)  # sizes follow from the starts
    mesh.update()
    mesh.validate()
    return mesh


def _replace_object(scene, name: str, mesh: bpy.types.Mesh, matrix) -> bpy.types.Object:
    obj = bpy.data.objects.get(name)
    if obj is not None and obj.type == "MESH":
        old = obj.data
        obj.data = mesh
        if old.users == 0:
            bpy.data.meshes.remove(old)
    else:
        obj = bpy.data.objects.new(name, mesh)
    coll = lab_collection(scene)
    if obj.name not in coll.objects:
        coll.objects.link(obj)
    obj.matrix_world = matrix
    return obj


def _number(value) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    return float(value) if ok else math.nan


def import_results(scene, model_dir: str | Path, meshes: bool = True) -> str:
    """Numbers, plots and (``meshes``) scan meshes of a slanted-edge model folder."""
    from ....engine.model import load_model

    model_dir = Path(model_dir)
    index, _arrays = load_model(model_dir, KIND)
    results = index.get("results", {})
    summary = results.get("summary", {})
    group = getattr(scene.acqlab, KIND)
    res = group.results
    for key in SUMMARY_KEYS:
        setattr(res, key, _number(summary.get(key)))
    res.points_used = int(summary.get("points_used") or 0)
    res.scans = int(summary.get("scans") or len(results.get("scans", [])))
    res.estimator = str(summary.get("estimator") or "")
    res.model_dir = str(model_dir)
    res.plots.clear()
    for name, path in (results.get("plots") or {}).items():
        if not Path(path).is_file():
            continue
        image = bpy.data.images.load(str(path), check_existing=True)
        image.reload()
        try:
            image.preview_ensure()
        except (RuntimeError, AttributeError):
            pass  # no previews without a UI; the Show button still works
        item = res.plots.add()
        item.name = name
        item.image = image
        item.filepath = str(path)
    made = []
    if meshes:
        from ....engine.rigs.slanted_edge.scanio import read_scan

        scans = results.get("scans") or []
        if not group.import_all_scans:
            scans = scans[:1]
        scanner = group.scanner_object
        matrix = scanner.matrix_world.copy() if scanner is not None else Matrix.Identity(4)
        for entry in scans:
            points = read_scan(entry["scan_file"])
            name = f"AcqLab Scan {entry['id']}"
            mesh = build_scan_mesh(name, points)
            made.append(_replace_object(scene, name, mesh, matrix).name)
        res.scan_objects = ", ".join(made)
    res.has_results = True
    m50 = res.mtf50_cyc_per_mm
    text = f"MTF50 {m50:.3g} cycles/mm" if math.isfinite(m50) else "MTF50 not reached"
    return text + (f", {len(made)} scan mesh(es)" if meshes else "")


def after_run(scene, group, verb, result) -> str:
    """After a job: a fit (Analyse, Run) brings its numbers and plots in (no meshes)."""
    if verb not in ("fit", "run") or not group.run_dir:
        return ""
    return import_results(scene, Path(group.run_dir) / "model", meshes=False)
