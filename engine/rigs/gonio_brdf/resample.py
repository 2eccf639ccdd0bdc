"""Resampling the HDR views onto the atlas: the per-texel BRDF samples (§5.2.1).

For each view the texel centres are projected into the camera; a texel gives a sample when

- it faces the camera and the light (cos θo, cos θi > ``MIN_COS``);
- nothing lies between it and the camera (a ray cast with Mitsuba against the known geometry)
  and its pixel is not on a silhouette or depth edge (the depth map's 4-neighbours hit the
  object within ``EDGE_TOL`` of the object's size: a pixel that straddles an edge mixes
  surfaces);
- the light reaches it (a shadow ray against the known geometry);
- the HDR pixel is resolved (the merge's NaN rule).

The sample is ``f = XYZ · g_ref / (π · g)`` with ``g = cos θi / r²`` of the point light at the
texel and ``g_ref`` that of the chart centre: the chart-based colour path maps camera rates to
the XYZ a diffuser of that reflectance would show at the chart centre, and the light's unknown
intensity cancels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...sim.meshes import cast_rays, triangle_mesh
from .atlas import Atlas, local_frames, to_local
from .poses import camera_from_json, irradiance_factor
from .svbrdf_fit import Samples

MIN_COS = 0.08
EDGE_TOL = 0.05  # depth jump between neighbouring pixels (× object size) that marks an edge


@dataclass
class GeometryScene:
    mi: object
    scene: object
    size_mm: float


def geometry_scene(mi, vertices: np.ndarray, faces: np.ndarray) -> GeometryScene:
    mesh = triangle_mesh(mi, "object", vertices, faces)
    scene = mi.load_dict({"type": "scene", "object": mesh})
    ext = np.ptp(np.asarray(vertices, float), axis=0).max()
    return GeometryScene(mi, scene, float(ext))


def depth_map(geo: GeometryScene, camera) -> np.ndarray:
    """Distance (mm) from the camera centre to the first surface along each pixel ray."""
    origin, dirs = camera.rays()
    d = dirs.reshape(-1, 3)
    t, _ = cast_rays(geo.mi, geo.scene, np.broadcast_to(origin, d.shape), d)
    return t.reshape(camera.height, camera.width)


def edge_free(depth: np.ndarray, tol: float) -> np.ndarray:
    """Pixels whose 4-neighbours hit the surface at a depth within ``tol`` of theirs."""
    ok = np.isfinite(depth)
    out = ok.copy()
    pad = np.pad(depth, 1, constant_values=np.inf)
    for dr, dc in ((0, 1), (2, 1), (1, 0), (1, 2)):
        nb = pad[dr : dr + depth.shape[0], dc : dc + depth.shape[1]]
        with np.errstate(invalid="ignore"):
            out &= np.isfinite(nb) & (np.abs(nb - depth) < tol)
    return out


@dataclass
class ViewSamples:
    """One view's samples: texel indices (flat), local wi/wo, the sampled XYZ images' values."""

    texel: np.ndarray
    wi: np.ndarray
    wo: np.ndarray
    factor: np.ndarray  # g_ref / (π g): multiplies an XYZ rate into a BRDF value
    pixel: np.ndarray  # (n, 2) row, col of the nearest pixel
    counts: dict


def view_samples(
    geo: GeometryScene,
    atlas: Atlas,
    view: dict,
    g_ref: float,
    resolved: np.ndarray,
) -> ViewSamples:
    """The texels that one view sees lit, with their directions (module doc)."""
    cam = camera_from_json(view["camera"])
    light = np.asarray(view["light_mm"], float)
    cov = atlas.covered.ravel()
    idx = np.flatnonzero(cov)
    p = atlas.texel_point.reshape(-1, 3)[idx]
    n = atlas.texel_normal.reshape(-1, 3)[idx]
    to_cam = cam.position - p
    dist_c = np.linalg.norm(to_cam, axis=1)
    wo = to_cam / dist_c[:, None]
    to_light = light - p
    dist_l = np.linalg.norm(to_light, axis=1)
    wi = to_light / dist_l[:, None]
    cos_o = (wo * n).sum(1)
    cos_i = (wi * n).sum(1)
    facing = (cos_o > MIN_COS) & (cos_i > MIN_COS)
    pix, z = cam.project(p)
    col = np.floor(pix[:, 0]).astype(np.int64)
    row = np.floor(pix[:, 1]).astype(np.int64)
    inside = (z > 0) & (col >= 0) & (col < cam.width) & (row >= 0) & (row < cam.height)
    keep = facing & inside
    depth = depth_map(geo, cam)
    clean = edge_free(depth, EDGE_TOL * geo.size_mm) & resolved
    rr, cc = np.clip(row, 0, cam.height - 1), np.clip(col, 0, cam.width - 1)
    cand = np.flatnonzero(keep & clean[rr, cc])
    # visible: the ray from the camera to the texel's point hits nothing before it
    t, _ = cast_rays(geo.mi, geo.scene, np.broadcast_to(cam.position, (cand.size, 3)), -wo[cand])
    eps = 1e-3 * geo.size_mm
    seen = t >= dist_c[cand] - 2 * eps
    visible = np.zeros(idx.size, bool)
    visible[cand[seen]] = True
    sel = np.flatnonzero(visible)
    t, _ = cast_rays(geo.mi, geo.scene, p[sel] + eps * n[sel], wi[sel])
    lit = t >= dist_l[sel] - 2 * eps
    sel = sel[lit]
    frames = local_frames(n[sel])
    g = irradiance_factor(p[sel], n[sel], light)
    counts = {
        "texels": int(idx.size),
        "facing": int(facing.sum()),
        "in_image": int(keep.sum()),
        "visible": int(visible.sum()),
        "lit": int(sel.size),
    }
    return ViewSamples(
        texel=idx[sel],
        wi=to_local(frames, wi[sel]),
        wo=to_local(frames, wo[sel]),
        factor=g_ref / (math.pi * g),
        pixel=np.stack([rr[sel], cc[sel]], axis=1),
        counts=counts,
    )


def brdf_samples(views: list[ViewSamples], images: list[np.ndarray]) -> Samples:
    """All views' samples of XYZ-rate images (H, W, 3) as BRDF samples (NaN pixels dropped)."""
    parts = []
    for vs, img in zip(views, images, strict=True):
        xyz = img[vs.pixel[:, 0], vs.pixel[:, 1]]
        ok = np.all(np.isfinite(xyz), axis=1)
        parts.append((xyz[ok] * vs.factor[ok, None], vs.wi[ok], vs.wo[ok], vs.texel[ok]))
    if not parts:
        z = np.zeros((0, 3))
        return Samples(z, z, z, np.zeros(0, np.int64))
    return Samples(*(np.concatenate([p[i] for p in parts]) for i in range(4)))
