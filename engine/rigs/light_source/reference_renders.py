"""Mitsuba ``ptracer`` references of the rig: one filter position, and the validation truth.

:func:`reference_position_render` renders one filter position and exposure of Setup A or B
(§6.4.1, §6.5; the reference of the photon pass), :func:`ground_truth_irradiance` the original
luminaire on a diffuse plane (the validation truth, independent of the photon pass). Scene
layout, conventions and measured agreement: ``docs/light-source.md`` ("Reference renders",
"Ground truth"). Scenes are in mm; point intensities are multiplied by 10⁶ (W/sr at mm
distances gives W/mm²), radiance and irradiance are scale-free.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from ... import camera as cam_mod
from ...errors import BadInput
from ...sim.runtime import mitsuba
from ...units import M2_TO_MM2
from .bases import FilterGrid, film_scale, make_grid
from .luminaire_geometry import (
    LuminaireGeometry,
    luminaire_geometry,
    rig_offset,
    sensor_follows_filter,
)
from .luminaires import scale_to_power, validate_luminaire
from .profiles import filter_profile
from .reconstruction import MeasurementPlane

_BLACK = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}
_INTEGRATOR = {"type": "ptracer", "max_depth": 16, "hide_emitters": True}


# ---------------------------------------------------------------------------------------------
# the luminaire as a Mitsuba scene


def _write_ply(path: Path, v: np.ndarray, f: np.ndarray) -> None:
    head = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    fr = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    fr["n"] = 3
    fr["i"] = f
    with open(path, "wb") as fh:
        fh.write(head.encode("ascii"))
        fh.write(np.ascontiguousarray(v, "<f4").tobytes())
        fh.write(fr.tobytes())


def _rgb(values) -> dict:
    return {"type": "rgb", "value": [float(x) for x in values]}


def _bsdf(material: dict) -> dict:
    """Mitsuba BSDF of a luminaire material (two-sided reflectors, like the photon pass)."""
    t = material["type"]
    if t == "mirror":
        b = {
            "type": "conductor",
            "material": "none",
            "specular_reflectance": _rgb(material["reflectance"]),
        }
        return {"type": "twosided", "b": b}
    if t == "rough_conductor":
        b = {
            "type": "roughconductor",
            "material": "none",
            "distribution": "ggx",
            "alpha": float(material["alpha"]),
            "specular_reflectance": _rgb(material["reflectance"]),
        }
        return {"type": "twosided", "b": b}
    if t == "dielectric":
        return {"type": "dielectric", "int_ior": float(material["ior"]), "ext_ior": 1.0}
    if t == "diffuse":
        return {
            "type": "twosided",
            "b": {"type": "diffuse", "reflectance": _rgb(material["reflectance"])},
        }
    return _BLACK


def _point_light(mi, k: int, q: dict) -> dict:
    """A point light as Mitsuba's ``point`` (isotropic) or ``spot`` (cone ≤ 90°, linear blend)."""
    inten = _rgb([float(x) * M2_TO_MM2 for x in q["intensity"]])
    pos = [float(x) for x in q["position"]]
    if q["cone_deg"] >= 180.0:
        return {"type": "point", "position": pos, "intensity": inten}
    if q["cone_deg"] > 90.0:
        raise BadInput(
            f"points[{k}].cone_deg: {q['cone_deg']}; Mitsuba's spot allows at most 90 "
            "(or 180 for an isotropic point) in a reference render"
        )
    dirn = np.asarray(q["direction"], float)
    up = [0.0, 1.0, 0.0] if abs(dirn[1]) < 0.9 else [1.0, 0.0, 0.0]
    return {
        "type": "spot",
        "to_world": mi.ScalarTransform4f().look_at(
            origin=pos, target=list(np.asarray(pos) + dirn), up=up
        ),
        "intensity": inten,
        "cutoff_angle": float(q["cone_deg"]),
        "beam_width": float(q["cone_deg"] - q["blend_deg"]),
    }


