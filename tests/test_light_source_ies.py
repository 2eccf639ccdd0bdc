"""IES LM-63 files from the real world (engine/rigs/light_source/ies.py, the ``ies`` verb).

The files in ``tests/data/ies/`` are written to the standard's layout by hand (each one a case
real files show: no version line, CRLF/CR, Latin-1/UTF-8, commas, wrapped lines, END and a DOS
end-of-file byte, TILT=INCLUDE/file, types A/B/C, every symmetry, non-uniform grids, feet).
Their flux is known in closed form from the distribution the values were taken from.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, run_cli

from engine.errors import BadInput
from engine.rigs.light_source import ies as IES

DATA = ROOT / "tests" / "data" / "ies"
PI = math.pi

# name: (version, photometric type, flux of the distribution the values were taken from, lm)
CASES = {
    "iso_1986_latin1": ("LM-63-1986", 1, 400 * PI),  # 100 cd everywhere
    "cosine_1991_quadrant_crlf": ("LM-63-1991", 1, 1000 * PI),  # 1000 cos γ, γ ≤ 90
    # 500 cos γ × multiplier 2 × ballast 0.9 × ballast-lamp factor 0.95 (applied before 2002)
    "cosine_1995_factors_commas": ("LM-63-1995", 1, 1000 * PI * 0.9 * 0.95),
    # 1000 cos γ (1 + 0.5 sin γ cos C): the C term integrates to 0
    "bilateral_2002_nonuniform": ("LM-63-2002", 1, 1000 * PI),
    # file generation type 1.1 is not a factor in 2019
    "asymmetric_2019_absolute_utf8": ("LM-63-2019", 1, 1000 * PI),
    "open_circle_0_345_cr": ("LM-63-2002", 1, 400 * PI),  # 200 (1 + 0.5 cos C), γ ≤ 90
    "c90_270_end_eof": ("LM-63-2002", 1, 1000 * PI),  # 1000 cos γ (1 + 0.5 sin γ sin C)
    "tilt_include_1995": ("LM-63-1995", 1, 200 * PI),  # 50 cd, tilt factor 1 at 0°
    "tilt_file": ("LM-63-2002", 1, 200 * PI),
    "type_b_flood_feet": ("LM-63-2002", 2, 1000 * PI),  # 1000 cos H cos V
    "type_a_automotive": ("LM-63-1995", 3, 1000 * PI),  # 1000 cos H cos V
    "downlight_cos2_two_lamps": ("LM-63-2002", 1, 1.5 * 2000 * PI / 3),  # 1.5 × 1000 cos² γ
    "uplight_1995": ("LM-63-1995", 1, 1000 * PI),  # 1000 |cos γ|, γ ≥ 90
}

# Zonal-lumen flux against the closed form, measured on these files: 5° grids 0.05-0.10 %,
# the 10° type A/B grids 0.38 %, the 22.5°-30° uniform tables exact. 0.5 % is the issue's
# agreement goal; the files' values are rounded to 0.01 cd (≤ 0.01 % of the flux).
ZONAL_REL = 5e-3
# The sphere grid (720 × 1440 midpoints in the luminaire frame) against the exact integral of
# the bilinear interpolant: measured ≤ 4e-6 relative on every file (the grid's own error at the
# interpolant's kinks); 2e-5 leaves room and still fails a direction map that disagrees with
# the solid-angle weights (swapping the A/B in-plane weight cos → sin moves it by > 10 %).
SPHERE_REL = 2e-5


@pytest.mark.parametrize("name", sorted(CASES))
def test_untidy_files_parse_and_carry_their_known_flux(name):
    version, ptype, flux = CASES[name]
    d = IES.read_ies(DATA / f"{name}.ies")
    assert d.version == version and d.photometric_type == ptype
    assert IES.zonal_lumens(d) == pytest.approx(flux, rel=ZONAL_REL)
    # the exact integral of the bilinear interpolant differs from the zonal sum by the grid's
    # discretisation only (measured ≤ 0.13 % on 5° grids, 0.13 % on the 10° A/B grids)
    assert IES.bilinear_lumens(d) == pytest.approx(IES.zonal_lumens(d), rel=2e-3)
    if d.rated_lumens is not None:  # every relative file here rates the distribution's flux
        table = IES.zonal_lumens(d) * d.multiplier / d.factor
        assert table == pytest.approx(d.rated_lumens, rel=ZONAL_REL)


@pytest.mark.parametrize(
    "name", ["c90_270_end_eof", "open_circle_0_345_cr", "type_b_flood_feet", "type_a_automotive"]
)
def test_sphere_grid_agrees_with_the_exact_bilinear_integral(name):
    """The direction maps checked against the (p, q) weights, without the table's angles."""
    d = IES.read_ies(DATA / f"{name}.ies")
    assert IES.sphere_lumens(d) == pytest.approx(IES.bilinear_lumens(d), rel=SPHERE_REL)


