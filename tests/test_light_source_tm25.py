"""IES TM-25 ray files (engine/rigs/light_source/tm25.py): untidy files written byte by byte
here to the layout of the module doc (not by our writer), the errors, the round trip, the far
field, the smoothed ray source, the CLI, the model export and the ray file as a luminaire."""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.light_source import tm25
from tests.conftest import ROOT, run_cli

NAN_LE = b"\x00\x00\xc0\x7f"
NAN_SWAPPED = b"\x7f\x80\x00\x01"  # one vendor's reversed-byte NaN


def _f32(x: float) -> bytes:
    return struct.pack("<f", x)


def _text32(s: str, size: int = 4000) -> bytes:
    b = s.encode("utf-32-le")
    return b + b"\0" * (size - len(b))


def _text16(s: str, size: int = 4000) -> bytes:
    b = s.encode("utf-16-le")
    return b + b"\0" * (size - len(b))


def _file(
    *,
    version=2013,
    method=-1,
    phi_v=NAN_SWAPPED,
    phi=_f32(0.5),
    n_rays=3,
    date=b"2013-09-04 08:30:29",
    spec_id=0,
    lam=NAN_LE,
    lam_min=NAN_LE,
    lam_max=NAN_LE,
    spectra=(),
    column_names=(),
    text="",
    flags=(1, 1, 1, 0, 0, 0, 0, 0),
    strings=None,
    rows=b"",
    magic=b"TM25",
):
    """A TM-25 file assembled field by field (module doc's table)."""
    h = magic + struct.pack("<ii", version, method) + phi_v + phi + struct.pack("<Q", n_rays)
    h += date.ljust(28, b"\0") + struct.pack("<ii", 0, spec_id) + lam + lam_min + lam_max
    text_b = text.encode("utf-32-le")
    h += struct.pack("<iii", len(spectra), len(column_names), len(text_b))
    h += b"\0" * 168
    assert len(h) == 256
    h += struct.pack("<8i", *flags)
    strings = strings or [_text32("")] * 9
    h += b"".join(strings)
    assert len(h) == 36288
    block = b""
    for w, v in spectra:
        block += struct.pack("<i", len(w)) + b"".join(
            _f32(a) + _f32(b) for a, b in zip(w, v, strict=True)
        )
    block += b"\0" * (-len(block) % 32)
    h += block
    for name in column_names:
        h += _text32(name, 512)
    return h + text_b + rows


def _rows(*records) -> bytes:
    return b"".join(struct.pack(f"<{len(r)}f", *r) for r in records)


def _write(tmp_path, data: bytes, name="f.ray"):
    p = tmp_path / name
    p.write_bytes(data)
    return p


# ---------------------------------------------------------------------------------------------
# untidy files by hand


def test_shared_spectrum_odd_strings_extra_column_and_text_block(tmp_path):
    """Identifier 3 (one shared table, 3 points: 28 bytes + 4 padding), a UTF-32 name with
    non-ASCII, a UTF-16 manufacturer (the reader falls back), one additional column, a text
    block, the reversed-byte NaN, creation method −1, unnormalised directions."""
    strings = [_text32("LED Ø3 “warm” 😀"), _text16("Lümileds-ish"), *[_text32("")] * 7]
    rows = _rows(
        (0.1, -0.2, 0.0, 0.0, 0.0, 2.0, 0.25, 7.0),
        (1.5, 0.5, -0.1, 3.0, 0.0, 4.0, 0.125, 8.0),
        (-1.0, 1.0, 0.0, 0.0, 1e-3, 1.0, 0.125, 9.0),
    )
    data = _file(
        spec_id=3,
        spectra=[((450.0, 550.0, 650.0), (10.0, 100.0, 40.0))],
        lam_min=_f32(450.0),
        lam_max=_f32(650.0),
        column_names=["phase"],
        text="measured at 25 °C",
        strings=strings,
        rows=rows,
    )
    r = tm25.read_tm25(_write(tmp_path, data))
    h = r.header
    assert (h.version, h.creation_method, h.n_rays, h.spectral_id) == (2013, -1, 3, 3)
    assert h.luminous_flux_lm is None  # the swapped NaN is "unknown", not 2.4e-38 lm
    assert h.radiant_flux_w == pytest.approx(0.5)
    assert h.date == "2013-09-04 08:30:29"
    assert h.description["name"] == "LED Ø3 “warm” 😀"
    assert h.description["manufacturer"] == "Lümileds-ish"
    assert h.text_encoding == "utf-16-le+utf-32-le"
    assert h.additional_text == "measured at 25 °C"
    assert h.column_names == ["phase"]
    assert h.ray_start == 36288 + 32 + 512 + len("measured at 25 °C") * 4
    w, v = h.spectra[0]
    assert w.tolist() == [450.0, 550.0, 650.0] and v.tolist() == [10.0, 100.0, 40.0]
    assert r.flux_unit == "W" and r.total_flux == pytest.approx(0.5)
    np.testing.assert_allclose(r.directions[1], [0.6, 0.0, 0.8], rtol=1e-6)
    assert r.columns["extra:phase"].tolist() == [7.0, 8.0, 9.0]
    s = tm25.summary(r)
    assert s["n_rays"] == 3 and s["flux_unit"] == "W"
    assert s["bounding_box_mm"]["min_mm"] == pytest.approx([-1.0, -0.2, -0.1])


