"""Render a fitted spatially varying Lafortune model (a :class:`SvbrdfModel`) from a view.

The model's own prediction of a photograph, in its colour space (CIE XYZ, D50 PCS, white
Y = 1), for one point light:

    L(x) = Σ_j t_j(uv(x)) · f_j(wi, wo) · I · cos θi / r²

- visibility: a primary ray per pixel sample (pixel centres at +0.5, the
  :class:`~engine.camera.PinholeCamera` convention) cast against the model's atlas mesh with
  Mitsuba (:func:`engine.sim.meshes.cast_rays`); 0 where it hits nothing;
- shadows: a ray from the hit point (offset along the normal) to the light against the same
  mesh; 0 where anything is in between;
- ``t_j``: bilinear lookup of the weight atlas at the hit point's interpolated UV (texel centres
  at u = (j + 0.5)/W, v = 1 − (i + 0.5)/H, clamped at the atlas border — Blender's Image Texture
  with Linear interpolation and EXTEND extension, which the import uses);
- ``f_j``: :func:`lafortune.evaluate` (one-sided) in the local frame of the **shading
  normal**: the model's corner normals (``SvbrdfModel.normals``, the smooth normals the
  capture was rendered with) interpolated at the hit, as Mitsuba interpolates vertex normals;
  the geometric (face) normal when the model has none (then the Blender import's flat shading
  agrees too). cos θi is taken in the same frame (Mitsuba's BSDF convention). The tangents are
  the Duff et al. (2017) frame of the normal (they matter only for anisotropic lobes, Cx ≠ Cy).
- units: lengths in mm, so with ``intensity`` in W/sr the result is in W/(sr·mm²) per unit of
  the model's white; multiply by 1e6 for W/(sr·m²) (Blender renders in metres).

The inside (the side the winding points away from) renders black (the BRDF is one-sided).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...camera import PinholeCamera
from ...sim.meshes import cast_rays, triangle_mesh
from .lafortune import evaluate
from .model_io import SvbrdfModel


def shading_frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tangents (s, t) completing unit normals ``n`` (…, 3) to a right-handed frame (Duff 2017)."""
    sign = np.where(n[..., 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[..., 2])
    b = n[..., 0] * n[..., 1] * a
    s = np.stack([1.0 + sign * n[..., 0] ** 2 * a, sign * b, -sign * n[..., 0]], axis=-1)
    t = np.stack([b, sign + n[..., 1] ** 2 * a, -n[..., 1]], axis=-1)
    return s, t


def to_local(v: np.ndarray, s: np.ndarray, t: np.ndarray, n: np.ndarray) -> np.ndarray:
    """World vectors (…, 3) in the frame (s, t, n)."""
    return np.stack([(v * s).sum(-1), (v * t).sum(-1), (v * n).sum(-1)], axis=-1)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit geometric normals (F, 3) of counter-clockwise triangles."""
    p = vertices[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300)


def sample_weights(model: SvbrdfModel, uv: np.ndarray) -> np.ndarray:
    """Bilinear weights (N, K) at atlas coordinates ``uv`` (N, 2), clamped at the border."""
    h, w = model.weights.shape[:2]
    col = np.clip(uv[:, 0] * w - 0.5, 0.0, w - 1.0)
    row = np.clip((1.0 - uv[:, 1]) * h - 0.5, 0.0, h - 1.0)
    c0 = np.minimum(np.floor(col).astype(np.intp), max(w - 2, 0))
    r0 = np.minimum(np.floor(row).astype(np.intp), max(h - 2, 0))
    c1, r1 = np.minimum(c0 + 1, w - 1), np.minimum(r0 + 1, h - 1)
    fc, fr = (col - c0)[:, None], (row - r0)[:, None]
    wt = model.weights.astype(np.float64)
    top = wt[r0, c0] * (1 - fc) + wt[r0, c1] * fc
    bottom = wt[r1, c0] * (1 - fc) + wt[r1, c1] * fc
    return top * (1 - fr) + bottom * fr


def brdf_at_texels(model: SvbrdfModel, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """Σ_j t_j f_j(wi, wo) at every texel: (H, W, 3) XYZ.

    ``wi``, ``wo``: shading-frame directions (3,) or (H, W, 3) (z = normal, pointing away).
    """
    wi = np.broadcast_to(np.asarray(wi, float), model.weights.shape[:2] + (3,))
    wo = np.broadcast_to(np.asarray(wo, float), model.weights.shape[:2] + (3,))
    out = np.zeros(model.weights.shape[:2] + (3,))
    for j, cluster in enumerate(model.clusters):
        out += model.weights[..., j : j + 1].astype(np.float64) * evaluate(cluster, wi, wo)
    return out


def _caster(mi: Any, model: SvbrdfModel):
    mesh = triangle_mesh(mi, "svbrdf_model", model.vertices, model.faces)
    scene = mi.load_dict({"type": "scene", "model": mesh})
    if not mi.variant().startswith("scalar"):
        return lambda o, d: cast_rays(mi, scene, o, d)

    def loop(o: np.ndarray, d: np.ndarray):  # scalar variants take one ray at a time
        t = np.full(len(o), np.inf)
        prim = np.zeros(len(o), np.int64)
        for k in range(len(o)):
            pi = scene.ray_intersect_preliminary(mi.Ray3f(mi.Point3f(o[k]), mi.Vector3f(d[k])))
            if math.isfinite(pi.t):
                t[k], prim[k] = float(pi.t), int(pi.prim_index)
        return t, prim

    return loop


def _barycentric(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (N, 3) of points ``p`` (N, 3) in triangles ``tri`` (N, 3, 3)."""
    e1, e2, q = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], p - tri[:, 0]
    d11, d12, d22 = (e1 * e1).sum(-1), (e1 * e2).sum(-1), (e2 * e2).sum(-1)
    q1, q2 = (q * e1).sum(-1), (q * e2).sum(-1)
    den = np.maximum(d11 * d22 - d12 * d12, 1e-300)
    b1 = (d22 * q1 - d12 * q2) / den
    b2 = (d11 * q2 - d12 * q1) / den
    return np.stack([1 - b1 - b2, b1, b2], axis=-1)


