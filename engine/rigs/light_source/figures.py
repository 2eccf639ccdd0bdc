"""The figures a light-source scene reports, and what counts as a regression of each.

Per validation plane (``"<distance> m: ..."``) the relative RMS error of the near-field model
and of the far-field (IES) reduction against the ground-truth render; the importance sampler's
largest z-score; the model's total power.
"""

from __future__ import annotations

from ...units import metres_label
from ..contract import FigureSpec

FIGURE_SPECS = (
    FigureSpec(
        "near_field_rel_rms",
        "1",
        "relative RMS of the reconstructed light field's irradiance against the truth render",
        floor_rel=0.05,
        floor_abs=0.002,
        cap_rel=0.15,  # a 15 % larger error, or half a percentage point, is a regression
        cap_abs=0.005,
    ),
    FigureSpec(
        "far_field_rel_rms",
        "1",
        "relative RMS of the far-field (IES) reduction's irradiance against the truth render",
        floor_rel=0.05,
        floor_abs=0.002,
        cap_rel=0.15,
        cap_abs=0.005,
    ),
    FigureSpec(
        "photon_test_max_abs_z",
        "1",
        "largest |z| of the photon sampler's histogram against the model's irradiance",
        floor_abs=1.5,  # the largest of ~200 normal z-scores scatters by about one unit
        cap_abs=2.0,  # beyond that it nears the Šidák threshold (~4) where the test fails
    ),
    FigureSpec(
        "total_power_w",
        "W",
        "total power of the fitted light field through the filter plane",
        floor_rel=0.005,
        cap_rel=0.02,  # 2 % of the power: photometric tolerance of a luminaire rating
    ),
)


def scene_figures(validation: dict) -> dict[str, float]:
    """Flat name → value map of the tracked figures of one validation."""
    out: dict[str, float] = {}
    for row in validation["planes"]:
        d = metres_label(row["distance_mm"])
        out[f"{d}: near_field_rel_rms"] = row["near_field_rel_rms"]
        out[f"{d}: far_field_rel_rms"] = row["far_field_rel_rms"]
    out["photon_test_max_abs_z"] = validation["photon_test"]["max_abs_z"]
    power = validation["total_power_w"]
    out["total_power_w"] = float(sum(power) / len(power))
    return out