def test_per_ray_wavelength_luminous_flux_and_tm25_13_stokes(tmp_path):
    """Identifier 2, version 2020, the radiant, wavelength, luminous flux and Stokes flags with
    only S1 S2 S3 (a TM-25-13 writer without the ellipse axis: the size decides)."""
    rows = _rows(
        (0, 0, 0, 0, 0, 1, 0.01, 450.0, 2.0, 0.1, 0.0, 0.0),
        (0, 0, 0, 0, 1, 1, 0.02, 600.0, 9.0, 0.0, 0.2, 0.0),
    )
    data = _file(
        version=2020,
        phi_v=_f32(11.0),
        phi=_f32(0.03),
        n_rays=2,
        spec_id=2,
        lam_min=_f32(450.0),
        lam_max=_f32(600.0),
        flags=(1, 1, 1, 1, 1, 1, 0, 0),
        rows=rows,
    )
    r = tm25.read_tm25(_write(tmp_path, data))
    assert r.header.stokes_columns == 3
    assert r.columns["wavelength"].tolist() == [450.0, 600.0]
    assert r.columns["luminous_flux"].tolist() == [2.0, 9.0]
    assert r.columns["s2"][1] == pytest.approx(0.2)
    assert r.flux_unit == "W" and r.total_flux == pytest.approx(0.03)  # radiant wins
    assert r.header.luminous_flux_lm == 11.0


def test_luminous_only_spectrum_index_as_int_or_float(tmp_path):
    """Identifier 4: two tables, the index column as int32 (vendors) or float32 (the C++
    reference); a photometric file: flux in lm."""
    spectra = [((400.0, 500.0), (1.0, 2.0)), ((500.0, 700.0), (3.0, 1.0))]
    for as_int in (True, False):
        idx = [struct.pack("<i", 2), struct.pack("<i", 1)] if as_int else [_f32(2), _f32(1)]
        rows = b"".join(
            struct.pack("<7f", 0, 0, 0, 0, 0, 1, f) + i
            for f, i in zip((3.0, 4.0), idx, strict=True)
        )
        data = _file(
            phi=NAN_LE,
            phi_v=_f32(7.0),
            n_rays=2,
            spec_id=4,
            spectra=spectra,
            flags=(1, 1, 1, 0, 0, 0, 0, 1),
            rows=rows,
        )
        # identifier 4 needs the radiant flux per the reference; here: radiant flag 1 as well
        r = tm25.read_tm25(_write(tmp_path, data))
        assert r.columns["spectrum_index"].tolist() == [2, 1]
    lum = _file(
        phi=NAN_LE,
        phi_v=_f32(7.0),
        n_rays=1,
        flags=(1, 1, 0, 0, 1, 0, 0, 0),
        rows=_rows((0, 0, 0, 0, 0, 1, 7.0)),
    )
    r = tm25.read_tm25(_write(tmp_path, lum, "lm.ray"))
    assert r.flux_unit == "lm" and r.total_flux == 7.0 and r.header.radiant_flux_w is None


