"""engine/rigs/gonio_brdf/spectra.py: the grid, integration, tables, CSV reflectances."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.gonio_brdf import colour_chart, spectra

colour = pytest.importorskip("colour")
pytestmark = pytest.mark.filterwarnings("ignore::colour.utilities.ColourRuntimeWarning")

WL = spectra.WAVELENGTHS_NM


def test_grid():
    assert WL.shape == (71,) and WL[0] == 380 and WL[-1] == 730 and np.all(np.diff(WL) == 5)


def test_integrate_is_exact_for_products_of_interpolants():
    rng = np.random.default_rng(1)
    a, b, c = rng.random((3, 71))
    fine = np.linspace(380, 730, 350001)
    ref = np.trapz(np.interp(fine, WL, a) * np.interp(fine, WL, b) * np.interp(fine, WL, c), fine)
    assert spectra.integrate(a, b, c) == pytest.approx(ref, rel=1e-9)
    # the 1 nm trapezoid of the interfaces doc agrees to < 1e-4 (measured 8.5e-5)
    d = spectra.d50()
    xyz = spectra.integrate(spectra.reflectance("colourchecker:red"), d, spectra.cmfs())
    tr = spectra.integrate_trapezoid_1nm(
        spectra.reflectance("colourchecker:red"), d, spectra.cmfs()
    )
    assert np.max(np.abs(tr / xyz - 1)) < 1e-4
    # broadcasting: (24, 1, 71) × (3, 71) → (24, 3)
    assert spectra.integrate(rng.random((24, 1, 71)), spectra.cmfs()).shape == (24, 3)


def test_normalisations():
    ybar = spectra.cmfs()[1]
    for s in (spectra.d50(), spectra.light_spd("hmi"), spectra.light_spd("A")):
        assert spectra.integrate(s, ybar) == pytest.approx(1.0, rel=1e-12)


def test_hmi_is_daylight_5600k():
    xyz = spectra.integrate(spectra.light_spd("hmi"), spectra.cmfs())
    xy = xyz[:2] / xyz.sum()
    cct = colour.xy_to_CCT(xy, method="Hernandez 1999")
    # measured: 5597.2 K (Hernandez 1999 from xy of the 380-730 nm grid)
    assert abs(cct - 5600) < 15, cct
    with pytest.raises(BadInput, match="allowed"):
        spectra.light_spd("sodium")


def test_chart_xyz_against_colour_sd_to_xyz():
    """BabelColor patches under D50 vs colour.sd_to_XYZ (ASTM E308, 1 nm CMFs)."""
    d50_sd = colour.SDS_ILLUMINANTS["D50"]
    cmfs = colour.MSDS_CMFS[spectra.OBSERVER]
    names = colour_chart.patch_names()
    ours = np.array(
        [
            spectra.integrate(
                spectra.reflectance(f"colourchecker:{n}"), spectra.d50(), spectra.cmfs()
            )
            for n in names
        ]
    )
    ref = (
        np.array(
            [
                colour.sd_to_XYZ(colour.SDS_COLOURCHECKERS["BabelColor Average"][n], cmfs, d50_sd)
                for n in names
            ]
        )
        / 100.0
    )
    white_ref = colour.sd_to_XYZ(colour.sd_ones(), cmfs, d50_sd) / 100
    de = colour_chart.delta_e2000(ours, ref, white_ref)
    # measured: max |ΔXYZ| 1.2e-3, max ΔE2000 0.185 (linear vs ASTM E308 interpolation and
    # extrapolation of the 10 nm spectra beyond 730 nm, the grid's 730 nm cut)
    assert np.max(np.abs(ours - ref)) < 2e-3
    assert de.max() < 0.22, de.max()


def test_camera_sensitivities_and_errors():
    s = spectra.camera_sensitivities("Nikon 5100 (NPL)")
    assert s.shape == (3, 71) and np.all(s >= 0)
    with pytest.raises(BadInput, match="allowed"):
        spectra.camera_sensitivities("Canon")
    with pytest.raises(BadInput, match="no such patch"):
        spectra.reflectance("colourchecker:mauve")
    with pytest.raises(BadInput, match="allowed"):
        spectra.reflectance("dark skin")
    assert np.allclose(
        spectra.reflectance("colourchecker:DARK Skin"),
        spectra.reflectance("colourchecker:dark skin"),
    )


def test_colourchecker_keeps_the_10nm_interpolant():
    r = spectra.reflectance("colourchecker:blue")
    sd = colour.SDS_COLOURCHECKERS["BabelColor Average"]["blue"]
    assert np.allclose(r[::2], sd.values)
    assert np.allclose(r[1::2], 0.5 * (sd.values[:-1] + sd.values[1:]))


def test_untidy_csv(tmp_path):
    p = tmp_path / "paint.csv"
    rows = [f"{w};{(20 + w / 20):.1f}".replace(".", ",") + "%" for w in range(740, 370, -10)]
    p.write_bytes(
        ("# measured with a spectro\r\nnm;R\r\n// comment\r\n\r\n" + "\r\n".join(rows)).encode()
    )
    r = spectra.reflectance("csv:paint.csv", tmp_path)
    assert np.allclose(r, (20 + WL / 20) / 100)


def test_csv_partial_range_warns_and_holds_end_values(tmp_path):
    p = tmp_path / "short.txt"
    p.write_text("wavelength value\n400 0.2\n550 0.5\n700 0.8\n")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = spectra.reflectance(f"csv:{p}")
    assert any("end values" in str(x.message) for x in w)
    assert r[0] == pytest.approx(0.2) and r[-1] == pytest.approx(0.8)


@pytest.mark.parametrize(
    "text, match",
    [
        ("nm,R\n400,0.2\n500,abc\n700,0.3\n", r"line 3: '500,abc' is not two numbers"),
        ("400,0.2\n0.55,0.5\n700,0.3\n", r"line 2: wavelength 0.55 is not in 200-2500 nm"),
        ("400,0.2\n550,-0.1\n700,0.3\n", r"line 2: reflectance -0.1 .*outside \[0, 1\]"),
        ("400,0.2\n550,0.4\n550,0.5\n700,0.3\n", r"lines 2 and 3: wavelength 550 nm twice"),
        ("450,0.2\n700,0.3\n", r"covers 450-700 nm; it must cover at least 400-700"),
        ("# nothing\n", r"no \(nm, value\) rows"),
    ],
)
def test_csv_errors_name_file_line_and_value(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(BadInput, match=match) as exc:
        spectra.reflectance("csv:bad.csv", tmp_path)
    assert "bad.csv" in str(exc.value)
    with pytest.raises(BadInput, match="cannot be read"):
        spectra.reflectance("csv:missing.csv", tmp_path)


def test_srgb_upsampling_is_mitsubas_and_primary_basis():
    grey = spectra.srgb_to_spectrum([0.5, 0.5, 0.5])
    assert np.allclose(grey, 0.5, atol=1e-6)
    b = spectra.primary_basis()
    assert np.allclose(b.sum(0), 1.0)
    assert np.allclose(spectra.lobe_rgb_to_spectrum([2.0, 2.0, 2.0]), 2.0)
    with pytest.raises(BadInput):
        spectra.srgb_to_spectrum([1.2, 0, 0])
    d = spectra.irregular(grey)
    assert d["type"] == "irregular" and d["wavelengths"].startswith("380, 385")
