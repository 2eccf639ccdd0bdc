"""Pipeline stages of the slanted-edge rig: plan, simulate, fit (MTF), validate, report."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ...atomic import write_json
from ...errors import BadInput
from ...model import load_model, write_model
from .curves import first_crossing
from .schema import SCANNER_PRESETS, SCHEMA

# Frequencies (cycles per scanner sample) on which series curves are averaged: up to twice the
# Nyquist frequency, the range the binned profile resolves (thesis fig. 4.5).
SERIES_GRID = np.linspace(0.0, 1.0, 129)


# ---------------------------------------------------------------------------------------------
# Planning


def _parse_setting(parameter: str, text: str) -> Any:
    """Turn one sweep value (written as a string) into the value of ``parameter``."""
    if parameter == "scanner_preset":
        if text not in SCANNER_PRESETS:
            raise ValueError(f"one of {', '.join(repr(k) for k in SCANNER_PRESETS)}")
        return text
    section, key = parameter.split(".")
    field = SCHEMA[section][key]
    if field.kind == "float":
        value: Any = float(text)
    elif field.kind == "int":
        value = int(text)
    elif field.kind == "bool":
        if text.lower() not in ("true", "false"):
            raise ValueError("true or false")
        value = text.lower() == "true"
    else:
        value = text
    if field.choices is not None and value not in field.choices:
        raise ValueError(field.allowed())
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if (
            not math.isfinite(value)
            or (field.min is not None and value < field.min)
            or (field.max is not None and value > field.max)
        ):
            raise ValueError(field.allowed())
    return value


def check_rig(rig: dict) -> list[str]:
    """Cross-field checks run after the per-key validation of the rig file."""
    problems = []
    series = rig["series"]
    if series["type"] == "sweep":
        if not series["values"]:
            problems.append(
                "[series] values = []: expected at least one value for a sweep series "
                f"of {series['parameter']!r}"
            )
        for v in series["values"]:
            try:
                _parse_setting(series["parameter"], v)
            except ValueError as exc:
                problems.append(
                    f"[series] values: {v!r} is not a value of {series['parameter']!r}: "
                    f"expected {exc}"
                )
    return problems


def apply_setting(rig: dict, parameter: str, text: str) -> dict:
    """A copy of ``rig`` with one series setting applied."""
    out = copy.deepcopy(rig)
    value = _parse_setting(parameter, text)
    if parameter == "scanner_preset":
        out["scanner"].update(SCANNER_PRESETS[value])
    else:
        section, key = parameter.split(".")
        out[section][key] = value
    return out


def plan_frames(rig: dict) -> list[dict]:
    """One frame per scan: settings of the series × repeated scans with pose jitter."""
    from .target import jitter_pose

    series = rig["series"]
    settings = series["values"] if series["type"] == "sweep" else [""]
    repeats = series["scans"]
    same = rescans_same_raw_scan(rig)
    frames = []
    k = 0
    for setting in settings:
        for r in range(repeats):
            rng = np.random.default_rng([rig["seed"], 7919, r if same else k])
            jitter = series["type"] != "single" and r > 0
            pose = (
                jitter_pose(rng, series["jitter_deg"], series["jitter_mm"])
                if jitter
                else jitter_pose(rng, 0.0, 0.0)
            )
            frames.append(
                {
                    "id": f"scan_{k:03d}",
                    "index": k,
                    "setting": setting,
                    "repeat": r,
                    "pose": {"rot_deg": list(pose.rot_deg), "shift_mm": list(pose.shift_mm)},
                }
            )
            k += 1
    return frames


def rescans_same_raw_scan(rig: dict) -> bool:
    """A sweep of a post-processing setting filters the *same* raw scan per repeat (as the
    thesis filtered one scan 0, 1, 5, 10 times), so only the filter differs between settings."""
    series = rig["series"]
    return series["type"] == "sweep" and series["parameter"].startswith("postprocess.")


def frame_rig(rig: dict, frame: dict) -> dict:
    """The rig as scanned for one frame: its series setting applied, the region of interest
    cropped (same angular pixel size, so the same point spacing)."""
    if rig["series"]["type"] == "sweep":
        rig = apply_setting(rig, rig["series"]["parameter"], frame["setting"])
    return crop_to_roi(rig)


def crop_to_roi(rig: dict) -> dict:
    s = rig["scanner"]
    frac = s["roi_fraction"]
    if frac >= 1.0:
        return rig
    out = copy.deepcopy(rig)
    s = out["scanner"]
    w0 = s["camera_width_px"]
    s["camera_width_px"] = max(32, int(round(w0 * frac)))
    s["camera_height_px"] = max(32, int(round(s["camera_height_px"] * frac)))
    s["sweep_positions"] = max(16, int(round(s["sweep_positions"] * frac)))
    half = math.atan(math.tan(math.radians(s["fov_deg"]) / 2) * s["camera_width_px"] / w0)
    s["fov_deg"] = math.degrees(2 * half)
    s["grid_cols"] = max(32, int(round(s["grid_cols"] * frac)))
    s["grid_rows"] = max(32, int(round(s["grid_rows"] * frac)))
    s["roi_fraction"] = 1.0
    return out


def calibration(rig: dict) -> dict:
    """The scanner's calibration as a lab would record it (intrinsics, baseline, grid)."""
    s = crop_to_roi(rig)["scanner"]
    if s["mode"] == "known_answer":
        return {
            "model": "orthographic range grid",
            "grid_rows": s["grid_rows"],
            "grid_cols": s["grid_cols"],
            "spacing_mm": s["spacing_mm"],
        }
    if s["mode"] == "file":
        return {"model": "external scan", "scan_file": s["scan_file"]}
    fx = 0.5 * s["camera_width_px"] / math.tan(math.radians(s["fov_deg"]) / 2)
    return {
        "model": "laser triangulation: pinhole camera at the origin looking along -z, laser "
        "projector below it at (0, -baseline, 0) sweeping a horizontal plane",
        "focal_px": fx,
        "principal_point_px": [s["camera_width_px"] / 2, s["camera_height_px"] / 2],
        "image_size_px": [s["camera_width_px"], s["camera_height_px"]],
        "baseline_mm": s["baseline_mm"],
        "sweep_positions": s["sweep_positions"],
    }


