"""The light field as a Mitsuba emitter (engine/rigs/light_source/mitsuba_emitter.py).

Known answers on a plane (the plugin's NEE against the numpy spot sum, its photons against the
exact reconstruction), and the room against the luminaire's own geometry, at tiny sizes.
Every tolerance: from the two-seed noise measured at the same size (the reason beside it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.light_source import bases as B
from engine.rigs.light_source import direct as D
from engine.rigs.light_source import mitsuba_emitter as ME
from engine.rigs.light_source import reconstruction as R
from engine.rigs.light_source import synthetic as S
from engine.rigs.light_source.luminaires import PINHOLE, preset_luminaire
from engine.rigs.light_source.reference_renders import _plane_camera, _rectangle, _white
from engine.sim.runtime import mitsuba

Z, SIZE, RES = 600.0, 500.0, 25


@pytest.fixture(scope="module")
def pinhole():
    """The pinhole_point preset's light field, measured in closed form (5 × 5 bellq, 32² M)."""
    grid = B.make_grid("bellq", 20.0, (5, 5))
    plane = R.MeasurementPlane.centred(300.0, (400.0, 400.0), (32, 32))
    src = S.PinholePointSource(1.0, PINHOLE["source_depth"], PINHOLE["plate_depth"], 3.0)
    lf = R.LightField.from_measurements(grid, plane, src.measure(grid, plane))
    ME.add_source("test_pinhole", ME.emitter_data(lf))
    return lf


def _plane_render(integrator: str, seed: int, spp: int, source="test_pinhole") -> np.ndarray:
    mi, _ = mitsuba(None)
    ME.register_lightfield_emitter(mi)
    extra = (
        {"max_depth": 2, "rr_depth": 2, "hide_emitters": True} if integrator == "ptracer" else {}
    )
    scene = {
        "type": "scene",
        "integrator": {"type": integrator, **extra},
        "light": {"type": "lightfield", "source": source},
        "plane": _rectangle(mi, 0, 0, Z, SIZE / 2, SIZE / 2, _white(1.0), True),
        "sensor": _plane_camera(Z, SIZE, SIZE, (RES, RES)).mitsuba_sensor(mi, spp),
    }
    img = mi.render(mi.load_dict(scene), seed=seed, spp=spp)
    return math.pi * np.swapaxes(np.array(img, float), 0, 1)[..., 0]  # E[i, j], i along x


def _pixel_points(sub: int = 4) -> np.ndarray:
    xs = (np.arange(RES * sub) + 0.5) / (RES * sub) * SIZE - SIZE / 2
    x, y = np.meshgrid(xs, xs, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), np.full(x.size, Z)], 1)


def _box(e: np.ndarray, sub: int = 4) -> np.ndarray:
    return e.reshape(RES, sub, RES, sub).mean(axis=(1, 3))