def _luminaire_scene_dict(mi, geom: LuminaireGeometry, folder: Path) -> dict:
    """Mitsuba scene entries of the luminaire (PLY meshes with flat normals, point/spot lights)."""
    out: dict = {}
    for k, s in enumerate(geom.shapes):
        path = folder / f"shape_{k}.ply"
        _write_ply(path, np.asarray(s["vertices"], float), np.asarray(s["faces"], np.int64))
        entry = {"type": "ply", "filename": str(path), "face_normals": True}
        entry["bsdf"] = _bsdf(s["material"])
        if s["material"]["type"] == "emitter":
            entry["emitter"] = {"type": "area", "radiance": _rgb(s["material"]["radiance"])}
        out[f"shape_{k}"] = entry
    for k, q in enumerate(geom.points):
        out[f"point_{k}"] = _point_light(mi, k, q)
    return out


def _rectangle(mi, cx: float, cy: float, z: float, hx: float, hy: float, bsdf: dict, flip=False):
    T = mi.ScalarTransform4f
    tr = T().translate([cx, cy, z]).scale([hx, hy, 1.0])
    if flip:  # normal −z (facing the luminaire)
        tr = tr @ T().rotate([1.0, 0.0, 0.0], 180.0)
    return {"type": "rectangle", "to_world": tr, "bsdf": bsdf}


def _white(albedo: float) -> dict:
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": [albedo] * 3}}


def _plane_camera(
    z: float, w: float, h: float, res: tuple[int, int], centre: tuple[float, float] = (0.0, 0.0)
):
    """A pinhole camera halfway between S and the plane ``z``, framing ``w × h`` mm around
    ``centre`` (on the axis by default), looking along +z.

    Mitsuba's ``orthographic`` sensor cannot receive particle-tracer splats (no
    ``sample_direction``). A perspective camera whose axis is the plane's normal maps the plane
    affinely onto the image, so every camera pixel is exactly one box of the plane's pixel grid
    when ``w/h = res_x/res_y``; a Lambertian plane's radiance is view-independent. Image
    columns grow with x, rows with y (``down = +y``).
    """
    dist = 0.5 * z
    f = 0.5 * res[0] * dist / (0.5 * w)
    cx, cy = float(centre[0]), float(centre[1])
    cam = cam_mod.look_at_camera(
        np.array([cx, cy, z - dist]),
        np.array([cx, cy, z]),
        np.array([0.0, 1.0, 0.0]),
        int(res[0]),
        int(res[1]),
        f,
    )
    if abs(f * h / dist - res[1]) > 1e-6 * res[1]:
        raise ValueError("the plane camera needs square pixels (w/h = res_x/res_y)")
    return cam


def _render(mi, scene_dict: dict, seed: int, spp: int) -> np.ndarray:
    scene = mi.load_dict(scene_dict)
    img = mi.render(scene, seed=int(seed), spp=int(spp))
    return np.array(img, dtype=np.float64)[..., :3]


def _rig_geometry(rig: dict, luminaire: dict) -> LuminaireGeometry:
    desc = scale_to_power(validate_luminaire(luminaire), float(rig["luminaire"]["power_w"]))
    return luminaire_geometry(desc, rig_offset(rig))


# ---------------------------------------------------------------------------------------------
# one filter position (§6.4.1, §6.5)


def _film_bsdf(mi, grid: FilterGrid, part: str, film_resolution: int) -> dict:
    """The film as a ``mask`` BSDF: opacity ``1 − T``, ``T = F^part/scale`` on its support."""
    hu, hv = 0.5 * grid.u.acquisition_width, 0.5 * grid.v.acquisition_width
    xs = (np.arange(film_resolution) + 0.5) / film_resolution * 2 - 1
    fu = filter_profile(grid.kind, grid.u.dual)(xs * hu / grid.u.spacing)
    fv = filter_profile(grid.kind, grid.v.dual)(xs * hv / grid.v.spacing)
    f = fv[:, None] * fu[None, :]  # rows along v, columns along u (symmetric either way)
    if part == "negative":
        f = -f
    trans = np.clip(np.maximum(f, 0.0) / film_scale(grid), 0.0, 1.0)
    opacity = mi.TensorXf(np.ascontiguousarray((1.0 - trans)[..., None], np.float32))
    return {
        "type": "mask",
        "opacity": {"type": "bitmap", "data": opacity, "raw": True, "filter_type": "bilinear"},
        "bsdf": _BLACK,
    }


