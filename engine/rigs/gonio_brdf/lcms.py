"""A small ctypes binding to LittleCMS 2 (``liblcms2.so.2``), floating point only where it can.

Pillow's ``ImageCms`` is 8/16-bit, which an HDR pipeline cannot use; this binding hands numpy
arrays to ``cmsDoTransform`` in one call (vectorised in C). The encodings LittleCMS uses for
the formats here (lcms2 ``cmspack.c``; checked against closed forms in
tests/test_gonio_brdf_icc.py):

- ``TYPE_RGB_DBL`` / ``TYPE_RGB_FLT``: device RGB 0..1;
- ``TYPE_XYZ_DBL``: ``cmsCIEXYZ``, the PCS with the D50 white at Y = 1 (0 .. 1.99997);
- ``TYPE_LAB_DBL``: ``cmsCIELab`` (L* 0..100) relative to D50;
- ``TYPE_CMYK_DBL``: CMYK in **percent**, 0..100 (LittleCMS's float ink encoding);
- ``TYPE_RGB_8`` / ``TYPE_CMYK_16``: integer encodings (0..255, 0..65535).

Float transforms are not resampled into 16-bit tables by LittleCMS's optimiser (it only
optimises integer pipelines), so a float transform evaluates the profile's own curves,
matrices and cLUT interpolation in floating point — single precision (cmsFloat32Number):
about 1e-7 relative, against 1.5e-5 steps of a 16-bit path.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from pathlib import Path

import numpy as np

from ...errors import BadInput

# Intents and flags (lcms2.h).
INTENT_PERCEPTUAL = 0
INTENT_RELATIVE_COLORIMETRIC = 1
INTENT_SATURATION = 2
INTENT_ABSOLUTE_COLORIMETRIC = 3
INTENTS = {
    "perceptual": INTENT_PERCEPTUAL,
    "relative": INTENT_RELATIVE_COLORIMETRIC,
    "saturation": INTENT_SATURATION,
    "absolute": INTENT_ABSOLUTE_COLORIMETRIC,
}
FLAGS_NOCACHE = 0x0040
FLAGS_NOOPTIMIZE = 0x0100
FLAGS_GAMUTCHECK = 0x1000
FLAGS_SOFTPROOFING = 0x4000
LCMS_USED_AS_INPUT = 0
LCMS_USED_AS_OUTPUT = 1
LCMS_USED_AS_PROOF = 2

# Pixel types and format words (lcms2.h macros).
PT_XYZ, PT_RGB, PT_CMYK, PT_LAB = 9, 4, 6, 10


def _fmt(colorspace: int, channels: int, nbytes: int, is_float: bool) -> int:
    return (int(is_float) << 22) | (colorspace << 16) | (channels << 3) | nbytes


TYPE_RGB_8 = _fmt(PT_RGB, 3, 1, False)
TYPE_RGB_DBL = _fmt(PT_RGB, 3, 0, True)
TYPE_RGB_FLT = _fmt(PT_RGB, 3, 4, True)
TYPE_XYZ_DBL = _fmt(PT_XYZ, 3, 0, True)
TYPE_LAB_DBL = _fmt(PT_LAB, 3, 0, True)
TYPE_CMYK_16 = _fmt(PT_CMYK, 4, 2, False)
TYPE_CMYK_DBL = _fmt(PT_CMYK, 4, 0, True)


def signature(text: str) -> int:
    """A four-character ICC signature as LittleCMS returns it (big-endian integer)."""
    return int.from_bytes(text.encode("ascii"), "big")


def signature_text(value: int) -> str:
    return int(value).to_bytes(4, "big").decode("ascii", "replace")


class CIExyY(ctypes.Structure):
    _fields_ = [("x", ctypes.c_double), ("y", ctypes.c_double), ("Y", ctypes.c_double)]


class CIExyYTRIPLE(ctypes.Structure):
    _fields_ = [("Red", CIExyY), ("Green", CIExyY), ("Blue", CIExyY)]


_LIB: ctypes.CDLL | None = None
_ERRORS: list[str] = []
_HANDLER = None  # keep the callback alive


def library() -> ctypes.CDLL:
    """liblcms2 with argument types declared; BadInput naming the package when it is missing."""
    global _LIB, _HANDLER
    if _LIB is not None:
        return _LIB
    name = os.environ.get("ACQLAB_LCMS2") or ctypes.util.find_library("lcms2") or "liblcms2.so.2"
    try:
        lib = ctypes.CDLL(name)
    except OSError as exc:
        raise BadInput(
            f"LittleCMS 2 (liblcms2.so.2) not found ({exc}): the ICC path needs it; install it "
            "with 'apt-get install liblcms2-2' (set ACQLAB_LCMS2 to pick a file)"
        ) from exc
    vp, u32, i32 = ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int
    decl = {
        "cmsOpenProfileFromFile": (vp, [ctypes.c_char_p, ctypes.c_char_p]),
        "cmsCloseProfile": (i32, [vp]),
        "cmsCreate_sRGBProfile": (vp, []),
        "cmsCreateXYZProfile": (vp, []),
        "cmsCreateLab4Profile": (vp, [vp]),
        "cmsCreateRGBProfile": (
            vp,
            [ctypes.POINTER(CIExyY), ctypes.POINTER(CIExyYTRIPLE), ctypes.POINTER(vp * 3)],
        ),
        "cmsBuildParametricToneCurve": (vp, [vp, i32, ctypes.POINTER(ctypes.c_double)]),
        "cmsFreeToneCurve": (None, [vp]),
        "cmsCreateTransform": (vp, [vp, u32, vp, u32, u32, u32]),
        "cmsCreateProofingTransform": (vp, [vp, u32, vp, u32, vp, u32, u32, u32]),
        "cmsDoTransform": (None, [vp, vp, vp, u32]),
        "cmsDeleteTransform": (None, [vp]),
        "cmsGetDeviceClass": (u32, [vp]),
        "cmsGetColorSpace": (u32, [vp]),
        "cmsGetPCS": (u32, [vp]),
        "cmsIsIntentSupported": (u32, [vp, u32, u32]),
        "cmsIsCLUT": (u32, [vp, u32, u32]),
        "cmsIsMatrixShaper": (u32, [vp]),
        "cmsSetAlarmCodes": (None, [ctypes.POINTER(ctypes.c_uint16 * 16)]),
        "cmsSaveProfileToFile": (i32, [vp, ctypes.c_char_p]),
        "cmsGetEncodedCMMversion": (i32, []),
    }
    for fname, (res, args) in decl.items():
        fn = getattr(lib, fname)
        fn.restype, fn.argtypes = res, args
    handler_t = ctypes.CFUNCTYPE(None, vp, u32, ctypes.c_char_p)

    def _record(_ctx, _code, text):  # LittleCMS otherwise prints nothing and returns NULL
        _ERRORS.append(text.decode("utf-8", "replace") if text else "")

    _HANDLER = handler_t(_record)
    lib.cmsSetLogErrorHandler.restype, lib.cmsSetLogErrorHandler.argtypes = None, [handler_t]
    lib.cmsSetLogErrorHandler(_HANDLER)
    _LIB = lib
    return lib


def last_errors() -> str:
    out = "; ".join(e for e in _ERRORS if e)
    _ERRORS.clear()
    return out


class Profile:
    """An open LittleCMS profile handle (closed on ``close()`` / garbage collection)."""

    def __init__(self, handle: int, what: str):
        if not handle:
            raise BadInput(f"{what}: LittleCMS could not open it ({last_errors() or 'no reason'})")
        self.handle, self.what = handle, what

    @classmethod
    def open(cls, path: str | os.PathLike) -> Profile:
        path = Path(path)
        if not path.is_file():
            raise BadInput(f"{path}: no such ICC profile file")
        _ERRORS.clear()
        return cls(library().cmsOpenProfileFromFile(os.fsencode(path), b"r"), str(path))

    @classmethod
    def srgb(cls) -> Profile:
        return cls(library().cmsCreate_sRGBProfile(), "built-in sRGB")

    @classmethod
    def xyz(cls) -> Profile:
        return cls(library().cmsCreateXYZProfile(), "built-in XYZ (D50 PCS)")

    @classmethod
    def lab(cls) -> Profile:
        return cls(library().cmsCreateLab4Profile(None), "built-in CIELAB (D50)")

    @classmethod
    def rgb(cls, white_xy, primaries_xy, trc_params, what: str) -> Profile:
        """A matrix/shaper RGB profile: white and primaries (x, y), an ICC parametric TRC
        (type 4: Y = (aX + b)^g for X ≥ d, cX otherwise; ``trc_params`` = (g, a, b, c, d))."""
        lib = library()
        wp = CIExyY(white_xy[0], white_xy[1], 1.0)
        prim = CIExyYTRIPLE(*(CIExyY(x, y, 1.0) for x, y in primaries_xy))
        params = (ctypes.c_double * 5)(*trc_params)
        curve = lib.cmsBuildParametricToneCurve(None, 4, params)
        try:
            curves = (ctypes.c_void_p * 3)(curve, curve, curve)
            handle = lib.cmsCreateRGBProfile(ctypes.byref(wp), ctypes.byref(prim), curves)
        finally:
            lib.cmsFreeToneCurve(curve)
        return cls(handle, what)

    @property
    def device_class(self) -> str:
        return signature_text(library().cmsGetDeviceClass(self.handle))

    @property
    def colour_space(self) -> str:
        return signature_text(library().cmsGetColorSpace(self.handle)).strip()

    @property
    def pcs(self) -> str:
        return signature_text(library().cmsGetPCS(self.handle)).strip()

    def supports(self, intent: int, direction: int) -> bool:
        return bool(library().cmsIsIntentSupported(self.handle, intent, direction))

    def has_clut(self, intent: int, direction: int) -> bool:
        return bool(library().cmsIsCLUT(self.handle, intent, direction))

    def save(self, path: str | os.PathLike) -> Path:
        if not library().cmsSaveProfileToFile(self.handle, os.fsencode(path)):
            raise BadInput(f"{path}: LittleCMS could not write the profile ({last_errors()})")
        return Path(path)

    def close(self) -> None:
        if self.handle:
            library().cmsCloseProfile(self.handle)
            self.handle = 0

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    def __enter__(self) -> Profile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_DTYPES = {
    TYPE_RGB_8: (np.uint8, 3),
    TYPE_RGB_DBL: (np.float64, 3),
    TYPE_RGB_FLT: (np.float32, 3),
    TYPE_XYZ_DBL: (np.float64, 3),
    TYPE_LAB_DBL: (np.float64, 3),
    TYPE_CMYK_16: (np.uint16, 4),
    TYPE_CMYK_DBL: (np.float64, 4),
}


class Transform:
    """A LittleCMS transform between two numpy pixel formats (see ``_DTYPES``)."""

    def __init__(
        self,
        src: Profile,
        in_fmt: int,
        dst: Profile,
        out_fmt: int,
        intent: int,
        flags: int = 0,
        proof: Profile | None = None,
        proof_intent: int | None = None,
    ):
        lib = library()
        _ERRORS.clear()
        if proof is None:
            h = lib.cmsCreateTransform(src.handle, in_fmt, dst.handle, out_fmt, intent, flags)
        else:
            h = lib.cmsCreateProofingTransform(
                src.handle,
                in_fmt,
                dst.handle,
                out_fmt,
                proof.handle,
                intent,
                INTENT_RELATIVE_COLORIMETRIC if proof_intent is None else proof_intent,
                flags,
            )
        if not h:
            raise BadInput(
                f"LittleCMS cannot build a transform {src.what} -> {dst.what}"
                + (f" (proof {proof.what})" if proof else "")
                + f" at intent {intent}: {last_errors() or 'unsupported combination'}"
            )
        self.handle, self.in_fmt, self.out_fmt = h, in_fmt, out_fmt

    def __call__(self, values: np.ndarray) -> np.ndarray:
        in_dtype, in_ch = _DTYPES[self.in_fmt]
        out_dtype, out_ch = _DTYPES[self.out_fmt]
        arr = np.ascontiguousarray(values, dtype=in_dtype)
        if arr.shape[-1] != in_ch:
            raise BadInput(f"expected pixel values with {in_ch} channels, got shape {arr.shape}")
        n = arr.size // in_ch
        if n >= 2**32:
            raise BadInput(f"{n} pixels: more than one LittleCMS call can take (2^32 - 1)")
        out = np.empty(arr.shape[:-1] + (out_ch,), dtype=out_dtype)
        if n:
            library().cmsDoTransform(self.handle, arr.ctypes.data, out.ctypes.data, n)
        return out

    def close(self) -> None:
        if self.handle:
            library().cmsDeleteTransform(self.handle)
            self.handle = 0

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def set_alarm_codes(codes) -> None:
    """The 16-bit output values LittleCMS writes for out-of-gamut pixels (gamut check)."""
    arr = (ctypes.c_uint16 * 16)(*[int(c) for c in codes] + [0] * (16 - len(codes)))
    library().cmsSetAlarmCodes(ctypes.byref(arr))
