"""The rig's objects as triangle meshes: the thesis' bird, carafe and bust, or a mesh file.

Presets are unions of closed, outward-oriented parts (surfaces of revolution, each genus 0:
Euler characteristic 2 per part); parts may interpenetrate (a renderer and a ray caster do not
mind). ``build_object`` scales the result so its largest extent is ``object.size_mm`` and
centres its bounding box at the origin (all three axes), z up.

- ``bird``: body (ellipsoid), head (sphere), beak (cone), wings (two flat ellipsoids), tail
  (a flat ellipsoid) — regions body / head / beak / wings / tail. ``segments`` sets the
  tessellation (default 32 around: about 5k triangles; tests use fewer).
- ``carafe``: one surface of revolution (foot, belly, neck, flared lip, closed by a shallow
  mouth) — regions body / neck (the neck and lip band).
- ``bust``: head, neck and shoulders blobs, one region ``bronze`` with ``vertex_weight`` = a
  smooth corrosion (patina) amount in [0, 1]: seeded 3D value noise, raised on upward faces
  and in the crevices where parts meet.
- ``mesh``: :func:`read_mesh` of ``object.mesh_file`` (relative to the rig file's folder).

Readers: OBJ (v, f with v / v/vt / v//vn / v/vt/vn, negative indices, n-gons fan-triangulated,
``g`` / ``o`` / ``usemtl`` regions — usemtl wins over g, g over o — comments, CRLF, line
continuations) and PLY (ascii, binary little and big endian, extra properties ignored, face
property ``region`` (int) with names from ``comment region <i> <name>`` lines). Triangles with
zero area are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import BadInput

PRESETS = ("bird", "carafe", "bust", "mesh")


@dataclass(frozen=True)
class ObjectMesh:
    vertices: np.ndarray  # (V, 3) float64, mm
    faces: np.ndarray  # (F, 3) int64, counter-clockwise seen from outside
    face_region: np.ndarray  # (F,) int index into region_names
    region_names: tuple[str, ...]
    vertex_weight: np.ndarray | None = None  # (V,) in [0, 1]

    def region_submesh(self, r: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(vertices, faces, vertex_weight) of region ``r`` alone, re-indexed."""
        f = self.faces[self.face_region == r]
        used, inv = np.unique(f, return_inverse=True)
        w = None if self.vertex_weight is None else self.vertex_weight[used]
        return self.vertices[used], inv.reshape(-1, 3).astype(np.int64), w


# ------------------------------------------------------------------------------ geometry utils


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    v = vertices[faces]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    v = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)


def euler_characteristic(faces: np.ndarray) -> int:
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    n_e = len(np.unique(edges, axis=0))
    return int(len(np.unique(faces)) - n_e + len(faces))


