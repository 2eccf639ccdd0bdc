"""Pipeline stages of the filter/screen light-source rig (thesis ch. 6).

Frames: one image per filter position and part (bellq: the positive and the negative film of
the dual, §6.4.1; bspline: the basis film itself, §6.4.2), on the measurement plane M in W/m²
(Setup B: rectified from the camera above the screen and box-downsampled, §6.5.2, §6.7.1).
Fitting reconstructs the light field (eq. 6.6/6.7), the importance-sampling table (§6.6.1), the
spot-light gobos (eq. 6.13) and the far field (IES). Validation compares the reconstruction
and the far field with a ground-truth Mitsuba render of the original luminaire on diffuse
planes, and the sampler's photons with the deterministic reconstruction.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np

from ...errors import BadInput
from ...units import MM2_TO_M2

_PASS_CACHE: dict[str, dict] = {}


# ---------------------------------------------------------------------------------------------
# Geometry of the rig


def make_grid(rig: dict):
    from .bases import make_grid as _make

    f = rig["filter"]
    return _make(f["basis"], f["width_mm"], (f["views_u"], f["views_v"]))


def make_plane(rig: dict):
    from .reconstruction import MeasurementPlane

    s, f = rig["setup"], rig["filter"]
    return MeasurementPlane.centred(
        s["distance_mm"], (s["width_mm"], s["height_mm"]), (f["resolution"], f["resolution"])
    )


def parts(rig: dict) -> tuple[str, ...]:
    return ("pos", "neg") if rig["filter"]["basis"] == "bellq" else ("raw",)


def load_rig_luminaire(rig: dict, root: Path | None) -> dict:
    from .luminaires import load_luminaire, preset_luminaire, scale_to_power

    lum = rig["luminaire"]
    if lum["source"] == "preset":
        desc = preset_luminaire(lum["preset"])
    else:
        desc = load_luminaire((root or Path.cwd()) / lum["file"])
    return scale_to_power(desc, lum["power_w"])


def luminaire_position(rig: dict) -> tuple[float, float, float]:
    lum = rig["luminaire"]
    return (lum["offset_x_mm"], lum["offset_y_mm"], -lum["distance_mm"])


def check_rig(rig: dict) -> list[str]:
    problems = []
    for dist in rig["validation"]["distances_mm"]:
        if dist <= rig["luminaire"]["distance_mm"]:
            problems.append(
                f"[validation] distances_mm: {dist:g} is not beyond the filter plane "
                f"(luminaire.distance_mm = {rig['luminaire']['distance_mm']:g}): expected "
                "distances from the luminaire larger than that"
            )
    return problems


# ---------------------------------------------------------------------------------------------
# Planning and simulation


def plan_frames(rig: dict) -> list[dict]:
    f = rig["filter"]
    frames = []
    k = 0
    for m in range(f["views_u"]):
        for n in range(f["views_v"]):
            for part in parts(rig):
                frames.append(
                    {
                        "id": f"filter_{m:02d}_{n:02d}_{part}",
                        "index": k,
                        "m": m,
                        "n": n,
                        "part": part,
                    }
                )
                k += 1
    return frames


def calibration(rig: dict) -> dict:
    grid, plane = make_grid(rig), make_plane(rig)
    out = {
        "frame": "light-field frame in mm: filter plane S at z = 0, M at z = distance_mm",
        "filter_centres_u_mm": [float(x) for x in grid.u.centres],
        "filter_centres_v_mm": [float(x) for x in grid.v.centres],
        "filter_spacing_mm": [float(grid.u.spacing), float(grid.v.spacing)],
        "measurement_extent_mm": [float(x) for x in plane.extent],
        "measurement_shape": [int(x) for x in plane.shape],
        "luminaire_position_mm": list(luminaire_position(rig)),
    }
    if rig["setup"]["type"] == "A":  # §6.5.1: view (m, n)'s sensor is M moved to (u_m, v_n)
        out["sensor_follows_filter"] = True
    if rig["setup"]["type"] == "B":
        from ...camera import setup_b_camera

        cam = setup_b_camera(rig)
        out["camera"] = cam.to_json()
    return out


def _photon_pass(rig: dict, root: Path | None, progress, variant: str | None) -> dict:
    """The photon pass fills every filter position at once; shared by the frames of a run."""
    key = json.dumps(
        {k: rig[k] for k in ("seed", "luminaire", "setup", "filter", "simulation")}, sort_keys=True
    ) + str(root)
    if key not in _PASS_CACHE:
        from .photon_pass import photon_pass

        lum = load_rig_luminaire(rig, root)
        rng = np.random.default_rng([rig["seed"], 6151])
        result = photon_pass(
            rig,
            lum,
            make_grid(rig),
            make_plane(rig),
            rng,
            progress=progress.update,
            cancelled=lambda: progress.cancelled,
            variant=variant,
        )
        _PASS_CACHE.clear()
        _PASS_CACHE[key] = result
    return _PASS_CACHE[key]


def _frame_image(result: dict, frame: dict) -> np.ndarray:
    part = frame["part"]
    arr = result["raw"] if part == "raw" else result["positive" if part == "pos" else "negative"]
    return np.asarray(arr[frame["m"], frame["n"]], dtype=np.float64)


def develop(rig: dict, irradiance: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """What the lab records of one frame: irradiance on M → camera → HDR → back on M (W/m²).

    Setup A: the sensor is M. Setup B: the Lambertian screen seen by the calibrated camera
    above, rectified to M with that calibration and box-downsampled; optional 5×5 median.
    """
    from ... import camera as cm

    c = rig["camera"]
    model = cm.CameraModel(c["full_well_e"], c["read_noise_e"], c["bit_depth"])
    if rig["setup"]["type"] == "B":
        cam = cm.setup_b_camera(rig)
        img = cm.screen_to_camera(irradiance, make_plane(rig), rig["setup"]["screen_albedo"], cam)
    else:
        img = irradiance
    peak = float(np.max(img))
    if peak <= 0:
        recorded = np.zeros_like(img)
        info = {"exposures": [], "peak": 0.0}
    else:
        # Shortest exposure puts the brightest pixel at 80 % of full well; each next one 4x.
        t0 = 0.8 * c["full_well_e"] / peak
        times = [t0 * 4.0**k for k in range(c["exposures"])]
        series = model.hdr_series(img, times, rng)
        recorded = model.merge_hdr(series, times)
        info = {"exposures": times, "peak": peak}
    if rig["setup"]["type"] == "B":
        recorded = cm.rectify_to_plane(recorded, cam, make_plane(rig))
        recorded = recorded * (math.pi / rig["setup"]["screen_albedo"])  # radiance → E
    if c["median_filter"]:
        recorded = cm.median5(recorded)
    return recorded, info


def simulate_frame(rig: dict, frame: dict, capture, progress, variant: str | None) -> dict:
    from .model_io import gobo_to_image, write_exr

    root = capture.rig_root
    result = _photon_pass(rig, root, progress.sub(0.0, 0.95), variant)
    irradiance = _frame_image(result, frame)
    rng = np.random.default_rng([rig["seed"], 7727, frame["index"]])
    image, info = develop(rig, irradiance, rng)
    rel = f"frames/{frame['id']}.exr"
    capture.write_file(rel, lambda p: write_exr(p, gobo_to_image(image)))
    return {
        "id": frame["id"],
        "file": rel,
        "m": frame["m"],
        "n": frame["n"],
        "part": frame["part"],
        "units": "W/m^2 on M (s along EXR columns, t up the rows)",
        "exposures_s": info["exposures"],
        "photons": int(result.get("photons", 0)),
        # the photon pass's per-pixel noise (relative standard error where light falls)
        "photon_noise_rel": result.get("noise_rel"),
        "photons_per_s": result.get("photons_per_s"),
    }


# ---------------------------------------------------------------------------------------------
# Fitting


def read_frames(capture, rig: dict) -> np.ndarray:
    """The recorded images as the raw array ``from_measurements`` takes (± combined)."""
    from .bases import combine_exposures, film_scale
    from .model_io import image_to_gobo, read_exr

    f = rig["filter"]
    res = f["resolution"]
    by_id = {r["id"]: r for r in capture.frames}
    stacks = {}
    for part in parts(rig):
        arr = np.zeros((f["views_u"], f["views_v"], res, res, 3))
        for m in range(f["views_u"]):
            for n in range(f["views_v"]):
                rec = by_id[f"filter_{m:02d}_{n:02d}_{part}"]
                img = image_to_gobo(read_exr(capture.path(rec["file"])))
                if img.shape != (res, res, 3):
                    raise BadInput(
                        f"{capture.path(rec['file'])}: image of shape {img.shape}: expected "
                        f"({res}, {res}, 3) from [filter] resolution = {res}"
                    )
                arr[m, n] = img
        stacks[part] = arr
    if "raw" in stacks:
        return stacks["raw"]
    return combine_exposures(stacks["pos"], stacks["neg"], film_scale(make_grid(rig)))


def fit(capture, model_dir: Path, progress, rig: dict | None = None) -> dict:
    from . import plots
    from .luminaire_geometry import sensor_follows_filter
    from .luminaires import luminaire_diameter_mm
    from .model_io import write_light_model
    from .reconstruction import LightField, plot_geometric_error

    rig = rig or capture.rig
    progress.update(0.05, "reading frames")
    raw = read_frames(capture, rig)
    progress.update(0.3, "reconstruction (eq. 6.6)")
    lf = LightField.from_measurements(
        make_grid(rig), make_plane(rig), raw, sensor_follows_filter=sensor_follows_filter(rig)
    )
    root = capture.rig_root
    lum = load_rig_luminaire(rig, root)
    progress.update(0.5, "sampling table, gobos, far field")
    results = write_light_model(
        model_dir,
        lf,
        capture_root=capture.root,
        luminaire_position_mm=luminaire_position(rig),
        luminaire_diameter_mm=luminaire_diameter_mm(lum),
    )
    (model_dir / "plots").mkdir(exist_ok=True)
    plots.plot_mosaic(lf, model_dir / "plots" / "mosaic.png", title=rig["name"])
    # E_r over the reconstruction filter (§6.3.3), not the acquisition filter (bellq: 2x)
    plot_geometric_error(model_dir / "plots" / "geometric_error.png", lf=lf)
    progress.update(1.0, "model written")
    return results


# ---------------------------------------------------------------------------------------------
# Validation


def luminaire_half_extent_mm(desc: dict, rig: dict) -> tuple[float, float]:
    """Half extents (x, y) about the axis of everything that emits or redirects light."""
    from .luminaires import luminaire_mesh

    mesh = luminaire_mesh(desc)
    v = np.asarray(mesh["vertices"], float).reshape(-1, 3)
    pts = [v[:, :2]] if len(v) else []
    pts += [np.asarray([p["position"][:2]]) for p in desc.get("points", [])]
    xy = np.concatenate(pts) if pts else np.zeros((1, 2))
    lum = rig["luminaire"]
    return (
        float(np.max(np.abs(xy[:, 0] + lum["offset_x_mm"]))),
        float(np.max(np.abs(xy[:, 1] + lum["offset_y_mm"]))),
    )


def measured_window(lf, z: float, rig: dict, half_extent: tuple[float, float]) -> float:
    """Half side (mm) of the centred square on the plane at ``z`` (from S) that the measured
    light field covers completely: every ray from the luminaire (half extents ``R``, front
    ``D`` behind S) to a point of the square crosses S where the reconstruction functions sum
    to one (between the outer filter centres) and M inside its extent. Outside it the board
    or the edge of M cut light that the ground truth has; there the comparison is unfair.
    """
    dist_d = lf.distance
    depth = rig["luminaire"]["distance_mm"]
    s0, s1, t0, t1 = lf.plane.extent
    halves = []
    for basis, m_half, r in (
        (lf.grid.u, min(-s0, s1), half_extent[0]),
        (lf.grid.v, min(-t0, t1), half_extent[1]),
    ):
        c = np.asarray(basis.centres, float)
        u_half = float(min(-c.min(), c.max()))
        # S: u = q + (p - q) D/(z + D) must stay within ±u_half for |q| <= r
        lim_s = math.inf if depth <= 0 else (u_half * (z + depth) - r * z) / depth
        # M: s = q + (p - q) k, k = (d + D)/(z + D), must stay within ±m_half
        k = (dist_d + depth) / (z + depth)
        lim_m = (m_half - r * abs(1 - k)) / k
        halves.append(min(lim_s, lim_m))
    return max(0.0, min(halves))


def _plane_coords(lf, z: float, rig: dict, half_extent, res: int) -> tuple[np.ndarray, float]:
    """Pixel centres (mm, both axes) of the validation plane at ``z``: a square of side
    ``validation.plane_size_mm``, or (0) the completely measured window."""
    size_mm = rig["validation"]["plane_size_mm"]
    half = size_mm / 2 if size_mm > 0 else measured_window(lf, z, rig, half_extent)
    if half <= 0:
        raise BadInput(
            f"[validation] distances_mm: at {z:g} mm from the filter plane no part of the plane "
            "is reached only by measured light (the luminaire is wider than the filter grid or "
            "M): expected more views, a larger M, or [validation] plane_size_mm > 0"
        )
    edges = np.linspace(-half, half, res + 1)
    return 0.5 * (edges[1:] + edges[:-1]), 2 * half


def _rgb(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 3 and a.shape[-1] == 1:
        a = a[..., 0]
    return np.repeat(a[..., None], 3, axis=-1) if a.ndim == 2 else a


def rel_rms(estimate: np.ndarray, truth: np.ndarray) -> float:
    """‖estimate − truth‖₂ / ‖truth‖₂ over the plane and channels."""
    den = float(np.sqrt(np.mean(truth**2)))
    return float(np.sqrt(np.mean((estimate - truth) ** 2)) / den) if den > 0 else math.nan


def _photon_test(table, lf, z, x, y, rng, n, bins=16) -> dict:
    """Photons from the importance sampler, splatted on the plane at ``z``, against the
    deterministic reconstruction: a per-bin Z-test with a Šidák-corrected threshold."""
    pos, dirs, power = table.emit_photons(n, rng)
    pos, dirs = np.asarray(pos, float), np.asarray(dirs, float)
    power = np.asarray(power, float)
    if power.ndim == 2:
        power = power.mean(axis=1)
    ok = dirs[:, 2] > 0
    tt = (z - pos[ok, 2]) / dirs[ok, 2]
    hx = pos[ok, 0] + tt * dirs[ok, 0]
    hy = pos[ok, 1] + tt * dirs[ok, 1]
    w = power[ok]
    ex = np.linspace(x[0] - (x[1] - x[0]) / 2, x[-1] + (x[1] - x[0]) / 2, bins + 1)
    ey = np.linspace(y[0] - (y[1] - y[0]) / 2, y[-1] + (y[1] - y[0]) / 2, bins + 1)
    obs, _, _ = np.histogram2d(hx, hy, bins=(ex, ey), weights=w)
    var, _, _ = np.histogram2d(hx, hy, bins=(ex, ey), weights=w * w)
    # expected power per bin from the exact reconstruction on a fine grid inside each bin
    k = 4
    fx = np.linspace(ex[0], ex[-1], bins * k + 1)
    fy = np.linspace(ey[0], ey[-1], bins * k + 1)
    cx, cy = 0.5 * (fx[1:] + fx[:-1]), 0.5 * (fy[1:] + fy[:-1])
    e = np.asarray(lf.irradiance_parallel(z, cx, cy), float)
    if e.ndim == 3:
        e = e.mean(axis=2)
    area_m2 = (fx[1] - fx[0]) * (fy[1] - fy[0]) * MM2_TO_M2
    exp = (e * area_m2).reshape(bins, k, bins, k).sum(axis=(1, 3))
    sel = exp > 0.01 * exp.max()
    z_scores = (obs[sel] - exp[sel]) / np.sqrt(np.maximum(var[sel], 1e-300))
    count = int(sel.sum())
    # Šidák: the two-sided per-bin threshold for a 1e-3 family-wise false alarm rate
    from statistics import NormalDist

    alpha = 1 - (1 - 1e-3) ** (1 / max(count, 1))
    threshold = NormalDist().inv_cdf(1 - alpha / 2)
    return {
        "photons": int(n),
        "bins": count,
        "max_abs_z": float(np.max(np.abs(z_scores))) if count else 0.0,
        "chi2_per_bin": float(np.mean(z_scores**2)) if count else 0.0,
        "sidak_threshold": float(threshold),
        "passed": bool(count and np.max(np.abs(z_scores)) < threshold),
        "rel_rms": rel_rms(obs[sel], exp[sel]),
    }


def validate(capture, model_dir: Path, progress) -> dict:
    from . import plots
    from .farfield import far_field, far_field_irradiance
    from .model_io import read_light_model
    from .reference_renders import ground_truth_irradiance
    from .sampler import PhotonTable

    rig = capture.rig
    index, lf = read_light_model(model_dir)
    root = capture.rig_root
    lum = load_rig_luminaire(rig, root)
    val = rig["validation"]
    lum_z = -rig["luminaire"]["distance_mm"]
    ff = far_field(lf)
    centre = luminaire_position(rig)
    rows = []
    vdir = model_dir / "validation"
    vdir.mkdir(exist_ok=True)
    dists = sorted(val["distances_mm"])
    half_extent = luminaire_half_extent_mm(lum, rig)
    for i, dist in enumerate(dists):
        progress.update(i / (len(dists) + 1), f"ground truth at {dist:g} mm")
        z = dist + lum_z  # from the luminaire's front to the plane, in the frame of S
        x, size = _plane_coords(lf, z, rig, half_extent, val["resolution"])
        rng = np.random.default_rng([rig["seed"], 3307, i])
        truth = _rgb(
            ground_truth_irradiance(rig, lum, z, size, val["resolution"], val["truth_photons"], rng)
        )
        near = _rgb(lf.irradiance_parallel(z, x, x))
        pts = np.stack(np.meshgrid(x, x, indexing="ij"), axis=-1).reshape(-1, 2)
        pts = np.concatenate([pts, np.full((len(pts), 1), z)], axis=1)
        far = _rgb(
            np.asarray(far_field_irradiance(ff, pts, None, centre)).reshape(near.shape[:2] + (-1,))
        )
        complete = size / 2 <= measured_window(lf, z, rig, half_extent) * (1 + 1e-9)
        row = {
            "completely_measured": bool(complete),
            "distance_mm": dist,
            "z_from_filter_plane_mm": z,
            "plane_size_mm": size,
            "near_field_rel_rms": rel_rms(near, truth),
            "far_field_rel_rms": rel_rms(far, truth),
            "luminaire_diameters": dist
            / max(index["results"]["frame"]["luminaire_diameter_mm"], 1e-9),
        }
        tag = f"{int(round(dist))}mm"
        plots.plot_comparison(
            truth,
            near,
            far,
            vdir / f"compare_{tag}.png",
            title=f"{rig['name']}: plane at {dist / 1000:g} m",
            extent_mm=size,
        )
        np.savez_compressed(vdir / f"plane_{tag}.npz", truth=truth, near=near, far=far, x_mm=x)
        rows.append(row)
    progress.update(len(dists) / (len(dists) + 1), "importance sampler test")
    table = PhotonTable.load(model_dir / index["results"]["files"]["photon_table"])
    z0 = rows[0]["z_from_filter_plane_mm"]
    x, _ = _plane_coords(lf, z0, rig, half_extent, 16)
    photon = _photon_test(table, lf, z0, x, x, np.random.default_rng([rig["seed"], 99]), 2_000_000)
    plots.plot_error_over_distance(
        rows,
        vdir / "error_over_distance.png",
        title=rig["name"],
        diameter_mm=index["results"]["frame"]["luminaire_diameter_mm"],
    )
    summary = {
        "planes": rows,
        "near_field_rel_rms": {f"{r['distance_mm']:g}": r["near_field_rel_rms"] for r in rows},
        "far_field_rel_rms": {f"{r['distance_mm']:g}": r["far_field_rel_rms"] for r in rows},
        "photon_test": photon,
        "total_power_w": index["results"]["total_power_w"],
    }
    progress.update(1.0, "validated")
    return summary


# ---------------------------------------------------------------------------------------------
# Report and sizes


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
    lines += table(
        ("distance", "near-field rel. RMS", "far-field (IES) rel. RMS", "luminaire diameters"),
        (
            (
                metres_label(r["distance_mm"])
                + ("" if r["completely_measured"] else " (partly unmeasured)"),
                percent(r["near_field_rel_rms"]),
                percent(r["far_field_rel_rms"]),
                f"{r['luminaire_diameters']:.1f}",
            )
            for r in validation["planes"]
        ),
    )
    if not all(r["completely_measured"] for r in validation["planes"]):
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


def resize(rig: dict, size: str) -> dict:
    """``full``: as stored. ``demo``: at most 4 M photons, 8 M ground-truth photons and a
    512² camera (about a minute per scene on 2 cores). ``test``: M at 64², 1 M photons, 48²
    validation planes with 2 M ground-truth photons, a 256² camera. See README "Scene sizes"."""
    out = copy.deepcopy(rig)
    if size == "full":
        return out
    small = size == "test"
    out["simulation"]["photons"] = min(
        out["simulation"]["photons"], 1_000_000 if small else 4_000_000
    )
    out["validation"]["truth_photons"] = min(
        out["validation"]["truth_photons"], 2_000_000 if small else 8_000_000
    )
    cam = 256 if small else 512
    out["camera"]["width_px"] = min(out["camera"]["width_px"], cam)
    out["camera"]["height_px"] = min(out["camera"]["height_px"], cam)
    if small:
        out["filter"]["resolution"] = min(out["filter"]["resolution"], 64)
        out["validation"]["resolution"] = min(out["validation"]["resolution"], 48)
    return out
