"""The result of the slanted-edge analysis (:func:`~.mtf.analyse_scan`) and its JSON form.

Keys and their meaning: docs/slanted-edge.md ("Report keys").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class MtfResult:
    """Everything :func:`analyse_scan` measured, with the arrays for the plots.

    Frequencies are the odd DFT coefficients of the thesis' 2N-point periodic profile, ``m/N``
    cycles per scanner sample for odd ``m < N`` (N bins): up to twice the Nyquist frequency,
    which is 0.5 cycles per sample = ``1/(2Δ)``. Main fields (all in :meth:`to_json`):

    ``mtf``
        The chosen estimator's MTF at ``frequency_cyc_per_sample`` / ``frequency_cyc_per_mm``.
    ``odd_scan``, ``odd_perfect``, ``even_scan``, ``even_perfect``
        Magnitudes of the odd and even DFT coefficients of the binned, windowed, continued
        profiles (§4.2.3, fig. 4.5), in mm² (coefficient × bin width); the even ones are at
        ``even_frequency_cyc_per_sample``.
    ``noise_floor_curve``, ``noise_floor``
        The MTF-unit level of what is not signal: for ``thesis`` the even coefficients of the scan
        over the odd coefficients of the perfect profile; for ``lsf`` the same transform of the
        LSF's antisymmetric part. ``noise_floor`` is its median over 0.4-0.6 cycles/sample, the
        level at Nyquist.
    ``mtf50_cyc_per_mm``, ``mtf10_cyc_per_mm``
        First crossings of 0.5 and 0.1 (:func:`~.curves.first_crossing`); None if not reached.
    ``sample_spacing_mm``
        Δ: the mean step between grid neighbours across the edge, perpendicular to the edge in
        the profile plane (see :func:`~.binning.sample_spacing`).
    ``edge_angle_deg``, ``slant_deg``, ``plane_fit_rms_mm``
        Interior angle of the fitted planes; signed slant of the edge against the sensor axis
        (vertical: top leaning right is positive; horizontal: rising to the right); rms
        residuals of the two planes (face at negative abscissa first).
    ``profile_*``, ``bin_centers_mm``, ``binned_*``, ``windowed_*``, ``lsf*``
        The superresolution profile (abscissa across the edge, ordinate along the bisector), the
        perfect profile at the same abscissae, the binned and the windowed profiles, the
        windowed LSF on its fine bins.
    """

    estimator: str
    edge_direction: str
    frequency_cyc_per_sample: np.ndarray
    frequency_cyc_per_mm: np.ndarray
    mtf: np.ndarray
    odd_scan: np.ndarray
    odd_perfect: np.ndarray
    even_frequency_cyc_per_sample: np.ndarray
    even_scan: np.ndarray
    even_perfect: np.ndarray
    noise_floor_curve: np.ndarray
    noise_floor_frequency_cyc_per_sample: np.ndarray
    noise_floor: float
    mtf50_cyc_per_mm: float | None
    mtf10_cyc_per_mm: float | None
    mtf_at_nyquist: float
    nyquist_cyc_per_mm: float
    sample_spacing_mm: float
    bin_width_mm: float
    points_used: int
    bins: int
    edge_angle_deg: float
    slant_deg: float
    plane_fit_rms_mm: tuple[float, float]
    convex: bool
    lsf_sigma_mm: float
    warnings: list[str]
    # geometry
    edge_point_mm: np.ndarray
    edge_direction_vector: np.ndarray
    bisector_vector: np.ndarray
    plane_normals: np.ndarray
    # profiles (plots)
    profile_abscissa_mm: np.ndarray
    profile_ordinate_mm: np.ndarray
    perfect_ordinate_mm: np.ndarray
    bin_centers_mm: np.ndarray
    binned_scan_mm: np.ndarray
    binned_perfect_mm: np.ndarray
    windowed_scan: np.ndarray
    windowed_perfect: np.ndarray
    lsf_abscissa_mm: np.ndarray
    lsf: np.ndarray
    extra: dict[str, Any] = field(default_factory=dict)

    def mtf_interp(self, f_cyc_per_sample: float | np.ndarray) -> np.ndarray:
        """The MTF linearly interpolated at the given frequencies (cycles per sample)."""
        return np.interp(f_cyc_per_sample, self.frequency_cyc_per_sample, self.mtf)

    def to_json(self) -> dict[str, Any]:
        """A JSON-safe summary: plain lists and floats, finite values only."""
        return {
            "estimator": self.estimator,
            "edge_direction": self.edge_direction,
            "frequency_cyc_per_sample": _finite_list(self.frequency_cyc_per_sample),
            "frequency_cyc_per_mm": _finite_list(self.frequency_cyc_per_mm),
            "mtf": _finite_list(self.mtf),
            "odd_scan": _finite_list(self.odd_scan),
            "odd_perfect": _finite_list(self.odd_perfect),
            "even_frequency_cyc_per_sample": _finite_list(self.even_frequency_cyc_per_sample),
            "even_scan": _finite_list(self.even_scan),
            "even_perfect": _finite_list(self.even_perfect),
            "noise_floor_curve": _finite_list(self.noise_floor_curve),
            "noise_floor_frequency_cyc_per_sample": _finite_list(
                self.noise_floor_frequency_cyc_per_sample
            ),
            "noise_floor": _finite(self.noise_floor),
            "mtf50_cyc_per_mm": _finite(self.mtf50_cyc_per_mm),
            "mtf10_cyc_per_mm": _finite(self.mtf10_cyc_per_mm),
            "mtf_at_nyquist": _finite(self.mtf_at_nyquist),
            "nyquist_cyc_per_mm": _finite(self.nyquist_cyc_per_mm),
            "sample_spacing_mm": _finite(self.sample_spacing_mm),
            "bin_width_mm": _finite(self.bin_width_mm),
            "points_used": int(self.points_used),
            "bins": int(self.bins),
            "edge_angle_deg": _finite(self.edge_angle_deg),
            "slant_deg": _finite(self.slant_deg),
            "plane_fit_rms_mm": [_finite(v) for v in self.plane_fit_rms_mm],
            "convex": bool(self.convex),
            "lsf_sigma_mm": _finite(self.lsf_sigma_mm),
            "edge_point_mm": _finite_list(self.edge_point_mm),
            "edge_direction_vector": _finite_list(self.edge_direction_vector),
            "bisector_vector": _finite_list(self.bisector_vector),
            "bin_centers_mm": _finite_list(self.bin_centers_mm),
            "binned_scan_mm": _finite_list(self.binned_scan_mm),
            "binned_perfect_mm": _finite_list(self.binned_perfect_mm),
            "warnings": list(self.warnings),
        }


def _finite(v: float | None) -> float | None:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _finite_list(a: np.ndarray) -> list:
    a = np.asarray(a, dtype=np.float64).ravel()
    out = a.tolist()
    if not np.isfinite(a).all():
        out = [v if math.isfinite(v) else None for v in out]
    return out
