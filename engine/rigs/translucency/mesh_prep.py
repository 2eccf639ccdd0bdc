"""The mesh of the hierarchical BSSRDF: simplified vertices, their areas and the texel atlas.

Thesis §7.2.3: the global term lives on the vertices of a mesh simplified to ~10 k
near-equilateral vertices; the local term on a texture atlas whose charts carry a border of
at least 3 texels, so that a 7×7 kernel centred on any chart texel sees real surface. xatlas
(``engine.rigs.gonio_brdf.atlas.unwrap``) separates charts by ``padding`` empty texels; we
then *dilate* every chart by ``border`` texels: a border texel gets the surface point that
its chart's face plane reaches there, snapped back onto the mesh (the thesis' "border formed
by adjacent triangles", which may be distorted). Border texels are inputs only (their
irradiance feeds the 7×7 kernels of the chart's own texels); every surface point is output
exactly once, by a *core* texel.

Areas: ``fan_area[i]`` is the thesis' A_i, the sum of the areas of the triangles sharing
vertex i; the hat function ψ_i integrates to A_i / 3 and its dual is
ψ̃_i(x) = 3 / A_i · (4 β_i(x) − 1) (§7.3.2). ``texel_area`` is A(u, v), the surface area one
texel covers (3D triangle area over its area in texels²).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import BadInput
from ..gonio_brdf.atlas import Atlas, unwrap


@dataclass(frozen=True)
class PreparedMesh:
    """A closed mesh with its atlas, ready for the hierarchical model.

    ``vertices`` (V, 3) mm, ``faces`` (F, 3) int64 (counter-clockwise from outside),
    ``fan_area`` (V,) mm² (A_i), ``atlas`` (the xatlas unwrap; atlas face f = face f).
    Texel lists (flattened atlas, row-major index ``row * W + col``): ``core`` (Nc,) indices
    of texels whose centre lies in a chart, ``border`` (Nb,) dilated border texels; for the
    extended list ``ext = concat(core, border)`` (Ne = Nc + Nb): ``ext_face`` (Ne,),
    ``ext_bary`` (Ne, 3), ``ext_point`` (Ne, 3) mm, ``ext_normal`` (Ne, 3), ``ext_area``
    (Ne,) mm², ``ext_chart`` (Ne,) chart label. ``texel_mm``: median texel edge in mm.
    """

    vertices: np.ndarray
    faces: np.ndarray
    fan_area: np.ndarray
    atlas: Atlas
    core: np.ndarray
    border: np.ndarray
    ext_face: np.ndarray
    ext_bary: np.ndarray
    ext_point: np.ndarray
    ext_normal: np.ndarray
    ext_area: np.ndarray
    ext_chart: np.ndarray
    texel_mm: float

    @property
    def n_vertices(self) -> int:
        return int(len(self.vertices))

    @property
    def n_core(self) -> int:
        return int(len(self.core))

    @property
    def atlas_px(self) -> int:
        return self.atlas.size

    @property
    def ext_vertices(self) -> np.ndarray:
        """(Ne, 3) input-vertex indices of the face under each extended texel."""
        return self.faces[self.ext_face]

    @property
    def ext_index_image(self) -> np.ndarray:
        """(H, W) index into the extended list, −1 for texels that are neither core nor border."""
        n = self.atlas_px
        img = np.full(n * n, -1, np.int64)
        img[self.core] = np.arange(self.n_core)
        img[self.border] = self.n_core + np.arange(len(self.border))
        return img.reshape(n, n)


def icosphere(radius_mm: float, subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-oriented geodesic sphere (10·4^s + 2 vertices), for known answers."""
    t = (1.0 + 5**0.5) / 2.0
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t)]
    v += [(0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4)]
    f += [(11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8)]
    f += [(3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = [tuple(x) for x in f]
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int, cache: dict = cache) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(verts) * float(radius_mm), np.array(faces, np.int64)


def check_closed_manifold(vertices: np.ndarray, faces: np.ndarray, where: str = "mesh") -> None:
    """BadInput unless every edge is shared by exactly two faces with opposite directions."""
    f = np.asarray(faces, np.int64)
    problems = []
    if f.ndim != 2 or f.shape[1] != 3 or len(f) < 4:
        raise BadInput(f"{where}: faces shape {f.shape}: expected (F >= 4, 3) triangles")
    if f.min() < 0 or f.max() >= len(vertices):
        raise BadInput(f"{where}: face indices {f.min()}..{f.max()} outside 0..{len(vertices) - 1}")
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    und = np.sort(directed, axis=1)
    _, counts = np.unique(und, axis=0, return_counts=True)
    n_open = int((counts == 1).sum())
    n_nonman = int((counts > 2).sum())
    if n_open:
        problems.append(
            f"{where}: open mesh: {n_open} boundary edges (used by one face); the translucent "
            "medium needs a closed surface"
        )
    if n_nonman:
        problems.append(
            f"{where}: non-manifold: {n_nonman} edges shared by more than two faces; expected a "
            "closed 2-manifold"
        )
    if not problems:
        _, dcounts = np.unique(directed, axis=0, return_counts=True)
        if (dcounts > 1).any():
            problems.append(
                f"{where}: inconsistent orientation: {int((dcounts > 1).sum())} edges traversed "
                "twice in the same direction; expected consistently oriented faces"
            )
    if problems:
        raise BadInput(problems)


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices, float)
    e1 = v[faces[:, 1]] - v[faces[:, 0]]
    e2 = v[faces[:, 2]] - v[faces[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)


def fan_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """A_i: the summed area of the triangles sharing each vertex (thesis §7.3.2)."""
    a = triangle_areas(vertices, faces)
    out = np.zeros(len(vertices))
    for k in range(3):
        np.add.at(out, faces[:, k], a)
    return out


def simplify(vertices: np.ndarray, faces: np.ndarray, target_vertices: int) -> tuple:
    """fast-simplification quadric decimation to about ``target_vertices`` (closed mesh:
    F ≈ 2V), unused vertices dropped. A mesh already at or below the target is returned as is."""
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    if len(v) > target_vertices:
        import fast_simplification

        target_faces = max(2 * int(target_vertices) - 4, 20)
        v, f = fast_simplification.simplify(
            v, f.astype(np.int32), target_reduction=1.0 - target_faces / len(f), agg=5.0
        )
        v = np.asarray(v, float)
        f = np.asarray(f, np.int64)
    used = np.unique(f)
    remap = np.full(len(v), -1, np.int64)
    remap[used] = np.arange(len(used))
    return v[used], remap[f]


def _corner_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    e1 = vertices[faces[:, 1]] - vertices[faces[:, 0]]
    e2 = vertices[faces[:, 2]] - vertices[faces[:, 0]]
    fn = np.cross(e1, e2)  # area-weighted
    vn = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(vn, faces[:, k], fn)
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
    return vn[faces]


def prepare_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    target_vertices: int = 8000,
    atlas_px: int | None = None,
    texels_per_vertex: float = 4.0,
    border: int = 4,
    padding: int | None = None,
    where: str = "mesh",
) -> PreparedMesh:
    """Check, simplify, unwrap and dilate a closed mesh (§7.2.3).

    ``atlas_px`` default: about ``texels_per_vertex`` chart texels per vertex (texel ≈ half an
    edge) at the ~50 % utilisation xatlas reaches with wide padding. ``border`` (≥ 3 for the
    7×7 kernels, 4 for the 9×9 blending ring) texels of dilation; ``padding`` default
    ``2·border + 1`` so that the borders of neighbouring charts never meet.
    """
    if border < 3:
        raise BadInput(f"{where}: border = {border} texels: the 7x7 kernels need at least 3")
    check_closed_manifold(vertices, faces, where)
    v, f = simplify(vertices, faces, target_vertices)
    check_closed_manifold(v, f, f"{where} (after simplification to {len(v)} vertices)")
    if padding is None:
        padding = 2 * border + 1
    if atlas_px is None:
        atlas_px = int(np.ceil(np.sqrt(texels_per_vertex * len(v) / 0.5) / 32.0) * 32)
    atlas = unwrap(v, f, atlas_px, padding=padding, corner_normals=_corner_normals(v, f))
    return _dilate(v, f, atlas, border)