# ---------------------------------------------------------------------------------------------
# bad files: one BadInput naming the file and the field


def _bad(tmp_path, data, *needles):
    p = _write(tmp_path, data, "bad.ray")
    with pytest.raises(BadInput) as exc:
        tm25.read_tm25(p)
    msg = str(exc.value)
    assert str(p) in msg
    for n in needles:
        assert n in msg, msg
    return msg


def test_truncated_file_in_the_rays_and_in_the_header(tmp_path):
    good = _file(rows=_rows(*[(0, 0, 0, 0, 0, 1, 1.0)] * 3))
    _bad(tmp_path, good[:-10], "truncated", "number of rays", "3")
    _bad(tmp_path, good[:20000], "truncated", "description block")


def test_header_ray_count_disagrees_with_size(tmp_path):
    data = _file(n_rays=2, rows=_rows(*[(0, 0, 0, 0, 0, 1, 1.0)] * 3))
    _bad(tmp_path, data, "number of rays (byte 20) = 2", "disagrees with the file size")


def test_unsupported_column_flags_and_identifier(tmp_path):
    rows = _rows((0, 0, 0, 0, 0, 1, 1.0))
    _bad(tmp_path, _file(n_rays=1, flags=(0, 1, 1, 0, 0, 0, 0, 0), rows=rows), "'position' = 0")
    _bad(tmp_path, _file(n_rays=1, flags=(1, 1, 2, 0, 0, 0, 0, 0), rows=rows), "= 2", "0 or 1")
    _bad(tmp_path, _file(n_rays=1, flags=(1, 1, 0, 0, 0, 0, 0, 0), rows=rows), "no flux")
    _bad(tmp_path, _file(n_rays=1, spec_id=7, rows=rows), "spectral data identifier", "= 7")
    _bad(tmp_path, _file(n_rays=1, magic=b"TM52", rows=rows), "file identifier")
    _bad(tmp_path, _file(n_rays=1, version=2019, rows=rows), "version", "2019")


def test_negative_flux_and_nan_refused_with_the_ray(tmp_path):
    rows = _rows((0, 0, 0, 0, 0, 1, 1.0), (0, 0, 0, 0, 0, 1, -1.0))
    _bad(tmp_path, _file(n_rays=2, rows=rows), "ray 1", "radiant_flux", "no negative flux")
    rows = _rows((0, 0, float("nan"), 0, 0, 1, 1.0))
    _bad(tmp_path, _file(n_rays=1, rows=rows), "ray 0", "'z'", "finite")


def test_cli_bad_file_exit_2_without_traceback(tmp_path):
    p = _write(tmp_path, _file(n_rays=5, rows=_rows((0, 0, 0, 0, 0, 1, 1.0))), "short.ray")
    res = run_cli("tm25", str(p), "--json")
    assert res.returncode == 2, res.stderr
    assert "truncated" in res.stderr and "Traceback" not in res.stderr


# ---------------------------------------------------------------------------------------------
# our writer: round trip, far field


def _lambertian(n, rng):
    r1, r2 = rng.random(n), rng.random(n)
    st = np.sqrt(r1)
    d = np.stack([st * np.cos(2 * np.pi * r2), st * np.sin(2 * np.pi * r2), np.sqrt(1 - r1)], 1)
    p = np.concatenate([rng.uniform(-2, 2, (n, 2)), np.zeros((n, 1))], 1)
    return p, d


