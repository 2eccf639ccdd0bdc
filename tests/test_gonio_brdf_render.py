"""materials.py and simulate.py through Mitsuba: the Lafortune plugin, the truth, the renders.

Mitsuba's variant is process-wide, so each variant runs in its own subprocess (this file is
also that subprocess's script: ``python test_gonio_brdf_render.py rgb|spectral``) and prints
its measurements as JSON; the tests check them.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
GREY = {
    "name": "grey",
    "gloss_model": "lafortune",
    "kd": [0.4, 0.4, 0.4],
    "lobes": [{"cx": [-0.9] * 3, "cy": [-0.9] * 3, "cz": [0.9] * 3, "n": [12.0] * 3}],
}


def _dirs(rng, n):
    v = rng.normal(size=(n, 3))
    v[:, 2] = np.abs(v[:, 2]) + 0.05
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _rgb_side() -> dict:
    from engine.rigs.gonio_brdf import lafortune, materials
    from engine.sim.runtime import mitsuba

    mi, dr = mitsuba("llvm_ad_rgb")
    materials.register_plugins(mi)
    materials.register_plugins(mi)  # idempotent
    mat = {"name": "blue", "gloss_model": "lafortune", **lafortune.PBRT_V1_BLUEPAINT}
    bsdf = mi.load_dict(materials.mitsuba_bsdf(mat))
    rng = np.random.default_rng(1)
    wi, wo = _dirs(rng, 2000), _dirs(rng, 2000)
    wo[:100, 2] *= -1  # below the surface: 0
    si = dr.zeros(mi.SurfaceInteraction3f, len(wi))
    si.wi = mi.Vector3f(*[mi.Float(wi[:, k].astype(np.float32)) for k in range(3)])
    v = bsdf.eval(mi.BSDFContext(), si, mi.Vector3f(*[mi.Float(wo[:, k]) for k in range(3)]))
    got = np.stack([np.array(v[k]) for k in range(3)], axis=1)
    ref = lafortune.evaluate(lafortune.LafortuneModel.from_table(mat), wi, wo) * np.maximum(
        wo[:, 2:3], 0
    )
    # sample(): value = eval/pdf and pdf matches pdf()
    s2 = mi.Point2f(mi.Float(rng.random(2000)), mi.Float(rng.random(2000)))
    bs, w = bsdf.sample(mi.BSDFContext(), si, mi.Float(0.5), s2)
    e, p = bsdf.eval_pdf(mi.BSDFContext(), si, bs.wo)
    ws = np.stack([np.array(w[k]) for k in range(3)], 1)
    es = np.stack([np.array(e[k]) for k in range(3)], 1) / np.maximum(np.array(p)[:, None], 1e-30)
    return {
        "max_rel": float(np.max(np.abs(got - ref) / np.maximum(np.abs(ref), 1e-3))),
        "below_zero": float(np.abs(got[:100]).max()),
        "sample_rel": float(np.max(np.abs(ws - es) / np.maximum(es, 1e-3))),
        "pdf_rel": float(np.max(np.abs(np.array(bs.pdf) - np.array(p)) / np.array(p))),
    }


def _spectral_side() -> dict:
    import time

    from engine.camera import look_at_camera
    from engine.rigs.gonio_brdf import colour_chart, lafortune, materials, simulate, spectra

    out: dict = {}
    mi, dr = materials.spectral_mitsuba("llvm_ad_spectral")
    out["variant"] = mi.variant()
    rng = np.random.default_rng(2)
    wi, wo = _dirs(rng, 64), _dirs(rng, 64)
    blue = {"name": "blue", "gloss_model": "lafortune", **lafortune.PBRT_V1_BLUEPAINT}
    for key, mat in (("grey", GREY), ("blue", blue)):
        f = materials.spectral_brdf(mat, None, wi, wo)
        ref = materials.lafortune_spectral_numpy(mat, wi, wo)
        out[f"plugin_{key}_rel"] = float(np.max(np.abs(f / ref - 1)))
    # grey: the spectral plugin equals lafortune.evaluate (flat in λ)
    g = materials.spectral_brdf(GREY, None, wi, wo)
    ge = lafortune.evaluate(lafortune.LafortuneModel.from_table(GREY), wi, wo)[:, 0]
    out["grey_vs_evaluate_rel"] = float(np.max(np.abs(g / ge[:, None] - 1)))
    # the srgb texture equals spectra.srgb_to_spectrum
    tex = mi.load_dict({"type": "srgb", "color": [0.7, 0.3, 0.1]})
    si = dr.zeros(mi.SurfaceInteraction3f, 1)
    wl = spectra.WAVELENGTHS_NM[:68].reshape(-1, 4)
    vals = []
    for row in wl:
        si.wavelengths = mi.Spectrum(*[float(x) for x in row])
        vals += [float(np.array(tex.eval(si)[k])[0]) for k in range(4)]
    out["srgb_rel"] = float(
        np.max(np.abs(np.array(vals) / spectra.srgb_to_spectrum([0.7, 0.3, 0.1])[:68] - 1))
    )
    # Lambertian truth: XYZ_D50(ρ)/π
    lamb = {"name": "l", "gloss_model": "lafortune", "kd": [0.8, 0.5, 0.2], "lobes": []}
    xyz = materials.true_brdf_xyz(lamb, None, wi[:8], wo[:8])
    rho = spectra.srgb_to_spectrum([0.8, 0.5, 0.2])
    ref = spectra.integrate(rho, spectra.d50(), spectra.cmfs()) / math.pi
    out["lambert_rel"] = float(np.max(np.abs(xyz / ref - 1)))
    # reciprocity of the truth
    rp = {"name": "r", "gloss_model": "roughplastic", "reflectance": "colourchecker:red",
          "roughness": 0.2}  # fmt: skip
    rec = []
    for mat in (blue, rp):
        a = materials.true_brdf_xyz(mat, None, wi, wo)
        b = materials.true_brdf_xyz(mat, None, wo, wi)
        rec.append(float(np.max(np.abs(a - b) / np.maximum(np.abs(a), 1e-6))))
    out["reciprocity_rel"] = rec
    s45 = materials.spectro_45_0(lamb, None)
    out["spectro_rel"] = float(np.max(np.abs(s45 / rho - 1)))
    # blend: weight 0 / 1 gives the two materials
    bl = {**lamb, "second": {"gloss_model": "roughplastic", "reflectance": "colourchecker:green"}}
    b0 = materials.spectral_brdf(bl, None, wi[:4], wo[:4], weight=0.0)
    b1 = materials.spectral_brdf(bl, None, wi[:4], wo[:4], weight=1.0)
    g1 = materials.spectral_brdf(bl["second"] | {"name": "x"}, None, wi[:4], wo[:4])
    out["blend_err"] = float(
        max(np.abs(b0 - materials.spectral_brdf(lamb, None, wi[:4], wo[:4])).max(),
            np.abs(b1 - g1).max())
    )  # fmt: skip

    # render_view of a Lambertian plane lit from the camera (head-on), per-pixel closed form
    d = 400.0
    cam = look_at_camera([0, 0, d], [0, 0, 0], [0, -1, 0], 32, 32, 160.0)
    view = {"id": "t", "camera": cam.to_json(), "light_mm": [0.0, 0.0, d], "seed": 1}
    rig = {"materials": [{"region": "plane", **lamb}], "camera": {}, "light": {}}
    calib = {"camera": {"sensitivities": "Nikon 5100 (NPL)"},
             "light": {"spd": "hmi", "intensity_scale": 1e5}}  # fmt: skip
    plane = simulate.plane_object(200.0)
    origin, dirs = cam.rays()
    t = -origin[2] / dirs[..., 2]
    hit = origin + t[..., None] * dirs
    r2 = np.sum((hit - [0, 0, d]) ** 2, -1)
    geom = 1e5 * (d / np.sqrt(r2)) / r2 / math.pi  # I cosθ / r² / π
    sens = spectra.camera_sensitivities("Nikon 5100 (NPL)")
    white_c = spectra.integrate(rho, spectra.light_spd("hmi"), sens)
    t0 = time.time()
    img = simulate.render_view(rig, calib, view, None, 64, None, obj=plane)
    out["plane_render_s"] = time.time() - t0
    ratio = img / (geom[..., None] * white_c)
    out["plane_ratio_mean"] = ratio.reshape(-1, 3).mean(0).tolist()
    out["plane_ratio_se"] = (ratio.reshape(-1, 3).std(0) / math.sqrt(ratio[..., 0].size)).tolist()
    # truth: a white plane (kd = 1) gives Y = I cosθ/(π r²)
    white = {"materials": [{"region": "plane", **lamb, "kd": [1.0, 1.0, 1.0]}]}
    xyz_img = simulate.render_truth_xyz(white, calib, view, None, 64, None, obj=plane)
    yr = xyz_img[..., 1] / geom
    out["truth_Y_ratio"] = [float(yr.mean()), float(yr.std() / math.sqrt(yr.size))]
    # the chart: each patch's camera RGB (÷ the geometry factor at its centre) vs the spectra
    ccam = look_at_camera([0, -100, 600], [0, 0, 0], [0, -1, 0], 96, 64, 200.0)
    layout = simulate.chart_layout({}, ccam, [0, -150, 650])
    chart_calib = {**calib, "chart": layout}
    t0 = time.time()
    cimg = simulate.render_chart({}, chart_calib, None, int(os.environ.get("CHART_SPP", "32")))
    out["chart_render_s"] = time.time() - t0
    refl = simulate.chart_reflectances()
    expected = spectra.integrate(refl[:, None, :], spectra.light_spd("hmi"), sens)
    light = np.asarray(layout["light_mm"])
    n = np.asarray(layout["normal"])
    got = []
    for r0, r1, c0, c1 in layout["patch_boxes_px"]:
        # per pixel: the hit point of its ray on the chart's plane and its geometry factor
        rows, cols = np.mgrid[r0:r1, c0:c1]
        o, dd = ccam.rays(np.stack([cols + 0.5, rows + 0.5], -1))
        tt = ((np.asarray(layout["centre_mm"]) - o) @ n) / (dd @ n)
        p = o + tt[..., None] * dd
        lv = light - p
        rr = np.sum(lv**2, -1)
        gf = 1e5 * (lv @ n) / np.sqrt(rr) / rr / math.pi
        got.append((cimg[r0:r1, c0:c1] / gf[..., None]).reshape(-1, 3).mean(0))
    got = np.array(got)
    # error relative to the white patch's value per channel: the dark channels (a red patch's
    # blue) carry the wavelength-sampling noise of the bright ones at a few % of their value
    out["chart_rel"] = float(np.max(np.abs(got - expected) / expected[18]))
    cr = colour_chart.camera_rgb(colour_chart.illuminant_sd(_hmi_sd()), "Nikon 5100 (NPL)")
    norm = got / got[18, 1]  # white patch green = 1 (camera_rgb's scale is the perfect diffuser)
    out["chart_vs_camera_rgb_rel"] = float(
        np.max(np.abs(norm - cr / cr[18, 1]) / (cr[18] / cr[18, 1]))
    )
    out["box_pixels_min"] = int(
        min((b[1] - b[0]) * (b[3] - b[2]) for b in layout["patch_boxes_px"])
    )
    return out


def _hmi_sd():
    import colour

    from engine.rigs.gonio_brdf import spectra

    xy = colour.temperature.CCT_to_xy_CIE_D(spectra.HMI_CCT_K)
    return colour.sd_CIE_illuminant_D_series(xy)


def _run(side: str) -> dict:
    proc = subprocess.run(
        [sys.executable, __file__, side],
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def rgb():
    return _run("rgb")


@pytest.fixture(scope="module")
def spectral():
    return _run("spectral")


def test_plugin_in_rgb_equals_lafortune_evaluate(rgb):
    assert rgb["max_rel"] < 1e-4, rgb  # float32 vs float64
    assert rgb["below_zero"] == 0.0
    assert rgb["sample_rel"] < 1e-4 and rgb["pdf_rel"] < 1e-5


def test_plugin_in_spectral_equals_numpy(spectral):
    assert spectral["variant"] == "llvm_ad_spectral"
    assert spectral["plugin_grey_rel"] < 1e-4 and spectral["plugin_blue_rel"] < 1e-4
    assert spectral["grey_vs_evaluate_rel"] < 1e-4
    assert spectral["srgb_rel"] < 1e-5


def test_truth(spectral):
    assert spectral["lambert_rel"] < 1e-5
    assert max(spectral["reciprocity_rel"]) < 1e-4
    assert spectral["spectro_rel"] < 1e-5
    assert spectral["blend_err"] < 1e-7


def test_render_view_plane_closed_form(spectral):
    m, se = np.array(spectral["plane_ratio_mean"]), np.array(spectral["plane_ratio_se"])
    assert np.all(np.abs(m - 1) < 4 * se + 2e-3), (m, se)


def test_render_truth_white_plane(spectral):
    m, se = spectral["truth_Y_ratio"]
    assert abs(m - 1) < 4 * se + 2e-3, (m, se)


def test_chart_patches(spectral):
    assert spectral["box_pixels_min"] >= 4
    # measured (32 spp): 0.0095 and 0.0106, largest on the red and yellow patches; at 256 spp
    # the red patch still differs by 1.3 % of its own value: not yet explained (see report)
    assert spectral["chart_rel"] < 0.015, spectral["chart_rel"]
    assert spectral["chart_vs_camera_rgb_rel"] < 0.015, spectral["chart_vs_camera_rgb_rel"]


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    print(json.dumps(_rgb_side() if sys.argv[1] == "rgb" else _spectral_side()))
