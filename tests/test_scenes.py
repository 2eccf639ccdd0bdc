"""Scene regression: every ``scenes/*.toml`` at test size against ``tests/expected/``.

Also the physical orderings the thesis shows (§4.5.2): more smoothing → lower MTF; the noise
filter suppresses the band around Nyquist; and a wider laser line lowers the MTF.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import ROOT
from scene_figures import scene_figures

from engine.pipeline import resize, run, scene_files
from engine.rigfile import load_rig

EXPECTED = ROOT / "tests" / "expected"
_RUNS: dict[str, dict] = {}


def _run_scene(path: Path, tmp_root: Path) -> dict:
    if path.name not in _RUNS:
        rig = resize(load_rig(path), "test")
        _RUNS[path.name] = run(rig, tmp_root / path.stem, rig_root=path.parent)
    return _RUNS[path.name]


@pytest.fixture(scope="module")
def tmp_root(tmp_path_factory):
    return tmp_path_factory.mktemp("scenes")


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


# =============================================================================================
# Slanted-edge scene claims (thesis ch. 4): each physical scene against a model or the thesis.
# Self-contained; uses _run_scene's cache. Test size (resize "test"): 0.3 of the field, one
# scan per sweep setting, four repeated scans.


def _slanted_scans(summary: dict):
    """(frame rig, per-scan MTF json) of every scan of a slanted-edge scene run."""
    from engine.capture import Capture
    from engine.model import load_model
    from engine.rigs.slanted_edge.stages import frame_rig

    cap = Capture.open(Path(summary["capture"]))
    index, _ = load_model(Path(summary["model"]), "slanted_edge")
    for entry in index["results"]["scans"]:
        res = json.loads((Path(summary["model"]) / entry["mtf_file"]).read_text())
        yield frame_rig(cap.rig, cap.frame(entry["id"])), res


def _slanted_series(summary: dict) -> list[dict]:
    from engine.model import load_model

    index, _ = load_model(Path(summary["model"]), "slanted_edge")
    return index["results"]["series"]


_VERTICAL_EDGE_SCENES = (
    "slanted_edge_90_noise_filter",
    "slanted_edge_edge_angles",
    "slanted_edge_orientation",
    "slanted_edge_repeatability",
    "slanted_edge_scanners",
    "slanted_edge_smoothing",
)


@pytest.mark.parametrize("stem", _VERTICAL_EDGE_SCENES)
def test_slanted_vertical_edge_mtf_within_the_pixel_aperture(stem, tmp_root):
    """A vertical edge is sampled by camera columns: up to Nyquist the range MTF cannot exceed
    the pixel aperture's |sinc(f p cos t)·sinc(f p sin t)| (p the pixel's footprint at the
    target, t the slant) beyond the noise. The lens MTF is not part of this bound: the stripe
    centroid's 10 % threshold and window cut the Airy PSF's long tails, which cause the Airy
    MTF's drop at low frequencies (measured: the MTF at 0.9 cycles/mm exceeds sinc × Airy by
    0.04-0.16 on these scans, while it stays below the sinc)."""
    import math

    import numpy as np

    from engine.rigs.slanted_edge.scanner import ScannerGeometry

    summary = _run_scene(ROOT / "scenes" / f"{stem}.toml", tmp_root)
    checked = 0
    for frig, res in _slanted_scans(summary):
        if res["edge_direction"] != "vertical":
            continue
        p = ScannerGeometry.from_rig(frig).pixel_pitch_mm
        t = math.radians(frig["target"]["slant_deg"])
        f = np.asarray(res["frequency_cyc_per_mm"], float)
        m = np.asarray(res["mtf"], float)
        sel = f <= res["nyquist_cyc_per_mm"]
        bound = np.abs(np.sinc(f * p * math.cos(t)) * np.sinc(f * p * math.sin(t)))
        margin = 3.0 * res["noise_floor"] + 0.05
        excess = m[sel] - bound[sel]
        assert excess.max() < margin, (res["mtf50_cyc_per_mm"], excess.max(), margin)
        checked += 1
    assert checked >= 1


def test_slanted_edge_angle_leaves_the_mtf_shape(tmp_root):
    """Fig. 4.7: "the general shape is largely independent of the edge angle". (The thesis saw
    higher frequencies suppressed at 80° and suspected the target or its digitisation; the
    simulated targets are perfect, so only the independence is claimed.) Measured at test size
    (one scan per angle): MTF50 2.56, 2.40, 1.99 cycles/mm for 80°, 90°, 100°."""
    s = _series(_run_scene(ROOT / "scenes" / "slanted_edge_edge_angles.toml", tmp_root))
    mtf50 = [x["mtf50_cyc_per_mm"] for x in s]
    mean = sum(mtf50) / len(mtf50)
    assert all(abs(m / mean - 1.0) < 0.3 for m in mtf50), mtf50


def test_slanted_horizontal_edge_falls_off_steeper(tmp_root):
    """Fig. 4.8: the horizontal edge's MTF falls off steeper than the vertical's (set by the
    sweep and the laser line, not by the camera). Measured: MTF50 1.10 vs 2.30 cycles/mm."""
    s = _series(_run_scene(ROOT / "scenes" / "slanted_edge_orientation.toml", tmp_root))
    vertical, horizontal = s
    assert horizontal["mtf50_cyc_per_mm"] < 0.75 * vertical["mtf50_cyc_per_mm"]
    assert horizontal["mtf_at_nyquist"] < vertical["mtf_at_nyquist"]


def test_slanted_vi910_resolves_finer_than_vi700(tmp_root):
    """Fig. 4.11 / table 4.1: the VI-910's Nyquist limit is higher by the ratio of the point
    spacings (0.440/0.168 = 2.62 in the thesis), and it samples higher frequencies in absolute
    terms. Measured: Nyquist 2.856 vs 1.078 cycles/mm (2.65), MTF50 2.21 vs 1.44 cycles/mm."""
    s = _series(_run_scene(ROOT / "scenes" / "slanted_edge_scanners.toml", tmp_root))
    vi910, vi700 = s
    ratio = vi910["nyquist_cyc_per_mm"] / vi700["nyquist_cyc_per_mm"]
    assert abs(ratio / (0.440337 / 0.167972) - 1.0) < 0.05
    assert vi910["mtf50_cyc_per_mm"] > vi700["mtf50_cyc_per_mm"]


def test_slanted_repeatability_spread_is_small(tmp_root):
    """Fig. 4.6: the MTF is recovered robustly up to twice Nyquist: over the repeated scans the
    std per frequency is small against the mean MTF, and MTF50's std is small against the two
    scanners' difference (fig. 4.11). Measured (4 scans): mean std up to Nyquist 0.05 against a
    mean MTF of 0.75; MTF50 2.47 ± 0.27 cycles/mm; VI-910 − VI-700: 0.77 cycles/mm."""
    import numpy as np

    summary = _run_scene(ROOT / "scenes" / "slanted_edge_repeatability.toml", tmp_root)
    (rep,) = _slanted_series(summary)
    f = np.asarray(rep["frequency_cyc_per_sample"])
    sel = f <= 0.5
    std = np.asarray(rep["mtf_std"])[sel]
    mean = np.asarray(rep["mtf"])[sel]
    assert rep["scans"] >= 4
    assert std.mean() < 0.25 * mean.mean(), (std.mean(), mean.mean())
    assert rep["mtf50_std_cyc_per_mm"] < 0.2 * rep["mtf50_cyc_per_mm"]
    scanners = _series(_run_scene(ROOT / "scenes" / "slanted_edge_scanners.toml", tmp_root))
    gap = abs(scanners[0]["mtf50_cyc_per_mm"] - scanners[1]["mtf50_cyc_per_mm"])
    assert rep["mtf50_std_cyc_per_mm"] < 0.5 * gap
