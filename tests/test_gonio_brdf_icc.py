"""The gonio BRDF rig's ICC path (§3.2, §5.4): ArgyllCMS input profile, LittleCMS float."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

colour = pytest.importorskip("colour")

from engine.errors import BadInput  # noqa: E402
from engine.rigs.gonio_brdf import colour_chart as cc  # noqa: E402
from engine.rigs.gonio_brdf import icc, lcms  # noqa: E402

needs_argyll = pytest.mark.skipif(
    not icc.argyll_available(),
    reason="ArgyllCMS colprof not on PATH (install: apt-get install argyll; tools/ensure_argyll.sh)",
)
D50 = np.array([0.9642, 1.0, 0.8249])


def _chart(illuminant="D65"):
    """The Nikon 5100 chart capture under ``illuminant``, reference XYZ under D50 (what a
    spectrophotometer reports). Device values scaled so the brightest channel is 0.95 (an
    exposure that clips no patch)."""
    rgb = cc.camera_rgb(illuminant)
    return rgb * (0.95 / rgb.max()), cc.chart_xyz("D50"), cc.white_xyz("D50")


@needs_argyll
@pytest.mark.parametrize(
    "algorithm, mean_bound, max_bound",
    # Measured (colprof 2.3.1, -qm, deterministic): shaper+matrix 0.621 / 1.708, matrix only
    # 0.670 / 1.831. The float path on the same data (D50 reference): Cheung 3×3 0.705 / 1.717,
    # root-polynomial 2 0.391 / 1.342. Bounds: measured + ~3 %.
    [("s", 0.64, 1.76), ("m", 0.69, 1.89)],
)
def test_input_profile_reproduces_the_chart(tmp_path, algorithm, mean_bound, max_bound):
    dev, xyz, white = _chart("D65")
    path = icc.build_input_profile(
        dev, xyz, cc.patch_names(), tmp_path / f"nikon_{algorithm}.icc", algorithm=algorithm
    )
    assert path.is_file() and path.with_suffix(".ti3").is_file()
    got = icc.device_to_pcs_xyz(path, dev)
    de = cc.delta_e2000(got, xyz, white)
    assert de.mean() < mean_bound and de.max() < max_bound
    # -ua keeps the absolute scale: white 9.5 stays at its own Y (0.913), not stretched to 1.
    assert abs(got[18, 1] / xyz[18, 1] - 1) < 0.01
    # Vectorised over an image: shape kept, the same values per pixel.
    img = np.broadcast_to(dev[None], (500, 24, 3))
    np.testing.assert_allclose(icc.device_to_pcs_xyz(path, img)[123], got, atol=1e-12)
    # Y on 0..100 for hdr.merge_device_images
    np.testing.assert_allclose(icc.to_xyz_callable(path)(dev), got * 100, atol=1e-12)


@needs_argyll
def test_matrix_profile_is_applied_in_floating_point(tmp_path):
    # A matrix-only input profile has identity curves: LittleCMS's float transform must then be
    # linear to float32 rounding (LittleCMS evaluates float pipelines in cmsFloat32Number:
    # measured max deviation 1.2e-7); a 16-bit path would show steps of 1.5e-5.
    dev, xyz, _ = _chart("D65")
    path = icc.build_input_profile(dev, xyz, cc.patch_names(), tmp_path / "m.icc", algorithm="m")
    m = icc.device_to_pcs_xyz(path, np.eye(3))  # rows: XYZ of R, G, B
    rng = np.random.default_rng(1)
    rgb = rng.random((10_000, 3))
    np.testing.assert_allclose(icc.device_to_pcs_xyz(path, rgb), rgb @ m, rtol=0, atol=1e-6)
    with pytest.raises(BadInput, match="outside 0..1"):
        icc.device_to_pcs_xyz(path, np.array([[1.2, 0.5, 0.5]]))


def test_littlecms_float_srgb_against_the_closed_form():
    # LittleCMS's built-in sRGB, device → PCS XYZ (the transform device_to_pcs_xyz builds:
    # TYPE_RGB_DBL → TYPE_XYZ_DBL, relative colorimetric) against the IEC 61966-2-1 decoding,
    # the sRGB matrix and Bradford D65 → D50. Measured max |ΔXYZ| 4.9e-5 (the profile's
    # s15Fixed16 matrix); the inverse returns the input to 1.7e-6 (bound 1e-5; the TRC inversion).
    rgb = np.random.default_rng(0).random((4096, 3))
    with lcms.Profile.srgb() as s, lcms.Profile.xyz() as x:
        fwd = lcms.Transform(s, lcms.TYPE_RGB_DBL, x, lcms.TYPE_XYZ_DBL, 1)
        inv = lcms.Transform(x, lcms.TYPE_XYZ_DBL, s, lcms.TYPE_RGB_DBL, 1)
        got = fwd(rgb)
        back = inv(got)
    space = colour.RGB_COLOURSPACES["sRGB"]
    lin = colour.cctf_decoding(rgb, function="sRGB")
    cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(
        colour.xy_to_XYZ(space.whitepoint), D50, "Bradford"
    )
    ref = lin @ space.matrix_RGB_to_XYZ.T @ cat.T
    assert np.abs(got - ref).max() < 1e-4
    assert np.abs(back - rgb).max() < 1e-5


def test_check_input_profile_refuses_display_and_cmyk_profiles(tmp_path):
    with lcms.Profile.srgb() as s:
        srgb = s.save(tmp_path / "srgb.icc")
    with pytest.raises(BadInput) as err:
        icc.check_input_profile(srgb)
    msg = str(err.value)
    assert "srgb.icc" in msg and "'mntr' (display)" in msg and "'scnr'" in msg
    assert err.value.exit_code == 2
    junk = tmp_path / "junk.icc"
    junk.write_bytes(b"not a profile" * 10)
    with pytest.raises(BadInput, match="not an ICC profile"):
        icc.check_input_profile(junk)
    with pytest.raises(BadInput, match="no such ICC profile"):
        icc.check_input_profile(tmp_path / "missing.icc")


@needs_argyll
def test_check_input_profile_refuses_a_cmyk_printer_profile(printer_icc):
    with pytest.raises(BadInput) as err:
        icc.check_input_profile(printer_icc)
    msg = str(err.value)
    assert "'prtr' (output (printer))" in msg and "colour space 'CMYK'" in msg


def test_missing_argyll_is_reported_and_the_float_path_still_works(monkeypatch, tmp_path):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert not icc.argyll_available()
    dev, xyz, white = _chart("D65")
    with pytest.raises(BadInput) as err:
        icc.build_input_profile(dev, xyz, cc.patch_names(), tmp_path / "p.icc")
    assert "argyll" in str(err.value) and "apt-get install argyll" in str(err.value)
    char = cc.characterise(dev, xyz, "Cheung 2004", terms=3)
    assert cc.delta_e2000(cc.apply_characterisation(char, dev), xyz, white).mean() < 0.75


def test_build_input_profile_reports_bad_input(tmp_path):
    dev, xyz, _ = _chart("D65")
    with pytest.raises(BadInput) as err:
        icc.build_input_profile(
            dev * 2, xyz[:5], cc.patch_names()[:3], tmp_path / "p.icc", algorithm="q"
        )
    msg = str(err.value)
    assert "reference_xyz_d50" in msg and "patch_names" in msg and "algorithm 'q'" in msg


@pytest.fixture
def printer_icc():
    from gonio_printer import model_printer_icc

    return model_printer_icc()
