"""The gonio-BRDF rig file: arrays of material tables, cross-field rules, bad inputs (exit 2)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

from engine.errors import BadInput
from engine.rigfile import dumps_rig, load_rig, loads_rig
from engine.rigs.gonio_brdf import poses, stages

SCENES = sorted((ROOT / "scenes").glob("brdf_*.toml"))


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_scene_files_round_trip_with_their_material_tables(path):
    rig = load_rig(path)
    again = loads_rig(dumps_rig(rig), source=str(path), root=path.parent)
    assert again == rig
    if rig["object"]["preset"] != "chart_only":
        assert rig["object"]["materials"], "a scene with an object has materials"


def _text(materials: str, extra: str = "") -> str:
    return (
        'schema = 1\nkind = "gonio_brdf"\nname = "t"\n\n[object]\npreset = "carafe"\n\n'
        + materials
        + extra
    )


def test_lafortune_lobes_are_nested_tables():
    rig = loads_rig(
        _text(
            '[[object.materials]]\nname = "a"\nregion = "body"\ngloss_model = "lafortune"\n'
            "kd = [0.2, 0.3, 0.4]\n[[object.materials.lobes]]\ncx = [-1.0, -1.0, -1.0]\n"
            "cy = [-1.0, -1.0, -1.0]\ncz = [1.0, 1.0, 1.0]\nn = [10.0, 10.0, 10.0]\n"
            '[[object.materials]]\nname = "b"\nregion = "neck"\n'
        )
    )
    a, b = rig["object"]["materials"]
    assert a["lobes"][0]["n"] == [10.0, 10.0, 10.0] and b["gloss_model"] == "roughplastic"


@pytest.mark.parametrize(
    "materials, extra, expect",
    [
        (
            '[[object.materials]]\nname = "a"\nregion = "body"\nblend_with = "rust"\n',
            "",
            "blend_with = 'rust': expected the name of another material",
        ),
        (
            '[[object.materials]]\nname = "a"\nregion = "body"\ngloss_model = "lafortune"\n'
            "[[object.materials.lobes]]\ncx = [1.0, 2.0]\n",
            "",
            "[object] materials[0] lobes[0] cx = [1.0, 2.0]",
        ),
        (
            '[[object.materials]]\nname = "a"\nregion = "body"\nroughness = 7.0\n',
            "",
            "[object] materials[0] roughness = 7.0",
        ),
        ('[[object.materials]]\nname = "a"\n', "", "at least one material must cover a region"),
        (
            '[[object.materials]]\nname = "a"\nregion = "body"\n',
            '\n[fit]\nhdr_method = "robertson"\ncharacterisation = "icc"\n',
            "hdr_method = 'robertson'",
        ),
        (
            '[[object.materials]]\nname = "a"\nregion = "body"\n',
            "\n[views]\ncount = 4\nholdout = 4\n",
            "[views] holdout = 4: must be below count = 4",
        ),
        (
            '[[object.materials]]\nname = "a"\nregion = "body"\n',
            '\n[chart]\npatches = ["dark skin", "blue sky"]\n',
            "22 of 24 patches missing",
        ),
    ],
)
def test_bad_rig_files_name_the_key(materials, extra, expect):
    with pytest.raises(BadInput) as err:
        loads_rig(_text(materials, extra), source="bad.toml")
    assert expect in str(err.value), str(err.value)


def test_check_rig_exits_2_with_the_file_and_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(_text('[[object.materials]]\nname = "a"\nregion = "body"\nblend_with = "x"\n'))
    proc = subprocess.run(
        [sys.executable, "-m", "engine", "check-rig", str(bad)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "bad.toml" in proc.stderr and "blend_with" in proc.stderr


def test_views_cover_retro_side_and_forward_configurations():
    rig = load_rig(ROOT / "scenes" / "brdf_bird.toml")
    views = poses.views(rig)
    assert len(views) == rig["views"]["count"] and views[-1]["holdout"]
    angles = []
    for v in views:
        cam = np.asarray(v["camera"]["position_mm"])
        light = np.asarray(v["light_mm"])
        cos = cam @ light / np.linalg.norm(cam) / np.linalg.norm(light)
        angles.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    # the angle between camera and light seen from the object: from near-retro to wide
    # (both above the horizon: at most 180° − the two elevations, ~150° here)
    assert min(angles) < 30 and max(angles) > 100
    again = poses.views(rig)
    assert again == views  # seeded by the rig only


def test_sizes_shrink_the_rig():
    rig = load_rig(ROOT / "scenes" / "brdf_bird.toml")
    small = stages.resize(rig, "test")
    assert small["views"]["count"] <= 12 and small["camera"]["width_px"] <= 96
    assert stages.resize(rig, "full") == rig


def test_materials_for_the_simulator_carry_their_blend_partner():
    rig = load_rig(ROOT / "scenes" / "brdf_bust.toml")
    sim = stages.sim_rig(rig)
    (bronze,) = sim["materials"]
    assert bronze["second"]["name"] == "patina" and bronze["weight_texture"] == "vertex_weight"


def test_calibration_chart_boxes_lie_inside_the_image():
    rig = stages.resize(load_rig(ROOT / "scenes" / "brdf_chart.toml"), "test")
    calib = stages.calibration(rig)
    chart = calib["chart"]
    w, h = chart["camera"]["width_px"], chart["camera"]["height_px"]
    for r0, r1, c0, c1 in chart["patch_boxes_px"]:
        assert 0 <= r0 < r1 <= h and 0 <= c0 < c1 <= w
    assert len(chart["patch_names"]) == 24 and Path(calib["chart"]["chart"]) is not None
