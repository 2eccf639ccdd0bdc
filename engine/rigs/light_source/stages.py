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
SIMULATED_TRUTH = "simulated_truth"
#: photons of the independent power-budget trace made beside the photon pass (±0.1 % on the
#: captured fraction)
BUDGET_PHOTONS = 500_000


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
        # what validation needs, and what marks a capture made by this simulator: a capture
        # converted from a lab has no such block and no truth to validate against (issue 8 §8)
        SIMULATED_TRUTH: {
            "simulator": "acquisition_lab light-source photon pass",
            "truth": "Mitsuba ptracer render of the rig's [luminaire] (closed form for the "
            "Lambertian disk preset)",
            "luminaire": copy.deepcopy(rig["luminaire"]),
        },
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
        from .luminaires import luminaire_diameter_mm
        from .validation_math import trace_budget

        # an independent trace (own seed: the frames stay as they were) counts the forward
        # power and the part of it that crosses the board's hole and reaches M
        budget = trace_budget(
            rig,
            lum,
            make_grid(rig),
            make_plane(rig),
            min(BUDGET_PHOTONS, int(rig["simulation"]["photons"])),
            np.random.default_rng([rig["seed"], 6152]),
            variant,
        )
        result = {
            **result,
            "forward_power_w": budget.forward_w,
            "captured_power_w": budget.captured_w,
            "luminaire_diameter_mm": luminaire_diameter_mm(lum),
        }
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
        # the luminaire's power towards +z and the part reaching M through the board (W, the
        # channel mean; issue 8 §1), and its diameter as a lab would measure it with a ruler
        "forward_power_w": result.get("forward_power_w"),
        "captured_power_w": result.get("captured_power_w"),
        "luminaire_diameter_mm": result.get("luminaire_diameter_mm"),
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


def capture_fact(capture, key: str):
    """A value the capture records (calibration first, then the first frame's record)."""
    cal = capture.index.get("calibration") or {}
    if cal.get(key) is not None:
        return cal[key]
    return next((r[key] for r in capture.frames if r.get(key) is not None), None)


