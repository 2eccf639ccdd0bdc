"""The translucency model folder (kind ``"translucency"``) via :func:`engine.model.write_model`.

``arrays.npz``: ``vertices`` (V, 3) mm, ``faces`` (F, 3), ``fan_area`` (V,) mm²,
``atlas_vertices`` / ``atlas_faces`` / ``atlas_uv`` / ``atlas_vmapping`` (the xatlas unwrap),
``core`` / ``border`` (flat texel indices), ``ext_face`` / ``ext_bary`` / ``ext_point`` /
``ext_normal`` / ``ext_area`` / ``ext_chart`` (the extended texel list), ``F0_indptr`` /
``F0_indices`` / ``F0_data`` (sparse F⁰, CSR over the input vertex, (nnz, 3) float32),
``kernels`` (Nc, 7, 7, 3), ``w`` (Nc, 3, 3), ``T_rho`` (Nc, 3), ``T_vertex`` (V, 3);
``atlas_mesh.obj`` (v, vt, f) for Blender. ``model.json`` results: ``eta``, ``dual_method``,
``atlas_px``, ``texel_mm``, ``info``. The atlas' per-texel images are rebuilt on reading by
rasterising the stored atlas mesh again (deterministic).
"""

from __future__ import annotations

import os
from pathlib import Path

from ...atomic import write_text
from ...errors import BadInput
from ...model import load_model, write_model
from ..gonio_brdf.atlas import rasterise
from .hierarchy import HierarchicalBSSRDF
from .mesh_prep import PreparedMesh

KIND = "translucency"
MESH_FILE = "atlas_mesh.obj"
UNITS = {"vertices": "mm", "radiosity": "per unit entering irradiance", "F0": "1 (A_i/3 R_d)"}


def write_translucency_model(
    root: str | os.PathLike, model: HierarchicalBSSRDF, capture_root=None
) -> Path:
    p = model.prep
    at = p.atlas
    arrays = {
        "vertices": p.vertices,
        "faces": p.faces,
        "fan_area": p.fan_area,
        "atlas_vertices": at.vertices,
        "atlas_faces": at.faces,
        "atlas_uv": at.uv,
        "atlas_vmapping": at.vmapping,
        "core": p.core,
        "border": p.border,
        "ext_face": p.ext_face,
        "ext_bary": p.ext_bary,
        "ext_point": p.ext_point,
        "ext_normal": p.ext_normal,
        "ext_area": p.ext_area,
        "ext_chart": p.ext_chart,
        "F0_indptr": model.F0_indptr,
        "F0_indices": model.F0_indices,
        "F0_data": model.F0_data,
        "kernels": model.kernels,
        "w": model.w,
        "T_rho": model.T_rho,
        "T_vertex": model.T_vertex,
    }
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    lines = ["# Acquisition Lab translucency atlas mesh (mm; vt: atlas u right, v up)"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in at.vertices]
    lines += [f"vt {u:.9g} {t:.9g}" for u, t in at.uv]
    lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in at.faces + 1]
    write_text(root / MESH_FILE, "\n".join(lines) + "\n")
    return write_model(
        root,
        KIND,
        capture_root=capture_root,
        units=UNITS,
        results={
            "eta": model.eta,
            "dual_method": model.dual_method,
            "atlas_px": at.size,
            "texel_mm": p.texel_mm,
            "mesh_file": MESH_FILE,
            "info": model.info,
        },
        arrays=arrays,
        extra_files=[MESH_FILE],
    )


def read_translucency_model(root: str | os.PathLike) -> HierarchicalBSSRDF:
    """Read a folder written by :func:`write_translucency_model`; BadInput names what is wrong."""
    index, a = load_model(root, KIND)
    where = f"{Path(root) / 'model.json'}"
    need = [
        "vertices", "faces", "fan_area", "atlas_vertices", "atlas_faces", "atlas_uv",
        "atlas_vmapping", "core", "border", "ext_face", "ext_bary", "ext_point", "ext_normal",
        "ext_area", "ext_chart", "F0_indptr", "F0_indices", "F0_data", "kernels", "w",
        "T_rho", "T_vertex",
    ]  # fmt: skip
    missing = [k for k in need if k not in a]
    if missing:
        raise BadInput(f"{where}: arrays {missing} missing: not a complete translucency model")
    res = index.get("results", {})
    if not isinstance(res.get("atlas_px"), int) or res["atlas_px"] < 8:
        raise BadInput(f"{where}: results.atlas_px = {res.get('atlas_px')!r}: expected int >= 8")
    nv, nc = len(a["vertices"]), len(a["core"])
    ne = nc + len(a["border"])
    nnz = len(a["F0_indices"])
    checks = [
        ("faces", a["faces"].ndim == 2 and a["faces"].shape[1] == 3, "(F, 3)"),
        ("fan_area", a["fan_area"].shape == (nv,) and (a["fan_area"] > 0).all(), f"({nv},) > 0"),
        ("F0_indptr", a["F0_indptr"].shape == (nv + 1,) and a["F0_indptr"][-1] == nnz,
         f"({nv + 1},) ending at nnz = {nnz}"),
        ("F0_indices", nnz == 0 or (a["F0_indices"].min() >= 0 and a["F0_indices"].max() < nv),
         f"indices in 0..{nv - 1}"),
        ("F0_data", a["F0_data"].shape == (nnz, 3), f"({nnz}, 3)"),
        ("kernels", a["kernels"].shape == (nc, 7, 7, 3), f"({nc}, 7, 7, 3)"),
        ("w", a["w"].shape == (nc, 3, 3), f"({nc}, 3, 3)"),
        ("T_rho", a["T_rho"].shape == (nc, 3) and (a["T_rho"] > 0).all(), f"({nc}, 3) > 0"),
        ("T_vertex", a["T_vertex"].shape == (nv, 3) and (a["T_vertex"] > 0).all(),
         f"({nv}, 3) > 0"),
        ("ext_point", a["ext_point"].shape == (ne, 3), f"({ne}, 3)"),
    ]  # fmt: skip
    bad = [
        f"{where}: arrays.{k}: shape {a[k].shape}: expected {msg}"
        for k, ok, msg in checks
        if not ok
    ]
    if bad:
        raise BadInput(bad)
    atlas = rasterise(
        a["atlas_vertices"], a["atlas_faces"], a["atlas_uv"], a["atlas_vmapping"], res["atlas_px"]
    )
    prep = PreparedMesh(
        vertices=a["vertices"],
        faces=a["faces"],
        fan_area=a["fan_area"],
        atlas=atlas,
        core=a["core"],
        border=a["border"],
        ext_face=a["ext_face"],
        ext_bary=a["ext_bary"],
        ext_point=a["ext_point"],
        ext_normal=a["ext_normal"],
        ext_area=a["ext_area"],
        ext_chart=a["ext_chart"],
        texel_mm=float(res.get("texel_mm", 0.0)),
    )
    return HierarchicalBSSRDF(
        prep=prep,
        F0_indptr=a["F0_indptr"],
        F0_indices=a["F0_indices"],
        F0_data=a["F0_data"],
        kernels=a["kernels"],
        w=a["w"],
        T_rho=a["T_rho"],
        T_vertex=a["T_vertex"],
        eta=float(res.get("eta", 1.3)),
        dual_method=str(res.get("dual_method", "lumped")),
        info=res.get("info", {}),
    )
