"""The thesis' ICC path (§3.2, §5.4): an ArgyllCMS input profile, applied with LittleCMS.

The thesis built an ICC input profile from a chart photograph (Colorchecker DC, ProfileMaker)
and converted each exposure's device values through it, relative colorimetric, into the PCS
(CIE XYZ, D50) before the HDR merge (§5.3). Here:

- :func:`build_input_profile`: device RGB of the chart patches and their reference XYZ (D50)
  → a CGATS ``.ti3`` (``DEVICE_CLASS "INPUT"``, ``RGB_R/G/B`` and ``XYZ_X/Y/Z`` on Argyll's
  0..100 scales) → ArgyllCMS ``colprof`` → an ICC input ('scnr') profile.
- :func:`device_to_pcs_xyz`: device RGB (…, 3) in 0..1 → PCS XYZ (…, 3), D50, **Y of the
  perfect diffuser = 1**, through LittleCMS at the relative colorimetric intent in floating
  point (one ``cmsDoTransform`` call over the whole array; lcms.py).
- :func:`check_input_profile`: BadInput unless the file is a readable ICC profile of device
  class 'scnr' (input) with an RGB data colour space.
- :func:`argyll_available` / :func:`require_argyll`: whether ``colprof`` is on PATH, and a
  BadInput naming the Debian package and the install command when it is not (the float path,
  colour_chart.py, does not need it).

Scale. The profile is built with ``-ua`` (Argyll: "force absolute intent" for an input
profile): the media white point is D50 at Y = 1 and the relative colorimetric tables return
the reference XYZ as given, so the perfect diffuser stays at Y = 1 (the model's space,
docs/gonio-brdf-interfaces.md) instead of the chart's brightest patch (white 9.5, Y ≈ 0.9)
being stretched to Y = 1 as an ordinary relative-colorimetric input profile would.

HDR. An ICC input profile covers device values 0..1 only. As in the thesis, it is applied to
each exposure's (linear, normalised) device values *before* the merge, so every value handed
to :func:`device_to_pcs_xyz` is in 0..1; values outside (or NaN) raise BadInput rather than
being silently clipped by the cLUT or extrapolated by the shaper curves.
:func:`to_xyz_callable` gives the ``to_xyz`` of ``hdr.merge_device_images`` (Y on 0..100).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ...atomic import atomic_path
from ...errors import BadInput
from . import lcms

INSTALL_HINT = (
    "install ArgyllCMS: 'sudo apt-get install argyll' (Debian/Ubuntu; `make setup` runs "
    "tools/ensure_argyll.sh), or put ArgyllCMS's colprof on PATH"
)

# colprof -a algorithms for an RGB input profile (Argyll's names).
ALGORITHMS = {
    "l": "Lab cLUT",
    "x": "XYZ cLUT",
    "g": "gamma + matrix",
    "s": "shaper + matrix",
    "m": "matrix only",
}
QUALITIES = ("l", "m", "h", "u")
# Measured on the simulated Nikon 5100 chart (docs/gonio-brdf-colour.md): shaper + matrix is
# the default (smooth, extrapolates sensibly from 24 patches); the cLUT fits the chart closer
# but is a training error on 24 points.
DEFAULT_ALGORITHM = "s"


def argyll_available() -> bool:
    """True when ArgyllCMS's ``colprof`` is on PATH."""
    return shutil.which("colprof") is not None


def require_argyll(what: str = "the ICC path") -> str:
    """The path of ``colprof``, or BadInput naming the package and the install command."""
    exe = shutil.which("colprof")
    if exe is None:
        raise BadInput(
            f"{what} needs ArgyllCMS (the Debian package `argyll`): `colprof` is not on PATH; "
            f"{INSTALL_HINT}. The float characterisation (fit.characterisation = "
            "'finlayson2015_rp2' etc.) works without it."
        )
    return exe


def _cgats_string(text: str) -> str:
    return '"' + str(text).replace('"', "'") + '"'


