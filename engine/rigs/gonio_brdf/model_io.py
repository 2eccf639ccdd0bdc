"""The gonio-BRDF model folder: a spatially varying Lafortune BRDF on a texture atlas.

Layout (docs/gonio-brdf-interfaces.md, "model_io.py"), written by :func:`write_svbrdf_model`
through :func:`engine.model.write_model` (kind ``"gonio_brdf"``):

- ``model.json``: ``results`` with ``colour_space``, ``clusters`` (one
  :meth:`LafortuneModel.to_table` per cluster, channels X, Y, Z), ``atlas_px`` (W, H),
  ``mesh_file = "atlas_mesh.obj"``, ``weight_files`` and whatever else the fit reports;
- ``arrays.npz``: ``atlas_vertices`` (Va, 3) mm, ``atlas_faces`` (F, 3), ``atlas_uv`` (Va, 2)
  in [0, 1] (u right, v up; texel row i, column j has its centre at u = (j + 0.5)/W,
  v = 1 − (i + 0.5)/H), ``weights`` (H, W, K) float32 ≥ 0, ``texel_mask`` (H, W) bool;
- ``atlas_mesh.obj`` (``v``, ``vt``, ``f v/vt``; same vertices, UVs and faces) and
  ``weights_{g}.exr`` (RGBA float32; clusters 4g … 4g+3, unused channels 0; EXR row 0 is the
  top of the atlas, v = 1 − 0.5/H) for Blender and other tools.

:func:`read_svbrdf_model` reads the folder back from ``arrays.npz`` and ``model.json`` (no
bpy; the OBJ and EXRs are only checked to exist) and raises :class:`BadInput` naming the file
and key of whatever is wrong.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...atomic import atomic_path, write_text
from ...errors import BadInput
from ...model import INDEX, load_model, write_model
from .lafortune import LafortuneModel

KIND = "gonio_brdf"
COLOUR_SPACE = "CIE XYZ (D50 PCS), perfect diffuser Y = 1"
MESH_FILE = "atlas_mesh.obj"
UNITS = {"atlas_vertices": "mm", "brdf": "1/sr", "colour": COLOUR_SPACE}
ARRAY_NAMES = ("atlas_vertices", "atlas_faces", "atlas_uv", "weights", "texel_mask")


@dataclass
class SvbrdfModel:
    """A fitted spatially varying Lafortune BRDF (docs/gonio-brdf-interfaces.md)."""

    clusters: list[LafortuneModel]  # channels X, Y, Z
    vertices: np.ndarray  # (Va, 3) float64, mm
    faces: np.ndarray  # (F, 3) int64, counter-clockwise seen from outside
    uv: np.ndarray  # (Va, 2) float64 in [0, 1], u right, v up
    weights: np.ndarray  # (H, W, K) float32 >= 0
    mask: np.ndarray  # (H, W) bool: texels that were fitted
    # (F, 3, 3) shading normal at each face corner (smooth shading, as the capture was
    # rendered); None: the faces' geometric normals
    normals: np.ndarray | None = None

    @property
    def atlas_px(self) -> tuple[int, int]:
        """(W, H) of the weight atlas."""
        return int(self.weights.shape[1]), int(self.weights.shape[0])


def weight_file_names(k: int) -> list[str]:
    """``weights_{g}.exr`` for the ceil(K / 4) groups of four clusters."""
    return [f"weights_{g}.exr" for g in range((k + 3) // 4)]


FIELD_NAMES = {k: k for k in ("vertices", "faces", "uv", "weights", "mask")}
ARRAY_KEYS = dict(zip(FIELD_NAMES, ARRAY_NAMES, strict=True))  # field → key in arrays.npz


def check_model(model: SvbrdfModel, where: str = "model", names: dict | None = None) -> None:
    """Shapes, ranges and finiteness of an :class:`SvbrdfModel` (BadInput, all at once).

    Messages read ``{where}.{name}``, ``name`` from ``names`` (default: the field names)."""
    n = {**FIELD_NAMES, **(names or {})}
    p: list[str] = []
    v, f, uv, w, m = model.vertices, model.faces, model.uv, model.weights, model.mask
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3 or not np.isfinite(v).all():
        p.append(f"{where}.{n['vertices']}: shape {v.shape}: expected finite (Va >= 3, 3)")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or f.dtype.kind not in "iu":
        p.append(
            f"{where}.{n['faces']}: shape {f.shape} dtype {f.dtype}: expected integer (F >= 1, 3)"
        )
    elif v.ndim == 2 and (f.min() < 0 or f.max() >= len(v)):
        p.append(f"{where}.{n['faces']}: indices {f.min()}..{f.max()} outside 0..{len(v) - 1}")
    if uv.shape != (len(v), 2) or not np.isfinite(uv).all():
        p.append(f"{where}.{n['uv']}: shape {uv.shape}: expected finite ({len(v)}, 2)")
    elif uv.min() < 0 or uv.max() > 1:
        p.append(f"{where}.{n['uv']}: values {uv.min():.4g}..{uv.max():.4g} outside [0, 1]")
    if w.ndim != 3 or w.shape[2] != len(model.clusters) or w.dtype != np.float32:
        p.append(
            f"{where}.{n['weights']}: shape {w.shape} dtype {w.dtype}: expected float32 "
            f"(H, W, K = {len(model.clusters)} clusters)"
        )
    elif not np.isfinite(w).all() or (w < 0).any():
        p.append(f"{where}.{n['weights']}: expected finite values >= 0")
    if m.dtype != bool or m.shape != w.shape[:2]:
        p.append(
            f"{where}.{n['mask']}: shape {m.shape} dtype {m.dtype}: expected bool {w.shape[:2]}"
        )
    if not model.clusters:
        p.append(f"{where}.clusters: empty: expected at least one Lafortune model")
    if p:
        raise BadInput(p)


def _write_obj(path: Path, vertices: np.ndarray, uv: np.ndarray, faces: np.ndarray) -> None:
    lines = ["# Acquisition Lab gonio_brdf atlas mesh (mm; vt: atlas u right, v up)"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
    lines += [f"vt {u:.9g} {t:.9g}" for u, t in uv]
    lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in faces + 1]
    write_text(path, "\n".join(lines) + "\n")


def _write_rgba_exr(path: Path, rgba: np.ndarray) -> None:
    import OpenEXR

    rgba = np.ascontiguousarray(rgba, dtype=np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, {"RGBA": rgba}) as f:
            f.write(str(tmp))


def read_weight_exr(path: str | Path) -> np.ndarray:
    """The (H, W, 4) float32 RGBA of one ``weights_{g}.exr``."""
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "RGBA" in ch:
            return np.asarray(ch["RGBA"].pixels, dtype=np.float32)
        return np.stack([np.asarray(ch[c].pixels, np.float32) for c in "RGBA"], axis=-1)


def write_svbrdf_model(
    model_dir: str | Path, model: SvbrdfModel, capture_root, results: dict[str, Any]
) -> Path:
    """Write the model folder (OBJ and EXRs first, then ``arrays.npz`` and ``model.json``).

    ``results`` (the fit's figures: ``texels_fitted``, ``characterisation`` …) is copied and
    completed with ``colour_space``, ``clusters``, ``atlas_px``, ``mesh_file`` and
    ``weight_files``.
    """
    model = SvbrdfModel(
        clusters=list(model.clusters),
        vertices=np.asarray(model.vertices, dtype=np.float64),
        faces=np.asarray(model.faces, dtype=np.int64),
        uv=np.asarray(model.uv, dtype=np.float64),
        weights=np.asarray(model.weights, dtype=np.float32),
        mask=np.asarray(model.mask, dtype=bool),
        normals=None if model.normals is None else np.asarray(model.normals, np.float64),
    )
    check_model(model)
    if model.normals is not None and model.normals.shape != (len(model.faces), 3, 3):
        raise BadInput(
            f"model.normals: shape {model.normals.shape}; expected ({len(model.faces)}, 3, 3)"
        )
    root = Path(model_dir)
    root.mkdir(parents=True, exist_ok=True)
    _write_obj(root / MESH_FILE, model.vertices, model.uv, model.faces)
    k = len(model.clusters)
    names = weight_file_names(k)
    h, w = model.weights.shape[:2]
    for g, name in enumerate(names):
        rgba = np.zeros((h, w, 4), np.float32)
        part = model.weights[..., 4 * g : 4 * g + 4]
        rgba[..., : part.shape[2]] = part
        _write_rgba_exr(root / name, rgba)
    res = dict(results)
    res.update(
        colour_space=COLOUR_SPACE,
        clusters=[c.to_table() for c in model.clusters],
        atlas_px=[w, h],
        mesh_file=MESH_FILE,
        weight_files=names,
    )
    return write_model(
        root,
        KIND,
        capture_root=capture_root,
        units=dict(UNITS),
        results=res,
        arrays={
            "atlas_vertices": model.vertices,
            "atlas_faces": model.faces,
            "atlas_uv": model.uv,
            "weights": model.weights,
            "texel_mask": model.mask,
            **({} if model.normals is None else {"atlas_corner_normals": model.normals}),
        },
        extra_files=[MESH_FILE, *names],
    )


def read_svbrdf_model(model_dir: str | Path) -> SvbrdfModel:
    """Read and check a gonio-BRDF model folder (BadInput naming the file and key)."""
    root = Path(model_dir)
    index, arrays = load_model(root, kind=KIND)
    where = root / INDEX
    problems: list[str] = []
    missing = [n for n in ARRAY_NAMES if n not in arrays]
    problems += [f"{where}: arrays.{n}: missing" for n in missing]
    res = index.get("results")
    if not isinstance(res, dict):
        raise BadInput(problems + [f"{where}: results: missing or not an object"])
    if res.get("colour_space") != COLOUR_SPACE:
        problems.append(
            f"{where}: results.colour_space = {res.get('colour_space')!r}: expected "
            f"{COLOUR_SPACE!r}"
        )
    tables = res.get("clusters")
    clusters: list[LafortuneModel] = []
    if not isinstance(tables, list) or not tables:
        problems.append(f"{where}: results.clusters: missing or empty: expected cluster tables")
    else:
        for j, t in enumerate(tables):
            if not isinstance(t, dict):
                problems.append(f"{where}: results.clusters[{j}]: not a table")
                continue
            try:
                clusters.append(LafortuneModel.from_table(t, where=f"results.clusters[{j}]"))
            except BadInput as exc:
                problems += [f"{where}: {m}" for m in exc.problems]
    for key in ("mesh_file", "weight_files"):
        if key not in res:
            problems.append(f"{where}: results.{key}: missing")
    files = [res.get("mesh_file")] + list(res.get("weight_files") or [])
    for name in files:
        if isinstance(name, str) and not (root / name).is_file():
            problems.append(f"{where}: results: file {name!r} does not exist in {root}")
    if problems:
        raise BadInput(problems)
    model = SvbrdfModel(
        clusters=clusters,
        vertices=arrays["atlas_vertices"].astype(np.float64),
        faces=arrays["atlas_faces"],
        uv=arrays["atlas_uv"].astype(np.float64),
        weights=arrays["weights"],
        mask=arrays["texel_mask"],
        normals=arrays["atlas_corner_normals"].astype(np.float64)
        if "atlas_corner_normals" in arrays
        else None,
    )
    if model.normals is not None and model.normals.shape != (len(model.faces), 3, 3):
        raise BadInput(
            f"{root / 'arrays.npz'}: arrays.atlas_corner_normals: shape {model.normals.shape}; "
            f"expected ({len(model.faces)}, 3, 3)"
        )
    check_model(model, where=f"{root / 'arrays.npz'}: arrays", names=ARRAY_KEYS)
    if list(res.get("atlas_px", [])) != list(model.atlas_px):
        raise BadInput(
            f"{where}: results.atlas_px = {res.get('atlas_px')!r} but arrays.weights is "
            f"{model.atlas_px[0]} × {model.atlas_px[1]}"
        )
    if len(res["weight_files"]) != len(weight_file_names(len(clusters))):
        raise BadInput(
            f"{where}: results.weight_files: {len(res['weight_files'])} files for "
            f"{len(clusters)} clusters: expected {len(weight_file_names(len(clusters)))}"
        )
    return model
