"""engine/rigs/light_source/model_reader.py: the importer's view of a model folder. No bpy."""

from __future__ import annotations

import json

import pytest

from engine.errors import BadInput
from engine.rigs.light_source.model_reader import read_light_index

SPOT = {
    "position_mm": [1.0, 2.0, 0.0],
    "cone_half_angle_deg": 20.0,
    "tan_extent": [-0.3, 0.3, -0.3, 0.3],
    "gobo": "gobos/s0.exr",
    "power_w": [1.0, 1.0, 1.0],
}


def _folder(tmp_path, spots, files=None, kind="light_source"):
    (tmp_path / "gobos").mkdir(exist_ok=True)
    (tmp_path / "gobos" / "s0.exr").write_bytes(b"exr")
    index = {"kind": kind, "name": "lamp", "results": {"spots": spots, "files": files or {}}}
    (tmp_path / "model.json").write_text(json.dumps(index))
    return tmp_path


def test_reads_spots_with_absolute_gobo_paths(tmp_path):
    (tmp_path / "far.ies").write_text("IESNA")
    idx = read_light_index(_folder(tmp_path, [SPOT], {"ies": "far.ies"}))
    assert idx.name == "lamp" and len(idx.spots) == 1
    assert idx.spots[0]["gobo_path"] == str((tmp_path / "gobos" / "s0.exr").resolve())
    assert idx.ies_path == (tmp_path / "far.ies").resolve()


def test_missing_ies_is_no_far_field(tmp_path):
    assert read_light_index(_folder(tmp_path, [SPOT], {"ies": "nope.ies"})).ies_path is None


@pytest.mark.parametrize(
    ("spots", "kind", "match"),
    [
        ([SPOT], "slanted_edge", "expected 'light_source'"),
        ([], "light_source", "results.spots"),
        ([{k: v for k, v in SPOT.items() if k != "gobo"}], "light_source", "gobo: missing"),
        ([dict(SPOT, gobo="gobos/none.exr")], "light_source", "does not exist"),
    ],
)
def test_problems_name_the_file_and_the_key(tmp_path, spots, kind, match):
    with pytest.raises(BadInput, match=match) as info:
        read_light_index(_folder(tmp_path, spots, kind=kind))
    assert "model.json" in str(info.value)


def test_no_folder(tmp_path):
    with pytest.raises(BadInput, match="model.json: cannot read"):
        read_light_index(tmp_path / "nothing")
