"""Rig presets (engine/presets.py, engine/rigs/*/presets.py) without bpy."""

from __future__ import annotations

import pytest

from engine import rigs
from engine.errors import BadInput
from engine.presets import apply_preset, in_group, presets_of
from engine.rigfile import default_rig, validate_rig
from engine.rigs.light_source import presets as ls_presets
from engine.rigs.slanted_edge import presets as se_presets
from engine.rigs.slanted_edge.schema import SCANNER_PRESETS


@pytest.mark.parametrize("kind", rigs.kind_names())
def test_every_preset_names_schema_keys_and_gives_a_valid_rig(kind):
    schema = rigs.get_kind(kind).schema
    presets = presets_of(kind)
    assert presets, kind
    for name, preset in presets.items():
        assert preset.name == name and preset.label and preset.doc and preset.group
        for table, values in preset.values.items():
            assert set(values) <= set(schema[table]), (name, table)
        rig = apply_preset(default_rig(kind), name)
        assert validate_rig(rig) == rig
        for table, values in preset.values.items():
            for key, value in values.items():
                assert rig[table][key] == value


def test_table_6_2_setups():
    rig = ls_presets.apply_preset(default_rig("light_source"), "A")
    assert rig["setup"]["type"] == "A" and rig["setup"]["distance_mm"] == 55.0
    assert (rig["setup"]["width_mm"], rig["setup"]["height_mm"]) == (18.0, 27.0)
    assert rig["filter"] == dict(rig["filter"], basis="bellq", width_mm=10.0)
    b = ls_presets.apply_preset(default_rig("light_source"), "B_bspline49")
    assert b["setup"]["distance_mm"] == 750.0 and b["filter"]["basis"] == "bspline"
    assert [p.name for p in in_group(ls_presets.PRESETS, "setup")] == [
        "A",
        "B_bellq20",
        "B_bellq30",
        "B_bspline49",
    ]


def test_luminaire_presets_cover_the_schema_choices():
    from engine.rigs.light_source.schema import LUMINAIRE_PRESETS

    names = {
        p.name
        for p in ls_presets.PRESETS.values()
        if p.values.get("luminaire", {}).get("source") == "preset"
    }
    assert names == set(LUMINAIRE_PRESETS)
    rig = ls_presets.apply_preset(default_rig("light_source"), "headlight")
    assert rig["luminaire"]["preset"] == "headlight" and rig["luminaire"]["source"] == "preset"


def test_scanner_presets_are_the_schema_table():
    for name, values in SCANNER_PRESETS.items():
        rig = se_presets.apply_preset(default_rig("slanted_edge"), name)
        assert {k: rig["scanner"][k] for k in values} == values
    rig = se_presets.apply_preset(default_rig("slanted_edge"), "edge_80")
    assert rig["target"]["edge_angle_deg"] == 80.0


def test_apply_does_not_change_its_input_and_refuses_unknown_names():
    rig = default_rig("light_source")
    before = repr(rig)
    ls_presets.apply_preset(rig, "A")
    assert repr(rig) == before
    with pytest.raises(BadInput, match="B_bellq30"):
        apply_preset(rig, "C")
