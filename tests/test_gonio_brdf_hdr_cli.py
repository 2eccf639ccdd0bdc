"""The ``hdr`` verb (engine/rigs/gonio_brdf/hdr_cli.py) end to end on files in tmp_path.

The tests run it through ``engine.cli.main`` with the registry's verb list cut to this verb,
so exit codes and messages are the real CLI's."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

import engine.cli
import engine.rigs
from engine.errors import BadInput
from engine.progress import Progress
from engine.rigs.gonio_brdf.characterisation_io import (
    load_characterisation,
    save_characterisation,
)
from engine.rigs.gonio_brdf.colour_chart import Characterisation
from engine.rigs.gonio_brdf.hdr_cli import HDR_VERB, hdr_merge
from engine.rigs.gonio_brdf.images import read_exr_header, read_image, write_tiff16

Image = pytest.importorskip("PIL.Image")

H, W = 30, 41
TIMES = [0.01, 0.02, 0.04, 0.08, 0.16, 0.32]
TIMES_ARG = ",".join(map(str, TIMES))


def radiance(seed=0):
    rng = np.random.default_rng(seed)
    E = np.exp(rng.uniform(math.log(1.0), math.log(60.0), (H, W, 1)))
    return E * np.array([1.0, 0.8, 0.5])


def write_series(tmp_path, gamma=1.0, bits=8, grey=False, seed=0, noise=0.0):
    """A linear (or gamma) camera's exposures as PNG (8-bit, Pillow) or 16-bit TIFF."""
    rng = np.random.default_rng(seed + 100)
    E = radiance(seed)
    top = 2**bits - 1
    paths = []
    for k, t in enumerate(TIMES):
        v = np.clip(E * t + rng.normal(0, noise, E.shape), 0, 1) ** (1 / gamma)
        codes = np.round(top * v)
        if grey:
            codes = codes[..., 1]
        if bits == 8:
            p = tmp_path / f"e{k}.png"
            Image.fromarray(codes.astype(np.uint8)).save(p)
        else:
            p = write_tiff16(tmp_path / f"e{k}.tif", codes)
        paths.append(str(p))
    return E, paths


@pytest.fixture
def cli(monkeypatch):
    """Run ``python -m engine hdr ...`` in-process: (exit code, stdout, stderr)."""
    monkeypatch.setattr(engine.rigs, "all_verbs", lambda: [("gonio_brdf", HDR_VERB)])

    def run(capsys, *argv):
        code = engine.cli.main(["hdr", *map(str, argv)])
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


def exr(path):
    return read_image(path).pixels


def test_parser_and_run_directly(tmp_path):
    _, paths = write_series(tmp_path)
    p = argparse.ArgumentParser()
    HDR_VERB.add_arguments(p)
    args = p.parse_args([*paths, "--times", TIMES_ARG, "--out", str(tmp_path / "o.exr")])
    assert HDR_VERB.run(args, Progress("none")) == 0
    assert (tmp_path / "o.exr").exists() and (tmp_path / "o.json").exists()
    assert HDR_VERB.api is hdr_merge and HDR_VERB.name == "hdr"


def test_thesis_and_robertson_agree_on_a_linear_camera(tmp_path, cli, capsys):
    E, paths = write_series(tmp_path)
    code, out, err = cli(capsys, *paths, "--times", TIMES_ARG, "--out", tmp_path / "t.exr")
    assert code == 0, err
    assert "unresolved 0" in out
    code, _, err = cli(
        capsys, *paths, "--times", TIMES_ARG, "--out", tmp_path / "r.exr",
        "--method", "robertson", "--response", "linear",
    )  # fmt: skip
    assert code == 0, err
    t, r = exr(tmp_path / "t.exr"), exr(tmp_path / "r.exr")
    ok = np.isfinite(t).all(-1) & np.isfinite(r).all(-1)
    assert ok.mean() > 0.99
    # both estimate E (full scale = 1 per s) from 8-bit quantised samples with different
    # weights: measured 0.33 % RMS apart, each ≈ 0.3 % from the truth
    rel = r[ok] / t[ok] - 1
    assert np.sqrt(np.mean(rel**2)) < 0.01
    for img in (t, r):
        e = img[ok] / E[ok] - 1
        assert np.sqrt(np.mean(e**2)) < 0.01
    side = json.loads((tmp_path / "t.json").read_text())
    assert side["unresolved"] == 0 and side["pixels"] == H * W and side["method"] == "thesis"
    assert len(side["inputs"]) == 6 and side["channels"] == "R, G, B"


