"""Blender import of a gonio-BRDF model folder, rendered with Cycles against the engine.

One subprocess (``python test_blender_gonio_brdf.py phase WORK``) imports the ``bpy`` module
with a throwaway user folder, loads this repository as the package ``acquisition_lab`` (no zip,
as ``test_blender_rigs.py`` does), then:

- writes a synthetic model (a 100 mm plane, two clusters: a Lambertian on the atlas' left
  half, a glossy Lafortune on the right, a one-texel blend) with ``write_svbrdf_model``;
- imports it with ``build.import_svbrdf`` and checks the structure (mesh, UVs, images,
  the node group "Lafortune BRDF (fitted)" and its inputs);
- renders it with Cycles (CPU, 64², 64 spp, no denoiser, filter width 0.01, Standard view,
  exposure 0) lit by a point light of radius 0 and power P (I = P/(4π) W/sr), converts the
  scene-linear RGB back to XYZ (D50) with the inverse of the import's matrix and compares it
  with ``render_model`` from the same view: mean ΔE2000 over the surface pixels.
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
# Measured with Principled only (bpy 5.0.1, 2 cores, 64 spp; since fit_clusters picks Diffuse +
# Glossy for the glossy cluster: 5.67, 0.11 / 10.9): mean ΔE2000 7.81 over 3266 pixels — 0.15 on
# one image half, 15.0 on the other (the glossy cluster: its Principled fit has rel_rms 0.56,
# GGX + Fresnel cannot follow that Lafortune lobe; see docs/gonio-brdf-blender.md). The
# Lambertian half (0.15) checks the colour matrix and the light's units (median Y ratio 0.9999);
# RGB read as XYZ scores 23. Bound: the measured mean plus ~15 % for noise/Blender versions.
MEAN_DE_BOUND = 9.0
# The known answer's two clusters (a blue and a yellow Lafortune glaze, n ≈ 14 and 25) as
# imported (Diffuse + Glossy fits): measured mean ΔE2000 1.09 (median 0.52, Y ratio 1.011) over
# the 1305 lit surface pixels of the held-out view (96², Cycles 64 spp); bound = measured + 30 %
# for Cycles noise and Blender versions.
HELD_OUT_DE_BOUND = 1.4


if "pytest" in sys.modules:
    import pytest

    pytestmark = needs_bpy()

    @pytest.fixture(scope="module")
    def report(tmp_path_factory) -> dict:
        user, work = phase_dirs(tmp_path_factory, "blender_gonio_brdf")
        t0 = time.perf_counter()
        rep = run_phase(__file__, ["phase", str(work)], user, work / "phase.json", 300)
        print(f"gonio-BRDF Blender phase: {time.perf_counter() - t0:.1f} s")
        return rep

    def test_import_structure(report):
        check(report, "import")

    def test_cycles_matches_render_model(report):
        detail = check(report, "cycles_vs_engine")["detail"]
        print(json.dumps(detail, indent=1))
        assert detail["mean_de2000"] < MEAN_DE_BOUND

    def test_cycles_of_a_fitted_model_from_its_held_out_view(report):
        """The issue's check: the imported material of a real fit (brdf_known_answer at test
        size) rendered by Cycles from the capture's held-out view and light, against the
        engine's render of the model there."""
        detail = check(report, "held_out_view")["detail"]
        print(json.dumps(detail, indent=1))
        assert detail["mean_de2000"] < HELD_OUT_DE_BOUND


