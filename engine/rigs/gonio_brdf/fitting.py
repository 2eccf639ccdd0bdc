"""The fit stage: chart → colour path, views → XYZ, atlas → samples → SVBRDF (module doc of
``stages.py``; thesis §5.2-5.4)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ...atomic import write_json, write_npz
from ...errors import BadInput
from . import colour_path as cp
from . import poses


def _colour_paths(capture, calib: dict, rig: dict, model_dir: Path) -> dict[str, cp.ColourPath]:
    """Every colour path the rig reports: the float methods, the ICC profile, uncalibrated."""
    from .colour_chart import METHODS
    from .stages import read_frame_images

    times = calib["exposure_times_s"]
    dn = read_frame_images(capture, "chart")
    inv = None
    if rig["fit"]["hdr_method"] == "robertson":
        views = [v["id"] for v in calib["views"] if not v["holdout"]]
        series = [dn] + [read_frame_images(capture, v) for v in views]
        inv = cp.robertson_response(series, times, calib)
    rates = cp.chart_rates(dn, times, calib, inv)
    names = calib["chart"]["patch_names"]
    xyz = cp.reference_xyz(calib)
    paths = {key: cp.float_path(rates, xyz, key, names) for key in METHODS}
    paths["uncalibrated"] = cp.uncalibrated_path(rates, xyz, names)
    for p in paths.values():
        p.details["inverse_response"] = inv
    want = rig["fit"]["characterisation"]
    if inv is not None:  # the ICC path works on device values through the thesis merge
        return paths
    try:
        paths["icc"] = icc_path(dn, times, calib, rates, xyz, names, model_dir)
    except BadInput:
        if want == "icc":
            raise
    return paths


def icc_path(dn, times, calib, rates, xyz, names, model_dir: Path) -> cp.ColourPath:
    """The thesis path: an ArgyllCMS input profile of the chart's best exposure (LittleCMS).

    The profile maps the device values of that exposure (0..1) to PCS XYZ; applied to rates it
    is evaluated at ``rate · T_best`` (device values of the best exposure), so it shares the
    float paths' interface. Values beyond the profile's device range are extrapolated by
    scaling: ``P(r·T) = P(r·T/s)·s`` with ``s`` the largest channel where it exceeds 1 (the
    thesis applies profiles per exposure, where values stay in range).
    """
    from . import icc

    cam = cp.camera_model(calib)
    chart = calib["chart"]
    # best exposure: the longest with no patch channel above 90 % of full scale
    patch_dev = []
    for im in dn:
        lin = cp.linearise(cam, np.asarray(im, float))
        patch_dev.append(
            np.array(
                [
                    lin[r0:r1, c0:c1].reshape(-1, 3).mean(0)  # end-exclusive boxes
                    for r0, r1, c0, c1 in (chart["patch_boxes_px"][i] for i in chart["patch_index"])
                ]
            )
        )
    ok = [k for k, pd in enumerate(patch_dev) if pd.max() < 0.9]
    if not ok:
        raise BadInput(
            "chart: every exposure over-exposes a patch; the ICC path needs one that "
            "does not (lower [views] white_level)"
        )
    best = ok[-1]
    t_best = float(times[best])
    device = rates * t_best  # corrected to the centre's irradiance, in device units
    # the profile's device values carry the response: back to DN fractions
    dev01 = cam.to_dn(device * cam.full_well_e) / cam.dn_max  # the same response
    profile = icc.build_input_profile(dev01, xyz, names, model_dir / "camera_input.icc")
    icc.check_input_profile(profile)

    def to_xyz(r):
        r = np.asarray(r, float)
        d = r * t_best
        s = np.maximum(d.max(axis=-1, keepdims=True), 1.0)
        dev = cam.to_dn(d / s * cam.full_well_e) / cam.dn_max
        return np.asarray(icc.device_to_pcs_xyz(profile, dev)) * s

    return cp.ColourPath(
        "icc",
        "ArgyllCMS colprof + LittleCMS",
        to_xyz,
        rates,
        xyz,
        names,
        {"profile": profile.name, "exposure_index": best, "exposure_s": t_best},
    )


def _chart_report(paths: dict[str, cp.ColourPath]) -> dict:
    out = {}
    for key, path in paths.items():
        de = path.chart_delta_e2000()
        out[key] = {
            "method": path.method,
            "mean": float(np.mean(de)),
            "max": float(np.max(de)),
            "per_patch": {n: float(v) for n, v in zip(path.patch_names, de, strict=True)},
            "white_Y": cp.white_y_check(path),
        }
    return out


def leave_one_out(paths_rates: np.ndarray, xyz: np.ndarray, names: list[str]) -> dict:
    """Held-out chart figure of each float method: fit on 23 patches, score the 24th."""
    from .colour_chart import METHODS, apply_characterisation, characterise, delta_e2000, white_xyz

    white = white_xyz("D50")
    out = {}
    for key, (method, options) in METHODS.items():
        de = []
        for j in range(len(names)):
            keep = np.arange(len(names)) != j
            char = characterise(paths_rates[keep], xyz[keep], method, **options)
            de.append(
                float(
                    delta_e2000(
                        apply_characterisation(char, paths_rates[j : j + 1]), xyz[j : j + 1], white
                    )[0]
                )
            )
        out[key] = {"mean": float(np.mean(de)), "max": float(np.max(de))}
    return out


def fit_capture(capture, model_dir: Path, progress, rig: dict) -> dict:
    from .stages import chart_only

    t0 = time.perf_counter()
    calib = capture.index["calibration"]
    model_dir.mkdir(parents=True, exist_ok=True)
    progress.update(0.02, "characterising the camera on the chart")
    paths = _colour_paths(capture, calib, rig, model_dir)
    chart = _chart_report(paths)
    first = next(iter(paths.values()))
    loo = leave_one_out(first.chart_rates, first.chart_xyz, first.patch_names)
    want = rig["fit"]["characterisation"]
    primary = "uncalibrated" if rig["fit"]["colour_management"] == "uncalibrated" else want
    colour = {
        "primary": primary,
        "hdr_method": rig["fit"]["hdr_method"],
        "chart_delta_e2000": chart,
        "chart_leave_one_out_delta_e2000": loo,
        "paths": {
            k: {
                "method": p.method,
                **{a: b for a, b in p.details.items() if a != "inverse_response"},
            }
            for k, p in paths.items()
        },
    }
    write_json(model_dir / "colour.json", colour)
    if chart_only(rig):
        from ...model import write_model

        write_model(
            model_dir,
            "gonio_brdf",
            capture_root=capture.root,
            units={"XYZ": "CIE 1931 2°, D50 PCS, perfect diffuser Y = 1"},
            results={"chart_only": True, "colour": colour},
            extra_files=["colour.json"],
        )
        return {"chart_only": True}
    # the same data fitted the other way: without colour management, or (when the rig asks
    # for the uncalibrated fit) with the characterisation it names
    comparison = want if primary == "uncalibrated" else "uncalibrated"
    if comparison not in paths:  # the ICC path without ArgyllCMS
        comparison = "finlayson2015_rp2"
    colour["comparison"] = comparison
    write_json(model_dir / "colour.json", colour)
    out = fit_svbrdf(capture, model_dir, progress, rig, calib, paths, primary, comparison)
    out["fit_seconds"] = time.perf_counter() - t0
    return out


def fit_svbrdf(capture, model_dir, progress, rig, calib, paths, primary, comparison) -> dict:
    from ...sim.runtime import mitsuba
    from . import atlas as atlas_mod
    from . import model_io, objects, resample, svbrdf_fit
    from .stages import read_frame_images

    fitcfg = rig["fit"]
    mesh = objects.build_object(rig, capture.rig_root, segments=rig["object"]["segments"])
    progress.update(0.08, "unwrapping the object (xatlas)")
    cn = corner_normals(mesh)
    at = atlas_mod.unwrap(mesh.vertices, mesh.faces, fitcfg["atlas_px"], corner_normals=cn)
    mi, _ = mitsuba(None, "spectral")
    geo = resample.geometry_scene(mi, mesh.vertices, mesh.faces)
    chart = calib["chart"]
    g_ref = float(
        poses.irradiance_factor(
            np.asarray(chart["centre_mm"], float),
            np.asarray(chart["normal"], float),
            chart["light_mm"],
        )
    )
    times = calib["exposure_times_s"]
    fit_views = [v for v in calib["views"] if not v["holdout"]]
    view_samples, images = {primary: [], comparison: []}, {primary: [], comparison: []}
    counts = []
    unresolved = 0
    for j, view in enumerate(fit_views):
        if progress.cancelled:
            from ...errors import Interrupted

            raise Interrupted("fit cancelled")
        progress.update(0.1 + 0.4 * j / len(fit_views), f"resampling view {view['id']}")
        dn = read_frame_images(capture, view["id"])
        merged = {}
        for key in (primary, comparison):
            inv = paths[key].details.get("inverse_response")
            if inv is not None:
                merged[key] = cp.robertson_view(dn, times, paths[key], inv, view["id"])
            else:
                merged[key] = cp.merge_view(
                    dn, times, calib, paths[key], fitcfg["saturation"], fitcfg["dark"], view["id"]
                )
        m0 = merged[primary]
        unresolved += int(m0.unresolved.sum())
        vs = resample.view_samples(geo, at, view, g_ref, ~m0.unresolved)
        counts.append({"view": view["id"], **vs.counts})
        for key in (primary, comparison):
            view_samples[key].append(vs)
            images[key].append(merged[key].xyz)
    n_tex = at.size * at.size
    K = fitcfg["clusters"] or _material_count(rig)
    results = {}
    for tag, key in (("primary", primary), ("comparison", comparison)):
        samples = resample.brdf_samples(view_samples[key], images[key])
        per_texel = np.bincount(samples.texel, minlength=n_tex)
        enough = per_texel >= fitcfg["min_samples"]
        s = samples.subset(enough[samples.texel])
        if len(s) < 50:
            raise BadInput(
                f"fit: only {len(s)} usable samples on the object; more views or exposures "
                "are needed"
            )
        progress.update(
            0.55 if tag == "primary" else 0.8, f"clustering {K} basis materials ({key})"
        )
        res = svbrdf_fit.cluster(s, n_tex, K, fitcfg["lobes"], seed=rig["seed"])
        w = svbrdf_fit.project(s, res.models, n_tex).reshape(at.size, at.size, K)
        known = enough.reshape(at.size, at.size)
        w_filled, _ = atlas_mod.fill_from_nearest(at, w, known)
        model = model_io.SvbrdfModel(
            clusters=res.models,
            vertices=at.vertices,
            faces=at.faces,
            uv=at.uv,
            weights=w_filled.astype(np.float32),
            mask=known,
            normals=cn,
        )
        sub = model_dir if tag == "primary" else model_dir / "comparison"
        sub.mkdir(parents=True, exist_ok=True)
        info = {
            "colour_path": key,
            "clusters_k": K,
            "lobes": fitcfg["lobes"],
            "atlas_px": at.size,
            "texels_total": int(at.covered.sum()),
            "texels_fitted": int(known.sum()),
            "texels_filled_from_neighbours": int((at.covered & ~known).sum()),
            "samples": len(s),
            "cluster_errors": res.errors,
        }
        write_npz(
            sub / "texels.npz",
            texel_face=at.texel_face.astype(np.int32),
            texel_bary=at.texel_bary.astype(np.float32),
            assignment=res.assignment.reshape(at.size, at.size).astype(np.int16),
        )
        if tag == "primary":
            # the Blender material's parameters, fitted here once (least squares over
            # directions, blender_approx.py) so that the import needs neither scipy nor time
            from . import blender_approx

            progress.update(0.75, "fitting the Blender approximation of each basis material")
            info["blender_principled"] = blender_approx.fit_clusters(res.models)
        model_io.write_svbrdf_model(sub, model, capture.root, {**info, "texels_file": "texels.npz"})
        results[tag] = info
    write_json(model_dir / "fit_views.json", {"views": counts, "unresolved_pixels": unresolved})
    return {"fit": results, "views_used": len(fit_views)}


def corner_normals(mesh) -> np.ndarray:
    """(F, 3, 3) smooth normals at each face corner, per region as the renderer makes them
    (each region is its own mesh there, its vertex normals from its own faces)."""
    from . import objects

    out = np.zeros((len(mesh.faces), 3, 3))
    for r in range(len(mesh.region_names)):
        sel = mesh.face_region == r
        if not sel.any():
            continue
        f = mesh.faces[sel]
        used, inv = np.unique(f, return_inverse=True)
        inv = inv.reshape(-1, 3)
        vn = objects.vertex_normals(np.asarray(mesh.vertices, float)[used], inv)
        out[sel] = vn[inv]
    return out


def _material_count(rig: dict) -> int:
    return max(1, len(rig["object"]["materials"]))


def load_colour(model_dir: Path) -> dict:
    return json.loads((Path(model_dir) / "colour.json").read_text())
