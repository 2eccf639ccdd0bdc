"""Blender integration: the built extension zip, installed and driven with the ``bpy`` module.

One zip is built per test session (``tools/build_extension.py --platforms linux-x64``). Blender
runs in two subprocesses that share a throwaway user folder (``BLENDER_USER_RESOURCES``, set
before ``import bpy``, so the user's own Blender config is never touched):

1. ``phase1``: install the zip with ``extensions.package_install_files`` and enable it; load a
   rig file with ``acqlab.load_rig``; save the rig again and the .blend; draw every panel with a
   recording layout; cycle unregister/register; a bad rig file; a job run synchronously; a job
   whose engine is killed with SIGKILL, then a job that works.
2. ``phase2``: a new process; read the saved preferences (which enables the extension, as
   Blender's startup does), open the .blend, check the staged rig, save it again; then
   Simulate → Analyse → Import and check the mesh, the plot image and the numbers.

This file is also the script those subprocesses run (``python test_blender_extension.py
phase1 ...``); each phase writes a JSON report that the tests below read.

About the event loop: the ``bpy`` module has none, so ``bpy.app.timers`` never fire. Operators
run jobs synchronously there (the add-on's own background mode). For the SIGKILL test the
add-on's asynchronous path is kept (``jobs.SYNC_IN_BACKGROUND = False``) and the timer function
``jobs.poll`` is called in a loop by the test, as Blender's event loop would.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import tomllib
from pathlib import Path

from blender_helpers import (
    EXT_ID,
    MODULE,
    ROOT,
    Checks,
    build_extension_zip,
    check,
    draw_all_panels,
    needs_bpy,
    phase_dirs,
    run_phase,
    undocumented_properties,
)

PHASE_TIMEOUT_S = 900

# The rig of these tests: every table has non-default values; floats that single precision
# cannot hold exactly; a seed above 2^31; a str_list. Small enough to simulate in seconds.
TEST_RIG = {
    "schema": 1,
    "kind": "slanted_edge",
    "name": "Blender test rig",
    "seed": 3000000001,
    "target": {
        "edge_angle_deg": 100.0,
        "slant_deg": 4.3,
        "orientation": "vertical",
        "edge_length_mm": 30.0,
        "face_width_mm": 12.5,
        "distance_mm": 612.5,
        "albedo": 0.33,
        "offset_x_mm": 0.0,
        "offset_y_mm": 0.0,
        "yaw_deg": 1.5,
    },
    "scanner": {
        "mode": "known_answer",
        "grid_cols": 72,
        "grid_rows": 64,
        "spacing_mm": 0.17,
        "laser_sigma_mm": 0.11,
    },
    "known_answer": {"psf_sigma_mm": 0.1, "noise_mm": 0.003},
    "postprocess": {"smoothing_weight": 0.45},
    "analysis": {"estimator": "lsf"},
    "series": {
        "type": "sweep",
        "parameter": "known_answer.psf_sigma_mm",
        "values": ["0.08", "0.12"],
        "scans": 1,
    },
}

# A physical (Mitsuba-rendered) scanner small enough for about a second per scan, three scans:
# slow enough to cancel after the first.
CANCEL_RIG = {
    "schema": 1,
    "kind": "slanted_edge",
    "name": "Blender cancel test",
    "seed": 5,
    "target": {"face_width_mm": 10.0, "edge_length_mm": 20.0},
    "scanner": {
        "camera_width_px": 96,
        "camera_height_px": 72,
        "sweep_positions": 72,
        "fov_deg": 2.4,
    },
    "series": {"type": "repeatability", "scans": 3},
}


# =============================================================================================
# pytest side


if "pytest" in sys.modules:
    import pytest

    pytestmark = needs_bpy()

    @pytest.fixture(scope="session")
    def extension_zip() -> Path:
        """The linux-x64 extension zip, built once per test session with Blender's tool."""
        return build_extension_zip()

    def _run_phase(phase: str, user_dir: Path, *args: str) -> dict:
        report_path = Path(args[-1]) / f"{phase}.json"
        return run_phase(__file__, [phase, *args], user_dir, report_path, PHASE_TIMEOUT_S)

    @pytest.fixture(scope="module")
    def blender(extension_zip, tmp_path_factory) -> dict:
        user, work = phase_dirs(tmp_path_factory, "blender")
        t0 = time.perf_counter()
        phase1 = _run_phase("phase1", user, str(extension_zip), str(work))
        phase2 = (
            _run_phase("phase2", user, str(work))
            if phase1.get("checks", {}).get("install", {}).get("ok")
            else {"checks": {}}
        )
        return {"phase1": phase1, "phase2": phase2, "seconds": time.perf_counter() - t0}

    def _check(blender: dict, phase: str, name: str):
        return check(blender[phase], name, phase)

    def test_build_script_makes_a_valid_zip(extension_zip):
        import zipfile

        with zipfile.ZipFile(extension_zip) as zf:
            names = zf.namelist()
            manifest = tomllib.loads(zf.read("blender_manifest.toml").decode())
        assert "__init__.py" in names and "blender_addon/__init__.py" in names
        assert "engine/__init__.py" in names and not any(n.startswith("tests/") for n in names)
        assert any(n.startswith("wheels/mitsuba-") for n in names)
        # the translucency rig builds its objects in Blender's Python too (staged validation)
        assert any(n.startswith("wheels/fast_simplification-") for n in names)
        assert not any("win_amd64" in n or "macosx" in n for n in names)
        assert not any(n.startswith("wheels/numpy") for n in names)
        sys.path.insert(0, str(ROOT))
        from engine import __version__

        assert manifest["version"] == __version__ and manifest["id"] == EXT_ID

    def test_install_and_enable(blender):
        detail = _check(blender, "phase1", "install")["detail"]
        assert "mitsuba" in detail["site_packages"]

    def test_fresh_staging_is_the_engine_default_rig(blender):
        _check(blender, "phase1", "defaults_match_engine")

    def test_load_rig_operator_and_save_equal_the_original(blender):
        _check(blender, "phase1", "load_rig")
        _check(blender, "phase1", "save_rig_roundtrip")

    def test_panels_draw_with_valid_names(blender):
        for phase in ("phase1", "phase2"):
            detail = _check(blender, phase, "panels")["detail"]
            assert detail["checked"] > 40, detail

    def test_every_property_has_a_name_and_a_description(blender):
        _check(blender, "phase1", "property_docs")

    def test_unregister_register_twice_leaves_nothing_stale(blender):
        _check(blender, "phase1", "register_cycles")

    def test_target_object_placement_goes_into_the_rig(blender):
        _check(blender, "phase1", "object_placement")

    def test_scan_mesh_keeps_holes_and_faces_the_scanner(blender):
        _check(blender, "phase1", "scan_mesh")

    def test_bad_rig_file_reports_and_cancels(blender):
        _check(blender, "phase1", "bad_rig")

    def test_job_runs_synchronously_in_background(blender):
        _check(blender, "phase1", "sync_job")

    def test_killed_engine_fails_cleanly_and_next_job_works(blender):
        _check(blender, "phase1", "killed_job")
        _check(blender, "phase1", "job_after_kill")

    def test_blend_reopened_in_new_process_keeps_the_rig(blender):
        _check(blender, "phase2", "enabled_from_preferences")
        _check(blender, "phase2", "staging_after_reopen")
        _check(blender, "phase2", "save_rig_after_reopen")

    def test_cancel_keeps_finished_frames_and_simulate_resumes(blender):
        _check(blender, "phase2", "cancel_and_resume")

    def test_slanted_edge_simulate_analyse_import(blender):
        _check(blender, "phase2", "simulate")
        _check(blender, "phase2", "analyse")
        detail = _check(blender, "phase2", "import")["detail"]
        assert detail["vertices"] == detail["valid_points"] > 1000
        _check(blender, "phase2", "panels_with_results")