def test_written_file_reads_back_bit_for_bit(tmp_path):
    rng = np.random.default_rng(4)
    p, d = _lambertian(2000, rng)
    f = rng.random(2000)
    wl = rng.uniform(400, 700, 2000)
    path = tm25.write_tm25(
        tmp_path / "w.ray", p, d, f, wavelengths=wl, description={"name": "x ✓", "camera": "c"}
    )
    r = tm25.read_tm25(path)
    for got, want in ((r.positions, p), (r.directions, d), (r.flux, f)):
        assert np.array_equal(got, want.astype(np.float32).astype(np.float64))
    assert np.array_equal(r.columns["wavelength"], wl.astype(np.float32))
    assert r.header.spectral_id == 2 and r.header.description["camera"] == "c"
    assert r.header.radiant_flux_w == pytest.approx(f.sum(), rel=1e-6)
    # and writing what we read gives the same bytes
    again = tm25.tm25_bytes(
        r.positions,
        r.directions,
        r.flux,
        wavelengths=r.columns["wavelength"],
        description=r.header.description,
        date=r.header.date,
    )
    assert again == path.read_bytes()


def test_far_field_of_lambertian_rays_is_phi_over_pi(tmp_path):
    """Cosine-distributed rays of total flux Φ: I(γ) = Φ cos γ/π. The cap (γ < 5°) holds
    sin²5° = 0.76 % of 400 000 rays (3 046): its Poisson error is 1.8 %; bar 4σ = 7 %."""
    rng = np.random.default_rng(8)
    p, d = _lambertian(400_000, rng)
    ff = tm25.far_field_intensity(d, np.full(len(d), 2.0 / len(d)))
    cap_mean_cos = (1 + math.cos(math.radians(5))) / 2
    assert ff["intensity"][0, 0] == pytest.approx(2.0 / math.pi * cap_mean_cos, rel=0.07)
    ring = ff["intensity"][12].mean()  # 60-65°: 24 bins together
    assert ring == pytest.approx(2.0 / math.pi * math.cos(math.radians(62.5)), rel=0.05)
    assert ff["intensity"][20:].max() == 0.0  # nothing backwards


def test_cli_json_and_plot(tmp_path):
    rng = np.random.default_rng(2)
    p, d = _lambertian(5000, rng)
    path = tm25.write_tm25(tmp_path / "c.ray", p, d, np.full(5000, 1e-4), flux_unit="lm")
    res = run_cli("tm25", str(path), "--json", "--plot", str(tmp_path / "c.png"))
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["n_rays"] == 5000 and out["flux_unit"] == "lm"
    assert out["total_flux"] == pytest.approx(0.5, rel=1e-5)
    assert out["far_field_peak_intensity_unit"] == "cd"
    assert out["header"]["flags"]["luminous_flux"] is True
    assert out["bounding_box_mm"]["max_mm"][2] == 0.0
    assert (tmp_path / "c.png").stat().st_size > 10_000


# ---------------------------------------------------------------------------------------------
# the smoothed source


def test_ray_source_kernel_widths_and_power():
    """One ray along +z: the photons' spread across it is σ_p in x and y and σ_d in angle."""
    h = tm25.TM25Header(flags={"radiant_flux": True})
    cols = {
        k: np.array([v])
        for k, v in zip(("x", "y", "z", "kx", "ky", "kz"), (1, 2, 3, 0, 0, 1), strict=True)
    }
    cols["radiant_flux"] = np.array([5.0])
    src = tm25.RaySource(tm25.RaySet(h, cols), (10, 0, -5), 2.0, 0.3, 0.01)
    o, d, w = src.emit(np.random.default_rng(1), 200_000, 200_000)
    # 200 000 normals: the standard error of a standard deviation is 1/√(2n) = 0.16 %
    assert np.std(o[:, 0]) == pytest.approx(0.3, rel=0.01)
    assert np.std(o[:, 1]) == pytest.approx(0.3, rel=0.01)
    assert np.mean(o, axis=0) == pytest.approx([11, 2, -2], abs=0.005)
    assert np.std(d[:, 0] / d[:, 2]) == pytest.approx(0.01, rel=0.01)
    assert w.sum(axis=0) == pytest.approx([2.0] * 3)


