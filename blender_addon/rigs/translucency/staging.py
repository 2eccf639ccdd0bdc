"""The translucency rig's Blender staging: the picked mesh → ``[object]`` (checked, exported as
the rig's mesh file before a job or a save), and the hooks of the rig's record.

The light walks inside the object's volume, so the engine takes one closed, consistently
oriented 2-manifold (``engine.rigs.translucency.mesh_prep.check_closed_manifold``). The rig's
own check (``check_rig``) cannot read a mesh file (it has no rig folder), so a broken mesh file
is found only when the capture plans its frames; a picked mesh is therefore checked here, with
the engine's function, before anything is written or started:

- the evaluated mesh (modifiers applied) in world space, triangulated, loose vertices dropped;
- refused: no faces, open (boundary edges), non-manifold (an edge of three or more faces),
  inconsistently oriented, zero-area faces (each problem on its own line, then a hint);
- repaired with a warning: faces oriented inward (the whole mesh flipped);
- warned: several separate parts (the walk takes their union).

:func:`export_mesh` writes it as OBJ in millimetres, its bounding box centred at the origin
(the engine centres objects the same way), and ``[object] size_mm`` becomes its largest extent
so that the engine keeps the object's size.
"""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import numpy as np

from ....engine import runs
from ....engine.errors import BadInput
from ...props import output_root
from ...rig_bridge import rig_root
from ...schema_props import prop_name

KIND = "translucency"
MM_PER_M = 1000.0
MESH_HINT = (
    "the translucent medium fills the mesh's volume: make it one watertight surface "
    "(Mesh › Clean Up › Merge by Distance / Fill Holes, or the 3D-Print Toolbox), or pick a "
    "preset object"
)


def size_range_mm() -> tuple[float, float]:
    """The schema's range of ``[object] size_mm``."""
    from ....engine.rigs.translucency.schema import SCHEMA

    f = SCHEMA["object"]["size_mm"]
    return float(f.min), float(f.max)


def mesh_triangles(obj, depsgraph=None) -> tuple[np.ndarray, np.ndarray]:
    """The evaluated mesh of ``obj`` in world space, millimetres: vertices (V, 3) used by a
    face and triangles (F, 3)."""
    ev = obj.evaluated_get(depsgraph) if depsgraph is not None else obj
    mesh = ev.to_mesh()
    try:
        mesh.calc_loop_triangles()
        nt = len(mesh.loop_triangles)
        tri = np.zeros(nt * 3, np.int64)
        mesh.loop_triangles.foreach_get("vertices", tri)
        co = np.zeros(len(mesh.vertices) * 3, np.float64)
        mesh.vertices.foreach_get("co", co)
        m = np.array(ev.matrix_world, float)
    finally:
        ev.to_mesh_clear()
    v = (co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]) * MM_PER_M
    f = tri.reshape(-1, 3)
    used = np.unique(f)
    remap = np.full(len(v), -1, np.int64)
    remap[used] = np.arange(len(used))
    return v[used], remap[f]


def _parts(n_vertices: int, f: np.ndarray) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    return int(connected_components(adj, directed=False)[0])


def check_mesh(obj, depsgraph=None) -> dict:
    """Check a mesh object as the rig's object (module docstring); raises ``BadInput`` listing
    every problem. Returns ``vertices`` (mm, centred) and ``faces`` (outward), ``size_mm``,
    ``centre_m``, ``flipped``, ``parts`` and ``warnings``."""
    from ....engine.rigs.translucency.mesh_prep import check_closed_manifold, triangle_areas
    from ....engine.rigs.translucency.objects import volume

    where = f"mesh object {obj.name!r}"
    if obj.type != "MESH":
        raise BadInput(f"{where}: is a {obj.type.lower()}, not a mesh")
    v, f = mesh_triangles(obj, depsgraph)
    if len(f) == 0:
        raise BadInput([f"{where}: the mesh has no faces", MESH_HINT])
    lo, hi = v.min(0), v.max(0)
    size = float((hi - lo).max())
    problems: list[str] = []
    try:
        check_closed_manifold(v, f, where)
    except BadInput as exc:
        problems += list(exc.problems)
    n_flat = int((triangle_areas(v, f) <= 1e-9 * max(size, 1e-12) ** 2).sum())
    if n_flat:
        problems.append(
            f"{where}: {n_flat} zero-area (degenerate) faces; the engine drops them, which "
            "opens the mesh"
        )
    if problems:
        raise BadInput([*problems, MESH_HINT])
    warnings = []
    flipped = volume(v, f) < 0
    if flipped:
        f = f[:, ::-1].copy()
        warnings.append(f"{where}: its faces pointed inward; exported flipped (outward)")
    parts = _parts(len(v), f)
    if parts > 1:
        warnings.append(
            f"{where}: {parts} separate parts; the light walks in their union, and parts that "
            "intersect put internal surfaces in the walk (join them into one surface)"
        )
    centre = 0.5 * (lo + hi)
    return {
        "vertices": v - centre,
        "faces": f,
        "size_mm": size,
        "centre_m": [float(c) / MM_PER_M for c in centre],
        "flipped": bool(flipped),
        "parts": parts,
        "warnings": warnings,
    }


