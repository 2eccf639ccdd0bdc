"""The fit stage of the translucency rig: laser images → measured columns → the model (§7.5–7.7).

Per spot frame (``stages.read_frame``): :func:`.capture.find_spot` (the spot's surface point and
nearest vertex), :func:`.capture.resample_to_vertices` (a column of F, NaN where unseen), divided
by the beam's entry transmittance ``F_t(θ_i)`` at the found point (the beam's direction from the
projector calibration) so that it is per unit *entering* power; the texels around the spot for
the local term (the window of :func:`.capture.spot_patch`, resampled through one precomputed
mapping of every texel); the texels farther than ``xi_far_mm`` for the modulation texture. A pixel inside the object's silhouette (the registration image) that is
too dark in every exposure counts as 0, a measurement below the camera's floor, not a hole
(``dark_as_zero``): the holes are what no camera saw. Spots that share a nearest vertex are averaged (the local patch of the one
nearest the vertex is kept). Then :func:`.measured.build_from_responses` and the model folder
(:func:`.model_io.write_translucency_model`); beside it ``rig_fit.json``: the fit's inputs and
diagnostics (spots found, vertices never seen, the best-fit homogeneous dipole of
:mod:`.baseline`), which validation and the report read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...atomic import write_json
from ...errors import BadInput

FIT_FILE = "rig_fit.json"
MIN_PATCH_TEXELS = 12  # of the 7×7 window: fewer and the two-exponential fit is ill-posed


def fit_capture(capture, model_dir: Path, progress, rig: dict) -> dict:
    from . import capture as cap
    from . import measured, mesh_prep, model_io
    from .baseline import fit_dipole
    from .stages import base_medium, object_mesh, read_frame

    capture.require_complete()
    fp = rig["fit"]
    calib = capture.index["calibration"]
    v, f = object_mesh(capture.rig, capture.rig_root)
    if len(v) != calib["mesh"]["vertices"] or len(f) != calib["mesh"]["faces"]:
        raise BadInput(
            f"{capture.root}: the object mesh built now ({len(v)} vertices) is not the one the "
            f"capture was made with ({calib['mesh']['vertices']}): was [object] mesh_file "
            "changed, or resolved from another folder?"
        )
    progress.update(0.0, f"preparing the model mesh ({len(v)} vertices)")
    prep = mesh_prep.prepare_mesh(v, f, target_vertices=len(v), where="[object]")
    geo = cap.geometry(prep.vertices, prep.faces)
    cams = calib["cameras"]
    eta = base_medium(capture.rig).eta
    fres, min_cos = fp["fresnel"], fp["min_cos"]
    mapping = cap.prepare_views(cams, geo, None, eta, fres, min_cos)
    nc = prep.n_core
    # every extended texel (core and border) once: a spot's 7×7 window (the local term's
    # input, §7.7.1, as capture.spot_patch resamples it) and the far texels (T_ρ) are subsets
    ext_map = cap.prepare_views(
        cams, geo, None, eta, fres, min_cos, points=prep.ext_point, normals=prep.ext_normal
    )
    masks = None
    if fp["dark_as_zero"]:
        masks = [view["valid"].all(axis=-1) for view in read_frame(capture, "registration")]
    h = fp["patch_half"]
    sums: dict[int, np.ndarray] = {}
    counts: dict[int, np.ndarray] = {}
    patches: dict[int, tuple] = {}
    patch_dist: dict[int, float] = {}
    far: dict[int, list] = {}
    per_spot: list[tuple[np.ndarray, np.ndarray]] = []
    found, missed, grazing = [], [], []
    frames = [r for r in capture.frames if r.get("type") == "spot"]
    if not frames:
        raise BadInput(f"{capture.root}: the capture has no laser spot frames")
    for i, rec in enumerate(frames):
        progress.check()
        progress.update(0.7 * i / len(frames), f"spot {i + 1}/{len(frames)}")
        imgs = read_frame(capture, rec["id"])
        if masks is not None:  # on the object (its silhouette) but below the camera's floor
            for view, mask in zip(imgs, masks, strict=True):
                view["valid"] = view["valid"] | mask[..., None]
        spot = cap.find_spot(imgs, cams, geo)
        beam = calib["spots"][int(rec["spot"])]
        if spot is None:
            missed.append(int(rec["spot"]))
            continue
        p = np.asarray(spot["point_mm"], float)
        fv = prep.faces[spot["face"]]
        nrm = (np.asarray(spot["barycentric"])[:, None] * geo.vertex_normals[fv]).sum(0)
        nrm /= np.linalg.norm(nrm)
        cos_i = float(-np.asarray(beam["direction"]) @ nrm)
        if cos_i < min_cos:  # the beam grazes the found point: its entry power is unknown
            grazing.append(int(rec["spot"]))
            continue
        t = float(cap.exit_transmittance(cos_i, eta, fres))
        col = cap.resample_to_vertices(imgs, cams, geo, mapping=mapping) / t
        kv = int(spot["nearest_vertex"])
        fin = np.isfinite(col)
        sums[kv] = sums.get(kv, 0.0) + np.where(fin, col, 0.0)
        counts[kv] = counts.get(kv, 0) + fin
        per_spot.append((p, col))
        tex = cap.resample_to_vertices(imgs, cams, geo, mapping=ext_map) / t
        ids = _window(prep, spot, h)
        ids = ids[np.isfinite(tex[ids]).all(axis=1) & (tex[ids] > 0).all(axis=1)]
        dist = float(np.linalg.norm(p - prep.vertices[kv]))
        if len(ids) >= MIN_PATCH_TEXELS and dist < patch_dist.get(kv, np.inf):
            patches[kv] = (p, ids, tex[ids])
            patch_dist[kv] = dist
        if fp["modulation_texture"]:
            d = np.linalg.norm(prep.ext_point[:nc] - p, axis=1)
            keep = np.flatnonzero((d >= fp["xi_far_mm"]) & np.isfinite(tex[:nc]).all(axis=1))
            far.setdefault(kv, []).append((keep, tex[keep]))
        found.append(
            {
                "spot": int(rec["spot"]),
                "vertex": kv,
                "point_mm": np.round(p, 5).tolist(),
                "offset_from_beam_hit_mm": round(
                    float(np.linalg.norm(p - np.asarray(beam["beam_hit_mm"]))), 5
                ),
                "entry_transmittance": round(t, 6),
                "views_used": int(sum(1 for w in spot["views"] if w.get("used"))),
            }
        )
    if len(sums) < 4:
        raise BadInput(
            f"{capture.root}: only {len(sums)} laser spots found in the images (need >= 4): "
            "more spots, views, or brighter images"
        )
    responses = {
        k: np.where(counts[k] > 0, sums[k] / np.maximum(counts[k], 1), np.nan) for k in sums
    }
    cols = np.stack(list(responses.values()))
    seen = np.isfinite(cols).all(axis=2).any(axis=0)
    far_texels = None
    if far:
        far_texels = {
            k: (np.concatenate([a for a, _ in lst]), np.concatenate([b for _, b in lst]))
            for k, lst in far.items()
        }
    progress.update(0.72, f"measured model from {len(responses)} columns")
    model = measured.build_from_responses(
        prep,
        responses,
        patches or None,
        far_texels=far_texels,
        eta=eta,
        drop_fraction=fp["drop_fraction"],
        dual_method=fp["dual_method"],
        xi_mm=(fp["xi_far_mm"], fp["xi_near_mm"]),
        n_ls=fp["n_ls"],
        n_median=fp["n_median"],
    )
    progress.update(0.9, "best-fit homogeneous dipole (the baseline)")
    dip = fit_dipole(prep.vertices, prep.faces, prep.fan_area, per_spot, eta)
    summary = {
        "spots": len(frames),
        "spots_found": len(found),
        "spots_missed": missed,
        "spots_grazing": grazing,
        "columns": len(responses),
        "patches": len(patches),
        "vertices": prep.n_vertices,
        "vertices_unseen": int((~seen).sum()),
        "measured_fraction": round(float(np.isfinite(cols).mean()), 6),
        "spot_offset_median_mm": round(
            float(np.median([s["offset_from_beam_hit_mm"] for s in found])), 5
        ),
        "eta": eta,
    }
    model.info["rig_fit"] = summary
    model_io.write_translucency_model(model_dir, model, capture_root=capture.root)
    write_json(
        Path(model_dir) / FIT_FILE,
        {
            "fit": rig["fit"],
            "validation": rig["validation"],
            "summary": summary,
            "dipole_fit": dip,
            "spots": found,
        },
    )
    progress.update(1.0, "model written")
    return summary


def _window(prep, spot: dict, half: int) -> np.ndarray:
    """Extended-texel indices of the (2·half + 1)² window around the spot's nearest texel, as
    :func:`.capture.spot_patch` places it (the barycentric blend of its face's atlas UVs)."""
    atlas, n = prep.atlas, prep.atlas_px
    uv = (atlas.uv[atlas.faces[int(spot["face"])]] * np.asarray(spot["barycentric"])[:, None]).sum(
        0
    )
    r0, c0 = int(round((1.0 - uv[1]) * n - 0.5)), int(round(uv[0] * n - 0.5))
    rr, cc = np.meshgrid(np.arange(r0 - half, r0 + half + 1), np.arange(c0 - half, c0 + half + 1))
    inside = (rr >= 0) & (rr < n) & (cc >= 0) & (cc < n)
    idx = prep.ext_index_image[rr[inside], cc[inside]]
    return idx[idx >= 0]