# ---------------------------------------------------------------------------------------------
# Simulation


def simulate_frame(rig: dict, frame: dict, capture, progress, variant: str | None) -> dict:
    from . import scanio
    from .target import Pose

    frig = frame_rig(rig, frame)
    pose = Pose(tuple(frame["pose"]["rot_deg"]), tuple(frame["pose"]["shift_mm"]))
    mode = frig["scanner"]["mode"]
    if mode == "file":
        root = capture.rig_root
        points = scanio.read_scan(root / frig["scanner"]["scan_file"])
    else:
        points = _raw_scan(rig, frig, frame, pose, progress, variant)
        from .postprocess import apply_postprocess

        points = apply_postprocess(points, frig["postprocess"])
    rel = f"frames/{frame['id']}.ply"
    capture.write_file(rel, lambda p: scanio.write_range_grid_ply(p, points, binary=True))
    valid = int(np.isfinite(points[..., 2]).sum())
    from ...sim.mitsuba_env import chosen_variant

    chosen = chosen_variant()
    return {
        "id": frame["id"],
        "file": rel,
        "setting": frame["setting"],
        "repeat": frame["repeat"],
        "pose": frame["pose"],
        "mode": mode,
        "rows": int(points.shape[0]),
        "cols": int(points.shape[1]),
        "valid_points": valid,
        "variant": chosen.variant if (chosen and mode != "file") else None,
    }


_RAW_CACHE: dict[str, np.ndarray] = {}


