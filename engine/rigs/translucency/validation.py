"""Validation of the translucency rig: the model relit under lights the capture never used,
against the path-traced truth of the object itself (docs/translucency.md, "Validation").

Two held-out lights, each a distant light of irradiance ``IRRADIANCE`` (W/mm² normal to it):

- ``shadow_edge`` (fig. 7.14): a slide projector throwing a sharp shadow edge across the object
  — a directional light whose beam is cut by a half plane (the edge at ``shadow_edge_offset_mm``
  from the centre, at ``shadow_edge_angle_deg`` in the projector's image);
- ``back_light`` (fig. 7.13): a light from behind (``back_azimuth_deg``, ``back_elevation_deg``).

The irradiance is defined per vertex (cosine at the vertex normal, shadows by a ray cast to the
light, the slide's mask), linear over each face (the hat basis): the truth
(:func:`.transport.response_to_irradiance`, which applies the dielectric Fresnel entry itself)
and every model get that same field — the models as entering irradiance at their texels, the
vertex field interpolated and multiplied by the fit's ``F_t``. The truth runs twice with
independent seeds: their mean is the truth, half their difference its noise
(``truth_noise_rel_rms``). Figures per light: ``relit_rel_rms`` (the measured model),
``dipole_rel_rms`` (the best-fit homogeneous dipole of :mod:`.baseline` through the synthetic
path, §7.3), ``global_only_rel_rms`` (the model's global term alone), each
``sqrt(Σ (B − B_truth)² / Σ B_truth²)`` over every vertex and channel; the same over the vertices
the light does not reach directly (``*_unlit``: light that came through the volume); the power
ratios per channel. On homogeneous media also the dipole of the *true* medium and the
simulator against Mitsuba's ``volpath`` (index-matched slab of the same medium,
:mod:`.checks`): ``simulator_vs_volpath_rel_rms``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ...errors import BadInput

IRRADIANCE = 1e-3  # W/mm² (1 kW/m²); every figure is relative
RNG_TRUTH = 7711
RNG_VOLPATH = 7712
LIGHTS = ("shadow_edge", "back_light")
VOLPATH_CONE_DEG = 20.0


def _rel_rms(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    if mask is not None:
        a, b = a[mask], b[mask]
    den = float((b**2).sum())
    return float(np.sqrt(((a - b) ** 2).sum() / den)) if den > 0 else 0.0


def direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Unit vector towards a light at ``azimuth`` (from +x about +z) and ``elevation``."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def light_fields(geo, vt: dict) -> dict[str, dict]:
    """Per held-out light: its direction (towards the light), per-vertex irradiance (V, 3)
    outside the surface, and the vertices it reaches directly."""
    from ...sim.meshes import cast_rays

    v, n = geo.vertices, geo.vertex_normals
    diag = float(np.linalg.norm(v.max(0) - v.min(0)))
    out = {}
    for name in LIGHTS:
        if name == "shadow_edge":
            ld = direction(vt["shadow_azimuth_deg"], vt["shadow_elevation_deg"])
        else:
            ld = direction(vt["back_azimuth_deg"], vt["back_elevation_deg"])
        cos = n @ ld
        o = v + 1e-3 * diag * n
        t, _ = cast_rays(geo.mi, geo.scene, o, np.broadcast_to(ld, v.shape))
        lit = (cos > 0) & ~np.isfinite(t)
        desc = {"direction": ld.round(6).tolist()}
        if name == "shadow_edge":
            up = np.array([0.0, 0.0, 1.0]) if abs(ld[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
            u = np.cross(up, ld)
            u /= np.linalg.norm(u)
            w = np.cross(ld, u)
            a = math.radians(vt["shadow_edge_angle_deg"])
            m = math.cos(a) * w + math.sin(a) * u  # normal of the edge line in the slide
            lit &= v @ m >= vt["shadow_edge_offset_mm"]
            desc["edge_normal"] = m.round(6).tolist()
            desc["edge_offset_mm"] = vt["shadow_edge_offset_mm"]
        e = IRRADIANCE * np.where(lit, np.clip(cos, 0.0, None), 0.0)
        out[name] = {
            "direction": ld,
            "irradiance": np.repeat(e[:, None], 3, axis=1),
            "lit": lit,
            "describe": desc,
        }
    return out


def entering_map(prep, e_vertex: np.ndarray, ld: np.ndarray, eta: float, fresnel: str):
    """(Ne, 3) entering irradiance at the model's texels: the vertex field interpolated over
    the face under each texel, times ``F_t`` at the texel's normal."""
    from .capture import exit_transmittance

    e = np.einsum("na,nac->nc", prep.ext_bary, e_vertex[prep.ext_vertices])
    cos = prep.ext_normal @ ld
    return e * exit_transmittance(cos, eta, fresnel)[:, None]


