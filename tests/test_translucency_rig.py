"""The translucency rig (thesis ch. 7) as a registered kind: bad rig files exit 2 with one clear
line per problem, the frames are deterministic (a resumed capture and one rendered on Dask
workers equal the serial capture), the fit may be rerun with other [fit] settings, and the
sizes give the spot counts they promise.

The scenes themselves run in tests/test_rig_contract.py and tests/test_scenes.py (shared runs).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, run_cli

from engine import pipeline, workers
from engine.errors import BadInput, Interrupted
from engine.progress import Progress
from engine.rigfile import default_rig, load_rig, save_rig
from engine.rigs.translucency import stages


def tiny_rig(name: str = "tiny", seed: int = 5) -> dict:
    """A capture of about a dozen spots in a second or two (a 200-vertex skin1 sphere)."""
    rig = default_rig("translucency", name, seed)
    rig["object"].update(preset="sphere", size_mm=30.0, subdivisions=3, target_vertices=200)
    rig["medium"].update(preset="skin1")
    rig["laser"].update(spot_spacing_mm=9.0, turntable_positions=2, paths_per_spot=300)
    rig["camera"].update(views=3, width_px=32, height_px=32, fov_deg=14.0, distance_mm=200.0)
    rig["validation"].update(truth_paths=5000, volpath_spp=4, volpath_paths=5000, image_px=32)
    return rig


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


BAD_CROSS_FIELD = """\
schema = 1
kind = "translucency"
name = "bad"

[object]
preset = "sphere"
size_mm = 40.0
subdivisions = 4
target_vertices = 500

[medium]
preset = "custom"
sigma_s_prime_per_mm = [1.0, 1.0, 1.0]
sigma_a_per_mm = [0.0, 0.01, 0.01]
eta = 1.0

[laser]
spot_spacing_mm = 0.5

