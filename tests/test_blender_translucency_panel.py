"""The Laser Translucency panel in Blender: drawing, presets, the rig-file round trip, the picked
mesh's check and export, and Simulate → Fit → Validate → Import from the panel's buttons.

One subprocess (``python test_blender_translucency_panel.py phase WORK``) imports ``bpy`` with a
throwaway user folder, loads this repository as the package ``acquisition_lab`` (no zip, as
``test_blender_rigs.py`` does), registers it and checks:

- every Laser Translucency panel draws into a recording layout without a problem (each property
  and operator name checked against Blender's RNA);
- each object preset button (``acqlab.translucency_preset``) stages exactly what
  ``engine.presets.apply`` makes of the staged rig, and drops a picked mesh; a medium preset
  sets ``[medium] preset`` only;
- ``scenes/translucency_*.toml``: Load Rig → staging equals the file; Save Rig → the written
  file equals it; without the exact-float memory (``source_json``) too;
- a picked open mesh (a grid) and a non-manifold one (three faces on one edge) are refused by
  Check Mesh and by Simulate with the engine's message, before a run folder exists; a mesh file
  named in the rig (no picked mesh) that is open fails the Simulate job with the engine's own
  message; a closed cube with inward faces is exported flipped, in mm, centred, at its size,
  and the engine reads it back closed; loading that rig file again keeps the picked mesh,
  loading another drops it;
- ``scenes/translucency_known_answer.toml`` at test size (``stages.resize``) staged, one point
  light, then the buttons Simulate, Fit (with a staged [fit] value that the capture's rig does
  not have), Validate and Import, run synchronously (background mode): the capture, the model,
  the validation figures in the panel, the imported object with the node group "Hierarchical
  BSSRDF" and a float radiosity image that is lit; Relight and the live toggle.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import sys
import time
from pathlib import Path

from blender_helpers import ROOT, Checks, RecordingLayout, check, needs_bpy, phase_dirs, run_phase

PACKAGE = "acquisition_lab"
SCENES = sorted(p.name for p in (ROOT / "scenes").glob("translucency_*.toml"))
KNOWN_ANSWER = "translucency_known_answer.toml"


if "pytest" in sys.modules:
    import pytest

    pytestmark = needs_bpy()

    @pytest.fixture(scope="module")
    def report(tmp_path_factory) -> dict:
        user, work = phase_dirs(tmp_path_factory, "blender_translucency_panel")
        t0 = time.perf_counter()
        rep = run_phase(__file__, ["phase", str(work)], user, work / "phase.json", 400)
        print(f"translucency panel phase: {time.perf_counter() - t0:.1f} s")
        return rep

    def test_panels_draw(report):
        d = check(report, "panels_draw")["detail"]
        assert d["panels"] == 6 and d["checked"] > 60, d

    def test_object_presets_stage_what_the_engine_applies(report):
        d = check(report, "object_presets")["detail"]
        assert sorted(d["staged"]) == ["duck", "horse", "slab", "sphere", "starfruit"], d

    def test_medium_preset(report):
        check(report, "medium_preset")

    @pytest.mark.parametrize("scene", SCENES)
    def test_load_save_round_trip(report, scene):
        check(report, f"round_trip_{scene}")

    def test_open_and_non_manifold_meshes_are_refused(report):
        d = check(report, "bad_meshes")["detail"]
        assert "open mesh" in d["open"]["simulate"] and "boundary edges" in d["open"]["simulate"]
        assert "non-manifold" in d["non_manifold"]["simulate"], d

    def test_open_mesh_file_fails_the_job_with_the_engines_message(report):
        check(report, "open_mesh_file")

    def test_closed_mesh_exports(report):
        check(report, "closed_mesh")

    def test_panel_shows_progress_and_cancel_keeps_frames(report):
        d = check(report, "cancel")["detail"]
        assert d["frames_kept"] >= 1, d

    def test_simulate_fit_validate_import(report):
        d = check(report, "pipeline")["detail"]
        print(json.dumps(d["seconds"], indent=1))
        assert d["lit_fraction"] > 0.05, d

    def test_relight_and_live_toggle(report):
        check(report, "relight")


# =============================================================================================
# subprocess side


def _load_package():
    spec = importlib.util.spec_from_file_location(
        PACKAGE, ROOT / "__init__.py", submodule_search_locations=[str(ROOT)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = module
    spec.loader.exec_module(module)
    return module


def _mesh(bpy, name, verts, faces):
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _grid(bpy):
    """An open 3 × 3 grid of quads (0.03 m): 12 boundary edges."""
    verts = [(0.01 * i, 0.01 * j, 0.0) for j in range(4) for i in range(4)]
    faces = [(j * 4 + i, j * 4 + i + 1, j * 4 + i + 5, j * 4 + i + 4) for j in range(3) for i in range(3)]  # fmt: skip
    return _mesh(bpy, "open grid", verts, faces)


def _fin(bpy):
    """A closed tetrahedron with a third face on one of its edges (non-manifold)."""
    verts = [(0, 0, 0), (0.02, 0, 0), (0, 0.02, 0), (0, 0, 0.02), (0.01, -0.02, 0.01)]
    faces = [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2), (0, 1, 4)]
    return _mesh(bpy, "fin", verts, faces)


def _inward_cube(bpy):
    """A 40 × 20 × 10 mm box, placed off the origin, its faces pointing inward."""
    x, y, z = 0.02, 0.01, 0.005
    verts = [(sx * x, sy * y, sz * z) for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)]
    outward = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    obj = _mesh(bpy, "inward box", verts, [f[::-1] for f in outward])
    obj.location = (0.5, -0.3, 0.2)
    return obj


def _error_of(op) -> str:
    """The ERROR report of an operator call ('' when it finished)."""
    try:
        rc = op()
    except RuntimeError as exc:
        return str(exc)
    return "" if rc == {"FINISHED"} else f"returned {rc}"


def phase(work: str) -> None:
    sys.path.insert(0, str(ROOT))
    from types import SimpleNamespace

    import bpy
    import numpy as np

    work_dir = Path(work)
    checks = Checks(work_dir / "phase.json")
    entry = _load_package()
    entry.register()
    bridge = importlib.import_module(f"{PACKAGE}.blender_addon.rig_bridge")
    panels = importlib.import_module(f"{PACKAGE}.blender_addon.rigs.translucency.panels")
    ops = importlib.import_module(f"{PACKAGE}.blender_addon.rigs.translucency.ops")
    rigfile = importlib.import_module(f"{PACKAGE}.engine.rigfile")
    presets = importlib.import_module(f"{PACKAGE}.engine.presets")
    tpresets = importlib.import_module(f"{PACKAGE}.engine.rigs.translucency.presets")
    stages = importlib.import_module(f"{PACKAGE}.engine.rigs.translucency.stages")
    jobs = importlib.import_module(f"{PACKAGE}.blender_addon.jobs")
    from engine.rigs.translucency.mesh_prep import check_closed_manifold
    from engine.rigs.translucency.objects import build_object, volume

    scene = bpy.context.scene
    for obj in list(bpy.data.objects):  # the start-up cube, light and camera
        bpy.data.objects.remove(obj)
    scene.acqlab.output_dir = str(work_dir / "runs")
    scene.acqlab.kind = "translucency"
    group = scene.acqlab.translucency

    def panels_draw():
        problems, stats, labels = [], {}, []
        drawn = 0
        for cls in panels.CLASSES:
            if not cls.poll(bpy.context):
                problems.append(f"{cls.__name__}: poll() is False")
                continue
            layout = RecordingLayout(bpy, problems, stats, cls.__name__, labels)
            cls.draw(SimpleNamespace(layout=layout), bpy.context)
            drawn += 1
        want = ("Jensen et al. 2001", "Turntable: 4 positions, every 90°", "HDR camera", "Crack")
        missing = [w for w in want if w not in labels]
        checked = stats.get("props_checked", 0) + stats.get("operators_checked", 0)
        return not problems and not missing, {
            "problems": problems, "missing_labels": missing, "panels": drawn,
            "checked": checked, "labels": labels[:40],
        }  # fmt: skip

    checks.step("panels_draw", panels_draw)

    def object_presets():
        staged, diffs = [], {}
        obj = _grid(bpy)
        for p in presets.in_group(tpresets.PRESETS, "object"):
            base = bridge.rig_dict(group)
            group.mesh_object = obj  # a preset replaces the picked mesh
            rc = bpy.ops.acqlab.translucency_preset(preset=p.name)
            want = presets.apply(tpresets.PRESETS, base, p.name)
            got = bridge.rig_dict(group)
            diff = {
                f"[{s}] {k}": (got[s][k], want[s][k])
                for s in want
                if isinstance(want[s], dict)
                for k in want[s]
                if got[s][k] != want[s][k]
            }
            if rc == {"FINISHED"} and not diff and group.mesh_object is None:
                staged.append(got["object"]["preset"])
            else:
                diffs[p.name] = {"rc": list(rc), "diff": diff}
        bpy.data.objects.remove(obj)
        # the last button was the slab: the horse again, with its veins and crack
        bpy.ops.acqlab.translucency_preset(preset="object_horse")
        horse = bridge.rig_dict(group)
        ok = not diffs and horse["veins"]["medium"] == "custom" and horse["crack"]["enabled"]
        return ok, {"staged": staged, "diffs": diffs}

    checks.step("object_presets", object_presets)

    def medium_preset():
        before = bridge.rig_dict(group)
        rc = bpy.ops.acqlab.translucency_preset(preset="medium_ketchup")
        after = bridge.rig_dict(group)
        changed = {
            f"[{s}] {k}"
            for s in after
            if isinstance(after[s], dict)
            for k in after[s]
            if after[s][k] != before[s][k]
        }
        return rc == {"FINISHED"} and changed == {"[medium] preset"}, {
            "changed": sorted(changed), "medium": after["medium"],
        }  # fmt: skip

    checks.step("medium_preset", medium_preset)

    for name in SCENES:

        def round_trip(name=name):
            path = ROOT / "scenes" / name
            rig = rigfile.load_rig(path)
            rc = bpy.ops.acqlab.load_rig(filepath=str(path))
            loaded = bridge.staged_rig(group, root=path.parent)
            out = work_dir / f"saved_{name}"
            rc2 = bpy.ops.acqlab.save_rig(filepath=str(out))
            saved = rigfile.load_rig(out)
            group.source_json = ""  # Blender's own single-precision values must do too
            again = bridge.staged_rig(group, root=path.parent)
            ok = rc == rc2 == {"FINISHED"} and loaded == rig and saved == rig and again == rig
            diff = {
                f"[{s}] {k}": (again[s][k], rig[s][k])
                for s in rig
                if isinstance(rig[s], dict)
                for k in rig[s]
                if again[s][k] != rig[s][k]
            }
            return ok, {"file": str(out), "diff_without_memory": diff}

        checks.step(f"round_trip_{name}", round_trip)

    def bad_meshes():
        bpy.ops.acqlab.reset_rig()
        group.rig_name = "bad mesh"
        group.filepath = ""
        found, ok = {}, True
        for make, must in ((_grid, "open mesh"), (_fin, "non-manifold")):
            obj = make(bpy)
            group.mesh_object = obj
            runs_before = sorted((work_dir / "runs").glob("*"))
            picked = group.object.preset
            sim = _error_of(bpy.ops.acqlab.translucency_simulate)
            chk = _error_of(bpy.ops.acqlab.translucency_check_mesh)
            found[must.replace("-", "_").replace(" mesh", "")] = {
                "simulate": sim, "check": chk, "report": group.mesh_report, "preset": picked,
            }  # fmt: skip
            ok = ok and must in sim and must in chk and must in group.mesh_report
            ok = ok and group.mesh_report.startswith("refused: ")
            ok = ok and picked == "mesh" and "watertight" in sim
            ok = ok and sorted((work_dir / "runs").glob("*")) == runs_before
            group.mesh_object = None
            bpy.data.objects.remove(obj)
        return ok, found

    checks.step("bad_meshes", bad_meshes)

    def open_mesh_file():
        # a rig file's mesh (no picked mesh): the engine refuses it when the capture plans
        path = work_dir / "open.obj"
        path.write_text(
            "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 10 10 0\nv 5 5 5\nf 1 2 5\nf 2 4 5\nf 4 3 5\nf 3 1 5\n",
            encoding="utf-8",
        )  # a pyramid without its base
        bpy.ops.acqlab.reset_rig()
        group.rig_name = "open mesh file"
        group.object.preset = "mesh"
        group.object.mesh_file = str(path)
        t0 = time.perf_counter()
        sim = _error_of(bpy.ops.acqlab.translucency_simulate)
        ok = "open mesh" in sim and "boundary edges" in sim and str(path.name) in sim
        return ok, {"simulate": sim, "seconds": time.perf_counter() - t0}

    checks.step("open_mesh_file", open_mesh_file)

    def closed_mesh():
        bpy.ops.acqlab.reset_rig()
        group.rig_name = "box"
        group.filepath = str(work_dir / "box.toml")  # the OBJ goes beside it
        obj = _inward_cube(bpy)
        group.mesh_object = obj
        chk = _error_of(bpy.ops.acqlab.translucency_check_mesh)
        rc = bpy.ops.acqlab.save_rig(filepath=str(work_dir / "box.toml"))
        rig = rigfile.load_rig(work_dir / "box.toml")
        mesh_file = Path(rig["object"]["mesh_file"])
        v, f = build_object(rig, work_dir)
        check_closed_manifold(v, f, "exported")
        lo, hi = v.min(0), v.max(0)
        ok = (
            not chk
            and rc == {"FINISHED"}
            and rig["object"]["preset"] == "mesh"
            and mesh_file.resolve() == (work_dir / "box_translucent.obj").resolve()
            and abs(rig["object"]["size_mm"] - 40.0) < 1e-4
            and np.allclose(hi - lo, [40.0, 20.0, 10.0], atol=1e-4)
            and np.allclose(0.5 * (lo + hi), 0.0, atol=1e-4)
            and volume(v, f) > 0
            and group.mesh_report.startswith("OK: inward box: closed 2-manifold, 8 vertices, 12 ")
        )
        report = group.mesh_report
        # loading that rig file again keeps the picked mesh; another rig file's object wins
        bpy.ops.acqlab.load_rig(filepath=str(work_dir / "box.toml"))
        kept = group.mesh_object == obj
        bpy.ops.acqlab.load_rig(filepath=str(ROOT / "scenes" / "translucency_sphere.toml"))
        ok = ok and kept and group.mesh_object is None and group.object.preset == "sphere"
        bpy.data.objects.remove(obj)
        return ok, {
            "mesh_file": str(mesh_file), "size_mm": rig["object"]["size_mm"],
            "extent_mm": (hi - lo).tolist(), "volume_mm3": volume(v, f),
            "report": report, "kept_on_reload": kept,
        }  # fmt: skip

    checks.step("closed_mesh", closed_mesh)

    state = {}
    known_answer = stages.resize(rigfile.load_rig(ROOT / "scenes" / KNOWN_ANSWER), "test")

    def cancel():
        # the asynchronous path, as in Blender's event loop: the panel shows the job's
        # progress and Cancel; Cancel keeps the finished frames
        group.filepath = ""
        group.mesh_object = None
        bridge.stage_rig(group, known_answer)
        jobs.SYNC_IN_BACKGROUND = False
        job = bpy.context.window_manager.acqlab_job
        try:
            rc = bpy.ops.acqlab.translucency_simulate()
            t0 = time.monotonic()
            while jobs.poll() is not None and job.fraction < 0.2:
                assert time.monotonic() - t0 < 120, "no progress"
                time.sleep(0.05)
            running = jobs.is_running()
            problems, stats, labels = [], {}, []
            layout = RecordingLayout(bpy, problems, stats, "main panel", labels)
            panels.VIEW3D_PT_acqlab_translucency.draw(SimpleNamespace(layout=layout), bpy.context)
            fraction = job.fraction
            cancelled = bpy.ops.acqlab.cancel_job()
            while jobs.poll() is not None:
                assert time.monotonic() - t0 < 120, "the job did not stop"
                time.sleep(0.05)
        finally:
            jobs.SYNC_IN_BACKGROUND = True
        frames = sorted(p.name for p in (Path(group.run_dir) / "capture").rglob("*.exr"))
        state["frames_kept"], state["cancelled_run"] = len(frames), group.run_dir
        ok = (
            rc == cancelled == {"FINISHED"}
            and running
            and not problems
            and stats.get("progress") == 1
            and job.title in labels
            and job.status == "CANCELLED"
        )
        return ok, {
            "fraction_at_cancel": fraction, "status": job.status, "error": job.error,
            "frames_kept": len(frames), "labels": labels[:6], "problems": problems,
        }  # fmt: skip

    checks.step("cancel", cancel)

    def pipeline():
        rig = known_answer
        group.filepath = ""
        group.mesh_object = None
        bridge.stage_rig(group, rig)
        ld = bpy.data.lights.new("lamp", "POINT")
        ld.energy, ld.shadow_soft_size = 20.0, 0.0
        lamp = bpy.data.objects.new("lamp", ld)
        lamp.location = (0.0, -0.08, 0.12)
        scene.collection.objects.link(lamp)
        state["lamp"] = lamp
        seconds = {}
        rcs = {}
        for verb in ("simulate", "fit", "validate", "import"):
            if verb == "fit":
                group.fit.n_median = rig["fit"]["n_median"] + 1  # a fit table: no new capture
            t0 = time.perf_counter()
            rcs[verb] = _error_of(getattr(bpy.ops.acqlab, f"translucency_{verb}")) or "FINISHED"
            seconds[verb] = round(time.perf_counter() - t0, 2)
            if rcs[verb] != "FINISHED":
                return False, {"failed": verb, "error": rcs[verb], "seconds": seconds}
        run_dir = Path(group.run_dir)
        capture = json.loads((run_dir / "capture" / "capture.json").read_text())
        fit_rig = rigfile.load_rig(run_dir / "fit.toml")
        obj = group.imported_object
        ng_name = obj.get("acqlab_group", "") if obj else ""
        img = bpy.data.images.get(obj.get("acqlab_radiosity_image", "")) if obj else None
        px = np.empty(len(img.pixels), np.float32) if img else np.zeros(4, np.float32)
        if img:
            img.pixels.foreach_get(px)
        rgb = px.reshape(-1, 4)[:, :3]
        state["obj"], state["pixels"] = obj, px
        mat = obj.data.materials[0] if obj else None
        groups = [n.node_tree.name for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup"]
        ok = (
            (run_dir / "capture" / "capture.json").is_file()
            and capture["complete"] is True
            and str(run_dir) == state.get("cancelled_run")  # the cancelled capture, resumed
            and (run_dir / "model" / "model.json").is_file()
            and fit_rig["fit"]["n_median"] == rig["fit"]["n_median"] + 1
            and Path(group.model_dir) == run_dir / "model"
            and "shadow edge: model" in group.validation_summary
            and obj is not None
            and obj.data.uv_layers.get("Atlas") is not None
            and ng_name.startswith("Hierarchical BSSRDF")
            and ng_name in bpy.data.node_groups
            and groups == [ng_name]
            and img is not None
            and img.is_float
            and bool(np.isfinite(rgb).all())
        )
        return ok, {
            "seconds": seconds, "run_dir": str(run_dir), "object": obj.name if obj else None,
            "faces": len(obj.data.polygons) if obj else 0, "node_group": ng_name,
            "image": [img.name, list(img.size)] if img else None,
            "lit_fraction": float((rgb.max(1) > 0).mean()),
            "validation": group.validation_summary.splitlines(),
            "frames_kept_by_cancel": state.get("frames_kept"), "capture_keys": sorted(capture),
        }  # fmt: skip

    if checks.step("pipeline", pipeline):

        def relight():
            lamp, obj = state["lamp"], state["obj"]
            bpy.context.view_layer.objects.active = obj
            problems: list = []
            layout = RecordingLayout(bpy, problems, {}, "main panel")
            panels.VIEW3D_PT_acqlab_translucency.draw(SimpleNamespace(layout=layout), bpy.context)
            lamp.location = (0.1, 0.0, 0.05)
            bpy.context.view_layer.update()
            rc = bpy.ops.acqlab.translucency_relight()
            img = bpy.data.images[obj["acqlab_radiosity_image"]]
            px = np.empty(len(img.pixels), np.float32)
            img.pixels.foreach_get(px)
            changed = float(np.abs(px - state["pixels"]).max())
            on = bpy.ops.acqlab.translucency_live() == {"FINISHED"} and ops.is_live()
            off = bpy.ops.acqlab.translucency_live() == {"FINISHED"} and not ops.is_live()
            sss = bpy.ops.acqlab.translucency_output(output="PRINCIPLED_SSS")
            back = bpy.ops.acqlab.translucency_output(output="MODEL")
            ok = rc == sss == back == {"FINISHED"} and changed > 0 and on and off
            ok = ok and not problems and obj["acqlab_output"] == "MODEL"
            return ok, {"max_change": changed, "live_on": on, "live_off": off,
                        "problems": problems}  # fmt: skip

        checks.step("relight", relight)
    entry.unregister()


if __name__ == "__main__" and len(sys.argv) > 2 and sys.argv[1] == "phase":
    import os

    phase(sys.argv[2])
    sys.stdout.flush()
    os._exit(0)  # skip Blender's atexit teardown: the report is written