def is_closed(faces: np.ndarray) -> bool:
    """Every directed edge has its reverse exactly once (closed, consistently oriented)."""
    d = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    fwd = {tuple(e) for e in d.tolist()}
    if len(fwd) != len(d):
        return False
    return all((b, a) in fwd for a, b in fwd)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (unit)."""
    v = vertices[faces]
    fn = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])  # length = 2 × area
    n = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(ln > 0, ln, 1.0)


def revolve(profile: np.ndarray, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """Closed surface of revolution about z of ``profile`` (m, 2) = (r, z), r[0] = r[-1] = 0.

    Interior profile points (r > 0) become rings of ``segments`` vertices; the two ends are
    poles. The result is oriented outward (signed volume > 0).
    """
    prof = np.asarray(profile, float)
    if prof[0, 0] != 0 or prof[-1, 0] != 0 or np.any(prof[1:-1, 0] <= 0):
        raise ValueError("profile must start and end on the axis with r > 0 in between")
    n = int(segments)
    phi = 2 * math.pi * np.arange(n) / n
    rings = prof[1:-1]
    m = len(rings)
    ring_v = np.stack(
        [
            (rings[:, 0:1] * np.cos(phi)).ravel(),
            (rings[:, 0:1] * np.sin(phi)).ravel(),
            np.repeat(rings[:, 1], n),
        ],
        axis=1,
    )
    bottom, top = m * n, m * n + 1
    verts = np.vstack([ring_v, [[0, 0, prof[0, 1]]], [[0, 0, prof[-1, 1]]]])
    faces = []
    j = np.arange(n)
    jn = (j + 1) % n
    faces.append(np.stack([np.full(n, bottom), jn, j], axis=1))
    for i in range(m - 1):
        a, b = i * n + j, i * n + jn
        c, d = (i + 1) * n + j, (i + 1) * n + jn
        faces.append(np.stack([a, b, d], axis=1))
        faces.append(np.stack([a, d, c], axis=1))
    last = (m - 1) * n
    faces.append(np.stack([np.full(n, top), last + j, last + jn], axis=1))
    f = np.concatenate(faces).astype(np.int64)
    if signed_volume(verts, f) < 0:
        f = f[:, ::-1].copy()
    return verts, f


def ellipsoid_part(
    centre, radii, segments: int, rotation: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    rings = max(4, segments // 2)
    t = np.linspace(0, math.pi, rings + 1)
    prof = np.stack([np.sin(t), -np.cos(t)], axis=1)
    prof[0, 0] = prof[-1, 0] = 0.0
    v, f = revolve(prof, segments)
    v = v * np.asarray(radii, float)
    if rotation is not None:
        v = v @ np.asarray(rotation, float).T
    return v + np.asarray(centre, float), f


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


class _Builder:
    def __init__(self) -> None:
        self.v: list[np.ndarray] = []
        self.f: list[np.ndarray] = []
        self.r: list[np.ndarray] = []
        self.names: list[str] = []
        self.n = 0

    def add(self, part: tuple[np.ndarray, np.ndarray], region: str) -> None:
        v, f = part
        if region not in self.names:
            self.names.append(region)
        self.v.append(v)
        self.f.append(f + self.n)
        self.r.append(np.full(len(f), self.names.index(region)))
        self.n += len(v)

    def mesh(self, weight: np.ndarray | None = None) -> ObjectMesh:
        return ObjectMesh(
            np.vstack(self.v),
            np.vstack(self.f).astype(np.int64),
            np.concatenate(self.r).astype(np.int64),
            tuple(self.names),
            weight,
        )


# ------------------------------------------------------------------------------ presets


def bird(segments: int = 32) -> ObjectMesh:
    """A stylised bird (x forward, z up), unit size before scaling."""
    s = int(segments)
    b = _Builder()
    b.add(ellipsoid_part([0, 0, 0.5], [0.5, 0.3, 0.32], s, _rot("y", -10)), "body")
    b.add(ellipsoid_part([0.5, 0, 0.82], [0.2, 0.2, 0.2], s), "head")
    # beak: a cone along +x from inside the head
    cone = np.array([[0, 0], [0.07, 0], [0.05, 0.08], [0, 0.22]])
    v, f = revolve(cone, max(8, s // 2))
    b.add((v @ _rot("y", 90).T + [0.64, 0, 0.8], f), "beak")
    for side in (1, -1):
        w = ellipsoid_part([-0.05, side * 0.3, 0.62], [0.42, 0.2, 0.05], s, None)
        v, f = w
        v = (v - [-0.05, side * 0.3, 0.62]) @ (_rot("x", side * 25) @ _rot("y", -12)).T
        b.add((v + [-0.05, side * 0.3, 0.62], f), "wings")
    b.add(ellipsoid_part([-0.62, 0, 0.52], [0.32, 0.14, 0.04], s, _rot("y", -18)), "tail")
    return b.mesh()


def carafe(segments: int = 48) -> ObjectMesh:
    """A carafe (surface of revolution); regions body and neck (the neck and lip band)."""
    s = int(segments)
    # (r, z) profile, bottom pole → foot → belly → neck → lip → mouth → top pole
    zb = np.linspace(0.02, 0.62, max(8, s // 2))
    belly = 0.18 + 0.17 * np.sin(np.pi * np.clip((zb - 0.02) / 0.62, 0, 1) ** 0.8)
    zn = np.linspace(0.66, 0.92, max(4, s // 6))
    neck = 0.1 + 0.012 * np.cos(np.pi * (zn - 0.66) / 0.26)
    lip = np.array([[0.13, 0.97], [0.14, 1.0], [0.11, 1.0], [0.085, 0.96]])
    prof_body = np.vstack([[[0, 0], [0.16, 0], [0.18, 0.01]], np.stack([belly, zb], 1)])
    prof_neck = np.vstack([[[0.12, 0.64]], np.stack([neck, zn], 1), lip, [[0, 0.95]]])
    prof = np.vstack([prof_body, prof_neck])
    v, f = revolve(prof, s)
    # region of each face by the z of its centroid, split at the start of the neck
    split = 0.5 * (prof_body[-1, 1] + prof_neck[0, 1])
    zc = v[f][:, :, 2].mean(axis=1)
    neck_f = zc > split  # the lip and the mouth's floor belong to the neck band
    return ObjectMesh(v, f, neck_f.astype(np.int64), ("body", "neck"), None)


def _value_noise(p: np.ndarray, seed: int, cells: float) -> np.ndarray:
    """Smooth 3D value noise in [0, 1] (quintic-interpolated random lattice values)."""
    rng = np.random.default_rng(seed)
    lattice = rng.random((17, 17, 17))
    q = (np.asarray(p, float) * cells) % 16.0
    i = np.minimum(np.floor(q).astype(int), 15)
    t = q - i
    t = t * t * t * (t * (t * 6 - 15) + 10)
    out = np.zeros(len(q))
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                w = (
                    (t[:, 0] if dx else 1 - t[:, 0])
                    * (t[:, 1] if dy else 1 - t[:, 1])
                    * (t[:, 2] if dz else 1 - t[:, 2])
                )
                out += w * lattice[i[:, 0] + dx, i[:, 1] + dy, i[:, 2] + dz]
    return out


def _smoothstep(a: float, b: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - a) / (b - a), 0, 1)
    return t * t * (3 - 2 * t)


def bust(segments: int = 40, seed: int = 0) -> ObjectMesh:
    """A bust: head, neck and shoulders; region "bronze" with a smooth patina weight."""
    s = int(segments)
    parts = [
        ([0, 0, 0.78], [0.16, 0.18, 0.21], None),  # head
        ([0, 0, 0.5], [0.08, 0.08, 0.16], None),  # neck
        ([0, 0, 0.25], [0.42, 0.2, 0.2], None),  # shoulders/chest
        ([0, 0.03, 0.7], [0.05, 0.08, 0.06], None),  # nose/chin blob
    ]
    b = _Builder()
    for c, r, rot in parts:
        b.add(ellipsoid_part(c, r, s, rot), "bronze")
    m = b.mesh()
    v = m.vertices
    n = vertex_normals(v, m.faces)
    # crevices: how close a vertex is to another part's surface (implicit |M(p−c)| − 1)
    part_of = np.repeat(np.arange(len(parts)), [len(x) for x in b.v])
    crevice = np.zeros(len(v))
    for k, (c, r, _) in enumerate(parts):
        d = np.linalg.norm((v - c) / r, axis=1) - 1.0
        near = np.exp(-((np.maximum(d, 0) / 0.25) ** 2))
        crevice = np.maximum(crevice, np.where(part_of == k, 0.0, near))
    noise = 0.6 * _value_noise(v, seed, 6.0) + 0.4 * _value_noise(v + 3.1, seed + 1, 13.0)
    amount = noise + 0.35 * np.clip(n[:, 2], 0, 1) + 0.45 * crevice
    w = _smoothstep(0.7, 1.05, amount)
    return ObjectMesh(m.vertices, m.faces, m.face_region, m.region_names, w)


def normalise(mesh: ObjectMesh, size_mm: float) -> ObjectMesh:
    """Scale to ``size_mm`` (largest bounding-box extent), bounding box centred at 0."""
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    scale = float(size_mm) / float(np.max(hi - lo))
    v = (mesh.vertices - 0.5 * (lo + hi)) * scale
    return ObjectMesh(v, mesh.faces, mesh.face_region, mesh.region_names, mesh.vertex_weight)


def build_object(
    rig: dict, rig_root: Path | None = None, segments: int | None = None
) -> ObjectMesh:
    """The rig's object (``rig["object"]``: preset, size_mm, mesh_file), in mm (module doc)."""
    obj = rig.get("object", {})
    preset = obj.get("preset", "bird")
    size = float(obj.get("size_mm", 150.0))
    seed = int(rig.get("seed", 0))
    if not (size > 0 and math.isfinite(size)):
        raise BadInput(f"object.size_mm: {obj.get('size_mm')!r} must be a positive number")
    kw = {} if segments is None else {"segments": segments}
    if preset == "bird":
        m = bird(**kw)
    elif preset == "carafe":
        m = carafe(**kw)
    elif preset == "bust":
        m = bust(seed=seed, **kw)
    elif preset == "mesh":
        name = obj.get("mesh_file", "")
        if not name:
            raise BadInput("object.mesh_file: empty; preset 'mesh' needs a PLY or OBJ file")
        path = Path(name)
        if not path.is_absolute() and rig_root is not None:
            path = Path(rig_root) / path
        m = read_mesh(path)
    else:
        raise BadInput(f"object.preset: {preset!r}; allowed: {list(PRESETS)}")
    return normalise(m, size)