def render_model(
    model: SvbrdfModel,
    camera: PinholeCamera,
    light_mm,
    intensity: float,
    mi: Any = None,
    spp: int = 1,
) -> np.ndarray:
    """(H, W, 3) XYZ radiance of the model seen by ``camera`` under a point light (see module).

    ``spp`` samples per pixel on a regular ``n × n`` sub-pixel grid, ``n = round(√spp)``
    (1: the pixel centre), averaged. ``mi``: Mitsuba with a variant set (any; an ``rgb``
    variant is enough for ray casting); default :func:`engine.sim.runtime.mitsuba`.
    """
    if mi is None:
        from ...sim.runtime import mitsuba

        mi, _ = mitsuba()
    light = np.asarray(light_mm, dtype=float)
    cast = _caster(mi, model)
    normals = face_normals(model.vertices, model.faces)
    scale = float(np.linalg.norm(np.ptp(model.vertices, axis=0)))
    eps = 1e-5 * max(scale, 1e-9)
    n_sub = max(1, int(round(math.sqrt(max(int(spp), 1)))))
    offsets = (np.arange(n_sub) + 0.5) / n_sub
    h, w = camera.height, camera.width
    cols, rows = np.meshgrid(np.arange(w), np.arange(h))
    total = np.zeros((h * w, 3))
    for oy in offsets:
        for ox in offsets:
            pix = np.stack([cols + ox, rows + oy], axis=-1).reshape(-1, 2)
            origin, dirs = camera.rays(pix)
            orig = np.broadcast_to(origin, dirs.shape)
            t, prim = cast(orig, dirs)
            hit = np.isfinite(t)
            if not hit.any():
                continue
            idx = np.nonzero(hit)[0]
            p = orig[idx] + t[idx, None] * dirs[idx]
            f_idx = prim[idx]
            n_geo = normals[f_idx]
            bary = _barycentric(p, model.vertices[model.faces[f_idx]])
            if model.normals is None:
                n = n_geo
            else:  # smooth shading: the corner normals interpolated, as Mitsuba does
                n = np.einsum("nk,nkc->nc", bary, model.normals[f_idx])
                n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
            uv = np.einsum("nk,nkc->nc", bary, model.uv[model.faces[f_idx]])
            to_light = light - p
            r2 = (to_light**2).sum(-1)
            wi_w = to_light / np.sqrt(r2)[:, None]
            wo_w = -dirs[idx]
            cos_i = (wi_w * n).sum(-1)
            lit = (cos_i > 0) & ((wo_w * n).sum(-1) > 0)
            # shadow rays: t in units of |to_light|, so an occluder sits at t < 1
            o_s = p + n_geo * eps
            d_s = light - o_s
            ts, _ = cast(o_s[lit], d_s[lit])
            unshadowed = np.zeros(len(idx), bool)
            unshadowed[np.nonzero(lit)[0]] = ~(ts < 1.0 - 1e-6)
            s_, t_ = shading_frame(n)
            wi = to_local(wi_w, s_, t_, n)
            wo = to_local(wo_w, s_, t_, n)
            tw = sample_weights(model, uv)
            f = np.zeros((len(idx), 3))
            for j, cluster in enumerate(model.clusters):
                f += tw[:, j : j + 1] * evaluate(cluster, wi, wo)
            e = intensity * np.maximum(cos_i, 0.0) / r2 * unshadowed
            total[idx] += f * e[:, None]
    return (total / n_sub**2).reshape(h, w, 3)
