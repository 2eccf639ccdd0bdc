"""The figures a light-source scene reports, and what counts as a regression of each.

Per validation plane (``"<distance> m: ..."``): inside the completely measured window the
relative RMS error of the near-field model (``near_field_rel_rms``, also with the truth's
noise removed), of the spot sum Blender renders and of the far field (IES) from the luminaire
front and from its fitted photometric centre; over the whole lit plane the near field's error
and the power missing outside the window. Per scene: the captured fraction of the forward
power, the photometric centre's offset, the sampler's largest z-score, the model's power.
"""

from __future__ import annotations

from ...units import metres_label
from ..contract import FigureSpec

_RMS = {"floor_rel": 0.05, "floor_abs": 0.002, "cap_rel": 0.15, "cap_abs": 0.005}

FIGURE_SPECS = (
    FigureSpec(
        "near_field_rel_rms",
        "1",
        "relative RMS of the reconstructed light field's irradiance against the mean of two "
        "truth renders, inside the completely measured window",
        **_RMS,  # a 15 % larger error, or half a percentage point, is a regression
    ),
    FigureSpec(
        "near_field_rel_rms_noise_corrected",
        "1",
        "the same with the truth's noise removed (var(t1 - t2)/4 subtracted)",
        floor_rel=0.1,  # a difference of two noisy squares: twice the scatter of the raw error
        floor_abs=0.004,
        cap_rel=0.25,
        cap_abs=0.008,
    ),
    FigureSpec(
        "spot_sum_rel_rms_window",
        "1",
        "relative RMS of the spot-light sum (eq. 6.13, what Blender renders) in the window",
        **_RMS,
    ),
    FigureSpec(
        "far_field_rel_rms",
        "1",
        "relative RMS of the far-field (IES) reduction from the luminaire front, in the window",
        **_RMS,
    ),
    FigureSpec(
        "far_field_rel_rms_best",
        "1",
        "relative RMS of the far field from its photometric centre (fitted to the model)",
        **_RMS,
    ),
    FigureSpec(
        "near_field_rel_rms_plane",
        "1",
        "relative RMS of the near field over the whole lit plane (99 % of the forward power)",
        floor_rel=0.05,
        floor_abs=0.003,
        cap_rel=0.15,  # dominated by the light outside the window: as a fraction of itself
        cap_abs=0.008,
    ),
    FigureSpec(
        "missing_power_fraction_outside_window",
        "1",
        "truth power outside the window not delivered by the model, of the lit plane's",
        floor_abs=0.005,  # half a percent of the plane's power: a sum over pixels, little noise
        cap_rel=0.1,
        cap_abs=0.01,  # one percent of the power gone missing is a regression
    ),
    FigureSpec(
        "captured_power_fraction",
        "1",
        "power reaching M through the board, of the luminaire's forward power",
        floor_abs=0.003,  # 500 k photons of the budget trace: ±0.1 %
        cap_abs=0.01,  # a percent of the light the rig can record
    ),
    FigureSpec(
        "far_field_centre_offset_mm",
        "mm",
        "photometric centre of the far field along the axis, from the luminaire front",
        floor_abs=3.0,  # a flat least-squares minimum: a few mm between seeds
        cap_abs=10.0,  # a centre 1 cm off changes the far-field error at 0.25 m visibly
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

#: per-plane figures tracked by the scene tests
PLANE_FIGURES = (
    "near_field_rel_rms",
    "near_field_rel_rms_noise_corrected",
    "spot_sum_rel_rms_window",
    "far_field_rel_rms",
    "far_field_rel_rms_best",
    "near_field_rel_rms_plane",
    "missing_power_fraction_outside_window",
)


def scene_figures(validation: dict) -> dict[str, float]:
    """Flat name → value map of the tracked figures of one validation."""
    out: dict[str, float] = {}
    for row in validation["planes"]:
        d = metres_label(row["distance_mm"])
        for key in PLANE_FIGURES:
            out[f"{d}: {key}"] = row[key]
    out["captured_power_fraction"] = validation["captured_power_fraction"]
    out["far_field_centre_offset_mm"] = validation["far_field_centre_offset_mm"]
    out["photon_test_max_abs_z"] = validation["photon_test"]["max_abs_z"]
    power = validation["total_power_w"]
    out["total_power_w"] = float(sum(power) / len(power))
    return out