def write_ti3(
    path: str | Path,
    device: np.ndarray,
    xyz_100: np.ndarray,
    names: Sequence[str],
    device_class: str = "INPUT",
    colour_rep: str = "XYZ_RGB",
    device_fields: Sequence[str] = ("RGB_R", "RGB_G", "RGB_B"),
    extra_keywords: dict[str, str] | None = None,
) -> Path:
    """A CGATS ``.ti3`` for colprof: device values on 0..100, XYZ on 0..100 (Argyll's scales)."""
    device = np.asarray(device, dtype=float)
    xyz_100 = np.asarray(xyz_100, dtype=float)
    fields = ["SAMPLE_ID", "SAMPLE_NAME", *device_fields, "XYZ_X", "XYZ_Y", "XYZ_Z"]
    lines = [
        "CTI3",
        "",
        'DESCRIPTOR "Argyll Calibration Target chart information 3"',
        'ORIGINATOR "Acquisition Lab (engine/rigs/gonio_brdf/icc.py)"',
        f'DEVICE_CLASS "{device_class}"',
        f'COLOR_REP "{colour_rep}"',
    ]
    for key, value in (extra_keywords or {}).items():
        lines += [f'KEYWORD "{key}"', f'{key} "{value}"']
    lines += [
        "",
        f"NUMBER_OF_FIELDS {len(fields)}",
        "BEGIN_DATA_FORMAT",
        " ".join(fields),
        "END_DATA_FORMAT",
        "",
        f"NUMBER_OF_SETS {len(device)}",
        "BEGIN_DATA",
    ]
    for i, (d, x) in enumerate(zip(device, xyz_100, strict=True)):
        vals = " ".join(f"{v:.6f}" for v in (*d, *x))
        lines.append(f"{i + 1} {_cgats_string(names[i])} {vals}")
    lines.append("END_DATA")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="ascii", errors="replace")
    return path


def run_colprof(args: Sequence[str], ti3: Path, out_icc: Path, timeout_s: float = 600) -> str:
    """``colprof ARGS`` on ``ti3``, the profile moved to ``out_icc``; returns colprof's output.

    colprof takes a base name (``base.ti3`` in, ``base.icc`` out) and treats dots in it as an
    extension, so it runs on a copy named ``profile.ti3`` in a temporary folder.
    """
    exe = require_argyll()
    with tempfile.TemporaryDirectory(prefix="acqlab-colprof-") as tmp:
        work = Path(tmp, "profile.ti3")
        shutil.copyfile(ti3, work)
        proc = subprocess.run(
            [exe, *args, "profile"], capture_output=True, text=True, timeout=timeout_s, cwd=tmp
        )
        built = work.with_suffix(".icc")
        if proc.returncode != 0 or not built.is_file():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
            raise BadInput(f"colprof failed on {ti3} (rc {proc.returncode}): " + " | ".join(tail))
        out_icc.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(out_icc) as dst:
            shutil.copyfile(built, dst)
    return proc.stdout


def build_input_profile(
    device_rgb: np.ndarray,
    reference_xyz_d50: np.ndarray,
    patch_names: Sequence[str],
    out_path: str | Path,
    *,
    algorithm: str = DEFAULT_ALGORITHM,
    quality: str = "m",
    xyz_scale: float = 1.0,
    description: str | None = None,
    extra_args: Sequence[str] = (),
) -> Path:
    """Build an ICC input profile with ArgyllCMS ``colprof`` and return its path.

    ``device_rgb`` (N, 3): the chart patches' linear device values in 0..1 (the same scale the
    profile will later be applied to: an exposure's DN / DN_max after linearisation).
    ``reference_xyz_d50`` (N, 3): the patches' XYZ under D50 (spectrophotometer values) with
    the perfect diffuser at Y = ``xyz_scale`` (1 by default; pass 100 for Y on 0..100).
    ``algorithm``: a key of :data:`ALGORITHMS` (colprof ``-a``); ``quality``: ``l m h u``
    (colprof ``-q``). Runs ``colprof -v -ua -q Q -a A`` (``-ua``: the absolute scale is kept,
    module docstring). The ``.ti3`` is kept beside the profile (``out_path`` with ``.ti3``).
    """
    device = np.asarray(device_rgb, dtype=float)
    xyz = np.asarray(reference_xyz_d50, dtype=float) * (100.0 / float(xyz_scale))
    problems = []
    if device.ndim != 2 or device.shape[1] != 3:
        problems.append(f"device_rgb: expected shape (N, 3), got {device.shape}")
    if xyz.shape != device.shape:
        problems.append(f"reference_xyz_d50: expected shape {device.shape}, got {xyz.shape}")
    if len(patch_names) != len(device):
        problems.append(f"patch_names: {len(patch_names)} names for {len(device)} patches")
    if algorithm not in ALGORITHMS:
        problems.append(f"algorithm {algorithm!r}: allowed {sorted(ALGORITHMS)} ({ALGORITHMS})")
    if quality not in QUALITIES:
        problems.append(f"quality {quality!r}: allowed {list(QUALITIES)}")
    if not problems:
        if not (np.isfinite(device).all() and np.isfinite(xyz).all()):
            problems.append("device_rgb / reference_xyz_d50: non-finite values")
        elif device.min() < 0 or device.max() > 1:
            problems.append(
                f"device_rgb: values must be device values in 0..1, got {device.min():.4g}.."
                f"{device.max():.4g} (scale the chart exposure so no patch clips)"
            )
        if len(device) < 6:
            problems.append(f"{len(device)} patches: colprof needs at least 6")
    if problems:
        raise BadInput(problems)
    require_argyll("build_input_profile")
    out_path = Path(out_path)
    if out_path.suffix.lower() not in (".icc", ".icm"):
        raise BadInput(f"{out_path}: an ICC profile path ends in .icc or .icm")
    ti3 = write_ti3(out_path.with_suffix(".ti3"), device * 100.0, xyz, patch_names)
    desc = description or f"Acquisition Lab input profile ({ALGORITHMS[algorithm]})"
    args = ["-v", "-ua", "-q", quality, "-a", algorithm, "-D", desc, *extra_args]
    run_colprof(args, ti3, out_path)
    check_input_profile(out_path)
    return out_path