def test_auto_kernel_is_scotts_rule():
    rng = np.random.default_rng(3)
    p, d = _lambertian(10_000, rng)
    h = tm25.TM25Header(flags={"radiant_flux": True})
    cols = dict(zip(("x", "y", "z", "kx", "ky", "kz"), (*p.T, *d.T), strict=True))
    cols["radiant_flux"] = np.ones(10_000)
    kp, kd = tm25.auto_kernels(tm25.RaySet(h, cols))
    f = 10_000 ** (-1 / 8)
    # uniform on [−2, 2]: σ = 4/√12; Lambertian: var kx = E[sin²θ cos²φ] = 1/4
    assert kp == pytest.approx(f * 4 / math.sqrt(12), rel=0.02)
    assert kd == pytest.approx(f * 0.5, rel=0.02)


# ---------------------------------------------------------------------------------------------
# the rig: ray file → model (binning), model → ray file (export)


def _tiny_rig(ray_file: str) -> dict:
    from engine.rigfile import validate_rig

    return validate_rig(
        {
            "schema": 1,
            "kind": "light_source",
            "name": "tiny ray-file rig",
            "seed": 5,
            "luminaire": {"source": "ray_file", "ray_file": ray_file, "distance_mm": 5.0},
            "setup": {"type": "B", "distance_mm": 750.0, "width_mm": 1200.0, "height_mm": 1200.0},
            "filter": {"views_u": 5, "views_v": 5, "resolution": 32, "width_mm": 30.0},
            "validation": {"distances_mm": [750.0]},
        },
        root=ROOT / "scenes",
    )


LED = "data/led_flashlight_30k.ray"


def test_scene_ray_file_is_a_valid_tm25_file():
    r = tm25.read_tm25(ROOT / "scenes" / LED)
    assert r.n_rays == 30_000 and r.total_flux == pytest.approx(1.0, rel=1e-5)
    assert r.header.spectral_id == 1 and r.header.single_wavelength_nm == 555.0
    assert (ROOT / "scenes" / LED).stat().st_size < 1_000_000


def test_ray_file_luminaire_loads_and_scales(tmp_path):
    from engine.rigs.light_source import luminaires, stages

    rig = _tiny_rig(LED)
    lum = stages.load_rig_luminaire(rig, ROOT / "scenes")
    assert lum["ray_file"]["power_w"] == 1.0  # scaled to luminaire.power_w
    assert luminaires.emitted_power(lum) == pytest.approx([1.0] * 3)
    assert luminaires.luminaire_diameter_mm(lum) == pytest.approx(20.0, abs=0.1)
    rig2 = {**rig, "simulation": {**rig["simulation"], "reference_spp": 4}}
    assert any("reference_spp" in p for p in stages.check_rig(rig2))


def test_binned_model_and_export_round_trip(tmp_path):
    """The scene's ray file binned into a 5 × 5 grid (32² M) gives a model; that model written
    as a TM-25 file reads back and its far field matches the model's."""
    rig = _tiny_rig(LED)
    model = tmp_path / "model"
    res = tm25.ray_file_to_model(ROOT / "scenes" / LED, rig, model)
    assert res["ray_file_rays_binned"] == 30_000
    # the model holds what crossed the board's hole and reached M: most of the 1 W
    assert 0.5 < res["total_power_w"][0] < 1.0
    out = tmp_path / "model.ray"
    run = run_cli("tm25", "--from-model", str(model), "--rays", "200000", str(out), "--json")
    assert run.returncode == 0, run.stderr
    rep = json.loads(run.stdout)
    back = tm25.read_tm25(out)
    assert back.n_rays == rep["rays"] and back.flux.min() > 0
    assert back.total_flux == pytest.approx(rep["written_power_w"], rel=1e-5)
    # rays start on S: in the luminaire frame z = luminaire distance (5 mm)
    assert back.positions[:, 2] == pytest.approx(5.0, abs=1e-5)
    # measured (seeds 0, 1, 2): negative power removed 0.21-0.27 %, power bias 0.02-0.31 %,
    # far field rel rms 7.4-7.8 % against a noise floor of 5.9 % (200 000 rays; the signed
    # photons themselves: 8.1-8.6 %): ratio 1.26-1.32. Bars: 1 %, 1 %, 1.5 × the noise floor
    assert rep["negative_power_fraction"] < 0.01
    assert abs(rep["power_bias"]) < 0.01
    assert rep["far_field_rel_rms"] < 1.5 * rep["far_field_noise_rel_rms"]
