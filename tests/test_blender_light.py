"""Blender integration of the light-source rig: Import Light rendered with Cycles, export, panel.

One subprocess (``python test_blender_light.py phase ZIP WORK``) with its own throwaway user
folder (``BLENDER_USER_RESOURCES``) installs the extension zip, then:

- builds a model folder from the synthetic Lambertian disk (off-centre, so that a mirrored or
  turned gobo would show), imports it with ``acqlab.light_source_import``, renders a diffuse
  plane on the measurement plane (0.75 m) with Cycles (CPU, orthographic, 32², 1024 spp, no
  denoiser, pixel filter 0.01, light threshold 0) and compares E = π L / ρ with the engine's
  reconstruction ``lf.irradiance_at_points`` (relative RMS ≤ 5 %);
- renders the far-field IES light (non-zero);
- renders the same light on the plane at 0.25, 0.75 and 3 m (the lit square of every gobo,
  32², 1024 spp, seeds 1 and 2) and compares it with the engine's spot sum at that distance
  (``direct.direct_irradiance``, eq. 6.13: what the lights compute): relative RMS, power
  ratio and Cycles' own noise per distance (``cycles_distances``, printed by the test);
- draws the panel with the light clipped to the measured cone: the note beside Import, the
  captured power fraction from ``validation.json`` only where it has one (``panel_cone_note``);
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
    build_extension_zip,
    check,
    draw_all_panels,
    draw_panel,
    needs_bpy,
    phase_dirs,
    run_phase,
)

RMS_BAR = 0.05
DISTANCES_M = (0.25, 0.75, 3.0)
# Cycles (32², 1024 spp) against the engine's spot sum, one render: measured rel RMS
# 1.35 / 1.13 / 1.11 % at 0.25 / 0.75 / 3 m, all of it Cycles noise (two seeds: 1.29 / 1.15 /
# 1.18 %; what is left after removing it: ≤ 0.4 %). Bar: about twice the noise.
DISTANCE_RMS_BAR = {"250": 0.025, "750": 0.025, "3000": 0.025}
# measured |power ratio − 1| ≤ 0.0004 (two seeds averaged)
POWER_BAR = 0.003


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

    def test_cycles_render_matches_spot_sum_at_every_distance(report):
        found = report["checks"].get("cycles_distances")
        assert found is not None, report.get("_output", "")
        rows = found["detail"]
        assert isinstance(rows, dict), rows
        print("Cycles vs engine spot sum (eq. 6.13) per distance:")
        for key, r in rows.items():
            print(
                f"  {key:>5} mm: rel RMS {r['rel_rms']:.4f} (noise-corrected "
                f"{r['rel_rms_noise_corrected']:.4f}), power ratio {r['power_ratio']:.5f}, "
                f"Cycles noise {r['cycles_noise_rel_rms']:.4f}, mirrored "
                f"{r['rel_rms_if_mirrored']:.3f}, spot sum vs exact "
                f"{r['spot_sum_vs_exact_rel_rms']:.4f}, {r['render_s']:.1f} s"
            )
        assert sorted(rows, key=float) == [f"{z * 1000:g}" for z in DISTANCES_M]
        for key, r in rows.items():
            assert r["rel_rms"] <= DISTANCE_RMS_BAR[key], (key, r)
            assert abs(r["power_ratio"] - 1) <= POWER_BAR, (key, r)
        check(report, "cycles_distances")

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

    def test_panel_says_the_light_is_clipped_to_the_measured_cone(report):
        detail = check(report, "panel_cone_note")["detail"]
        print("cone note:", detail["labels"])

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


def _lit_half_width(spots, z_mm: float) -> float:
    """Half width (mm) of the square holding every spot's gobo cone on the plane at z_mm."""
    far = 0.0
    for sp in spots:
        u, v = sp["position_mm"][:2]
        tx0, tx1, ty0, ty1 = sp["tan_extent"]
        far = max(far, abs(u + tx0 * z_mm), abs(u + tx1 * z_mm))
        far = max(far, abs(v + ty0 * z_mm), abs(v + ty1 * z_mm))
    return far


def _render_setup(bpy, n: int, spp: int):
    scene = bpy.context.scene
    # The startup scene's cube (±1 m around the origin, where the light goes), its point light
    # and camera: the cube would hide a plane beyond 1 m and the point light would light it.
    for obj in list(scene.objects):
        bpy.data.objects.remove(obj)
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
    mesh.from_pydata([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], [], [(0, 1, 2, 3)])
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
    cam_obj = bpy.data.objects.new("Test Camera", cam)
    cam_obj.location = (0.0, 0.0, -0.1)  # between the lights (z = 0) and the plane, facing -Z
    scene.collection.objects.link(cam_obj)
    scene.camera = cam_obj
    _place_plane(bpy, z, half)


