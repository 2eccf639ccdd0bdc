"""Where the camera and the point light stand: the views and the chart capture (§3.3, §5.2).

The object sits at the origin (``objects.build_object`` centres it), z up, in a dark room.
Each view is a camera position and a light position on spheres around it (Lensch et al. move
both, 20-40 views): camera azimuths follow the golden angle, elevations are stratified in
``[camera.elevation_min_deg, camera.elevation_max_deg]``; the light's azimuth is the camera's
plus a stratified offset in ±160° (so that views cover retro-, side- and forward-scattering
configurations, including near-mirror ones), its elevation stratified in the light's range.
All of it is seeded by the rig only. The last ``views.holdout`` views are held out of the fit
(the fig. 5.3 analogue).

The chart capture: the 24-patch chart lies flat at the origin facing the camera
(``simulate.chart_layout``: 6 columns × 4 rows, patch ``chart.patch_mm``, gaps of a quarter
patch), photographed straight from above at the camera distance and lit from 45° elevation at
the light distance (the 45/0 geometry of a spectrophotometer).
"""

from __future__ import annotations

import math

import numpy as np

from ...camera import PinholeCamera, look_at_camera

GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


def _sphere(distance: float, azimuth: float, elevation: float) -> np.ndarray:
    ce = math.cos(elevation)
    return distance * np.array(
        [ce * math.cos(azimuth), ce * math.sin(azimuth), math.sin(elevation)]
    )


def focal_px(width: int, fov_deg: float) -> float:
    return 0.5 * width / math.tan(math.radians(fov_deg) / 2.0)


def camera_at(rig: dict, position: np.ndarray, target=(0.0, 0.0, 0.0)) -> PinholeCamera:
    cam = rig["camera"]
    down = np.array([0.0, 0.0, -1.0])
    z = np.asarray(target, float) - position
    if abs(z @ down) > 0.999 * np.linalg.norm(z):  # looking straight down: image y along −y
        down = np.array([0.0, -1.0, 0.0])
    return look_at_camera(
        position,
        np.asarray(target, float),
        down,
        cam["width_px"],
        cam["height_px"],
        focal_px(cam["width_px"], cam["fov_deg"]),
    )


def views(rig: dict) -> list[dict]:
    """The views: ``{"id", "index", "camera" (PinholeCamera JSON), "light_mm", "holdout"}``."""
    n = rig["views"]["count"]
    holdout = min(rig["views"]["holdout"], n - 1)
    rng = np.random.default_rng([rig["seed"], 9105])
    cam, light = rig["camera"], rig["light"]
    e_c = np.radians(cam["elevation_min_deg"]) + (
        np.radians(cam["elevation_max_deg"] - cam["elevation_min_deg"])
        * (rng.permutation(n) + rng.random(n))
        / n
    )
    e_l = np.radians(light["elevation_min_deg"]) + (
        np.radians(light["elevation_max_deg"] - light["elevation_min_deg"])
        * (rng.permutation(n) + rng.random(n))
        / n
    )
    offsets = np.radians(-160.0 + 320.0 * (rng.permutation(n) + rng.random(n)) / n)
    out = []
    for v in range(n):
        az = v * GOLDEN_ANGLE + rng.uniform(-0.1, 0.1)
        pos = _sphere(cam["distance_mm"], az, e_c[v])
        lpos = _sphere(light["distance_mm"], az + offsets[v], e_l[v])
        out.append(
            {
                "id": f"view_{v:02d}",
                "index": v,
                "camera": camera_at(rig, pos).to_json(),
                "light_mm": [float(x) for x in lpos],
                "holdout": v >= n - holdout,
            }
        )
    return out


def camera_from_json(data: dict) -> PinholeCamera:
    return PinholeCamera(
        np.asarray(data["K"], float),
        np.asarray(data["R_world_to_camera"], float),
        np.asarray(data["position_mm"], float),
        int(data["width_px"]),
        int(data["height_px"]),
    )


def chart_pose(rig: dict) -> tuple[PinholeCamera, np.ndarray]:
    """The chart capture's camera (straight above the chart at the camera distance) and light
    (45° elevation at the light distance): the 45/0 geometry."""
    camera = camera_at(rig, np.array([0.0, 0.0, rig["camera"]["distance_mm"]]))
    light = _sphere(rig["light"]["distance_mm"], math.radians(-90.0), math.radians(45.0))
    return camera, light


def irradiance_factor(points: np.ndarray, normals: np.ndarray, light_mm) -> np.ndarray:
    """cos θi / r² (mm⁻²) of a point light at ``light_mm`` on surface points (…, 3)."""
    d = np.asarray(light_mm, float) - np.asarray(points, float)
    r2 = (d * d).sum(axis=-1)
    cos = (d * np.asarray(normals, float)).sum(axis=-1) / np.sqrt(r2)
    return np.clip(cos, 0.0, None) / r2