# =============================================================================================
# Blender side (runs in the subprocesses; imports bpy)


def _toml_text(rig: dict) -> str:
    from engine.rigfile import dumps_rig, validate_rig  # the repository's engine

    return dumps_rig(validate_rig(rig))


def _expect_error(bpy, fn) -> str:
    try:
        fn()
    except RuntimeError as exc:  # bpy.ops raises on an operator's ERROR report
        return str(exc)
    return ""


def _addon_classes(bpy) -> list[str]:
    return sorted(n for n in dir(bpy.types) if n.startswith(("ACQLAB_", "VIEW3D_PT_acqlab")))


def _frames(index: Path) -> int:
    try:
        return len(json.loads(index.read_text())["frames"])
    except (OSError, ValueError, KeyError):
        return 0


def _handler_count(bpy) -> int:
    lists = (getattr(bpy.app.handlers, n) for n in dir(bpy.app.handlers) if not n.startswith("_"))
    return sum(len(h) for h in lists if isinstance(h, list))


def phase1(zip_path: str, work: str) -> None:
    work_dir = Path(work)
    checks = Checks(work_dir / "phase1.json")
    sys.path.insert(0, str(ROOT))  # the repository's engine, to write the reference rig
    rig_file = work_dir / "rig.toml"
    rig_file.write_text(_toml_text(TEST_RIG))
    import bpy

    def install():
        result = bpy.ops.extensions.package_install_files(
            filepath=zip_path, repo="user_default", enable_on_install=True
        )
        enabled = MODULE in bpy.context.preferences.addons
        site = (
            Path(bpy.utils.user_resource("EXTENSIONS"))
            / ".local"
            / "lib"
            / (f"python{sys.version_info.major}.{sys.version_info.minor}")
            / "site-packages"
        )
        bpy.ops.wm.save_userpref()
        return (
            result == {"FINISHED"} and enabled and hasattr(bpy.types.Scene, "acqlab"),
            {
                "result": sorted(result),
                "enabled": enabled,
                "site_packages": sorted(p.name for p in site.iterdir()) if site.is_dir() else [],
            },
        )

    if not checks.step("install", install):
        return
    import importlib

    addon = importlib.import_module(f"{MODULE}.blender_addon")
    entry = importlib.import_module(MODULE)
    jobs = importlib.import_module(f"{MODULE}.blender_addon.jobs")
    scene = bpy.context.scene

    def defaults():
        # a fresh scene's staging is the engine's default rig, by construction
        bridge = importlib.import_module(f"{MODULE}.blender_addon.rig_bridge")
        rigfile = importlib.import_module(f"{MODULE}.engine.rigfile")
        staged = bridge.staged_rig(scene.acqlab.slanted_edge)
        default = rigfile.validate_rig(rigfile.default_rig("slanted_edge"))
        return staged == default, {"staged": staged, "default": default}

    checks.step("defaults_match_engine", defaults)

    def load():
        result = bpy.ops.acqlab.load_rig(filepath=str(rig_file))
        se = scene.acqlab.slanted_edge
        ok = (
            result == {"FINISHED"}
            and se.rig_name == TEST_RIG["name"]
            and se.target.edge_angle_deg == 100.0
            and se.series.type == "sweep"
            and se.scanner.mode == "known_answer"
        )
        return ok, {"result": sorted(result), "values": se.series.values_value}

    checks.step("load_rig", load)

    def roundtrip():
        bpy.ops.acqlab.slanted_edge_create_target()
        out = work_dir / "saved.toml"
        bpy.ops.acqlab.save_rig(filepath=str(out))
        a, b = tomllib.loads(rig_file.read_text()), tomllib.loads(out.read_text())
        return a == b, {"original": a, "saved": b}

    checks.step("save_rig_roundtrip", roundtrip)

    def object_placement():
        from mathutils import Matrix, Vector

        se = scene.acqlab.slanted_edge
        obj, scanner = se.target_object, se.scanner_object
        rel = scanner.matrix_world.inverted() @ obj.matrix_world
        turned = rel.to_3x3() @ Matrix.Rotation(math.radians(1.0), 3, "Z")  # about its own z
        moved = Matrix.Translation(rel.translation + Vector((0.005, -0.002, 0.01)))
        obj.matrix_world = scanner.matrix_world @ moved @ turned.to_4x4()
        out = work_dir / "moved.toml"
        bpy.ops.acqlab.save_rig(filepath=str(out))
        got = tomllib.loads(out.read_text())["target"]
        want = dict(
            TEST_RIG["target"], offset_x_mm=5.0, offset_y_mm=-2.0, distance_mm=602.5, slant_deg=5.3
        )
        moved_ok = all(
            math.isclose(got[k], v, abs_tol=1e-3) if isinstance(v, float) else got[k] == v
            for k, v in want.items()
        )
        unchanged_exact = got["yaw_deg"] == 1.5 and got["edge_angle_deg"] == 100.0
        # loading the rig file again puts the object back where the file says
        bpy.ops.acqlab.load_rig(filepath=str(rig_file))
        bpy.context.view_layer.update()
        back = scanner.matrix_world.inverted() @ obj.matrix_world
        back_ok = all(
            abs(a - b) < 1e-5
            for ra, rb in zip(back, rel, strict=True)
            for a, b in zip(ra, rb, strict=True)
        )
        return moved_ok and unchanged_exact and back_ok, {"saved": got, "back_ok": back_ok}

    checks.step("object_placement", object_placement)

    def scan_mesh():
        import numpy as np

        slanted_edge = importlib.import_module(f"{MODULE}.blender_addon.rigs.slanted_edge.build")
        h, w = 7, 9
        ys, xs = np.mgrid[0:h, 0:w]
        points = np.stack([xs * 0.5, (h - ys) * 0.5, -600.0 + 0 * xs], axis=-1).astype(float)
        for r, c in ((2, 3), (5, 0), (5, 1), (0, 8)):
            points[r, c] = np.nan
        valid = np.isfinite(points).all(axis=-1)
        counts = [
            int(valid[r : r + 2, c : c + 2].sum()) for r in range(h - 1) for c in range(w - 1)
        ]
        mesh = slanted_edge.build_scan_mesh("test scan", points)
        sizes = sorted(len(p.vertices) for p in mesh.polygons)
        normals_z = [p.normal.z for p in mesh.polygons]
        ok = (
            len(mesh.vertices) == int(valid.sum())
            and sizes.count(4) == counts.count(4)
            and sizes.count(3) == counts.count(3)
            and all(z > 0.99 for z in normals_z)
        )
        bpy.data.meshes.remove(mesh)
        return ok, {"sizes": sizes, "counts": counts}

    checks.step("scan_mesh", scan_mesh)
    prefs = bpy.context.preferences.addons[MODULE].preferences
    checks.step("panels", lambda: draw_all_panels(bpy, addon, prefs))

    def property_docs():
        missing, count = undocumented_properties(bpy, addon)
        return not missing and count > 60, {"missing": missing, "checked": count}

    checks.step("property_docs", property_docs)

    def bad_rig():
        bad = work_dir / "bad.toml"
        text = rig_file.read_text().replace("edge_angle_deg = 100.0", "edge_angle_deg = 200.0")
        bad.write_text(text.replace("[target]", "[target]\nedge_angel_deg = 1.0"))
        message = _expect_error(bpy, lambda: bpy.ops.acqlab.load_rig(filepath=str(bad)))
        # the operator itself, with a stand-in self that collects the reports
        from types import SimpleNamespace

        reports = []
        fake = SimpleNamespace(filepath=str(bad), report=lambda kind, text: reports.append(text))
        result = bpy.types.ACQLAB_OT_load_rig.execute(fake, bpy.context)
        unchanged = scene.acqlab.slanted_edge.target.edge_angle_deg == 100.0
        ok = (
            result == {"CANCELLED"}
            and "edge_angle_deg = 200.0" in message
            and any("edge_angel_deg" in r for r in reports)
            and unchanged
        )
        return ok, {"message": message, "reports": reports, "result": sorted(result)}

    checks.step("bad_rig", bad_rig)

    def register_cycles():
        before = _addon_classes(bpy)
        handlers = _handler_count(bpy)
        # a running job (asynchronous path) must be ended by unregister, with its timer
        jobs.SYNC_IN_BACKGROUND = False
        bpy.ops.acqlab.doctor()
        process = jobs.current().process
        timer_was_on = bpy.app.timers.is_registered(jobs._timer)
        states = []
        for _ in range(2):
            entry.unregister()
            states.append(
                {
                    "classes": _addon_classes(bpy),
                    "scene_prop": hasattr(bpy.types.Scene, "acqlab"),
                    "wm_prop": hasattr(bpy.types.WindowManager, "acqlab_job"),
                    "timer": bpy.app.timers.is_registered(jobs._timer),
                    "job": jobs.is_running(),
                }
            )
            entry.register()
        jobs.SYNC_IN_BACKGROUND = True
        after = _addon_classes(bpy)
        ok = (
            timer_was_on
            and process.poll() is not None
            and all(
                not s["classes"]
                and not s["scene_prop"]
                and not s["wm_prop"]
                and not s["timer"]
                and not s["job"]
                for s in states
            )
            and before == after
            and _handler_count(bpy) == handlers
            and scene.acqlab.slanted_edge.target.edge_angle_deg == 100.0
        )
        return ok, {"before": before, "after": after, "unregistered": states}

    checks.step("register_cycles", register_cycles)

    def sync_job():
        result = bpy.ops.acqlab.doctor()
        job = bpy.context.window_manager.acqlab_job
        return (
            result == {"FINISHED"} and job.status == "DONE" and "variant" in job.result,
            {"status": job.status, "result": job.result, "error": job.error},
        )

    checks.step("sync_job", sync_job)

    def killed_job():
        import signal

        jobs.SYNC_IN_BACKGROUND = False
        try:
            result = bpy.ops.acqlab.doctor()
            job = jobs.current()
            os.kill(job.process.pid, signal.SIGKILL)
            t0 = time.monotonic()
            while jobs.poll() is not None:  # what the timer does in Blender's event loop
                assert time.monotonic() - t0 < 60, "the poll never saw the process end"
                time.sleep(0.05)
        finally:
            jobs.SYNC_IN_BACKGROUND = True
        state = bpy.context.window_manager.acqlab_job
        ok = (
            result == {"FINISHED"}
            and state.status == "FAILED"
            and "SIGKILL" in state.error
            and not jobs.is_running()
            and not bpy.app.timers.is_registered(jobs._timer)
        )
        drawn_ok, drawn = draw_all_panels(bpy, addon)
        return ok and drawn_ok, {
            "status": state.status,
            "error": state.error,
            "panel_problems": drawn["problems"],
        }

    checks.step("killed_job", killed_job)

    def job_after_kill():
        result = bpy.ops.acqlab.doctor()
        state = bpy.context.window_manager.acqlab_job
        return (
            result == {"FINISHED"} and state.status == "DONE",
            {"status": state.status, "error": state.error},
        )

    checks.step("job_after_kill", job_after_kill)

    def save_blend():
        bpy.ops.wm.save_as_mainfile(filepath=str(work_dir / "scene.blend"))
        return (work_dir / "scene.blend").is_file(), None

    checks.step("save_blend", save_blend)


