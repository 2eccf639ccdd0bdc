"""Blender integration of the light-source rig: Import Light rendered with Cycles, export, panel.

One subprocess (``python test_blender_light.py phase ZIP WORK``) with its own throwaway user
folder (``BLENDER_USER_RESOURCES``) installs the extension zip, then:

- builds a model folder from the synthetic Lambertian disk (off-centre, so that a mirrored or
  turned gobo would show), imports it with ``acqlab.light_source_import``, renders a diffuse
  plane on the measurement plane (0.75 m) with Cycles (CPU, orthographic, 32², 1024 spp, no
  denoiser, pixel filter 0.01, light threshold 0) and compares E = π L / ρ with the engine's
  reconstruction ``lf.irradiance_at_points`` (relative RMS ≤ 5 %);
- renders the far-field IES light (non-zero);
- draws the panel with the recording layout of ``blender_helpers.py``, under Cycles and
  EEVEE (the EEVEE message), and imports the plain-spot stand-in;
- exports a small collection (an emissive quad and a mirror) to a luminaire file and checks it
  with the engine's ``validate_luminaire``.

The zip is the one ``test_blender_extension.py`` builds; it is reused when newer than every
source file, so a session running both builds it once.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from blender_helpers import (
    MODULE,
    ROOT,
    Checks,
    RecordingLayout,
    build_extension_zip,
    check,
    draw_all_panels,
    needs_bpy,
    phase_dirs,
    run_phase,
)

RMS_BAR = 0.05


if "pytest" in sys.modules:
    import pytest

    pytestmark = needs_bpy()

    @pytest.fixture(scope="module")
    def light_zip() -> Path:
        return build_extension_zip(reuse_if_fresh=True)

    @pytest.fixture(scope="module")
    def report(light_zip, tmp_path_factory) -> dict:
        user, work = phase_dirs(tmp_path_factory, "blender_light")
        t0 = time.perf_counter()
        args = ["phase", str(light_zip), str(work)]
        rep = run_phase(__file__, args, user, work / "phase.json", 900)
        rep["_seconds"] = time.perf_counter() - t0
        print(f"light-source Blender phase: {rep['_seconds']:.1f} s")
        return rep

    def test_install(report):
        check(report, "install")

    def test_import_light_structure(report):
        detail = check(report, "import_structure")["detail"]
        assert detail["spots"] == 25 and detail["far_field"] == 1

    def test_cycles_render_matches_engine_reconstruction(report):
        detail = check(report, "cycles_vs_engine")["detail"]
        print("Cycles vs engine:", detail)
        assert detail["rel_rms"] <= RMS_BAR

    def test_strength_control_drives_every_light(report):
        check(report, "strength_driver")

    def test_far_field_ies_light_renders(report):
        check(report, "far_field")

    def test_panel_draws_with_valid_names(report):
        check(report, "panel_cycles")
        detail = check(report, "panel_eevee")["detail"]
        assert detail["eevee_message"]

    def test_plain_spots_for_eevee(report):
        check(report, "plain_spots")

    def test_bad_model_folder_reports_and_cancels(report):
        check(report, "bad_folder")

    def test_preset_preview(report):
        check(report, "preset_preview")

    def test_panel_jobs_simulate_reconstruct_validate_import(report):
        check(report, "jobs_pipeline")

    def test_export_luminaire(report):
        detail = check(report, "export_luminaire")["detail"]
        assert detail["validated"]


# =============================================================================================
# subprocess side


def _make_model(model_dir: Path):
    from engine.rigs.light_source import bases, model_io, reconstruction, synthetic

    grid = bases.make_grid("bellq", 30.0, (5, 5))
    plane = reconstruction.MeasurementPlane.centred(750.0, (600.0, 600.0), (64, 64))
    disk = synthetic.LambertianDisk(10.0, 50.0, 1000.0, centre=(6.0, -3.0))
    lf = reconstruction.LightField.from_measurements(grid, plane, disk.measure(grid, plane))
    model_io.write_light_model(
        model_dir,
        lf,
        capture_root=None,
        luminaire_position_mm=(0, 0, -50),
        luminaire_diameter_mm=20,
    )
    return lf


def _render_setup(bpy, n: int, spp: int):
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    cy = scene.cycles
    cy.device = "CPU"
    cy.samples = spp
    cy.use_adaptive_sampling = False
    cy.use_denoising = False
    cy.seed = 1
    cy.filter_width = 0.01
    cy.light_sampling_threshold = 0.0
    cy.max_bounces = 0
    scene.render.resolution_x = scene.render.resolution_y = n
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    vs = scene.view_settings
    vs.view_transform = "Standard"
    vs.look = "None"
    vs.exposure = 0.0
    vs.gamma = 1.0
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    world = bpy.data.worlds.new("AcqLab Test Black")
    scene.world = world
    if world.node_tree is None:
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0


def _plane_and_camera(bpy, rho: float, z: float, half: float):
    scene = bpy.context.scene
    mesh = bpy.data.meshes.new("Test Plane")
    h = 2 * half
    mesh.from_pydata([(-h, -h, z), (h, -h, z), (h, h, z), (-h, h, z)], [], [(0, 1, 2, 3)])
    obj = bpy.data.objects.new("Test Plane", mesh)
    scene.collection.objects.link(obj)
    mat = bpy.data.materials.new("Test White")
    if mat.node_tree is None:
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    diffuse = nt.nodes.new("ShaderNodeBsdfDiffuse")
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    diffuse.inputs["Color"].default_value = (rho, rho, rho, 1.0)
    nt.links.new(diffuse.outputs[0], out.inputs["Surface"])
    mesh.materials.append(mat)
    cam = bpy.data.cameras.new("Test Camera")
    cam.type = "ORTHO"
    cam.ortho_scale = 2 * half
    cam_obj = bpy.data.objects.new("Test Camera", cam)
    cam_obj.location = (0.0, 0.0, -0.1)  # between the lights (z = 0) and the plane, facing -Z
    scene.collection.objects.link(cam_obj)
    scene.camera = cam_obj


def _render(bpy, path: Path):
    import numpy as np
    import OpenEXR

    scene = bpy.context.scene
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        px = np.asarray(ch["RGBA"].pixels if "RGBA" in ch else ch["RGB"].pixels, np.float64)
    return px[..., :3]


def phase(zip_path: str, work: str) -> None:
    sys.path.insert(0, str(ROOT))  # the repository's engine, for the synthetic model
    import bpy
    import numpy as np

    work_dir = Path(work)
    checks = Checks(work_dir / "phase.json")
    state: dict = {}

    def install():
        bpy.ops.extensions.package_install_files(
            filepath=zip_path, repo="user_default", enable_on_install=True
        )
        addon = sys.modules[MODULE]
        state["addon"] = addon
        # the rig's Blender-only settings live in its staging group, not on the Scene
        ok = not hasattr(bpy.types.Scene, "acqlab_light") and "model_dir" in (
            bpy.context.scene.acqlab.light_source.bl_rna.properties.keys()
        )
        return ok, addon.__name__

    if not checks.step("install", install):
        return
    model_dir = work_dir / "model"
    lf = _make_model(model_dir)
    n_px, half, rho, z_m = 32, 0.3, 0.8, 0.75

    def import_structure():
        _render_setup(bpy, n_px, 1024)
        st = bpy.context.scene.acqlab.light_source
        st.model_dir = str(model_dir)
        st.import_mode = "gobo"
        assert bpy.ops.acqlab.light_source_import() == {"FINISHED"}
        empty = st.light_object
        state["empty"] = empty
        li = sys.modules[f"{MODULE}.blender_addon.rigs.light_source.build_light"]
        state["li"] = li
        parts = li.light_parts(empty)
        spot = parts["spot"][0]
        groups = {
            n.node_tree.name
            for s in parts["spot"]
            for n in s.data.node_tree.nodes
            if n.bl_idname == "ShaderNodeGroup"
        }
        images = {
            n.image.name
            for s in parts["spot"]
            for n in s.data.node_tree.nodes
            if n.bl_idname == "ShaderNodeTexImage"
        }
        ok = (
            spot.data.type == "SPOT"
            and spot.data.spot_blend == 0.0
            and spot.data.shadow_soft_size == 0.0
            and groups == {li.GOBO_GROUP}
            and len(images) == len(parts["spot"])
        )
        return ok, {
            "spots": len(parts["spot"]),
            "far_field": len(parts["far_field"]),
            "groups": sorted(groups),
            "energy": spot.data.energy,
        }

    if not checks.step("import_structure", import_structure):
        return
    _plane_and_camera(bpy, rho, -z_m, half)

    def cycles_vs_engine():
        t0 = time.perf_counter()
        rgb = _render(bpy, work_dir / "gobo.exr")
        seconds = time.perf_counter() - t0
        e_cycles = math.pi * rgb.mean(axis=-1) / rho
        c = (np.arange(n_px) + 0.5) * (2 * half) / n_px - half
        xl, yl = np.meshgrid(c, -c)  # image row 0 is the top (+Y)
        li = state["li"]
        pts = np.array(
            [
                list(li.local_to_lf((x, y, -z_m)))
                for x, y in zip(xl.ravel(), yl.ravel(), strict=True)
            ]
        )
        ref = np.asarray(lf.irradiance_at_points(pts, np.array([0.0, 0.0, -1.0])), float)
        ref = ref.reshape(n_px, n_px, -1).mean(axis=-1)
        rms = float(np.sqrt(np.mean((e_cycles - ref) ** 2)) / np.sqrt(np.mean(ref**2)))
        mirrored = float(
            np.sqrt(np.mean((e_cycles[:, ::-1] - ref) ** 2)) / np.sqrt(np.mean(ref**2))
        )
        state["e_gobo"] = e_cycles
        return rms <= 0.05, {
            "rel_rms": rms,
            "rel_rms_if_mirrored": mirrored,
            "power_ratio": float(e_cycles.sum() / ref.sum()),
            "render_s": seconds,
        }

    checks.step("cycles_vs_engine", cycles_vs_engine)

    def strength_driver():
        empty, li = state["empty"], state["li"]
        li.set_strength(empty, 2.5)
        bpy.context.view_layer.update()
        depsgraph = bpy.context.evaluated_depsgraph_get()
        evaluated = [
            o.evaluated_get(depsgraph).data.energy
            for o in empty.children
            if o.get("acqlab_role") == "spot"
        ]
        scene = bpy.context.scene
        scene.cycles.samples = 64
        rgb = _render(bpy, work_dir / "strength.exr")
        scene.cycles.samples = 1024
        li.set_strength(empty, 1.0)
        bpy.context.view_layer.update()
        ratio = float((math.pi * rgb.mean(axis=-1) / rho).sum() / state["e_gobo"].sum())
        ok = all(abs(e - 2.5 * 4 * math.pi) < 1e-3 for e in evaluated)
        return ok and abs(ratio - 2.5) < 0.05, {"evaluated": evaluated[:3], "render_ratio": ratio}

    checks.step("strength_driver", strength_driver)

    def far_field():
        assert bpy.ops.acqlab.light_source_far_field(far=True) == {"FINISHED"}
        rgb = _render(bpy, work_dir / "ies.exr")
        assert bpy.ops.acqlab.light_source_far_field(far=False) == {"FINISHED"}
        e = math.pi * rgb.mean(axis=-1) / rho
        ratio = float(e.sum() / state["e_gobo"].sum())
        return bool(e.max() > 0 and np.isfinite(e).all()), {
            "max": float(e.max()),
            "far_over_near_power": ratio,
        }

    checks.step("far_field", far_field)

    def panel_cycles():
        scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        scene.acqlab.kind = "light_source"
        return draw_all_panels(bpy, state["addon"].blender_addon)

    checks.step("panel_cycles", panel_cycles)

    def panel_eevee():
        scene = bpy.context.scene
        engines = bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items.keys()
        scene.render.engine = (
            "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in engines else ("BLENDER_EEVEE")
        )
        from types import SimpleNamespace

        problems, stats, labels = [], {}, []

        class Recording(RecordingLayout):
            def __getattr__(self, name):
                fn = super().__getattr__(name)
                if name == "label":

                    def label(*a, **k):
                        labels.append(k.get("text", a[0] if a else ""))
                        return fn(*a, **k)

                    return label
                if name in self.SUBLAYOUTS:

                    def sub(*a, **k):
                        fn(*a, **k)
                        return Recording(self._bpy, self._problems, self._stats, self._where)

                    return sub
                return fn

        panels = sys.modules[f"{MODULE}.blender_addon.rigs.light_source.panels"]
        panel = panels.VIEW3D_PT_acqlab_light_source
        panel.draw(SimpleNamespace(layout=Recording(bpy, problems, stats, "eevee")), bpy.context)
        msg = any("EEVEE" in t for t in labels)
        scene.render.engine = "CYCLES"
        return not problems and msg, {"problems": problems, "eevee_message": msg}

    checks.step("panel_eevee", panel_eevee)

    def plain_spots():
        st = bpy.context.scene.acqlab.light_source
        st.import_mode = "plain"
        st.far_field = False
        assert bpy.ops.acqlab.light_source_import() == {"FINISHED"}
        empty = st.light_object
        parts = state["li"].light_parts(empty)
        trees = [o.data.use_nodes for o in parts["spot"]]
        # total power of the stand-in = the model's spot powers (I · Ω per spot)
        index = json.loads((model_dir / "model.json").read_text())
        want = sum(sum(s["power_w"]) / 3 for s in index["results"]["spots"])
        got = 0.0
        for o, s in zip(parts["spot"], index["results"]["spots"], strict=True):
            omega = state["li"].rect_solid_angle(*s["tan_extent"])
            got += o.data.energy / (4 * math.pi) * sum(o.data.color) / 3 * omega
        bpy.data.objects.remove(empty)
        for o in parts["spot"]:
            bpy.data.objects.remove(o)
        st.import_mode = "gobo"
        return not any(trees) and abs(got / want - 1) < 0.02, {"power_ratio": got / want}

    checks.step("plain_spots", plain_spots)

    def bad_folder():
        try:
            bpy.ops.acqlab.light_source_import(directory=str(work_dir / "nothing"))
        except RuntimeError as exc:
            return "model.json" in str(exc), str(exc)
        return False, "no error"

    checks.step("bad_folder", bad_folder)

    def export_luminaire():
        coll = bpy.data.collections.new("Test Luminaire")
        bpy.context.scene.collection.children.link(coll)
        quad = bpy.data.meshes.new("Emitter")
        quad.from_pydata(
            [(-0.005, -0.005, 0), (0.005, -0.005, 0), (0.005, 0.005, 0), (-0.005, 0.005, 0)],
            [],
            [(0, 1, 2, 3)],
        )
        emit = bpy.data.materials.new("Emit")
        if emit.node_tree is None:
            emit.use_nodes = True
        emit.node_tree.nodes.clear()
        en = emit.node_tree.nodes.new("ShaderNodeEmission")
        en.inputs["Strength"].default_value = 5.0
        eo = emit.node_tree.nodes.new("ShaderNodeOutputMaterial")
        emit.node_tree.links.new(en.outputs[0], eo.inputs["Surface"])
        quad.materials.append(emit)
        mirror = bpy.data.meshes.new("Mirror")
        mirror.from_pydata(
            [
                (-0.02, -0.02, -0.01),
                (0.02, -0.02, -0.01),
                (0.02, 0.02, -0.01),
                (-0.02, 0.02, -0.01),
            ],
            [],
            [(0, 1, 2, 3)],
        )
        mm = bpy.data.materials.new("Mirror")
        if mm.node_tree is None:
            mm.use_nodes = True
        bsdf = next(n for n in mm.node_tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
        bsdf.inputs["Metallic"].default_value = 1.0
        bsdf.inputs["Roughness"].default_value = 0.0
        mirror.materials.append(mm)
        for me in (quad, mirror):
            coll.objects.link(bpy.data.objects.new(me.name, me))
        frame = bpy.data.objects.new("Luminaire Frame", None)
        coll.objects.link(frame)
        st = bpy.context.scene.acqlab.light_source
        st.luminaire_collection = coll
        st.luminaire_frame = frame
        path = work_dir / "luminaire.json"
        assert bpy.ops.acqlab.light_source_export_luminaire(filepath=str(path)) == {"FINISHED"}
        desc = json.loads(path.read_text())
        types = sorted(s["material"]["type"] for s in desc["shapes"])
        zmax = max(v[2] for s in desc["shapes"] for v in s["vertices"])
        detail = {"types": types, "front_z": zmax, "shapes": len(desc["shapes"])}
        ok = types == ["emitter", "mirror"] and abs(zmax) < 1e-6
        ok = ok and desc["shapes"][0]["material"].get("radiance", [5.0])[0] == 5.0
        from engine.rigs.light_source.luminaires import validate_luminaire

        validate_luminaire(desc)
        detail["validated"] = True
        return ok, detail

    checks.step("export_luminaire", export_luminaire)

    def preset_preview():
        assert bpy.ops.acqlab.light_source_preset(preset="flashlight") == {"FINISHED"}
        obj = bpy.data.objects["AcqLab Luminaire Flashlight"]
        return len(obj.data.polygons) > 0, {
            "faces": len(obj.data.polygons),
            "materials": len(obj.data.materials),
        }

    checks.step("preset_preview", preset_preview)

    def jobs_pipeline():
        # The panel's buttons, one after the other as a script would: Simulate → Reconstruct
        # → Validate → Import Light, each a real engine job (Mitsuba included) run
        # synchronously in background mode, on a rig small enough for a few seconds.
        from engine.rigfile import default_rig, save_rig

        rig = default_rig("light_source", "Blender light jobs", 5)
        rig["luminaire"].update(source="preset", preset="lambertian_disk")
        rig["filter"].update(basis="bellq", width_mm=30.0, views_u=5, views_v=5, resolution=24)
        rig["camera"].update(width_px=64, height_px=64)
        rig["simulation"]["photons"] = 200_000
        rig["validation"].update(distances_mm=[750.0], resolution=16, truth_photons=200_000)
        rig_path = work_dir / "light_jobs.toml"
        save_rig(rig, rig_path)
        bpy.context.scene.acqlab.output_dir = str(work_dir / "jobs")
        assert bpy.ops.acqlab.load_rig(filepath=str(rig_path)) == {"FINISHED"}
        for op in ("simulate", "reconstruct", "validate"):
            assert getattr(bpy.ops.acqlab, f"light_source_{op}")() == {"FINISHED"}, op
        run_dir = Path(bpy.context.scene.acqlab.light_source.run_dir)
        capture = json.loads((run_dir / "capture" / "capture.json").read_text())
        validation = json.loads((run_dir / "model" / "validation.json").read_text())
        st = bpy.context.scene.acqlab.light_source
        st.import_mode = "gobo"
        st.model_dir = ""
        assert bpy.ops.acqlab.light_source_import() == {"FINISHED"}
        spots = state["li"].light_parts(st.light_object)["spot"]
        ok = capture["complete"] and len(capture["frames"]) == 50 and len(spots) == 25
        return ok and "750" in validation["near_field_rel_rms"], {
            "frames": len(capture["frames"]),
            "spots": len(spots),
            "near_field_rel_rms": validation["near_field_rel_rms"],
        }

    checks.step("jobs_pipeline", jobs_pipeline)


if __name__ == "__main__" and len(sys.argv) >= 2 and sys.argv[1] == "phase":
    phase(sys.argv[2], sys.argv[3])