[camera]
elevation_min_deg = 50.0
elevation_max_deg = 10.0
"""


def test_cross_field_problems_exit_2_naming_file_key_value_and_what_is_allowed(tmp_path):
    rig_file = _write(tmp_path / "bad.toml", BAD_CROSS_FIELD)
    out = run_cli("check-rig", str(rig_file))
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.startswith("error: ")]
    text = "\n".join(lines)
    assert f"{rig_file}: [medium] sigma_a_per_mm[0] = 0 (635 nm): must be > 0 per mm" in text
    assert f"{rig_file}: [medium] eta = 1.0: must be a number > 1" in text
    assert f"{rig_file}: [laser] spot_spacing_mm = 0.5: below the model mesh's edge" in text
    assert "allowed: >=" in text
    assert f"{rig_file}: [camera] elevation_min_deg = 50: must not exceed" in text
    assert len(lines) == 4, lines
    assert "Traceback" not in out.stderr


def test_a_wrong_key_value_exits_2_with_the_choices(tmp_path):
    text = BAD_CROSS_FIELD.replace('preset = "custom"', 'preset = "marbel"')
    out = run_cli("check-rig", str(_write(tmp_path / "typo.toml", text)))
    assert out.returncode == 2
    assert "[medium] preset = 'marbel': expected one of" in out.stderr
    assert "did you mean 'marble'?" in out.stderr


# an octahedron with one face missing
OPEN_MESH = (
    "v 10 0 0\nv -10 0 0\nv 0 10 0\nv 0 -10 0\nv 0 0 10\nv 0 0 -10\n"
    "f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\n"
)


def test_an_open_mesh_file_exits_2_before_any_frame(tmp_path):
    _write(tmp_path / "open.obj", OPEN_MESH)
    rig = tiny_rig("open mesh")
    rig["object"].update(preset="mesh", mesh_file="open.obj")
    save_rig(rig, tmp_path / "open.toml")
    # frames are planned from the current folder (the contract gives plan_frames no rig
    # folder): run where the rig file is
    out = run_cli("simulate", "open.toml", "--out", "cap", cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    assert "[object] mesh_file = 'open.obj'" in out.stderr and "open mesh" in out.stderr
    assert "closed surface" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "cap" / "capture.json").exists()
    checked = run_cli("check-rig", "open.toml", cwd=tmp_path)  # check-rig says it too
    assert checked.returncode == 2 and "closed surface" in checked.stderr, checked.stderr
    elsewhere = run_cli("simulate", str(tmp_path / "open.toml"), "--out", str(tmp_path / "c2"))
    assert elsewhere.returncode == 2
    assert "no such file" in elsewhere.stderr and "absolute path" in elsewhere.stderr


def test_an_inside_out_mesh_file_is_turned_out(tmp_path):
    from engine.rigs.translucency.mesh_prep import icosphere
    from engine.rigs.translucency.objects import volume

    v, f = icosphere(10.0, 2)
    lines = [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in v]
    lines += [f"f {a + 1} {c + 1} {b + 1}" for a, b, c in f]  # every face reversed: normals in
    _write(tmp_path / "inward.obj", "\n".join(lines) + "\n")
    rig = tiny_rig("inward")
    rig["object"].update(preset="mesh", mesh_file="inward.obj", target_vertices=150)
    vv, ff = stages.object_mesh(rig, tmp_path)
    assert volume(vv, ff) > 0  # outward, as the transport's inside/outside test needs
    n = np.cross(vv[ff[:, 1]] - vv[ff[:, 0]], vv[ff[:, 2]] - vv[ff[:, 0]])
    assert ((n * vv[ff].mean(axis=1)).sum(axis=1) > 0).all()  # every face normal points out


def test_every_scene_checks_and_its_sizes_give_about_the_spots_they_promise():
    out = run_cli("check-rig", str(ROOT / "scenes" / "translucency_sphere.toml"))
    assert out.returncode == 0, out.stderr
    counts = {}
    for path in sorted((ROOT / "scenes").glob("translucency_*.toml")):
        rig = load_rig(path)
        resized = pipeline.resize(rig, "test", path.parent)  # demo: 61-78 of 70 (docs)
        counts[path.stem, "test"] = len(stages.setup(resized).spots)
    # the estimate counts front faces: concave objects hide some, grazing beams are dropped
    for (stem, size), n in counts.items():
        target = stages.SIZES[size]["spots"]
        assert 0.6 * target <= n <= 1.15 * target, (stem, size, n)


# --- frames are deterministic ------------------------------------------------------------


def _read_exr(path: Path) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        return np.asarray(f.channels()["RGB"].pixels)


def assert_same_capture(a: Path, b: Path) -> None:
    """Equal frame images (NaN where invalid, in the same places) and equal records, timing
    fields apart."""
    ia = json.loads((a / "capture.json").read_text())
    ib = json.loads((b / "capture.json").read_text())
    assert ia["complete"] and ib["complete"]
    for ra, rb in zip(ia["frames"], ib["frames"], strict=True):
        xa, xb = _read_exr(a / ra["file"]), _read_exr(b / rb["file"])
        np.testing.assert_array_equal(xa, xb, err_msg=ra["file"])
        for rec in (ra, rb):
            for key in workers.TIMING_FIELDS:
                rec.pop(key, None)
    assert ia["frames"] == ib["frames"]
    assert ia["calibration"] == ib["calibration"]


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "capture"
    pipeline.simulate(tiny_rig(), out)
    return out


def test_the_capture_has_one_frame_per_spot_and_the_registration(serial):
    index = json.loads((serial / "capture.json").read_text())
    spots = index["calibration"]["spots"]
    ids = [r["id"] for r in index["frames"]]
    assert ids == ["registration"] + [f"spot_{k:04d}" for k in range(len(spots))]
    assert 8 <= len(spots) <= 20
    rec = index["frames"][1]
    img = _read_exr(serial / rec["file"])
    assert img.shape == (rec["views"] * 32, 32, 3) and rec["views"] == 3
    assert np.isnan(img).any() and np.nanmax(img) > 0  # background invalid, the spot lit


def test_a_resumed_capture_equals_the_uninterrupted_one(serial, tmp_path):
    def on_event(event):
        if event.get("message", "").startswith("frame 4/"):
            progress.cancel()

    progress = Progress("none", callback=on_event)
    out = tmp_path / "capture"
    with pytest.raises(Interrupted):
        pipeline.simulate(tiny_rig(), out, progress)
    index = json.loads((out / "capture.json").read_text())
    assert 1 <= len(index["frames"]) < len(index["planned_frames"])
    stages._SETUP_CACHE.clear()  # as in a new process
    pipeline.simulate(tiny_rig(), out)
    assert_same_capture(out, serial)


@pytest.fixture
def _no_parent_on_sys_path(monkeypatch):
    """As in test_workers.py: spawned workers inherit sys.path, where the repository's parent
    folder would shadow modules with a sibling folder of the same name."""
    parent = ROOT.parent
    monkeypatch.setattr(sys, "path", [p for p in sys.path if Path(p or ".").resolve() != parent])


def test_dask_worker_frames_equal_serial_frames(serial, tmp_path, _no_parent_on_sys_path):
    pytest.importorskip("distributed")
    out = pipeline.simulate(tiny_rig(), tmp_path / "capture", workers=2)
    assert_same_capture(out, serial)


# --- fit and validation on the tiny capture ------------------------------------------------


def test_fit_with_other_fit_settings_and_validate(serial, tmp_path):
    rig = tiny_rig()
    rig["fit"]["modulation_texture"] = False
    model = pipeline.fit(serial, tmp_path / "model", rig=rig)
    fit = json.loads((model / "rig_fit.json").read_text())
    assert fit["fit"]["modulation_texture"] is False
    assert fit["summary"]["spots_found"] >= 0.8 * fit["summary"]["spots"]
    v = pipeline.validate(serial, model)
    for key in ("relit_rel_rms", "dipole_rel_rms", "global_only_rel_rms", "truth_noise_rel_rms"):
        assert set(v[key]) == {"shadow_edge", "back_light"}
        assert all(np.isfinite(x) and x >= 0 for x in v[key].values())
    assert v["homogeneous"] and "simulator_vs_volpath_rel_rms" in v
    assert (model / v["images"]["shadow_edge"]).is_file()
    moved = tiny_rig()
    moved["laser"]["paths_per_spot"] = 600
    with pytest.raises(BadInput, match=r"\[laser\] differs from the rig of capture"):
        pipeline.fit(serial, tmp_path / "model2", rig=moved)


def test_a_capture_without_simulated_truth_is_not_validated(serial, tmp_path):
    import shutil

    lab = tmp_path / "lab"
    shutil.copytree(serial, lab)
    index = json.loads((lab / "capture.json").read_text())
    del index["calibration"][stages.SIMULATED_TRUTH]
    (lab / "capture.json").write_text(json.dumps(index))
    model = pipeline.fit(lab, tmp_path / "model")
    with pytest.raises(BadInput, match="no simulated truth"):
        pipeline.validate(lab, model)
