"""Scene regression: every ``scenes/*.toml`` at test size against ``tests/expected/``.

Also the physical orderings the thesis shows (§4.5.2): more smoothing → lower MTF; the noise
filter suppresses the band around Nyquist; and a wider laser line lowers the MTF.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import ROOT, run_scene_once
from scene_figures import scene_figures

from engine.pipeline import run, scene_files

EXPECTED = ROOT / "tests" / "expected"


def _run_scene(path: Path, tmp_root: Path) -> dict:
    """The scene at test size, run once per test session (see conftest.run_scene_once)."""
    return run_scene_once(path, tmp_root)


@pytest.fixture(scope="module")
def tmp_root(scene_runs_dir):
    return scene_runs_dir


@pytest.mark.parametrize("path", scene_files(), ids=lambda p: p.stem)
def test_scene_figures_within_tolerance(path, tmp_root):
    exp_file = EXPECTED / f"{path.stem}.json"
    assert exp_file.exists(), f"{exp_file} missing: run `make expectations`"
    expected = json.loads(exp_file.read_text())
    got = scene_figures(_run_scene(path, tmp_root))
    assert set(got) == set(expected["figures"]), "tracked figures changed: `make expectations`"
    failures = []
    for name, want in expected["figures"].items():
        tol = expected["tolerances"][name]["abs"]
        if abs(got[name] - want) > tol:
            failures.append(f"{name}: got {got[name]:.5g}, expected {want:.5g} ± {tol:.3g}")
    assert not failures, "\n".join(failures)


def _series(summary: dict) -> list[dict]:
    return summary["validation"]["series"]


def test_known_answer_scene_meets_the_analytic_truth(tmp_root):
    summary = _run_scene(ROOT / "scenes" / "slanted_edge_known_answer.toml", tmp_root)
    v = summary["validation"]
    # The bar: MTF50 within 3 % of analytic, mean |MTF - analytic| <= 0.03 to Nyquist.
    assert v["max_abs_mtf50_rel_error"] <= 0.03
    assert v["max_mtf_mean_abs_error_to_nyquist"] <= 0.03


def test_more_smoothing_lowers_the_mtf(tmp_root):
    s = _series(_run_scene(ROOT / "scenes" / "slanted_edge_smoothing.toml", tmp_root))
    mtf50 = [x["mtf50_cyc_per_mm"] for x in s]  # 0, 1, 5, 10 iterations
    assert all(m is not None for m in mtf50)
    assert mtf50[0] > mtf50[1] > mtf50[2] > mtf50[3]


def test_noise_filter_suppresses_the_band_at_nyquist(tmp_root):
    s = _series(_run_scene(ROOT / "scenes" / "slanted_edge_90_noise_filter.toml", tmp_root))
    without, with_filter = s
    assert with_filter["mtf_at_nyquist"] < without["mtf_at_nyquist"]


def test_wider_laser_line_lowers_the_mtf(tmp_path):
    from conftest import small_physical_rig

    rig = small_physical_rig("laser width", seed=5)
    rig["target"]["orientation"] = "horizontal"  # the laser profile spans the edge
    rig["series"].update(
        type="sweep", parameter="scanner.laser_sigma_mm", values=["0.1", "0.3", "0.6"]
    )
    s = _series(run(rig, tmp_path / "laser"))
    mtf50 = [x["mtf50_cyc_per_mm"] for x in s]
    assert all(m is not None for m in mtf50)
    assert mtf50[0] > mtf50[1] > mtf50[2]


def test_light_known_answer_disk_meets_its_closed_form(tmp_root):
    """The Lambertian disk through the whole chain (photon pass, camera, HDR, rectification,
    dual, reconstruction) against the Mitsuba ground truth, which itself matches the disk's
    closed form (tests/test_light_source_sim.py)."""
    v = _run_scene(ROOT / "scenes" / "light_known_answer_disk.toml", tmp_root)["validation"]
    # Test size (64² M, 1 M photons, 48² planes with 2 M truth photons): measured 5-8 %,
    # the photon noise of both sides; 12 % leaves room for seeds and platforms.
    for row in v["planes"]:
        assert row["near_field_rel_rms"] < 0.12, row
    assert v["photon_test"]["passed"]


def test_flashlight_near_field_beats_the_far_field_up_close(tmp_root):
    """The flashlight's ring with its dark centre changes with distance (the bulb sits off
    the focus): the far field gets the centre wrong near the luminaire, and the two meet
    further away (the thesis' five-times rule)."""
    v = _run_scene(ROOT / "scenes" / "light_flashlight_bellq30.toml", tmp_root)["validation"]
    rows = {r["distance_mm"]: r for r in v["planes"]}
    assert rows[750.0]["near_field_rel_rms"] < 0.8 * rows[750.0]["far_field_rel_rms"]
    assert rows[250.0]["far_field_rel_rms"] > rows[3000.0]["far_field_rel_rms"]
    gap = [r["far_field_rel_rms"] - r["near_field_rel_rms"] for r in v["planes"]]
    assert gap[0] > gap[-1]
    assert v["photon_test"]["passed"]