def test_robertson_recovers_a_gamma_camera_and_saves_the_response(tmp_path, cli, capsys):
    E, paths = write_series(tmp_path, gamma=2.2, noise=0.001)
    resp = tmp_path / "resp.csv"
    code, _, err = cli(
        capsys, *paths, "--times", TIMES_ARG, "--out", tmp_path / "r.exr",
        "--method", "robertson", "--save-response", resp,
    )  # fmt: skip
    assert code == 0, err
    r = exr(tmp_path / "r.exr")
    side = json.loads((tmp_path / "r.json").read_text())
    # 1230 pixels: sparse codes keep the largest relative change near 2e-3 (the test's
    # tolerance 1e-3 is not met within 30 iterations); the result is right all the same
    assert side["recovery"]["iterations"] >= 1 and side["recovery"]["last_change"] < 0.01
    ok = np.isfinite(r).all(-1)
    scale = np.median(r[ok] / E[ok])  # units: the recovered response at code 128 = 1
    # gamma 2.2: the true scale is 1/(128/255)^2.2 = 4.56; recovered to the few % the
    # robertson tests measure on a small series
    assert scale == pytest.approx((255 / 128) ** 2.2, rel=0.05)
    rms = [np.sqrt(np.mean((r[ok, c] / (scale * E[ok, c]) - 1) ** 2)) for c in range(3)]
    # measured 1.3 %, 2.2 %, 9.3 %: this 41×30 series has few samples per code, and blue
    # (half the red radiance) never reaches the upper codes in the short exposures, so its
    # recovered curve is the least constrained (the 200×300 tests of
    # test_gonio_brdf_robertson.py bound the recovery itself)
    assert rms[0] < 0.03 and rms[1] < 0.04 and rms[2] < 0.12
    # the saved table reproduces the merge (CSV at 9 digits: float32 precision)
    code, _, err = cli(
        capsys, *paths, "--times", TIMES_ARG, "--out", tmp_path / "again.exr",
        "--method", "robertson", "--response", resp,
    )  # fmt: skip
    assert code == 0, err
    np.testing.assert_allclose(exr(tmp_path / "again.exr"), r, rtol=1e-5)
    # and the thesis merge with the recovered table sees a linear camera again (top code → 1)
    code, _, err = cli(
        capsys, *paths, "--times", TIMES_ARG, "--out", tmp_path / "t.exr", "--response", resp
    )
    assert code == 0, err
    t = exr(tmp_path / "t.exr")
    both = ok & np.isfinite(t).all(-1)
    k = np.median(t[both] / r[both])
    # one global scale apart (the table is divided by its top value); measured 0.14 % RMS
    assert np.sqrt(np.mean((t[both] / (k * r[both]) - 1) ** 2)) < 0.01


def test_characterisation_json_and_xyz_output(tmp_path, cli, capsys):
    _, paths = write_series(tmp_path, bits=16)  # 16-bit TIFF frames, as a capture has them
    m = np.array([[0.4, 0.35, 0.2], [0.2, 0.7, 0.1], [0.02, 0.1, 0.95]])
    char_path = save_characterisation(
        tmp_path / "char.json", Characterisation("Cheung 2004", m, {"terms": 3})
    )
    back = load_characterisation(char_path)
    assert back.method == "Cheung 2004" and np.array_equal(back.matrix, m)
    common = ["--times", TIMES_ARG, "--method", "robertson", "--response", "linear"]
    assert cli(capsys, *paths, *common, "--out", tmp_path / "rgb.exr")[0] == 0
    code, _, err = cli(
        capsys, *paths, *common, "--out", tmp_path / "xyz.exr", "--colour", char_path
    )
    assert code == 0, err
    rgb, xyz = exr(tmp_path / "rgb.exr"), exr(tmp_path / "xyz.exr")
    # robertson merges device RGB, then converts: XYZ = 100 · M · RGB exactly (float32)
    np.testing.assert_allclose(xyz, 100 * rgb @ m.T, rtol=2e-6, atol=1e-6)
    header = read_exr_header(tmp_path / "xyz.exr")
    assert "X, Y, Z in R, G, B" in header["comment"]
    assert header["chromaticities"][0] == 1.0 and header["chromaticities"][3] == 1.0
    # the thesis path with the same characterisation: Y 0..100 per second, close to robertson's
    code, _, err = cli(capsys, *paths, "--times", TIMES_ARG, "--out", tmp_path / "t.exr",
                       "--colour", char_path)  # fmt: skip
    assert code == 0, err
    t = exr(tmp_path / "t.exr")
    ok = np.isfinite(t).all(-1) & np.isfinite(xyz).all(-1)
    assert np.sqrt(np.mean((t[ok, 1] / xyz[ok, 1] - 1) ** 2)) < 0.01


