"""§5.5 output of the gonio BRDF rig: displays, CMYK soft proof, gamut plot (LittleCMS)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.gonio_brdf import icc, lcms, output

needs_argyll = pytest.mark.skipif(
    not icc.argyll_available(),
    reason="ArgyllCMS colprof not on PATH (install: apt-get install argyll; tools/ensure_argyll.sh)",
)


@pytest.fixture
def printer_icc():
    from gonio_printer import model_printer_icc

    return model_printer_icc()


def _srgb_xyz(rgb):
    """PCS XYZ (D50) of sRGB device values through LittleCMS's sRGB profile."""
    with lcms.Profile.srgb() as s, lcms.Profile.xyz() as x:
        return lcms.Transform(s, lcms.TYPE_RGB_DBL, x, lcms.TYPE_XYZ_DBL, 1)(np.asarray(rgb, float))


def test_white_and_grey_to_display():
    # D65 white adapted to D50 is the PCS white: relative colorimetric → (1, 1, 1) on both.
    white = output.D50_XYZ[None, None]
    for target in output.TARGETS:
        assert output.to_display(white, target).tolist() == [[[255, 255, 255]]]
    # An 18 % grey: sRGB encodes 0.18 as 0.4614 → 118; exposure scales before the transform.
    grey = 0.09 * output.D50_XYZ[None, None]
    assert output.to_display(grey, exposure=2.0).tolist() == [[[118, 118, 118]]]
    # HDR above white clips; NaN (unresolved pixels) renders black.
    assert output.to_display(5 * white).tolist() == [[[255, 255, 255]]]
    assert output.to_display(np.full((1, 1, 3), np.nan)).tolist() == [[[0, 0, 0]]]


def test_srgb_primary_is_inside_display_p3():
    red = _srgb_xyz([[1.0, 0.0, 0.0]])
    assert output.to_display(red, "srgb").tolist() == [[255, 0, 0]]
    p3 = output.display_rgb(red, "display_p3")[0]
    # sRGB red in Display P3 (sRGB TRC): (0.9175, 0.2003, 0.1386), measured.
    np.testing.assert_allclose(p3, [0.9175, 0.2003, 0.1386], atol=2e-3)
    with pytest.raises(BadInput, match="allowed"):
        output.to_display(red, "adobe_rgb")
    with pytest.raises(BadInput, match="intent"):
        output.to_display(red, intent="colorimetric")


@needs_argyll
def test_soft_proof_flags_saturated_colours_and_passes_grey(printer_icc):
    # Saturated sRGB blue and green lie outside an offset press's gamut (round trip through the
    # model printer: ΔE2000 17 and 17); a neutral grey and the paper white are inside.
    xyz = _srgb_xyz([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.5, 0.5, 0.5], [1.0, 1.0, 1.0]])
    img, frac = output.soft_proof(xyz[None], printer_icc)
    assert img.shape == (1, 4, 3) and img.dtype == np.uint8
    assert frac == 0.5
    mask = output.out_of_printer_gamut(xyz[None], printer_icc)
    assert mask.tolist() == [[True, True, False, False]]
    # The proof of the grey stays neutral, the white is the display white (relative intent).
    assert abs(int(img[0, 2].max()) - int(img[0, 2].min())) <= 1
    assert img[0, 3].tolist() == [255, 255, 255]
    with pytest.raises(BadInput, match="printer profile"):
        with lcms.Profile.srgb() as s:
            output.soft_proof(xyz[None], s.save(printer_icc.parent / "srgb.icc"))


@needs_argyll
def test_gamut_plot_and_report_figures(tmp_path, printer_icc):
    from engine.rigs.gonio_brdf import colour_chart as cc

    pytest.importorskip("colour")
    rgb, xyz = cc.camera_rgb("D65"), cc.chart_xyz("D50")
    m = cc.characterise(rgb, xyz, "Cheung 2004", terms=3).matrix
    image = np.tile(_srgb_xyz([[0.0, 0.0, 1.0], [0.5, 0.5, 0.5]]), (8, 4, 1)).reshape(8, 8, 3)
    res = output.write_output_figures(
        image, tmp_path, camera_rgb_to_xyz=m, chart_xyz=xyz, printer_profile_path=printer_icc
    )
    for key in ("srgb", "display_p3", "soft_proof", "gamut_warning", "gamut_plot"):
        with open(res["files"][key], "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n", key
    nums = res["numbers"]
    assert nums["printer_out_of_gamut_fraction"] == 0.5
    assert nums["srgb_out_of_gamut_fraction"] == 0.0
    area = nums["gamut_xy_area"]
    # Measured xy areas: camera 3×3 0.41, Display P3 0.144, sRGB 0.109, model printer 0.108.
    assert area["camera"] > area["display_p3"] > area["srgb"] > 0.1
    assert 0.08 < area["printer"] < area["display_p3"]
    assert nums["perceptual_is_colorimetric"]["srgb"] is True
