"""Triangle meshes from numpy arrays in Mitsuba, and numpy rays cast against them.

Both rigs build their geometry as arrays (a slanted roof edge, a luminaire's reflector) and
either render it or cast rays against it with ``scene.ray_intersect_preliminary``. These two
helpers are the only place that converts between the numpy and the Mitsuba side; the platform
notes (``/work/shared/PLATFORM_NOTES.md``, "Depth by ray casting") give their costs.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def triangle_mesh(
    mi: Any, name: str, vertices: np.ndarray, faces: np.ndarray, albedo: float | None = None
) -> Any:
    """A flat-shaded ``mi.Mesh`` (no vertex normals, no texture coordinates) from arrays.

    Parameters
    ----------
    mi : module
        Mitsuba with a variant set (:func:`engine.sim.runtime.mitsuba`).
    name : str
        The mesh's id.
    vertices : numpy.ndarray, shape (N, 3)
        Positions (stored as float32).
    faces : numpy.ndarray, shape (M, 3)
        0-based vertex indices, counter-clockwise seen from the side the normal points to.
    albedo : float, optional
        Reflectance of the mesh's default diffuse BSDF; left at Mitsuba's 0.5 when omitted.

    Returns
    -------
    mitsuba.Mesh
    """
    mesh = mi.Mesh(
        name,
        int(len(vertices)),
        int(len(faces)),
        has_vertex_normals=False,
        has_vertex_texcoords=False,
    )
    params = mi.traverse(mesh)
    pos_type = type(params["vertex_positions"])
    face_type = type(params["faces"])
    params["vertex_positions"] = pos_type(np.ascontiguousarray(vertices, np.float32).ravel())
    params["faces"] = face_type(np.ascontiguousarray(faces, np.uint32).ravel())
    if albedo is not None:
        params["bsdf.reflectance.value"] = float(albedo)
    params.update()
    return mesh


def cast_rays(
    mi: Any, scene: Any, origins: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hits of numpy rays: ``(t, prim)``, ``t = inf`` where a ray misses.

    Parameters
    ----------
    mi : module
        Mitsuba with a variant set.
    scene : mitsuba.Scene
        What the rays are cast against.
    origins, directions : numpy.ndarray, shape (n, 3)
        Rays (cast in float32); ``t`` is in units of ``|direction|``.

    Returns
    -------
    t : numpy.ndarray of float64, shape (n,)
        Ray parameter of the nearest hit, ``inf`` for a miss.
    prim : numpy.ndarray of int64, shape (n,)
        Index of the triangle hit (meaningless where ``t`` is ``inf``).
    """
    of = np.ascontiguousarray(origins, np.float32)
    df = np.ascontiguousarray(directions, np.float32)
    ray = mi.Ray3f(
        mi.Point3f(of[:, 0], of[:, 1], of[:, 2]), mi.Vector3f(df[:, 0], df[:, 1], df[:, 2])
    )
    pi = scene.ray_intersect_preliminary(ray)
    t = np.array(pi.t, dtype=np.float64)
    prim = np.array(pi.prim_index, dtype=np.int64)
    return np.where(np.isfinite(t), t, np.inf), prim