def test_grey_images(tmp_path, cli, capsys):
    E, paths = write_series(tmp_path, grey=True)
    assert cli(capsys, *paths, "--times", TIMES_ARG, "--out", tmp_path / "g.exr")[0] == 0
    g = exr(tmp_path / "g.exr")
    assert g.shape == (H, W, 3)
    np.testing.assert_array_equal(g[..., 0], g[..., 1])
    ok = np.isfinite(g[..., 1])
    assert np.sqrt(np.mean((g[ok, 1] / E[ok, 1] - 1) ** 2)) < 0.01
    code, _, err = cli(capsys, *paths, "--times", TIMES_ARG, "--out", tmp_path / "x.exr",
                       "--colour", tmp_path / "none.json")  # fmt: skip
    assert code == 2 and "no such file" in err


def test_unresolved_pixels_are_nan_and_counted(tmp_path, cli, capsys):
    _, paths = write_series(tmp_path)
    # only the two longest exposures: the brightest pixels saturate in both
    code, _, err = cli(capsys, *paths[-2:], "--times", "0.16,0.32", "--out", tmp_path / "u.exr")
    assert code == 0, err
    side = json.loads((tmp_path / "u.json").read_text())
    u = exr(tmp_path / "u.exr")
    assert side["unresolved"] == int(np.isnan(u).any(-1).sum()) > 0
    assert side["too_bright"] == side["unresolved"]


def test_icc_colour_needs_an_input_profile(tmp_path, cli, capsys):
    """--colour with a display profile (LittleCMS's sRGB) or a file that is no profile at all:
    exit 2 naming the file and what is allowed; nothing written."""
    from engine.rigs.gonio_brdf import lcms

    _, paths = write_series(tmp_path)
    with lcms.Profile.srgb() as s:
        display = s.save(tmp_path / "display.icc")
    (tmp_path / "junk.icc").write_bytes(b"\0" * 128)
    for prof, expect in ((display, "'mntr' (display)"), (tmp_path / "junk.icc", "not an ICC")):
        code, _, err = cli(capsys, *paths, "--times", TIMES_ARG, "--out", tmp_path / "o.exr",
                           "--colour", prof)  # fmt: skip
        assert code == 2 and expect in err and prof.name in err, err
        assert not (tmp_path / "o.exr").exists()


def test_icc_colour_with_an_input_profile(tmp_path, cli, capsys):
    """A real input profile (colprof, from a simulated chart) converts the merge to XYZ."""
    from engine.rigs.gonio_brdf import colour_chart, icc

    rgb = colour_chart.camera_rgb("D65")
    xyz = colour_chart.chart_xyz("D50")
    prof = icc.build_input_profile(0.9 * rgb / rgb.max(), xyz, colour_chart.patch_names(),
                                   tmp_path / "cam.icc")  # fmt: skip
    _, paths = write_series(tmp_path)
    code, _, err = cli(capsys, *paths, "--times", TIMES_ARG, "--out", tmp_path / "o.exr",
                       "--colour", prof)  # fmt: skip
    assert code == 0, err
    side = json.loads((tmp_path / "o.json").read_text())
    assert "ICC" in side["colour"] and np.isfinite(exr(tmp_path / "o.exr")).any()


