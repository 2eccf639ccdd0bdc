"""A Blender mesh object as the gonio-BRDF rig's object: its regions and an OBJ file.

Regions of a mesh (:func:`mesh_regions`, :func:`face_regions`):

- a **vertex group** holds a face when it holds all the face's vertices (weight > 0); the
  first such group in the object's order wins;
- otherwise the face's **face set** (the sculpt attribute ``.sculpt_face_set``, an int per
  face, Blender 4.2 and newer; absent until a face set is made), named ``face set <id>``;
- otherwise (Blender < 4.0 only) its **face map**;
- a face in none of these is in the region ``default`` (the name the OBJ reader gives faces
  before any group).

:func:`export_obj` writes the evaluated mesh (modifiers applied, world transform applied,
triangulated) in **millimetres** (Blender units are metres: × 1000), its bounding box centred
at the origin as ``engine.rigs.gonio_brdf.objects.normalise`` centres objects, one ``g
<region>`` group per region. Read back with ``objects.read_mesh``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MM_PER_M = 1000.0
FACE_SET_ATTRIBUTE = ".sculpt_face_set"
DEFAULT_REGION = "default"


def _face_sets(mesh) -> np.ndarray | None:
    """The face set of every polygon, or None where the mesh has none."""
    attrs = getattr(mesh, "attributes", None)
    attr = attrs.get(FACE_SET_ATTRIBUTE) if attrs is not None else None
    if attr is None or attr.domain != "FACE" or attr.data_type != "INT":
        return None
    values = np.zeros(len(mesh.polygons), np.int32)
    attr.data.foreach_get("value", values)
    return values


def _face_maps(obj, mesh) -> tuple[list[str], np.ndarray] | None:
    """Face maps (Blender < 4.0): their names and each polygon's index (-1: none)."""
    maps = getattr(obj, "face_maps", None)
    layers = getattr(mesh, "face_maps", None)
    if not maps or layers is None or len(layers) == 0:
        return None
    values = np.full(len(mesh.polygons), -1, np.int32)
    layers[0].data.foreach_get("value", values)
    return [m.name for m in maps], values


def face_regions(obj, mesh) -> tuple[list[str], np.ndarray]:
    """Region names and the region index of every polygon of ``mesh`` (``obj``'s data or its
    evaluated mesh; vertex group names come from ``obj``). See the module docstring."""
    npoly = len(mesh.polygons)
    names: list[str] = []
    region = np.full(npoly, -1, np.int64)
    groups = [g.name for g in obj.vertex_groups]
    if groups and len(mesh.vertices):
        member = np.zeros((len(mesh.vertices), len(groups)), bool)
        for v in mesh.vertices:
            for g in v.groups:
                if g.weight > 0.0 and g.group < len(groups):
                    member[v.index, g.group] = True
        loop_start = np.zeros(npoly, np.int64)
        loop_total = np.zeros(npoly, np.int64)
        mesh.polygons.foreach_get("loop_start", loop_start)
        mesh.polygons.foreach_get("loop_total", loop_total)
        loop_vert = np.zeros(len(mesh.loops), np.int64)
        mesh.loops.foreach_get("vertex_index", loop_vert)
        poly_of_loop = np.repeat(np.arange(npoly), loop_total)
        # a face is in a group when none of its loops' vertices is outside it
        outside = np.zeros((npoly, len(groups)), bool)
        np.logical_or.at(outside, poly_of_loop, ~member[loop_vert[: loop_total.sum()]])
        inside = ~outside & (loop_total > 0)[:, None]
        first = np.where(inside.any(1), inside.argmax(1), -1)
        for g, name in enumerate(groups):
            hit = first == g
            if hit.any():
                names.append(name)
                region[hit] = len(names) - 1
    sets = _face_sets(mesh)
    if sets is not None:
        for value in np.unique(sets[region < 0]):
            name = f"face set {int(value)}"
            names.append(name)
            region[(region < 0) & (sets == value)] = len(names) - 1
    maps = _face_maps(obj, mesh)
    if maps is not None:
        map_names, values = maps
        for value in np.unique(values[(region < 0) & (values >= 0)]):
            names.append(map_names[int(value)])
            region[(region < 0) & (values == value)] = len(names) - 1
    if (region < 0).any():
        names.append(DEFAULT_REGION)
        region[region < 0] = len(names) - 1
    return names, region


def mesh_regions(obj) -> list[str]:
    """The regions of a mesh object (its own mesh, no modifiers), in the export's order."""
    if obj is None or obj.type != "MESH":
        return []
    return face_regions(obj, obj.data)[0]


def triangles(obj, depsgraph):
    """The evaluated mesh of ``obj`` in world space (metres): vertices (V, 3), triangles
    (F, 3), the region of each triangle and the region names."""
    ev = obj.evaluated_get(depsgraph) if depsgraph is not None else obj
    mesh = ev.to_mesh()
    try:
        names, poly_region = face_regions(obj, mesh)
        if len(names) == 1 and names[0] == DEFAULT_REGION and ev is not obj:
            # the evaluated mesh may drop internal attributes (face sets): use the original's
            # when the modifiers kept the faces
            if len(obj.data.polygons) == len(mesh.polygons):
                names, poly_region = face_regions(obj, obj.data)
        mesh.calc_loop_triangles()
        nt = len(mesh.loop_triangles)
        tri = np.zeros(nt * 3, np.int64)
        mesh.loop_triangles.foreach_get("vertices", tri)
        tri_poly = np.zeros(nt, np.int64)
        mesh.loop_triangles.foreach_get("polygon_index", tri_poly)
        co = np.zeros(len(mesh.vertices) * 3, np.float64)
        mesh.vertices.foreach_get("co", co)
        m = np.array(ev.matrix_world, float)
        v = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
    finally:
        ev.to_mesh_clear()
    return v, tri.reshape(-1, 3), poly_region[tri_poly], names


def export_obj(obj, path: str | Path, depsgraph=None) -> dict:
    """Write ``obj`` as the rig's OBJ (module docstring); a summary: ``regions`` (names, in
    file order), ``faces``, ``vertices``, ``size_mm`` (largest bounding-box extent),
    ``centre_m`` (the world-space centre that went to the origin)."""
    v, f, reg, names = triangles(obj, depsgraph)
    if len(f) == 0:
        raise ValueError(f"{obj.name}: the mesh has no faces")
    used = np.unique(f)
    lo, hi = v[used].min(0), v[used].max(0)
    centre = 0.5 * (lo + hi)
    v_mm = (v - centre) * MM_PER_M
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {obj.name}: exported by Acquisition Lab (mm, centred, triangulated)"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v_mm]
    written = []
    for r, name in enumerate(names):
        sel = f[reg == r]
        if not len(sel):
            continue
        written.append(name)
        lines.append(f"g {name}")
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in sel]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return {
        "regions": written,
        "faces": int(len(f)),
        "vertices": int(len(v)),
        "size_mm": float((hi - lo).max() * MM_PER_M),
        "centre_m": [float(c) for c in centre],
    }
