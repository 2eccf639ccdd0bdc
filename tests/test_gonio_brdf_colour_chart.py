"""The chart path of the gonio BRDF rig against colour-science's reference values."""

from __future__ import annotations

import numpy as np
import pytest

colour = pytest.importorskip("colour")

from engine.errors import BadInput  # noqa: E402
from engine.rigs.gonio_brdf import colour_chart as cc  # noqa: E402


def test_spectra_reproduce_the_published_chromaticities():
    # CCS_COLOURCHECKERS["BabelColor Average"] is xyY under D50 (its illuminant attribute),
    # computed by BabelColor from the same average spectra. Our rectangle-rule sum on the
    # 10 nm nodes against it, measured: max |Δx|,|Δy| = 7.9e-4, max ΔE2000 = 0.171 (mean
    # 0.040). The bounds (1e-3, 0.2) sit just above: a wrong illuminant (D65) or observer
    # (10°) moves the chromaticities by ~1e-2, ten times more.
    ref = colour.CCS_COLOURCHECKERS[cc.CHART]
    # (the ICC D50, 0.34570, 0.35854; colour's CIE table gives D50 to 4 digits)
    assert np.allclose(ref.illuminant, colour.CCS_ILLUMINANTS[cc.OBSERVER]["D50"], atol=1e-4)
    ref_xyz = np.array([colour.xyY_to_XYZ(ref.data[n]) for n in cc.patch_names()])
    ours = cc.chart_xyz("D50")
    dxy = np.abs(colour.XYZ_to_xy(ours) - colour.XYZ_to_xy(ref_xyz))
    assert dxy.max() < 1e-3
    white = cc.white_xyz("D50")
    assert cc.delta_e2000(ours, ref_xyz, white).max() < 0.2
    wrong = cc.chart_xyz("D65")
    assert np.abs(colour.XYZ_to_xy(wrong) - colour.XYZ_to_xy(ref_xyz)).max() > 1e-2


@pytest.mark.filterwarnings("ignore::colour.utilities.ColourRuntimeWarning")
def test_integration_agrees_with_colour_sd_to_XYZ():
    # colour.sd_to_XYZ (ASTM E308 on the 10 nm data) against our rectangle rule, D65:
    # measured max |ΔXYZ| = 7.2e-4 (Y of white = 1), max ΔE2000 = 0.097; bounds just above.
    table = colour.SDS_COLOURCHECKERS[cc.CHART]
    cmfs, ill = colour.MSDS_CMFS[cc.OBSERVER], colour.SDS_ILLUMINANTS["D65"]
    astm = np.stack([colour.sd_to_XYZ(table[n], cmfs, ill) / 100 for n in cc.patch_names()])
    ours = cc.chart_xyz("D65")
    assert np.abs(astm - ours).max() < 1e-3
    assert cc.delta_e2000(astm, ours, cc.white_xyz("D65")).max() < 0.12
    np.testing.assert_allclose(cc.white_xyz("D65")[1], 1.0, rtol=1e-15)


def test_luther_camera_is_characterised_exactly():
    # A camera whose sensitivities are the CMFs satisfies the Luther condition: its RGB is XYZ
    # (same sum), the 3×3 fit is the identity and ΔE2000 is rounding (measured 1.6e-13).
    cmfs = colour.MSDS_CMFS[cc.OBSERVER]
    rgb = cc.camera_rgb("D65", camera=cmfs)
    xyz = cc.chart_xyz("D65")
    np.testing.assert_allclose(rgb, xyz, rtol=1e-14)
    char = cc.characterise(rgb, xyz, "Cheung 2004", terms=3)
    np.testing.assert_allclose(char.matrix, np.eye(3), atol=1e-12)
    assert (
        cc.delta_e2000(cc.apply_characterisation(char, rgb), xyz, cc.white_xyz("D65")).max() < 1e-9
    )


def test_nikon_characterisation_delta_e_bounds():
    # 'Nikon 5100 (NPL)' under D65, fitted and scored on the 24 patches (training error).
    # Measured (float64, deterministic): mean ΔE2000 3×3 = 1.008, root-polynomial degree 2 =
    # 0.566, degree 3 = 0.371. Bounds: the measured value + 2 %, so a change in the spectra,
    # the sums or the method fails the test; the ordering is the point of Finlayson 2015.
    report = cc.chart_delta_e2000("D65")
    assert report["cheung2004_3x3"]["mean"] < 1.03
    assert report["finlayson2015_rp2"]["mean"] < 0.58
    assert report["finlayson2015_rp3"]["mean"] < 0.38
    assert (
        report["finlayson2015_rp3"]["mean"]
        < report["finlayson2015_rp2"]["mean"]
        < report["cheung2004_3x3"]["mean"]
    )
    # Uncalibrated (camera RGB taken as XYZ, scaled on the white patch): measured mean 21.8 —
    # what colour management buys on this camera (the thesis' fig. 5.1 point).
    rgb, xyz = cc.camera_rgb("D65"), cc.chart_xyz("D65")
    naive = rgb * xyz[18, 1] / rgb[18, 1]
    assert cc.delta_e2000(naive, xyz, cc.white_xyz("D65")).mean() > 10.0


def test_root_polynomial_is_exposure_invariant():
    # Finlayson 2015: root-polynomial terms scale with the exposure, so HDR values (×1000)
    # map to 1000 × the XYZ of the unscaled ones. Measured: 1e-16 relative for the 3×3 and
    # degree 2, 1.7e-12 for degree 3 (rounding in its cube-root terms); bound 1e-10.
    rgb, xyz = cc.camera_rgb("D65"), cc.chart_xyz("D65")
    for method, options in cc.METHODS.values():
        char = cc.characterise(rgb, xyz, method, **options)
        np.testing.assert_allclose(
            cc.apply_characterisation(char, 1000.0 * rgb) / 1000.0,
            cc.apply_characterisation(char, rgb),
            rtol=1e-10,
        )


def test_missing_patches_are_named():
    table = dict(colour.SDS_COLOURCHECKERS[cc.CHART])
    del table["cyan"], table["neutral 5 (.70 D)"]
    with pytest.raises(
        BadInput, match=r"2 of 24 patches missing: \['cyan', 'neutral 5 \(.70 D\)'\]"
    ):
        cc.chart_reflectances(sds=table)