def _raw_scan(rig, frig, frame, pose, progress, variant) -> np.ndarray:
    """The unfiltered scan of one frame; shared between settings of a post-processing sweep."""
    from .scanner import scan_known_answer, scan_physical

    same = rescans_same_raw_scan(rig)
    key = json.dumps(
        [frig["target"], frig["scanner"], frig["known_answer"], frame["pose"], frame["repeat"]],
        sort_keys=True,
    )
    if same and key in _RAW_CACHE:
        return _RAW_CACHE[key].copy()
    rng = np.random.default_rng([rig["seed"], 104729, frame["repeat"] if same else frame["index"]])
    scan = scan_physical if frig["scanner"]["mode"] == "physical" else scan_known_answer
    points = scan(
        frig,
        pose,
        rng,
        progress=progress.update,
        cancelled=lambda: progress.cancelled,
        variant=variant,
    )
    if same:
        _RAW_CACHE.clear()
        _RAW_CACHE[key] = points.copy()
    return points


# ---------------------------------------------------------------------------------------------
# Fitting: the MTF of every scan, then mean ± std per setting


def _setting_label(rig: dict, setting: str) -> str:
    if rig["series"]["type"] != "sweep":
        return rig["name"]
    return f"{rig['series']['parameter'].split('.')[-1]} = {setting}"


def _resample(result: dict) -> np.ndarray:
    f = np.asarray(result["frequency_cyc_per_sample"], float)
    m = np.asarray(result["mtf"], float)
    return np.interp(SERIES_GRID, f, m, right=np.nan)


def fit(capture, model_dir: Path, progress, rig: dict | None = None) -> dict:
    from . import plots, scanio
    from .mtf import analyse_scan

    rig = rig or capture.rig
    an = rig["analysis"]
    scans = []
    plots_dir = model_dir / "plots"
    plots_dir.mkdir(parents=True, exist_ok=True)
    n = len(capture.frames)
    groups: dict[str, list[dict]] = {}
    curves_arrays: dict[str, np.ndarray] = {}
    for i, rec in enumerate(capture.frames):
        progress.update(i / n, f"MTF of {rec['id']} ({i + 1}/{n})")
        scan_path = capture.path(rec["file"])
        points = scanio.read_scan(scan_path)
        try:
            result = analyse_scan(
                points, edge=an["edge"], estimator=an["estimator"], bins_log2=an["bins_log2"]
            )
        except BadInput as exc:
            raise BadInput([f"{scan_path}: {p}" for p in exc.problems]) from None
        res = result.to_json()
        write_json(model_dir / "scans" / f"{rec['id']}.json", res)
        entry = {
            "id": rec["id"],
            "setting": rec["setting"],
            "scan_file": str(scan_path),
            "mtf_file": f"scans/{rec['id']}.json",
            "mtf50_cyc_per_mm": res["mtf50_cyc_per_mm"],
            "mtf10_cyc_per_mm": res["mtf10_cyc_per_mm"],
            "mtf_at_nyquist": res["mtf_at_nyquist"],
            "nyquist_cyc_per_mm": res["nyquist_cyc_per_mm"],
            "points_used": res["points_used"],
            "warnings": res["warnings"],
        }
        scans.append(entry)
        groups.setdefault(rec["setting"], []).append(res)
        if rec["repeat"] == 0:
            tag = rec["id"]
            plots.plot_profiles(result, plots_dir / f"profiles_{tag}.png")
            plots.plot_spectra(result, plots_dir / f"spectra_{tag}.png")
            plots.plot_mtf(
                result, plots_dir / f"mtf_{tag}.png", analytic_sigma_mm=_truth_sigma(rig, rec)
            )
        curves_arrays[f"mtf_{rec['id']}"] = np.nan_to_num(_resample(res), nan=0.0)
    progress.update(0.9, "series")
    series = []
    for setting, results in groups.items():
        stack = np.array([_resample(r) for r in results])
        nyq = float(np.mean([r["nyquist_cyc_per_mm"] for r in results]))
        spacing = float(np.mean([r["sample_spacing_mm"] for r in results]))
        ok = ~np.isnan(stack).any(axis=0)  # frequencies every scan of the setting reaches
        mean = np.zeros(stack.shape[1])
        std = np.zeros(stack.shape[1])
        mean[ok] = stack[:, ok].mean(axis=0)
        if len(results) > 1:
            std[ok] = stack[:, ok].std(axis=0)
        m50 = [r["mtf50_cyc_per_mm"] for r in results if r["mtf50_cyc_per_mm"] is not None]
        m10 = [r["mtf10_cyc_per_mm"] for r in results if r["mtf10_cyc_per_mm"] is not None]
        series.append(
            {
                "setting": setting,
                "label": _setting_label(rig, setting),
                "scans": len(results),
                "frequency_cyc_per_sample": SERIES_GRID[ok].tolist(),
                "frequency_cyc_per_mm": (SERIES_GRID[ok] / spacing).tolist(),
                "mtf": mean[ok].tolist(),
                "mtf_std": std[ok].tolist(),
                "nyquist_cyc_per_mm": nyq,
                "sample_spacing_mm": spacing,
                "mtf50_cyc_per_mm": float(np.mean(m50)) if m50 else None,
                "mtf50_std_cyc_per_mm": float(np.std(m50)) if len(m50) > 1 else 0.0,
                "mtf10_cyc_per_mm": float(np.mean(m10)) if m10 else None,
                "mtf_at_nyquist": float(np.mean([r["mtf_at_nyquist"] for r in results])),
                "points_used": int(np.mean([r["points_used"] for r in results])),
            }
        )
    plot_files = {}
    if rig["series"]["type"] != "single" or len(series) > 1:
        plots.plot_series(
            series,
            plots_dir / "series_relative.png",
            title=f"{rig['name']}: MTF (Nyquist-normalised)",
            absolute=False,
        )
        plots.plot_series(
            series,
            plots_dir / "series_absolute.png",
            title=f"{rig['name']}: MTF (cycles/mm)",
            absolute=True,
        )
        plot_files["series_relative"] = str(plots_dir / "series_relative.png")
        plot_files["series_absolute"] = str(plots_dir / "series_absolute.png")
    first = scans[0]["id"]
    for name in ("profiles", "spectra", "mtf"):
        plot_files[name] = str(plots_dir / f"{name}_{first}.png")
    s0 = series[0]
    summary = {
        "mtf50_cyc_per_mm": s0["mtf50_cyc_per_mm"],
        "mtf10_cyc_per_mm": s0["mtf10_cyc_per_mm"],
        "mtf_at_nyquist": s0["mtf_at_nyquist"],
        "nyquist_cyc_per_mm": s0["nyquist_cyc_per_mm"],
        "sample_spacing_mm": s0["sample_spacing_mm"],
        "points_used": s0["points_used"],
        "scans": len(scans),
        "estimator": an["estimator"],
    }
    results = {"summary": summary, "scans": scans, "series": series, "plots": plot_files}
    curves_arrays["series_frequency_cyc_per_sample"] = SERIES_GRID.copy()
    write_model(
        model_dir,
        "slanted_edge",
        capture_root=capture.root,
        units={"frequency": "cycles/mm and cycles/sample", "length": "mm"},
        results=results,
        arrays=curves_arrays,
    )
    progress.update(1.0, "MTF done")
    return summary


