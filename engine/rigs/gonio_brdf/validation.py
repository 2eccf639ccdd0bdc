"""Validation of a gonio-BRDF fit against the spectral truth (issue 9; thesis Table 5.1, figs.
5.1 and 5.3).

- **Chart** (every scene): each colour path's ΔE2000 on the chart it was fitted on (a training
  error, like the thesis' profile figures) and, for the float paths, leave-one-out (fitted on
  23 patches, scored on the 24th: a held-out figure).
- **Table 5.1 analogue** (``delta_e2000_vs_spectro``, ``delta_e76_vs_spectro``): a simulated
  45/0 spectrophotometer reading of each region (π·f(λ; 45°, 0°) of its true material, D50, 2°;
  a blended region: the texels' true mix) against the model's XYZ at 45/0, region means over
  the region's texels, after the thesis' per-object luminance scale factor (reported: ≈ 1
  means the absolute scale is right too).
- **Fig. 5.3 analogue** (``delta_e2000_vs_photo_mean``): the fitted model rendered from the
  held-out view(s) and light against the colorimetric photograph of the same view (the true
  materials rendered spectrally under a D50 light of the same Y intensity, the CIE CMFs as
  the film's bands), ΔE2000 per pixel in CIELAB relative to a white diffuser facing the light
  at the object; the mean over non-black pixels (true Y above 1 % of that white) that are not
  on a silhouette or depth edge (the left-out count is reported), and the mean with the
  thesis' ΔE < 30 rule.
- **Fig. 5.1 analogue** (``uncalibrated_delta_e2000_vs_photo_mean`` beside
  ``calibrated_delta_e2000_vs_photo_mean``): the same data fitted with and without colour
  management (camera RGB as sRGB); the rig's primary fit is in ``model/``, the other in
  ``model/comparison/``; both rendered and scored the same way.
- **BRDF error** (``brdf_rel_rms``, per material): the region's mean fitted BRDF against the
  true BRDF over a fixed set of direction pairs (``validation.brdf_pairs``, both directions
  cosine-distributed over the hemisphere, seed 2718): ``sqrt(Σ|f̂ − f|² / Σ|f|²)`` over the
  pairs and the X, Y, Z channels.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...atomic import write_json
from . import colour_chart, poses

PAIR_SEED = 2718
PHOTO_SPP = 9  # the model is rendered on a 3 × 3 sub-pixel grid, as the truth is antialiased
PURE = 0.05  # a blended region's texels with true weight below this / above 1 − this are pure


def _xyz_of_reflectance(refl: np.ndarray) -> np.ndarray:
    from . import spectra

    d50 = spectra.d50()
    cm = spectra.cmfs()
    return np.array([float(spectra.integrate(refl * d50, cm[k])) for k in range(3)])


def _lab_de(xyz_a, xyz_b, white):
    colour = colour_chart._colour()  # noqa: SLF001
    wp = colour.XYZ_to_xy(white)
    la = colour.XYZ_to_Lab(np.asarray(xyz_a) / white[1], wp)
    lb = colour.XYZ_to_Lab(np.asarray(xyz_b) / white[1], wp)
    de00 = np.asarray(colour.delta_E(la, lb, method="CIE 2000"), float)
    de76 = np.asarray(colour.delta_E(la, lb, method="CIE 1976"), float)
    return de00, de76


def _cos_hemisphere(rng, n):
    u, v = rng.random(n), rng.random(n)
    r = np.sqrt(u)
    phi = 2 * math.pi * v
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1 - u, 0))], axis=1)


class _Texels:
    """Per texel: its face, region, true blend weight (from the fit's atlas).

    ``region`` is −1 for texels the fit did not fit from their own samples (seen in fewer than
    ``fit.min_samples`` views: hidden where parts of the object meet, or never lit): their
    weights are copied from the nearest fitted texel, so they say nothing about the fit and
    the per-region figures leave them out (``texels_left_out`` counts them)."""

    def __init__(self, model, model_dir: Path, mesh):
        t = np.load(model_dir / "texels.npz")
        self.face = t["texel_face"].astype(np.int64)
        self.bary = t["texel_bary"].astype(float)
        cov = self.face >= 0
        self.covered = cov
        self.all_region = np.full(self.face.shape, -1, np.int64)
        self.all_region[cov] = np.asarray(mesh.face_region)[self.face[cov]]
        self.region = np.where(np.asarray(model.mask, bool), self.all_region, -1)
        self.weight = np.zeros(self.face.shape)
        if mesh.vertex_weight is not None:
            f = np.asarray(mesh.faces)[self.face[cov]]
            self.weight[cov] = (self.bary[cov] * np.asarray(mesh.vertex_weight)[f]).sum(1)


def _model_brdf(model, weights_mean: np.ndarray, wi, wo) -> np.ndarray:
    from .lafortune import evaluate

    f = np.zeros(wi.shape[:-1] + (3,))
    for j, m in enumerate(model.clusters):
        if weights_mean[j] != 0:
            f += weights_mean[j] * evaluate(m, wi, wo)
    return f


def _material_texels(rig, mesh, tex: _Texels) -> dict[str, np.ndarray]:
    """Texel masks of each material: its region's texels (pure parts for blended ones)."""
    mats = rig["object"]["materials"]
    names = list(mesh.region_names)
    out = {}
    for m in mats:
        if m["region"] and m["region"] in names:
            in_region = tex.region == names.index(m["region"])
            if m["blend_with"]:
                out[m["name"]] = in_region & (tex.weight <= PURE)
                out[m["blend_with"]] = out.get(m["blend_with"], np.zeros_like(in_region)) | (
                    in_region & (tex.weight >= 1 - PURE)
                )
            else:
                out[m["name"]] = out.get(m["name"], np.zeros_like(in_region)) | in_region
    return out


def spectro_table(rig, root, model, mesh, tex: _Texels) -> dict:
    from . import materials
    from .stages import material_tables

    tables = material_tables(rig)
    wi = np.array([[math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)]])
    wo = np.array([[0.0, 0.0, 1.0]])
    true_xyz = {n: _xyz_of_reflectance(materials.spectro_45_0(m, root)) for n, m in tables.items()}
    rows = {}
    names = list(mesh.region_names)
    weights = model.weights.astype(float)
    for m in rig["object"]["materials"]:
        if not m["region"] or m["region"] not in names:
            continue
        sel = tex.region == names.index(m["region"])
        if not sel.any():
            continue
        w = tex.weight[sel] if m["blend_with"] else np.zeros(int(sel.sum()))
        partner = true_xyz[m["blend_with"]] if m["blend_with"] else true_xyz[m["name"]]
        t_xyz = ((1 - w)[:, None] * true_xyz[m["name"]] + w[:, None] * partner).mean(0)
        f = _model_brdf(model, weights[sel].mean(0), wi, wo)[0]
        rows[m["region"]] = {"true_xyz": t_xyz, "model_xyz": math.pi * f, "texels": int(sel.sum())}
        if m["blend_with"]:
            for label, part in (
                (m["name"], tex.weight <= PURE),
                (m["blend_with"], tex.weight >= 1 - PURE),
            ):
                s2 = sel & part
                if s2.sum() >= 4:
                    f2 = _model_brdf(model, weights[s2].mean(0), wi, wo)[0]
                    rows[f"{m['region']}/{label}"] = {
                        "true_xyz": true_xyz[label],
                        "model_xyz": math.pi * f2,
                        "texels": int(s2.sum()),
                    }
    if not rows:
        return {}
    ty = np.array([r["true_xyz"][1] for r in rows.values()])
    my = np.array([r["model_xyz"][1] for r in rows.values()])
    # the per-object scale: the geometric mean of the regions' Y ratios (each region counts
    # once, so one bright region does not set the scale of all)
    ok = (ty > 0) & (my > 0)
    scale = float(np.exp(np.mean(np.log(ty[ok] / my[ok])))) if ok.any() else 1.0
    white = colour_chart.white_xyz("D50")
    de00, de76 = {}, {}
    table = {}
    for key, r in rows.items():
        a, b = _lab_de(scale * r["model_xyz"], r["true_xyz"], white)
        de00[key], de76[key] = float(a), float(b)
        table[key] = {
            "true_xyz_d50": [float(v) for v in r["true_xyz"]],
            "model_xyz_d50": [float(v) for v in r["model_xyz"]],
            "texels": r["texels"],
        }
    regions_only = [k for k in de00 if "/" not in k]
    for key in rows:
        if "/" not in key:
            r = names.index(key)
            table[key]["texels_left_out"] = int(((tex.all_region == r) & (tex.region != r)).sum())
    de00["mean"] = float(np.mean([de00[k] for k in regions_only]))
    de76["mean"] = float(np.mean([de76[k] for k in regions_only]))
    return {
        "delta_e2000_vs_spectro": de00,
        "delta_e76_vs_spectro": de76,
        "luminance_scale_factor": scale,
        "spectro_table": table,
    }


