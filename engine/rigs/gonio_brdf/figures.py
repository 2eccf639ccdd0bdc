"""The figures a gonio-BRDF scene reports, and what counts as a regression of each.

ΔE figures are CIEDE2000 / CIE76 units; a difference of about 1 is just noticeable, so the
caps are of that order: a change a colour scientist would call a regression.
"""

from __future__ import annotations

from ..contract import FigureSpec

FIGURE_SPECS = (
    FigureSpec(
        "chart_delta_e2000_mean",
        "ΔE2000",
        "mean ΔE2000 of the primary colour path on the chart it was fitted on",
        floor_abs=0.05,
        cap_abs=0.3,  # a third of a just-noticeable difference on the training chart
    ),
    FigureSpec(
        "chart_leave_one_out_delta_e2000_mean",
        "ΔE2000",
        "mean ΔE2000 of the root-polynomial path, each patch held out of its own fit",
        floor_abs=0.05,
        cap_abs=0.3,
    ),
    FigureSpec(
        "uncalibrated_chart_delta_e2000_mean",
        "ΔE2000",
        "mean ΔE2000 on the chart of camera RGB treated as sRGB (white-balanced)",
        floor_abs=0.2,
        cap_abs=1.5,
        cap_rel=0.15,
    ),
    FigureSpec(
        "delta_e2000_vs_spectro_mean",
        "ΔE2000",
        "mean over regions of the model's 45/0 colour against a simulated spectrophotometer",
        floor_abs=0.1,
        cap_abs=0.5,  # half a just-noticeable difference (goal: below 1 on every region)
    ),
    FigureSpec(
        "delta_e2000_vs_photo_mean",
        "ΔE2000",
        "mean ΔE2000 of the held-out view against its colorimetric photograph",
        floor_abs=0.1,
        cap_abs=0.5,
        cap_rel=0.15,
    ),
    FigureSpec(
        "uncalibrated_delta_e2000_vs_photo_mean",
        "ΔE2000",
        "the same without colour management (camera RGB as sRGB; fig. 5.1)",
        floor_abs=0.3,
        cap_abs=2.0,
        cap_rel=0.15,
    ),
    FigureSpec(
        "calibrated_delta_e2000_vs_photo_mean",
        "ΔE2000",
        "the held-out view's ΔE2000 of the colour-managed fit of the same data",
        floor_abs=0.1,
        cap_abs=0.5,
        cap_rel=0.15,
    ),
    FigureSpec(
        "brdf_rel_rms",
        "1",
        "relative RMS of the fitted against the true BRDF over fixed direction pairs",
        floor_abs=0.005,
        cap_abs=0.02,  # two points: the known-answer goal is below 5 %
        cap_rel=0.2,
    ),
    FigureSpec(
        "blend_weight_correlation",
        "1",
        "correlation of a region's fitted weight texture with its true spatial mix",
        floor_abs=0.02,
        cap_abs=0.1,  # a tenth of the scale from a random map (0) to the truth (1)
    ),
    FigureSpec(
        "luminance_scale_factor",
        "1",
        "the thesis' per-object luminance scale (≈ 1: the absolute scale is right)",
        floor_abs=0.005,
        cap_abs=0.03,
    ),
)


def scene_figures(validation: dict) -> dict[str, float]:
    v = validation
    primary = v.get("colour_primary", "finlayson2015_rp2")
    out = {
        "chart_delta_e2000_mean": v["chart_delta_e2000_mean"][primary],
        "chart_leave_one_out_delta_e2000_mean": v["chart_leave_one_out_delta_e2000_mean"][
            "finlayson2015_rp2"
        ],
        "uncalibrated_chart_delta_e2000_mean": v["chart_delta_e2000_mean"]["uncalibrated"],
    }
    if "delta_e2000_vs_spectro" in v:
        out["delta_e2000_vs_spectro_mean"] = v["delta_e2000_vs_spectro"]["mean"]
        out["luminance_scale_factor"] = v["luminance_scale_factor"]
    if "delta_e2000_vs_photo_mean" in v:
        out["delta_e2000_vs_photo_mean"] = v["delta_e2000_vs_photo_mean"]
        out["uncalibrated_delta_e2000_vs_photo_mean"] = v["uncalibrated_delta_e2000_vs_photo_mean"]
        out["calibrated_delta_e2000_vs_photo_mean"] = v["calibrated_delta_e2000_vs_photo_mean"]
    for name, value in v.get("blend_weight_correlation", {}).items():
        out[f"{name}: blend_weight_correlation"] = value
    for name, value in v.get("brdf_rel_rms", {}).items():
        out[f"{name}: brdf_rel_rms"] = value
    return out
