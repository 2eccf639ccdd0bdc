"""The colour chart: ColorChecker reference, camera RGB of its patches, float characterisation.

The thesis builds an ICC input profile from a chart photograph (§3.2, §5.4: Gretag-Macbeth
ColorChecker DC and ProfileMaker). Its outlook (ch. 8) asks for a path that works on HDR
values directly; this module is that float path, on colour-science:

- :func:`chart_reflectances`: the 24 spectral reflectances of ``SDS_COLOURCHECKERS``
  (default ``"BabelColor Average"``, 380-730 nm every 10 nm), checked for missing patches;
- :func:`chart_xyz`: their CIEXYZ under an illuminant SPD (CIE 1931 2°, Y of the perfect
  diffuser = 1);
- :func:`camera_rgb`: camera RGB through camera spectral sensitivities
  (``MSDS_CAMERA_SENSITIVITIES``, e.g. ``"Nikon 5100 (NPL)"``), the perfect diffuser's
  green = 1; no white balance (a 3×3 or root-polynomial fit absorbs per-channel gains);
- both by one sum, :func:`integrate`: Σ_λ E·R·r_c on the chart's own nodes (the 1 nm CMFs and
  5 nm sensitivities and illuminants have values there: no interpolation);
- :func:`characterise` / :func:`apply_characterisation`: ``matrix_colour_correction`` (Cheung
  2004 polynomial, Finlayson 2015 root-polynomial) from camera RGB to XYZ;
- :func:`delta_e2000`: ΔE2000 in CIELAB with the illuminant's perfect diffuser as white.

The ColorChecker's published xyY (``CCS_COLOURCHECKERS``) are relative to D50; the check of
the spectra against them is in tests/test_gonio_brdf_colour_chart.py.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import BadInput

CHART = "BabelColor Average"
CAMERA = "Nikon 5100 (NPL)"
OBSERVER = "CIE 1931 2 Degree Standard Observer"
PATCH_COUNT = 24


def _colour():
    import colour  # colour-science: a dev requirement until the rig is registered

    return colour


def patch_names(chart: str = CHART) -> list[str]:
    """The 24 patch names in chart order (dark skin … black)."""
    return list(_colour().CCS_COLOURCHECKERS[_ccs_key(chart)].data.keys())


def _ccs_key(chart: str) -> str:
    # The SDS and CCS tables share "BabelColor Average"; Ohta's spectra go with the 2005 chart.
    return {"ColorChecker N Ohta": "ColorChecker 2005"}.get(chart, chart)


@dataclass(frozen=True)
class ChartSpectra:
    names: list[str]
    wavelengths_nm: np.ndarray  # (L,)
    reflectance: np.ndarray  # (24, L)


def check_patches(names: list[str], expected: list[str], what: str) -> None:
    """BadInput naming every missing (and unexpected) patch of a chart."""
    missing = [n for n in expected if n not in names]
    extra = [n for n in names if n not in expected]
    problems = []
    if missing:
        problems.append(f"{what}: {len(missing)} of {len(expected)} patches missing: {missing}")
    if extra:
        problems.append(f"{what}: unknown patches {extra}; a ColorChecker has {expected}")
    if problems:
        raise BadInput(problems)


def chart_reflectances(chart: str = CHART, sds: dict | None = None) -> ChartSpectra:
    """The chart's spectra as arrays (``sds`` overrides colour-science's table, e.g. a CSV)."""
    colour = _colour()
    table = colour.SDS_COLOURCHECKERS[chart] if sds is None else sds
    expected = patch_names(chart)
    check_patches(list(table.keys()), expected, f"colour chart {chart!r}")
    wl = np.asarray(table[expected[0]].wavelengths, dtype=float)
    refl = np.stack([np.asarray(table[n].values, dtype=float) for n in expected])
    return ChartSpectra(expected, wl, refl)


def _on(wl: np.ndarray, sd: Any) -> np.ndarray:
    """Values of a colour-science SD/MSDS at ``wl`` (nodes it has: exact, no interpolation)."""
    return np.asarray(sd[wl], dtype=float)


def illuminant_sd(illuminant: str | Any):
    colour = _colour()
    return colour.SDS_ILLUMINANTS[illuminant] if isinstance(illuminant, str) else illuminant


def integrate(
    reflectance: np.ndarray, wl: np.ndarray, illuminant: str | Any, responses: np.ndarray
) -> np.ndarray:
    """Σ_λ E(λ)·R(λ)·r_c(λ) / Σ_λ E(λ)·r_norm(λ) on the nodes ``wl`` (Δλ cancels).

    ``responses`` (L, 3); the normaliser is the second curve (ȳ, or the camera's green), so the
    perfect diffuser has Y (green) = 1. The rectangle rule on the chart's 10 nm nodes: the
    same sum for the camera and the observer, so a camera with the CMFs as sensitivities
    (Luther condition) gives XYZ exactly.
    """
    e = _on(wl, illuminant_sd(illuminant))
    return (np.asarray(reflectance) * e) @ responses / (e @ responses[:, 1])


def cmfs_on(wl: np.ndarray) -> np.ndarray:
    return _on(wl, _colour().MSDS_CMFS[OBSERVER])


def sensitivities_on(wl: np.ndarray, camera: str | Any = CAMERA) -> np.ndarray:
    colour = _colour()
    msds = colour.MSDS_CAMERA_SENSITIVITIES[camera] if isinstance(camera, str) else camera
    return _on(wl, msds)


def chart_xyz(illuminant: str | Any = "D65", chart: str = CHART) -> np.ndarray:
    """XYZ (24, 3) of the patches under ``illuminant`` (name or SD), CIE 1931 2°, white Y = 1."""
    spectra = chart_reflectances(chart)
    wl = spectra.wavelengths_nm
    return integrate(spectra.reflectance, wl, illuminant, cmfs_on(wl))


def white_xyz(illuminant: str | Any = "D65", chart: str = CHART) -> np.ndarray:
    """XYZ of the perfect diffuser on the chart's wavelengths (the CIELAB white, Y = 1)."""
    wl = chart_reflectances(chart).wavelengths_nm
    return integrate(np.ones_like(wl), wl, illuminant, cmfs_on(wl))


def camera_rgb(
    illuminant: str | Any = "D65", camera: str | Any = CAMERA, chart: str = CHART
) -> np.ndarray:
    """Camera RGB (24, 3) of the patches (``camera``: a name or an MSDS), white green = 1."""
    spectra = chart_reflectances(chart)
    wl = spectra.wavelengths_nm
    return integrate(spectra.reflectance, wl, illuminant, sensitivities_on(wl, camera))


@dataclass(frozen=True)
class Characterisation:
    """A camera-RGB → XYZ correction matrix and how it was fitted."""

    method: str
    matrix: np.ndarray
    options: dict = field(default_factory=dict)


def characterise(
    rgb: np.ndarray, xyz: np.ndarray, method: str = "Cheung 2004", **options: Any
) -> Characterisation:
    """Least-squares fit of camera RGB (N, 3) to XYZ (N, 3) (``matrix_colour_correction``)."""
    colour = _colour()
    m = colour.characterisation.matrix_colour_correction(rgb, xyz, method=method, **options)
    return Characterisation(method, np.asarray(m, dtype=float), dict(options))


def apply_characterisation(char: Characterisation, rgb: np.ndarray) -> np.ndarray:
    """Camera RGB (..., 3) → XYZ (..., 3) with a fitted characterisation (HDR values too)."""
    colour = _colour()
    return np.asarray(
        colour.characterisation.apply_matrix_colour_correction(
            rgb, char.matrix, method=char.method, **char.options
        ),
        dtype=float,
    )


def delta_e2000(xyz_a: np.ndarray, xyz_b: np.ndarray, white: np.ndarray) -> np.ndarray:
    """CIEDE2000 between two XYZ arrays (white Y = 1) in CIELAB relative to ``white``."""
    colour = _colour()
    wp = colour.XYZ_to_xy(white)
    lab_a = colour.XYZ_to_Lab(np.asarray(xyz_a) / white[1], wp)
    lab_b = colour.XYZ_to_Lab(np.asarray(xyz_b) / white[1], wp)
    return np.asarray(colour.delta_E(lab_a, lab_b, method="CIE 2000"), dtype=float)


# The float characterisations the rig reports (issue 9, "Fit" 1 (ii)).
METHODS: dict[str, tuple[str, dict]] = {
    "cheung2004_3x3": ("Cheung 2004", {"terms": 3}),
    "finlayson2015_rp2": ("Finlayson 2015", {"degree": 2}),
    "finlayson2015_rp3": ("Finlayson 2015", {"degree": 3}),
}


def chart_delta_e2000(
    illuminant: str | Any = "D65", camera: str = CAMERA, chart: str = CHART
) -> dict[str, dict[str, float]]:
    """ΔE2000 (mean, max) on the chart of each characterisation of :data:`METHODS`.

    Fitted and scored on the same 24 patches: a training error (the thesis' chart numbers are
    also on the profiling chart); a held-out figure needs a second chart or the scene's own
    materials (docs/gonio-brdf.md).
    """
    rgb = camera_rgb(illuminant, camera, chart)
    xyz = chart_xyz(illuminant, chart)
    white = white_xyz(illuminant, chart)
    out = {}
    for key, (method, options) in METHODS.items():
        char = characterise(rgb, xyz, method, **options)
        de = delta_e2000(apply_characterisation(char, rgb), xyz, white)
        out[key] = {"mean": float(de.mean()), "max": float(de.max())}
    return out