def _place_plane(bpy, z: float, half: float):
    """The test plane at world z (twice the frame) and the camera's frame ±half (m)."""
    mesh = bpy.data.objects["Test Plane"].data
    h = 2 * half
    co = [(-h, -h, z), (h, -h, z), (h, h, z), (-h, h, z)]
    mesh.vertices.foreach_set("co", [c for v in co for c in v])
    mesh.update()
    bpy.context.scene.camera.data.ortho_scale = 2 * half
    bpy.context.view_layer.update()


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
    n_px, half_m, rho, z_m = 32, 0.3, 0.8, 0.75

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
    _plane_and_camera(bpy, rho, -z_m, half_m)

    def cycles_vs_engine():
        t0 = time.perf_counter()
        rgb = _render(bpy, work_dir / "gobo.exr")
        seconds = time.perf_counter() - t0
        e_cycles = math.pi * rgb.mean(axis=-1) / rho
        c = (np.arange(n_px) + 0.5) * (2 * half_m) / n_px - half_m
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

    def cycles_distances():
        # The imported light (the spot sum, eq. 6.13) in Cycles on the white plane at 0.25,
        # 0.75 and 3 m against the engine's own spot sum at that distance
        # (direct.direct_irradiance, central rays, bilinear gobos: what the lights compute),
        # each rendered twice (seeds 1, 2) to measure Cycles' noise at these settings.
        from engine.rigs.light_source import direct

        li = state["li"]
        spots = json.loads((model_dir / "model.json").read_text())["results"]["spots"]
        rows = {}
        for z in DISTANCES_M:
            half = 1.05 * _lit_half_width(spots, z * 1000.0) / 1000.0
            _place_plane(bpy, -z, half)
            t0 = time.perf_counter()
            e = []
            for seed in (1, 2):
                bpy.context.scene.cycles.seed = seed
                rgb = _render(bpy, work_dir / f"gobo_{z:g}m_seed{seed}.exr")
                e.append(math.pi * rgb.mean(axis=-1) / rho)
            seconds = time.perf_counter() - t0
            c = (np.arange(n_px) + 0.5) * (2 * half) / n_px - half
            xl, yl = np.meshgrid(c, -c)  # image row 0 is the top (+Y)
            pts = np.array(
                [
                    list(li.local_to_lf((x, y, -z)))
                    for x, y in zip(xl.ravel(), yl.ravel(), strict=True)
                ]
            )
            ref = np.asarray(direct.direct_irradiance(lf, pts), float)
            ref = ref.reshape(n_px, n_px, -1).mean(axis=-1)
            exact = np.asarray(lf.irradiance_at_points(pts, np.array([0.0, 0.0, -1.0])), float)
            exact = exact.reshape(n_px, n_px, -1).mean(axis=-1)
            norm = float(np.sqrt(np.mean(ref**2)))

            def rel(a, b, norm=norm):
                return float(np.sqrt(np.mean((a - b) ** 2)) / norm)

            both = (e[0] + e[1]) / 2
            noise = rel(e[0], e[1]) / math.sqrt(2)  # one render's noise
            rms_both = rel(both, ref)
            rows[f"{z * 1000:g}"] = {
                "distance_m": z,
                "plane_half_m": half,
                "rel_rms": rel(e[0], ref),
                "rel_rms_if_mirrored": rel(e[0][:, ::-1], ref),  # what a mirrored light scores
                "rel_rms_two_seeds": rms_both,
                "cycles_noise_rel_rms": noise,
                # what is left of the two-seed error once their noise (σ²/2) is taken out
                "rel_rms_noise_corrected": math.sqrt(max(0.0, rms_both**2 - noise**2 / 2)),
                "power_ratio": float(both.sum() / ref.sum()),
                "power_ratio_seed_spread": float(abs(e[0].sum() - e[1].sum()) / ref.sum()),
                "spot_sum_vs_exact_rel_rms": float(
                    np.sqrt(np.mean((ref - exact) ** 2)) / np.sqrt(np.mean(exact**2))
                ),
                "render_s": seconds,
            }
        bpy.context.scene.cycles.seed = 1
        _place_plane(bpy, -z_m, half_m)
        state["distances"] = rows
        ok = all(
            r["rel_rms"] <= DISTANCE_RMS_BAR[k] and abs(r["power_ratio"] - 1) <= POWER_BAR
            for k, r in rows.items()
        )
        return ok, rows

    checks.step("cycles_distances", cycles_distances)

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
        panels = sys.modules[f"{MODULE}.blender_addon.rigs.light_source.panels"]
        problems, labels = draw_panel(bpy, panels.VIEW3D_PT_acqlab_light_source, "eevee")
        msg = any("EEVEE" in t for t in labels)
        scene.render.engine = "CYCLES"
        return not problems and msg, {"problems": problems, "eevee_message": msg}

    checks.step("panel_eevee", panel_eevee)

    def panel_cone_note():
        # The light is clipped to the measured cone: the panel says so beside Import, with the
        # captured power fraction when validation.json has it (a number, or one per distance),
        # and nothing about it when it does not; the operator's tooltip, the mode's description
        # and the imported empty say so too.
        cov = sys.modules[f"{MODULE}.blender_addon.rigs.light_source.coverage"]
        panels = sys.modules[f"{MODULE}.blender_addon.rigs.light_source.panels"]
        panel = panels.VIEW3D_PT_acqlab_light_source
        st = bpy.context.scene.acqlab.light_source
        st.model_dir = str(model_dir)
        val_path = model_dir / "validation.json"
        val_path.unlink(missing_ok=True)
        seen = {}
        problems = []
        for case, content in (
            ("no_file", None),
            ("no_key", {"near_field_rel_rms": {"750": 0.02}}),
            ("number", {"captured_power_fraction": 0.617}),
            ("per_distance", {"captured_power_fraction": {"750": 0.58, "3000": 0.64}}),
        ):
            if content is not None:
                val_path.write_text(json.dumps(content))
            found, seen[case] = draw_panel(bpy, panel, case)
            problems += found
        val_path.write_text(json.dumps({"captured_power_fraction": 0.617}))
        st.far_field = False
        assert bpy.ops.acqlab.light_source_import() == {"FINISHED"}
        empty = st.light_object
        note = str(empty.get("acqlab_note", ""))
        fraction = empty.get("acqlab_captured_power_fraction")
        tooltip = bpy.ops.acqlab.light_source_import.get_rna_type().description
        items = st.bl_rna.properties["import_mode"].enum_items
        for o in [*empty.children, empty]:
            bpy.data.objects.remove(o)
        val_path.unlink()
        st.light_object = state["empty"]
        st.far_field = True

        def cone(labels):
            return [t for t in labels if t == cov.CONE_LABEL]

        def share(labels):
            return [t for t in labels if "forward power" in t]

        near_import = seen["no_file"].index(cov.CONE_LABEL) > seen["no_file"].index("Import")
        ok = (
            not problems
            and all(len(cone(labels)) == 1 for labels in seen.values())
            and near_import
            and not share(seen["no_file"])
            and not share(seen["no_key"])
            and share(seen["number"]) == ["Carries 62 % of the luminaire's forward power"]
            and share(seen["per_distance"]) == ["Carries 58–64 % of the luminaire's forward power"]
            and "measured cone" in note
            and fraction is not None
            and abs(fraction - 0.617) < 1e-9
            and "measured cone" in tooltip
            and "measured cone" in items["gobo"].description
        )
        return ok, {
            "problems": problems,
            "labels": {k: cone(v) + share(v) for k, v in seen.items()},
            "empty_note": note,
            "empty_fraction": fraction,
            "tooltip": tooltip,
        }

    checks.step("panel_cone_note", panel_cone_note)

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
        # The panel's captured fraction follows what the engine's validation wrote: shown when
        # validation.json has captured_power_fraction, absent while it does not.
        panels = sys.modules[f"{MODULE}.blender_addon.rigs.light_source.panels"]
        labels = draw_panel(bpy, panels.VIEW3D_PT_acqlab_light_source)[1]
        shown = [t for t in labels if "forward power" in t]
        has_key = "captured_power_fraction" in validation
        ok = ok and bool(shown) == has_key
        return ok and "750" in validation["near_field_rel_rms"], {
            "frames": len(capture["frames"]),
            "spots": len(spots),
            "near_field_rel_rms": validation["near_field_rel_rms"],
            "captured_power_fraction": validation.get("captured_power_fraction"),
            "panel_fraction_label": shown,
        }

    checks.step("jobs_pipeline", jobs_pipeline)


if __name__ == "__main__" and len(sys.argv) >= 2 and sys.argv[1] == "phase":
    phase(sys.argv[2], sys.argv[3])
