"""The Markdown section of a gonio-BRDF scene: the chart, Table 5.1, figs. 5.1/5.3, BRDF error."""

from __future__ import annotations

from pathlib import Path

from ...report_md import copy_images, fmt, table


def write_report(capture, model_dir: Path, validation: dict, report_dir: Path) -> str:
    v = validation
    rig = capture.rig
    lines = [
        f"Gonio BRDF, object `{rig['object']['preset']}`, camera "
        f"`{rig['camera']['sensitivities']}`, light `{rig['light']['spd']}`, primary colour "
        f"path `{v['colour_primary']}`.",
        "",
        "**Chart** (ΔE2000 on the 24 patches the path was fitted on; leave-one-out for the "
        "float paths: each patch scored by a fit without it):",
        "",
    ]
    loo = v.get("chart_leave_one_out_delta_e2000_mean", {})
    lines += table(
        ("colour path", "mean ΔE2000", "max ΔE2000", "leave-one-out mean", "white patch Y"),
        (
            (
                k,
                fmt(m),
                fmt(v["chart_delta_e2000_max"][k]),
                fmt(loo.get(k)),
                fmt(v["chart_white_Y"].get(k)),
            )
            for k, m in v["chart_delta_e2000_mean"].items()
        ),
    )
    if "delta_e2000_vs_spectro" in v:
        lines += [
            "",
            "**Table 5.1 analogue** (45/0 spectrophotometer, D50, 2°, after the per-object "
            f"luminance scale factor {fmt(v['luminance_scale_factor'], 4)}):",
            "",
        ]
        unc = v.get("uncalibrated_delta_e2000_vs_spectro", {})
        lines += table(
            ("region", "ΔE76", "ΔE2000", "uncalibrated ΔE2000", "texels"),
            (
                (
                    k,
                    fmt(v["delta_e76_vs_spectro"][k]),
                    fmt(d),
                    fmt(unc.get(k)),
                    v["spectro_table"].get(k, {}).get("texels", ""),
                )
                for k, d in v["delta_e2000_vs_spectro"].items()
            ),
        )
    if "delta_e2000_vs_photo_mean" in v:
        lines += [
            "",
            f"**Held-out view** (fig. 5.3 analogue; {v['photo_pixels']} pixels, "
            f"{v['photo_pixels_left_out_edges']} silhouette/edge pixels left out): mean ΔE2000 "
            f"{fmt(v['delta_e2000_vs_photo_mean'])} (ΔE < 30: "
            f"{fmt(v['delta_e2000_vs_photo_mean_below_30'])}); without colour management "
            f"(fig. 5.1 analogue): {fmt(v['uncalibrated_delta_e2000_vs_photo_mean'])} "
            f"(ΔE < 30: {fmt(v['uncalibrated_delta_e2000_vs_photo_mean_below_30'])}); with "
            f"colour management: {fmt(v['calibrated_delta_e2000_vs_photo_mean'])}.",
            "",
        ]
        imgs = [model_dir / "validation" / name for name in v.get("photo_images", [])]
        lines += copy_images(imgs, report_dir, alt="ΔE2000 of the held-out view")
    if v.get("brdf_rel_rms"):
        lines += ["", "**BRDF error** (relative RMS over fixed direction pairs):", ""]
        lines += table(
            ("material", "brdf_rel_rms", "texels"),
            ((k, fmt(x), v["brdf_texels"].get(k, "")) for k, x in v["brdf_rel_rms"].items()),
        )
    out = v.get("output") or {}
    figs = [Path(p) for p in out.get("files", []) if str(p).endswith(".png")]
    if figs:
        lines += ["", "**Output** (§5.5: displays, soft proof, gamuts):", ""]
        lines += copy_images(figs, report_dir, alt="output")
    return "\n".join(lines) + "\n"
