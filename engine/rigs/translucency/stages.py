"""The seven stages of the translucency rig (engine/rigs/contract.py; docs/translucency.md).

Frames (thesis §7.4): ``registration`` (index 0: every view of the fully lit object, for
silhouette registration) and one frame per laser spot, ``spot_NNNN`` (index k + 1): the spot's
path-traced impulse response (:func:`.transport.impulse_response`, seeded by ``(seed, stream,
frame index)``) imaged by every camera — all views of a spot share one transport solution.
A frame is one float EXR, the views stacked top to bottom (``views·H × W × 3``), NaN where a
pixel channel is invalid (off the object, or saturated / too dark in every exposure).

The simulated object *is* the model mesh: the preset (or mesh file) simplified to
``target_vertices``; capture, fit and truth share that one geometry (no registration error is
simulated). Objects, media, spots and cameras are built once per process (:func:`setup`), so
frames can run on Dask workers (each builds its own).

The fit (:mod:`.fitting`), validation (:mod:`.validation`) and report (:mod:`.report`) live in
their own modules.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import BadInput
from ...sim.runtime import check_cancel, stage_callables

RNG_TRANSPORT = 7701  # (seed, stream, frame index) → the spot's random walk
RNG_CAMERA = 7702  # (seed, stream, frame index) → camera noise and speckle
SIM_FRESNEL = "schlick"  # eq. 7.2 as the thesis writes it (Schlick's F_t)
SIMULATED_TRUTH = "simulated_truth"
REGISTRATION_RADIOSITY = 0.1

_MESH_CACHE: dict[str, tuple[np.ndarray, np.ndarray]] = {}
_SETUP_CACHE: dict[str, Setup] = {}


# ---------------------------------------------------------------------------------------------
# The object and its medium


def _mesh_root(rig: dict, root: Path | None) -> Path:
    """Where ``[object] mesh_file`` is resolved. The contract hands ``plan_frames``,
    ``calibration`` and ``resize`` no rig folder: there it is the current folder (an absolute
    path works everywhere); the frames and the fit use the capture's rig folder."""
    return Path(root) if root is not None else Path.cwd()


