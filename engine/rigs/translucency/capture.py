"""The simulated acquisition of the translucency rig and its resampling (thesis §7.4–7.6.1).

Geometry (all in the **object frame**, mm, z up, the object centred at the origin as
``objects.build_object`` leaves it):

- **Turntable**: the object turns about +z by ``φ``; we keep the object fixed and turn the
  projector (and, in the full rig, nothing else: the cameras are placed around the *object* in
  its own frame, one set of views per turntable position is the caller's choice).
- **Laser projector** (§3.3.2): a 2D galvanometer scanner at ``projector_pose["position_mm"]``
  aimed at ``target_mm`` (default the origin); a beam leaves it at angles ``(u, v)`` (radians,
  about the projector's y and x axes). :func:`laser_spots` sweeps a jittered grid in (u, v) of
  angular pitch ``spacing_mm / |position − target|`` over the object's bounding sphere and keeps
  the first surface hit of each beam (Mitsuba ray cast): spots about ``spacing_mm`` apart where the
  surface faces the projector, sparser on oblique surfaces.
- **Cameras** (§3.2.4, 20–30 views): :func:`camera_views`, pinholes on a sphere around the object
  (golden-angle azimuths, stratified elevations, seeded), OpenCV axes (``engine.camera``).

Images (:func:`render_laser_images`): eq. 7.2, the exitant radiance ``L = F_t,o(η, ω_o) · B/π``
of the vertex radiosity ``B`` (W/mm² per W of beam power, ``transport.impulse_response``)
barycentrically interpolated at each pixel's primary hit (ray cast with Mitsuba: occlusion),
``F_t,o = 1 − F_r`` with Schlick's approximation (thesis, §2.4.1) or the unpolarised dielectric
Fresnel formula at the smoothly interpolated vertex normal. Units of ``L``: W/(mm²·sr) per W of
beam. A multiplicative **laser speckle** field (:class:`Speckle`), then the HDR camera: the
signal ``L · signal_scale`` (e⁻/s) exposed at each of ``exposure_times`` (shot noise, read noise,
saturation, quantisation: ``CameraModel.hdr_series``), merged (``CameraModel.merge_hdr``) and
divided by ``signal_scale`` again, so the HDR image is in the units of ``L``. A pixel channel is
**valid** where at least one exposure is neither saturated (DN ≥ 0.98·DN_max) nor too dark
(DN < ``dark_dn``) and the pixel sees the object. The **registration image** (§7.4: the object
fully lit by spotlights, for silhouette registration) is the same pipeline for a uniform diffuse
illumination: a constant radiosity ``registration_radiosity`` on every vertex.

Resampling (§7.6.1, with the per-view precomputation of §7.5): per view, each vertex is
projected; it is used where it is visible (a ray from the camera centre reaches it first, within
``1e-3`` of the distance), faces the camera with ``cos θ_o ≥ min_cos`` (grazing views rejected,
§7.5), and all four pixels of its bilinear footprint are valid. The view's estimate is
``B = π L / F_t,o`` and views are averaged with weights ``cos θ_o``; vertices no view sees are
NaN. :func:`prepare_views` does the per-view work once (projections, visibility, weights); the
per-image work is then four gathers and a weighted sum per vertex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...camera import CameraModel, PinholeCamera, look_at_camera
from ...errors import BadInput
from ...sim.meshes import cast_rays, triangle_mesh
from ...sim.runtime import mitsuba
from ..gonio_brdf.poses import GOLDEN_ANGLE, camera_from_json, focal_px
from .transport import fresnel_dielectric

FRESNEL_MODELS = ("schlick", "dielectric")
VISIBILITY_REL_EPS = 1e-3  # a vertex is visible if the first hit is within 0.1 % of its distance


# ---------------------------------------------------------------------------- geometry helpers


@dataclass
class Geometry:
    """A mesh (mm) ready for ray casting: vertices, faces, normals, the Mitsuba scene."""

    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray
    edge_mm: float  # median edge length
    mi: Any
    scene: Any
    # traced views by camera and supersampling (the geometry never changes: a capture of many
    # laser spots through the same cameras traces each view once)
    traces: dict = field(default_factory=dict, repr=False, compare=False)


def geometry(vertices: np.ndarray, faces: np.ndarray, variant: str | None = None) -> Geometry:
    """A :class:`Geometry` (pass it as ``vertices`` to the functions below to reuse the scene)."""
    if isinstance(vertices, Geometry):
        return vertices
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise BadInput("mesh: vertices must be (V, 3) and faces (F, 3) with F > 0")
    cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    vn = np.zeros_like(v)
    for k in range(3):
        np.add.at(vn, f[:, k], cr)
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    edge = float(np.median(np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)))
    mi, _ = mitsuba(variant)
    scene = mi.load_dict({"type": "scene", "object": triangle_mesh(mi, "object", v, f)})
    return Geometry(v, f, vn, edge, mi, scene)


def _geo(vertices, faces) -> Geometry:
    return vertices if isinstance(vertices, Geometry) else geometry(vertices, faces)


def _camera(c) -> PinholeCamera:
    return c if isinstance(c, PinholeCamera) else camera_from_json(c)


def _barycentric(tri: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (n, 3) of points p (n, 3) in triangles tri (n, 3, 3)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    d00 = (v0 * v0).sum(1)
    d01 = (v0 * v1).sum(1)
    d11 = (v1 * v1).sum(1)
    d20 = (v2 * v0).sum(1)
    d21 = (v2 * v1).sum(1)
    den = d00 * d11 - d01 * d01
    den = np.where(np.abs(den) > 1e-300, den, 1e-300)
    w1 = (d11 * d20 - d01 * d21) / den
    w2 = (d00 * d21 - d01 * d20) / den
    return np.clip(np.stack([1 - w1 - w2, w1, w2], axis=1), 0.0, 1.0)


def exit_transmittance(cos_o: np.ndarray, eta: float, model: str = "schlick") -> np.ndarray:
    """``F_t,o = 1 − F_r(θ_o)`` (eq. 7.2): Schlick's approximation or the dielectric formula."""
    if model not in FRESNEL_MODELS:
        raise BadInput(f"fresnel = {model!r}: allowed are {', '.join(FRESNEL_MODELS)}")
    c = np.clip(np.asarray(cos_o, float), 0.0, 1.0)
    if model == "schlick":
        r0 = ((eta - 1.0) / (eta + 1.0)) ** 2
        return 1.0 - (r0 + (1.0 - r0) * (1.0 - c) ** 5)
    r, _ = fresnel_dielectric(c, float(eta))
    return 1.0 - r


