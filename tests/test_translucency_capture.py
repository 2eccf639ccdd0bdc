"""The translucency rig's simulated acquisition and §7.6.1 resampling (capture.py).

A 20 mm-radius icosphere (2562 vertices, median edge 1.51 mm) seen by 6 cameras of 256 × 256
pixels, 30° fov, at 150 mm (0.31 mm per pixel at the object). Tolerances are measured values
with margin, the measurement beside each (llvm_ad_rgb, 2 cores).
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.camera import CameraModel, exposure_series
from engine.errors import BadInput
from engine.rigs.translucency import capture as C
from engine.rigs.translucency.media import homogeneous
from engine.rigs.translucency.mesh_prep import icosphere
from engine.rigs.translucency.transport import impulse_response, prepare_mesh

RADIUS = 20.0
CAM_MODEL = CameraModel(full_well_e=20000, read_noise_e=5, bit_depth=12)
EXPOSURES = exposure_series(6, 1e-3, 4.0)


@pytest.fixture(scope="module")
def sphere():
    v, f = icosphere(RADIUS, 4)
    return v, f, C.geometry(v, f)


@pytest.fixture(scope="module")
def cams():
    return C.camera_views(6, 150.0, 256, 256, 30.0, seed=1)


def _rel_rms(est, ref):
    return float(np.sqrt(((est - ref) ** 2).mean() / (ref**2).mean()))


def _smooth_field(geo, p0=(0.0, 0.0, RADIUS)):
    d = np.linalg.norm(geo.vertices - np.asarray(p0), axis=1)
    return 1e-3 * np.stack([np.exp(-d / 8), np.exp(-d / 10), np.exp(-d / 6)], axis=1)


def _facing_point(geo, cam_json, offset, seed):
    """A surface point roughly facing the camera, displaced by ``offset`` (random direction)."""
    cam = C._camera(cam_json)
    d = cam.position / np.linalg.norm(cam.position)
    d = d + offset * np.random.default_rng(seed).standard_normal(3)
    d /= np.linalg.norm(d)
    t, _ = C.cast_rays(geo.mi, geo.scene, (100 * d)[None], (-d)[None])
    return 100 * d - t[0] * d, -d


# ------------------------------------------------------------------------------ geometry


def test_camera_views_look_at_the_object(cams):
    assert len(cams) == 6
    for c in cams:
        cam = C._camera(c)
        assert np.linalg.norm(cam.position) == pytest.approx(150.0)
        pix, depth = cam.project(np.zeros(3))
        assert np.allclose(pix, [128, 128]) and depth == pytest.approx(150.0)
        assert cam.fov_x_deg == pytest.approx(30.0)
    assert C.camera_views(6, 150.0, 256, 256, 30.0, seed=1) == cams  # seeded


def test_laser_spots_on_the_surface_and_spaced(sphere):
    v, f, geo = sphere
    spots = C.laser_spots(v, f, 4.0, 4, {"position_mm": [300.0, 0.0, 100.0]}, seed=0)
    assert {s["turntable_deg"] for s in spots} == {0.0, 90.0, 180.0, 270.0}
    p = np.array([s["point_mm"] for s in spots])
    assert np.allclose(np.linalg.norm(p, axis=1), RADIUS, atol=0.05)  # chord sag of 1.5 mm edges
    d = np.array([s["direction"] for s in spots])
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert all(s["cos_incidence"] >= 0.1 for s in spots)
    # facing spots of one turntable position: nearest-neighbour distance about the spacing
    # (jittered grid: median measured 3.14 mm for 4 mm, 30 facing spots)
    one = np.array(
        [s["point_mm"] for s in spots if s["turntable_index"] == 0 and s["cos_incidence"] > 0.8]
    )
    dd = np.linalg.norm(one[:, None] - one[None], axis=2) + np.eye(len(one)) * 1e9
    assert 2.5 < np.median(dd.min(axis=1)) < 4.5
    # the turntable turns the object: the lit side moves round
    mean0 = p[[s["turntable_index"] == 0 for s in spots]].mean(0)
    mean1 = p[[s["turntable_index"] == 1 for s in spots]].mean(0)
    assert mean0[0] > 10 and mean1[1] < -10  # projector at +x; object turned +90° → −y side lit


def test_bad_spot_spacing_is_bad_input(sphere):
    v, f, geo = sphere
    with pytest.raises(BadInput, match="below the mesh's texel/edge size 1.5"):
        C.laser_spots(v, f, 0.5, 4, {"position_mm": [300.0, 0.0, 0.0]}, seed=0)
    with pytest.raises(BadInput, match="texel/edge size 2"):
        C.laser_spots(geo, None, 1.9, 4, {"position_mm": [300.0, 0, 0]}, 0, min_spacing_mm=2.0)
    with pytest.raises(BadInput, match="inside the object's bounding sphere"):
        C.laser_spots(geo, None, 4.0, 4, {"position_mm": [10.0, 0, 0]}, 0)


def test_speckle_statistics():
    s = C.Speckle(contrast=0.3, grain_px=1.5).field((256, 256), np.random.default_rng(0))
    assert s.mean() == pytest.approx(1.0, abs=0.01)
    assert s.std() / s.mean() == pytest.approx(0.3, abs=0.01)  # measured 0.2994
    # spatially correlated: neighbouring pixels alike (white noise would give ~0)
    c = np.corrcoef(s[:, :-1].ravel(), s[:, 1:].ravel())[0, 1]
    assert c > 0.7
    assert np.all(C.Speckle().field((4, 4), np.random.default_rng(0)) == 1.0)


# ------------------------------------------------------------------------------ resampling


def test_smooth_field_round_trip_noise_free(sphere, cams):
    v, f, geo = sphere
    b = _smooth_field(geo)
    imgs = C.render_laser_images(geo, None, b, cams, None, [1.0], np.random.default_rng(0))
    r = C.resample_to_vertices(imgs, cams, v, f)
    ok = np.isfinite(r).all(axis=1)
    assert ok.mean() > 0.9  # measured 0.943 of the vertices seen by ≥ 1 of 6 views
    # measured 0.0058 (bilinear lookup of a piecewise-linear field at 0.31 mm/pixel)
    assert _rel_rms(r[ok], b[ok]) < 0.012
    reg = imgs[0]["registration"]
    assert reg.shape == (256, 256, 3) and reg[~imgs[0]["object_mask"]].max() == 0.0
    assert reg.max() == pytest.approx(0.1 / np.pi * C.exit_transmittance(1.0, 1.3), rel=0.02)


@pytest.mark.parametrize(
    "speckle, tol",
    [
        (None, 0.012),  # measured 0.0058 / 0.0057 (seeds 0, 1): HDR shot noise averages out
        (C.Speckle(0.3, 1.0), 0.22),  # measured 0.166 / 0.170 ≈ 0.3/√(views·footprint)
    ],
)
def test_smooth_field_round_trip_with_camera_noise(sphere, cams, speckle, tol):
    v, f, geo = sphere
    b = _smooth_field(geo)
    imgs = C.render_laser_images(
        geo, None, b, cams, CAM_MODEL, EXPOSURES, np.random.default_rng(0), speckle=speckle
    )
    r = C.resample_to_vertices(imgs, cams, geo)
    ok = np.isfinite(r).all(axis=1)
    assert ok.mean() > 0.9
    assert _rel_rms(r[ok], b[ok]) < tol
    assert abs(np.mean((r[ok] - b[ok]) / b[ok])) < 0.01  # unbiased: measured −0.001 … −0.003


@pytest.fixture(scope="module")
def impulse(sphere, cams):
    v, f, geo = sphere
    p0, direction = _facing_point(geo, cams[0], 0.0, 0)
    med = homogeneous((1.0, 1.0, 1.0), (0.05, 0.05, 0.05), 1.3)
    b = impulse_response(prepare_mesh((v, f)), med, p0, direction, n_paths=4000, rng_seed=1)
    return p0, b


def test_impulse_response_round_trip(sphere, cams, impulse):
    v, f, geo = sphere
    p0, b = impulse
    imgs = C.render_laser_images(geo, None, b, cams, None, [1.0], np.random.default_rng(0))
    r = C.resample_to_vertices(imgs, cams, geo)
    ok = np.isfinite(r).all(axis=1)
    # measured 0.075: the 4000-path response is spiky at the vertex scale and the bilinear
    # footprint (±1 pixel = ±0.31 mm of 1.5 mm edges) lowers each hat's cusp
    assert _rel_rms(r[ok], b[ok]) < 0.1
    noisy = C.render_laser_images(
        geo, None, b, cams, CAM_MODEL, exposure_series(8, 1e-4, 4.0), np.random.default_rng(0)
    )
    r2 = C.resample_to_vertices(noisy, cams, geo)
    ok2 = np.isfinite(r2).all(axis=1)
    # too dark in every exposure (no path exited near there) → NaN, not 0: measured 14 % of
    # the vertices kept against 94 % noise-free
    assert ok2.sum() < 0.5 * ok.sum()
    assert _rel_rms(r2[ok2], b[ok2]) < 0.1  # measured 0.075


def test_find_spot(sphere, cams, impulse):
    v, f, geo = sphere
    p0, b = impulse
    imgs = C.render_laser_images(
        geo, None, b, cams, CAM_MODEL, EXPOSURES, np.random.default_rng(2), C.Speckle(0.3, 1.0)
    )
    spot = C.find_spot(imgs, cams, geo)
    # measured 0.037 mm noise-free, 0.087 mm with speckle 0.3 (pixel 0.31 mm, edge 1.5 mm)
    assert np.linalg.norm(np.array(spot["point_mm"]) - p0) < 0.3
    assert spot["nearest_vertex"] in geo.faces[spot["face"]]
    assert sum(x["used"] for x in spot["views"]) >= 2
    # a sharp synthetic spot off the vertices, seen obliquely: measured ≤ 0.16 mm (4 trials)
    for seed in range(2):
        p, _ = _facing_point(geo, cams[0], 0.3, seed)
        d = np.linalg.norm(geo.vertices - p, axis=1)
        field = np.exp(-d / 1.0)[:, None] * np.array([1.0, 0.7, 0.4])
        imgs = C.render_laser_images(geo, None, field, cams, None, [1.0], None, registration=False)
        assert np.linalg.norm(np.array(C.find_spot(imgs, cams, geo)["point_mm"]) - p) < 0.3


def test_occluded_vertices_are_nan():
    """Two spheres on the camera's axis: the far one's front half is hidden by the near one."""
    v, f = icosphere(10.0, 3)
    near, far = v + [0.0, 0.0, 0.0], v + [-40.0, 0.0, 0.0]
    vv = np.concatenate([near, far])
    ff = np.concatenate([f, f + len(v)])
    cam = C.look_at_camera(
        np.array([150.0, 0, 0]), np.zeros(3), np.array([0, 0, -1.0]), 128, 128, 300
    )
    cams = [cam.to_json()]
    b = np.ones((len(vv), 3))
    imgs = C.render_laser_images(vv, ff, b, cams, None, [1.0], None, registration=False)
    r = C.resample_to_vertices(imgs, cams, vv, ff)
    seen = np.isfinite(r).all(axis=1)
    facing_far = (far[:, 0] - (-40.0)) / 10.0 > 0.5  # far sphere, facing the camera
    behind = np.hypot(far[:, 1], far[:, 2]) < 7.0  # inside the near sphere's shadow cone
    assert not seen[len(v) :][facing_far & behind].any()
    assert seen[: len(v)][near[:, 0] / 10.0 > 0.5].mean() > 0.9  # the near front is seen
    assert np.allclose(r[seen], 1.0, rtol=0.02)  # constant field: measured max error 2e-16
    assert np.isnan(r[: len(v)][near[:, 0] < -1.0]).all()  # back faces


def test_spot_patch_texel_neighbourhood(cams):
    """7×7 texels around the spot of a sharp synthetic field (atlas of the same sphere)."""
    from engine.rigs.translucency.mesh_prep import prepare_mesh

    v, f = icosphere(RADIUS, 4)
    prep = prepare_mesh(v, f, target_vertices=len(v))  # ~1.5 s (xatlas)
    geo = C.geometry(prep.vertices, prep.faces)
    p0, _ = _facing_point(geo, cams[0], 0.0, 0)
    b = np.exp(-np.linalg.norm(geo.vertices - p0, axis=1) / 3.0)[:, None] * [1.0, 0.7, 0.4]
    imgs = C.render_laser_images(geo, None, b, cams, None, [1.0], None, registration=False)
    spot = C.find_spot(imgs, cams, geo)
    patch = C.spot_patch(imgs, cams, prep, spot)
    assert patch["values"].shape == (7, 7, 3)
    assert patch["distance_mm"][3, 3] < prep.texel_mm  # measured 0.28 mm (texel 0.65 mm)
    ext = prep.ext_index_image
    r0, c0 = patch["texel"]
    idx = ext[r0 - 3 : r0 + 4, c0 - 3 : c0 + 4]
    ok = (idx >= 0) & np.isfinite(patch["values"]).all(axis=-1)
    assert ok.sum() >= 40  # measured 49 of 49
    e = idx[ok]
    truth = (b[prep.faces[prep.ext_face[e]]] * prep.ext_bary[e][:, :, None]).sum(axis=1)
    assert _rel_rms(patch["values"][ok], truth) < 0.02  # measured 0.0046