def object_mesh(rig: dict, root: Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The simulated object = the model mesh (mm, centred, z up): preset or file, simplified
    to ``target_vertices``, checked closed and manifold. Cached per process."""
    obj = rig["object"]
    key = json.dumps([obj, str(_mesh_root(rig, root)) if obj["preset"] == "mesh" else ""])
    if key not in _MESH_CACHE:
        from .mesh_prep import check_closed_manifold, simplify, triangle_areas
        from .objects import build_object

        if obj["preset"] == "mesh":
            path = Path(obj["mesh_file"])
            full = path if path.is_absolute() else _mesh_root(rig, root) / path
            if not obj["mesh_file"]:
                raise BadInput("[object] mesh_file = '': expected a PLY or OBJ file (preset mesh)")
            if not full.is_file():
                raise BadInput(
                    f"[object] mesh_file = {obj['mesh_file']!r}: no such file ({full}); "
                    "relative paths are read from the rig file's folder (and, while frames are "
                    "planned, from the current folder: use an absolute path to be independent "
                    "of it)"
                )
        v0, f0 = build_object(rig, _mesh_root(rig, root))
        target = obj["target_vertices"]
        # quadric decimation can leave a non-manifold edge at some targets (a box's corners):
        # a few nearby targets are tried, deterministically, before giving up
        for factor in (1.0, 0.98, 1.02, 0.95, 1.05):
            v, f = simplify(v0, f0, max(4, int(round(target * factor))))
            try:
                check_closed_manifold(v, f, f"[object] {obj['preset']}")
                if (triangle_areas(v, f) <= 1e-9 * obj["size_mm"] ** 2).any():
                    raise BadInput(f"[object] {obj['preset']}: degenerate (zero-area) faces")
                break
            except BadInput:
                if len(v) == len(v0):
                    raise
        else:
            raise BadInput(
                f"[object] {obj['preset']}: simplified to about {target} vertices the mesh is "
                "no longer a closed manifold without degenerate faces: choose another "
                "target_vertices (or subdivisions)"
            )
        if len(_MESH_CACHE) > 8:
            _MESH_CACHE.clear()
        _MESH_CACHE[key] = (v, f)
    return _MESH_CACHE[key]


def median_edge_mm(vertices: np.ndarray, faces: np.ndarray) -> float:
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return float(np.median(np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)))


def base_medium(rig: dict):
    """The object's (base) medium: a Jensen et al. 2001 preset or the custom coefficients."""
    from .media import homogeneous, jensen_medium

    m = rig["medium"]
    if m["preset"] == "custom":
        return homogeneous(
            m["sigma_s_prime_per_mm"], m["sigma_a_per_mm"], m["eta"], "custom", "[medium]"
        )
    return jensen_medium(m["preset"])


def _second_medium(table: dict, eta: float, name: str):
    from .media import homogeneous, jensen_medium

    if table.get("medium", "custom") == "custom":
        return homogeneous(table["sigma_s_prime_per_mm"], table["sigma_a_per_mm"], eta, name)
    m = jensen_medium(table["medium"])
    return homogeneous(m.sigma_s_prime_per_mm, m.sigma_a_per_mm, eta, table["medium"])


def is_homogeneous(rig: dict) -> bool:
    """No veins, no crack, solid, no paint: one homogeneous medium (the volpath check and the
    dipole of the true medium apply)."""
    painted = rig["object"]["preset"] == "duck" and rig["object"]["painted_beak"]
    return (
        rig["veins"]["medium"] == "none"
        and not rig["crack"]["enabled"]
        and rig["medium"]["shell_mm"] == 0
        and not painted
    )


def walk_medium(rig: dict, vertices: np.ndarray, faces: np.ndarray):
    """What the random walk goes through: the homogeneous medium, or its voxel grid with the
    veins (a noise mix), the crack, the hollow shell and the painted faces (``media``)."""
    from .media import Crack, NoiseMix, build_grid_medium
    from .objects import duck_beak_faces

    base = base_medium(rig)
    mix = None
    if rig["veins"]["medium"] != "none":
        vt = rig["veins"]
        mix = NoiseMix(
            _second_medium(vt, base.eta, "veins"),
            feature_mm=vt["feature_mm"],
            seed=vt["pattern_seed"],
            coverage=vt["coverage"],
            sharpness=vt["sharpness"],
        )
    cracks = ()
    if rig["crack"]["enabled"]:
        c = rig["crack"]
        cracks = (
            Crack(
                tuple(c["point_mm"]),
                tuple(c["normal"]),
                c["thickness_mm"],
                _second_medium(c, base.eta, "crack"),
                c["radius_mm"] if c["radius_mm"] > 0 else math.inf,
            ),
        )
    shell = rig["medium"]["shell_mm"] or None
    painted = None
    if rig["object"]["preset"] == "duck" and rig["object"]["painted_beak"]:
        painted = duck_beak_faces(vertices, faces)
    if mix is None and not cracks and shell is None and painted is None:
        return base
    return build_grid_medium(
        vertices,
        faces,
        base,
        voxel_mm=rig["medium"]["voxel_mm"] or None,
        mix=mix,
        cracks=cracks,
        shell_mm=shell,
        opaque_faces=painted,
        where="[medium]",
    )


# ---------------------------------------------------------------------------------------------
# The rig's instruments


def projector_pose(rig: dict) -> dict:
    """The galvanometer projector at the turntable's angle 0 (object frame, mm)."""
    la = rig["laser"]
    e = math.radians(la["projector_elevation_deg"])
    d = la["projector_distance_mm"]
    return {"position_mm": [0.0, -d * math.cos(e), d * math.sin(e)], "target_mm": [0.0, 0.0, 0.0]}


def camera_model(rig: dict):
    from ...camera import CameraModel

    c = rig["camera"]
    if not c["noise"]:
        return None
    return CameraModel(c["full_well_e"], c["read_noise_e"], c["bit_depth"])


def exposure_times(rig: dict) -> list[float]:
    from ...camera import exposure_series

    c = rig["camera"]
    if not c["noise"]:
        return [1.0]
    return [float(t) for t in exposure_series(c["exposures"], 1.0, c["exposure_ratio"])]


def speckle(rig: dict):
    from .capture import Speckle

    c = rig["camera"]
    return Speckle(c["speckle_contrast"], c["speckle_grain_px"])


@dataclass
class Setup:
    """Everything a frame, the fit and the truth share (built once per process)."""

    vertices: np.ndarray
    faces: np.ndarray
    geo: Any  # capture.Geometry
    tmesh: Any  # transport.TransportMesh
    medium: Any  # HomogeneousMedium or GridMedium (the walk's)
    base: Any  # HomogeneousMedium
    spots: list[dict]
    cameras: list[dict]


def _setup_key(rig: dict, root: Path | None, variant: str | None) -> str:
    tables = {k: rig[k] for k in ("object", "medium", "veins", "crack", "laser", "camera")}
    where = str(_mesh_root(rig, root)) if rig["object"]["preset"] == "mesh" else ""
    return json.dumps([tables, rig["seed"], where, variant], sort_keys=True)


def setup(rig: dict, root: Path | None = None, variant: str | None = None) -> Setup:
    """The object, its medium, the laser spots and the cameras of ``rig`` (cached)."""
    key = _setup_key(rig, root, variant)
    if key not in _SETUP_CACHE:
        from . import capture as cap
        from . import transport

        v, f = object_mesh(rig, root)
        geo = cap.geometry(v, f, variant)
        tm = transport.prepare_mesh((v, f), variant)
        la, c = rig["laser"], rig["camera"]
        spots = cap.laser_spots(
            geo,
            None,
            la["spot_spacing_mm"],
            la["turntable_positions"],
            projector_pose(rig),
            rig["seed"],
            jitter=la["jitter"],
        )
        if not spots:
            raise BadInput(
                "[laser]: no beam of the projector hits the object (check "
                "projector_distance_mm and projector_elevation_deg)"
            )
        cams = cap.camera_views(
            c["views"],
            c["distance_mm"],
            c["width_px"],
            c["height_px"],
            c["fov_deg"],
            rig["seed"],
            c["elevation_min_deg"],
            c["elevation_max_deg"],
        )
        s = Setup(v, f, geo, tm, walk_medium(rig, v, f), base_medium(rig), spots, cams)
        if len(_SETUP_CACHE) > 1:
            _SETUP_CACHE.clear()
        _SETUP_CACHE[key] = s
    return _SETUP_CACHE[key]


# ---------------------------------------------------------------------------------------------
# Cross-field checks


def check_rig(rig: dict) -> list[str]:
    from .media import medium_problems

    problems: list[str] = []

    def tidy(lines, table):
        return [line.replace(f"[{table}].", f"[{table}] ") for line in lines]

    m = rig["medium"]
    if m["preset"] == "custom":
        problems += tidy(
            medium_problems(m["sigma_s_prime_per_mm"], m["sigma_a_per_mm"], m["eta"], "[medium]"),
            "medium",
        )
    if rig["veins"]["medium"] == "custom":
        vt = rig["veins"]
        problems += tidy(
            medium_problems(vt["sigma_s_prime_per_mm"], vt["sigma_a_per_mm"], 1.3, "[veins]"),
            "veins",
        )
    c = rig["crack"]
    if c["enabled"]:
        problems += tidy(
            medium_problems(c["sigma_s_prime_per_mm"], c["sigma_a_per_mm"], 1.3, "[crack]"),
            "crack",
        )
        if not np.linalg.norm(c["normal"]) > 0:
            problems.append(f"[crack] normal = {c['normal']}: must not be the zero vector")
    cam = rig["camera"]
    if cam["elevation_min_deg"] > cam["elevation_max_deg"]:
        problems.append(
            f"[camera] elevation_min_deg = {cam['elevation_min_deg']:g}: must not exceed "
            f"elevation_max_deg = {cam['elevation_max_deg']:g}"
        )
    f = rig["fit"]
    if f["xi_near_mm"] >= f["xi_far_mm"]:
        problems.append(
            f"[fit] xi_near_mm = {f['xi_near_mm']:g}: must be below xi_far_mm = "
            f"{f['xi_far_mm']:g} (the near and the far exponential of §7.7.1)"
        )
    size = rig["object"]["size_mm"]
    radius = 0.5 * math.sqrt(3.0) * size  # the bounding box's half diagonal
    for table, key in (("laser", "projector_distance_mm"), ("camera", "distance_mm")):
        if rig[table][key] <= radius:
            problems.append(
                f"[{table}] {key} = {rig[table][key]:g}: must exceed the object's bounding "
                f"radius ({radius:.4g} mm for size_mm = {size:g})"
            )
    if m["shell_mm"] >= 0.5 * size:
        problems.append(
            f"[medium] shell_mm = {m['shell_mm']:g}: a shell at least half the object's size "
            f"({size:g} mm) is solid: use 0"
        )
    mesh_file = rig["object"]["mesh_file"]
    if rig["object"]["preset"] == "mesh" and not mesh_file:
        problems.append("[object] mesh_file = '': expected a PLY or OBJ file (preset mesh)")
    elif rig["object"]["preset"] != "mesh" or Path(mesh_file).is_file():
        # a mesh file is checked here when it resolves as frame planning resolves it (from
        # the current folder or absolute): open or non-manifold meshes exit 2 at check-rig;
        # the spacing rule below is the presets' (a user's mesh is kept at its own density)
        try:
            v, faces = object_mesh(rig)
        except BadInput as exc:
            problems += list(exc.problems)
        else:
            if rig["object"]["preset"] == "mesh":
                return problems
            edge = median_edge_mm(v, faces)
            spacing = rig["laser"]["spot_spacing_mm"]
            if spacing < edge:
                problems.append(
                    f"[laser] spot_spacing_mm = {spacing:g}: below the model mesh's edge "
                    f"length {edge:.4g} mm ({len(v)} vertices; the texels are about half of "
                    f"it): spots closer than an edge cannot be told apart (allowed: >= "
                    f"{math.ceil(edge * 100) / 100:g}, or more target_vertices)"
                )
    return problems


# ---------------------------------------------------------------------------------------------
# Planning and simulation


def plan_frames(rig: dict) -> list[dict]:
    spots = setup(rig).spots
    frames = [{"id": "registration", "type": "registration", "index": 0}]
    frames += [
        {"id": f"spot_{k:04d}", "type": "spot", "index": k + 1, "spot": k}
        for k in range(len(spots))
    ]
    return frames


def _r(x, digits: int = 6) -> Any:
    return np.round(np.asarray(x, float), digits).tolist()


def calibration(rig: dict) -> dict:
    """What the lab calibrates (§7.4): cameras, turntable, projector and its beams, the
    exposure series; the beams' hits on the scanned mesh; the block that marks a simulation."""
    from .capture import turntable_angles

    s = setup(rig)
    c = rig["camera"]
    return {
        "object_frame": "mm, z up, the object centred at the origin (bounding box); the "
        "turntable turns it by +phi about +z; cameras in the object's frame",
        "mesh": {
            "vertices": int(len(s.vertices)),
            "faces": int(len(s.faces)),
            "median_edge_mm": round(median_edge_mm(s.vertices, s.faces), 6),
            "bbox_mm": _r([s.vertices.min(0), s.vertices.max(0)]),
        },
        "cameras": s.cameras,
        "image_layout": "one EXR per frame, the views stacked top to bottom (views*H x W x 3), "
        "NaN where a channel is invalid",
        "exposure_times_s": exposure_times(rig),
        "camera_model": None
        if not c["noise"]
        else {k: c[k] for k in ("full_well_e", "read_noise_e", "bit_depth")},
        "image_fresnel": SIM_FRESNEL,
        "turntable_deg": _r(turntable_angles(rig["laser"]["turntable_positions"])),
        "projector": projector_pose(rig),
        "spots": [
            {
                "index": sp["index"],
                "turntable_deg": round(sp["turntable_deg"], 6),
                "projector_angles_deg": _r(sp["projector_angles_deg"]),
                "direction": _r(sp["direction"], 9),
                "beam_hit_mm": _r(sp["point_mm"]),
                "cos_incidence": round(sp["cos_incidence"], 6),
            }
            for sp in s.spots
        ],
        SIMULATED_TRUTH: {
            "simulator": "acquisition_lab translucency transport (delta tracking, Fresnel "
            "boundary; engine/rigs/translucency/transport.py)",
            "truth": "transport.response_to_irradiance of the rig's object and medium under "
            "the held-out lights, two independent runs",
        },
    }


def frame_path(frame_id: str) -> str:
    return f"frames/{frame_id}.exr"


def _stack(views: list[dict], key: str) -> np.ndarray:
    out = []
    for v in views:
        img = np.asarray(v[key], np.float32)
        valid = v["valid"] if key == "hdr" else v["object_mask"][..., None]
        out.append(np.where(valid, img, np.nan).astype(np.float32))
    return np.concatenate(out, axis=0)


def simulate_frame(rig: dict, frame: dict, capture, progress, variant: str | None) -> dict:
    from ..gonio_brdf.images import write_exr
    from . import capture as cap
    from . import transport

    prog, cancelled = stage_callables(progress)
    check_cancel(cancelled)
    s = setup(rig, capture.rig_root, variant)
    index = int(frame["index"])
    rng = np.random.default_rng([rig["seed"], RNG_CAMERA, index])
    c = rig["camera"]
    common = dict(
        eta=s.base.eta,
        fresnel=SIM_FRESNEL,
        supersample=c["supersample"],
        registration_radiosity=REGISTRATION_RADIOSITY,
    )
    record: dict[str, Any] = {"id": frame["id"], "type": frame["type"], "index": index}
    if frame["type"] == "registration":
        zero = np.zeros((len(s.vertices), 3))
        views = cap.render_laser_images(
            s.geo, None, zero, s.cameras, camera_model(rig), exposure_times(rig), rng,
            signal_scale=1.0, **common,
        )  # fmt: skip
        image = _stack(views, "registration")
        comment = "registration images (object under uniform diffuse light, §7.4)"
    else:
        k = int(frame["spot"])
        sp = s.spots[k]
        walk_seed = int(
            np.random.default_rng([rig["seed"], RNG_TRANSPORT, index]).integers(2**31 - 1)
        )
        painted = getattr(s.medium, "opaque_faces", None)
        if painted is not None and painted[int(sp["face"])]:
            b = np.zeros((len(s.vertices), 3))  # the beam hits the paint: nothing enters
        else:
            b = transport.impulse_response(
                s.tmesh,
                s.medium,
                sp["point_mm"],
                sp["direction"],
                rig["laser"]["paths_per_spot"],
                walk_seed,
                variant=variant,
                progress=lambda f, m: prog(0.8 * f, m),
                cancelled=cancelled,
            )
        check_cancel(cancelled)
        views = cap.render_laser_images(
            s.geo, None, b, s.cameras, camera_model(rig), exposure_times(rig), rng,
            speckle=speckle(rig), registration=False, **common,
        )  # fmt: skip
        image = _stack(views, "hdr")
        record["spot"] = k
        record["signal_scale"] = float(views[0]["signal_scale"])
        comment = f"laser spot {k} (W/(mm^2 sr) per W of beam), views stacked"
    rel = frame_path(frame["id"])
    capture.write_file(rel, lambda p: write_exr(p, image, comment=comment))
    from ...sim.mitsuba_env import chosen_variant

    chosen = chosen_variant()
    record.update(
        file=rel,
        views=len(s.cameras),
        view_shape=[int(c["height_px"]), int(c["width_px"])],
        valid_fraction=round(float(np.isfinite(image).all(axis=-1).mean()), 6),
        variant=chosen.variant if chosen else None,
    )
    prog(1.0, f"{frame['id']} written")
    return record


def read_frame(capture, frame_id: str) -> list[dict]:
    """The views of a frame as ``{"hdr", "valid"}`` dicts (what ``capture.py`` reads)."""
    import OpenEXR

    rec = capture.frame(frame_id)
    path = capture.path(rec["file"])
    try:
        with OpenEXR.File(str(path)) as f:
            ch = f.channels()
            img = np.asarray(ch["RGB" if "RGB" in ch else "RGBA"].pixels, np.float32)[..., :3]
    except (OSError, RuntimeError, KeyError) as exc:
        raise BadInput(f"{path}: cannot be read as the frame's EXR ({exc})") from None
    h, w = rec["view_shape"]
    n = int(rec["views"])
    if img.shape != (n * h, w, 3):
        raise BadInput(
            f"{path}: shape {img.shape}: expected ({n * h}, {w}, 3) ({n} views of {h}×{w})"
        )
    out = []
    for k in range(n):
        part = img[k * h : (k + 1) * h].astype(np.float64)
        valid = np.isfinite(part)
        out.append({"hdr": np.where(valid, part, 0.0), "valid": valid})
    return out


# ---------------------------------------------------------------------------------------------
# The other stages


def fit(capture, model_dir, progress, rig: dict | None = None) -> dict:
    from .fitting import fit_capture

    return fit_capture(capture, Path(model_dir), progress, rig or capture.rig)


def validate(capture, model_dir, progress) -> dict:
    from .validation import validate_model

    return validate_model(capture, Path(model_dir), progress)


def report(capture, model_dir, validation: dict, report_dir) -> str:
    from .reporting import write_report

    return write_report(capture, Path(model_dir), validation, Path(report_dir))


N_LS_SMALL = 100
SIZES = {
    # test: the regression tests (seconds a scene); demo: `make demo` (at most ~40 s a scene:
    # the whole demo stays near 20 minutes on 2 cores); full: the rig as written. ``spots``:
    # the spot spacing is widened until about this many laser spots remain (never below 1.3
    # mesh edges). ``n_ls``: the interpolation's least-squares iterations (§7.6.2) are capped
    # at 100: at these sizes every figure equals the one at 400 to three digits (measured
    # 2026-12-15 on the sphere, horse and duck scenes) for a quarter of the fit's time.
    "test": {
        "subdivisions": 4,
        "vertices": 450,
        "views": 6,
        "px": 48,
        "paths": 1200,
        "spots": 50,
        "turntable": 4,
        "truth_paths": 20000,
        "volpath_spp": 16,
        "volpath_paths": 20000,
        "image_px": 64,
    },
    "demo": {
        "subdivisions": 5,
        "vertices": 600,
        "views": 8,
        "px": 64,
        "paths": 1500,
        "spots": 70,
        "turntable": 6,
        "truth_paths": 30000,
        "volpath_spp": 32,
        "volpath_paths": 40000,
        "image_px": 128,
    },
}


def expected_spots(rig: dict, vertices: np.ndarray, faces: np.ndarray, spacing_mm: float) -> float:
    """About how many spots :func:`.capture.laser_spots` finds: per turntable angle the area of
    the faces turned towards the projector, projected on its aim plane, over spacing² (an
    over-estimate for concave objects, whose front faces hide each other)."""
    from .capture import turntable_angles

    tri = vertices[faces]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) * 0.5  # area-weighted normals
    pos = np.asarray(projector_pose(rig)["position_mm"], float)
    total = 0.0
    for deg in turntable_angles(rig["laser"]["turntable_positions"]):
        a = math.radians(-deg)
        p = (
            np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
            @ pos
        )
        d = p / np.linalg.norm(p)
        total += float(np.clip(cr @ d, 0.0, None).sum())
    return total / spacing_mm**2


