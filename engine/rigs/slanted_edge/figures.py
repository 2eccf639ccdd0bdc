"""The figures a slanted-edge scene reports, and what counts as a regression of each.

Names are ``"<series label>: <figure>"`` per setting of the series, plus the scene-wide maxima
of the validation against the true target (and the analytic MTF in known-answer mode).
"""

from __future__ import annotations

from ..contract import FigureSpec

FIGURE_SPECS = (
    FigureSpec(
        "mtf50_cyc_per_mm",
        "cyc/mm",
        "frequency where the MTF falls to 0.5 (mean over the setting's scans)",
        floor_rel=0.02,  # the 2 % repeatability bar of 2-D slanted-edge tools
        cap_rel=0.10,  # the thesis' scanners and settings differ by far more than 10 %
    ),
    FigureSpec(
        "mtf_at_nyquist",
        "1",
        "MTF at the Nyquist frequency of the scan's sample spacing",
        floor_abs=0.02,
        cap_abs=0.05,  # absolute MTF units: fig. 4.4's "sweet spot" band is ~0.1-0.3 wide
        cap_rel=0.10,
    ),
    FigureSpec(
        "nyquist_cyc_per_mm",
        "cyc/mm",
        "Nyquist frequency 1/(2·spacing) of the sample spacing across the edge",
        floor_rel=0.005,
        cap_rel=0.02,  # half the 4 % spacing bias that issue 7 fixed: its return must fail
    ),
    FigureSpec(
        "max_abs_edge_angle_error_deg",
        "deg",
        "largest |fitted − true| angle between the two faces over all scans",
        floor_abs=0.002,
        cap_abs=0.02,  # an angle error a user of a 90° edge target would notice
        cap_rel=0.5,
    ),
    FigureSpec(
        "max_abs_slant_error_deg",
        "deg",
        "largest |fitted − true| slant of the edge against the sensor axis",
        floor_abs=0.002,
        cap_abs=0.02,
        cap_rel=0.5,
    ),
    FigureSpec(
        "max_abs_mtf50_rel_error",
        "1",
        "largest |MTF50 / analytic MTF50 − 1| (known-answer mode)",
        floor_abs=0.005,
        cap_abs=0.01,  # one point of the 3 % known-answer bar
    ),
    FigureSpec(
        "max_mtf_mean_abs_error_to_nyquist",
        "1",
        "largest mean |MTF − analytic| up to Nyquist (known-answer mode)",
        floor_abs=0.003,
        cap_abs=0.01,  # a third of the 0.03 known-answer bar
    ),
)


def scene_figures(validation: dict) -> dict[str, float]:
    """Flat name → value map of the tracked figures of one validation."""
    out: dict[str, float] = {}
    for s in validation["series"]:
        label = s["label"]
        if s["mtf50_cyc_per_mm"] is not None:
            out[f"{label}: mtf50_cyc_per_mm"] = s["mtf50_cyc_per_mm"]
        out[f"{label}: mtf_at_nyquist"] = s["mtf_at_nyquist"]
        out[f"{label}: nyquist_cyc_per_mm"] = s["nyquist_cyc_per_mm"]
    out["max_abs_edge_angle_error_deg"] = validation["max_abs_edge_angle_error_deg"]
    out["max_abs_slant_error_deg"] = validation["max_abs_slant_error_deg"]
    if validation["max_abs_mtf50_rel_error"] is not None:
        out["max_abs_mtf50_rel_error"] = validation["max_abs_mtf50_rel_error"]
        out["max_mtf_mean_abs_error_to_nyquist"] = validation["max_mtf_mean_abs_error_to_nyquist"]
    return out
