"""The translucency rig's objects (thesis ch. 7: a horse, a duck, a starfruit; known answers).

The light transport runs inside the object's volume, so every object is *one* closed,
outward-oriented 2-manifold (interpenetrating parts would put internal surfaces in the walk).
The presets are star-shaped: an icosphere whose vertex radii follow ``r(direction)``, which is
closed and manifold by construction and can still be concave (the starfruit's ridges):

- ``horse``: an elongated alabaster-like figure (body, a raised neck and head, four short leg
  bumps); its medium adds veins (a noise mix) and a crack (``media.Crack``);
- ``duck``: a round body with a head bump and a flat beak; hollow (a thin shell) with the beak
  painted opaque (its faces absorb);
- ``starfruit``: five deep ridges around an axis (concave);
- ``sphere`` and ``slab`` (a box): the homogeneous known answers.

``mesh``: a PLY/OBJ file (the gonio rig's readers), checked closed and manifold. Sizes in mm,
centred at the origin (bounding box), z up.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import BadInput
from .mesh_prep import check_closed_manifold, icosphere

PRESETS = ("horse", "duck", "starfruit", "sphere", "slab", "mesh")


def _star(subdivisions: int, radius_fn) -> tuple[np.ndarray, np.ndarray]:
    v, f = icosphere(1.0, subdivisions)
    d = v / np.linalg.norm(v, axis=1, keepdims=True)
    r = np.asarray(radius_fn(d), float)
    return d * r[:, None], f


def _bump(d: np.ndarray, centre, width: float, height: float) -> np.ndarray:
    c = np.asarray(centre, float)
    c = c / np.linalg.norm(c)
    cos = d @ c
    return height * np.exp(-(((1.0 - cos) / width) ** 2))


def horse(subdivisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    def r(d):
        x, y, z = d[:, 0], d[:, 1], d[:, 2]
        base = 1.0 / np.sqrt((x / 1.0) ** 2 + (y / 0.42) ** 2 + (z / 0.5) ** 2)
        out = base + _bump(d, (0.55, 0.0, 0.8), 0.05, 0.55)  # neck and head
        for sx in (-0.55, 0.55):
            for sy in (-0.35, 0.35):
                out = out + _bump(d, (sx, sy, -0.8), 0.03, 0.25)  # legs
        return out

    return _star(subdivisions, r)


def duck(subdivisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    def r(d):
        x, y, z = d[:, 0], d[:, 1], d[:, 2]
        base = 1.0 / np.sqrt((x / 1.0) ** 2 + (y / 0.75) ** 2 + (z / 0.6) ** 2)
        out = base + _bump(d, (0.6, 0.0, 0.8), 0.04, 0.45)  # head
        return out + _bump(d, (0.85, 0.0, 0.5), 0.006, 0.35)  # beak

    return _star(subdivisions, r)


def duck_beak_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: the duck's beak (painted opaque): faces around the beak's direction."""
    c = vertices[faces].mean(axis=1)
    d = c / np.linalg.norm(c, axis=1, keepdims=True)
    beak = np.array([0.85, 0.0, 0.5]) / np.linalg.norm([0.85, 0.0, 0.5])
    return d @ beak > 0.985


def starfruit(subdivisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    def r(d):
        phi = np.arctan2(d[:, 1], d[:, 0])
        ridge = 0.5 + 0.5 * np.abs(np.cos(2.5 * phi)) ** 0.7  # five ridges, grooves between
        s = np.sqrt(np.maximum(1.0 - d[:, 2] ** 2, 0.0))  # ridges fade towards the poles
        return 0.35 + 0.65 * s * ridge

    return _star(subdivisions, r)


def sphere(subdivisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    return icosphere(1.0, subdivisions)


def slab(subdivisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A box 2 × 2 × 1 (before scaling), each face split into a grid of triangles."""
    n = 2 ** max(1, subdivisions - 1)
    verts: dict[tuple, int] = {}
    faces = []

    def vid(p):
        key = tuple(np.round(p, 9))
        if key not in verts:
            verts[key] = len(verts)
        return verts[key]

    half = np.array([1.0, 1.0, 0.5])
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, w = [a for a in range(3) if a != axis]
            for i in range(n):
                for j in range(n):
                    quad = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = np.zeros(3)
                        p[axis] = sign * half[axis]
                        p[u] = half[u] * (-1 + 2 * (i + di) / n)
                        p[w] = half[w] * (-1 + 2 * (j + dj) / n)
                        quad.append(vid(p))
                    a, b, c, d = quad
                    faces += [[a, b, c], [a, c, d]]
    v = np.zeros((len(verts), 3))
    for key, k in verts.items():
        v[k] = key
    f = np.asarray(faces, np.int64)
    # orient outward: each face's normal along its centre's outward axis
    cen = v[f].mean(axis=1)
    nrm = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    flip = (nrm * cen).sum(axis=1) < 0
    f[flip] = f[flip][:, ::-1]
    return v, f


BUILDERS = {"horse": horse, "duck": duck, "starfruit": starfruit, "sphere": sphere, "slab": slab}


def normalise(v: np.ndarray, size_mm: float) -> np.ndarray:
    lo, hi = v.min(axis=0), v.max(axis=0)
    return (v - 0.5 * (lo + hi)) * (float(size_mm) / float((hi - lo).max()))


def build_object(rig: dict, rig_root: Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The rig's object (``[object]``: preset, size_mm, subdivisions, mesh_file), in mm."""
    obj = rig["object"]
    preset = obj["preset"]
    if preset == "mesh":
        from ..gonio_brdf.objects import read_mesh

        path = Path(obj["mesh_file"])
        if not path.is_absolute() and rig_root is not None:
            path = Path(rig_root) / path
        m = read_mesh(path)
        v, f = np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
        check_closed_manifold(v, f, where=f"[object] mesh_file = {obj['mesh_file']!r}")
        if volume(v, f) < 0:  # consistently oriented but inside out (normals inward): the
            f = f[:, [0, 2, 1]]  # medium is the enclosed volume either way, so turn it out
    elif preset in BUILDERS:
        v, f = BUILDERS[preset](obj["subdivisions"])
    else:
        raise BadInput(f"[object] preset = {preset!r}: allowed are {', '.join(PRESETS)}")
    return normalise(v, obj["size_mm"]), f


def volume(v: np.ndarray, f: np.ndarray) -> float:
    """Signed volume (> 0 for an outward-oriented closed mesh)."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