def phase2(work: str) -> None:
    work_dir = Path(work)
    checks = Checks(work_dir / "phase2.json")
    import bpy

    def enable():
        if bpy.app.version >= (4, 3, 0):
            bpy.ops.wm.read_userpref()  # the bpy module starts with factory preferences
        else:  # bpy 4.2.0 as a module segfaults in read_userpref, even on empty preferences
            # (measured 2026-12-15, no extension involved): enable the installed copy instead
            bpy.ops.preferences.addon_enable(module=MODULE)
        return MODULE in bpy.context.preferences.addons and hasattr(bpy.types.Scene, "acqlab")

    if not checks.step("enabled_from_preferences", lambda: (enable(), None)):
        return
    import importlib

    addon = importlib.import_module(f"{MODULE}.blender_addon")
    bridge = importlib.import_module(f"{MODULE}.blender_addon.rig_bridge")
    rigfile = importlib.import_module(f"{MODULE}.engine.rigfile")
    bpy.ops.wm.open_mainfile(filepath=str(work_dir / "scene.blend"))
    rig_file = work_dir / "rig.toml"
    original = rigfile.load_rig(rig_file)

    def staging():
        se = bpy.context.scene.acqlab.slanted_edge
        staged = bridge.staged_rig(se, root=work_dir)
        ok = staged == original and se.target_object is not None and se.seed < 0
        return ok, {"staged": staged, "original": original}

    checks.step("staging_after_reopen", staging)

    def save_again():
        out = work_dir / "saved_after_reopen.toml"
        result = bpy.ops.acqlab.save_rig(filepath=str(out))
        a, b = tomllib.loads(rig_file.read_text()), tomllib.loads(out.read_text())
        return result == {"FINISHED"} and a == b, {"saved": b}

    checks.step("save_rig_after_reopen", save_again)
    checks.step("panels", lambda: draw_all_panels(bpy, addon))

    scene = bpy.context.scene
    scene.acqlab.output_dir = str(work_dir / "runs")
    se = scene.acqlab.slanted_edge

    def simulate():
        result = bpy.ops.acqlab.slanted_edge_simulate()
        capture = Path(se.run_dir) / "capture" / "capture.json"
        job = bpy.context.window_manager.acqlab_job
        return (
            result == {"FINISHED"} and capture.is_file() and job.status == "DONE",
            {"run_dir": se.run_dir, "error": job.error},
        )

    checks.step("simulate", simulate)

    def analyse():
        result = bpy.ops.acqlab.slanted_edge_analyse()
        job = bpy.context.window_manager.acqlab_job
        model = Path(se.run_dir) / "model" / "model.json"
        return (
            result == {"FINISHED"} and model.is_file() and se.results.has_results,
            {"error": job.error, "message": job.message},
        )

    checks.step("analyse", analyse)

    def import_results():
        result = bpy.ops.acqlab.slanted_edge_import()
        model = json.loads((Path(se.run_dir) / "model" / "model.json").read_text())
        summary = model["results"]["summary"]
        first = model["results"]["scans"][0]
        scanio = importlib.import_module(f"{MODULE}.engine.rigs.slanted_edge.scanio")
        points = scanio.read_scan(first["scan_file"])
        valid = int(__import__("numpy").isfinite(points).all(axis=-1).sum())
        obj = bpy.data.objects.get(f"AcqLab Scan {first['id']}")
        mtf_path = model["results"]["plots"]["mtf"]
        images = [im for im in bpy.data.images if bpy.path.abspath(im.filepath) == mtf_path]
        res = se.results

        def same(a, b):
            if b is None:
                return math.isnan(a)
            return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9)

        numbers = {
            k: (getattr(res, k), summary[k])
            for k in (
                "mtf50_cyc_per_mm",
                "mtf10_cyc_per_mm",
                "mtf_at_nyquist",
                "nyquist_cyc_per_mm",
            )
        }
        numbers_ok = all(same(a, b) for a, b in numbers.values())
        ok = (
            result == {"FINISHED"}
            and obj is not None
            and len(images) == 1
            and len(obj.data.vertices) == valid
            and len(obj.data.polygons) > 0
            and numbers_ok
            and res.points_used == summary["points_used"]
            and any(p.name == "mtf" and p.image == images[0] for p in res.plots)
        )
        return ok, {
            "vertices": len(obj.data.vertices) if obj else None,
            "valid_points": valid,
            "polygons": len(obj.data.polygons) if obj else None,
            "numbers": numbers,
            "images": [im.name for im in images],
        }

    checks.step("import", import_results)

    def panels_with_results():
        ok, detail = draw_all_panels(bpy, addon)
        return ok and "VIEW3D_PT_acqlab_slanted_edge_plots" in detail["drawn"], detail

    checks.step("panels_with_results", panels_with_results)

    def cancel_and_resume():
        jobs = importlib.import_module(f"{MODULE}.blender_addon.jobs")
        rig_path = work_dir / "cancel_rig.toml"
        rig_path.write_text(rigfile.dumps_rig(rigfile.validate_rig(CANCEL_RIG)))
        bpy.ops.acqlab.load_rig(filepath=str(rig_path))
        jobs.SYNC_IN_BACKGROUND = False
        try:
            bpy.ops.acqlab.slanted_edge_simulate()
            index = Path(se.run_dir) / "capture" / "capture.json"
            t0 = time.monotonic()
            while jobs.poll() is not None and _frames(index) < 1:  # the timer's work
                assert time.monotonic() - t0 < 300, "no frame finished in 300 s"
                time.sleep(0.01)
            cancelled = bpy.ops.acqlab.cancel_job()
            while jobs.poll() is not None:
                time.sleep(0.02)
        finally:
            jobs.SYNC_IN_BACKGROUND = True
        state = bpy.context.window_manager.acqlab_job
        status, kept = state.status, _frames(index)
        first = json.loads(index.read_text())["frames"][0]
        resumed = bpy.ops.acqlab.slanted_edge_simulate()
        final = json.loads(index.read_text())
        ok = (
            cancelled == {"FINISHED"}
            and status == "CANCELLED"
            and 1 <= kept < 3
            and resumed == {"FINISHED"}
            and final["complete"]
            and len(final["frames"]) == 3
            and final["frames"][0] == first
        )
        return ok, {"status": status, "kept": kept, "error": state.error}

    checks.step("cancel_and_resume", cancel_and_resume)


if __name__ == "__main__":
    phase = sys.argv[1]
    if phase == "phase1":
        phase1(sys.argv[2], sys.argv[3])
    elif phase == "phase2":
        phase2(sys.argv[2])
    else:
        raise SystemExit(f"unknown phase {phase!r}")
    sys.stdout.flush()
    os._exit(0)  # skip Blender's atexit teardown: the report is written
