"""engine/sim/meshes: numpy triangles into Mitsuba and numpy rays back out."""

from __future__ import annotations

import numpy as np
import pytest

from engine.sim.meshes import cast_rays, triangle_mesh
from engine.sim.runtime import mitsuba


@pytest.fixture(scope="module")
def mi():
    return mitsuba()[0]


def test_rays_hit_the_right_triangle_at_the_right_distance(mi):
    # two triangles of the unit square at z = 5, the first below the diagonal x = y
    v = np.array([[0, 0, 5], [1, 0, 5], [1, 1, 5], [0, 1, 5]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    scene = mi.load_dict({"type": "scene", "m": triangle_mesh(mi, "square", v, f)})
    o = np.array([[0.8, 0.2, 0.0], [0.2, 0.8, 0.0], [2.0, 2.0, 0.0], [0.5, 0.25, 10.0]])
    d = np.array([[0, 0, 1], [0, 0, 2], [0, 0, 1], [0, 0, -1]], float)
    t, prim = cast_rays(mi, scene, o, d)
    assert t.dtype == np.float64 and prim.dtype == np.int64
    assert t[0] == pytest.approx(5.0) and prim[0] == 0
    assert t[1] == pytest.approx(2.5) and prim[1] == 1  # t in units of |direction|
    assert t[2] == np.inf  # a miss
    assert t[3] == pytest.approx(5.0) and prim[3] == 0  # flat mesh: hit from either side


def test_albedo_sets_the_default_bsdf(mi):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    mesh = triangle_mesh(mi, "tri", v, np.array([[0, 1, 2]]), albedo=0.25)
    params = mi.traverse(mesh)
    assert float(np.asarray(params["bsdf.reflectance.value"]).ravel()[0]) == pytest.approx(0.25)
    assert mesh.face_count() == 1 and mesh.vertex_count() == 3