def fit(capture, model_dir: Path, progress, rig: dict | None = None) -> dict:
    from . import plots
    from .luminaire_geometry import sensor_follows_filter
    from .model_io import write_light_model
    from .reconstruction import LightField, plot_geometric_error

    rig = rig or capture.rig
    progress.update(0.05, "reading frames")
    raw = read_frames(capture, rig)
    progress.update(0.3, "reconstruction (eq. 6.6)")
    lf = LightField.from_measurements(
        make_grid(rig), make_plane(rig), raw, sensor_follows_filter=sensor_follows_filter(rig)
    )
    # only what the capture holds: the luminaire's place (calibration) and its diameter (frame
    # records), never the simulator's luminaire description (issue 8 §8)
    cal = capture.index.get("calibration") or {}
    position = cal.get("luminaire_position_mm") or luminaire_position(rig)
    diameter = capture_fact(capture, "luminaire_diameter_mm")
    progress.update(0.5, "sampling table, gobos, far field")
    results = write_light_model(
        model_dir,
        lf,
        capture_root=capture.root,
        luminaire_position_mm=tuple(position),
        luminaire_diameter_mm=None if diameter is None else float(diameter),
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


def measured_window(
    lf, z: float, rig: dict, half_extent: tuple[float, float], rule: str = "data_weight"
) -> float:
    """Half side (mm) of the centred square on the plane at ``z`` (from S) that the measured
    light field covers completely and weighs correctly (issue 8 §2).

    Geometry: every ray from the luminaire (half extents ``R``, front ``D`` behind S) to a
    point of the square crosses S between the outer filter centres (where the reconstruction
    functions sum to one) and M inside its extent. Weight: the data weigh the light crossing
    S by ``W(u) W(v)``, ``W = Σ_m F_m`` of the physical filters, which is 1 only up to one
    spacing inside the outer centres (bellq: 0.95 … 1.23 beyond); the square also keeps the
    mean of ``W(u) W(v) − 1`` over the rays from a uniformly bright luminaire within
    :data:`validation_math.WEIGHT_TOLERANCE` (:func:`validation_math.weight_window_half`).
    Outside it the board, the edge of M or the filters' edge weight change light that the
    ground truth has; there the comparison is unfair.

    ``rule="outer_centres"``: geometry only, the former rule; it lets the edge zone's bias
    into the window and is kept to show that (``tests/test_light_source_validation.py``).
    """
    from .validation_math import weight_window_half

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
    geometric = max(0.0, min(halves))
    if rule == "outer_centres" or depth <= 0:
        return geometric
    return weight_window_half(lf.grid, z, depth, half_extent, geometric)


def _plane_coords(lf, z: float, rig: dict, half_extent, res: int) -> tuple[np.ndarray, float]:
    """Pixel centres (mm, both axes) of the validation plane at ``z``: a square of side
    ``validation.plane_size_mm``, or (0) the completely measured window."""
    size_mm = rig["validation"]["plane_size_mm"]
    half = size_mm / 2 if size_mm > 0 else measured_window(lf, z, rig, half_extent)
    if half <= 0:
        raise BadInput(
            f"[validation] distances_mm: at {z:g} mm from the filter plane no part of the plane "
            "is reached only by correctly weighted measured light (the luminaire is wider than "
            "the filter grid or M, or its light crosses S where the filters' summed weight is "
            "not 1): expected more views, a larger M, or [validation] plane_size_mm > 0"
        )
    return _pixel_centres(half, res), 2 * half


def _pixel_centres(half: float, res: int) -> np.ndarray:
    edges = np.linspace(-half, half, res + 1)
    return 0.5 * (edges[1:] + edges[:-1])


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


def _disk_closed_form(rig: dict):
    """The Lambertian-disk preset as :class:`synthetic.LambertianDisk` (None for others)."""
    from . import synthetic
    from .luminaires import DISK_RADIUS_MM

    lum = rig["luminaire"]
    if lum["source"] != "preset" or lum["preset"] != "lambertian_disk":
        return None
    radiance = lum["power_w"] / (math.pi * math.pi * DISK_RADIUS_MM**2 * MM2_TO_M2)
    return synthetic.LambertianDisk(
        DISK_RADIUS_MM, lum["distance_mm"], radiance, (lum["offset_x_mm"], lum["offset_y_mm"])
    )


def _truth_pair(rig, lum, disk, z, x, photons, rng) -> tuple[np.ndarray, np.ndarray, str]:
    """Two independent truths on the square plane with pixel centres ``x`` (both axes): two
    Mitsuba renders at half the photons each (the cost of one), or the disk's closed form
    twice (box average over each pixel by 4 × 4 Gauss points)."""
    from .reference_renders import ground_truth_irradiance

    res = len(x)
    if disk is not None:
        gx, gw = np.polynomial.legendre.leggauss(4)
        xs = (x[:, None] + 0.5 * (x[1] - x[0]) * gx).ravel()
        e = disk.irradiance(xs[:, None], xs[None, :], z).reshape(res, 4, res, 4)
        t = _rgb(np.einsum("iajb,a,b->ij", e, gw / 2, gw / 2))
        return t, t, "closed form (synthetic.LambertianDisk)"
    size = float(x[-1] - x[0]) * res / (res - 1)
    half = max(1, photons // 2)
    t1, t2 = (_rgb(ground_truth_irradiance(rig, lum, z, size, res, half, rng)) for _ in range(2))
    return t1, t2, f"Mitsuba ptracer, two independent renders of {half:,} photons"


def _far_on(ff, x: np.ndarray, z: float, centre) -> np.ndarray:
    from .farfield import far_field_irradiance

    pts = np.stack(np.meshgrid(x, x, indexing="ij"), axis=-1).reshape(-1, 2)
    pts = np.concatenate([pts, np.full((len(pts), 1), z)], axis=1)
    return _rgb(np.asarray(far_field_irradiance(ff, pts, None, centre)).reshape(len(x), len(x), -1))


def _spot_sum_on(lf, x: np.ndarray, z: float) -> np.ndarray:
    """What Blender renders: the sum of textured spot lights (eq. 6.13, central rays)."""
    from .direct import direct_irradiance

    pts = np.stack(np.meshgrid(x, x, indexing="ij"), axis=-1).reshape(-1, 2)
    pts = np.concatenate([pts, np.full((len(pts), 1), z)], axis=1)
    return _rgb(np.asarray(direct_irradiance(lf, pts)).reshape(len(x), len(x), -1))


def _simulated_truth(capture) -> dict:
    """The capture's simulator block, or BadInput saying what can be reported without it."""
    block = (capture.index.get("calibration") or {}).get(SIMULATED_TRUTH)
    if not isinstance(block, dict) or not isinstance(block.get("luminaire"), dict):
        raise BadInput(
            f"{capture.root / 'capture.json'}: calibration has no {SIMULATED_TRUTH!r} block: "
            "the capture was not made by this simulator (e.g. converted from a lab capture), "
            "so there is no ground truth to validate against. Without truth one can still "
            "report the model's self-consistency (the importance sampler against the "
            "reconstruction), its total power and, where the frames record the luminaire's "
            "forward power, the captured fraction: "
            "engine.rigs.light_source.stages.self_consistency(capture, model_dir)"
        )
    return block


def self_consistency(capture, model_dir: Path, progress=None) -> dict:
    """The reduced report of a capture without simulated truth: the photon sampler against
    the reconstruction on the first validation plane (or M), the model's total power and the
    captured fraction of the luminaire's forward power where the frames record it."""
    from .model_io import read_light_model
    from .sampler import PhotonTable

    rig = capture.rig
    index, lf = read_light_model(model_dir)
    dists = sorted(rig["validation"]["distances_mm"])
    z0 = dists[0] - rig["luminaire"]["distance_mm"] if dists else lf.distance
    s0, s1, t0, t1 = lf.plane.extent
    half = 0.5 * min(s1 - s0, t1 - t0) * z0 / lf.distance
    x = _pixel_centres(half, 16)
    table = PhotonTable.load(model_dir / index["results"]["files"]["photon_table"])
    photon = _photon_test(table, lf, z0, x, x, np.random.default_rng([rig["seed"], 99]), 2_000_000)
    forward = capture_fact(capture, "forward_power_w")
    captured = capture_fact(capture, "captured_power_w")
    return {
        "truth": None,
        "photon_test": photon,
        "total_power_w": index["results"]["total_power_w"],
        "forward_power_w": forward,
        "captured_power_w": captured,
        "captured_power_fraction": captured / forward if forward and captured else None,
    }


def validate(capture, model_dir: Path, progress) -> dict:
    """Figures of issue 8 against the simulated truth (``docs/light-source.md``, "Validation").

    Per plane: the window error (``near_field_rel_rms`` = ``near_field_rel_rms_window``), the
    error over the whole lit plane and the power missing outside the window (§1), the window by
    the data's weight (§2), the truth's noise removed with an interval and the systematic floor
    (§3), the far field from the luminaire front and from its fitted photometric centre (§4),
    the spot sum Blender renders (§5). Refuses (BadInput) a capture without simulated truth.
    """
    from . import plots
    from .farfield import far_field
    from .model_io import read_light_model
    from .sampler import PhotonTable
    from .validation_math import (
        WEIGHT_TOLERANCE,
        noise_corrected_error,
        photometric_centre_z,
        trace_budget,
        window_power_split,
    )

    marker = _simulated_truth(capture)
    rig = {**capture.rig, "luminaire": marker["luminaire"]}
    index, lf = read_light_model(model_dir)
    lum = load_rig_luminaire(rig, capture.rig_root)
    disk = _disk_closed_form(rig)
    val = rig["validation"]
    res = val["resolution"]
    lum_z = -rig["luminaire"]["distance_mm"]
    ff = far_field(lf)
    front = luminaire_position(rig)
    vdir = model_dir / "validation"
    vdir.mkdir(exist_ok=True)
    dists = sorted(val["distances_mm"])
    zs = [d + lum_z for d in dists]
    half_extent = luminaire_half_extent_mm(lum, rig)
    diameter = index["results"]["frame"].get("luminaire_diameter_mm")
    steps = 2 * len(dists) + 2

    # the luminaire's photons, counted independently of the capture: lit plane sizes and the
    # capture's photon noise carried into the model (signed splat, scaled to its photon count)
    progress.update(0.0, "photon budget")
    n_capture = int(capture_fact(capture, "photons") or rig["simulation"]["photons"])
    n_budget = max(200_000, min(n_capture // 4, 2_000_000))
    budget = trace_budget(
        rig,
        lum,
        make_grid(rig),
        make_plane(rig),
        n_budget,
        np.random.default_rng([rig["seed"], 6153]),
        distances=zs,
        half_sizes=np.geomspace(1.0, 1e6, 600),
        signed=True,
    )
    noise_lf = budget.noise_light_field()
    forward = capture_fact(capture, "forward_power_w") or budget.forward_w
    captured = capture_fact(capture, "captured_power_w") or budget.captured_w

    planes = []
    for i, (dist, z) in enumerate(zip(dists, zs, strict=True)):
        progress.update((1 + i) / steps, f"ground truth at {dist:g} mm")
        x, size = _plane_coords(lf, z, rig, half_extent, res)
        h_w = measured_window(lf, z, rig, half_extent)
        rng = np.random.default_rng([rig["seed"], 3307, i])
        t1, t2, source = _truth_pair(rig, lum, disk, z, x, val["truth_photons"], rng)
        # the whole lit plane: the square holding 99 % of the forward power, at least the
        # window, at most 8 windows wide (so that its pixels still resolve the beam)
        lit_half = min(max(budget.lit_half_size(i), h_w, size / 2), 8 * max(h_w, size / 2))
        xl = _pixel_centres(lit_half, res)
        tl1, tl2, _ = _truth_pair(rig, lum, disk, z, xl, val["truth_photons"] // 2, rng)
        planes.append(
            {
                "dist": dist,
                "z": z,
                "x": x,
                "size": size,
                "window_half": h_w,
                "t1": t1,
                "t2": t2,
                "truth": 0.5 * (t1 + t2),
                "truth_source": source,
                "near": _rgb(lf.irradiance_parallel(z, x, x)),
                "spot": _spot_sum_on(lf, x, z),
                "far": _far_on(ff, x, z, front),
                "xl": xl,
                "lit_truth": 0.5 * (tl1 + tl2),
                "lit_near": _rgb(lf.irradiance_parallel(z, xl, xl)),
                "lit_far": _far_on(ff, xl, z, front),
                "noise": np.asarray(noise_lf.irradiance_parallel(z, x, x), float),
            }
        )

    # the far field's photometric centre: least squares against the *reconstruction* (never
    # the truth), along the luminaire's axis
    progress.update((1 + len(dists)) / steps, "photometric centre of the far field")
    reach = 3 * max(diameter or 0.0, 50.0)

    def far_from(zc: float, k: int) -> np.ndarray:
        return _far_on(ff, planes[k]["x"], planes[k]["z"], (front[0], front[1], zc))

    z_range = (lum_z - reach, lum_z + 0.5 * dists[0])
    # one photometric centre for all planes (what an IES file would be given), and per plane
    # the centre that serves that distance best: the best version of the far-field baseline
    zc, _ = photometric_centre_z(far_from, [(p["near"], None) for p in planes], *z_range)
    centre = (front[0], front[1], zc)
    z_best = [
        photometric_centre_z(lambda z, _, k=k: far_from(z, k), [(p["near"], None)], *z_range)[0]
        for k, p in enumerate(planes)
    ]

    rows = []
    for i, p in enumerate(planes):
        progress.update((2 + len(dists) + i) / steps, f"figures at {p['dist']:g} mm")
        truth = p["truth"]
        far_centre = _far_on(ff, p["x"], p["z"], centre)
        best = (front[0], front[1], z_best[i])
        far_best = _far_on(ff, p["x"], p["z"], best)
        lit_far_best = _far_on(ff, p["xl"], p["z"], best)
        stats = noise_corrected_error(
            p["near"], p["t1"], p["t2"], np.random.default_rng([rig["seed"], 4409, i])
        )
        rms_t = float(np.sqrt(np.mean(truth.mean(axis=-1) ** 2)))
        cap_noise = float(np.sqrt(np.mean(p["noise"] ** 2) * n_budget / n_capture)) / rms_t
        near = rel_rms(p["near"], truth)
        far_b = rel_rms(far_best, truth)
        split = window_power_split(p["lit_truth"], p["lit_near"], p["xl"], p["window_half"])
        row = {
            "completely_measured": bool(p["size"] / 2 <= p["window_half"] * (1 + 1e-9)),
            "distance_mm": p["dist"],
            "z_from_filter_plane_mm": p["z"],
            "plane_size_mm": p["size"],
            "window_size_mm": 2 * p["window_half"],
            "truth_source": p["truth_source"],
            # §1, §3: inside the window, against the mean of the two truths
            "near_field_rel_rms": near,
            "near_field_rel_rms_window": near,
            "far_field_rel_rms": rel_rms(p["far"], truth),
            # §3
            "truth_noise_rel_rms": stats["truth_noise_rel_rms"],
            "near_field_rel_rms_noise_corrected": stats["noise_corrected"],
            "near_field_rel_rms_noise_corrected_ci95": stats["ci95"],
            "capture_photon_noise_rel_rms": cap_noise,
            "near_field_rel_rms_systematic": math.sqrt(
                max(0.0, stats["noise_corrected"] ** 2 - cap_noise**2)
            ),
            # §4: from the one photometric centre, and from this distance's best centre (both
            # fitted to the reconstruction, never to the truth)
            "far_field_rel_rms_centre": rel_rms(far_centre, truth),
            "far_field_rel_rms_best": far_b,
            "far_field_best_centre_offset_mm": float(z_best[i] - lum_z),
            "near_field_advantage_vs_best_far_field": far_b / near if near > 0 else math.nan,
            # §5
            "spot_sum_rel_rms_window": rel_rms(p["spot"], truth),
            # §1: the whole lit plane
            "lit_plane_size_mm": float(2 * p["xl"][-1] * res / (res - 1)),
            "lit_plane_forward_power_fraction": budget.fraction_in_square(i, p["xl"][-1]),
            "near_field_rel_rms_plane": rel_rms(p["lit_near"], p["lit_truth"]),
            "far_field_rel_rms_plane": rel_rms(p["lit_far"], p["lit_truth"]),
            "far_field_rel_rms_best_plane": rel_rms(lit_far_best, p["lit_truth"]),
            "truth_power_fraction_outside_window": split["truth_power_fraction_outside_window"],
            "missing_power_fraction_outside_window": split["missing_power_fraction_outside_window"],
            "luminaire_diameters": p["dist"] / diameter if diameter else None,
        }
        tag = f"{int(round(p['dist']))}mm"
        plots.plot_comparison(
            truth,
            p["near"],
            far_best,
            vdir / f"compare_{tag}.png",
            title=f"{rig['name']}: window at {p['dist'] / 1000:g} m (far field from its "
            "photometric centre)",
            extent_mm=p["size"],
        )
        plots.plot_comparison(
            p["lit_truth"],
            p["lit_near"],
            p["lit_far"],
            vdir / f"lit_plane_{tag}.png",
            title=f"{rig['name']}: lit plane at {p['dist'] / 1000:g} m",
            extent_mm=row["lit_plane_size_mm"],
        )
        np.savez_compressed(
            vdir / f"plane_{tag}.npz",
            truth=truth,
            truth_1=p["t1"],
            truth_2=p["t2"],
            near=p["near"],
            far=p["far"],
            far_best=far_best,
            spot_sum=p["spot"],
            x_mm=p["x"],
            lit_truth=p["lit_truth"],
            lit_near=p["lit_near"],
            lit_x_mm=p["xl"],
        )
        rows.append(row)
    progress.update((steps - 1) / steps, "importance sampler test")
    table = PhotonTable.load(model_dir / index["results"]["files"]["photon_table"])
    z0 = rows[0]["z_from_filter_plane_mm"]
    x, _ = _plane_coords(lf, z0, rig, half_extent, 16)
    photon = _photon_test(table, lf, z0, x, x, np.random.default_rng([rig["seed"], 99]), 2_000_000)
    plots.plot_error_over_distance(
        rows, vdir / "error_over_distance.png", title=rig["name"], diameter_mm=diameter
    )

    def by_distance(key: str) -> dict:
        return {f"{r['distance_mm']:g}": r[key] for r in rows}

    summary = {
        "planes": rows,
        "near_field_rel_rms": by_distance("near_field_rel_rms"),
        "far_field_rel_rms": by_distance("far_field_rel_rms"),
        "near_field_rel_rms_plane": by_distance("near_field_rel_rms_plane"),
        "near_field_rel_rms_noise_corrected": by_distance("near_field_rel_rms_noise_corrected"),
        "far_field_rel_rms_best": by_distance("far_field_rel_rms_best"),
        "spot_sum_rel_rms_window": by_distance("spot_sum_rel_rms_window"),
        "missing_power_fraction_outside_window": by_distance(
            "missing_power_fraction_outside_window"
        ),
        # §1: what reaches M through the board, of what the luminaire sends forward
        "forward_power_w": forward,
        "captured_power_w": captured,
        "captured_power_fraction": captured / forward if forward else math.nan,
        # §4: the far field's point source, fitted against the reconstruction
        "far_field_photometric_centre_mm": [float(c) for c in centre],
        "far_field_centre_offset_mm": float(zc - lum_z),
        "window_rule": "rays from the luminaire cross S between the outer filter centres and M "
        "inside its extent, and the mean of W(u)W(v) - 1 over the rays from a uniformly "
        f"bright luminaire stays within {WEIGHT_TOLERANCE:g} (W = sum of the physical filters)",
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
        "the axis (negative: behind it); the best far field moves it per distance (fitted "
        "the same way, to that plane alone), the fairest baseline for the near field. The "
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