@pytest.mark.parametrize(
    "case, expect",
    [
        ("sizes", "all exposures of a series must have one size"),
        ("order", "--times: time 1 = 0.01 s follows 0.02 s"),
        ("negative", "--times: time 0 = -0.01 s; exposure times must be finite and > 0"),
        ("count", "--times gives 5 exposure times for 6 images"),
        ("text", "--times '0.01,abc': value 1 'abc' is not a number"),
        ("unreadable", "e9.png: cannot be read"),
        ("method", "--method 'debevec': allowed: thesis, robertson"),
        ("char_format", "format = 'colour-matrix'; expected 'acqlab-characterisation-1'"),
        ("char_shape", "matrix is 3×3; Finlayson 2015 with options {'degree': 2} needs 3×6"),
        ("response_rows", "has 10 rows with codes 0..9; the images have 256 codes"),
        ("response_mono", "not monotonic: channel 0 falls"),
        ("colour_kind", "--colour 'srgb': expected none, an ICC profile"),
        ("bits", "is 16-bit integer but"),
        ("float_robertson", "Robertson's merge works on integer codes"),
        ("out", "--out"),
    ],
)
def test_bad_inputs_exit_2_with_one_clear_message(tmp_path, cli, capsys, case, expect):
    _, paths = write_series(tmp_path)
    out = tmp_path / "o.exr"
    times = TIMES_ARG
    extra: list = []
    if case == "sizes":
        Image.fromarray(np.zeros((H, W + 1, 3), np.uint8)).save(paths[2])
    elif case == "order":
        times = "0.02,0.01,0.04,0.08,0.16,0.32"
    elif case == "negative":
        times = "-0.01,0.02,0.04,0.08,0.16,0.32"
    elif case == "count":
        times = "0.01,0.02,0.04,0.08,0.16"
    elif case == "text":
        times = "0.01,abc"
    elif case == "unreadable":
        paths[3] = str(tmp_path / "e9.png")
    elif case == "method":
        extra = ["--method", "debevec"]
    elif case == "char_format":
        (tmp_path / "c.json").write_text(json.dumps({"format": "colour-matrix", "matrix": []}))
        extra = ["--colour", tmp_path / "c.json"]
    elif case == "char_shape":
        doc = {
            "format": "acqlab-characterisation-1",
            "method": "Finlayson 2015",
            "options": {"degree": 2},
            "matrix": np.eye(3).tolist(),
        }
        (tmp_path / "c.json").write_text(json.dumps(doc))
        extra = ["--colour", tmp_path / "c.json"]
    elif case == "response_rows":
        (tmp_path / "r.csv").write_text("code,value\n" + "".join(f"{i},{i}\n" for i in range(10)))
        extra = ["--response", tmp_path / "r.csv"]
    elif case == "response_mono":
        vals = np.arange(256.0)
        vals[100] = 5
        rows = "".join(f"{i},{v},{i},{i}\n" for i, v in enumerate(vals))
        (tmp_path / "r.csv").write_text("code,R,G,B\n" + rows)
        extra = ["--response", tmp_path / "r.csv"]
    elif case == "colour_kind":
        extra = ["--colour", "srgb"]
    elif case == "bits":
        write_tiff16(paths[1], np.zeros((H, W, 3)))
    elif case == "float_robertson":
        from engine.rigs.gonio_brdf.images import write_exr

        for k in range(6):
            paths[k] = str(write_exr(tmp_path / f"f{k}.exr", np.full((H, W, 3), 0.5)))
        extra = ["--method", "robertson", "--response", "linear"]
    elif case == "out":
        out = tmp_path / "o.tif"
    code, stdout, err = cli(capsys, *paths, f"--times={times}", "--out", out, *extra)
    assert code == 2, (stdout, err)
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert len(lines) == 1, err
    assert expect in lines[0]
    assert not out.exists() and not out.with_suffix(".json").exists()


def test_api_bad_times_list(tmp_path):
    _, paths = write_series(tmp_path)
    with pytest.raises(BadInput, match="strictly increasing"):
        hdr_merge(paths, [0.02, 0.01, 0.04, 0.08, 0.16, 0.32], tmp_path / "o.exr")