def test_headers_keywords_encodings_and_units():
    d = IES.read_ies(DATA / "iso_1986_latin1.ies")
    assert d.encoding == "latin-1" and d.keywords == {}
    assert d.header_text[0].startswith("Lampe à incandescence")
    d = IES.read_ies(DATA / "cosine_1991_quadrant_crlf.ies")
    assert d.keywords["LUMINAIRE"].endswith("\ncontinues on a second line as LM-63-1991 allows")
    d = IES.read_ies(DATA / "asymmetric_2019_absolute_utf8.ies")
    assert d.encoding == "utf-8" and d.keywords["MANUFAC"] == "Müller Leuchten GmbH"
    assert d.rated_lumens is None and d.ballast_lamp_factor == 1.0  # 1.1 = generation type
    d = IES.read_ies(DATA / "type_b_flood_feet.ies")
    assert d.dimensions_m() == pytest.approx((1.5 * 0.3048, 2.0 * 0.3048, 0.5 * 0.3048))
    d = IES.read_ies(DATA / "c90_270_end_eof.ies")  # END, 0x1A and the garbage after it
    assert d.candela.shape == (13, 19)


def test_symmetries_and_the_c_plane_convention():
    """C counts counter-clockwise from +x seen from above (nadir +z): C = 90° is −y."""
    d = IES.read_ies(DATA / "asymmetric_2019_absolute_utf8.ies")
    g = 45.0
    s, c = math.sin(math.radians(g)), math.cos(math.radians(g))
    for cc, expect in ((0, 0.5), (90, 0.3), (180, -0.5), (270, -0.3)):
        direction = IES.ies_angles_to_direction(g, cc)
        assert d.intensity(direction) == pytest.approx(1000 * c * (1 + s * expect), abs=0.01)
    assert d.intensity(np.array([0, -s, c])) == pytest.approx(1000 * c * (1 + 0.3 * s), 1e-4)
    # 90-270 file: mirrored about the 90-270 plane, I(C) = I(180 - C)
    d = IES.read_ies(DATA / "c90_270_end_eof.ies")
    for cc in (0.0, 30.0, 300.0):
        assert d(40.0, cc) == pytest.approx(d(40.0, 180.0 - cc), rel=1e-12)
    assert d(40.0, 90.0) > d(40.0, 270.0)  # the file's bright side stays at C = 90
    # 0-345: the gap to 360 is closed by the 0 plane
    d = IES.read_ies(DATA / "open_circle_0_345_cr.ies")
    assert d(30.0, 352.5) == pytest.approx(0.5 * (d(30.0, 345.0) + d(30.0, 0.0)))
    # quadrant file: mirrored twice
    d = IES.read_ies(DATA / "bilateral_2002_nonuniform.ies")
    assert d(50.0, 300.0) == pytest.approx(d(50.0, 60.0), rel=1e-12)


def test_types_a_and_b_are_the_same_cosine_lobe_in_the_luminaire_frame():
    """Type B's 1000 cos H cos V is 1000 z (nadir lobe); type A's is 1000 x (its photometric
    horizontal H = V = 0 lies along +x)."""
    rng = np.random.default_rng(1)
    w = rng.normal(size=(400, 3))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    b = IES.read_ies(DATA / "type_b_flood_feet.ies").intensity(w)
    a = IES.read_ies(DATA / "type_a_automotive.ies").intensity(w)
    # bilinear between 10° samples of a cosine: at most 1000 (1 - cos 5°)² ≈ 1.5 % of the peak
    assert np.max(np.abs(b - 1000 * np.maximum(w[:, 2], 0))) < 16.0
    assert np.max(np.abs(a - 1000 * np.maximum(w[:, 0], 0))) < 16.0
    assert np.all(b[w[:, 2] < 0] == 0) and np.all(a[w[:, 0] < 0] == 0)


def test_tilt_tables_are_applied_at_the_installed_tilt():
    d = IES.read_ies(DATA / "tilt_include_1995.ies", tilt_deg=30.0)
    assert d.tilt.geometry == 1 and d.tilt_factor == pytest.approx(0.95)
    assert IES.zonal_lumens(d) == pytest.approx(0.95 * 200 * PI, rel=1e-9)
    d = IES.read_ies(DATA / "tilt_file.ies", tilt_deg=33.75)  # halfway 22.5 → 45
    assert d.tilt.geometry == 2 and d.tilt_factor == pytest.approx(0.93)
    with pytest.raises(BadInput, match=r"tilt table covers 0\.\.90 deg.*100"):
        _ = IES.read_ies(DATA / "tilt_file.ies", tilt_deg=100.0).tilt_factor


