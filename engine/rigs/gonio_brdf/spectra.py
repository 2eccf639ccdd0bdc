"""Spectral primitives of the gonio BRDF rig: the grid, reflectances, lights, cameras, CMFs.

Every spectrum the rig hands to Mitsuba is sampled on :data:`WAVELENGTHS_NM` (380-730 nm every
5 nm, 71 nodes) as an ``irregular`` spectrum, which Mitsuba reads as the *piecewise-linear
interpolant* of the nodes and 0 outside [380, 730] nm (docs/gonio-brdf.md, "The spectral
check"). :func:`integrate` computes every analytic reference with the same interpolants: the
integral over [380, 730] of the product of the interpolants of its factors. It is exact
(Gauss-Legendre, 3 points per 5 nm interval: a product of up to five linear pieces is a
polynomial of degree ≤ 5); the 1 nm trapezoid rule the interfaces doc names differs from it
by < 1e-4 relative on the rig's spectra (tests/test_gonio_brdf_spectra.py).

Resampling of colour-science's tables onto the grid: linear interpolation of their own nodes
(the ColorChecker's 10 nm spectra, 1 nm CMFs and 5 nm illuminants/cameras), so the 10 nm
chart's linear interpolant is kept exactly.

Normalisations: :func:`light_spd` and :func:`d50` have ∫ S·ȳ dλ = 1, so a light of intensity
scale k has the same "luminous" strength whatever its SPD; :func:`cmfs` and
:func:`camera_sensitivities` are the tables' own values (unnormalised).
"""

from __future__ import annotations

import functools
import math
import re
import warnings
from pathlib import Path

import numpy as np

from ...errors import BadInput

WAVELENGTHS_NM = np.arange(380.0, 731.0, 5.0)
CHART = "BabelColor Average"
OBSERVER = "CIE 1931 2 Degree Standard Observer"
HMI_CCT_K = 5600.0
# A CSV reflectance must cover at least this range; [380, 400) and (700, 730] may be
# extended by the end values (a warning says so): the eye and the cameras see little there.
CSV_MIN_COVER_NM = (400.0, 700.0)


def _colour():
    import colour  # colour-science (a dev requirement until the rig is registered)

    return colour


# -------------------------------------------------------------------------------- integration

_GL_X, _GL_W = np.polynomial.legendre.leggauss(3)


@functools.lru_cache(maxsize=1)
def _quadrature() -> tuple[np.ndarray, np.ndarray]:
    """(Q, 71) interpolation matrix onto Gauss nodes of every interval, and (Q,) weights."""
    wl = WAVELENGTHS_NM
    h = np.diff(wl)
    t = 0.5 * (_GL_X + 1.0)  # position in each interval, 0..1
    n = wl.size
    rows = []
    weights = []
    for i in range(n - 1):
        for tj, wj in zip(t, _GL_W, strict=True):
            r = np.zeros(n)
            r[i] = 1.0 - tj
            r[i + 1] = tj
            rows.append(r)
            weights.append(0.5 * h[i] * wj)
    return np.array(rows), np.array(weights)


def integrate(values: np.ndarray, weights: np.ndarray, *more: np.ndarray) -> np.ndarray:
    """∫ v(λ)·w(λ)·… dλ over the grid of the interpolants' product (last axis, broadcast).

    Each argument (..., 71) on :data:`WAVELENGTHS_NM` is read as Mitsuba reads an
    ``irregular`` spectrum (piecewise linear between the nodes); extra factors (a light, a
    reflectance and a response: what specfilm integrates) multiply in as interpolants too, not
    as node products. Returns the broadcast leading shape.
    """
    interp, w = _quadrature()
    out = np.asarray(values, float) @ interp.T
    for f in (weights, *more):
        out = out * (np.asarray(f, float) @ interp.T)
    return out @ w