def check_input_profile(path: str | Path) -> Path:
    """BadInput unless ``path`` is a readable ICC input ('scnr') profile of an RGB device."""
    path = Path(path)
    allowed = "an ICC input profile (device class 'scnr') with an RGB colour space"
    if not path.is_file():
        raise BadInput(f"{path}: no such ICC profile; --colour needs {allowed}")
    head = path.read_bytes()[:40]
    if len(head) < 40 or head[36:40] != b"acsp":
        raise BadInput(f"{path}: not an ICC profile (no 'acsp' signature); expected {allowed}")
    with lcms.Profile.open(path) as prof:
        cls, space = prof.device_class, prof.colour_space
    names = {
        "scnr": "input",
        "mntr": "display",
        "prtr": "output (printer)",
        "link": "device link",
        "spac": "colour space",
        "abst": "abstract",
        "nmcl": "named colour",
    }
    problems = []
    if cls != "scnr":
        problems.append(f"device class '{cls}' ({names.get(cls, 'unknown')})")
    if space != "RGB":
        problems.append(f"colour space '{space}'")
    if problems:
        raise BadInput(
            f"{path}: an ICC profile with {' and '.join(problems)}; the camera characterisation "
            f"needs {allowed} (build one with icc.build_input_profile from a chart capture)"
        )
    return path


_TRANSFORMS: dict[tuple[str, float], lcms.Transform] = {}


def _transform(path: Path) -> lcms.Transform:
    key = (str(path.resolve()), path.stat().st_mtime)
    xf = _TRANSFORMS.get(key)
    if xf is None:
        with lcms.Profile.open(path) as src, lcms.Profile.xyz() as dst:
            xf = lcms.Transform(
                src, lcms.TYPE_RGB_DBL, dst, lcms.TYPE_XYZ_DBL, lcms.INTENT_RELATIVE_COLORIMETRIC
            )
        _TRANSFORMS[key] = xf
    return xf


def device_to_pcs_xyz(profile_path: str | Path, rgb: np.ndarray) -> np.ndarray:
    """Device RGB (…, 3) in 0..1 → PCS XYZ (…, 3), D50, Y of the perfect diffuser = 1.

    LittleCMS, relative colorimetric intent, float64 in and out (``TYPE_RGB_DBL`` →
    ``TYPE_XYZ_DBL``), one ``cmsDoTransform`` call. Values outside 0..1 or NaN → BadInput
    (an input profile covers 0..1; apply it per exposure before the HDR merge).
    """
    path = check_input_profile(profile_path)
    rgb = np.asarray(rgb, dtype=float)
    if rgb.shape[-1:] != (3,):
        raise BadInput(f"device RGB: expected shape (..., 3), got {rgb.shape}")
    if rgb.size:
        bad = ~np.isfinite(rgb) | (rgb < 0) | (rgb > 1)
        if bad.any():
            raise BadInput(
                f"device RGB for {path.name}: {int(bad.any(axis=-1).sum())} pixels outside 0..1 "
                f"or not finite (range {np.nanmin(rgb):.4g}..{np.nanmax(rgb):.4g}); an ICC input "
                "profile covers device values 0..1: apply it to each exposure before the HDR "
                "merge (icc.to_xyz_callable)"
            )
    return _transform(path)(rgb)


def to_xyz_callable(profile_path: str | Path) -> Callable[[np.ndarray], np.ndarray]:
    """``to_xyz`` for ``hdr.merge_device_images``: device RGB 0..1 → XYZ with Y on 0..100.

    Pixels outside 0..1 cannot reach it from a camera (DN / DN_max); saturated pixels are
    removed by the merge's validity rule afterwards.
    """
    path = check_input_profile(profile_path)

    def to_xyz(device: np.ndarray) -> np.ndarray:
        return device_to_pcs_xyz(path, device) * 100.0

    return to_xyz