# ------------------------------------------------------------------------------ readers


def read_mesh(path: Path) -> ObjectMesh:
    """Read an OBJ or PLY file (module doc); BadInput names the file, line and problem."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise BadInput(f"object.mesh_file: {str(path)!r} cannot be read ({exc.strerror})") from None
    suffix = path.suffix.lower()
    if suffix == ".obj":
        v, f, reg, names = _read_obj(data.decode("utf-8", errors="replace"), str(path))
    elif suffix == ".ply":
        v, f, reg, names = _read_ply(data, str(path))
    else:
        raise BadInput(f"object.mesh_file: {str(path)!r}: allowed formats: .obj, .ply")
    if len(f) == 0:
        raise BadInput(f"object.mesh_file: {str(path)!r} has no faces")
    keep = face_areas(v, f) > 1e-12 * max(1.0, float(np.ptp(v, axis=0).max()) ** 2)
    f, reg = f[keep], reg[keep]
    used = np.unique(reg)
    remap = np.full(len(names), -1)
    remap[used] = np.arange(len(used))
    return ObjectMesh(v, f, remap[reg], tuple(names[i] for i in used), None)


def _fan(poly: list[int]) -> list[tuple[int, int, int]]:
    return [(poly[0], poly[i], poly[i + 1]) for i in range(1, len(poly) - 1)]


def _read_obj(text: str, where: str):
    text = text.replace("\\\r\n", " ").replace("\\\n", " ")
    verts: list[list[float]] = []
    faces: list[tuple[int, int, int]] = []
    regions: list[int] = []
    names: list[str] = []
    current = {"o": None, "g": None, "usemtl": None}
    problems: list[str] = []

    def region_index() -> int:
        name = current["usemtl"] or current["g"] or current["o"] or "default"
        if name not in names:
            names.append(name)
        return names.index(name)

    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        tag = parts[0]
        if tag == "v":
            try:
                verts.append([float(x) for x in parts[1:4]])
                if len(verts[-1]) != 3:
                    raise ValueError
            except ValueError:
                problems.append(f"{where}, line {lineno}: {raw.strip()!r}: a vertex needs x y z")
        elif tag == "f":
            idx = []
            for p in parts[1:]:
                try:
                    i = int(p.split("/")[0])
                except ValueError:
                    problems.append(f"{where}, line {lineno}: {p!r} is not a vertex index")
                    break
                i = i - 1 if i > 0 else len(verts) + i
                if not 0 <= i < len(verts):
                    problems.append(
                        f"{where}, line {lineno}: index {p!r} outside 1..{len(verts)} (or -1..-N)"
                    )
                    break
                idx.append(i)
            else:
                if len(idx) < 3:
                    problems.append(f"{where}, line {lineno}: a face needs 3 or more vertices")
                    continue
                r = region_index()
                for tri in _fan(idx):
                    faces.append(tri)
                    regions.append(r)
        elif tag in ("o", "g", "usemtl"):
            current[tag] = " ".join(parts[1:]) or None
            if tag == "o":
                current["g"] = None
    if problems:
        raise BadInput(problems[:20])
    return (
        np.array(verts, float).reshape(-1, 3),
        np.array(faces, np.int64).reshape(-1, 3),
        np.array(regions, np.int64),
        names,
    )


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def _read_ply(data: bytes, where: str):
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise BadInput(f"{where}: not a PLY file (no 'ply' magic or 'end_header')")
    nl = data.find(b"\n", end)
    header = data[:end].decode("ascii", errors="replace").replace("\r", "").splitlines()
    body = data[nl + 1 :]
    fmt = None
    elements: list[dict] = []
    region_names: dict[int, str] = {}
    for line in header[1:]:
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "format":
            fmt = parts[1]
        elif parts[0] == "comment" and len(parts) >= 4 and parts[1] == "region":
            try:
                region_names[int(parts[2])] = " ".join(parts[3:])
            except ValueError:
                pass
        elif parts[0] == "element":
            elements.append({"name": parts[1], "count": int(parts[2]), "props": []})
        elif parts[0] == "property":
            if parts[1] == "list":
                elements[-1]["props"].append((parts[4], _PLY_TYPES[parts[2]], _PLY_TYPES[parts[3]]))
            else:
                elements[-1]["props"].append((parts[2], None, _PLY_TYPES[parts[1]]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise BadInput(f"{where}: PLY format {fmt!r}; allowed: ascii, binary_little_endian/big")
    out: dict[str, dict[str, list]] = {}
    if fmt == "ascii":
        tokens = body.decode("ascii", errors="replace").split()
        pos = 0
        for el in elements:
            cols: dict[str, list] = {p[0]: [] for p in el["props"]}
            for _ in range(el["count"]):
                for name, count_t, _t in el["props"]:
                    if count_t is not None:
                        k = int(tokens[pos])
                        cols[name].append([float(x) for x in tokens[pos + 1 : pos + 1 + k]])
                        pos += 1 + k
                    else:
                        cols[name].append(float(tokens[pos]))
                        pos += 1
            out[el["name"]] = cols
    else:
        bo = "<" if fmt == "binary_little_endian" else ">"
        pos = 0
        for el in elements:
            cols = {p[0]: [] for p in el["props"]}
            if all(p[1] is None for p in el["props"]):
                dt = np.dtype([(p[0], bo + p[2]) for p in el["props"]])
                arr = np.frombuffer(body, dt, el["count"], pos)
                pos += dt.itemsize * el["count"]
                out[el["name"]] = {p[0]: arr[p[0]].astype(float).tolist() for p in el["props"]}
                continue
            for _ in range(el["count"]):
                for name, count_t, t in el["props"]:
                    if count_t is not None:
                        cdt = np.dtype(bo + count_t)
                        k = int(np.frombuffer(body, cdt, 1, pos)[0])
                        pos += cdt.itemsize
                        vdt = np.dtype(bo + t)
                        cols[name].append(np.frombuffer(body, vdt, k, pos).tolist())
                        pos += vdt.itemsize * k
                    else:
                        vdt = np.dtype(bo + t)
                        cols[name].append(float(np.frombuffer(body, vdt, 1, pos)[0]))
                        pos += vdt.itemsize
            out[el["name"]] = cols
    vert = out.get("vertex")
    face = out.get("face")
    if not vert or not face:
        raise BadInput(f"{where}: PLY needs 'vertex' and 'face' elements")
    v = np.stack([np.asarray(vert[k], float) for k in ("x", "y", "z")], axis=1)
    lists = face.get("vertex_indices") or face.get("vertex_index")
    if lists is None:
        raise BadInput(f"{where}: PLY face element has no vertex_indices list")
    reg_in = face.get("region")
    faces, regions = [], []
    for i, poly in enumerate(lists):
        poly = [int(x) for x in poly]
        if any(not 0 <= x < len(v) for x in poly) or len(poly) < 3:
            raise BadInput(f"{where}: face {i}: indices {poly} outside 0..{len(v) - 1}")
        r = int(reg_in[i]) if reg_in is not None else 0
        for tri in _fan(poly):
            faces.append(tri)
            regions.append(r)
    ids = sorted(set(regions))
    names = [region_names.get(i, "default" if reg_in is None else f"region_{i}") for i in ids]
    lookup = {r: k for k, r in enumerate(ids)}
    return (
        v,
        np.array(faces, np.int64).reshape(-1, 3),
        np.array([lookup[r] for r in regions], np.int64),
        names,
    )