# ---------------------------------------------------------------------------------------------
# Validation against the independent truth


def truth_transfer(rig: dict, f_cyc_per_mm: np.ndarray, spacing_mm: float) -> np.ndarray | None:
    """The exact MTF of a known-answer scan, or None where no closed form exists.

    ``spacing_mm`` is the grid's spacing (``scanner.spacing_mm``), not the analysis' step
    across the edge (which is ``spacing · cos(slant)``).

    Gaussian PSF: exp(-2 pi^2 sigma^2 f^2). Grid smoothing ``p += w (mean4 - p)`` applied to a
    profile that depends only on u = x cos(t) - y sin(t) is the linear filter
    H = 1 - w (1 - (cos(2 pi f d cos t) + cos(2 pi f d sin t)) / 2) per step, d the spacing.
    The median noise filter is not linear: no truth.
    """
    s = rig["scanner"]
    if s["mode"] != "known_answer" or rig["postprocess"]["noise_filter"]:
        return None
    sigma = rig["known_answer"]["psf_sigma_mm"]
    f = np.asarray(f_cyc_per_mm, float)
    h = np.exp(-2.0 * math.pi**2 * sigma**2 * f**2)
    t = math.radians(rig["target"]["slant_deg"])
    if rig["known_answer"]["area_sampling"]:
        # the average over a square cell, seen across an edge slanted by t
        h = h * np.sinc(f * spacing_mm * math.cos(t)) * np.sinc(f * spacing_mm * math.sin(t))
    n, w = rig["postprocess"]["smoothing_iterations"], rig["postprocess"]["smoothing_weight"]
    if n:
        mean4 = (
            np.cos(2 * math.pi * f * spacing_mm * math.cos(t))
            + np.cos(2 * math.pi * f * spacing_mm * math.sin(t))
        ) / 2
        h = h * (1 - w * (1 - mean4)) ** n
    return np.abs(h)


