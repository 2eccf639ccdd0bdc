"""The light-source validation's figures mean what they say (issue 8, light source).

Which test covers which point of the issue (each fails on the code before it):

- §2 window edge rule: ``test_window_keeps_out_the_edge_weight_bias``
- §3 truth noise removed: ``test_noise_corrected_error_removes_the_truth_noise`` (and the
  scene claims in ``tests/test_scenes.py``: the disk against its closed form)
- §4 photometric centre: ``test_photometric_centre_of_a_deep_disk``
- §8 fit without the simulator, validate refuses: ``test_fit_needs_only_the_capture``,
  ``test_validate_refuses_a_capture_without_simulated_truth``
- §1 captured fraction / lit plane, §5 spot sum: the scene claims in ``tests/test_scenes.py``
  (``test_light_flashlight_light_outside_the_window``, ``..._spot_sum_...``) and
  ``test_power_budget_counts_the_board_and_m``.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.light_source import bases, stages, synthetic, validation, validation_math
from engine.rigs.light_source.farfield import far_field, far_field_irradiance
from engine.rigs.light_source.reconstruction import LightField, MeasurementPlane


def _disk_field(radius: float, depth: float, kind="bellq", width=30.0, views=5, res=48):
    grid = bases.make_grid(kind, width, (views, views))
    plane = MeasurementPlane.centred(750.0, (900.0, 900.0), (res, res))
    disk = synthetic.LambertianDisk(radius, depth, 1000.0)
    lf = LightField.from_measurements(grid, plane, disk.measure(grid, plane, pixel_samples=2))
    return disk, lf


def _rig(depth: float) -> dict:
    return {"luminaire": {"distance_mm": depth, "offset_x_mm": 0.0, "offset_y_mm": 0.0}}


def test_data_weight_of_bellq_rises_above_one_at_the_outer_centre():
    grid = bases.make_grid("bellq", 30.0, (5, 5))
    c = float(grid.u.centres.max())
    w = validation_math.data_weight(grid.u, np.array([0.0, c - grid.u.spacing, c]))
    assert w[0] == pytest.approx(1.0, abs=1e-9)
    assert w[1] == pytest.approx(1.0, abs=0.01)
    assert 1.18 < w[2] < 1.25  # the 1.20-1.23
    lo, hi = validation_math.unit_weight_interval(grid.u)
    assert hi < c - 0.9 * grid.u.spacing


def _worst(lf, source, z: float, half: float) -> float:
    """Largest |model/truth − 1| over the lit pixels of the centred square of half side
    ``half`` at ``z``."""
    x = (np.arange(48) + 0.5) / 48 * 2 * half - half
    model = lf.irradiance_parallel(z, x, x)
    truth = source.irradiance(x[:, None], x[None, :], z)
    lit = truth > 0.05 * truth.max()
    return float(np.max(np.abs(model[lit] / truth[lit] - 1)))


def test_window_keeps_out_the_edge_weight_bias():
    """§2, a point source (50 mm behind S) whose rays sweep the whole grid: on the plane next
    to M (no blur of the exact model) the model is the truth times ``W(u*) W(v*)`` of the
    crossing. The former rule (S crossed anywhere between the outer centres) hides +20 % per
    axis, +44 % in the corners; the weight rule keeps the window within its 2 % bound."""
    depth, z = 50.0, 745.0
    grid = bases.make_grid("bellq", 30.0, (5, 5))
    plane = MeasurementPlane.centred(750.0, (1200.0, 1200.0), (64, 64))
    src = synthetic.PinholePointSource(1.0, depth, depth / 2, math.inf)
    lf = LightField.from_measurements(grid, plane, src.measure(grid, plane))
    old = validation.measured_window(lf, z, _rig(depth), (0.0, 0.0), rule="outer_centres")
    new = validation.measured_window(lf, z, _rig(depth), (0.0, 0.0))
    assert 0 < new < old
    assert _worst(lf, src, z, old) > 0.4  # measured 0.476
    assert _worst(lf, src, z, new) < 0.03  # measured 0.023


def test_window_for_a_disk_wider_than_the_unit_weight_zone():
    """§2, a Lambertian disk wider than the grid's unit-weight zone (r = 12 mm against ±8 mm
    of a 5×5 bellq 30 mm grid, outer centres ±15 mm), 30 mm behind S, without noise: its
    extent averages W, so the hidden bias is smaller, but the weight rule still halves it."""
    depth, z = 30.0, 745.0
    disk, lf = _disk_field(12.0, depth)
    old = validation.measured_window(lf, z, _rig(depth), (12.0, 12.0), rule="outer_centres")
    new = validation.measured_window(lf, z, _rig(depth), (12.0, 12.0))
    assert 0 < new < old
    assert _worst(lf, disk, z, old) > 0.02  # measured 0.0225
    assert _worst(lf, disk, z, new) < 0.012  # measured 0.0100


def test_noise_corrected_error_removes_the_truth_noise():
    """§3: a model with a known 2 % systematic error against two truths with 6 % pixel noise
    each: the raw error is dominated by the truth's noise, the corrected one is 2 %."""
    rng = np.random.default_rng(5)
    n = 64
    x = np.linspace(-1, 1, n)
    t = 1.0 + np.exp(-(x[:, None] ** 2 + x[None, :] ** 2) * 2)
    pattern = np.sin(6 * x)[:, None] * np.cos(5 * x)[None, :]
    model = t * (1 + 0.02 * pattern / np.sqrt(np.mean((t * pattern) ** 2) / np.mean(t**2)))
    true_err = math.sqrt(np.mean((model - t) ** 2) / np.mean(t**2))
    t1 = t * (1 + 0.06 * rng.standard_normal(t.shape))
    t2 = t * (1 + 0.06 * rng.standard_normal(t.shape))
    out = validation_math.noise_corrected_error(model, t1, t2, np.random.default_rng(1))
    assert true_err == pytest.approx(0.02, rel=1e-6)
    assert out["rel_rms"] > 0.04  # 6 %/√2 of noise in the mean of two truths
    assert out["truth_noise_rel_rms"] == pytest.approx(0.06 / math.sqrt(2), rel=0.05)
    assert out["noise_corrected"] == pytest.approx(true_err, abs=0.004)
    lo, hi = out["ci95"]
    assert lo < true_err < hi
    # a closed-form truth: nothing to remove
    same = validation_math.noise_corrected_error(model, t, t, np.random.default_rng(1))
    assert same["truth_noise_rel_rms"] == 0.0
    assert same["noise_corrected"] == pytest.approx(true_err, rel=1e-9)