def _excess(a: np.ndarray, b: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """(rel_rms of the two seeds' mean against ref, the mean's own noise)."""
    return ME.rel_rms(0.5 * (a + b), ref), ME.rel_rms(a, b) / 2.0


def test_nee_is_the_spot_sum(pinhole):
    """``path``/``direct`` NEE = direct.direct_irradiance (eq. 6.13, central rays, bilinear)."""
    ref = _box(D.direct_irradiance(pinhole, _pixel_points()))
    e1, e2 = _plane_render("direct", 1, 256), _plane_render("direct", 2, 256)
    err, noise = _excess(e1, e2, ref)
    # measured: err 0.082, noise 0.075 (mean of two 256-spp images; the signed spots' selection
    # noise). A bias of a pixel's shift or a 10 % scale gives err > 0.3.
    assert err < 1.5 * noise + 0.02
    assert abs(e1.sum() + e2.sum()) / (2 * ref.sum()) == pytest.approx(1.0, abs=0.03)


def test_photons_are_the_reconstruction(pinhole):
    """``ptracer`` photons from the table = the exact L̃ on a plane (irradiance_parallel)."""
    xs = (np.arange(RES * 4) + 0.5) / (RES * 4) * SIZE - SIZE / 2
    ref = _box(pinhole.irradiance_parallel(Z, xs, xs).ravel())
    e1, e2 = _plane_render("ptracer", 1, 64), _plane_render("ptracer", 2, 64)
    err, noise = _excess(e1, e2, ref)
    # measured: err 0.123, noise 0.124 (64 spp × 25² light paths)
    assert err < 1.5 * noise + 0.02
    assert (e1.sum() + e2.sum()) / (2 * ref.sum()) == pytest.approx(1.0, abs=0.03)


def test_the_plane_test_can_fail(pinhole):
    """A light field 20 % too bright fails the same comparison."""
    ref = _box(D.direct_irradiance(pinhole, _pixel_points())) * 1.2
    e1, e2 = _plane_render("direct", 1, 256), _plane_render("direct", 2, 256)
    err, noise = _excess(e1, e2, ref)
    assert err > 1.5 * noise + 0.02


def test_nee_is_the_spot_sum_at_many_points(pinhole):
    """The plugin's ``sample_direction`` averaged over stratified spot choices = the numpy spot
    sum (eq. 6.13) at 200 random points and receiver normals: no noise-limited truth."""
    import drjit as dr

    mi, _ = mitsuba(None)
    ME.register_lightfield_emitter(mi)
    em = mi.load_dict({"type": "scene", "light": {"type": "lightfield", "source": "test_pinhole"}})
    em = em.emitters()[0]
    rng = np.random.default_rng(7)
    n_pts, n_x = 200, 4096
    pts = np.concatenate([rng.uniform(-250, 250, (n_pts, 2)), rng.uniform(100, 900, (n_pts, 1))], 1)
    nrm = rng.normal(size=(n_pts, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    p = np.repeat(pts, n_x, 0).astype(np.float32)
    it = dr.zeros(mi.Interaction3f, len(p))
    it.p = mi.Point3f(*[mi.Float(np.ascontiguousarray(p[:, k])) for k in range(3)])
    x = np.tile((np.arange(n_x) + 0.5) / n_x, n_pts).astype(np.float32)
    ds, w = em.sample_direction(it, mi.Point2f(mi.Float(x), 0.5), True)
    cos = np.abs(np.sum(np.array(ds.d).T * np.repeat(nrm, n_x, 0), axis=1))  # |cos|, as numpy
    e = (np.array(w).T[:, 0] * cos).reshape(n_pts, n_x).mean(axis=1)
    ref = np.asarray(D.direct_irradiance(pinhole, pts, nrm)).reshape(n_pts, -1)[:, 0]
    # measured: rel_rms 0.0019, max |e − ref| 0.3 % of max ref: the 4096 strata of the spot
    # choice (each spot's share of them is off by ≤ 1/4096) and float32. A 10 % error in the
    # direct light (scale, a pixel's shift of the gobos, a wrong cos³) gives ≥ 0.1.
    assert ME.rel_rms(e, ref) < 0.01
    assert np.abs(e - ref).max() < 0.01 * np.abs(ref).max()


def test_direct_counts_the_reflector_bounces():
    """DIFFUSE_ONCE keeps the light whose first hit outside the luminaire is the floor, however
    often it bounced in the flashlight's paraboloid; ``max_depth`` 2 would lose the beam."""
    import tempfile
    from pathlib import Path

    from engine.rigs.light_source.luminaire_geometry import luminaire_geometry
    from engine.rigs.light_source.reference_renders import _luminaire_scene_dict

    mi, _ = mitsuba(None)
    ME.register_diffuse_once(mi)
    geom = luminaire_geometry(preset_luminaire("flashlight"), np.array([0.0, 0.0, -5.0]))
    floor = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5] * 3}}
    sums = {}
    with tempfile.TemporaryDirectory() as tmp:
        light = _luminaire_scene_dict(mi, geom, Path(tmp))
        for name, bsdf, depth in (
            ("all", floor, 18),
            ("once", {"type": "diffuse_once", "reflectance": [0.5] * 3}, 18),
            ("depth2", floor, 2),
        ):
            scene = {
                "type": "scene",
                "integrator": {"type": "ptracer", "max_depth": depth, "hide_emitters": True},
                "floor": _rectangle(mi, 0, 0, Z, 800.0, 800.0, bsdf, True),
                **light,
                "sensor": _plane_camera(Z, 1600.0, 1600.0, (16, 16)).mitsuba_sensor(mi, 64),
            }
            img = mi.render(mi.load_dict(scene), seed=1, spp=64)
            sums[name] = float(np.array(img, float)[..., :3].sum())
    # measured: once/all = 0.9999 (only the floor is outside the luminaire; light the floor
    # sends back into the reflector and out again is < 0.1 %), depth2/all = 0.33 (the bulb's
    # direct light; the paraboloid's beam needs ≥ 1 more bounce)
    assert sums["once"] / sums["all"] == pytest.approx(1.0, abs=0.01)
    assert sums["depth2"] / sums["all"] < 0.5


