"""Rendering a fitted SVBRDF model (engine/rigs/gonio_brdf/model_render.py) against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from svbrdf_fixtures import glossy, lambertian, plane_mesh, plane_model

from engine.camera import look_at_camera
from engine.rigs.gonio_brdf.lafortune import evaluate
from engine.rigs.gonio_brdf.model_io import SvbrdfModel
from engine.rigs.gonio_brdf.model_render import brdf_at_texels, render_model
from engine.sim.runtime import mitsuba

KD = np.array([0.3, 0.5, 0.7])
LIGHT = np.array([0.0, 0.0, 200.0])
INTENSITY = 4.0e4  # W/sr with r in mm: E = I cos / r² ~ 1 at 200 mm

# float32 ray casting: hit points to ~1e-5 of 300 mm, i.e. relative errors ~1e-6 in r² and cos
RTOL_FLOAT32_RAYS = 2e-5


@pytest.fixture(scope="module")
def mi():
    return mitsuba()[0]


def plane_hits(camera):
    """Analytic hits of the pixel-centre rays with z = 0 (N = H·W, 3) and whether they hit it."""
    o, d = camera.rays()
    d = d.reshape(-1, 3)
    t = -o[2] / d[:, 2]
    p = o + t[:, None] * d
    inside = (np.abs(p[:, 0]) < 50) & (np.abs(p[:, 1]) < 50) & (t > 0)
    return p, inside, d


def test_lambertian_plane_head_on_matches_closed_form(mi):
    model = plane_model([lambertian(KD)])
    cam = look_at_camera([0, 0, 300.0], [0, 0, 0], [0, -1, 0], 40, 32, 90.0)
    img = render_model(model, cam, LIGHT, INTENSITY, mi)
    p, inside, _ = plane_hits(cam)
    r2 = ((LIGHT - p) ** 2).sum(-1)
    cos = LIGHT[2] / np.sqrt(r2)
    ref = (KD / math.pi)[None] * (INTENSITY * cos / r2)[:, None]
    got = img.reshape(-1, 3)
    # away from the plane's edge (a ray within a float32 ulp of it may go either way)
    core = (np.abs(p[:, 0]) < 49.5) & (np.abs(p[:, 1]) < 49.5)
    assert core.sum() > 500
    np.testing.assert_allclose(got[core], ref[core], rtol=RTOL_FLOAT32_RAYS)
    assert not got[~inside].any()  # 0 where no surface


def test_spp_averages_a_subpixel_grid(mi):
    model = plane_model([lambertian(KD)])
    cam = look_at_camera([0, 0, 300.0], [0, 0, 0], [0, -1, 0], 16, 16, 30.0)
    one = render_model(model, cam, LIGHT, INTENSITY, mi, spp=1)
    four = render_model(model, cam, LIGHT, INTENSITY, mi, spp=4)
    # smooth shading inside the plane: the 2×2 average is close to the centre value
    core = one[4:12, 4:12]
    np.testing.assert_allclose(four[4:12, 4:12], core, rtol=2e-3)
    assert not np.allclose(four[4:12, 4:12], core, rtol=1e-9)


def test_glossy_cluster_and_weights(mi):
    # two clusters mixed 0.25 / 0.75 everywhere: the image is the mix of the two BRDFs
    g = glossy([0.1, 0.1, 0.1], 0.4, 15.0)
    lam = lambertian(KD)
    w = np.zeros((4, 4, 2), np.float32)
    w[..., 0], w[..., 1] = 0.25, 0.75
    model = plane_model([lam, g], w)
    cam = look_at_camera([0, -150, 250.0], [0, 0, 0], [0, 0, -1], 24, 24, 40.0)
    img = render_model(model, cam, LIGHT, INTENSITY, mi).reshape(-1, 3)
    p, inside, d = plane_hits(cam)
    core = (np.abs(p[:, 0]) < 49) & (np.abs(p[:, 1]) < 49)
    wi = LIGHT - p
    r2 = (wi**2).sum(-1)
    wi = wi / np.sqrt(r2)[:, None]
    wo = -d
    # the plane's Duff frame for n = +z is the identity
    f = 0.25 * evaluate(lam, wi, wo) + 0.75 * evaluate(g, wi, wo)
    ref = f * (INTENSITY * wi[:, 2] / r2)[:, None]
    np.testing.assert_allclose(img[core], ref[core], rtol=RTOL_FLOAT32_RAYS * 10)
    # brdf_at_texels: the same mix at every texel
    bt = brdf_at_texels(model, wi[0], wo[0])
    np.testing.assert_allclose(bt, np.broadcast_to(f[0], (4, 4, 3)), rtol=1e-12)


def test_shadow_of_a_second_object(mi):
    # the plane and, 150 mm below the light, a 20 mm square occluder facing the light
    v, f, uv = plane_mesh()
    occ = np.array([[-10, -10, 50], [10, -10, 50], [10, 10, 50], [-10, 10, 50]], float)
    model = SvbrdfModel(
        clusters=[lambertian(KD)],
        vertices=np.vstack([v, occ]),
        faces=np.vstack([f, f + 4]),
        uv=np.vstack([uv, uv]),
        weights=np.ones((4, 4, 1), np.float32),
        mask=np.ones((4, 4), bool),
    )
    cam = look_at_camera([0, -300, 300.0], [0, 0, 0], [0, 0, -1], 48, 48, 150.0)
    img = render_model(model, cam, LIGHT, INTENSITY, mi).reshape(-1, 3)
    p, inside, d = plane_hits(cam)
    o = cam.position
    t_occ = (50 - o[2]) / d[:, 2]
    q = o + t_occ[:, None] * d
    sees_occluder = (np.abs(q[:, 0]) <= 10.5) & (np.abs(q[:, 1]) <= 10.5)
    # the shadow on z = 0 is the occluder scaled by 200/150 about the light's foot
    half = 10 * 200 / 150
    in_shadow = (np.abs(p[:, 0]) < half - 0.5) & (np.abs(p[:, 1]) < half - 0.5)
    lit = inside & ~sees_occluder & (np.maximum(np.abs(p[:, 0]), np.abs(p[:, 1])) > half + 0.5)
    lit &= (np.abs(p[:, 0]) < 49) & (np.abs(p[:, 1]) < 49)
    shadow = in_shadow & ~sees_occluder
    assert shadow.sum() > 10 and lit.sum() > 200
    assert not img[shadow].any()
    r2 = ((LIGHT - p) ** 2).sum(-1)
    ref = (KD / math.pi)[None] * (INTENSITY * (LIGHT[2] / np.sqrt(r2)) / r2)[:, None]
    np.testing.assert_allclose(img[lit], ref[lit], rtol=RTOL_FLOAT32_RAYS)
    # the occluder itself is lit head-on from 150 mm (its top faces the light)
    top = sees_occluder & (np.abs(q[:, 0]) < 9) & (np.abs(q[:, 1]) < 9)
    r2o = ((LIGHT - q) ** 2).sum(-1)
    ref_o = (KD / math.pi)[None] * (INTENSITY * (150 / np.sqrt(r2o)) / r2o)[:, None]
    np.testing.assert_allclose(img[top], ref_o[top], rtol=RTOL_FLOAT32_RAYS)