def brdf_errors(rig, root, model, mesh, tex: _Texels) -> dict:
    from . import materials

    n = rig["validation"]["brdf_pairs"]
    rng = np.random.default_rng(PAIR_SEED)
    wi, wo = _cos_hemisphere(rng, n), _cos_hemisphere(rng, n)
    from .stages import material_tables

    mats = material_tables(rig)
    weights = model.weights.astype(float)
    out, texels = {}, {}
    for name, sel in _material_texels(rig, mesh, tex).items():
        if sel.sum() < 4:
            continue
        f_true = np.asarray(materials.true_brdf_xyz(mats[name], root, wi, wo), float)
        f_fit = _model_brdf(model, weights[sel].mean(0), wi, wo)
        out[name] = float(np.sqrt(((f_fit - f_true) ** 2).sum() / max((f_true**2).sum(), 1e-30)))
        texels[name] = int(sel.sum())
    return {"brdf_rel_rms": out, "brdf_texels": texels}


def _means(de: np.ndarray) -> tuple[float, float]:
    """Mean ΔE over the pixels, and the mean with the thesis' ΔE < 30 rule."""
    if de.size == 0:
        return math.nan, math.nan
    below = de[de < 30]
    return float(de.mean()), float(below.mean()) if below.size else math.nan


def blend_recovery(rig, model, mesh, tex: _Texels) -> dict:
    """How well the weight textures recover a region's true spatial mix (the bust's patina):
    the Pearson correlation, over the region's fitted texels, between the true mix weight
    and the best-correlated basis material's normalised weight."""
    out = {}
    names = list(mesh.region_names)
    w = model.weights.astype(float)
    total = np.maximum(w.sum(axis=-1), 1e-12)
    for m in rig["object"]["materials"]:
        if not m["blend_with"] or m["region"] not in names:
            continue
        sel = tex.region == names.index(m["region"])
        if sel.sum() < 10 or np.ptp(tex.weight[sel]) == 0:
            continue
        truth = tex.weight[sel]
        best = max(
            (
                float(np.corrcoef(w[sel][:, j] / total[sel], truth)[0, 1])
                for j in range(w.shape[-1])
                if np.ptp(w[sel][:, j]) > 0
            ),
            default=float("nan"),
        )
        out[m["region"]] = best
    return {"blend_weight_correlation": out} if out else {}


