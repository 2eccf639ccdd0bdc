"""Image readers and writers of the HDR path (engine/rigs/gonio_brdf/images.py) on untidy files
written by other writers: Pillow (8-bit, palette, alpha, grey, LZW/PackBits TIFF), OpenCV
(16-bit PNG/TIFF, BGR order, LZW with predictor), tifffile (tiles, planar, float32, deflate),
OpenEXR (half, X/Y/Z channels); odd sizes throughout."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from engine.errors import BadInput
from engine.rigs.gonio_brdf.images import (
    XYZ_CHROMATICITIES,
    lzw_decode,
    read_exr_header,
    read_image,
    write_exr,
    write_tiff16,
)

Image = pytest.importorskip("PIL.Image")
cv2 = pytest.importorskip("cv2")  # dev-only (requirements-dev.txt)
tifffile = pytest.importorskip("tifffile")

H, W = 37, 53  # odd sizes: no row padding or tiles that fit by luck
RNG = np.random.default_rng(7)
RGB8 = RNG.integers(0, 256, (H, W, 3), dtype=np.uint8)
RGB16 = RNG.integers(0, 65536, (H, W, 3), dtype=np.uint16)
GREY16 = RNG.integers(0, 65536, (H, W), dtype=np.uint16)


def test_png_pillow_8bit_rgb_grey_alpha(tmp_path):
    Image.fromarray(RGB8).save(tmp_path / "rgb.png")
    im = read_image(tmp_path / "rgb.png")
    assert (im.format, im.bit_depth, im.max_value, im.is_float) == ("png", 8, 255.0, False)
    assert np.array_equal(im.codes, RGB8) and im.pixels.dtype == np.float32 and im.alpha is None
    np.testing.assert_array_equal(im.normalised(), RGB8 / np.float32(255))

    rgba = np.dstack([RGB8, RGB8[..., 0]])
    Image.fromarray(rgba, "RGBA").save(tmp_path / "rgba.png")
    im = read_image(tmp_path / "rgba.png")
    assert np.array_equal(im.codes, RGB8) and np.array_equal(im.alpha, RGB8[..., 0])

    Image.fromarray(RGB8[..., 1], "L").save(tmp_path / "grey.png")
    im = read_image(tmp_path / "grey.png")
    assert im.shape == (H, W, 1) and np.array_equal(im.codes[..., 0], RGB8[..., 1])

    Image.fromarray(RGB8[..., :2], "LA").save(tmp_path / "la.png")
    im = read_image(tmp_path / "la.png")
    assert im.shape == (H, W, 1) and np.array_equal(im.alpha, RGB8[..., 1])


def test_png_palette_with_transparency(tmp_path):
    idx = (RGB8[..., 0] % 16).astype(np.uint8)
    pal_img = Image.fromarray(idx, "P")
    palette = RNG.integers(0, 256, (16, 3), dtype=np.uint8)
    pal_img.putpalette(palette.ravel().tolist())
    pal_img.save(tmp_path / "pal.png", transparency=3)
    im = read_image(tmp_path / "pal.png")
    assert im.shape == (H, W, 3) and im.bit_depth == 8
    assert np.array_equal(im.codes, palette[idx])
    assert im.alpha is not None and np.array_equal(im.alpha == 0, idx == 3)


def test_png_interlaced_and_low_bit_depth(tmp_path):
    import png  # pypng's *writer* (Adam7 encoding): Pillow and OpenCV do not write interlaced

    with open(tmp_path / "adam7.png", "wb") as fh:
        png.Writer(W, H, greyscale=False, bitdepth=16, interlace=True).write(
            fh, RGB16.reshape(H, W * 3)
        )
    im = read_image(tmp_path / "adam7.png")
    assert im.bit_depth == 16 and np.array_equal(im.codes, RGB16)
    grey4 = (RGB8[..., 0] >> 4).astype(np.uint8)
    with open(tmp_path / "g4.png", "wb") as fh:
        png.Writer(W, H, greyscale=True, bitdepth=4, interlace=True).write(fh, grey4)
    im = read_image(tmp_path / "g4.png")
    assert (im.bit_depth, im.max_value) == (4, 15.0) and np.array_equal(im.codes[..., 0], grey4)
    sample = Path("/usr/share/doc/libpng-dev/examples/pngtest.png")  # libpng's own (Adam7)
    if sample.exists():
        im = read_image(sample)
        assert im.shape[2] in (1, 3) and im.codes is not None


def test_png_16bit_from_opencv(tmp_path):
    cv2.imwrite(str(tmp_path / "cv16.png"), RGB16)  # OpenCV stores BGR
    im = read_image(tmp_path / "cv16.png")
    assert im.bit_depth == 16 and im.max_value == 65535.0
    assert np.array_equal(im.codes, RGB16[..., ::-1])
    cv2.imwrite(str(tmp_path / "cvg16.png"), GREY16)
    im = read_image(tmp_path / "cvg16.png")
    assert im.shape == (H, W, 1) and np.array_equal(im.codes[..., 0], GREY16)


def test_tiff_opencv_lzw_predictor(tmp_path):
    # OpenCV writes LZW + horizontal predictor: our pure-Python LZW (no imagecodecs) decodes it
    cv2.imwrite(str(tmp_path / "cv16.tif"), RGB16)
    with tifffile.TiffFile(tmp_path / "cv16.tif") as t:
        assert int(t.pages[0].compression) == 5 and int(t.pages[0].predictor) == 2
    im = read_image(tmp_path / "cv16.tif")
    assert (im.format, im.bit_depth) == ("tiff", 16) and np.array_equal(im.codes, RGB16[..., ::-1])
    cv2.imwrite(str(tmp_path / "cv8g.tif"), RGB8[..., 0])
    assert np.array_equal(read_image(tmp_path / "cv8g.tif").codes[..., 0], RGB8[..., 0])


@pytest.mark.parametrize("compression", ["tiff_lzw", "packbits", "tiff_adobe_deflate", None])
def test_tiff_pillow_compressions(tmp_path, compression):
    path = tmp_path / f"pil_{compression}.tif"
    Image.fromarray(RGB8).save(path, compression=compression)
    assert np.array_equal(read_image(path).codes, RGB8)


def test_tiff_pillow_palette_and_rgba(tmp_path):
    idx = (RGB8[..., 2] % 8).astype(np.uint8)
    p = Image.fromarray(idx, "P")
    palette = RNG.integers(0, 256, (8, 3), dtype=np.uint8)
    p.putpalette(palette.ravel().tolist())
    p.save(tmp_path / "pal.tif")
    im = read_image(tmp_path / "pal.tif")
    # TIFF colour maps are 16-bit: Pillow writes value·256 (not ·257), as the file then says
    assert im.bit_depth == 16 and np.array_equal(im.codes, palette[idx].astype(np.uint16) * 256)
    Image.fromarray(np.dstack([RGB8, RGB8[..., 0]]), "RGBA").save(tmp_path / "rgba.tif")
    im = read_image(tmp_path / "rgba.tif")
    assert np.array_equal(im.codes, RGB8) and np.array_equal(im.alpha, RGB8[..., 0])


def test_tiff_tifffile_tiles_planar_float(tmp_path):
    tifffile.imwrite(
        tmp_path / "tiled.tif", RGB16, tile=(16, 16), compression="zlib", photometric="rgb"
    )
    assert np.array_equal(read_image(tmp_path / "tiled.tif").codes, RGB16)
    tifffile.imwrite(
        tmp_path / "planar.tif",
        np.moveaxis(RGB16, -1, 0),
        planarconfig="separate",
        photometric="rgb",
        compression="lzma",
        rowsperstrip=5,
    )
    assert np.array_equal(read_image(tmp_path / "planar.tif").codes, RGB16)
    f32 = RNG.random((H, W, 3)).astype(np.float32) * 7
    tifffile.imwrite(tmp_path / "f32.tif", f32, photometric="rgb", compression="zlib")
    im = read_image(tmp_path / "f32.tif")
    assert im.is_float and im.codes is None and im.bit_depth == 32
    np.testing.assert_array_equal(im.pixels, f32)
    tifffile.imwrite(tmp_path / "g.tif", GREY16, photometric="minisblack", tile=(32, 32))
    assert np.array_equal(read_image(tmp_path / "g.tif").codes[..., 0], GREY16)


def test_exr_read_variants(tmp_path):
    import OpenEXR

    f32 = RNG.random((H, W, 3)).astype(np.float32)
    hdr = {"type": OpenEXR.scanlineimage}
    with OpenEXR.File(hdr, {"RGBA": np.dstack([f32, f32[..., :1]]).astype(np.float16)}) as f:
        f.write(str(tmp_path / "half.exr"))
    im = read_image(tmp_path / "half.exr")
    assert im.bit_depth == 16 and im.is_float and im.alpha is not None
    np.testing.assert_allclose(im.pixels, f32, atol=1e-3)  # half precision
    # contiguous copies: the OpenEXR binding ignores the strides of a view
    chans = {k: np.ascontiguousarray(f32[..., i]) for i, k in enumerate("XYZ")}
    with OpenEXR.File(hdr, chans) as f:
        f.write(str(tmp_path / "xyz.exr"))
    np.testing.assert_array_equal(read_image(tmp_path / "xyz.exr").pixels, f32)


def test_writers_round_trip_and_other_readers(tmp_path):
    path = write_tiff16(tmp_path / "frame.tif", RGB16)
    assert np.array_equal(read_image(path).codes, RGB16)
    assert np.array_equal(cv2.imread(str(path), cv2.IMREAD_UNCHANGED), RGB16[..., ::-1])
    write_tiff16(tmp_path / "grey.tif", GREY16.astype(float))
    assert np.array_equal(read_image(tmp_path / "grey.tif").codes[..., 0], GREY16)
    with pytest.raises(ValueError):
        write_tiff16(tmp_path / "bad.tif", np.full((2, 2), 70000.0))
    assert not (tmp_path / "bad.tif").exists()
    data = RNG.random((H, W, 3)).astype(np.float32)
    data[0, 0] = np.nan
    write_exr(tmp_path / "o.exr", data, comment="XYZ", chromaticities=XYZ_CHROMATICITIES)
    back = read_image(tmp_path / "o.exr").pixels
    np.testing.assert_array_equal(back, data)  # NaN stays NaN (equal_nan by default here)
    header = read_exr_header(tmp_path / "o.exr")
    assert header["comment"] == "XYZ"
    np.testing.assert_allclose(header["chromaticities"], XYZ_CHROMATICITIES, rtol=1e-7)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp left


def test_lzw_decoder_against_pillow(tmp_path):
    # a long, repetitive strip: the table fills past 511/1023/2047 codes and is cleared
    rows = np.tile(np.arange(256, dtype=np.uint8), (400, 4))
    rows[::7] = RNG.integers(0, 256, (rows[::7].shape), dtype=np.uint8)
    Image.fromarray(rows).save(tmp_path / "l.tif", compression="tiff_lzw")
    with tifffile.TiffFile(tmp_path / "l.tif") as t:
        page = t.pages[0]
        fh = t.filehandle
        out = b""
        for off, n in zip(page.dataoffsets, page.databytecounts, strict=True):
            fh.seek(off)
            out += lzw_decode(fh.read(n))
    assert out == rows.tobytes()


def test_bad_files(tmp_path):
    (tmp_path / "note.png").write_text("not an image")
    with pytest.raises(BadInput, match="note.png: is not a PNG, TIFF or OpenEXR"):
        read_image(tmp_path / "note.png")
    with pytest.raises(BadInput, match="missing.tif: cannot be read"):
        read_image(tmp_path / "missing.tif")
    Image.fromarray(RGB8).save(tmp_path / "full.png")
    data = (tmp_path / "full.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(BadInput, match="cut.png: is not a readable PNG"):
        read_image(tmp_path / "cut.png")
    Image.fromarray(RGB8).save(tmp_path / "jpeg.tif", compression="jpeg")
    with pytest.raises(BadInput, match="jpeg.tif: uses TIFF compression JPEG.*imagecodecs"):
        read_image(tmp_path / "jpeg.tif")
    shutil.copy(tmp_path / "full.png", tmp_path / "copy.tif")  # name says TIFF, content PNG
    assert read_image(tmp_path / "copy.tif").format == "png"