def _dilate(v: np.ndarray, f: np.ndarray, atlas: Atlas, border: int) -> PreparedMesh:
    from scipy import ndimage
    from scipy.spatial import cKDTree

    n = atlas.size
    cov = atlas.covered
    charts, _ = ndimage.label(cov, structure=np.ones((3, 3)))
    dist, (ir, ic) = ndimage.distance_transform_cdt(~cov, metric="chessboard", return_indices=True)
    bmask = (~cov) & (dist <= border)
    core = np.flatnonzero(cov.ravel())
    bord = np.flatnonzero(bmask.ravel())
    # per atlas face: texel coordinates of its corners and 3D corners
    uvx = atlas.uv[:, 0] * n - 0.5
    uvy = (1.0 - atlas.uv[:, 1]) * n - 0.5
    tface = atlas.texel_face.ravel()
    q = ir.ravel()[bord] * n + ic.ravel()[bord]  # nearest chart texel of each border texel
    fq = tface[q]
    br, bc = np.divmod(bord, n)
    af = atlas.faces[fq]
    xs, ys = uvx[af], uvy[af]
    det = (ys[:, 1] - ys[:, 2]) * (xs[:, 0] - xs[:, 2]) + (xs[:, 2] - xs[:, 1]) * (
        ys[:, 0] - ys[:, 2]
    )
    l0 = ((ys[:, 1] - ys[:, 2]) * (bc - xs[:, 2]) + (xs[:, 2] - xs[:, 1]) * (br - ys[:, 2])) / det
    l1 = ((ys[:, 2] - ys[:, 0]) * (bc - xs[:, 2]) + (xs[:, 0] - xs[:, 2]) * (br - ys[:, 2])) / det
    lam = np.stack([l0, l1, 1.0 - l0 - l1], axis=1)
    plane_pt = (lam[:, :, None] * atlas.vertices[af]).sum(axis=1)
    # snap onto the surface: the face of the nearest core texel, projected and clamped
    core_pts = atlas.texel_point.reshape(-1, 3)[core]
    _, near = cKDTree(core_pts).query(plane_pt)
    g = tface[core[near]]
    snap_b = _project_bary(atlas.vertices[atlas.faces[g]], plane_pt)
    snap_pt = (snap_b[:, :, None] * atlas.vertices[atlas.faces[g]]).sum(axis=1)
    tn = atlas.texel_normal.reshape(-1, 3)
    ext_face = np.concatenate([tface[core], g])
    ext_bary = np.concatenate([atlas.texel_bary.reshape(-1, 3)[core], snap_b])
    ext_point = np.concatenate([core_pts, snap_pt])
    ext_normal = np.concatenate([tn[core], tn[core[near]]])
    # texel area: 3D area of the (chart) face over its area in texels²
    a3 = triangle_areas(atlas.vertices, atlas.faces)
    auv = 0.5 * np.abs(
        (uvx[atlas.faces[:, 1]] - uvx[atlas.faces[:, 0]])
        * (uvy[atlas.faces[:, 2]] - uvy[atlas.faces[:, 0]])
        - (uvx[atlas.faces[:, 2]] - uvx[atlas.faces[:, 0]])
        * (uvy[atlas.faces[:, 1]] - uvy[atlas.faces[:, 0]])
    )
    ratio = a3 / np.maximum(auv, 1e-12)
    ext_area = np.concatenate([ratio[tface[core]], ratio[fq]])
    ext_chart = np.concatenate([charts.ravel()[core], charts.ravel()[q]])
    # faces are given in input-vertex terms from here on (atlas face f = input face f)
    return PreparedMesh(
        vertices=v,
        faces=f,
        fan_area=fan_areas(v, f),
        atlas=atlas,
        core=core,
        border=bord,
        ext_face=ext_face,
        ext_bary=ext_bary,
        ext_point=ext_point,
        ext_normal=ext_normal,
        ext_area=ext_area,
        ext_chart=ext_chart.astype(np.int64),
        texel_mm=float(np.sqrt(np.median(ratio[tface[core]]))),
    )


def _project_bary(tri: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Barycentrics (n, 3) of the points p projected onto the triangles' planes, clamped ≥ 0."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    d00 = (v0 * v0).sum(1)
    d01 = (v0 * v1).sum(1)
    d11 = (v1 * v1).sum(1)
    d20 = (v2 * v0).sum(1)
    d21 = (v2 * v1).sum(1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-300)
    l1 = (d11 * d20 - d01 * d21) / den
    l2 = (d00 * d21 - d01 * d20) / den
    lam = np.clip(np.stack([1.0 - l1 - l2, l1, l2], axis=1), 0.0, None)
    return lam / lam.sum(axis=1, keepdims=True)