def photo_comparison(capture, rig, models: dict, progress, out_dir: Path) -> dict:
    """ΔE2000 of each model (``{"calibrated": m, "uncalibrated": m}``) on the held-out views."""
    from ...plotting import pyplot, save_png
    from ...sim.runtime import mitsuba
    from . import model_render, resample, simulate
    from .stages import sim_rig, spectral_variant

    calib = capture.index["calibration"]
    views = [v for v in calib["views"] if v["holdout"]]
    d = rig["light"]["distance_mm"]
    white = colour_chart.white_xyz("D50") / (math.pi * d * d)
    per_view = []
    des: dict[str, list] = {k: [] for k in models}
    left_out = 0
    for view in views:
        cam = poses.camera_from_json(view["camera"])
        mi, _ = mitsuba(None, "spectral")
        truth = np.asarray(
            simulate.render_truth_xyz(
                sim_rig(rig),
                calib,
                view,
                spectral_variant(None),
                rig["validation"]["holdout_spp"],
                None,
                capture.rig_root,
            ),
            float,
        )
        first = next(iter(models.values()))
        geo = resample.geometry_scene(mi, first.vertices, first.faces)
        depth = resample.depth_map(geo, cam)
        clean = resample.edge_free(depth, resample.EDGE_TOL * geo.size_mm)
        bright = truth[..., 1] > 0.01 * white[1]
        use = bright & clean
        left_out += int((bright & ~clean).sum())
        rec = {"view": view["id"], "pixels": int(use.sum())}
        plt = pyplot()
        fig, ax = plt.subplots(1, len(models), figsize=(4 * len(models), 3.6))
        ax = np.atleast_1d(ax)
        for a, (label, model) in zip(ax, models.items(), strict=True):
            img = np.asarray(
                model_render.render_model(model, cam, view["light_mm"], 1.0, mi, spp=PHOTO_SPP)
            )
            de, _ = _lab_de(img[use], truth[use], white)
            des[label].append(de)
            rec[label] = float(de.mean()) if de.size else math.nan
            shown = np.full(truth.shape[:2], np.nan)
            shown[use] = de
            im = a.imshow(shown, vmin=0, vmax=50, cmap="inferno")
            a.set_title(f"ΔE2000, {label} ({view['id']})")
            a.set_axis_off()
            _write_exr(out_dir / f"model_{label}_{view['id']}.exr", img)
        fig.colorbar(im, ax=list(ax), shrink=0.8, label="ΔE2000 (0-50, as thesis fig. 5.3)")
        save_png(fig, out_dir / f"delta_e_{view['id']}.png")
        plt.close(fig)
        _write_exr(out_dir / f"truth_{view['id']}.exr", truth)
        per_view.append(rec)
    out = {
        "photo_pixels": int(sum(v["pixels"] for v in per_view)),
        "photo_pixels_left_out_edges": left_out,
        "photo_views": per_view,
        "photo_images": [f"delta_e_{v['view']}.png" for v in per_view],
    }
    for label in models:
        de = np.concatenate(des[label]) if des[label] else np.zeros(0)
        mean, below = _means(de)
        out[f"{label}_delta_e2000_vs_photo_mean"] = mean
        out[f"{label}_delta_e2000_vs_photo_mean_below_30"] = below
    return out