def dipole_rd(sigma_s_prime, sigma_a, eta: float):
    from .dipole import dipole_Rd

    sp, sa = np.asarray(sigma_s_prime, float), np.asarray(sigma_a, float)
    return lambda r: dipole_Rd(np.asarray(r, float)[..., None], sp, sa, eta)


def _sigma_tr(sigma_s_prime, sigma_a) -> np.ndarray:
    """The effective transport coefficient √(3 σa σ′t) (mm⁻¹): the dipole's far-field decay."""
    sp, sa = np.asarray(sigma_s_prime, float), np.asarray(sigma_a, float)
    return np.sqrt(3.0 * sa * (sa + sp))


def volpath_check(medium, vt: dict, seed: int, variant: str | None = None) -> dict:
    """The simulator against Mitsuba's ``volpath`` (:mod:`.checks`): radiance straight up from
    an index-matched slab of the medium under unit irradiance, per channel."""
    from . import checks
    from .media import HomogeneousMedium
    from .transport import impulse_response_detailed

    sp = np.asarray(medium.sigma_s_prime_per_mm, float)
    sa = np.asarray(medium.sigma_a_per_mm, float)
    st = sp + sa
    sigma_tr = np.sqrt(3.0 * sa * st)
    half_l = float(np.clip(6.0 / sigma_tr.min(), 10.0, 300.0))
    half = (half_l, half_l, half_l)
    rng = np.random.default_rng([seed, RNG_VOLPATH])
    vol, sim = [], []
    for c in range(3):
        vol.append(
            checks.volpath_normal_radiance(
                float(st[c]), float(sp[c] / st[c]), half, spp=vt["volpath_spp"], res=8,
                seed=int(rng.integers(2**31 - 1)),
            )
        )  # fmt: skip
    matched = HomogeneousMedium(tuple(sp), tuple(sa), 1.0, "index-matched")
    r = impulse_response_detailed(
        checks.box_mesh(half), matched, (0.0, 0.0, half_l), (0.0, 0.0, -1.0),
        vt["volpath_paths"], int(rng.integers(2**31 - 1)), variant=variant,
    )  # fmt: skip
    for c in range(3):
        sim.append(checks.normal_radiance_per_irradiance(r, c, VOLPATH_CONE_DEG))
    lv = np.array([x for x, _ in vol])
    sv = np.array([s for _, s in vol])
    lo = np.array([x for x, _ in sim])
    so = np.array([s for _, s in sim])
    return {
        "rel_rms": float(np.sqrt(((lo - lv) ** 2).sum() / (lv**2).sum())),
        "volpath": lv.tolist(),
        "volpath_stderr": sv.tolist(),
        "simulator": lo.tolist(),
        "simulator_stderr": so.tolist(),
        "max_z": float(np.max(np.abs(lo - lv) / np.hypot(sv, so))),
        "slab_half_mm": half_l,
        "cone_deg": VOLPATH_CONE_DEG,
    }