def test_photometric_centre_of_a_deep_disk():
    """§4: a disk 60 mm behind S. The far field as a point at S (the 'front' of a luminaire
    that ends at S) is off near the disk; the centre fitted to the reconstruction lands at the
    disk and explains the planes several times better."""
    depth = 60.0
    disk, lf = _disk_field(8.0, depth, width=30.0, views=9)
    ff = far_field(lf)
    zs = [200.0, 400.0, 800.0]
    x = np.linspace(-60, 60, 24)
    planes = [(np.asarray(lf.irradiance_parallel(z, x, x)), None) for z in zs]

    def far(zc, k):
        pts = np.stack(np.meshgrid(x, x, indexing="ij"), axis=-1).reshape(-1, 2)
        pts = np.concatenate([pts, np.full((len(pts), 1), zs[k])], axis=1)
        return far_field_irradiance(ff, pts, None, (0.0, 0.0, zc)).reshape(len(x), len(x))

    zc, cost = validation_math.photometric_centre_z(far, planes, -200.0, 100.0)
    assert zc == pytest.approx(-depth, abs=6.0)
    at_s = np.mean(
        [np.mean((far(0.0, k) - e) ** 2) / np.mean(e**2) for k, (e, _) in enumerate(planes)]
    )
    assert cost < 0.2 * at_s


