"""The Gonio BRDF panel in Blender: staging, materials list, Regions from Mesh, the OBJ export
and Import of a real model folder.

One subprocess (``python test_blender_gonio_panel.py phase WORK RUN``) imports ``bpy`` with a
throwaway user folder, loads this repository as the package ``acquisition_lab`` (no zip, as
``test_blender_rigs.py`` does), registers it and checks:

- ``scenes/brdf_bird.toml`` and ``scenes/brdf_known_answer.toml`` (arrays of tables:
  ``[[object.materials]]``, ``[[object.materials.lobes]]``) round-trip: stage_rig → staged_rig
  equals the loaded rig;
- every Gonio BRDF panel and the materials list draw into a recording layout without a
  problem (each property and operator checked against Blender's RNA);
- Regions from Mesh on a mesh with two vertex groups adds two materials; a face-set mesh gives
  its face sets;
- the OBJ export (Simulate's ``before_stage``) reads back with ``objects.read_mesh``: regions,
  mm scale, centring;
- Import (``acqlab.gonio_brdf_import``) of a model folder made by ``python -m engine run
  scenes/brdf_known_answer.toml --size test`` builds the object, its UV map "Atlas" and the
  node group "Lafortune BRDF (fitted)".
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import subprocess
import sys
import time
from pathlib import Path

from blender_helpers import ROOT, Checks, RecordingLayout, check, needs_bpy, phase_dirs, run_phase

PACKAGE = "acquisition_lab"
SCENES = ("brdf_bird.toml", "brdf_known_answer.toml")


if "pytest" in sys.modules:
    import pytest

    pytestmark = needs_bpy()

    @pytest.fixture(scope="module")
    def report(tmp_path_factory) -> dict:
        user, work = phase_dirs(tmp_path_factory, "blender_gonio_panel")
        run = work / "ka_run"
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "engine", "run", str(ROOT / "scenes" / SCENES[1])]
            + ["--out", str(run), "--size", "test"],
            capture_output=True,
            text=True,
            timeout=300,
            cwd=str(ROOT),
        )
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        t1 = time.perf_counter()
        rep = run_phase(__file__, ["phase", str(work), str(run)], user, work / "phase.json", 300)
        print(f"engine run {t1 - t0:.1f} s, Blender phase {time.perf_counter() - t1:.1f} s")
        return rep

    def test_patch_names_match_the_chart():
        from engine.rigs.gonio_brdf.colour_chart import patch_names

        src = (ROOT / "blender_addon" / "rigs" / "gonio_brdf" / "ops.py").read_text()
        ns: dict = {}
        start = src.index("PATCH_NAMES = (")
        exec(src[start : src.index(")  # fmt: skip", start) + 1], ns)
        assert list(ns["PATCH_NAMES"]) == patch_names()

    @pytest.mark.parametrize("scene", SCENES)
    def test_table_list_rig_round_trip(report, scene):
        check(report, f"round_trip_{scene}")

    def test_panels_draw(report):
        detail = check(report, "panels_draw")["detail"]
        assert detail["list_rows"] == 2 and detail["template_list"] >= 1

    def test_regions_from_mesh(report):
        check(report, "regions_from_mesh")

    def test_face_sets_are_regions(report):
        check(report, "face_sets")

    def test_obj_export_round_trips(report):
        check(report, "obj_export")

    def test_import_real_model(report):
        check(report, "import")


def _load_package():
    spec = importlib.util.spec_from_file_location(
        PACKAGE, ROOT / "__init__.py", submodule_search_locations=[str(ROOT)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = module
    spec.loader.exec_module(module)
    return module


def _two_group_mesh(bpy, name="two_regions"):
    """Two quads side by side (0.2 m × 0.1 m together), vertex groups "left" / "right",
    placed off the origin and scaled, so the export must centre and scale it."""
    verts = [(0, 0, 0), (0.1, 0, 0), (0.2, 0, 0), (0, 0.1, 0), (0.1, 0.1, 0), (0.2, 0.1, 0)]
    faces = [(0, 1, 4, 3), (1, 2, 5, 4)]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    obj.vertex_groups.new(name="left").add([0, 1, 3, 4], 1.0, "REPLACE")
    obj.vertex_groups.new(name="right").add([1, 2, 4, 5], 1.0, "REPLACE")
    obj.location = (1.0, 2.0, 3.0)
    obj.scale = (2.0, 2.0, 2.0)  # 0.4 m × 0.2 m in the world: 400 mm across
    return obj


def phase(work: str, run: str) -> None:
    sys.path.insert(0, str(ROOT))
    import bpy
    import numpy as np

    work_dir = Path(work)
    checks = Checks(work_dir / "phase.json")
    entry = _load_package()
    entry.register()
    bridge = importlib.import_module(f"{PACKAGE}.blender_addon.rig_bridge")
    panels = importlib.import_module(f"{PACKAGE}.blender_addon.rigs.gonio_brdf.panels")
    staging = importlib.import_module(f"{PACKAGE}.blender_addon.rigs.gonio_brdf.staging")
    build = importlib.import_module(f"{PACKAGE}.blender_addon.rigs.gonio_brdf.build")
    rigfile = importlib.import_module(f"{PACKAGE}.engine.rigfile")
    from engine.rigs.gonio_brdf.objects import read_mesh

    scene = bpy.context.scene
    scene.acqlab.output_dir = str(work_dir / "runs")
    scene.acqlab.kind = "gonio_brdf"
    group = scene.acqlab.gonio_brdf

    for name in SCENES:

        def round_trip(name=name):
            path = ROOT / "scenes" / name
            rig = rigfile.load_rig(path)
            bridge.stage_rig(group, rig, filepath=path)
            staged = bridge.staged_rig(group, root=path.parent)
            group.source_json = ""  # Blender's own values must do too
            again = bridge.staged_rig(group, root=path.parent)
            mats = [m.name_value for m in group.object.materials]
            return staged == rig and again == rig, {"materials": mats}

        checks.step(f"round_trip_{name}", round_trip)

    def panels_draw():
        # known answer staged: two Lafortune materials with a lobe each
        problems, stats, labels = [], {}, []
        for cls in panels.CLASSES:
            if not issubclass(cls, bpy.types.Panel):
                continue
            if not cls.poll(bpy.context):
                problems.append(f"{cls.__name__}: poll() is False")
            from types import SimpleNamespace

            layout = RecordingLayout(bpy, problems, stats, cls.__name__, labels)
            cls.draw(SimpleNamespace(layout=layout), bpy.context)
        ul = panels.ACQLAB_UL_gonio_brdf_materials
        rows = 0
        for i, item in enumerate(group.object.materials):
            layout = RecordingLayout(bpy, problems, stats, "UIList", labels)
            ul.draw_item(None, bpy.context, layout, group.object, item, 0, group, "", i)
            rows += 1
        ok = not problems and "Lafortune lobes (1)" in labels
        return ok, {
            "problems": problems,
            "list_rows": rows,
            "template_list": stats.get("template_list", 0),
            "checked": stats.get("props_checked", 0) + stats.get("operators_checked", 0),
            "labels": labels[:30],
        }

    checks.step("panels_draw", panels_draw)
    state = {}

    def regions_from_mesh():
        # the staging still holds the known answer (the default rig has no material)
        group.object.materials.clear()
        obj = _two_group_mesh(bpy)
        state["obj"] = obj
        group.mesh_object = obj
        rc = bpy.ops.acqlab.gonio_brdf_regions_from_mesh()
        mats = [(m.name_value, m.region) for m in group.object.materials]
        ok = rc == {"FINISHED"} and mats == [("left", "left"), ("right", "right")]
        ok = ok and group.object.preset == "mesh"
        return ok, {"materials": mats, "preset": group.object.preset}

    if checks.step("regions_from_mesh", regions_from_mesh):

        def obj_export():
            group.rig_name = "panel test"
            group.filepath = str(work_dir / "panel_test.toml")  # the OBJ goes beside it
            warnings = staging.before_stage(bpy.context, group)
            rig = bridge.staged_rig(group)
            path = Path(rig["object"]["mesh_file"])
            mesh = read_mesh(path)
            lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
            counts = {
                name: int((mesh.face_region == i).sum()) for i, name in enumerate(mesh.region_names)
            }
            ok = (
                path.resolve() == (work_dir / "panel_test_object.obj").resolve()
                and counts == {"left": 2, "right": 2}
                and np.allclose(hi - lo, [400.0, 200.0, 0.0], atol=1e-3)
                and np.allclose(0.5 * (lo + hi), 0.0, atol=1e-3)
                and abs(rig["object"]["size_mm"] - 400.0) < 1e-3
                and not warnings
            )
            # left quad: x < 0 in the centred file
            left = mesh.vertices[mesh.faces[mesh.face_region == 0]].mean((0, 1))
            ok = ok and left[0] < 0
            return ok, {
                "file": str(path),
                "regions": counts,
                "extent_mm": (hi - lo).tolist(),
                "centre_mm": (0.5 * (lo + hi)).tolist(),
                "warnings": warnings,
            }

        checks.step("obj_export", obj_export)

    def face_sets():
        me = bpy.data.meshes.new("fs")
        me.from_pydata([(0, 0, 0), (1, 0, 0), (2, 0, 0), (0, 1, 0), (1, 1, 0), (2, 1, 0)], [],
                       [(0, 1, 4, 3), (1, 2, 5, 4)])  # fmt: skip
        attr = me.attributes.new(".sculpt_face_set", "INT", "FACE")
        attr.data.foreach_set("value", [3, 7])
        obj = bpy.data.objects.new("fs", me)
        scene.collection.objects.link(obj)
        mesh_export = importlib.import_module(
            f"{PACKAGE}.blender_addon.rigs.gonio_brdf.mesh_export"
        )
        regions = mesh_export.mesh_regions(obj)
        plain = bpy.data.objects.new("plain", bpy.data.meshes.new("plain"))
        return regions == ["face set 3", "face set 7"], {
            "regions": regions,
            "no_faces": mesh_export.mesh_regions(plain),
        }

    checks.step("face_sets", face_sets)

    def do_import():
        t0 = time.perf_counter()
        group.run_dir = str(run)
        group.model_dir = ""
        rc = bpy.ops.acqlab.gonio_brdf_import()
        obj = group.imported_object
        ng = obj.data.materials[0].node_tree.nodes[0].node_tree if obj else None
        fits = json.loads(ng["acqlab_fit"]) if ng else []
        ok = (
            rc == {"FINISHED"}
            and obj is not None
            and len(obj.data.polygons) > 0
            and obj.data.uv_layers.get("Atlas") is not None
            and ng is not None
            and ng.name.startswith(build.GROUP_NAME)
            and len(fits) >= 1
        )
        return ok, {
            "seconds": time.perf_counter() - t0,
            "object": obj.name if obj else None,
            "faces": len(obj.data.polygons) if obj else 0,
            "fits": fits,
            "stored": build.stored_fits(Path(run) / "model", len(fits)) is not None,
        }

    checks.step("import", do_import)


if __name__ == "__main__" and len(sys.argv) > 3 and sys.argv[1] == "phase":
    phase(sys.argv[2], sys.argv[3])