def _truth_sigma(rig: dict, rec: dict) -> float | None:
    frig = frame_rig(rig, {"setting": rec["setting"]}) if rig["series"]["type"] == "sweep" else rig
    if frig["scanner"]["mode"] != "known_answer":
        return None
    if frig["postprocess"]["noise_filter"] or frig["postprocess"]["smoothing_iterations"]:
        return None
    if frig["known_answer"]["area_sampling"]:
        return None
    return frig["known_answer"]["psf_sigma_mm"]


def validate(capture, model_dir: Path, progress) -> dict:
    """Geometry against the true target for every scan; the MTF against its closed form."""
    from .target import Pose, edge_line, face_normals

    rig = capture.rig
    index, _ = load_model(model_dir, "slanted_edge")
    out_scans = []
    for entry in index["results"]["scans"]:
        rec = capture.frame(entry["id"])
        frig = frame_rig(rig, rec)
        res = json.loads((model_dir / entry["mtf_file"]).read_text())
        pose = Pose(tuple(rec["pose"]["rot_deg"]), tuple(rec["pose"]["shift_mm"]))
        n1, n2 = face_normals(frig["target"], pose)
        true_angle = 180.0 - math.degrees(math.acos(float(np.clip(np.dot(n1, n2), -1, 1))))
        _, d = edge_line(frig["target"], pose)
        # Signed slant of the edge's image against the sensor axis it runs along, as the
        # analysis measures it: atan(dx/dy) for a vertical edge, atan(dy/dx) for a horizontal.
        along, across = (d[1], d[0]) if res["edge_direction"] == "vertical" else (d[0], d[1])
        if along < 0:
            along, across = -along, -across
        true_slant = math.degrees(math.atan2(across, along))
        v = {
            "id": entry["id"],
            "setting": entry["setting"],
            "edge_angle_true_deg": true_angle,
            "edge_angle_error_deg": res["edge_angle_deg"] - true_angle,
            "slant_true_deg": true_slant,
            "slant_error_deg": res["slant_deg"] - true_slant,
            "plane_fit_rms_mm": res["plane_fit_rms_mm"],
        }
        f = np.asarray(res["frequency_cyc_per_mm"], float)
        truth = truth_transfer(frig, f, frig["scanner"]["spacing_mm"])
        if truth is not None:
            m = np.asarray(res["mtf"], float)
            upto = f <= res["nyquist_cyc_per_mm"] * (1 + 1e-9)
            t50 = first_crossing(f, truth, 0.5)
            v["truth"] = "analytic"
            v["mtf_mean_abs_error_to_nyquist"] = float(np.mean(np.abs(m[upto] - truth[upto])))
            v["mtf50_true_cyc_per_mm"] = t50
            if t50 and res["mtf50_cyc_per_mm"]:
                v["mtf50_rel_error"] = res["mtf50_cyc_per_mm"] / t50 - 1.0
        else:
            v["truth"] = "geometry only (no closed-form MTF for this scanner)"
        out_scans.append(v)
    errs = [abs(s["mtf50_rel_error"]) for s in out_scans if "mtf50_rel_error" in s]
    maes = [
        s["mtf_mean_abs_error_to_nyquist"]
        for s in out_scans
        if "truth" in s and "mtf_mean_abs_error_to_nyquist" in s
    ]
    summary = {
        "scans": out_scans,
        "max_abs_edge_angle_error_deg": max(abs(s["edge_angle_error_deg"]) for s in out_scans),
        "max_abs_slant_error_deg": max(abs(s["slant_error_deg"]) for s in out_scans),
        "max_abs_mtf50_rel_error": max(errs) if errs else None,
        "max_mtf_mean_abs_error_to_nyquist": max(maes) if maes else None,
        "series": [
            {
                k: s[k]
                for k in (
                    "label",
                    "mtf50_cyc_per_mm",
                    "mtf50_std_cyc_per_mm",
                    "mtf10_cyc_per_mm",
                    "mtf_at_nyquist",
                    "nyquist_cyc_per_mm",
                )
            }
            for s in index["results"]["series"]
        ],
    }
    return summary


