"""The per-rig Blender template: one record per engine kind, schema ↔ properties, registration,
``active_when``, the job path, the lab's parallel settings.

One subprocess (``python test_blender_rigs.py phase WORK``) imports the ``bpy`` module with a
throwaway user folder (``BLENDER_USER_RESOURCES``), loads this repository as the package
``acquisition_lab`` (as Blender loads an extension, relative imports included) and registers it
— no zip is built, so this runs in seconds. Each check is written to a JSON report that the
tests below read.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

from blender_helpers import (
    ROOT,
    Checks,
    check,
    draw_all_panels,
    needs_bpy,
    phase_dirs,
    run_phase,
    undocumented_properties,
)

PACKAGE = "acquisition_lab"


if "pytest" in sys.modules:
    import pytest

    pytestmark = needs_bpy()

    @pytest.fixture(scope="module")
    def report(tmp_path_factory) -> dict:
        user, work = phase_dirs(tmp_path_factory, "blender_rigs")
        return run_phase(__file__, ["phase", str(work)], user, work / "phase.json", 600)

    def test_one_blender_record_per_engine_kind(report):
        check(report, "records")

    def test_extension_init_names_no_rig():
        text = (ROOT / "blender_addon" / "__init__.py").read_text()
        sys.path.insert(0, str(ROOT))
        from engine import rigs

        assert not [k for k in rigs.kind_names() if k in text]

    @pytest.mark.parametrize("kind", ["slanted_edge", "light_source"])
    def test_schema_blender_round_trip(report, kind):
        check(report, f"round_trip_{kind}")

    def test_blend_save_and_reopen_keeps_every_rig(report):
        check(report, "reopen")

    def test_records_register_and_unregister_cleanly(report):
        check(report, "register_cycles")

    def test_active_when_greys_out_what_the_schema_says(report):
        detail = check(report, "active_when")["detail"]
        assert detail["greyed"] > 10 and detail["compared"] > 100, detail

    def test_panels_draw_with_valid_names(report):
        detail = check(report, "panels")["detail"]
        assert detail["checked"] > 40, detail

    def test_job_buttons_pass_workers_and_dask_scheduler(report):
        check(report, "parallel_settings")

    def test_analyse_refits_with_the_staged_analysis(report):
        check(report, "refit")

    def test_every_property_has_a_name_and_a_description(report):
        check(report, "property_docs")


# =============================================================================================
# subprocess side


def nondefault_rig(kind: str) -> dict:
    """A valid rig whose every key differs from the schema's default."""
    from engine import rigs
    from engine.rigfile import default_rig

    rig = default_rig(kind, "Round trip", 3000000001)
    for section, fields in rigs.get_kind(kind).schema.items():
        for key, f in fields.items():
            d = f.default
            if f.kind in ("float", "int", "float_list"):
                lo = f.min if f.min is not None else -10.0
                hi = f.max if f.max is not None else 10.0
            if f.kind == "float":
                v = float(f"{lo + (hi - lo) * 0.37:.6g}")
                rig[section][key] = v if v != d else float(f"{lo + (hi - lo) * 0.41:.6g}")
            elif f.kind == "int":
                v = int(lo + (hi - lo) // 3)
                rig[section][key] = v if v != d else v + 1
            elif f.kind == "bool":
                rig[section][key] = not d
            elif f.kind == "str" and f.choices:
                rig[section][key] = next(c for c in f.choices if c != d)
            elif f.kind == "path":
                rig[section][key] = "inputs/other_" + d
            elif f.kind == "float_list":
                rig[section][key] = [lo + (hi - lo) * 0.6, lo + (hi - lo) * 0.8]
            elif f.kind == "str_list":
                rig[section][key] = ["0.5", "0.25"]
            else:
                rig[section][key] = d + "x"
    return rig


class ActiveLayout:
    """A layout stand-in that records, for every ``prop``, whether its row is active."""

    def __init__(self, records: list, parent=None):
        object.__setattr__(self, "_records", records)
        object.__setattr__(self, "_parent", parent)
        object.__setattr__(self, "active", True)
        object.__setattr__(self, "enabled", True)

    def __setattr__(self, name, value):
        object.__setattr__(self, name, value)

    def effective(self) -> bool:
        node = self
        while node is not None:
            if not node.active or not node.enabled:
                return False
            node = node._parent
        return True

    def prop(self, data, prop, *args, **kwargs):
        self._records.append((data, prop, self.effective()))

    def operator(self, *args, **kwargs):
        return type("Op", (), {})()

    def __getattr__(self, name):
        return lambda *a, **k: ActiveLayout(self._records, self)


def _load_package():
    spec = importlib.util.spec_from_file_location(
        PACKAGE, ROOT / "__init__.py", submodule_search_locations=[str(ROOT)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = module
    spec.loader.exec_module(module)
    return module


def phase(work: str) -> None:
    sys.path.insert(0, str(ROOT))  # the repository's engine, for the reference rigs
    import bpy

    work_dir = Path(work)
    checks = Checks(work_dir / "phase.json")
    entry = _load_package()
    entry.register()
    import importlib

    addon = importlib.import_module(f"{PACKAGE}.blender_addon")
    rig_registry = importlib.import_module(f"{PACKAGE}.blender_addon.rigs")
    bridge = importlib.import_module(f"{PACKAGE}.blender_addon.rig_bridge")
    template = importlib.import_module(f"{PACKAGE}.blender_addon.rig_template")
    jobs = importlib.import_module(f"{PACKAGE}.blender_addon.jobs")
    engine_rigs = importlib.import_module(f"{PACKAGE}.engine.rigs")
    rigfile = importlib.import_module(f"{PACKAGE}.engine.rigfile")
    kinds = engine_rigs.kind_names()
    scene = bpy.context.scene
    scene.acqlab.output_dir = str(work_dir / "runs")

    def records():
        found = [r.kind for r in rig_registry.RIGS]
        ok = sorted(found) == sorted(kinds) and len(found) == len(set(found))
        ok = ok and all(
            isinstance(r, template.BlenderRig) and rig_registry.get(r.kind) is r
            for r in rig_registry.RIGS
        )
        return ok, {"records": found, "engine_kinds": kinds}

    checks.step("records", records)

    staged_rigs = {}
    for kind in kinds:

        def round_trip(kind=kind):
            rig = rigfile.validate_rig(nondefault_rig(kind))
            default = rigfile.validate_rig(rigfile.default_rig(kind, "Round trip", 3000000001))
            same = [
                f"[{s}] {k}"
                for s in rig
                if isinstance(rig[s], dict)
                for k in rig[s]
                if rig[s][k] == default[s][k]
            ]
            group = getattr(scene.acqlab, kind)
            bridge.stage_rig(group, rig)
            group.source_json = ""  # no memory of the exact values: Blender's own must do
            back = bridge.rig_dict(group)
            staged = bridge.staged_rig(group)
            staged_rigs[kind] = rig
            bridge.stage_rig(group, rig)
            diff = {
                f"[{s}] {k}": (rig[s][k], back[s][k])
                for s in rig
                if isinstance(rig[s], dict)
                for k in rig[s]
                if rig[s][k] != back[s].get(k)
            }
            return not same and not diff and staged == rig, {"defaults_left": same, "diff": diff}

        checks.step(f"round_trip_{kind}", round_trip)

    def reopen():
        ls = scene.acqlab.light_source
        ls.model_dir = "/tmp/some/model"
        ls.import_mode = "plain"
        ls.strength = 2.5
        path = work_dir / "rigs.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(path))
        bpy.ops.wm.read_homefile(use_empty=True)
        bpy.ops.wm.open_mainfile(filepath=str(path))
        sc = bpy.context.scene
        got = {k: bridge.staged_rig(getattr(sc.acqlab, k)) for k in staged_rigs}
        ls = sc.acqlab.light_source
        extras = (ls.model_dir, ls.import_mode, round(ls.strength, 4))
        ok = got == staged_rigs and extras == ("/tmp/some/model", "plain", 2.5)
        return ok and not hasattr(bpy.types.Scene, "acqlab_light"), {"extras": extras}

    checks.step("reopen", reopen)
    scene = bpy.context.scene
    scene.acqlab.output_dir = str(work_dir / "runs")

    def register_cycles():
        states = []
        for _ in range(2):
            entry.unregister()
            states.append(
                {
                    r.kind: [c.__name__ for c in r.classes if getattr(c, "is_registered", False)]
                    + [c.__name__ for c in r.classes if hasattr(bpy.types, c.__name__)]
                    for r in rig_registry.RIGS
                }
            )
            entry.register()
        registered = {
            r.kind: all(getattr(c, "is_registered", False) for c in r.classes)
            for r in rig_registry.RIGS
        }
        ops_ok = all(
            hasattr(getattr(bpy.ops, c.bl_idname.split(".")[0]), c.bl_idname.split(".")[1])
            for r in rig_registry.RIGS
            for c in r.operator_classes
        )
        ok = all(not any(s.values()) for s in states) and all(registered.values()) and ops_ok
        return ok, {"after_unregister": states, "registered": registered}

    checks.step("register_cycles", register_cycles)

    def active_when():
        compared = greyed = 0
        problems = []
        for rec in rig_registry.RIGS:
            kind = rec.kind
            scene.acqlab.kind = kind
            group = getattr(scene.acqlab, kind)
            schema = engine_rigs.get_kind(kind).schema
            controls = sorted(
                {
                    p
                    for fields in schema.values()
                    for f in fields.values()
                    for p, _ in f.active_when or ()
                }
            )
            for path in controls:
                section, _, key = path.partition(".")
                control = schema[section][key]
                choices = control.choices or ((False, True) if control.kind == "bool" else ())
                for choice in choices:
                    setattr(getattr(group, section), key, choice)
                    rig = bridge.rig_dict(group)
                    records: list = []
                    for panel in rec.panel_classes:
                        if issubclass(panel, bpy.types.Panel) and panel.poll(bpy.context):
                            fake = type("P", (), {"layout": ActiveLayout(records)})()
                            panel.draw(fake, bpy.context)
                    for data, prop, active in records:
                        fields = getattr(type(data), "acqlab_fields", None)
                        if fields is None or prop not in fields:
                            continue
                        want = rigfile.field_active(fields[prop], rig)
                        compared += 1
                        greyed += not active
                        if active != want:
                            problems.append(f"{path}={choice}: {prop} drawn {active}, want {want}")
            bridge.stage_rig(group, rigfile.validate_rig(rigfile.default_rig(kind)))
        scene.acqlab.kind = kinds[0]
        return not problems, {"problems": problems[:20], "compared": compared, "greyed": greyed}

    checks.step("active_when", active_when)

    def panels():
        total = {"checked": 0, "problems": [], "drawn": []}
        for kind in kinds:
            scene.acqlab.kind = kind
            ok, detail = draw_all_panels(bpy, addon)
            total["checked"] += detail["checked"]
            total["problems"] += detail["problems"]
            total["drawn"] += detail["drawn"]
        scene.acqlab.kind = kinds[0]
        return not total["problems"], total

    checks.step("panels", panels)

    def parallel_settings():
        captured = []
        real_start, jobs.start = jobs.start, captured.append
        jobs.SYNC_IN_BACKGROUND = False
        try:
            assert bpy.ops.acqlab.slanted_edge_simulate() == {"FINISHED"}
            scene.acqlab.workers = 3
            scene.acqlab.dask_scheduler = "tcp://scheduler:8786"
            assert bpy.ops.acqlab.light_source_simulate() == {"FINISHED"}
            assert bpy.ops.acqlab.run_rig() == {"FINISHED"}
        finally:
            jobs.start = real_start
            jobs.SYNC_IN_BACKGROUND = True
            scene.acqlab.workers = 1
            scene.acqlab.dask_scheduler = ""
        plain, parallel, run = (s.args for s in captured)
        ok = (
            plain[0] == "simulate"
            and "--workers" not in plain
            and "--dask-scheduler" not in plain
            and parallel[0] == "simulate"
            and parallel[-4:] == ["--workers", "3", "--dask-scheduler", "tcp://scheduler:8786"]
            and run[0] == "run"
            and "--workers" in run
        )
        return ok, {"args": [plain, parallel, run]}

    checks.step("parallel_settings", parallel_settings)

    def refit():
        se = scene.acqlab.slanted_edge
        captured = []
        real_start, jobs.start = jobs.start, captured.append
        jobs.SYNC_IN_BACKGROUND = False
        try:
            se.run_dir = ""
            message = ""
            try:
                bpy.ops.acqlab.slanted_edge_analyse()
            except RuntimeError as exc:
                message = str(exc)
            assert bpy.ops.acqlab.slanted_edge_simulate() == {"FINISHED"}
            run_dir = Path(se.run_dir)
            (run_dir / "capture").mkdir(parents=True, exist_ok=True)
            (run_dir / "capture" / "capture.json").write_text("{}")
            se.analysis.estimator = "thesis"  # a fit setting: no new capture
            assert bpy.ops.acqlab.slanted_edge_analyse() == {"FINISHED"}
        finally:
            jobs.start = real_start
            jobs.SYNC_IN_BACKGROUND = True
        args = captured[-1].args
        fit_rig = rigfile.load_rig(args[args.index("--rig") + 1])
        ok = (
            "Simulate first" in message
            and args[:4] == ["fit", str(run_dir / "capture"), "--out", str(run_dir / "model")]
            and Path(se.run_dir) == run_dir
            and fit_rig["analysis"]["estimator"] == "thesis"
            and rigfile.load_rig(run_dir / "rig.toml")["analysis"]["estimator"] == "lsf"
        )
        return ok, {"args": args, "message": message}

    checks.step("refit", refit)

    def property_docs():
        missing, _ = undocumented_properties(bpy, addon)
        return not missing, {"missing": missing}

    checks.step("property_docs", property_docs)
    entry.unregister()


if __name__ == "__main__" and len(sys.argv) >= 3 and sys.argv[1] == "phase":
    phase(sys.argv[2])
    sys.stdout.flush()
    os._exit(0)  # skip Blender's atexit teardown: the report is written