def _board_half(geom: LuminaireGeometry, plane_half: float, distance_to_screen: float) -> float:
    """Half-size of the board square that blocks every luminaire→screen ray outside the film."""
    v = geom.emitter_positions()
    rad = float(np.max(np.abs(v[:, :2])))
    depth = float(max(-v[:, 2].min(), 1e-3))
    return rad + (plane_half + rad) * depth / (depth + distance_to_screen) + 10.0


def _board_with_film(mi, rig: dict, geom, grid: FilterGrid, m: int, n: int, film: dict) -> dict:
    """The opaque black board (four rectangles) around the film of position ``(m, n)``."""
    setup = rig["setup"]
    d = float(setup["distance_mm"])
    half_plane = 0.5 * float(np.hypot(float(setup["width_mm"]), float(setup["height_mm"])))
    hu, hv = 0.5 * grid.u.acquisition_width, 0.5 * grid.v.acquisition_width
    cu, cv = float(grid.u.centres[m]), float(grid.v.centres[n])
    if sensor_follows_filter(rig):  # Setup A: the sensor sits behind the filter, off the axis
        half_plane += float(np.hypot(cu, cv))
    b = max(_board_half(geom, half_plane, d), abs(cu) + hu + 1, abs(cv) + hv + 1)
    x0, x1, y0, y1 = cu - hu, cu + hu, cv - hv, cv + hv
    return {
        "board_l": _rectangle(mi, (-b + x0) / 2, 0.0, 0.0, (x0 + b) / 2, b, _BLACK),
        "board_r": _rectangle(mi, (x1 + b) / 2, 0.0, 0.0, (b - x1) / 2, b, _BLACK),
        "board_b": _rectangle(mi, cu, (-b + y0) / 2, 0.0, hu, (y0 + b) / 2, _BLACK),
        "board_t": _rectangle(mi, cu, (y1 + b) / 2, 0.0, hu, (b - y1) / 2, _BLACK),
        "film": _rectangle(mi, cu, cv, 0.0, hu, hv, film),
    }


def _render_setup_a(mi, scene: dict, rig: dict, plane: MeasurementPlane, spp: int, seed: int):
    """Setup A (§6.5.1): a white Lambertian M seen from the front; ``E = π·L``. ``plane`` is
    the view's own sensor (centred behind its filter)."""
    setup = rig["setup"]
    d, w_m, h_m = (float(setup[k]) for k in ("distance_mm", "width_mm", "height_mm"))
    res = int(rig["filter"]["resolution"])
    s0, s1, t0, t1 = plane.extent
    c = (0.5 * (s0 + s1), 0.5 * (t0 + t1))
    scene["screen"] = _rectangle(mi, c[0], c[1], d, w_m / 2, h_m / 2, _white(1.0), True)
    if abs(w_m / h_m - 1.0) < 1e-9:
        cam = _plane_camera(d, w_m, h_m, (res, res), c)
        cam_img = _render(mi, {**scene, "sensor": cam.mitsuba_sensor(mi, spp)}, seed, spp)
        return math.pi * np.swapaxes(cam_img, 0, 1), cam_img
    # non-square M: a square-pixel camera image, rectified onto M's pixels
    ny = 2 * res
    nx = max(1, round(ny * w_m / h_m))
    cam = _plane_camera(d, w_m, w_m * ny / nx, (nx, ny), c)
    cam_img = _render(mi, {**scene, "sensor": cam.mitsuba_sensor(mi, spp)}, seed, spp)
    return math.pi * cam_mod.rectify_to_plane(cam_img, cam, plane), cam_img


