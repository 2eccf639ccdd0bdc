"""Blender: Import Ray File (``acqlab.light_source_import_ray_file``) builds a light-field light
from an IES TM-25 file.

One subprocess with its own throwaway user folder installs the extension zip (the one
``test_blender_extension.py`` builds, reused when fresh), stages a light-source rig with a
small 3 × 3 grid and 24² M, imports the scene's ray file (``scenes/data/led_flashlight_30k.ray``)
and checks: one gobo spot light per filter, the spots' power against the engine's binning of
the same file into the same rig (:func:`tm25.ray_file_to_model`, run in this pytest process),
the panel's button, and that a broken ray file is refused with the reader's message.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from blender_helpers import (
    MODULE,
    ROOT,
    Checks,
    build_extension_zip,
    check,
    needs_bpy,
    phase_dirs,
    run_phase,
)

RAY_FILE = ROOT / "scenes" / "data" / "led_flashlight_30k.ray"
RIG = {"views_u": 3, "views_v": 3, "resolution": 24}

if "pytest" in sys.modules:
    import pytest

    pytestmark = needs_bpy()

    @pytest.fixture(scope="module")
    def report(tmp_path_factory) -> dict:
        zip_path = build_extension_zip(reuse_if_fresh=True)
        user, work = phase_dirs(tmp_path_factory, "blender_ray_file")
        shutil.copy(RAY_FILE, work / "led.ray")
        (work / "broken.ray").write_bytes(RAY_FILE.read_bytes()[:50_000])
        return run_phase(
            __file__, ["phase", str(zip_path), str(work)], user, work / "phase.json", 600
        )

    def test_install(report):
        check(report, "install")

    def test_import_ray_file_builds_one_spot_per_filter(report):
        found = check(report, "import_ray_file")["detail"]
        assert found["spots"] == RIG["views_u"] * RIG["views_v"]
        assert found["gobo_nodes"] > 0

    def test_spot_power_is_the_engine_binning(report, tmp_path):
        """The spots carry what the engine's binning of the same rays gives (exact: the same
        code on the same rig, bar float32 EXR gobos)."""
        sys.path.insert(0, str(ROOT))
        from engine.rigfile import validate_rig
        from engine.rigs.light_source import tm25

        detail = check(report, "import_ray_file")["detail"]
        rig = validate_rig(json.loads(detail["rig"]), root=tmp_path)
        res = tm25.ray_file_to_model(RAY_FILE, rig, tmp_path / "model")
        want = sum(s["power_w"][0] for s in res["spots"])
        assert detail["spot_power_w"] == pytest.approx(want, rel=1e-6)

    def test_broken_ray_file_refused(report):
        msg = check(report, "broken_ray_file")["detail"]
        assert "truncated" in msg

    def test_panel_has_the_button(report):
        check(report, "panel_button")


def phase(zip_path: str, work: str) -> None:
    import bpy

    work_dir = Path(work)
    checks = Checks(work_dir / "phase.json")

    def install():
        bpy.ops.extensions.package_install_files(
            filepath=zip_path, repo="user_default", enable_on_install=True
        )
        return MODULE in sys.modules, MODULE

    if not checks.step("install", install):
        return
    bridge = sys.modules[f"{MODULE}.blender_addon.rig_bridge"]

    def import_ray_file():
        st = bpy.context.scene.acqlab.light_source
        st.run_dir = str(work_dir / "run")
        f = st.filter
        for key, value in RIG.items():
            setattr(f, key, value)
        rig = bridge.rig_dict(st)
        ok = bpy.ops.acqlab.light_source_import_ray_file(filepath=str(work_dir / "led.ray"))
        assert ok == {"FINISHED"}, ok
        empty = st.light_object
        li = sys.modules[f"{MODULE}.blender_addon.rigs.light_source.build_light"]
        spots = li.light_parts(empty)["spot"]
        model = json.loads((Path(st.model_dir) / "model.json").read_text())
        nodes = sum(
            1 for s in spots for n in s.data.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage"
        )
        return True, {
            "spots": len(spots),
            "gobo_nodes": nodes,
            "spot_power_w": sum(s["power_w"][0] for s in model["results"]["spots"]),
            "rig": json.dumps(rig),
        }

    checks.step("import_ray_file", import_ray_file)

    def broken():
        messages = []
        op = bpy.ops.acqlab.light_source_import_ray_file
        try:
            res = op(filepath=str(work_dir / "broken.ray"))
        except RuntimeError as exc:  # an ERROR report raises in background mode
            messages.append(str(exc))
            res = {"CANCELLED"}
        return res == {"CANCELLED"} and bool(messages), " ".join(messages)

    checks.step("broken_ray_file", broken)

    def panel_button():
        src = (
            Path(sys.modules[f"{MODULE}.blender_addon.rigs.light_source.panels"].__file__)
        ).read_text()
        ids = bpy.ops.acqlab.light_source_import_ray_file.idname()
        return "acqlab.light_source_import_ray_file" in src, ids

    checks.step("panel_button", panel_button)


if __name__ == "__main__" and len(sys.argv) >= 2 and sys.argv[1] == "phase":
    phase(sys.argv[2], sys.argv[3])