def _rot_z(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# ---------------------------------------------------------------------------- 1. laser spots


def turntable_angles(turntable_positions) -> np.ndarray:
    """Turntable angles (degrees): an int N gives ``360·k/N``; a sequence is taken as degrees."""
    if np.isscalar(turntable_positions):
        n = int(turntable_positions)
        if n < 1:
            raise BadInput(f"turntable_positions = {turntable_positions!r}: must be >= 1")
        return 360.0 * np.arange(n) / n
    a = np.asarray(turntable_positions, float).ravel()
    if a.size == 0:
        raise BadInput("turntable_positions: empty list of angles")
    return a


def laser_spots(
    vertices,
    faces,
    spacing_mm: float,
    turntable_positions,
    projector_pose: dict,
    seed: int,
    min_spacing_mm: float | None = None,
    jitter: float = 0.5,
    min_cos: float = 0.1,
) -> list[dict]:
    """Laser spots on the surface: a jittered grid of beams in projector angles, per turntable.

    Parameters
    ----------
    vertices, faces : the object mesh (mm), or a :class:`Geometry` as ``vertices``.
    spacing_mm : float
        Spot spacing on a surface facing the projector at its target distance (mm).
    turntable_positions : int or sequence of degrees
        ``N`` positions ``360·k/N`` or the angles themselves (rotation of the object about +z).
    projector_pose : dict
        ``position_mm`` (3,), optional ``target_mm`` (3,, default origin), in the frame of the
        turntable (= the object's at angle 0).
    seed : int
        Seeds the grid's jitter (``default_rng([seed, 7401])``).
    min_spacing_mm : float, optional
        The smallest allowed spacing: the mesh's texel/edge size (default its median edge).
    jitter : float
        Fraction of a grid cell each beam is displaced by (uniform, ±jitter/2).
    min_cos : float
        Beams hitting the surface more grazing than this (cos of incidence) are dropped.

    Returns
    -------
    list of dict, one per spot: ``index``, ``turntable_index``, ``turntable_deg``,
    ``point_mm`` (object frame), ``face``, ``barycentric``, ``direction`` (unit beam direction
    of travel, object frame), ``cos_incidence``, ``projector_angles_deg`` (u, v).

    Raises
    ------
    BadInput
        ``spacing_mm`` not positive or below ``min_spacing_mm``; a projector inside the object's
        bounding sphere.
    """
    geo = _geo(vertices, faces)
    limit = float(geo.edge_mm if min_spacing_mm is None else min_spacing_mm)
    if not (np.isfinite(spacing_mm) and spacing_mm > 0):
        raise BadInput(f"laser spacing_mm = {spacing_mm!r}: must be a positive number of mm")
    if spacing_mm < limit:
        raise BadInput(
            f"laser spacing_mm = {spacing_mm:g}: below the mesh's texel/edge size "
            f"{limit:.4g} mm; spots closer than one texel/edge cannot be told apart "
            f"(use spacing_mm >= {limit:.4g} or a finer mesh)"
        )
    pos0 = np.asarray(projector_pose["position_mm"], float)
    target = np.asarray(projector_pose.get("target_mm", (0.0, 0.0, 0.0)), float)
    dist = float(np.linalg.norm(pos0 - target))
    radius = float(np.linalg.norm(geo.vertices - target, axis=1).max())
    if dist <= radius:
        raise BadInput(
            f"projector position_mm = {pos0.tolist()}: {dist:g} mm from the target, inside the "
            f"object's bounding sphere (radius {radius:g} mm)"
        )
    half = math.asin(min(radius / dist, 1.0))
    pitch = float(spacing_mm) / dist
    n = int(math.ceil(2 * half / pitch))
    rng = np.random.default_rng([int(seed), 7401])
    z = (target - pos0) / dist
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    spots: list[dict] = []
    for k, deg in enumerate(turntable_angles(turntable_positions)):
        g = (np.arange(n) + 0.5) * pitch - half
        uu, vv = np.meshgrid(g, g, indexing="ij")
        uu = uu + jitter * pitch * (rng.random(uu.shape) - 0.5)
        vv = vv + jitter * pitch * (rng.random(vv.shape) - 0.5)
        uu, vv = uu.ravel(), vv.ravel()
        keep = np.hypot(uu, vv) <= half
        uu, vv = uu[keep], vv[keep]
        d = (
            np.tan(uu)[:, None] * x[None] + np.tan(vv)[:, None] * y[None] + z[None]
        )  # galvo angles → direction (projector frame)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rot = _rot_z(-math.radians(deg))  # the object turned by +φ = the projector by −φ
        o = rot @ pos0
        dw = d @ rot.T
        t, prim = cast_rays(geo.mi, geo.scene, np.broadcast_to(o, dw.shape), dw)
        hit = np.isfinite(t)
        if not np.any(hit):
            continue
        dw, t, prim, uu, vv = dw[hit], t[hit], prim[hit], uu[hit], vv[hit]
        p = o + t[:, None] * dw
        tri = geo.vertices[geo.faces[prim]]
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        cos = -(fn * dw).sum(1)
        ok = cos >= min_cos
        bary = _barycentric(tri, p)
        for i in np.flatnonzero(ok):
            spots.append(
                {
                    "index": len(spots),
                    "turntable_index": k,
                    "turntable_deg": float(deg),
                    "point_mm": p[i].tolist(),
                    "face": int(prim[i]),
                    "barycentric": bary[i].tolist(),
                    "direction": dw[i].tolist(),
                    "cos_incidence": float(cos[i]),
                    "projector_angles_deg": [math.degrees(uu[i]), math.degrees(vv[i])],
                }
            )
    return spots


# ---------------------------------------------------------------------------- 2. camera views


def camera_views(
    count: int,
    distance_mm: float,
    width_px: int,
    height_px: int,
    fov_deg: float,
    seed: int,
    elevation_min_deg: float = -20.0,
    elevation_max_deg: float = 60.0,
    target_mm=(0.0, 0.0, 0.0),
) -> list[dict]:
    """``count`` pinhole cameras around the object (``PinholeCamera.to_json`` dicts).

    Azimuths step by the golden angle (± 0.1 rad seeded jitter), elevations are stratified in
    ``[elevation_min_deg, elevation_max_deg]`` (seeded permutation, ``default_rng([seed,
    7402])``); every camera looks at ``target_mm`` from ``distance_mm`` with image rows towards
    −z (image y towards −y when looking straight down). ``fov_deg`` is horizontal.
    """
    n = int(count)
    if n < 1 or distance_mm <= 0 or width_px < 2 or height_px < 2 or not 0 < fov_deg < 180:
        raise BadInput(
            f"camera_views: count = {count}, distance_mm = {distance_mm}, size = "
            f"{width_px}×{height_px}, fov_deg = {fov_deg}: need count >= 1, distance > 0, "
            "at least 2×2 pixels and 0 < fov < 180"
        )
    rng = np.random.default_rng([int(seed), 7402])
    lo, hi = math.radians(elevation_min_deg), math.radians(elevation_max_deg)
    elev = lo + (hi - lo) * (rng.permutation(n) + rng.random(n)) / n
    target = np.asarray(target_mm, float)
    f = focal_px(int(width_px), float(fov_deg))
    out = []
    for k in range(n):
        az = k * GOLDEN_ANGLE + rng.uniform(-0.1, 0.1)
        ce = math.cos(elev[k])
        pos = target + distance_mm * np.array(
            [ce * math.cos(az), ce * math.sin(az), math.sin(elev[k])]
        )
        down = np.array([0.0, 0.0, -1.0])
        if abs(math.sin(elev[k])) > 0.999:
            down = np.array([0.0, -1.0, 0.0])
        cam = look_at_camera(pos, target, down, int(width_px), int(height_px), f)
        out.append(cam.to_json())
    return out


# ---------------------------------------------------------------------------- 3. images


@dataclass(frozen=True)
class Speckle:
    """Multiplicative laser speckle: a seeded, spatially correlated gamma field of mean 1.

    Per view and laser colour, white Gaussian noise is low-pass filtered with a Gaussian of
    ``grain_px`` pixels (standard deviation), rescaled to unit variance (a correlated standard
    normal field ``g``) and mapped through the gamma quantile function: ``s =
    Γ⁻¹_k(Φ(g)) / k`` with shape ``k = 1/contrast²`` — a Gaussian copula, so ``s`` has exactly
    the gamma marginal of mean 1 and contrast ``std/mean = contrast`` (the statistics of
    integrated speckle, Goodman: ``contrast = 1`` fully developed, ``1/√M`` for M independent
    speckle patterns averaged by a pixel) and a correlation length of about ``2·grain_px``.
    ``contrast = 0`` disables it. Colours get independent fields (different wavelengths).
    """

    contrast: float = 0.0
    grain_px: float = 1.0

    def field(self, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
        if self.contrast <= 0:
            return np.ones(shape)
        from scipy.ndimage import gaussian_filter
        from scipy.special import gammaincinv, ndtr

        g = rng.standard_normal(shape)
        if self.grain_px > 0:
            g = gaussian_filter(g, float(self.grain_px), mode="wrap")
        g = (g - g.mean()) / max(float(g.std()), 1e-300)
        k = 1.0 / float(self.contrast) ** 2
        u = np.clip(ndtr(g), 1e-12, 1 - 1e-12)
        return gammaincinv(k, u) / k


def _trace_view(geo: Geometry, cam: PinholeCamera, supersample: int):
    """Per pixel sample: hit mask, face, barycentrics, cos θ_o at the smooth normal (cached on
    ``geo`` per camera and supersampling; the arrays are shared: do not modify them)."""
    key = (
        np.asarray(cam.K, float).tobytes(),
        np.asarray(cam.R, float).tobytes(),
        np.asarray(cam.position, float).tobytes(),
        int(cam.width),
        int(cam.height),
        int(supersample),
    )
    hit = geo.traces.get(key)
    if hit is None:
        if len(geo.traces) >= 64:  # a bounded cache: views of one capture, not every camera
            geo.traces.clear()
        hit = geo.traces[key] = _trace_view_uncached(geo, cam, supersample)
    return hit


def _trace_view_uncached(geo: Geometry, cam: PinholeCamera, supersample: int):
    q = int(supersample)
    off = (np.arange(q) + 0.5) / q
    cols = (np.arange(cam.width)[:, None] + off[None]).ravel()
    rows = (np.arange(cam.height)[:, None] + off[None]).ravel()
    cc, rr = np.meshgrid(cols, rows)
    origin, dirs = cam.rays(np.stack([cc, rr], axis=-1))
    d = dirs.reshape(-1, 3)
    t, prim = cast_rays(geo.mi, geo.scene, np.broadcast_to(origin, d.shape), d)
    hit = np.isfinite(t)
    p = origin + np.where(hit, t, 0.0)[:, None] * d
    prim = np.where(hit, prim, 0)
    tri = geo.vertices[geo.faces[prim]]
    bary = _barycentric(tri, p)
    n = (geo.vertex_normals[geo.faces[prim]] * bary[:, :, None]).sum(1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    cos = np.clip(-(n * d).sum(1), 0.0, 1.0)
    return hit, prim, bary, cos, t


def _box(a: np.ndarray, h: int, w: int, q: int) -> np.ndarray:
    return a.reshape(h, q, w, q, *a.shape[2:]).mean(axis=(1, 3))


def _camera_pipeline(radiance, camera_model, exposure_times, rng, signal_scale, dark_dn):
    if camera_model is None:
        return radiance.copy(), np.ones(radiance.shape, bool)
    series = camera_model.hdr_series(radiance * signal_scale, exposure_times, rng)
    merged = camera_model.merge_hdr(series, list(exposure_times)) / signal_scale
    z = np.stack(series)
    usable = (z >= float(dark_dn)) & (z < 0.98 * camera_model.dn_max)
    return merged, usable.any(axis=0)


def render_laser_images(
    vertices,
    faces,
    radiosity: np.ndarray,
    cameras: list,
    camera_model: CameraModel | None,
    exposure_times,
    rng: np.random.Generator,
    speckle: Speckle | None = None,
    eta: float = 1.3,
    fresnel: str = "schlick",
    signal_scale: float | None = None,
    dark_dn: float = 8.0,
    supersample: int = 1,
    registration_radiosity: float = 0.1,
    registration: bool = True,
) -> list[dict]:
    """One HDR laser image per camera of the exitant radiance of ``radiosity`` (module doc).

    Parameters
    ----------
    vertices, faces : the mesh (mm) or a :class:`Geometry` as ``vertices``.
    radiosity : (V, 3) vertex radiosity B (W/mm² per W of beam), e.g. ``impulse_response``.
    cameras : PinholeCamera or its JSON, one per view.
    camera_model : CameraModel or None
        ``None``: noise-free (the HDR image is the radiance, valid wherever the object is).
    exposure_times : exposure series (s), e.g. ``engine.camera.exposure_series(6, 1e-3, 4)``.
    rng : numpy Generator for the camera noise and the speckle.
    speckle : :class:`Speckle` (default none).
    eta, fresnel : relative index and ``"schlick"`` or ``"dielectric"`` (eq. 7.2).
    signal_scale : e⁻/s per unit radiance; default: the brightest pixel of all views fills 90 %
        of the full well in the shortest exposure (an auto-exposed HDR series).
    dark_dn : a channel is too dark in an exposure below this DN.
    supersample : q×q rays per pixel, box filtered (anti-aliased silhouettes).
    registration_radiosity : the constant radiosity of the fully lit registration image.

    Returns
    -------
    list of dict per view: ``hdr`` (H, W, 3) radiance W/(mm²·sr) per W, ``valid`` (H, W, 3)
    bool, ``object_mask`` (H, W) bool (every sample of the pixel hits the object),
    ``registration`` (H, W, 3) radiance of the fully lit object (if ``registration``),
    ``signal_scale``.
    """
    geo = _geo(vertices, faces)
    b = np.asarray(radiosity, float)
    if b.shape != (len(geo.vertices), 3):
        raise BadInput(f"radiosity: shape {b.shape}, need ({len(geo.vertices)}, 3)")
    speckle = speckle or Speckle()
    q = int(supersample)
    traced = []
    for c in cameras:
        cam = _camera(c)
        hit, prim, bary, cos, _ = _trace_view(geo, cam, q)
        ft = exit_transmittance(cos, eta, fresnel) * hit
        interp = (b[geo.faces[prim]] * bary[:, :, None]).sum(1)
        h, w = cam.height, cam.width
        rad = _box((ft[:, None] * interp / math.pi).reshape(h * q, w * q, 3), h, w, q)
        reg = _box((ft * registration_radiosity / math.pi).reshape(h * q, w * q), h, w, q)
        mask = _box(hit.reshape(h * q, w * q).astype(float), h, w, q) >= 1.0
        traced.append((cam, rad, reg, mask))
    if signal_scale is None and camera_model is not None:
        peak = max(float(r.max()) for _, r, _, _ in traced)
        t0 = float(np.min(exposure_times))
        signal_scale = 0.9 * camera_model.full_well_e / max(peak * t0, 1e-300)
    scale = float(signal_scale) if signal_scale else 1.0
    out = []
    for cam, rad, reg, mask in traced:
        sp = np.stack([speckle.field((cam.height, cam.width), rng) for _ in range(3)], axis=-1)
        hdr, usable = _camera_pipeline(rad * sp, camera_model, exposure_times, rng, scale, dark_dn)
        view = {
            "hdr": hdr,
            "valid": usable & mask[..., None],
            "object_mask": mask,
            "signal_scale": scale,
        }
        if registration:
            if camera_model is None:
                view["registration"] = np.repeat(reg[..., None], 3, axis=-1)
            else:
                s = (
                    0.5
                    * camera_model.full_well_e
                    / max(float(reg.max()) * min(exposure_times), 1e-300)
                )
                r3 = np.repeat(reg[..., None], 3, axis=-1)
                view["registration"], _ = _camera_pipeline(
                    r3, camera_model, exposure_times, rng, s, dark_dn
                )
        out.append(view)
    return out


# ---------------------------------------------------------------------------- 4. resampling


@dataclass
class ViewMapping:
    """Per view (§7.5): the vertices it sees and their bilinear footprints and weights."""

    vertex: np.ndarray  # (n,) visible vertex indices
    flat: np.ndarray  # (n, 4) flat pixel indices r0c0, r0c1, r1c0, r1c1
    fac: np.ndarray  # (n, 4) bilinear weights × π / F_t,o of each footprint pixel
    weight: np.ndarray  # (n,) cos θ_o at the vertex
    pixel: np.ndarray  # (n, 2) (x = col, y = row)
    shape: tuple[int, int]
    n_points: int  # the vertices (or points) the mapping was made for


def _visible(geo: Geometry, cam: PinholeCamera, v: np.ndarray) -> np.ndarray:
    if len(v) == 0:
        return np.zeros(0, bool)
    d = v - cam.position
    t, _ = cast_rays(geo.mi, geo.scene, np.broadcast_to(cam.position, d.shape), d)
    return t >= 1.0 - VISIBILITY_REL_EPS


def prepare_views(
    cameras: list,
    vertices,
    faces=None,
    eta: float = 1.3,
    fresnel: str = "schlick",
    min_cos: float = 0.2,
    depth_tol_mm: float | None = None,
    points: np.ndarray | None = None,
    normals: np.ndarray | None = None,
) -> list[ViewMapping]:
    """The per-view precomputation of §7.5: projections, visibility, weights, Fresnel.

    A vertex is used in a view when it is in front of the camera, faces it (``cos θ_o ≥
    min_cos``), its bilinear footprint lies inside the image, the ray to it is not blocked
    (first hit within 0.1 % of its distance) and each of the footprint's four pixel rays first
    hits the surface within ``depth_tol_mm`` (default two median edges) of the vertex's
    distance (no footprint straddles a depth discontinuity). One ray cast per vertex and per
    pixel, once per view. ``points``/``normals`` (n, 3): other surface points than the
    vertices (e.g. texel centres, :func:`spot_patch`).
    """
    geo = _geo(vertices, faces)
    pts = geo.vertices if points is None else np.asarray(points, float)
    nrm = geo.vertex_normals if normals is None else np.asarray(normals, float)
    out = []
    for c in cameras:
        cam = _camera(c)
        pix, depth = cam.project(pts)
        cos = ((cam.position - pts) * nrm).sum(1)
        cos = cos / np.maximum(np.linalg.norm(cam.position - pts, axis=1), 1e-300)
        fr, fc = pix[:, 1] - 0.5, pix[:, 0] - 0.5  # index coordinates (centres at +0.5)
        h, w = cam.height, cam.width
        ok = (depth > 0) & (cos >= min_cos) & (fr >= 0) & (fc >= 0) & (fr < h - 1) & (fc < w - 1)
        idx = np.flatnonzero(ok)
        idx = idx[_visible(geo, cam, pts[idx])]
        fr, fc = fr[idx], fc[idx]
        r0, c0 = np.floor(fr).astype(np.intp), np.floor(fc).astype(np.intp)
        ar, ac = fr - r0, fc - c0
        flat = np.stack([r0 * w + c0, r0 * w + c0 + 1, (r0 + 1) * w + c0, (r0 + 1) * w + c0 + 1], 1)
        # depth discontinuities: every pixel of the footprint must see the vertex's surface
        # (its first hit within ``depth_tol_mm`` of the vertex's distance), not an occluder's
        # edge or the background behind a silhouette
        _, _, _, pcos, dist = _trace_view(geo, cam, 1)
        vd = np.linalg.norm(pts[idx] - cam.position, axis=1)
        tol = 2.0 * geo.edge_mm if depth_tol_mm is None else float(depth_tol_mm)
        same = (np.abs(dist[flat] - vd[:, None]) <= tol).all(axis=1)
        idx, flat, ar, ac = idx[same], flat[same], ar[same], ac[same]
        bw = np.stack([(1 - ar) * (1 - ac), (1 - ar) * ac, ar * (1 - ac), ar * ac], 1)
        # eq. 7.2 inverted per pixel (the Fresnel term precomputed per pixel, §7.5): the
        # bilinear weights times π / F_t,o at each footprint pixel's own viewing angle
        ft_pix = exit_transmittance(pcos, eta, fresnel)
        fac = bw * (math.pi / np.maximum(ft_pix[flat], 1e-6))
        out.append(ViewMapping(idx, flat, fac, cos[idx], pix[idx], (h, w), len(pts)))
    return out


def _as_view(img) -> tuple[np.ndarray, np.ndarray | None]:
    if isinstance(img, dict):
        return np.asarray(img["hdr"]), img.get("valid")
    return np.asarray(img), None


def resample_to_vertices(
    images: list,
    cameras: list,
    vertices,
    faces=None,
    eta: float = 1.3,
    fresnel: str = "schlick",
    min_cos: float = 0.2,
    mapping: list[ViewMapping] | None = None,
) -> np.ndarray:
    """Vertex radiosity (V, 3) from one laser position's images; NaN where no view sees it.

    Parameters
    ----------
    images : per view an (H, W, 3) HDR radiance image or a dict with ``hdr`` and ``valid``
        (H, W[, 3]) (as :func:`render_laser_images` returns); a plain array is valid where finite.
    cameras : PinholeCamera or JSON per view.
    vertices, faces : the mesh (or a :class:`Geometry`); ignored when ``mapping`` is given.
    mapping : :func:`prepare_views` of the same cameras and mesh (computed if omitted).

    Returns
    -------
    numpy.ndarray (V, 3): ``B = π L / F_t,o`` averaged over the views that see each vertex with
    weights ``cos θ_o`` (per channel: validity is per channel), NaN where none does.
    """
    if mapping is None:
        mapping = prepare_views(cameras, vertices, faces, eta, fresnel, min_cos)
    if len(images) != len(mapping):
        raise BadInput(f"resample: {len(images)} images for {len(mapping)} cameras")
    nv = mapping[0].n_points if mapping else 0
    num = np.zeros((nv, 3))
    den = np.zeros((nv, 3))
    for img, m in zip(images, mapping, strict=True):
        hdr, valid = _as_view(img)
        h, w = m.shape
        flat_img = hdr.reshape(h * w, 3)
        vals = flat_img[m.flat]  # (n, 4, 3)
        if valid is None:
            good = np.isfinite(vals).all(axis=1)
        else:
            vv = np.asarray(valid).reshape(h * w, -1)
            good = vv[m.flat].all(axis=1)  # (n, 1 or 3)
            good = np.broadcast_to(good, (len(m.vertex), 3))
        est = np.einsum("nkc,nk->nc", np.nan_to_num(vals), m.fac)
        wgt = good * m.weight[:, None]
        num[m.vertex] += wgt * est  # vertex indices are unique within one view
        den[m.vertex] += wgt
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def find_spot(
    images: list,
    cameras: list,
    vertices,
    faces=None,
    threshold: float = 0.3,
    min_peak: float = 0.0,
    consensus_mm: float | None = None,
) -> dict | None:
    """The laser spot: its sub-pixel image position per view, its surface point, its vertex.

    Per view the brightest pixel of the channel sum (valid pixels only) seeds a blob: the
    connected pixels above ``threshold × peak``; the sub-pixel position is the centroid of the
    blob weighted by ``value − threshold × peak``. Its ray is cast against the mesh; the surface
    point is the mean of the per-view hits weighted by ``peak · cos θ_o`` and snapped to the
    surface by a ray cast from the best view's camera towards it. Only views whose hit lies
    within ``consensus_mm`` (default two median edges) of the strongest view's hit are averaged
    (a view that does not see the spot still shows the glow at its silhouette). Views whose peak is
    ``<= min_peak`` or whose ray misses are skipped (the tuple's validity, §7.5).

    Returns
    -------
    dict or None (no view sees a spot): ``point_mm``, ``face``, ``barycentric``,
    ``nearest_vertex`` (of the face's three, largest barycentric; the thesis splits the light
    over the three by barycentrics), ``views`` (list of per-view dicts: ``view``, ``pixel`` (x =
    col, y = row, centres at +0.5), ``peak``, ``point_mm``, ``used``).
    """
    from scipy.ndimage import label

    geo = _geo(vertices, faces)
    if len(images) != len(cameras):
        raise BadInput(f"find_spot: {len(images)} images for {len(cameras)} cameras")
    per_view = []
    for k, (img, c) in enumerate(zip(images, cameras, strict=True)):
        cam = _camera(c)
        hdr, valid = _as_view(img)
        lum = np.nan_to_num(hdr).sum(axis=-1)
        if valid is not None:
            vv = np.asarray(valid)
            lum = np.where(vv.all(axis=-1) if vv.ndim == 3 else vv, lum, 0.0)
        r, col = np.unravel_index(int(np.argmax(lum)), lum.shape)
        peak = float(lum[r, col])
        if not peak > min_peak:
            continue
        thr = threshold * peak
        lab, _ = label(lum > thr)
        blob = lab == lab[r, col]
        wgt = np.where(blob, lum - thr, 0.0)
        rows, cols = np.nonzero(blob)
        ws = wgt[rows, cols]
        px = np.array([(cols * ws).sum() / ws.sum() + 0.5, (rows * ws).sum() / ws.sum() + 0.5])
        o, d = cam.rays(px[None])
        t, prim = cast_rays(geo.mi, geo.scene, o[None], d)
        if not np.isfinite(t[0]):
            continue
        p = o + t[0] * d[0]
        tri = geo.vertices[geo.faces[prim]]
        fn = np.cross(tri[0, 1] - tri[0, 0], tri[0, 2] - tri[0, 0])
        cos = float(abs(fn @ d[0]) / np.linalg.norm(fn))
        per_view.append(
            {
                "view": k,
                "pixel": px.tolist(),
                "peak": peak,
                "point_mm": p.tolist(),
                "_w": peak * cos,
            }
        )
    if not per_view:
        return None
    w = np.array([v.pop("_w") for v in per_view])
    pts = np.array([v["point_mm"] for v in per_view])
    # consensus: views that do not see the spot still show a blob (the glow at a silhouette);
    # keep the views whose hit lies within ``consensus_mm`` of the strongest view's hit
    tol = 2.0 * geo.edge_mm if consensus_mm is None else float(consensus_mm)
    agree = np.linalg.norm(pts - pts[int(np.argmax(w))], axis=1) <= tol
    for v, a in zip(per_view, agree, strict=True):
        v["used"] = bool(a)
    w = np.where(agree, w, 0.0)
    mean = (w[:, None] * pts).sum(0) / w.sum()
    best = _camera(cameras[per_view[int(np.argmax(w))]["view"]])
    d = mean - best.position
    t, prim = cast_rays(geo.mi, geo.scene, best.position[None], (d / np.linalg.norm(d))[None])
    if np.isfinite(t[0]):
        point = best.position + t[0] * d / np.linalg.norm(d)
        face = int(prim[0])
    else:  # the mean fell off the silhouette: keep the best view's own hit
        j = int(np.argmax(w))
        point = pts[j]
        face = int(np.argmin(np.linalg.norm(geo.vertices[geo.faces].mean(1) - point, axis=1)))
    bary = _barycentric(geo.vertices[geo.faces[[face]]], point[None])[0]
    return {
        "point_mm": point.tolist(),
        "face": face,
        "barycentric": bary.tolist(),
        "nearest_vertex": int(geo.faces[face][int(np.argmax(bary))]),
        "views": per_view,
    }


def spot_patch(
    images: list,
    cameras: list,
    prep,
    spot: dict,
    half: int = 3,
    eta: float = 1.3,
    fresnel: str = "schlick",
    min_cos: float = 0.2,
    mapping: list[ViewMapping] | None = None,
    capture_geometry: Geometry | None = None,
) -> dict:
    """The texel-space neighbourhood of the laser spot for the local term (§7.7.1).

    ``prep`` is the :class:`~.mesh_prep.PreparedMesh` whose ``vertices``/``faces`` the capture
    used (so that ``spot["face"]`` indexes them), ``spot`` a :func:`find_spot` result. The spot's
    atlas position is the barycentric blend of its face's UVs (index coordinates ``col = u·W −
    ½``, ``row = (1 − v)·H − ½``); the ``(2·half + 1)²`` texels around its nearest texel
    (core and dilated border texels, whose points lie on their own chart's faces) are resampled
    from the images exactly like vertices (:func:`prepare_views` with the texel points and
    normals; pass ``mapping`` to reuse it across spots — it is per texel, so only for one window).
    ``capture_geometry``: the mesh the images were taken of, for visibility and the per-pixel
    Fresnel factors, when it is not the model's (a finer scan than ``prep``'s simplified mesh).

    Returns
    -------
    dict: ``texel`` (row, col) nearest texel, ``subtexel`` (row, col) fractional position,
    ``values`` (2h+1, 2h+1, 3) radiosity (NaN: no texel there or unseen), ``points_mm`` (2h+1,
    2h+1, 3) (NaN where no texel), ``distance_mm`` (2h+1, 2h+1) 3D distance to the spot point.
    """
    atlas = prep.atlas
    n = prep.atlas_px
    face = int(spot["face"])
    uv = (atlas.uv[atlas.faces[face]] * np.asarray(spot["barycentric"])[:, None]).sum(0)
    col_f, row_f = uv[0] * n - 0.5, (1.0 - uv[1]) * n - 0.5
    r0, c0 = int(round(row_f)), int(round(col_f))
    ext = prep.ext_index_image
    k = 2 * half + 1
    rr, cc = np.meshgrid(np.arange(r0 - half, r0 + half + 1), np.arange(c0 - half, c0 + half + 1))
    rr, cc = rr.T, cc.T
    inside = (rr >= 0) & (rr < n) & (cc >= 0) & (cc < n)
    idx = np.full((k, k), -1, np.int64)
    idx[inside] = ext[rr[inside], cc[inside]]
    have = idx >= 0
    pts = np.full((k, k, 3), np.nan)
    pts[have] = prep.ext_point[idx[have]]
    vals = np.full((k, k, 3), np.nan)
    if np.any(have):
        geo = (
            capture_geometry
            if capture_geometry is not None
            else geometry(prep.vertices, prep.faces)
        )
        if mapping is None:
            mapping = prepare_views(
                cameras, geo, None, eta, fresnel, min_cos,
                points=prep.ext_point[idx[have]], normals=prep.ext_normal[idx[have]],
            )  # fmt: skip
        vals[have] = resample_to_vertices(images, cameras, geo, mapping=mapping)
    p = np.asarray(spot["point_mm"], float)
    return {
        "texel": (r0, c0),
        "subtexel": (float(row_f), float(col_f)),
        "values": vals,
        "points_mm": pts,
        "distance_mm": np.linalg.norm(pts - p, axis=-1),
    }
