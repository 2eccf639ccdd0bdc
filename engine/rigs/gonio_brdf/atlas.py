"""The texture atlas of the object and its texels in 3D (thesis §5.2.1, Lensch et al. 2003).

The object's mesh is unwrapped with xatlas into one atlas of ``atlas_px``² texels; each texel
whose centre falls inside a chart triangle gets the 3D point, the face and the barycentric
coordinates of that centre, and the shading normal there (the corner normals interpolated, as
the renderer does for smooth meshes). The SVBRDF fit gathers, per texel, the radiance samples
of every view (``resample.py``); weights are stored per texel (``model_io``).

Convention (docs/gonio-brdf-interfaces.md): u right, v up; texel row i, column j has its
centre at ``u = (j + 0.5)/W, v = 1 − (i + 0.5)/H``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Atlas:
    """An unwrapped mesh and its texels.

    ``vertices``/``faces``/``uv``: the atlas mesh (xatlas splits vertices along seams; face f
    of the atlas is face f of the input); ``vmapping``: atlas vertex → input vertex.
    ``texel_face`` (H, W): face under each texel centre, −1 outside every chart;
    ``texel_bary`` (H, W, 3); ``texel_point`` (H, W, 3) mm; ``texel_normal`` (H, W, 3).
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    vmapping: np.ndarray
    texel_face: np.ndarray
    texel_bary: np.ndarray
    texel_point: np.ndarray
    texel_normal: np.ndarray

    @property
    def size(self) -> int:
        return int(self.texel_face.shape[0])

    @property
    def covered(self) -> np.ndarray:
        return self.texel_face >= 0


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit geometric normals (F, 3) of counter-clockwise faces."""
    v = np.asarray(vertices, float)
    e1 = v[faces[:, 1]] - v[faces[:, 0]]
    e2 = v[faces[:, 2]] - v[faces[:, 0]]
    n = np.cross(e1, e2)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def unwrap(
    vertices: np.ndarray,
    faces: np.ndarray,
    size: int,
    padding: int = 2,
    corner_normals: np.ndarray | None = None,
) -> Atlas:
    """xatlas unwrap of a triangle mesh into a ``size``² atlas, then :func:`rasterise`.

    ``corner_normals`` (F, 3, 3): the shading normal at each face corner (smooth shading, as
    the renderer interpolates them); default the faces' geometric normals.
    """
    import xatlas

    v = np.ascontiguousarray(vertices, np.float32)
    f = np.ascontiguousarray(faces, np.uint32)
    atlas = xatlas.Atlas()
    atlas.add_mesh(v, f)
    pack = xatlas.PackOptions()
    pack.resolution = int(size)
    pack.padding = int(padding)
    pack.bilinear = True
    pack.bruteForce = False
    atlas.generate(pack_options=pack)
    vmapping, indices, uvs = atlas[0]
    if atlas.atlas_count != 1:
        # xatlas spills into a second atlas when the charts do not fit: fall back to letting it
        # choose the scale for one atlas (texels_per_unit estimated from the resolution).
        raise RuntimeError(f"xatlas produced {atlas.atlas_count} atlases for {size} px")
    vm = np.asarray(vmapping, np.int64)
    return rasterise(
        np.asarray(vertices, float)[vm],
        np.asarray(indices, np.int64),
        np.asarray(uvs, float),
        vm,
        size,
        corner_normals,
    )


def rasterise(
    vertices: np.ndarray,
    faces: np.ndarray,
    uv: np.ndarray,
    vmapping: np.ndarray,
    size: int,
    corner_normals: np.ndarray | None = None,
) -> Atlas:
    """Texel centres → (face, barycentrics, point, normal) of the atlas triangle under them."""
    H = W = int(size)
    tface = np.full((H, W), -1, np.int64)
    tbary = np.zeros((H, W, 3))
    # texel coordinates of the atlas vertices: column x = u·W − 0.5, row y = (1 − v)·H − 0.5
    px = uv[:, 0] * W - 0.5
    py = (1.0 - uv[:, 1]) * H - 0.5
    for fi, (a, b, c) in enumerate(faces):
        xs = px[[a, b, c]]
        ys = py[[a, b, c]]
        c0, c1 = max(int(np.ceil(xs.min())), 0), min(int(np.floor(xs.max())), W - 1)
        r0, r1 = max(int(np.ceil(ys.min())), 0), min(int(np.floor(ys.max())), H - 1)
        if c1 < c0 or r1 < r0:
            continue
        cc, rr = np.meshgrid(np.arange(c0, c1 + 1), np.arange(r0, r1 + 1))
        det = (ys[1] - ys[2]) * (xs[0] - xs[2]) + (xs[2] - xs[1]) * (ys[0] - ys[2])
        if abs(det) < 1e-14:
            continue
        l0 = ((ys[1] - ys[2]) * (cc - xs[2]) + (xs[2] - xs[1]) * (rr - ys[2])) / det
        l1 = ((ys[2] - ys[0]) * (cc - xs[2]) + (xs[0] - xs[2]) * (rr - ys[2])) / det
        l2 = 1.0 - l0 - l1
        eps = -1e-9
        inside = (l0 >= eps) & (l1 >= eps) & (l2 >= eps)
        if not inside.any():
            continue
        rsel, csel = rr[inside], cc[inside]
        tface[rsel, csel] = fi
        tbary[rsel, csel] = np.stack([l0[inside], l1[inside], l2[inside]], axis=-1)
    normals = face_normals(vertices, faces)
    cov = tface >= 0
    point = np.zeros((H, W, 3))
    normal = np.zeros((H, W, 3))
    fsel = faces[tface[cov]]  # (n, 3)
    b = tbary[cov]
    point[cov] = (
        b[:, 0:1] * vertices[fsel[:, 0]]
        + b[:, 1:2] * vertices[fsel[:, 1]]
        + b[:, 2:3] * vertices[fsel[:, 2]]
    )
    if corner_normals is None:
        normal[cov] = normals[tface[cov]]
    else:
        cn = np.asarray(corner_normals, float)[tface[cov]]  # (n, 3 corners, 3)
        nn = (b[:, :, None] * cn).sum(axis=1)
        normal[cov] = nn / np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-300)
    return Atlas(
        np.asarray(vertices, float),
        np.asarray(faces, np.int64),
        np.asarray(uv, float),
        np.asarray(vmapping, np.int64),
        tface,
        tbary,
        point,
        normal,
    )


def local_frames(normals: np.ndarray) -> np.ndarray:
    """Orthonormal frames (…, 3, 3), rows (tangent, bitangent, normal) (Frisvad/Duff 2017)."""
    n = np.asarray(normals, float)
    sign = np.where(n[..., 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[..., 2])
    b = n[..., 0] * n[..., 1] * a
    t = np.stack([1.0 + sign * n[..., 0] ** 2 * a, sign * b, -sign * n[..., 0]], axis=-1)
    s = np.stack([b, sign + n[..., 1] ** 2 * a, -n[..., 1]], axis=-1)
    return np.stack([t, s, n], axis=-2)


def to_local(frames: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """World directions (…, 3) in the frames (…, 3, 3) (z = normal)."""
    return np.einsum("...ij,...j->...i", frames, directions)


def interpolate_vertex_values(atlas: Atlas, values: np.ndarray) -> np.ndarray:
    """A per-input-vertex quantity (V,) at every texel (H, W), 0 outside the charts."""
    vals = np.asarray(values, float)[atlas.vmapping]
    out = np.zeros(atlas.texel_face.shape)
    cov = atlas.covered
    f = atlas.faces[atlas.texel_face[cov]]
    b = atlas.texel_bary[cov]
    out[cov] = (b * vals[f]).sum(axis=1)
    return out


def fill_from_nearest(
    atlas: Atlas, values: np.ndarray, known: np.ndarray
) -> tuple[np.ndarray, int]:
    """``values`` (H, W, …) with every covered texel that is not ``known`` copied from the known
    texel nearest to it *on the object* (3D distance between texel points: atlas neighbours
    can lie on different charts, far apart on the surface); also returns how many."""
    from scipy.spatial import cKDTree

    fill = atlas.covered & ~known
    if not fill.any() or not known.any():
        return values, 0
    tree = cKDTree(atlas.texel_point[known])
    _, nearest = tree.query(atlas.texel_point[fill])
    out = values.copy()
    out[fill] = values[known][nearest]
    return out, int(fill.sum())