def validate_model(capture, model_dir: Path, progress) -> dict:
    from . import relight, synthetic, transport
    from .fitting import FIT_FILE
    from .model_io import read_translucency_model
    from .stages import SIMULATED_TRUTH, is_homogeneous, setup

    calib = capture.index["calibration"]
    if SIMULATED_TRUTH not in calib:
        raise BadInput(
            f"{capture.root}: the capture carries no simulated truth (calibration."
            f"{SIMULATED_TRUTH}): a lab capture has no path-traced truth to validate against"
        )
    fit_path = Path(model_dir) / FIT_FILE
    try:
        fitinfo = json.loads(fit_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BadInput(f"{fit_path}: missing: {model_dir} was not fitted by this rig") from None
    rig = capture.rig
    vt, fp = fitinfo["validation"], fitinfo["fit"]
    s = setup(rig, capture.rig_root)
    model = read_translucency_model(model_dir)
    prep = model.prep
    if prep.vertices.shape != s.vertices.shape or not np.allclose(prep.vertices, s.vertices):
        raise BadInput(f"{model_dir}: the model's mesh is not the capture's object")
    eta = float(fitinfo["summary"]["eta"])
    progress.update(0.02, "best-fit dipole model (synthetic path)")
    dfit = fitinfo["dipole_fit"]
    rd = dipole_rd(dfit["sigma_s_prime_per_mm"], dfit["sigma_a_per_mm"], eta)
    dip_model = synthetic.synthetic_model(prep, rd, eta=eta, dual_method=model.dual_method)
    homogeneous = is_homogeneous(rig)
    true_model = None
    if homogeneous:
        b = s.base
        true_model = synthetic.synthetic_model(
            prep,
            dipole_rd(b.sigma_s_prime_per_mm, b.sigma_a_per_mm, b.eta),
            eta=eta,
            dual_method=model.dual_method,
        )
    fields = light_fields(s.geo, vt)
    keys = (
        "relit_rel_rms", "dipole_rel_rms", "global_only_rel_rms", "truth_noise_rel_rms",
        "relit_rel_rms_unlit", "dipole_rel_rms_unlit", "relit_power_ratio",
        "dipole_power_ratio",
    )  # fmt: skip
    out: dict = {k: {} for k in keys}
    if homogeneous:
        out["dipole_true_medium_rel_rms"] = {}
    radiosity: dict[str, dict[str, np.ndarray]] = {}
    for li, name in enumerate(LIGHTS):
        progress.check()
        lf = fields[name]
        runs = []
        for run in range(2):
            progress.update(
                0.1 + 0.35 * (2 * li + run) / 4, f"{name}: path-traced truth {run + 1}/2"
            )
            seed = int(np.random.default_rng([rig["seed"], RNG_TRUTH, li, run]).integers(2**31 - 1))
            runs.append(
                transport.response_to_irradiance(
                    s.tmesh, s.medium, lf["irradiance"], vt["truth_paths"], seed,
                    direction=-lf["direction"], cancelled=lambda: progress.cancelled,
                )
            )  # fmt: skip
        truth = 0.5 * (runs[0] + runs[1])
        emap = entering_map(prep, lf["irradiance"], lf["direction"], eta, fp["fresnel"])
        r = relight.relight(model, emap)
        relit = r.vertex
        glob = r.global_[model.plan.vertex_texel]
        dip = relight.relight(dip_model, emap).vertex
        unlit = ~lf["lit"]
        out["relit_rel_rms"][name] = _rel_rms(relit, truth)
        out["dipole_rel_rms"][name] = _rel_rms(dip, truth)
        out["global_only_rel_rms"][name] = _rel_rms(glob, truth)
        out["truth_noise_rel_rms"][name] = 0.5 * _rel_rms(runs[0], runs[1])
        out["relit_rel_rms_unlit"][name] = _rel_rms(relit, truth, unlit)
        out["dipole_rel_rms_unlit"][name] = _rel_rms(dip, truth, unlit)
        tp = truth.sum(axis=0)
        out["relit_power_ratio"][name] = (relit.sum(axis=0) / tp).round(6).tolist()
        out["dipole_power_ratio"][name] = (dip.sum(axis=0) / tp).round(6).tolist()
        radiosity[name] = {"truth": truth, "model": relit, "dipole": dip}
        if true_model is not None:
            tdip = relight.relight(true_model, emap).vertex
            out["dipole_true_medium_rel_rms"][name] = _rel_rms(tdip, truth)
    summary = fitinfo["summary"]
    out.update(
        lights={n: fields[n]["describe"] for n in LIGHTS},
        lit_vertices={n: int(fields[n]["lit"].sum()) for n in LIGHTS},
        truth_paths=vt["truth_paths"],
        irradiance_w_per_mm2=IRRADIANCE,
        homogeneous=homogeneous,
        dipole_fit={
            "sigma_s_prime_per_mm": dfit["sigma_s_prime_per_mm"],
            "sigma_a_per_mm": dfit["sigma_a_per_mm"],
            "eta": eta,
            "log_rms": dfit["log_rms"],
        },
        true_medium={
            "sigma_s_prime_per_mm": list(s.base.sigma_s_prime_per_mm),
            "sigma_a_per_mm": list(s.base.sigma_a_per_mm),
            "eta": s.base.eta,
        },
        vertices=summary["vertices"],
        vertices_unseen=summary["vertices_unseen"],
        vertices_unseen_fraction=summary["vertices_unseen"] / max(summary["vertices"], 1),
        measured_fraction=summary["measured_fraction"],
        spots=summary["spots"],
        spots_found=summary["spots_found"],
        spot_offset_median_mm=summary["spot_offset_median_mm"],
    )
    if homogeneous:
        fit_tr = _sigma_tr(dfit["sigma_s_prime_per_mm"], dfit["sigma_a_per_mm"])
        true_tr = _sigma_tr(s.base.sigma_s_prime_per_mm, s.base.sigma_a_per_mm)
        out["dipole_fit_sigma_tr_rel_error"] = (fit_tr / true_tr - 1.0).round(6).tolist()
        progress.update(0.85, "simulator vs Mitsuba volpath (index-matched slab)")
        check = volpath_check(s.base, vt, rig["seed"])
        out["simulator_vs_volpath_rel_rms"] = check["rel_rms"]
        out["simulator_vs_volpath"] = check
    progress.update(0.95, "difference images")
    from .reporting import difference_images

    out["images"] = difference_images(s, calib, radiosity, fields, vt, Path(model_dir))
    progress.update(1.0, "validated")
    return out
