"""The figures a translucency scene reports, and what counts as a regression of each.

Relative RMS figures are fractions of the truth's radiosity (sqrt(Σ ΔB²/Σ B²) over every
vertex and channel). At test size the truth's own noise is a few per cent and the capture's
Monte Carlo noise (2000 paths per spot) moves the model by about as much from seed to seed, so
the floors sit at a point or two; the caps are the change a user would notice in a relit
rendering.
"""

from __future__ import annotations

from ..contract import FigureSpec
from .validation import LIGHTS

FIGURE_SPECS = (
    FigureSpec(
        "relit_rel_rms",
        "1",
        "relative RMS of the relit measured model against the path-traced truth (per light)",
        floor_abs=0.01,  # the truth's noise at test size is 3-5 %: a point is rounding
        cap_abs=0.03,
        cap_rel=0.15,  # 3 points or 15 %: visible in a relit rendering
    ),
    FigureSpec(
        "dipole_rel_rms",
        "1",
        "the same for the best-fit homogeneous dipole (the baseline)",
        floor_abs=0.01,
        cap_abs=0.03,
        cap_rel=0.15,
    ),
    FigureSpec(
        "global_only_rel_rms",
        "1",
        "the same for the model's global term alone (what the local term adds)",
        floor_abs=0.01,
        cap_abs=0.03,
        cap_rel=0.15,
    ),
    FigureSpec(
        "truth_noise_rel_rms",
        "1",
        "the truth's own noise: half the relative RMS difference of two independent runs",
        floor_rel=0.1,  # ∝ 1/√paths; a different seed moves it by a few per cent
        cap_rel=0.3,  # 30 %: the truth's path count or its sampling changed
    ),
    FigureSpec(
        "relit_power_error",
        "1",
        "largest |relit power / truth power − 1| over the three lasers",
        floor_abs=0.01,
        cap_abs=0.03,  # 3 % of the power: an exposure difference a user sees
    ),
    FigureSpec(
        "simulator_vs_volpath_rel_rms",
        "1",
        "the transport against Mitsuba volpath on an index-matched slab of the medium",
        floor_abs=0.005,
        cap_abs=0.02,  # the simulator agrees to 0.3 % at 200k paths; 2 points is a bug
    ),
    FigureSpec(
        "dipole_fit_sigma_tr_error",
        "1",
        "largest |σtr fitted / σtr true − 1| of the best-fit dipole (homogeneous media)",
        floor_abs=0.02,
        cap_abs=0.05,  # 5 % of the diffusion length
        cap_rel=0.25,
    ),
    FigureSpec(
        "vertices_unseen_fraction",
        "1",
        "vertices no view saw validly for any spot (left out of every column)",
        floor_abs=0.005,
        cap_abs=0.02,
    ),
    FigureSpec(
        "spot_offset_median_mm",
        "mm",
        "median distance of the found laser spot from the beam's hit on the mesh",
        floor_abs=0.02,
        cap_abs=0.05,
        cap_rel=0.25,
    ),
)


def scene_figures(validation: dict) -> dict[str, float]:
    v = validation
    out: dict[str, float] = {}
    for name in LIGHTS:
        for key in (
            "relit_rel_rms",
            "dipole_rel_rms",
            "global_only_rel_rms",
            "truth_noise_rel_rms",
        ):
            out[f"{name}: {key}"] = float(v[key][name])
        out[f"{name}: relit_power_error"] = float(
            max(abs(x - 1.0) for x in v["relit_power_ratio"][name])
        )
    if "simulator_vs_volpath_rel_rms" in v:
        out["simulator_vs_volpath_rel_rms"] = float(v["simulator_vs_volpath_rel_rms"])
    if "dipole_fit_sigma_tr_rel_error" in v:
        out["dipole_fit_sigma_tr_error"] = float(
            max(abs(x) for x in v["dipole_fit_sigma_tr_rel_error"])
        )
    out["vertices_unseen_fraction"] = float(v["vertices_unseen_fraction"])
    out["spot_offset_median_mm"] = float(v["spot_offset_median_mm"])
    return out