REPORT_OK = "OK: "  # how a mesh report of a mesh the rig takes begins


def problems_text(exc: BadInput) -> str:
    """The problems of a refused mesh on one line (the hint left out), for the panel."""
    return "refused: " + "; ".join(p for p in exc.problems if p != MESH_HINT)


def mesh_summary(obj, info: dict) -> str:
    return (
        f"{REPORT_OK}{obj.name}: closed 2-manifold, {len(info['vertices'])} vertices, "
        f"{len(info['faces'])} triangles, {info['size_mm']:.4g} mm across"
    )


def write_obj(path: Path, name: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {name}: exported by Acquisition Lab (mm, centred, triangulated, outward)"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def export_path(context, group) -> Path:
    """``<rig name>_translucent.obj`` beside the rig file (no rig file: in the output
    folder)."""
    folder = rig_root(group) or output_root(context.scene.acqlab)
    return Path(folder) / f"{runs.slug(group.rig_name)}_translucent.obj"


def export_mesh(context, group) -> list[str]:
    """Check the picked mesh and write it as the rig's mesh file (absolute ``mesh_file``,
    ``size_mm`` = its largest extent); warnings. ``BadInput`` for a mesh the rig refuses."""
    obj = group.mesh_object
    try:
        info = check_mesh(obj, context.evaluated_depsgraph_get())
    except BadInput as exc:
        group.mesh_report = problems_text(exc)
        raise
    path = export_path(context, group)
    try:
        write_obj(path, obj.name, info["vertices"], info["faces"])
    except OSError as exc:
        raise BadInput(f"{obj.name}: cannot export the mesh to {path} ({exc})") from None
    group.exported_mesh = str(path)
    setattr(group.object, prop_name("mesh_file"), str(path))
    warnings = list(info["warnings"])
    size = info["size_mm"]
    lo, hi = size_range_mm()
    if not lo <= size <= hi:
        warnings.append(f"{obj.name}: {size:.4g} mm across; the rig takes {lo:g}-{hi:g} mm")
        size = min(max(size, lo), hi)
    setattr(group.object, prop_name("size_mm"), size)
    group.mesh_report = mesh_summary(obj, info)
    return warnings


def before_stage(context, group) -> list[str]:
    """With a picked mesh and ``object.preset = "mesh"``: check and export it (above)."""
    if group.mesh_object is None or getattr(group.object, prop_name("preset")) != "mesh":
        return []
    return export_mesh(context, group)


def after_load(context, group) -> None:
    """A loaded rig file's object wins over a picked mesh (which would be exported over its
    ``mesh_file`` on the next job), unless the file names the very mesh file this mesh was
    exported to (a rig saved from this scene)."""
    if group.mesh_object is None:
        return
    obj = group.object
    mesh_file = getattr(obj, prop_name("mesh_file"))
    same = False
    if getattr(obj, prop_name("preset")) == "mesh" and mesh_file and group.exported_mesh:
        path = Path(mesh_file)
        if not path.is_absolute():
            path = (rig_root(group) or Path.cwd()) / path
        same = path.resolve() == Path(group.exported_mesh).resolve()
    if not same:
        group.mesh_object = None


def validation_lines(model_dir: Path) -> list[str]:
    """The validation's headline figures (``model/validation.json``), one line per light:
    relative RMS of the relit model and of the best-fit dipole against the truth."""
    try:
        v = json.loads((Path(model_dir) / "validation.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    relit, dipole = v.get("relit_rel_rms", {}), v.get("dipole_rel_rms", {})
    noise = v.get("truth_noise_rel_rms", {})
    lines = []
    for light, err in relit.items():
        text = f"{light.replace('_', ' ')}: model {err:.3f}"
        if light in dipole:
            text += f", dipole {dipole[light]:.3f}"
        if light in noise:
            text += f" (truth noise {noise[light]:.3f})"
        lines.append(text)
    return lines


def after_run(scene, group, verb, result) -> str:
    """After a job: the model folder for Import (Fit, Run) and the validation's figures
    (Validate, Run)."""
    if not group.run_dir:
        return ""
    run_dir = Path(group.run_dir)
    if verb == "simulate":
        return "capture written: press Fit"
    message = ""
    if verb in ("fit", "validate", "run"):
        group.model_dir = str(run_dir / "model")
        message = f"model written to {group.model_dir}: press Import"
    if verb in ("validate", "run"):
        lines = validation_lines(run_dir / "model")
        group.validation_summary = "\n".join(lines)
        if lines:
            message = "relative RMS vs truth: " + "; ".join(lines)
    return message


def model_folder(group) -> str:
    """The folder Import reads: the panel's field, else the last run's ``model/``."""
    if group.model_dir:
        return bpy.path.abspath(group.model_dir)
    return str(Path(group.run_dir) / "model") if group.run_dir else ""