def _render_setup_b(mi, scene: dict, rig: dict, plane: MeasurementPlane, spp: int, seed: int):
    """Setup B (§6.5.2): the diffuse screen seen by the camera above, rectified onto M."""
    setup = rig["setup"]
    d, w_m, h_m = (float(setup[k]) for k in ("distance_mm", "width_mm", "height_mm"))
    alb = float(setup["screen_albedo"])
    cam = cam_mod.setup_b_camera(rig)
    if cam.position[2] <= 0.0:
        raise BadInput(
            "camera.height_mm/tilt_deg: the camera sits behind the filter plane "
            f"(z = {cam.position[2]:.0f} mm); a reference render needs "
            "height_mm·cos(tilt_deg) < setup.distance_mm"
        )
    scene["screen"] = _rectangle(mi, 0.0, 0.0, d, w_m / 2, h_m / 2, _white(alb), True)
    scene["sensor"] = cam.mitsuba_sensor(mi, spp)
    cam_img = _render(mi, scene, seed, spp)
    return math.pi * cam_mod.rectify_to_plane(cam_img, cam, plane) / alb, cam_img


def reference_position_render(
    rig: dict,
    luminaire: dict,
    grid: FilterGrid,
    m: int,
    n: int,
    part: str,
    spp: int,
    variant: str | None = None,
    seed: int = 0,
    film_resolution: int = 256,
) -> dict:
    """Mitsuba ``ptracer`` render of filter position ``(m, n)``, one exposure (§6.4.1, §6.5).

    The luminaire, the film (:func:`_film_bsdf`) in an opaque black board, and the screen of
    Setup B seen by :func:`engine.camera.setup_b_camera` (rectified onto M, ``E = π·L/ρ``) or
    Setup A's white M — the view's own sensor, centred behind the filter (§6.5.1) — seen from
    the front (``E = π·L``).

    Parameters
    ----------
    rig, luminaire, grid
        As for :func:`photon_pass.photon_pass`.
    m, n : int
        Filter position.
    part : {"positive", "negative", "raw"}
        Exposure; ``"raw"`` for bspline (the basis itself).
    spp : int
        Samples per camera pixel (ptracer: light paths = spp × pixels).
    seed : int
        Mitsuba's sampler seed.
    film_resolution : int
        Texels of the film bitmap per side.

    Returns
    -------
    dict
        ``irradiance`` (ns, nt, 3) W/m² on M — comparable to ``photon_pass(...)[part][m, n]``;
        ``camera`` (H, W, 3) the camera's radiance image (setup B) or M's radiance (A);
        ``wall_s``.
    """
    if part not in ("positive", "negative", "raw"):
        raise BadInput(f"part: {part!r}; allowed: positive, negative, raw")
    if (part == "raw") != (grid.kind == "bspline"):
        raise BadInput(f"part: {part!r} does not fit filter.basis = {grid.kind!r}")
    mi, _ = mitsuba(variant)
    t0 = time.perf_counter()
    geom = _rig_geometry(rig, luminaire)
    setup = rig["setup"]
    res = int(rig["filter"]["resolution"])
    plane = MeasurementPlane.centred(
        float(setup["distance_mm"]),
        (float(setup["width_mm"]), float(setup["height_mm"])),
        (res, res),
    )
    if sensor_follows_filter(rig):
        plane = plane.shifted(float(grid.u.centres[m]), float(grid.v.centres[n]))
    film = _film_bsdf(mi, grid, part, film_resolution)
    with tempfile.TemporaryDirectory(prefix="acqlab_lum_") as tmp:
        scene = {
            "type": "scene",
            "integrator": dict(_INTEGRATOR),
            **_luminaire_scene_dict(mi, geom, Path(tmp)),
            **_board_with_film(mi, rig, geom, grid, m, n, film),
        }
        render = _render_setup_a if setup["type"] == "A" else _render_setup_b
        e, cam_img = render(mi, scene, rig, plane, spp, seed)
    return {"irradiance": e, "camera": cam_img, "wall_s": time.perf_counter() - t0}


