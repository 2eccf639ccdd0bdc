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
    )
    f = r["figures"]
    for integ in ("path", "ptracer"):
        # measured at this size: power ratios 0.99-1.03 (direct, all) and 1.04-1.07 (indirect,
        # noise 0.33-0.57 per image); the excess over both means' noise is 0 (direct, all):
        # noise dominates at 16 spp. The edge blur of the reconstruction (0.10-0.12 at 256 spp,
        # docs) is below what this size resolves.
        for part in ("direct", "all"):
            assert f[f"power_ratio_{integ}_{part}"] == pytest.approx(1.0, abs=0.08)
            assert f[f"excess_{integ}_{part}"] < 0.2
        assert f[f"power_ratio_{integ}_indirect"] == pytest.approx(1.0, abs=0.25)
    assert r["truth"]["all"].shape == (24, 32, 3)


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
