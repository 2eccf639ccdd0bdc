"""Blender import of a translucency model (hierarchical BSSRDF), relit and rendered with Cycles.

One subprocess (``python test_blender_translucency.py phase WORK``) imports ``bpy`` with a
throwaway user folder, loads this repository as the package ``acquisition_lab``, then:

- builds the known-answer model of ``test_translucency_model.py`` (a dipole medium on a 642-vertex
  sphere, r = 15 mm) with ``synthetic_model`` and writes it with ``write_translucency_model``;
- imports it with ``build.import_translucency`` (structure: mesh, UV map "Atlas", the node group
  "Hierarchical BSSRDF", the float image, both materials);
- the Relight operator's image against ``relight.relight`` for the same (moved) light;
- live mode: two depsgraph updates → one timer (the second is skipped), the worker's image;
- the Principled SSS fit's residual;
- Cycles (CPU, 64², no denoiser, filter width 0.01): a probe pass (UV and N·V as emission) gives
  the engine's radiance per pixel (bilinear lookup of the relit texels × Schlick F_t, what
  ``relight.radiance`` gives); against it the emission material and the Principled SSS
  material, mean relative error over the lit pixels.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import math
import sys
import time
from pathlib import Path

from blender_helpers import ROOT, Checks, check, needs_bpy, phase_dirs, run_phase

PACKAGE = "acquisition_lab"
# Measured (bpy 5.0.1, 2 cores): see docs/translucency-blender.md. Each bound = measured value
# plus a margin for Cycles noise / Blender versions, stated beside it.
# Fit residual (energy-weighted rel. rms of the radial profile): measured 0.042 / 0.030 / 0.021
# (R/G/B); the bound leaves room for a different xatlas layout changing the impulse bins.
FIT_REL_RMS_BOUND = 0.055
# Emission material vs the engine's relight per pixel: measured mean 7.8e-5 (float32 image and
# Cycles' bilinear lookup vs ours); deterministic, so a tight bound: 1e-3.
EMISSION_MEAN_REL_BOUND = 1e-3
# Principled random-walk SSS vs the relit model: measured mean relative error 0.35 (R 0.30,
# G 0.34, B 0.41) over 1454 lit pixels, median SSS/model 1.18 — brighter on the lit side,
# dimmer beyond the terminator (docs/translucency-blender.md). 64 spp noise: a few %; bound
# 0.45 = measured + ~25 %.
SSS_MEAN_REL_BOUND = 0.45


if "pytest" in sys.modules:
    import pytest

    pytestmark = needs_bpy()

    @pytest.fixture(scope="module")
    def report(tmp_path_factory) -> dict:
        user, work = phase_dirs(tmp_path_factory, "blender_translucency")
        t0 = time.perf_counter()
        rep = run_phase(__file__, ["phase", str(work)], user, work / "phase.json", 300)
        print(f"translucency Blender phase: {time.perf_counter() - t0:.1f} s")
        return rep

    def test_import_structure(report):
        check(report, "import")

    def test_relight_operator_equals_engine_relight(report):
        d = check(report, "relight_operator")["detail"]
        assert d["max_rel_diff"] < 1e-5, d

    def test_live_mode_debounces(report):
        d = check(report, "live")["detail"]
        assert d["timers_after_two_updates"] == 1 and d["skipped"] >= 1, d
        assert d["max_rel_diff"] < 1e-5, d

    def test_sss_fit_residual(report):
        d = check(report, "sss_fit")["detail"]
        print(json.dumps(d, indent=1))
        assert max(d["rel_rms"]) < FIT_REL_RMS_BOUND, d

    def test_cycles_emission_and_sss_against_the_relit_model(report):
        d = check(report, "cycles")["detail"]
        print(json.dumps(d, indent=1))
        assert d["emission_mean_rel"] < EMISSION_MEAN_REL_BOUND, d
        assert d["sss_mean_rel"] < SSS_MEAN_REL_BOUND, d


def _load_package():
    spec = importlib.util.spec_from_file_location(
        PACKAGE, ROOT / "__init__.py", submodule_search_locations=[str(ROOT)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = module
    spec.loader.exec_module(module)
    return module


MEDIUM = ((0.25, 0.2, 0.15), (0.002, 0.004, 0.008), 1.3)


def phase(work: str) -> None:
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "tests"))
    import bpy
    import numpy as np
    import OpenEXR
    from mathutils import Matrix

    work_dir = Path(work)
    checks = Checks(work_dir / "phase.json")
    _load_package()
    build = importlib.import_module(f"{PACKAGE}.blender_addon.rigs.translucency.build")
    ops = importlib.import_module(f"{PACKAGE}.blender_addon.rigs.translucency.ops")
    bss = importlib.import_module(f"{PACKAGE}.engine.rigs.translucency.blender_sss")
    rl = importlib.import_module(f"{PACKAGE}.engine.rigs.translucency.relight")
    from engine.rigs.translucency.mesh_prep import icosphere, prepare_mesh
    from engine.rigs.translucency.model_io import write_translucency_model
    from engine.rigs.translucency.synthetic import _dipole_Rd, synthetic_model

    v, f = icosphere(15.0, 3)
    prep = prepare_mesh(v, f, target_vertices=10**6)
    model = synthetic_model(prep, lambda r: _dipole_Rd(r, *MEDIUM), eta=MEDIUM[2])
    model_dir = write_translucency_model(work_dir / "model", model)
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    scene = bpy.context.scene
    power, colour = 3.0, (1.0, 0.9, 0.8)
    ld = bpy.data.lights.new("pt", "POINT")
    ld.energy, ld.shadow_soft_size, ld.color = power, 0.0, colour
    if hasattr(ld, "use_soft_falloff"):
        ld.use_soft_falloff = False
    lo = bpy.data.objects.new("pt", ld)
    lo.location = (0.05, -0.06, 0.04)
    scene.collection.objects.link(lo)
    state = {}

    def engine_image(obj, loc_m):
        pos = np.asarray(loc_m, float) * 1000.0 - np.asarray(obj.location, float) * 1000.0
        inten = tuple(np.asarray(colour) * power / (4 * math.pi))
        b = rl.relight(model, [rl.PointLight(tuple(pos), inten)]).texel
        return bss.radiance_image(model, b)

    def image_of(obj):
        img = bpy.data.images[obj["acqlab_radiosity_image"]]
        px = np.empty(len(img.pixels), np.float32)
        img.pixels.foreach_get(px)
        return px.reshape(img.size[1], img.size[0], 4)

    def rel_diff(a, b):
        return float(np.abs(a - b).max() / np.abs(b).max())

    def do_import():
        t0 = time.perf_counter()
        obj = build.import_translucency(model_dir, bpy.context, name="sphere")
        state["obj"] = obj
        img = bpy.data.images[obj["acqlab_radiosity_image"]]
        mat = obj.data.materials[0]
        groups = [n.node_tree.name for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup"]
        names = json.loads(obj["acqlab_materials"])
        parts = {
            "polygons": len(obj.data.polygons) == len(prep.atlas.faces),
            "uv": obj.data.uv_layers.get("Atlas") is not None,
            "group": groups == ["Hierarchical BSSRDF"],
            "float": bool(img.is_float),
            "size": tuple(img.size) == (prep.atlas_px, prep.atlas_px),
            "non_color": img.colorspace_settings.name == "Non-Color",
            "sss": bpy.data.materials.get(names["PRINCIPLED_SSS"]) is not None,
            "relit": rel_diff(image_of(obj), engine_image(obj, lo.location)),
        }
        ok = all(v is True for k, v in parts.items() if k != "relit") and parts["relit"] < 1e-5
        return ok, {"seconds": time.perf_counter() - t0, "groups": groups, "materials": names,
                    "image": [img.name, list(img.size)], "parts": parts}  # fmt: skip

    if not checks.step("import", do_import):
        return
    obj = state["obj"]

    def relight_operator():
        for cls in ops.CLASSES:
            bpy.utils.register_class(cls)
        lo.location = (-0.03, -0.07, 0.05)
        bpy.context.view_layer.update()
        t0 = time.perf_counter()
        res = bpy.ops.acqlab.translucency_relight()
        d = rel_diff(image_of(obj), engine_image(obj, lo.location))
        return res == {"FINISHED"} and d < 1e-5, {
            "max_rel_diff": d, "seconds": time.perf_counter() - t0,
        }  # fmt: skip

    checks.step("relight_operator", relight_operator)

    def live():
        class Upd:
            def __init__(self, idb):
                self.id = idb

        class Dg:
            updates = [Upd(lo)]

        ops.enable_live()
        lo.location = (0.06, 0.02, 0.03)
        bpy.context.view_layer.update()
        ops.on_depsgraph_update(scene, Dg())
        ops.on_depsgraph_update(scene, Dg())
        n_timers = int(bpy.app.timers.is_registered(ops._fire))
        skipped = ops.LiveState.skipped
        # background mode has no event loop: run the timers by hand
        bpy.app.timers.unregister(ops._fire)
        ops._fire()
        ops.LiveState.thread.join(30)
        bpy.app.timers.unregister(ops._poll)
        ops._poll()  # writes the image; dirty → schedules once more
        again = bpy.app.timers.is_registered(ops._fire)
        ops.disable_live()
        d = rel_diff(image_of(obj), engine_image(obj, lo.location))
        return n_timers == 1 and d < 1e-5, {
            "timers_after_two_updates": n_timers, "skipped": skipped, "max_rel_diff": d,
            "rescheduled_after_dirty": bool(again), "handler_removed": not ops.is_live(),
        }  # fmt: skip

    checks.step("live", live)

    def sss_fit():
        fit = json.loads(obj["acqlab_sss_fit"])
        return True, fit

    checks.step("sss_fit", sss_fit)

    def cycles():
        scene.render.engine = "CYCLES"
        cy = scene.cycles
        cy.device, cy.use_adaptive_sampling, cy.use_denoising = "CPU", False, False
        cy.seed, cy.filter_width, cy.light_sampling_threshold = 1, 0.01, 0.0
        n = 64
        scene.render.resolution_x = scene.render.resolution_y = n
        scene.render.resolution_percentage = 100
        scene.render.film_transparent = True
        vs = scene.view_settings
        vs.view_transform, vs.look, vs.exposure, vs.gamma = "Standard", "None", 0.0, 1.0
        scene.render.image_settings.file_format = "OPEN_EXR"
        scene.render.image_settings.color_depth = "32"
        world = bpy.data.worlds.new("black")
        scene.world = world
        if world.node_tree is None:
            world.use_nodes = True
        world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
        cd = bpy.data.cameras.new("cam")
        cd.sensor_fit, cd.angle = "HORIZONTAL", math.radians(20.0)
        co = bpy.data.objects.new("cam", cd)
        eye = np.array([0.0, -0.12, 0.02])
        fwd = -eye / np.linalg.norm(eye)
        right = np.cross(fwd, [0, 0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, -fwd, eye
        co.matrix_world = Matrix(m.tolist())
        scene.collection.objects.link(co)
        scene.camera = co
        lo.location = (0.05, -0.06, 0.04)
        bpy.context.view_layer.update()
        bpy.ops.acqlab.translucency_relight()

        def render(tag, spp, bounces):
            cy.samples = spp
            cy.max_bounces = cy.diffuse_bounces = bounces
            cy.glossy_bounces = cy.transmission_bounces = 0
            path = work_dir / f"{tag}.exr"
            scene.render.filepath = str(path)
            t0 = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            with OpenEXR.File(str(path)) as fh:
                ch = fh.channels()
                px = np.asarray(ch["RGBA"].pixels, float)
            return px[::-1], time.perf_counter() - t0  # top row first

        names = json.loads(obj["acqlab_materials"])
        mat = bpy.data.materials[names["MODEL"]]
        grp = next(nd for nd in mat.node_tree.nodes if nd.bl_idname == "ShaderNodeGroup")
        grp.inputs["Specular"].default_value = 0.0  # emission only for the comparison
        # probe: UV and N·V as emission
        probe = bpy.data.materials.new("probe")
        if probe.node_tree is None:
            probe.use_nodes = True
        nt = probe.node_tree
        nt.nodes.clear()
        uvn = nt.nodes.new("ShaderNodeUVMap")
        uvn.uv_map = "Atlas"
        sep = nt.nodes.new("ShaderNodeSeparateXYZ")
        lw = nt.nodes.new("ShaderNodeLayerWeight")
        lw.inputs["Blend"].default_value = 0.5
        inv = nt.nodes.new("ShaderNodeMath")
        inv.operation = "SUBTRACT"
        inv.inputs[0].default_value = 1.0
        comb = nt.nodes.new("ShaderNodeCombineColor")
        em = nt.nodes.new("ShaderNodeEmission")
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(uvn.outputs["UV"], sep.inputs[0])
        nt.links.new(sep.outputs[0], comb.inputs[0])
        nt.links.new(sep.outputs[1], comb.inputs[1])
        nt.links.new(lw.outputs["Facing"], inv.inputs[1])
        nt.links.new(inv.outputs[0], comb.inputs[2])
        nt.links.new(comb.outputs[0], em.inputs["Color"])
        nt.links.new(em.outputs[0], out.inputs["Surface"])
        obj.data.materials[0] = probe
        pr, _ = render("probe", 1, 0)
        build.set_output(obj, "MODEL")
        emis, t_em = render("emission", 4, 0)
        build.set_output(obj, "PRINCIPLED_SSS")
        sss_mat = obj.data.materials[0]
        pb = next(
            nd for nd in sss_mat.node_tree.nodes if nd.bl_idname == "ShaderNodeBsdfPrincipled"
        )
        pb.inputs["Specular IOR Level"].default_value = 0.0  # no highlight in the comparison
        sss, t_sss = render("sss", 64, 4)
        # engine radiance per pixel: bilinear lookup of L0 at the pixel's UV × Schlick F_t
        img = engine_image(obj, lo.location)  # Blender order: row 0 = bottom
        na = img.shape[0]
        alpha = pr[..., 3]
        surf = alpha > 0.999
        core = surf.copy()
        core[1:-1, 1:-1] &= surf[:-2, 1:-1] & surf[2:, 1:-1] & surf[1:-1, :-2] & surf[1:-1, 2:]
        core[[0, -1]] = False
        core[:, [0, -1]] = False
        x = pr[..., 0] * na - 0.5
        y = pr[..., 1] * na - 0.5
        x0 = np.clip(np.floor(x).astype(int), 0, na - 2)
        y0 = np.clip(np.floor(y).astype(int), 0, na - 2)
        fx = np.clip(x - x0, 0, 1)[..., None]
        fy = np.clip(y - y0, 0, 1)[..., None]
        rgb = img[..., :3]
        l0 = (
            rgb[y0, x0] * (1 - fx) * (1 - fy) + rgb[y0, x0 + 1] * fx * (1 - fy)
            + rgb[y0 + 1, x0] * (1 - fx) * fy + rgb[y0 + 1, x0 + 1] * fx * fy
        )  # fmt: skip
        ref = l0 * bss.schlick_fresnel_transmittance(pr[..., 2], model.eta)[..., None]
        lum = ref.mean(axis=2)
        lit = core & (lum > 0.05 * lum[core].max())

        def mean_rel(a):
            r = np.abs(a[..., :3][lit] - ref[lit]) / ref[lit]
            return float(r.mean()), r.mean(axis=0).tolist()

        e_all, e_ch = mean_rel(emis)
        s_all, s_ch = mean_rel(sss)
        ratio = float(np.median(sss[..., :3][lit].sum(1) / ref[lit].sum(1)))
        np.save(work_dir / "ref.npy", ref)
        return True, {
            "pixels_lit": int(lit.sum()), "pixels_surface": int(core.sum()),
            "emission_mean_rel": e_all, "emission_mean_rel_rgb": e_ch,
            "sss_mean_rel": s_all, "sss_mean_rel_rgb": s_ch, "sss_over_model_median": ratio,
            "render_s": {"emission_4spp": t_em, "sss_64spp": t_sss},
        }  # fmt: skip

    checks.step("cycles", cycles)


if __name__ == "__main__" and len(sys.argv) > 2 and sys.argv[1] == "phase":
    phase(sys.argv[2])