def integrate_trapezoid_1nm(*factors: np.ndarray) -> np.ndarray:
    """The same integral by the trapezoid rule on a 1 nm refinement (a cross-check)."""
    fine = np.arange(WAVELENGTHS_NM[0], WAVELENGTHS_NM[-1] + 0.5, 1.0)
    prod = 1.0
    for f in factors:
        f = np.asarray(f, float)
        prod = prod * np.apply_along_axis(lambda v: np.interp(fine, WAVELENGTHS_NM, v), -1, f)
    return np.trapz(prod, fine, axis=-1)


# -------------------------------------------------------------------------------- tables


def _on_grid(wavelengths: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation of a table onto the grid (end values held outside its range)."""
    return np.interp(WAVELENGTHS_NM, np.asarray(wavelengths, float), np.asarray(values, float))


def _sd_on_grid(sd) -> np.ndarray:
    return _on_grid(sd.wavelengths, sd.values)


@functools.lru_cache(maxsize=1)
def _cmfs() -> np.ndarray:
    msds = _colour().MSDS_CMFS[OBSERVER]
    return np.stack([_on_grid(msds.wavelengths, msds.values[:, k]) for k in range(3)])


def cmfs() -> np.ndarray:
    """CIE 1931 2° x̄, ȳ, z̄ on the grid, (3, 71)."""
    return _cmfs().copy()


def _unit_y(spd: np.ndarray) -> np.ndarray:
    return spd / integrate(spd, _cmfs()[1])


def d50() -> np.ndarray:
    """CIE D50 on the grid with ∫ D50·ȳ dλ = 1, (71,)."""
    return _unit_y(_sd_on_grid(_colour().SDS_ILLUMINANTS["D50"]))


def light_spd(name: str) -> np.ndarray:
    """A light's SPD on the grid with ∫ S·ȳ dλ = 1, (71,).

    ``"hmi"``: CIE daylight at 5600 K (the thesis' K5600 HMI lamp): the D-series SPD at the
    chromaticity ``CCT_to_xy_CIE_D(5600)`` (the CCT taken as given, without the 1.4388/1.4380
    rescaling of the D65 convention). Otherwise a key of ``colour.SDS_ILLUMINANTS`` ("D50",
    "D65", "A", "FL2", ...).
    """
    colour = _colour()
    if not isinstance(name, str):
        raise BadInput(f"light.spd: {name!r} is not a name; allowed: 'hmi' or an illuminant")
    if name.lower() == "hmi":
        xy = colour.temperature.CCT_to_xy_CIE_D(HMI_CCT_K)
        sd = colour.sd_CIE_illuminant_D_series(xy)
        return _unit_y(_sd_on_grid(sd))
    if name not in colour.SDS_ILLUMINANTS:
        raise BadInput(
            f"light.spd: {name!r} is not known; allowed: 'hmi' or one of "
            f"{sorted(colour.SDS_ILLUMINANTS)}"
        )
    return _unit_y(_sd_on_grid(colour.SDS_ILLUMINANTS[name]))


def camera_sensitivities(name: str) -> np.ndarray:
    """A camera's R, G, B spectral sensitivities on the grid, (3, 71) (table values)."""
    colour = _colour()
    table = colour.MSDS_CAMERA_SENSITIVITIES
    if name not in table:
        raise BadInput(f"camera.sensitivities: {name!r} is not known; allowed: {sorted(table)}")
    msds = table[name]
    return np.stack([_on_grid(msds.wavelengths, msds.values[:, k]) for k in range(3)])


# -------------------------------------------------------------------------------- reflectance


def reflectance(spec: str, rig_root: Path | None = None, key: str = "reflectance") -> np.ndarray:
    """A spectral reflectance on the grid, (71,) in [0, 1].

    ``"colourchecker:<patch name>"`` (BabelColor Average, case-insensitive) or ``"csv:<path>"``
    (relative to ``rig_root``; :func:`read_reflectance_csv` says what a file may hold).
    """
    if not isinstance(spec, str) or ":" not in spec:
        raise BadInput(f"{key}: {spec!r}; allowed: 'colourchecker:<patch name>' or 'csv:<path>'")
    kind, _, arg = spec.partition(":")
    kind = kind.strip().lower()
    if kind == "colourchecker":
        table = _colour().SDS_COLOURCHECKERS[CHART]
        names = {n.lower(): n for n in table}
        name = names.get(arg.strip().lower())
        if name is None:
            raise BadInput(f"{key}: {spec!r}: no such patch; allowed: {list(table)}")
        return _sd_on_grid(table[name])
    if kind == "csv":
        path = Path(arg.strip())
        if not path.is_absolute() and rig_root is not None:
            path = Path(rig_root) / path
        return read_reflectance_csv(path, key)
    raise BadInput(f"{key}: {spec!r}; allowed: 'colourchecker:<patch name>' or 'csv:<path>'")


_SPLIT = re.compile(r"[,;\t ]+")


def read_reflectance_csv(path: Path, key: str = "reflectance") -> np.ndarray:
    """Read a two-column (nm, value) reflectance file onto the grid.

    Accepted: a header line (first non-comment line, if not numeric), comments (``#``, ``//``,
    ``;`` at the line start), blank lines, separators ``,`` ``;`` tab or spaces, a decimal
    comma when ``;`` separates, values with a ``%`` sign, CRLF, unsorted rows. Percent: a
    ``%`` anywhere, or a maximum above 1.5. Wavelengths must be in nm (200-2500), unique, and
    cover at least 400-700 nm; the grid's ends beyond the file's range take the end values
    (a warning says so). Values must be within [0, 1] (after percent). Every problem raises
    BadInput naming the file, the line and the value.
    """
    where = f"{key}: file {str(path)!r}"
    try:
        text = Path(path).read_text(encoding="utf-8-sig", errors="replace")
    except OSError as exc:
        raise BadInput(f"{where}: cannot be read ({exc.strerror or exc})") from None
    rows: list[tuple[int, float, float]] = []
    problems: list[str] = []
    percent = False
    seen_data = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith(("#", "//", ";")):
            continue
        semicolon = ";" in line
        if semicolon:
            line = line.replace(",", ".")  # decimal commas go with semicolon separators
        parts = [p for p in _SPLIT.split(line) if p]
        if "%" in line:
            percent = True
        nums = []
        for p in parts[:2]:
            try:
                nums.append(float(p.rstrip("%")))
            except ValueError:
                nums.append(None)
        if len(nums) < 2 or None in nums:
            if not seen_data and not rows:
                seen_data = True  # a header line
                continue
            problems.append(
                f"{where}, line {lineno}: {raw.strip()!r} is not two numbers (nm, value)"
            )
            continue
        seen_data = True
        wl, val = nums
        if not (math.isfinite(wl) and 200.0 <= wl <= 2500.0):
            problems.append(
                f"{where}, line {lineno}: wavelength {wl!r} is not in 200-2500 nm (nm expected)"
            )
            continue
        if not math.isfinite(val):
            problems.append(f"{where}, line {lineno}: value {val!r} is not finite")
            continue
        rows.append((lineno, wl, val))
    if not rows and not problems:
        problems.append(f"{where}: no (nm, value) rows")
    if problems:
        raise BadInput(problems)
    arr = np.array([(w, v) for _, w, v in rows])
    lines = np.array([ln for ln, _, _ in rows])
    if percent or arr[:, 1].max() > 1.5:
        arr[:, 1] /= 100.0
    bad = (arr[:, 1] < 0) | (arr[:, 1] > 1.0)
    for i in np.flatnonzero(bad):
        problems.append(
            f"{where}, line {lines[i]}: reflectance {arr[i, 1]:g}"
            f"{' (after /100)' if percent or arr[:, 1].max() * 100 > 1.5 else ''} "
            "is outside [0, 1]"
        )
    order = np.argsort(arr[:, 0], kind="stable")
    arr, lines = arr[order], lines[order]
    dup = np.flatnonzero(np.diff(arr[:, 0]) == 0)
    for i in dup:
        problems.append(
            f"{where}, lines {lines[i]} and {lines[i + 1]}: wavelength {arr[i, 0]:g} nm twice"
        )
    lo, hi = arr[0, 0], arr[-1, 0]
    if lo > CSV_MIN_COVER_NM[0] or hi < CSV_MIN_COVER_NM[1]:
        problems.append(
            f"{where}: covers {lo:g}-{hi:g} nm; it must cover at least "
            f"{CSV_MIN_COVER_NM[0]:g}-{CSV_MIN_COVER_NM[1]:g} nm (the grid is 380-730 nm)"
        )
    if problems:
        raise BadInput(problems)
    if lo > WAVELENGTHS_NM[0] or hi < WAVELENGTHS_NM[-1]:
        warnings.warn(
            f"{where}: covers {lo:g}-{hi:g} nm; the grid's ends (380-730 nm) outside it take "
            "the end values",
            stacklevel=2,
        )
    return _on_grid(arr[:, 0], arr[:, 1])


# -------------------------------------------------------------------------------- Mitsuba side


def _srgb_coefficients(rgb) -> np.ndarray:
    """Mitsuba's rgb2spec coefficients (c0, c1, c2) of an sRGB reflectance in [0, 1]."""
    import mitsuba as mi

    if mi.variant() is None:
        from ...sim.runtime import mitsuba

        mitsuba()
    c = np.asarray(rgb, float)
    if c.shape != (3,) or not np.all(np.isfinite(c)) or np.any((c < 0) | (c > 1)):
        raise BadInput(f"sRGB reflectance {rgb!r} must be three numbers in [0, 1]")
    coeff = mi.srgb_model_fetch(mi.ScalarColor3f(*[float(v) for v in c]))
    return np.array([float(coeff[0]), float(coeff[1]), float(coeff[2])])


def srgb_model_eval(coeff: np.ndarray, wavelengths: np.ndarray) -> np.ndarray:
    """Mitsuba's ``srgb_model_eval`` in numpy: the sigmoid of a quadratic in λ (nm)."""
    c0, c1, c2 = (float(v) for v in coeff)
    lam = np.asarray(wavelengths, float)
    if math.isinf(c2):
        return np.full_like(lam, 0.5 + 0.5 * math.copysign(1.0, c2))
    v = (c0 * lam + c1) * lam + c2
    return np.maximum(0.0, 0.5 * v / np.sqrt(v * v + 1.0) + 0.5)


def srgb_to_spectrum(rgb) -> np.ndarray:
    """The spectrum Mitsuba's ``srgb`` texture gives ``rgb`` in spectral variants, (71,)."""
    return srgb_model_eval(_srgb_coefficients(rgb), WAVELENGTHS_NM)


@functools.lru_cache(maxsize=1)
def _primaries() -> np.ndarray:
    return np.stack([srgb_to_spectrum(e) for e in np.eye(3)])


def primary_basis() -> np.ndarray:
    """(3, 71) the linear basis of lobe colours: Mitsuba's upsampled primaries, normalised.

    ``B_c = P_c / (P_r + P_g + P_b)`` with ``P_c = srgb_to_spectrum(e_c)``. Linear in RGB (so a
    lobe's per-channel values combine exactly) and grey-preserving (Σ_c B_c = 1: an RGB lobe
    with equal channels is a flat spectrum). The raw primaries do not sum to 1 (1.97 at 380
    nm, 0.94-1.07 over 420-730 nm), so without the normalisation a grey lobe would be tinted.
    """
    p = _primaries()
    return p / p.sum(axis=0)


def lobe_rgb_to_spectrum(rgb: np.ndarray) -> np.ndarray:
    """Per-channel lobe values (..., 3) → spectral values (..., 71) in the primary basis."""
    return np.asarray(rgb, float) @ primary_basis()


def irregular(values) -> dict:
    """An ``irregular`` Mitsuba spectrum dict on the grid (comma-separated strings)."""
    v = np.asarray(values, float)
    if v.shape != WAVELENGTHS_NM.shape or not np.all(np.isfinite(v)):
        raise ValueError(f"irregular spectrum needs {WAVELENGTHS_NM.size} finite values")
    return {
        "type": "irregular",
        "wavelengths": ", ".join(f"{w:g}" for w in WAVELENGTHS_NM),
        "values": ", ".join(repr(float(x)) for x in v),
    }
