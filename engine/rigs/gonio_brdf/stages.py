"""The seven stages of the gonio-BRDF rig (engine/rigs/contract.py; docs/gonio-brdf.md).

Frames: ``chart`` (the colour chart at every exposure) and ``view_NN`` (one spectral render of
the object per view, exposed at every time of the series). Each frame writes its exposures as
16-bit TIFFs of the camera's DN (``frames/<id>_e<k>.tif``), readable by ``python -m engine
hdr``. The fit characterises the camera on the chart, merges every view in XYZ (eq. 5.1-5.2),
resamples the views onto the object's atlas and fits the spatially varying Lafortune model; the
same data is also fitted the other way — without colour management (camera RGB as sRGB,
fig. 5.1), or with it when the rig asks for the uncalibrated fit — into ``model/comparison/``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import BadInput
from ...sim.runtime import check_cancel, stage_callables
from . import poses

RNG_STREAM_SENSOR = 4711


def check_rig(rig: dict) -> list[str]:
    problems = []
    obj = rig["object"]
    names = [m["name"] for m in obj["materials"]]
    if len(set(names)) != len(names):
        problems.append(f"[object] materials: names must be unique, got {names}")
    for j, m in enumerate(obj["materials"]):
        where = f"[object] materials[{j}]"
        if m["blend_with"] and m["blend_with"] not in names:
            problems.append(
                f"{where} blend_with = {m['blend_with']!r}: expected the name of another "
                f"material ({', '.join(repr(n) for n in names)})"
            )
        if m["blend_with"] == m["name"]:
            problems.append(f"{where} blend_with: a material cannot blend with itself")
        if m["gloss_model"] == "lafortune":
            from .lafortune import LafortuneModel

            try:
                LafortuneModel.from_table({"kd": m["kd"], "lobes": m["lobes"]}, where=f"{where}")
            except BadInput as exc:
                problems.extend(exc.problems if hasattr(exc, "problems") else [str(exc)])
    if obj["preset"] != "chart_only" and not any(m["region"] for m in obj["materials"]):
        problems.append(
            "[object] materials: at least one material must cover a region of the object "
            "(its region key); chart_only needs none"
        )
    for table in ("camera", "light"):
        t = rig[table]
        if t["elevation_min_deg"] > t["elevation_max_deg"]:
            problems.append(
                f"[{table}] elevation_min_deg = {t['elevation_min_deg']}: must not exceed "
                f"elevation_max_deg = {t['elevation_max_deg']}"
            )
    if rig["fit"]["hdr_method"] == "robertson" and rig["fit"]["characterisation"] == "icc":
        problems.append(
            "[fit] hdr_method = 'robertson': the ICC path applies its profile to each "
            "exposure's device values before the thesis merge; use hdr_method = 'thesis' with "
            "characterisation = 'icc', or a float characterisation with Robertson"
        )
    if rig["chart"]["patches"]:
        try:
            _patch_names(rig)
        except BadInput as exc:
            problems.extend(exc.problems if hasattr(exc, "problems") else [str(exc)])
    if rig["views"]["holdout"] >= rig["views"]["count"]:
        problems.append(
            f"[views] holdout = {rig['views']['holdout']}: must be below count = "
            f"{rig['views']['count']} (the fit needs views)"
        )
    return problems


def chart_only(rig: dict) -> bool:
    return rig["object"]["preset"] == "chart_only"


def exposure_times(rig: dict) -> list[float]:
    from ...camera import exposure_series

    v = rig["views"]
    return [
        float(t) for t in exposure_series(v["exposures"], v["exposure_base_s"], v["exposure_ratio"])
    ]


def plan_frames(rig: dict) -> list[dict]:
    frames = [{"id": "chart", "type": "chart", "index": 0}]
    if not chart_only(rig):
        frames += [
            {"id": f"view_{v:02d}", "type": "view", "index": v + 1}
            for v in range(rig["views"]["count"])
        ]
    return frames


def _patch_names(rig: dict) -> list[str]:
    from . import colour_chart

    names = colour_chart.patch_names(rig["chart"]["chart"])
    wanted = rig["chart"]["patches"]
    if wanted:
        colour_chart.check_patches(list(wanted), names, "[chart] patches")
        return list(wanted)
    return names


def calibration(rig: dict) -> dict:
    """What the lab calibrates: poses, intrinsics, light positions, SPDs, exposure times."""
    from . import simulate

    cam = rig["camera"]
    names = _patch_names(rig)
    chart_cam, chart_light = poses.chart_pose(rig)
    chart = simulate.chart_layout(rig, chart_cam, chart_light, patch_mm=rig["chart"]["patch_mm"])
    chart["chart"] = rig["chart"]["chart"]
    from . import colour_chart

    all_names = colour_chart.patch_names(rig["chart"]["chart"])
    idx = [all_names.index(n) for n in names]
    chart["patch_names"] = names
    chart["patch_index"] = idx
    corners = np.asarray(chart["patch_corners_mm"], float)
    chart["patch_centres_mm"] = corners.mean(axis=1).tolist()
    return {
        "object_at": "origin (bounding-box centre), z up",
        "exposure_times_s": exposure_times(rig),
        "camera": {
            "sensitivities": cam["sensitivities"],
            "response": cam["response"],
            "bit_depth": cam["bit_depth"],
            "full_well_e": cam["full_well_e"],
            "read_noise_e": cam["read_noise_e"],
            "bayer": cam["bayer"],
        },
        "light": {"spd": rig["light"]["spd"], "type": "point (isotropic)"},
        "views": [] if chart_only(rig) else poses.views(rig),
        "chart": chart,
    }


def sim_rig(rig: dict) -> dict:
    """The rig as the simulator reads it: ``materials`` at the top, one per region, a blended
    material carrying its partner as ``second`` (weighted by the object's vertex weight)."""
    import copy

    mats = {m["name"]: m for m in rig["object"]["materials"]}
    out = copy.deepcopy(rig)
    resolved = []
    for m in rig["object"]["materials"]:
        if not m["region"]:
            continue
        r = _material_table(m)
        if m["blend_with"]:
            r["second"] = _material_table(mats[m["blend_with"]])
            r["weight_texture"] = "vertex_weight"
        resolved.append(r)
    out["materials"] = resolved
    return out


def _material_table(m: dict) -> dict:
    """One material as the simulator's table (only the keys its model uses)."""
    out = {"name": m["name"], "region": m["region"], "gloss_model": m["gloss_model"]}
    if m["gloss_model"] == "lafortune":
        out["kd"] = list(m["kd"])
        out["lobes"] = [dict(lobe) for lobe in m["lobes"]]
    else:
        out["reflectance"] = m["reflectance"]
        out["roughness"] = m["roughness"]
        out["specular"] = m["specular"]
    return out


def material_tables(rig: dict) -> dict[str, dict]:
    """Every material by name in the simulator's form (blended partners included alone)."""
    return {m["name"]: _material_table(m) for m in rig["object"]["materials"]}


def spectral_variant(variant: str | None) -> str | None:
    if variant and variant.endswith("_rgb"):
        return variant[: -len("_rgb")] + "_spectral"
    return variant


def signal_scale(rig: dict) -> float:
    """e⁻/s per specfilm unit: a white diffuser facing the light at its distance reaches
    ``views.white_level`` of the full well in the shortest exposure (camera green)."""
    from . import sensor, spectra

    return float(
        sensor.signal_scale(
            spectra.light_spd(rig["light"]["spd"]),
            spectra.camera_sensitivities(rig["camera"]["sensitivities"]),
            rig["light"]["distance_mm"],
            rig["camera"]["full_well_e"],
            rig["views"]["white_level"],
            exposure_times(rig)[0],
        )
    )


def simulate_frame(rig: dict, frame: dict, capture, progress, variant: str | None) -> dict:
    from . import images, sensor, simulate
    from .colour_path import camera_model

    prog, cancelled = stage_callables(progress)
    check_cancel(cancelled)
    calib = calibration(rig)
    spp = rig["camera"]["spp"]
    var = spectral_variant(variant)
    if frame["type"] == "chart":
        signal = simulate.render_chart(rig, calib, var, rig["chart"]["spp"], prog, seed=rig["seed"])
    else:
        view = calib["views"][frame["index"] - 1]
        signal = simulate.render_view(sim_rig(rig), calib, view, var, spp, prog, capture.rig_root)
    signal = np.asarray(signal, float) * signal_scale(rig)
    rng = np.random.default_rng([rig["seed"], RNG_STREAM_SENSOR, frame["index"]])
    times = calib["exposure_times_s"]
    dns = sensor.expose_series(signal, camera_model(calib), times, rng, rig["camera"]["bayer"])
    files = []
    for k, dn in enumerate(dns):
        rel = f"frames/{frame['id']}_e{k}.tif"
        arr = np.asarray(dn).astype(np.uint16)
        capture.write_file(rel, lambda p, a=arr: images.write_tiff16(p, a))
        files.append(rel)
    cam = camera_model(calib)
    from ...sim.mitsuba_env import chosen_variant

    chosen = chosen_variant()
    return {
        "id": frame["id"],
        "type": frame["type"],
        "index": frame["index"],
        "files": files,
        "exposure_times_s": times,
        "saturated_fraction_longest": float(np.mean(np.asarray(dns[-1]) >= cam.dn_max)),
        "variant": chosen.variant if chosen else None,
    }


def read_frame_images(capture, frame_id: str) -> list[np.ndarray]:
    from . import images

    rec = capture.frame(frame_id)
    return [images.read_image(capture.path(f)).pixels for f in rec["files"]]


def fit(capture, model_dir, progress, rig: dict | None = None) -> dict:
    from .fitting import fit_capture

    return fit_capture(capture, Path(model_dir), progress, rig or capture.rig)


def validate(capture, model_dir, progress) -> dict:
    from .validation import validate_model

    return validate_model(capture, Path(model_dir), progress)


def report(capture, model_dir, validation: dict, report_dir) -> str:
    from .validation_report import write_report

    return write_report(capture, Path(model_dir), validation, Path(report_dir))


SIZES = {
    # test: the regression tests (a few seconds a scene); demo: `make demo` (the whole demo
    # stays within about 20 minutes on 2 cores); full: the rig as written.
    "test": {"views": 12, "px": 96, "spp": 8, "atlas": 128, "segments": 16},
    "demo": {"views": 16, "px": 128, "spp": 16, "atlas": 192, "segments": 24},
}


def resize(rig: dict, size: str) -> dict:
    import copy

    out = copy.deepcopy(rig)
    if size == "full":
        return out
    s = SIZES[size]
    v = out["views"]
    v["count"] = min(v["count"], s["views"])
    v["holdout"] = min(v["holdout"], max(1, v["count"] // 8))
    c = out["camera"]
    scale = min(1.0, s["px"] / max(c["width_px"], c["height_px"]))
    c["width_px"] = max(16, int(round(c["width_px"] * scale)))
    c["height_px"] = max(16, int(round(c["height_px"] * scale)))
    c["spp"] = min(c["spp"], s["spp"])
    out["fit"]["atlas_px"] = min(out["fit"]["atlas_px"], s["atlas"])
    out["object"]["segments"] = min(out["object"]["segments"], s["segments"])
    out["validation"]["holdout_spp"] = min(out["validation"]["holdout_spp"], 4 * s["spp"])
    return out