def resize(rig: dict, size: str) -> dict:
    out = copy.deepcopy(rig)
    if size == "full":
        return out
    s = SIZES[size]
    o, la, c, v = out["object"], out["laser"], out["camera"], out["validation"]
    o["subdivisions"] = min(o["subdivisions"], s["subdivisions"])
    o["target_vertices"] = min(o["target_vertices"], s["vertices"])
    if o["preset"] == "slab":  # decimating a flat grid leaves degenerate faces: no need
        while o["subdivisions"] > 1 and 6 * 4 ** (o["subdivisions"] - 1) + 2 > o["target_vertices"]:
            o["subdivisions"] -= 1
    c["views"] = min(c["views"], s["views"])
    scale = min(1.0, s["px"] / max(c["width_px"], c["height_px"]))
    c["width_px"] = max(8, int(round(c["width_px"] * scale)))
    c["height_px"] = max(8, int(round(c["height_px"] * scale)))
    la["paths_per_spot"] = min(la["paths_per_spot"], s["paths"])
    la["turntable_positions"] = min(la["turntable_positions"], s["turntable"])
    try:
        vv, ff = object_mesh(out)
    except BadInput:  # a mesh file not found from here: the check says so later
        pass
    else:
        n = expected_spots(out, vv, ff, la["spot_spacing_mm"])
        spacing = la["spot_spacing_mm"] * max(1.0, math.sqrt(n / s["spots"]))
        la["spot_spacing_mm"] = round(max(spacing, 1.3 * median_edge_mm(vv, ff)), 4)
    out["fit"]["n_ls"] = min(out["fit"]["n_ls"], N_LS_SMALL)
    v["truth_paths"] = min(v["truth_paths"], s["truth_paths"])
    v["volpath_spp"] = min(v["volpath_spp"], s["volpath_spp"])
    v["volpath_paths"] = min(v["volpath_paths"], s["volpath_paths"])
    v["image_px"] = min(v["image_px"], s["image_px"])
    return out