# ---------------------------------------------------------------------------------------------
# the validation truth


def ground_truth_irradiance(
    rig: dict,
    luminaire: dict,
    distance_mm: float,
    size_mm: float,
    resolution: int,
    photons: int,
    rng: np.random.Generator,
    variant: str | None = None,
) -> np.ndarray:
    """Irradiance of the *original* luminaire on a plane ``distance_mm`` in front of S.

    Mitsuba ``ptracer`` (independent of the photon pass): the luminaire alone (no filter, no
    board) and a white Lambertian square (side ``size_mm``, centred on the axis, facing the
    luminaire), seen by :func:`_plane_camera` (each pixel exactly one plane pixel, box
    filter); ``E = π·L``.

    Parameters
    ----------
    rig : dict
        Loaded rig (``luminaire`` table).
    luminaire : dict
        The description, scaled to ``luminaire.power_w``.
    distance_mm, size_mm : float
        Plane position (z, mm from S) and side.
    resolution : int
        Pixels per side.
    photons : int
        Light paths in total (``spp = ceil(photons / resolution²)``).
    rng : numpy.random.Generator
        Draws Mitsuba's seed.

    Returns
    -------
    numpy.ndarray, shape (resolution, resolution, 3)
        ``E[i, j]`` W/m², ``i`` along x, ``j`` along y (the convention of M's images).
    """
    if "ray_file" in luminaire:  # no mesh: splat the smoothed ray source itself (tm25.py)
        from .tm25 import splat_truth

        return splat_truth(rig, luminaire, distance_mm, size_mm, resolution, photons, rng)
    mi, _ = mitsuba(variant)
    geom = _rig_geometry(rig, luminaire)
    z = float(distance_mm)
    if z <= 0:
        raise BadInput(f"validation.distances_mm: {z}; must be > 0 (in front of S)")
    spp = max(1, math.ceil(int(photons) / resolution**2))
    seed = int(rng.integers(0, 2**31 - 1))
    with tempfile.TemporaryDirectory(prefix="acqlab_lum_") as tmp:
        scene = {
            "type": "scene",
            "integrator": dict(_INTEGRATOR),
            **_luminaire_scene_dict(mi, geom, Path(tmp)),
            "plane": _rectangle(mi, 0.0, 0.0, z, size_mm / 2, size_mm / 2, _white(1.0), True),
        }
        cam = _plane_camera(z, size_mm, size_mm, (resolution, resolution))
        scene["sensor"] = cam.mitsuba_sensor(mi, spp)
        img = _render(mi, scene, seed, spp)
    return math.pi * np.swapaxes(img, 0, 1)


def measured_cone_size_mm(rig: dict, distance: float) -> float:
    """Side (mm) of the square that M, seen through the filter grid, covers at ``distance``.

    The rays measured join the grid's total filter support on S (half-width ``U``) to M
    (half-width ``W/2`` at ``d``); at ``z`` they cover ``|x| ≤ (W/2)·z/d + U·|1 − z/d|``. In
    Setup A each filter (half-width ``a``, centre ``c``) has its own sensor behind it:
    ``|x| ≤ max|c| + (W/2)·z/d + a·|1 − z/d|``.
    """
    f = rig["filter"]
    grid = make_grid(f["basis"], float(f["width_mm"]), (int(f["views_u"]), int(f["views_v"])))
    d = float(rig["setup"]["distance_mm"])
    a = float(distance) / d
    sides = []
    for basis, half_m in (
        (grid.u, 0.5 * float(rig["setup"]["width_mm"])),
        (grid.v, 0.5 * float(rig["setup"]["height_mm"])),
    ):
        c, half_f = float(np.max(np.abs(basis.centres))), 0.5 * basis.acquisition_width
        if sensor_follows_filter(rig):
            sides.append(2 * (c + half_m * a + half_f * abs(1 - a)))
        else:
            sides.append(2 * (half_m * a + (c + half_f) * abs(1 - a)))
    return float(max(sides))