# ---------------------------------------------------------------------------------------------
# Report and sizes


def report(capture, model_dir: Path, validation: dict, report_dir: Path) -> str:
    from ...report_md import copy_images, fmt, grouped_warnings, table

    index, _ = load_model(model_dir, "slanted_edge")
    res = index["results"]
    rig = capture.rig
    lines = [
        f"Slanted-edge MTF, scanner mode `{rig['scanner']['mode']}`, estimator "
        f"`{rig['analysis']['estimator']}`, series `{rig['series']['type']}`, "
        f"{len(res['scans'])} scan(s).",
        "",
    ]
    lines += table(
        (
            "setting",
            "scans",
            "MTF50 (cyc/mm)",
            "± std",
            "MTF10 (cyc/mm)",
            "MTF(Nyquist)",
            "Nyquist (cyc/mm)",
            "points",
        ),
        (
            (
                s["label"],
                s["scans"],
                fmt(s["mtf50_cyc_per_mm"]),
                fmt(s["mtf50_std_cyc_per_mm"]),
                fmt(s["mtf10_cyc_per_mm"]),
                fmt(s["mtf_at_nyquist"]),
                fmt(s["nyquist_cyc_per_mm"]),
                s["points_used"],
            )
            for s in res["series"]
        ),
    )
    lines += ["", "**Validation against the independent truth**", ""]
    lines.append(f"- max |edge angle error|: {validation['max_abs_edge_angle_error_deg']:.3f}°")
    lines.append(f"- max |slant error|: {validation['max_abs_slant_error_deg']:.3f}°")
    if validation["max_abs_mtf50_rel_error"] is not None:
        lines.append(
            f"- max |MTF50 error| vs analytic: {validation['max_abs_mtf50_rel_error'] * 100:.2f} %"
        )
        lines.append(
            "- max mean |MTF − analytic| up to Nyquist: "
            f"{validation['max_mtf_mean_abs_error_to_nyquist']:.4f}"
        )
    # One line per kind of warning (numbers differ from scan to scan), with how many scans.
    warnings = grouped_warnings(w for scan in res["scans"] for w in scan["warnings"])
    if warnings:
        lines += ["", "**Warnings**", "", *warnings]
    lines.append("")
    for name, path in res["plots"].items():
        lines += copy_images([path], report_dir, alt=name)
    return "\n".join(lines)


def resize(rig: dict, size: str) -> dict:
    """Scenes store full size, and the demo runs them so (a full VI-910 scan simulates in
    about 7 s), except the 20-scan repeatability series at half the field. ``test`` scans a centred region of interest of 0.3 of the physical scanner's
    field (same point spacing, so the same MTF), at most 4 repeats and 1 scan per sweep
    setting; see README "Scene sizes"."""
    out = copy.deepcopy(rig)
    if size == "full":
        return out
    if size == "demo":
        # 20 full scans would take half the demo: the repeatability series scans half the
        # field's width and height instead (same point spacing, a quarter of the points).
        if out["series"]["type"] == "repeatability" and out["scanner"]["mode"] == "physical":
            out["scanner"]["roi_fraction"] = min(out["scanner"]["roi_fraction"], 0.5)
        return out
    if out["scanner"]["mode"] == "physical":  # known-answer grids are cheap at full size
        out["scanner"]["roi_fraction"] = min(out["scanner"]["roi_fraction"], 0.3)
    series = out["series"]
    if series["type"] == "repeatability":
        series["scans"] = min(series["scans"], 4)
    elif series["type"] == "sweep":
        series["scans"] = min(series["scans"], 1)
    return out