def test_fast_thesis_merge_equals_hdr_merge_xyz():
    from engine.rigs.gonio_brdf import hdr
    from engine.rigs.gonio_brdf.hdr_cli import thesis_merge

    rng = np.random.default_rng(5)
    xyz = [rng.uniform(0, 110, (17, 23, 3)) for _ in range(4)]  # some Y > 100: weight 0
    xyz[1][0, 0] = 0.0  # X+Y+Z = 0
    valid = [rng.random((17, 23)) > 0.2 for _ in range(4)]
    times = [0.1, 0.3, 0.9, 2.7]
    ref = hdr.merge_xyz(xyz, times, valid)
    fast, wsum = thesis_merge(xyz, times, valid, proxy="Y")
    np.testing.assert_array_equal(np.isnan(fast).any(-1), ref.unresolved)
    # float32 against float64: 1e-5 relative (the chromaticity division amplifies rounding)
    np.testing.assert_allclose(fast, ref.xyz, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(wsum, ref.weight_sum, rtol=1e-5, atol=1e-7)


def test_rgb_merge_by_hand_and_validity_table():
    from engine.rigs.gonio_brdf import hdr
    from engine.rigs.gonio_brdf.hdr_cli import merge_device_rgb, validity_masks
    from engine.rigs.gonio_brdf.images import Image as Img

    # one pixel, two exposures (1 s, 2 s): RGB (0.3, 0.6, 0.3) then (0.6, 0.9, 0.6):
    # S = 1.2, 2.1; P = S/3 = 0.4, 0.7 → w0 = w(40), w1 = w(70); r = R/S, g = G/S averaged
    # with w; P/T = 0.4, 0.35 averaged with w; RGB = (r, g, 1−r−g)·3P
    a = np.array([[[0.3, 0.6, 0.3]]])
    b = np.array([[[0.6, 0.9, 0.6]]])
    out, usable = merge_device_rgb([a, b], [a, b], [1.0, 2.0], 0.98, 0.002)
    assert usable == [1, 1]
    w0, w1 = hdr.thesis_weight(np.array([40.0, 70.0]))
    r = (0.3 / 1.2 * w0 + 0.6 / 2.1 * w1) / (w0 + w1)
    g = (0.6 / 1.2 * w0 + 0.9 / 2.1 * w1) / (w0 + w1)
    p = (0.4 * w0 + 0.35 * w1) / (w0 + w1)
    np.testing.assert_allclose(
        out.xyz[0, 0], [3 * p * r, 3 * p * g, 3 * p * (1 - r - g)], rtol=1e-6
    )
    codes = np.random.default_rng(2).integers(0, 256, (9, 11, 3)).astype(np.uint8)
    codes[0, 0] = 250  # 250/255 = 0.9804 ≥ 0.98
    codes[0, 1] = [0, 0, 0]
    im = Img("x", "png", codes / np.float32(255), codes, 8, 255.0, False)
    over, under = validity_masks([im], 0.98, 0.002)
    o, u = hdr.validity_mask(codes / np.float32(255), 0.98, 0.002)
    assert np.array_equal(over[0], o) and np.array_equal(under[0], u) and o[0, 0] and u[0, 1]


def test_validity_inside_the_merge_equals_the_masks():
    from engine.rigs.gonio_brdf.hdr_cli import merge_device_rgb, validity_masks
    from engine.rigs.gonio_brdf.images import Image as Img

    rng = np.random.default_rng(8)
    codes = [rng.integers(0, 256, (13, 70, 3)).astype(np.uint8) for _ in range(3)]
    codes[0][:2] = 255  # saturated and black rows: too bright / too dark somewhere
    codes[1][:2] = 255
    codes[2][:2] = 255
    for c in codes:
        c[2:4] = 0
    inv = np.repeat((np.arange(256) / 255.0)[:, None], 3, axis=1)
    files = [Img("x", "png", c / np.float32(255), c, 8, 255.0, False) for c in codes]
    masks = validity_masks(files, 0.98, 0.002)
    a, ua = merge_device_rgb(None, codes, [1, 2, 4], 0.98, 0.002, masks, tables=inv)
    b, ub = merge_device_rgb(None, codes, [1, 2, 4], 0.98, 0.002, tables=inv, max_value=255.0)
    assert ua == ub
    # the fused kernel scales its tables by 100/3 first: float32 rounding, 4e-6 measured
    np.testing.assert_allclose(a.xyz, b.xyz, rtol=1e-5)
    for name in ("unresolved", "too_bright", "too_dark"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.too_bright[:2].all() and a.too_dark[2:4].all()
