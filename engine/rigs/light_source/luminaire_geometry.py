"""A luminaire description as flat arrays in the light-field frame (thesis fig. 6.2).

The photon pass (:mod:`photon_transport`, :mod:`photon_pass`) and the Mitsuba reference
renders (:mod:`reference_renders`) both start from :func:`luminaire_geometry`: every triangle's
material, normal and area in one array each, the point lights with their positions moved by
the rig's offset. Frames and materials: ``docs/light-source.md`` ("Simulation", "Luminaire
files").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .luminaires import triangle_areas

MAT_CODES = {
    "emitter": 0,
    "mirror": 1,
    "rough_conductor": 2,
    "dielectric": 3,
    "diffuse": 4,
    "absorber": 5,
}


@dataclass
class LuminaireGeometry:
    """All triangles of a luminaire (light-field frame, mm) and its point lights."""

    vertices: np.ndarray  # (N, 3) float64
    faces: np.ndarray  # (M, 3)
    normals: np.ndarray  # (M, 3) unit, counter-clockwise
    areas: np.ndarray  # (M,) mm²
    mat: np.ndarray  # (M,) MAT_CODES
    refl: np.ndarray  # (M, 3)
    alpha: np.ndarray  # (M,)
    ior: np.ndarray  # (M,)
    radiance: np.ndarray  # (M, 3), emitters only
    points: list[dict]
    shapes: list[dict]  # the shapes, vertices moved into the light-field frame
    extent: float

    def emitter_positions(self) -> np.ndarray:
        """Every vertex and point-light position, shape (K, 3)."""
        pts = np.array([q["position"] for q in self.points]).reshape(-1, 3)
        return np.concatenate([self.vertices, pts])


def _shape_arrays(shape: dict, offset: np.ndarray) -> dict[str, np.ndarray]:
    """Per-triangle arrays of one shape, its vertices moved by ``offset``."""
    v = np.asarray(shape["vertices"], float) + offset
    f = np.asarray(shape["faces"], np.int64)
    a, n = triangle_areas(v, f)
    m = shape["material"]
    k = len(f)
    return {
        "vertices": v,
        "faces": f,
        "normals": n,
        "areas": a,
        "mat": np.full(k, MAT_CODES[m["type"]]),
        "refl": np.tile(np.asarray(m.get("reflectance", [0, 0, 0]), float), (k, 1)),
        "alpha": np.full(k, float(m.get("alpha", 0.0))),
        "ior": np.full(k, float(m.get("ior", 1.0))),
        "radiance": np.tile(np.asarray(m.get("radiance", [0, 0, 0]), float), (k, 1)),
    }


def luminaire_geometry(desc: dict, offset: np.ndarray) -> LuminaireGeometry:
    """Flatten a validated luminaire description (:mod:`luminaires`) into one set of arrays.

    Parameters
    ----------
    desc : dict
        The description, already scaled to the rig's power.
    offset : numpy.ndarray, shape (3,)
        Where the luminaire's own frame sits in the light-field frame (:func:`rig_offset`).
    """
    per = [_shape_arrays(s, offset) for s in desc["shapes"]]
    shapes = [{**s, "vertices": p["vertices"]} for s, p in zip(desc["shapes"], per, strict=True)]
    base = np.cumsum([0] + [len(p["vertices"]) for p in per])
    pts = [{**q, "position": np.asarray(q["position"], float) + offset} for q in desc["points"]]

    def cat(key: str, width: int | None) -> np.ndarray:
        parts = [p[key] for p in per]
        if parts:
            return np.concatenate(parts)
        return np.zeros((0, width)) if width else np.zeros(0)

    allv = np.concatenate(
        [p["vertices"] for p in per] + [np.array([q["position"] for q in pts]).reshape(-1, 3)]
    )
    extent = float(np.max(np.ptp(allv, axis=0))) if len(allv) > 1 else 1.0
    faces = [p["faces"] + b for p, b in zip(per, base, strict=False)]
    return LuminaireGeometry(
        vertices=cat("vertices", 3),
        faces=(np.concatenate(faces) if faces else np.zeros((0, 3))).astype(np.int64),
        normals=cat("normals", 3),
        areas=cat("areas", None),
        mat=np.concatenate([p["mat"] for p in per]) if per else np.zeros(0, int),
        refl=cat("refl", 3),
        alpha=cat("alpha", None),
        ior=cat("ior", None),
        radiance=cat("radiance", 3),
        points=pts,
        shapes=shapes,
        extent=max(extent, 1.0),
    )


def rig_offset(rig: dict) -> np.ndarray:
    """The luminaire's frame in the light-field frame: ``(offset_x, offset_y, −distance)`` mm."""
    lum = rig["luminaire"]
    return np.array([lum["offset_x_mm"], lum["offset_y_mm"], -lum["distance_mm"]], float)


def sensor_follows_filter(rig: dict) -> bool:
    """Whether each view has its own sensor, centred behind its filter (Setup A, §6.5.1).

    Setup A is a camera whose lens is replaced by the filter; the camera, filter and sensor
    together, "has to be positioned at the vertices of a regular grid within the sampling
    plane S", so view ``(m, n)`` records M moved by the filter centre ``(u_m, v_n)``. Setup B
    keeps one screen M for all views.
    """
    return rig["setup"]["type"] == "A"
