"""Run folders (engine/runs.py): choice, resume, inputs/ copies, job command lines. No bpy."""

from __future__ import annotations

import pytest

from engine.errors import BadInput
from engine.rigfile import default_rig, load_rig, save_rig
from engine.runs import choose_run_dir, job_args, parallel_args, prepare_run, slug, write_fit_rig


def _rig(name="My rig: A/B", **scanner):
    rig = default_rig("slanted_edge", name, 7)
    rig["scanner"].update(scanner)
    return rig


def test_slug_keeps_safe_characters():
    assert slug("My rig: A/B") == "My_rig_A_B"
    assert slug("...") == "rig"
    assert len(slug("x" * 100)) == 60


def test_same_rig_resumes_in_its_folder(tmp_path):
    rig, run_dir, warnings = prepare_run(_rig(), tmp_path, tmp_path / "out")
    assert run_dir == tmp_path / "out" / "My_rig_A_B"
    assert load_rig(run_dir / "rig.toml") == rig
    assert warnings == []
    (run_dir / "capture").mkdir()
    again = prepare_run(_rig(), tmp_path, tmp_path / "out")
    assert again[1] == run_dir and (run_dir / "capture").is_dir()


def test_other_rig_of_the_same_name_gets_the_next_folder(tmp_path):
    out = tmp_path / "out"
    first = prepare_run(_rig(), tmp_path, out)[1]
    second = prepare_run(_rig(spp=4), tmp_path, out)[1]
    third = prepare_run(_rig(spp=8), tmp_path, out)[1]
    assert [first.name, second.name, third.name] == ["My_rig_A_B", "My_rig_A_B-2", "My_rig_A_B-3"]
    assert prepare_run(_rig(spp=4), tmp_path, out)[1] == second  # resumes its own folder


def test_broken_rig_file_in_the_way_is_left_alone(tmp_path):
    out = tmp_path / "out"
    (out / "My_rig_A_B").mkdir(parents=True)
    (out / "My_rig_A_B" / "rig.toml").write_text("not toml [")
    assert choose_run_dir(_rig(), out).name == "My_rig_A_B-2"
    assert (out / "My_rig_A_B" / "rig.toml").read_text() == "not toml ["


def test_path_files_are_copied_into_inputs(tmp_path):
    src = tmp_path / "rigs"
    (src / "scans").mkdir(parents=True)
    (src / "scans" / "edge.ply").write_bytes(b"ply 123")
    rig = _rig(mode="file", scan_file="scans/edge.ply")
    staged, run_dir, warnings = prepare_run(rig, src, tmp_path / "out")
    assert staged["scanner"]["scan_file"] == "inputs/edge.ply"
    assert (run_dir / "inputs" / "edge.ply").read_bytes() == b"ply 123"
    assert load_rig(run_dir / "rig.toml")["scanner"]["scan_file"] == "inputs/edge.ply"
    assert warnings == [] and rig["scanner"]["scan_file"] == "scans/edge.ply"  # not changed


def test_missing_file_warns_only_where_the_rig_uses_it(tmp_path):
    # the default scan_file does not exist; physical mode does not read it
    assert prepare_run(_rig(), tmp_path, tmp_path / "out")[2] == []
    warnings = prepare_run(_rig(mode="file"), tmp_path, tmp_path / "out")[2]
    assert len(warnings) == 1 and "scan_file" in warnings[0]


def test_invalid_rig_is_refused(tmp_path):
    with pytest.raises(BadInput, match="spp"):
        prepare_run(_rig(spp=0), tmp_path, tmp_path / "out")


def test_job_args_of_each_verb(tmp_path):
    d = tmp_path
    assert job_args("run", d) == ["run", str(d / "rig.toml"), "--out", str(d)]
    assert job_args("simulate", d) == ["simulate", str(d / "rig.toml"), "--out", str(d / "capture")]
    assert job_args("fit", d, fit_rig=d / "fit.toml") == [
        "fit",
        str(d / "capture"),
        "--out",
        str(d / "model"),
        "--rig",
        str(d / "fit.toml"),
    ]
    assert job_args("validate", d) == ["validate", str(d / "capture"), str(d / "model")]
    with pytest.raises(ValueError):
        job_args("render", d)


def test_parallel_options_only_when_set(tmp_path):
    assert parallel_args() == [] and parallel_args(1, "  ") == []
    assert parallel_args(4, "tcp://host:8786") == [
        "--workers",
        "4",
        "--dask-scheduler",
        "tcp://host:8786",
    ]
    assert job_args("simulate", tmp_path, workers=2)[-2:] == ["--workers", "2"]
    assert job_args("run", tmp_path, dask_scheduler="tcp://h:1")[-2:] == [
        "--dask-scheduler",
        "tcp://h:1",
    ]
    assert "--workers" not in job_args("fit", tmp_path, workers=3)


def test_fit_rig_takes_only_the_fit_tables(tmp_path):
    rig = _rig()
    save_rig(rig, tmp_path / "rig.toml")
    staged = _rig(spp=4)
    staged["analysis"]["estimator"] = "thesis"
    path = write_fit_rig(tmp_path, staged, ("analysis",))
    fit = load_rig(path)
    assert path.name == "fit.toml" and fit["analysis"]["estimator"] == "thesis"
    assert fit["scanner"] == rig["scanner"]
    assert write_fit_rig(tmp_path, staged, ()) == tmp_path / "rig.toml"
