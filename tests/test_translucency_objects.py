"""The translucency rig's objects: one closed, outward-oriented manifold each (the walk needs a
single volume), centred, at the asked size; the duck's beak faces for the opaque paint."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.translucency import objects as O
from engine.rigs.translucency.mesh_prep import check_closed_manifold


@pytest.mark.parametrize("name", sorted(O.BUILDERS))
def test_presets_are_closed_outward_manifolds(name):
    v, f = O.BUILDERS[name](3)
    v = O.normalise(v, 60.0)
    check_closed_manifold(v, f, name)
    assert O.volume(v, f) > 0
    ext = v.max(axis=0) - v.min(axis=0)
    assert abs(ext.max() - 60.0) < 1e-9 and np.allclose(v.max(0) + v.min(0), 0, atol=1e-9)


def test_starfruit_is_concave_and_the_duck_has_a_beak():
    v = O.normalise(O.starfruit(4)[0], 60.0)
    r = np.linalg.norm(v[:, :2], axis=1)[np.abs(v[:, 2]) < 3]
    assert r.max() / r.min() > 1.3  # ridges and grooves
    dv, df = O.duck(4)
    beak = O.duck_beak_faces(dv, df)
    assert 0 < beak.sum() < 0.1 * len(df)


def test_unknown_preset_is_refused():
    with pytest.raises(BadInput, match="preset = 'cow'"):
        O.build_object({"object": {"preset": "cow", "size_mm": 10.0, "subdivisions": 2}})