BROKEN = {
    "broken_too_few": r"line 9: the file ends before candela values \(value 5 of 5\): expected "
    "more numbers",
    "broken_not_a_number": r"line 8: candela values \(value 3 of 5\): '8O' is not a number; "
    "expected a number",
    "broken_no_tilt": r"line 8: no TILT= line found: expected TILT=NONE, TILT=INCLUDE",
    "broken_non_increasing": r"line 7: vertical angles: 45 after 45; expected strictly "
    "increasing",
    "broken_missing_tilt_file": r"line 3: TILT=lamp_tilt.tlt: no such tilt file beside the IES "
    "file",
    "broken_photometric_type": r"line 4: photometric type: 4; expected one of 1, 2, 3",
    "broken_horizontal_range": r"line 7: type C horizontal angles 0..120; expected 0 \(one "
    "C-plane\\), 0..90",
    "broken_extra_values": r"line 8: '55' after the last of the 2 x 1 candela values",
}


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_files_name_the_file_the_line_and_what_was_expected(name):
    path = DATA / f"{name}.ies"
    with pytest.raises(BadInput) as err:
        IES.read_ies(path)
    msg = str(err.value)
    assert msg.startswith(str(path) + ": ") and len(err.value.problems) == 1
    assert re.search(BROKEN[name], msg), msg


def test_version_line_that_is_no_version(tmp_path):
    p = tmp_path / "v.ies"
    p.write_text("IESNA:LM-63-2005\nTILT=NONE\n1 1 1 1 1 1 2 0 0 0\n1 1 0\n0\n0\n5\n")
    with pytest.raises(BadInput, match=r"v.ies: line 1: version 'IESNA:LM-63-2005'; expected"):
        IES.read_ies(p)


def test_written_files_round_trip_through_the_reader(tmp_path):
    d = IES.read_ies(DATA / "bilateral_2002_nonuniform.ies")
    back = IES.read_ies(IES.write_ies(tmp_path / "w.ies", d))
    assert np.array_equal(back.candela, d.candela)
    assert IES.zonal_lumens(back) == pytest.approx(IES.zonal_lumens(d), rel=1e-12)


def test_cli_json_and_plot(tmp_path):
    png = tmp_path / "polar.png"
    r = run_cli("ies", str(DATA / "downlight_cos2_two_lamps.ies"), "--json", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["rated_lumens"] == pytest.approx(2 * 1570.8)
    assert out["total_lumens"] == pytest.approx(PI * 1000, rel=ZONAL_REL)
    assert abs(out["flux_vs_rated_percent"]) < 100 * ZONAL_REL
    assert out["units"] == "feet" and out["photometric_type"] == "C"
    assert abs(out["sphere_grid_vs_bilinear_percent"]) < 100 * SPHERE_REL
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    r = run_cli("ies", str(DATA / "broken_non_increasing.ies"), "--json")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "broken_non_increasing.ies: line 7" in r.stderr and not r.stdout.strip()


def test_farfield_keeps_the_reader_importable():
    from engine.rigs.light_source import farfield

    assert farfield.read_ies is IES.read_ies and farfield.IESData is IES.IESData
    assert Path(IES.__file__).name == "ies.py"


def test_point_emitter_photons_carry_the_file_distribution():
    """Photons of ``[luminaire] source = "ies"`` through photon_transport.Photons: total power
    as set, and the power in a cone as the file's interpolant integrates it."""
    from engine.rigs.light_source.luminaires import scale_to_power, validate_luminaire
    from engine.rigs.light_source.photon_transport import Photons

    path = DATA / "asymmetric_2019_absolute_utf8.ies"
    desc = scale_to_power(validate_luminaire(IES.ies_luminaire(path, 2.0)), 3.0)
    photons = Photons(None, desc, np.array([1.0, 2.0, -20.0]))  # no triangles: no Mitsuba
    n = 400_000
    o, d, w = photons.emit(np.random.default_rng(5), n, n)
    assert np.allclose(o, [1.0, 2.0, -20.0])
    # weights I Ω_cell / P_cell have mean 1 and vary only with the bilinear slope inside a
    # cell: measured 4e-5 off at 400k photons
    assert w.sum(axis=0) == pytest.approx([3.0] * 3, rel=1e-3)
    # power within 30° of nadir and on the C = 0 side (x > 0): the exact bilinear integral on a
    # fine sphere grid of the same table, scaled to 3 W
    data = IES.read_ies(path)
    th = (np.arange(600) + 0.5) * (math.pi / 600)
    ph = (np.arange(1200) + 0.5) * (math.pi / 600)
    t, p = np.meshgrid(th, ph, indexing="ij")
    dirs = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)
    sel = (t < math.radians(30)) & (dirs[..., 0] > 0)
    i = data.intensity(dirs) * np.sin(t) * (math.pi / 600) ** 2
    expect = 3.0 * i[sel].sum() / i.sum()
    got = w[(d[:, 2] > math.cos(math.radians(30))) & (d[:, 0] > 0), 0].sum()
    # binomial noise of ~1/7 of the photons: relative σ ≈ sqrt(6/400k) = 0.4 %; 4σ
    assert got == pytest.approx(expect, rel=0.016)
    assert d[:, 2].min() >= -1e-12  # the file is dark above γ = 90°