def test_window_power_split():
    """§1: power outside the window, and the part of it the model does not deliver."""
    x = np.linspace(-9.5, 9.5, 20)
    truth = np.ones((20, 20))
    model = np.where((np.abs(x[:, None]) <= 5) & (np.abs(x[None, :]) <= 5), 1.0, 0.25)
    out = validation_math.window_power_split(truth, model, x, 5.0)
    assert out["truth_power_fraction_outside_window"] == pytest.approx(1 - 100 / 400)
    assert out["missing_power_fraction_outside_window"] == pytest.approx(0.75 * 300 / 400)


# ---------------------------------------------------------------------------------------------
# §8 and §1 on a small simulated capture


def _small_rig() -> dict:
    from engine.rigfile import default_rig

    rig = default_rig("light_source", "small disk", 4)
    rig["luminaire"].update(source="preset", preset="lambertian_disk", distance_mm=50.0)
    rig["setup"].update(type="A", distance_mm=400.0, width_mm=300.0, height_mm=300.0)
    rig["filter"].update(basis="bellq", width_mm=30.0, views_u=3, views_v=3, resolution=16)
    rig["simulation"]["photons"] = 100_000
    rig["validation"].update(distances_mm=[300.0], resolution=16, truth_photons=50_000)
    return rig


@pytest.fixture(scope="module")
def small_capture(tmp_path_factory):
    import engine.api  # noqa: F401  (the spine, before the pipeline)
    from engine.pipeline import simulate

    return simulate(_small_rig(), tmp_path_factory.mktemp("light") / "capture")


def _copy_capture(src, dst, edit):
    import shutil

    shutil.copytree(src, dst)
    index = json.loads((dst / "capture.json").read_text())
    edit(index)
    (dst / "capture.json").write_text(json.dumps(index))
    return dst


def test_power_budget_counts_the_board_and_m(small_capture):
    """§1: every frame records the forward power and the part reaching M through the board."""
    from engine.capture import Capture

    cap = Capture.open(small_capture)
    fwd = {r["forward_power_w"] for r in cap.frames}
    got = {r["captured_power_w"] for r in cap.frames}
    assert len(fwd) == len(got) == 1
    f, c = fwd.pop(), got.pop()
    # a Lambertian disk's forward power is all of it (1 W); 3×3 bellq 30 mm passes a part
    assert f == pytest.approx(1.0, rel=0.01)
    assert 0.05 < c / f < 0.9


def test_fit_needs_only_the_capture(small_capture, tmp_path):
    """§8: fit never loads a luminaire: a capture whose rig names a luminaire file that does
    not exist fits all the same (the old code loaded it, or fell back to the flashlight)."""
    from engine.pipeline import fit

    def edit(index):
        index["rig"]["luminaire"].update(source="file", file="no_such_luminaire.json")
        index["rig_root"] = str(tmp_path)

    cap = _copy_capture(small_capture, tmp_path / "capture", edit)
    model = fit(cap, tmp_path / "model")
    index = json.loads((model / "model.json").read_text())
    # the diameter a lab measures, from the frame records: 20 mm for the disk
    assert index["results"]["frame"]["luminaire_diameter_mm"] == pytest.approx(20.0, rel=0.01)


def test_validate_refuses_a_capture_without_simulated_truth(small_capture, tmp_path):
    """§8: a capture converted from a lab has no simulated truth: validate says so (exit 2
    from the CLI) and names what can still be reported; self_consistency reports it."""
    from engine.capture import Capture
    from engine.cli import main
    from engine.pipeline import fit

    cap_dir = _copy_capture(
        small_capture,
        tmp_path / "capture",
        lambda index: index["calibration"].pop(stages.SIMULATED_TRUTH),
    )
    model = fit(cap_dir, tmp_path / "model")
    with pytest.raises(BadInput) as e:
        validation.validate(Capture.open(cap_dir), model, None)
    assert "no ground truth" in str(e.value) and "self_consistency" in str(e.value)
    assert main(["validate", str(cap_dir), str(model)]) == 2
    report = validation.self_consistency(Capture.open(cap_dir), model)
    assert report["truth"] is None and report["photon_test"]["bins"] > 0
    assert 0.05 < report["captured_power_fraction"] < 0.9
