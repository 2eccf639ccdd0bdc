"""``Field.active_when`` and ``field_active`` (engine/rigfile.py), and the schemas' conditions."""

from __future__ import annotations

import pytest

from engine import rigs
from engine.rigfile import Field, default_rig, field_active


def test_field_without_conditions_is_always_active():
    assert field_active(Field("float", 1.0), {})


def test_every_condition_must_hold():
    f = Field("int", 1, active_when=(("a.mode", ("x", "y")), ("b.on", (True,))))
    assert field_active(f, {"a": {"mode": "y"}, "b": {"on": True}})
    assert not field_active(f, {"a": {"mode": "z"}, "b": {"on": True}})
    assert not field_active(f, {"a": {"mode": "x"}, "b": {"on": False}})
    assert field_active(f, {"a": {"mode": "x"}})  # a partial rig: unknown counts as met


@pytest.mark.parametrize("kind", rigs.kind_names())
def test_schema_conditions_name_existing_keys_and_values(kind):
    schema = rigs.get_kind(kind).schema
    for section, fields in schema.items():
        for key, f in fields.items():
            for path, allowed in f.active_when or ():
                table, _, name = path.partition(".")
                target = schema[table][name]
                assert isinstance(allowed, tuple) and allowed, (section, key)
                if target.choices is not None:
                    assert set(allowed) <= set(target.choices), (section, key, path)


def test_slanted_edge_modes():
    fields = rigs.get_kind("slanted_edge").schema
    rig = default_rig("slanted_edge")
    rig["scanner"]["mode"] = "known_answer"
    assert field_active(fields["scanner"]["grid_cols"], rig)
    assert not field_active(fields["scanner"]["scan_file"], rig)
    assert not field_active(fields["scanner"]["spp"], rig)
    assert field_active(fields["known_answer"]["psf_sigma_mm"], rig)
    rig["series"]["type"] = "repeatability"
    assert field_active(fields["series"]["scans"], rig)
    assert not field_active(fields["series"]["values"], rig)
