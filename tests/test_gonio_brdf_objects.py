"""engine/rigs/gonio_brdf/objects.py: preset meshes and the OBJ / PLY readers."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.gonio_brdf import objects


def _parts(faces: np.ndarray) -> int:
    """Connected components of a triangle mesh (union-find over shared vertices)."""
    parent = np.arange(faces.max() + 1)

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, b, c in faces:
        for u, v in ((a, b), (b, c)):
            ru, rv = find(u), find(v)
            if ru != rv:
                parent[ru] = rv
    return len({find(x) for x in np.unique(faces)})


@pytest.mark.parametrize(
    "preset, regions",
    [
        ("bird", ("body", "head", "beak", "wings", "tail")),
        ("carafe", ("body", "neck")),
        ("bust", ("bronze",)),
    ],
)
@pytest.mark.parametrize("segments", [12, None])
def test_presets_are_closed_outward_and_sized(preset, regions, segments):
    m = objects.build_object({"object": {"preset": preset, "size_mm": 120.0}}, None, segments)
    assert m.region_names == regions
    assert set(np.unique(m.face_region)) == set(range(len(regions)))
    ext = np.ptp(m.vertices, axis=0)
    assert ext.max() == pytest.approx(120.0)
    lo, hi = m.vertices.min(0), m.vertices.max(0)
    assert np.allclose(lo + hi, 0, atol=1e-9)  # bounding box centred at the origin
    assert objects.is_closed(m.faces)  # every edge shared by two faces, opposite directions
    # every part is a sphere: χ = 2 per connected component; and each part is outward
    assert objects.euler_characteristic(m.faces) == 2 * _parts(m.faces)
    assert objects.signed_volume(m.vertices, m.faces) > 0
    assert objects.face_areas(m.vertices, m.faces).min() > 1e-6 * ext.max() ** 2
    assert len(m.faces) <= 8000
    if preset == "bust":
        w = m.vertex_weight
        assert w.shape == (len(m.vertices),) and w.min() >= 0 and w.max() <= 1
        assert 0.1 < (w > 0.5).mean() < 0.7  # patina covers part of the bust
        # smooth: along edges the weight changes little compared with its range
        e = m.faces[:, [0, 1]]
        assert np.median(np.abs(w[e[:, 0]] - w[e[:, 1]])) < 0.1
        n = objects.vertex_normals(m.vertices, m.faces)
        assert w[n[:, 2] > 0.7].mean() > w[n[:, 2] < -0.7].mean()  # upward faces corrode more
    else:
        assert m.vertex_weight is None


def test_part_orientation_is_outward_per_part():
    m = objects.bird(12)
    for r in range(len(m.region_names)):
        v, f, _ = m.region_submesh(r)
        assert objects.signed_volume(v, f) > 0


def test_bad_preset_and_size():
    with pytest.raises(BadInput, match="allowed"):
        objects.build_object({"object": {"preset": "teapot"}}, None)
    with pytest.raises(BadInput, match="size_mm"):
        objects.build_object({"object": {"preset": "bird", "size_mm": -1}}, None)
    with pytest.raises(BadInput, match="mesh_file"):
        objects.build_object({"object": {"preset": "mesh"}}, None)


CUBE_V = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
CUBE_Q = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]


def _check_cube(m, names):
    assert m.region_names == names
    assert len(m.faces) == 12
    assert objects.is_closed(m.faces)
    assert objects.signed_volume(m.vertices, m.faces) == pytest.approx(1.0)


def test_untidy_obj(tmp_path):
    lines = ["# exported by hand", "mtllib x.mtl", "o cube"]
    lines += [f"v {x} {y} {z}" for x, y, z in CUBE_V]
    lines += ["vt 0 0", "vn 0 0 1", "g top_and_bottom"]
    n = len(CUBE_V)
    for k, q in enumerate(CUBE_Q):
        if k == 2:
            lines.append("usemtl paint")
        if k == 1:  # negative (relative) indices with v/vt/vn
            lines.append("f " + " ".join(f"{i - n}/1/1" for i in q))
        elif k == 3:
            lines.append("f " + " ".join(f"{i + 1}//1" for i in q) + "  # a comment")
        else:
            lines.append("f " + " ".join(f"{i + 1}/1" for i in q))
    lines.append("f 1 2 2")  # a degenerate triangle: dropped
    p = tmp_path / "cube.obj"
    p.write_bytes("\r\n".join(lines).encode())
    m = objects.read_mesh(p)
    _check_cube(m, ("top_and_bottom", "paint"))
    assert np.bincount(m.face_region).tolist() == [4, 8]
    # through build_object, relative to the rig folder, scaled
    rig = {"object": {"preset": "mesh", "mesh_file": "cube.obj", "size_mm": 10}}
    mm = objects.build_object(rig, tmp_path)
    assert np.ptp(mm.vertices, axis=0).tolist() == pytest.approx([10, 10, 10])


def test_obj_errors_name_line(tmp_path):
    p = tmp_path / "bad.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(BadInput, match=r"bad.obj, line 4: index '9' outside 1..3"):
        objects.read_mesh(p)
    q = tmp_path / "x.stl"
    q.write_text("solid")
    with pytest.raises(BadInput, match="allowed formats"):
        objects.read_mesh(q)


def _ply_header(fmt, extra_comment=True):
    h = ["ply", f"format {fmt} 1.0", "comment made by hand"]
    if extra_comment:
        h += ["comment region 0 base", "comment region 3 walls"]
    h += [
        f"element vertex {len(CUBE_V)}",
        "property float x",
        "property float y",
        "property float z",
        "property uchar red",
        f"element face {len(CUBE_Q)}",
        "property list uchar int vertex_indices",
        "property int region",
        "property float quality",
        "end_header",
    ]
    return "\n".join(h) + "\n"


def _region(k):
    return 0 if k < 2 else 3


def test_ascii_ply(tmp_path):
    body = [f"{x} {y} {z} 200" for x, y, z in CUBE_V]
    body += [f"4 {' '.join(map(str, q))} {_region(k)} 0.5" for k, q in enumerate(CUBE_Q)]
    p = tmp_path / "cube.ply"
    p.write_bytes((_ply_header("ascii") + "\n".join(body) + "\n").replace("\n", "\r\n").encode())
    m = objects.read_mesh(p)
    _check_cube(m, ("base", "walls"))


@pytest.mark.parametrize("fmt, bo", [("binary_little_endian", "<"), ("binary_big_endian", ">")])
def test_binary_ply(tmp_path, fmt, bo):
    data = _ply_header(fmt, extra_comment=False).encode()
    for v in CUBE_V:
        data += struct.pack(bo + "fffB", *v, 7)
    for k, q in enumerate(CUBE_Q):
        data += struct.pack(bo + "B4iif", 4, *q, _region(k), 1.0)
    p = tmp_path / "cube.ply"
    p.write_bytes(data)
    m = objects.read_mesh(p)
    _check_cube(m, ("region_0", "region_3"))


def test_ply_without_region_and_bad_index(tmp_path):
    text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
    text += "property double z\nelement face 1\nproperty list uchar uint vertex_index\nend_header\n"
    p = tmp_path / "tri.ply"
    p.write_text(text + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    m = objects.read_mesh(p)
    assert m.region_names == ("default",) and len(m.faces) == 1
    p.write_text(text + "0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n")
    with pytest.raises(BadInput, match="face 0"):
        objects.read_mesh(p)
