"""Image files of the HDR path: PNG, TIFF and EXR in, 16-bit TIFF and float EXR out.

Readers (:func:`read_image`) return an :class:`Image`: the stored values as float32 in the
file's own units (DN for integer files: 0..255, 0..65535, or 0..2^b−1 for low-bit PNG grey;
floats as stored), the integer codes themselves for integer files, the bit depth and the
nominal maximum, and the alpha channel apart (never merged). Grey files have one channel;
palette files are expanded to RGB(A).

- **PNG** through ``pypng`` (pure Python): 1/2/4/8/16-bit grey, grey+alpha, RGB, RGBA,
  palette (with tRNS transparency), Adam7 interlaced. pypng's ``asDirect`` applies an sBIT
  chunk (a 16-bit file declaring 12 significant bits reads as 12-bit codes 0..4095); the
  bit depth says so. About 0.4 s (8-bit) / 0.9 s (16-bit) for 1.5 MP RGB on one core here.
- **TIFF** through ``tifffile`` (pure Python, numpy only): uint8/uint16/float32 (also
  float16/float64, uint32), grey (min-is-black), RGB, RGBA/extra samples, palette, contiguous
  or planar, strips or tiles, the first page of a multi-page file. Compressions that work
  without the binary ``imagecodecs`` package: none, deflate/zlib (8 and 32946), LZMA,
  PackBits, and LZW (5) through the pure-Python decoder below (about 1-2 MB/s; OpenCV and
  Pillow write LZW by default or on request), each with the horizontal predictor (2).
  JPEG, JPEG 2000, WebP, LERC, Zstandard and the floating-point predictor (3) need
  ``imagecodecs``: when it is installed tifffile uses it (and its faster LZW); when it is not,
  the reader says so (BadInput naming the file and the compression).
  ``Orientation`` tags are ignored (raw frames are stored as they come off the sensor).
- **EXR** through ``OpenEXR``: R/G/B(/A), X/Y/Z or a single Y channel, half or float.

Writers: :func:`write_tiff16` (the capture's raw frames: uint16 DN, deflate, grey or RGB),
:func:`write_exr` (float32 RGB channels with a comment, optional chromaticities). Both
atomic (:mod:`engine.atomic`): a file is complete or absent.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...atomic import atomic_path
from ...errors import BadInput

# EXR's convention for CIE XYZ data in R, G, B channels (ImfChromaticities / the OpenEXR
# "XYZ" colour space): primaries (1, 0), (0, 1), (0, 0), white (1/3, 1/3).
XYZ_CHROMATICITIES = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0 / 3.0, 1.0 / 3.0)


@dataclass(frozen=True)
class Image:
    """One image file read as float32 (H, W, C) in its own units, alpha apart."""

    path: str
    format: str  # "png" | "tiff" | "exr"
    pixels: np.ndarray  # (H, W, C) float32, C = 1 (grey) or 3
    codes: np.ndarray | None  # (H, W, C) uint8/uint16 integer codes; None for float files
    bit_depth: int  # bits per sample (16/32 for half/float files)
    max_value: float  # nominal full scale: 2**bits − 1 for integers, 1.0 for floats
    is_float: bool
    alpha: np.ndarray | None = None  # (H, W) float32 in the same units, or None

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.pixels.shape)  # type: ignore[return-value]

    def normalised(self) -> np.ndarray:
        """pixels / max_value (integer files 0..1; float files as stored)."""
        return self.pixels / np.float32(self.max_value)


def _bad(path, why: str) -> BadInput:
    return BadInput(f"{path}: {why}")


def read_image(path: str | os.PathLike) -> Image:
    """Read a PNG, TIFF or EXR file (by its signature, not its name)."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            magic = fh.read(8)
    except OSError as exc:
        raise _bad(p, f"cannot be read ({exc.strerror or exc})") from exc
    if magic.startswith(b"\x89PNG\r\n\x1a\n"):
        return _read_png(p)
    if magic[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return _read_tiff(p)
    if magic[:4] == b"\x76\x2f\x31\x01":
        return _read_exr(p)
    raise _bad(p, "is not a PNG, TIFF or OpenEXR file (unknown signature); allowed: PNG, TIFF, EXR")


def _finish(path, fmt, arr: np.ndarray, bits: int, is_float: bool, n_colour: int) -> Image:
    """Split alpha, set codes and the nominal maximum."""
    if arr.ndim == 2:
        arr = arr[:, :, None]
    alpha = None
    if arr.shape[2] > n_colour:
        alpha = arr[:, :, n_colour].astype(np.float32)
        arr = arr[:, :, :n_colour]
    if arr.shape[2] not in (1, 3):
        raise _bad(path, f"has {arr.shape[2]} colour channels; expected 1 (grey) or 3 (RGB)")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise _bad(path, f"is empty ({arr.shape[1]}×{arr.shape[0]} pixels)")
    codes = None
    if not is_float:
        codes_dtype = np.uint8 if bits <= 8 else np.uint16
        if bits > 16:
            codes_dtype = np.uint32
        codes = np.ascontiguousarray(arr, dtype=codes_dtype)
    pixels = np.ascontiguousarray(arr, dtype=np.float32)
    max_value = 1.0 if is_float else float(2**bits - 1)
    return Image(str(path), fmt, pixels, codes, bits, max_value, is_float, alpha)


# --- PNG -------------------------------------------------------------------------------------


def _read_png(path: Path) -> Image:
    import png  # pypng

    try:
        width, height, rows, info = png.Reader(filename=str(path)).asDirect()
        flat = np.vstack([np.asarray(r) for r in rows])
    except (png.Error, ValueError, OSError, EOFError) as exc:
        raise _bad(path, f"is not a readable PNG ({exc})") from exc
    planes = int(info["planes"])
    bits = int(info["bitdepth"])
    arr = flat.reshape(height, width, planes)
    n_colour = 1 if info["greyscale"] else 3
    return _finish(path, "png", arr, bits, False, n_colour)


# --- TIFF ------------------------------------------------------------------------------------


def lzw_decode(data: bytes, out=None) -> bytes:
    """TIFF LZW (compression 5) in pure Python: MSB-first codes of 9-12 bits, early change.

    For tifffile when ``imagecodecs`` is missing (tifffile then has no LZW). Codes are read
    from a 24-bit window (a code of ≤ 12 bits at any bit offset fits).
    """
    del out
    table: list[bytes] = [bytes([i]) for i in range(256)] + [b"", b""]
    result = bytearray()
    nbits = len(data) * 8
    padded = bytes(data) + b"\x00\x00\x00"
    bitpos = 0
    width = 9
    mask = 511
    prev = b""
    next_switch = 511
    append = table.append
    from_bytes = int.from_bytes
    while bitpos + width <= nbits:
        byte = bitpos >> 3
        code = (from_bytes(padded[byte : byte + 3], "big") >> (24 - (bitpos & 7) - width)) & mask
        bitpos += width
        if code == 257:
            break
        if code == 256:
            del table[258:]
            width, mask, next_switch = 9, 511, 511
            prev = b""
            continue
        if not prev:
            entry = table[code]
            result += entry
            prev = entry
            continue
        if code < len(table):
            entry = table[code]
            append(prev + entry[:1])
        else:
            entry = prev + prev[:1]
            append(entry)
        result += entry
        prev = entry
        if len(table) >= next_switch and width < 12:
            width += 1
            mask = (1 << width) - 1
            next_switch = (1 << width) - 1
    return bytes(result)


def _tifffile():
    import tifffile

    decompressors = tifffile.TIFF.DECOMPRESSORS
    try:
        decompressors[5]
    except KeyError:
        # no imagecodecs: give tifffile our LZW decoder (its codec table is a plain dict)
        codecs = getattr(decompressors, "_codecs", None)
        if isinstance(codecs, dict):
            codecs[5] = lzw_decode
    return tifffile


def _read_tiff(path: Path) -> Image:
    tifffile = _tifffile()
    try:
        with tifffile.TiffFile(str(path)) as tif:
            if not tif.pages:
                raise _bad(path, "is a TIFF without images")
            page = tif.pages.first
            photometric = int(page.photometric)
            arr = page.asarray()
            axes = page.axes
            colormap = page.colormap
            bits = int(page.bitspersample)
            kind = page.dtype.kind if page.dtype is not None else "?"
            compression = page.compression
    except BadInput:
        raise
    except (ValueError, KeyError, NotImplementedError) as exc:
        msg = str(exc)
        if "imagecodecs" in msg:
            raise _bad(
                path,
                f"uses TIFF compression {compression_name(path)} which needs the 'imagecodecs' "
                "package (not installed); without it: none, deflate, LZMA, PackBits, LZW",
            ) from exc
        raise _bad(path, f"is not a readable TIFF ({msg})") from exc
    except Exception as exc:  # tifffile raises many kinds on broken files
        raise _bad(path, f"is not a readable TIFF ({type(exc).__name__}: {exc})") from exc
    del compression
    # bring the samples axis last: tifffile's axes are e.g. "YX", "YXS", "SYX"
    if "S" in axes and axes.index("S") != len(axes) - 1:
        arr = np.moveaxis(arr, axes.index("S"), -1)
    while arr.ndim > 3:  # leading axes (e.g. "QYXS", or the planes of a volume): the first
        arr = arr[0]
    if photometric == 3:  # palette: colormap (3, 2**bits) uint16
        if colormap is None:
            raise _bad(path, "is a palette TIFF without a colour map")
        cmap = np.asarray(colormap)
        arr = np.moveaxis(cmap[:, arr.astype(np.intp)], 0, -1)
        bits = 16
        kind = "u"
    if photometric == 0:  # min-is-white
        raise _bad(
            path, "is a min-is-white TIFF; expected min-is-black grey, RGB or palette images"
        )
    if photometric not in (0, 1, 2, 3):
        raise _bad(
            path,
            f"has TIFF photometric interpretation {photometric}; allowed: grey (1), RGB (2), "
            "palette (3)",
        )
    is_float = kind == "f"
    if kind not in "uf":
        raise _bad(path, f"has samples of type {arr.dtype}; allowed: unsigned integer or float")
    n_colour = 1 if photometric == 1 else 3
    return _finish(path, "tiff", arr, bits, is_float, n_colour)


def compression_name(path: Path) -> str:
    tifffile = _tifffile()
    try:
        with tifffile.TiffFile(str(path)) as tif:
            c = tif.pages.first.compression
            return f"{c.name} ({int(c)})"
    except Exception:  # pragma: no cover - only for the message
        return "(unknown)"


# --- EXR -------------------------------------------------------------------------------------


def _read_exr(path: Path) -> Image:
    import OpenEXR

    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            channels = {k: np.asarray(v.pixels) for k, v in f.channels().items()}
    except Exception as exc:  # OpenEXR raises RuntimeError / OSError on broken files
        raise _bad(path, f"is not a readable OpenEXR file ({exc})") from exc
    for names in (("R", "G", "B"), ("X", "Y", "Z"), ("Y",), ("L",)):
        if all(n in channels for n in names):
            break
    else:
        raise _bad(
            path,
            f"has channels {sorted(channels)}; expected R, G, B (and A), X, Y, Z, or Y alone",
        )
    arr = np.stack([channels[n] for n in names], axis=-1)
    bits = 16 if arr.dtype == np.float16 else 32
    if "A" in channels:
        arr = np.concatenate([arr, channels["A"][..., None].astype(arr.dtype)], axis=-1)
    if arr.dtype.kind == "u":
        raise _bad(path, "has unsigned-integer channels; expected half or float")
    return _finish(path, "exr", arr, bits, True, len(names))


# --- writers ---------------------------------------------------------------------------------


def write_tiff16(path: str | os.PathLike, dn: np.ndarray) -> Path:
    """A 16-bit TIFF of DN values (H, W) grey or (H, W, 3) RGB, deflate-compressed, atomic.

    Values are rounded and must lie in 0..65535 (ValueError otherwise: a caller's bug).
    """
    import tifffile

    a = np.asarray(dn)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)):
        raise ValueError(f"write_tiff16: shape {a.shape}; expected (H, W) or (H, W, 3)")
    if a.dtype != np.uint16:
        if not np.all(np.isfinite(a)) or a.min() < 0 or a.max() > 65535.5:
            raise ValueError("write_tiff16: values must be finite and within 0..65535")
        a = np.round(a).astype(np.uint16)
    path = Path(path)
    with atomic_path(path) as tmp:
        tifffile.imwrite(
            str(tmp),
            a,
            photometric="rgb" if a.ndim == 3 else "minisblack",
            compression="zlib",
            metadata=None,
        )
    return path


def write_exr(
    path: str | os.PathLike,
    rgb: np.ndarray,
    *,
    comment: str = "",
    chromaticities: tuple[float, ...] | None = None,
    attributes: dict[str, str] | None = None,
) -> Path:
    """A float32 EXR with R, G, B (ZIP), a ``comment`` and optional chromaticities, atomic.

    Non-finite values are written as they are (NaN marks unresolved pixels of a merge).
    """
    import OpenEXR

    a = np.ascontiguousarray(rgb, dtype=np.float32)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"write_exr: shape {a.shape}; expected (H, W, 3)")
    header: dict = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    if comment:
        header["comment"] = comment
    if chromaticities is not None:
        if len(chromaticities) != 8 or not all(math.isfinite(c) for c in chromaticities):
            raise ValueError("write_exr: chromaticities are 8 finite numbers")
        header["chromaticities"] = tuple(float(c) for c in chromaticities)
    for key, value in (attributes or {}).items():
        header[key] = str(value)
    path = Path(path)
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, {"RGB": a}) as f:
            f.write(str(tmp))
    return path


def read_exr_header(path: str | os.PathLike) -> dict:
    """The header of an EXR file (for tests and tools)."""
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        return dict(f.header())
