"""Far field, IES LM-63-2002 files and far-field irradiance of the light-source rig.

Geometry: d = 750 mm, M 1.2 × 1.2 m at 100 × 100 pixels (the full setup-B screen, coarse pixels
so that the synthesis is fast), 7 × 7 views of a 30 mm filter, a Lambertian disk (r = 10 mm,
30 mm behind S, L0 = 1000 W/m²/sr) whose far field is ``I(θ) = L0 π r² cos θ``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.light_source import bases as B
from engine.rigs.light_source import farfield as FF
from engine.rigs.light_source import profiles as P
from engine.rigs.light_source import reconstruction as R
from engine.rigs.light_source import synthetic as S

PLANE = R.MeasurementPlane.centred(750.0, (1200.0, 1200.0), (100, 100))
DISK = S.LambertianDisk(10.0, 30.0, 1000.0)


@pytest.fixture(scope="module")
def fields():
    out = {}
    for kind in P.KINDS:
        grid = B.make_grid(kind, 30.0, (7, 7))
        raw = DISK.measure(grid, PLANE, radial=8, angular=32)
        lf = R.LightField.from_measurements(grid, PLANE, raw)
        out[kind] = (lf, FF.far_field(lf))
    return out


# measured |I/I_true − 1| for γ ≤ 15°: bellq 1.9e-3, bspline 2.8e-3 (the padding's weight
# error at the axis). Beyond ≈ 20° the disk's light crosses S outside the 7 × 7 grid.
@pytest.mark.parametrize("kind,tol", [("bellq", 3e-3), ("bspline", 4e-3)])
def test_lambertian_disk_far_field_is_cosine(fields, kind, tol):
    lf, ff = fields[kind]
    gamma = np.arange(0.0, 16.0, 2.5)
    for c in (0.0, 45.0, 90.0, 200.0):
        i = FF.intensity(lf, gamma, np.full_like(gamma, c))
        assert np.max(np.abs(i / DISK.intensity(np.radians(gamma)) - 1)) < tol, c
        assert np.max(np.abs(i / i[0] - np.cos(np.radians(gamma)))) < tol


def test_far_field_carries_the_total_power(fields):
    """∫ I dω over the measured directions = the power of eq. 6.9 (dω = cos³θ dt_x dt_y)."""
    for lf, ff in fields.values():
        cos3 = (1 + ff.tx[:, None] ** 2 + ff.ty[None, :] ** 2) ** -1.5
        p = np.sum(ff.values * cos3) * (ff.tx[1] - ff.tx[0]) * (ff.ty[1] - ff.ty[0])
        assert p == pytest.approx(lf.total_power(), rel=1e-9)


def test_interpolated_far_field_matches_the_exact_kernel(fields):
    lf, ff = fields["bellq"]
    rng = np.random.default_rng(1)
    t = rng.uniform(-0.35, 0.35, (200, 2))  # within γ ≈ 26°
    exact = np.array([FF.intensity_tangent_grid(lf, [a], [b])[0, 0] for a, b in t])
    got = ff(np.c_[t, np.ones(200)])
    # bilinear interpolation on a half-pixel tangent grid (measured 1.1e-3)
    assert np.max(np.abs(got / exact - 1)) < 2e-3
    assert ff(np.array([[0.0, 0.0, -1.0], [5.0, 0.0, 1.0]])).tolist() == [0.0, 0.0]


def test_ies_angle_convention():
    d = FF.ies_angles_to_direction(np.array([0, 90, 90, 90, 180.0]), np.array([0, 0, 90, 270, 0]))
    assert np.allclose(d, [[0, 0, 1], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1]], atol=1e-15)
    rng = np.random.default_rng(2)
    w = rng.normal(size=(500, 3))
    g, c = FF.direction_to_ies_angles(w)
    assert np.all((0 <= c) & (c < 360)) and np.all((0 <= g) & (g <= 180))
    back = FF.ies_angles_to_direction(g, c)
    assert np.allclose(back, w / np.linalg.norm(w, axis=1, keepdims=True), atol=1e-12)


def test_ies_write_read_round_trip(fields, tmp_path):
    lf, _ = fields["bspline"]
    ies = FF.far_field_ies(lf, vertical_step=2.5, horizontal_step=15.0)
    ies.multiplier = 2.0
    ies.candela = ies.candela / 2.0
    path = FF.write_ies(tmp_path / "lf.ies", ies)
    text = path.read_text()
    lines = text.splitlines()
    assert lines[0] == "IESNA:LM-63-2002" and "TILT=NONE" in lines
    assert max(len(ln) for ln in lines) <= 132
    t = lines.index("TILT=NONE")
    head = lines[t + 1].split()
    assert len(head) == 10 and head[3:7] == ["73", "25", "1", "2"]  # n_v, n_h, type C, metres
    back = FF.read_ies(path)
    assert np.array_equal(back.vertical_angles, ies.vertical_angles)
    assert np.array_equal(back.horizontal_angles, ies.horizontal_angles)
    assert back.multiplier == 2.0 and back.keywords["MANUFAC"] == "Acquisition Lab"
    assert np.allclose(back.values(), ies.values(), rtol=1e-9, atol=1e-15)  # 10 digits
    assert back.values()[0, 0] == pytest.approx(DISK.intensity(0.0), rel=4e-3)
    # interpolation of the file reproduces the intensity between its angles
    g, c = np.array([3.7, 11.2]), np.array([33.0, 301.0])
    assert np.allclose(back(g, c), FF.intensity(lf, g, c), rtol=3e-3)
    lm = FF.far_field_ies(lf, 5.0, 30.0, efficacy=683.0)
    assert lm.values()[0, 0] == pytest.approx(683.0 * ies.values()[0, 0], rel=1e-3)


def test_read_axially_symmetric_1995_style_file(tmp_path):
    p = tmp_path / "sym.ies"
    p.write_text(
        "IESNA91\n[TEST] hand written\nTILT=NONE\n1 1000 1.5 4 1 1 2 0 0 0\n1 1 10\n"
        "0 30 60 90\n0\n100, 80, 40, 0\n"
    )
    d = FF.read_ies(p)
    assert d.candela.shape == (1, 4) and d.lumens_per_lamp == 1000
    assert d(45.0, 123.0) == pytest.approx(1.5 * 60.0)  # symmetric in C, linear in γ
    assert d(120.0, 0.0) == 0.0
    bad = tmp_path / "tilt.ies"
    bad.write_text("IESNA:LM-63-2002\nTILT=INCLUDE\n")  # the tilt block is missing
    with pytest.raises(BadInput, match="line 3: the file ends before lamp-to-luminaire"):
        FF.read_ies(bad)


def test_far_field_irradiance(fields, tmp_path):
    """Point-source approximation: at the luminaire's centre it matches the near field to the
    disk's own r²/H² (1e-4) plus the far-field error; at the centre of S it is off by
    (1 + depth/z)², the reason for the far-field distance rule."""
    lf, ff = fields["bellq"]
    ies = FF.read_ies(FF.write_ies(tmp_path / "x.ies", FF.far_field_ies(lf, 1.0, 5.0)))
    for z in (750.0, 3000.0):
        pts = np.array([[0.0, 0.0, z], [0.2 * z, 0.1 * z, z]])
        ref = DISK.irradiance(pts[:, 0], pts[:, 1], z)
        near_centre = FF.far_field_irradiance(ff, pts, centre=(0.0, 0.0, -30.0))
        assert np.max(np.abs(near_centre / ref - 1)) < 2e-3
        from_file = FF.far_field_irradiance(ies, pts, centre=(0.0, 0.0, -30.0))
        assert np.max(np.abs(from_file / ref - 1)) < 3e-3
        at_s = FF.far_field_irradiance(ff, pts)
        assert at_s[0] / ref[0] == pytest.approx((1 + 30.0 / z) ** 2, rel=2e-3)
    tilted = FF.far_field_irradiance(
        ff, np.array([[0.0, 0.0, 3000.0]]), normals=np.array([0.0, math.sin(0.5), -math.cos(0.5)])
    )
    assert tilted[0] == pytest.approx(
        FF.far_field_irradiance(ff, np.array([[0.0, 0.0, 3000.0]]))[0] * math.cos(0.5), rel=1e-12
    )