def _load_package():
    spec = importlib.util.spec_from_file_location(
        PACKAGE, ROOT / "__init__.py", submodule_search_locations=[str(ROOT)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = module
    spec.loader.exec_module(module)
    return module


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
    build = importlib.import_module(f"{PACKAGE}.blender_addon.rigs.gonio_brdf.build")
    from svbrdf_fixtures import glossy, lambertian, plane_model, split_weights

    from engine.camera import look_at_camera
    from engine.rigs.gonio_brdf.colour_chart import delta_e2000
    from engine.rigs.gonio_brdf.model_io import write_svbrdf_model
    from engine.rigs.gonio_brdf.model_render import render_model

    model = plane_model(
        [lambertian([0.35, 0.30, 0.12]), glossy([0.05, 0.06, 0.12], 0.15, 12.0)],
        split_weights(16),
        px=16,
    )
    model_dir = write_svbrdf_model(work_dir / "model", model, None, {})
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    state = {}

    def do_import():
        t0 = time.perf_counter()
        obj = build.import_svbrdf(model_dir, bpy.context, name="plane")
        state["obj"] = obj
        ng = bpy.data.node_groups[build.GROUP_NAME]
        fits = json.loads(ng["acqlab_fit"])
        ins = [s.name for s in ng.interface.items_tree if s.in_out == "INPUT"]
        ok = (
            len(obj.data.polygons) == 2
            and obj.data.uv_layers.get("Atlas") is not None
            and "Cluster 1 Roughness" in ins
            and obj.data.materials[0].node_tree.nodes[0].node_tree == ng
            and any(i.filepath.endswith("weights_0.exr") for i in bpy.data.images)
        )
        return ok, {
            "seconds": time.perf_counter() - t0,
            "fits": fits,
            "inputs": ins,
            "colour": json.loads(ng["acqlab_colour"]),
        }

    if not checks.step("import", do_import):
        return

    def cycles_vs_engine():
        scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        cy = scene.cycles
        cy.device, cy.samples, cy.use_adaptive_sampling, cy.use_denoising = "CPU", 64, False, False
        cy.seed, cy.filter_width, cy.light_sampling_threshold, cy.max_bounces = 1, 0.01, 0.0, 0
        n = 64
        scene.render.resolution_x = scene.render.resolution_y = n
        scene.render.resolution_percentage = 100
        vs = scene.view_settings
        vs.view_transform, vs.look, vs.exposure, vs.gamma = "Standard", "None", 0.0, 1.0
        scene.render.image_settings.file_format = "OPEN_EXR"
        scene.render.image_settings.color_depth = "32"
        world = bpy.data.worlds.new("black")
        scene.world = world
        if world.node_tree is None:
            world.use_nodes = True
        world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
        # the view (mm) and its Blender camera (m): columns x, −y, −z of the pinhole frame
        cam = look_at_camera([0.0, 110.0, 190.0], [0, 0, 0], [0, 0, -1], n, n, 140.0)
        cd = bpy.data.cameras.new("cam")
        cd.sensor_fit, cd.angle = "HORIZONTAL", math.radians(cam.fov_x_deg)
        co = bpy.data.objects.new("cam", cd)
        rot = np.stack([cam.R[0], -cam.R[1], -cam.R[2]], axis=1)
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = rot, cam.position / 1000.0
        co.matrix_world = Matrix(m.tolist())  # rows
        scene.collection.objects.link(co)
        scene.camera = co
        light_mm = np.array([0.0, -70.0, 150.0])
        power = 1.5
        ld = bpy.data.lights.new("pt", "POINT")
        ld.energy, ld.shadow_soft_size = power, 0.0
        if hasattr(ld, "use_soft_falloff"):
            ld.use_soft_falloff = False
        lo = bpy.data.objects.new("pt", ld)
        lo.location = tuple(light_mm / 1000.0)
        scene.collection.objects.link(lo)
        t0 = time.perf_counter()
        path = work_dir / "render.exr"
        scene.render.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        t_render = time.perf_counter() - t0
        with OpenEXR.File(str(path)) as f:
            ch = f.channels()
            rgb = np.asarray(ch["RGBA"].pixels if "RGBA" in ch else ch["RGB"].pixels, float)
        rgb = rgb[..., :3]
        colour = json.loads(bpy.data.node_groups[build.GROUP_NAME]["acqlab_colour"])
        to_rgb = np.array(colour["xyz_d50_to_scene_linear"])
        xyz_b = rgb @ np.linalg.inv(to_rgb).T
        # engine: I = P/(4π) W/sr, r in mm → ×1e6 for W/(sr m²)
        intensity = power / (4 * math.pi) * 1e6
        xyz_e = render_model(model, cam, light_mm, intensity)
        surf = xyz_e[..., 1] > 0
        # drop the silhouette's pixels (partly covered in Cycles' pixel, point-sampled here)
        core = surf.copy()
        core[1:-1, 1:-1] &= surf[:-2, 1:-1] & surf[2:, 1:-1] & surf[1:-1, :-2] & surf[1:-1, 2:]
        core[[0, -1]] = False
        core[:, [0, -1]] = False
        white = np.array([0.9642, 1.0, 0.8249]) * xyz_e[..., 1][core].max()
        de = delta_e2000(xyz_b[core], xyz_e[core], white)
        # halves of the plane: the camera's image x grows with world x? use the hit's u
        cols = np.nonzero(core)[1]
        u_right = cols > n / 2  # image right = world +x for this view (R[0] = +x)
        wrong = delta_e2000(rgb[core], xyz_e[core], white)
        detail = {
            "mean_de2000": float(de.mean()),
            "max_de2000": float(de.max()),
            "mean_de2000_left": float(de[~u_right].mean()),
            "mean_de2000_right": float(de[u_right].mean()),
            "rgb_read_as_xyz_de2000": float(wrong.mean()),
            "pixels": int(core.sum()),
            "render_s": t_render,
            "y_ratio_median": float(np.median(xyz_b[core, 1] / xyz_e[core, 1])),
        }
        return True, detail

    checks.step("cycles_vs_engine", cycles_vs_engine)

    def held_out_view():
        from engine.capture import Capture
        from engine.pipeline import run
        from engine.progress import Progress
        from engine.rigs.gonio_brdf.model_io import read_svbrdf_model
        from engine.rigs.gonio_brdf.poses import camera_from_json

        out = run(ROOT / "scenes" / "brdf_known_answer.toml", work_dir / "ka", size="test",
                  progress=Progress("none"))  # fmt: skip
        del out
        model_dir = work_dir / "ka" / "model"
        model = read_svbrdf_model(model_dir)
        calib = Capture.open(work_dir / "ka" / "capture").index["calibration"]
        view = next(v for v in calib["views"] if v["holdout"])
        cam = camera_from_json(view["camera"])
        for obj in list(bpy.data.objects):
            bpy.data.objects.remove(obj)
        build.import_svbrdf(model_dir, bpy.context, name="known_answer")
        scene = bpy.context.scene
        scene.render.resolution_x, scene.render.resolution_y = cam.width, cam.height
        cd = bpy.data.cameras.new("cam2")
        cd.sensor_fit, cd.angle = "HORIZONTAL", math.radians(cam.fov_x_deg)
        co = bpy.data.objects.new("cam2", cd)
        rot = np.stack([cam.R[0], -cam.R[1], -cam.R[2]], axis=1)
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = rot, cam.position / 1000.0
        co.matrix_world = Matrix(m.tolist())
        scene.collection.objects.link(co)
        scene.camera = co
        light_mm = np.asarray(view["light_mm"], float)
        power = 4 * math.pi  # I = 1 W/sr
        ld = bpy.data.lights.new("pt2", "POINT")
        ld.energy, ld.shadow_soft_size = power, 0.0
        if hasattr(ld, "use_soft_falloff"):
            ld.use_soft_falloff = False
        lo = bpy.data.objects.new("pt2", ld)
        lo.location = tuple(light_mm / 1000.0)
        scene.collection.objects.link(lo)
        path = work_dir / "held_out.exr"
        scene.render.filepath = str(path)
        t0 = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        t_render = time.perf_counter() - t0
        with OpenEXR.File(str(path)) as f:
            ch = f.channels()
            rgb = np.asarray(ch["RGBA"].pixels if "RGBA" in ch else ch["RGB"].pixels, float)
        rgb = rgb[..., :3]
        colour = json.loads(bpy.data.node_groups[build.GROUP_NAME]["acqlab_colour"])
        xyz_b = rgb @ np.linalg.inv(np.array(colour["xyz_d50_to_scene_linear"])).T
        xyz_e = render_model(model, cam, light_mm, 1e6, spp=9)
        surf = xyz_e[..., 1] > 0
        core = surf.copy()
        core[1:-1, 1:-1] &= surf[:-2, 1:-1] & surf[2:, 1:-1] & surf[1:-1, :-2] & surf[1:-1, 2:]
        core[[0, -1]] = False
        core[:, [0, -1]] = False
        d = float(np.linalg.norm(light_mm))
        white = np.array([0.9642, 1.0, 0.8249]) * 1e6 / (math.pi * d * d)
        bright = core & (xyz_e[..., 1] > 0.01 * white[1])
        de = delta_e2000(xyz_b[bright], xyz_e[bright], white)
        return True, {
            "mean_de2000": float(de.mean()),
            "median_de2000": float(np.median(de)),
            "pixels": int(bright.sum()),
            "render_s": t_render,
            "y_ratio_median": float(np.median(xyz_b[bright, 1] / xyz_e[bright, 1])),
        }

    checks.step("held_out_view", held_out_view)


if __name__ == "__main__" and len(sys.argv) > 2 and sys.argv[1] == "phase":
    phase(sys.argv[2])