def test_room_against_the_luminaire(pinhole):
    """The room lit by the light field against the pinhole_point preset's own meshes."""
    room = ME.Room(width=1000, depth=1000, height=800, box_size=200, box_centre=(150, 100))
    r = ME.validate_room(
        "test_pinhole",
        preset_luminaire("pinhole_point"),
        (0.0, 0.0, 0.0),
        room=room,
        resolution=(32, 24),
        spp=16,
        shades=(True,),
        photons=50_000,
    )
    f = r["figures"]
    for integ in ("path", "ptracer"):
        # measured at this size (truth = ptracer, whose splats of a point light are noisy):
        # power ratios 0.94-0.97 (direct, all), 0.96-0.98 (indirect); mean noise 0.17-0.35
        # (light field), 0.48 (truth); the excess over it 0 (direct, all). This only catches
        # gross errors: test_nee_is_the_spot_sum_at_many_points catches 10 % in the direct
        # light, the flashlight table in the docs measures the rest.
        for part in ("direct", "all"):
            assert f[f"power_ratio_{integ}_shade_{part}"] == pytest.approx(1.0, abs=0.1)
            assert f[f"excess_{integ}_shade_{part}"] < 0.2
        assert f[f"power_ratio_{integ}_shade_indirect"] == pytest.approx(1.0, abs=0.25)
    # the pinhole's cone (radius 6 mm on S, 96 mm at M) passes the opening and reaches M whole
    assert f["missing_fraction"] < 1e-3
    assert r["truth_shade"]["all"].shape == (24, 32, 3)


def test_bad_source_is_one_clear_message(tmp_path):
    with pytest.raises(BadInput, match="model.json"):
        ME.load_emitter_data(tmp_path)


def test_render_room_cli_writes_the_exr(pinhole, tmp_path, cli):
    from engine.rigs.light_source.model_io import read_exr, write_light_model

    model = tmp_path / "model"
    write_light_model(
        model, pinhole, capture_root=None, luminaire_position_mm=(0, 0, 0), luminaire_diameter_mm=6
    )
    out = tmp_path / "room.exr"
    r = cli("render-room", str(model), "--out", str(out), "--spp", "4", "--width", "16")
    assert r.returncode == 0, r.stderr
    img = read_exr(out)
    assert img.shape == (12, 16, 3) and np.isfinite(img).all() and img.max() > 0
    bad = cli("render-room", str(tmp_path / "none"), "--out", str(tmp_path / "x.exr"))
    assert bad.returncode == 2 and "model.json" in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "x.exr").exists()


def _pinhole_capture(root, marker: bool = True):
    """A capture folder whose calibration names the pinhole_point preset as simulated truth
    (as the simulator writes it: power 4π W = the closed form's 1 W/sr)."""
    from engine.capture import Capture

    lum = {"source": "preset", "preset": "pinhole_point", "file": "luminaire.json"}
    lum.update({"power_w": 4 * math.pi, "distance_mm": 0.0, "offset_x_mm": 0.0})
    lum["offset_y_mm"] = 0.0
    calib = {"simulated_truth": {"luminaire": lum}} if marker else {}
    Capture.create_or_resume(root, {"kind": "light_source", "name": "pinhole"}, [], calib)


def test_render_room_validate_cli(pinhole, tmp_path, cli):
    from engine.rigs.light_source.model_io import write_light_model

    model = tmp_path / "model"
    write_light_model(
        model, pinhole, capture_root=None, luminaire_position_mm=(0, 0, 0), luminaire_diameter_mm=6
    )
    _pinhole_capture(tmp_path / "cap")
    out = tmp_path / "val" / "room.json"
    out.parent.mkdir()
    args = ("--width", "16", "--spp", "8", "--integrators", "ptracer", "--shade", "on")
    args += ("--max-depth", "4", "--room-mm", "1000", "1000")
    r = cli(
        "render-room",
        str(model),
        "--validate",
        str(tmp_path / "cap"),
        "--out",
        str(out),
        *args,
        "800",
    )
    assert r.returncode == 0, r.stderr
    import json

    rep = json.loads(out.read_text())
    f = rep["figures"]
    # 16 × 12 pixels at 8 spp: noise ~0.3 per image; the shaded direct power is the same light
    assert f["power_ratio_ptracer_shade_direct"] == pytest.approx(1.0, abs=0.15)
    assert 0 <= f["missing_fraction"] < 1e-3 and rep["settings"]["max_depth"] == 4
    assert (out.parent / rep["images"]["truth_shade_all"]).exists()
    _pinhole_capture(tmp_path / "bare", marker=False)
    bad = cli(
        "render-room",
        str(model),
        "--validate",
        str(tmp_path / "bare"),
        "--out",
        str(tmp_path / "x.json"),
    )
    assert bad.returncode == 2 and "simulated_truth" in bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "x.json").exists()