def _write_exr(path: Path, rgb: np.ndarray) -> None:
    from . import images

    images.write_exr(path, np.asarray(rgb, np.float32))


def validate_model(capture, model_dir: Path, progress) -> dict:
    from . import model_io, objects
    from .fitting import load_colour
    from .stages import chart_only

    rig = capture.rig
    root = capture.rig_root
    colour = load_colour(model_dir)
    chart = colour["chart_delta_e2000"]
    out: dict = {
        "colour_primary": colour["primary"],
        "chart_delta_e2000_mean": {k: v["mean"] for k, v in chart.items()},
        "chart_delta_e2000_max": {k: v["max"] for k, v in chart.items()},
        "chart_leave_one_out_delta_e2000_mean": {
            k: v["mean"] for k, v in colour["chart_leave_one_out_delta_e2000"].items()
        },
        "chart_white_Y": {k: v["white_Y"] for k, v in chart.items()},
    }
    if chart_only(rig):
        return out
    progress.update(0.05, "validation: reading the model")
    model = model_io.read_svbrdf_model(model_dir)
    comp_dir = model_dir / "comparison"
    comp_model = model_io.read_svbrdf_model(comp_dir)
    primary_unc = colour["primary"] == "uncalibrated"
    # the two fits of the same data, by what they are (the primary is the one at model/)
    labelled = {
        "calibrated": (comp_model, comp_dir) if primary_unc else (model, model_dir),
        "uncalibrated": (model, model_dir) if primary_unc else (comp_model, comp_dir),
    }
    mesh = objects.build_object(rig, root, segments=rig["object"]["segments"])
    tex = _Texels(model, model_dir, mesh)
    progress.update(0.15, "validation: the 45/0 spectrophotometer table (Table 5.1)")
    out.update(spectro_table(rig, root, model, mesh, tex))
    for label, (m, d) in labelled.items():
        table = spectro_table(rig, root, m, mesh, _Texels(m, d, mesh))
        if table:
            out[f"{label}_delta_e2000_vs_spectro"] = table["delta_e2000_vs_spectro"]
    progress.update(0.3, "validation: BRDF error over direction pairs")
    out.update(brdf_errors(rig, root, model, mesh, tex))
    out.update(blend_recovery(rig, model, mesh, tex))
    progress.update(0.5, "validation: held-out view against its colorimetric photograph")
    vdir = model_dir / "validation"
    vdir.mkdir(parents=True, exist_ok=True)
    photo = photo_comparison(capture, rig, {k: m for k, (m, _) in labelled.items()}, progress, vdir)
    prim = "uncalibrated" if primary_unc else "calibrated"
    photo["delta_e2000_vs_photo_mean"] = photo[f"{prim}_delta_e2000_vs_photo_mean"]
    photo["delta_e2000_vs_photo_mean_below_30"] = photo[
        f"{prim}_delta_e2000_vs_photo_mean_below_30"
    ]
    out.update(photo)
    try:
        from . import output

        progress.update(0.85, "validation: output for displays and print (§5.5)")
        first = out["photo_views"][0]["view"] if out.get("photo_views") else None
        if first is not None:
            img = images_read_exr(vdir / f"model_{prim}_{first}.exr")
            d = rig["light"]["distance_mm"]
            white_y = 1.0 / (math.pi * d * d)
            colour_info = load_colour(model_dir)["paths"].get("cheung2004_3x3", {})
            matrix = colour_info.get("matrix")
            out["output"] = output.write_output_figures(
                img / white_y,
                vdir,
                camera_rgb_to_xyz=None if matrix is None else np.asarray(matrix, float),
                mask=img[..., 1] / white_y > 0.01,  # the object's lit pixels
            )
    except ImportError:
        out["output"] = {"skipped": "output.py missing"}
    fv = model_dir / "fit_views.json"
    if fv.exists():
        import json

        out["fit_views"] = json.loads(fv.read_text())
    write_json(vdir / "summary.json", {k: v for k, v in out.items() if k != "fit_views"})
    return out


def images_read_exr(path: Path) -> np.ndarray:
    from . import images

    return np.asarray(images.read_image(path).pixels, float)
