"""The light-source rig's report section: the validation tables, the plots."""

from __future__ import annotations

from pathlib import Path


def report(capture, model_dir: Path, validation: dict, report_dir: Path) -> str:
    from ...report_md import copy_images, percent, table
    from ...units import metres_label

    rig = capture.rig
    f = rig["filter"]
    lines = [
        f"Light source `{rig['luminaire']['preset'] if rig['luminaire']['source'] == 'preset' else rig['luminaire']['file']}`, "
        f"Setup {rig['setup']['type']}, {f['basis']} filter {f['width_mm']:g} mm, "
        f"{f['views_u']}×{f['views_v']} views, M {f['resolution']}².",
        "",
    ]
    rows = validation["planes"]
    lines += [
        "Inside the completely measured window (rays cross S where the filters' summed "
        "weight is within 2 % of 1 and reach M), against the mean of two independent truth "
        "renders (the closed form for the Lambertian disk):",
        "",
    ]
    lines += table(
        (
            "distance",
            "window",
            "near field (exact, eq. 6.6)",
            "truth noise removed [95 % CI]",
            "truth noise",
            "capture photon noise",
            "systematic floor",
            "spot sum (Blender, eq. 6.13)",
            "far field from front",
            "far field from photometric centre",
            "far field, best centre for this distance",
            "near-field advantage vs best far field",
        ),
        (
            (
                metres_label(r["distance_mm"])
                + ("" if r["completely_measured"] else " (partly unmeasured)"),
                f"{r['plane_size_mm'] / 1000:.2f} m",
                percent(r["near_field_rel_rms_window"]),
                f"{percent(r['near_field_rel_rms_noise_corrected'])} "
                f"[{percent(r['near_field_rel_rms_noise_corrected_ci95'][0])}, "
                f"{percent(r['near_field_rel_rms_noise_corrected_ci95'][1])}]",
                percent(r["truth_noise_rel_rms"]),
                percent(r["capture_photon_noise_rel_rms"]),
                percent(r["near_field_rel_rms_systematic"]),
                percent(r["spot_sum_rel_rms_window"]),
                percent(r["far_field_rel_rms"]),
                percent(r["far_field_rel_rms_centre"]),
                f"{percent(r['far_field_rel_rms_best'])} "
                f"({r['far_field_best_centre_offset_mm']:+.0f} mm)",
                f"{r['near_field_advantage_vs_best_far_field']:.2f}×",
            )
            for r in rows
        ),
    )
    lines += [
        "",
        f"Captured: {percent(validation['captured_power_fraction'], 1)} of the luminaire's "
        f"forward power ({validation['forward_power_w']:.3g} W) reaches M through the board "
        "(`captured_power_fraction`); the model and the Blender light clip at that cone. "
        "Over the whole lit plane (the square holding 99 % of the forward power, at most "
        "8 windows wide):",
        "",
    ]
    lines += table(
        (
            "distance",
            "lit plane",
            "holds of forward power",
            "near field, whole plane",
            "far field from best centre, whole plane",
            "truth power outside window",
            "missing outside window",
        ),
        (
            (
                metres_label(r["distance_mm"]),
                f"{r['lit_plane_size_mm'] / 1000:.2f} m",
                percent(r["lit_plane_forward_power_fraction"], 1),
                percent(r["near_field_rel_rms_plane"]),
                percent(r["far_field_rel_rms_best_plane"]),
                percent(r["truth_power_fraction_outside_window"], 1),
                percent(r["missing_power_fraction_outside_window"], 1),
            )
            for r in rows
        ),
    )
    lines += [
        "",
        "Far field: the point source sits at the photometric centre fitted to the "
        "reconstruction (least squares over the planes, never the truth), "
        f"{validation['far_field_centre_offset_mm']:+.1f} mm from the luminaire front along "
        "the axis (negative: behind it). The best far field at a distance is the best of the "
        "front, that centre and a centre fitted the same way to that plane alone (offset in "
        "brackets), chosen against the truth: the fairest baseline for the near field. The "
        "systematic floor is the error with the truth's "
        "noise and the capture's photon noise (propagated into the model) removed.",
    ]
    if not all(r["completely_measured"] for r in rows):
        lines += [
            "",
            "Planes marked *partly unmeasured* get light the setup could not record (the "
            "luminaire is wider than the filter grid or M, as with the thesis' Setup A): "
            "their error includes that missing light.",
        ]
    p = validation["photon_test"]
    lines += [
        "",
        f"Importance sampler: {p['photons']:,} photons on the first plane, {p['bins']} bins, "
        f"max |z| = {p['max_abs_z']:.2f} (Šidák threshold {p['sidak_threshold']:.2f}): "
        f"{'passed' if p['passed'] else 'FAILED'}.",
        "",
    ]
    lines += copy_images(
        sorted((model_dir / "validation").glob("*.png"))
        + sorted((model_dir / "plots").glob("*.png")),
        report_dir,
    )
    return "\n".join(lines)
