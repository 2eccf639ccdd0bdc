"""Set-up shared by the Blender integration tests (``test_blender_extension.py``,
``test_blender_light.py``, ``test_blender_rigs.py``).

Each of those files is two things: pytest tests, and the script that their Blender subprocesses
run (``python tests/test_blender_<x>.py phase ...``), which writes a JSON report of named checks
that the tests read. Both sides import this module: pytest puts ``tests/`` on ``sys.path``, and
a script's own folder is its ``sys.path[0]``. Nothing here imports ``bpy`` or the repository's
engine at import time (the subprocess side passes its ``bpy`` in), so an installed extension is
still tested from its installed copy alone.

- pytest side: :func:`needs_bpy`, :func:`build_extension_zip`, :func:`phase_dirs`,
  :func:`run_phase`, :func:`check`;
- Blender side: :class:`Checks`, :class:`RecordingLayout` / :func:`draw_panel` /
  :func:`draw_all_panels`,
  :func:`undocumented_properties`.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXT_ID = "acquisition_lab"
MODULE = f"bl_ext.user_default.{EXT_ID}"


# =============================================================================================
# pytest side


def have_bpy() -> bool:
    return importlib.util.find_spec("bpy") is not None


def needs_bpy():
    """The ``pytestmark`` of a Blender test file: skip it where the bpy module is missing."""
    import pytest

    return pytest.mark.skipif(not have_bpy(), reason="needs the bpy module (pip install bpy)")


def newest_source() -> float:
    """The newest modification time of what goes into the extension zip."""
    newest = 0.0
    for folder in ("blender_addon", "engine", "tools"):
        for p in (ROOT / folder).rglob("*"):
            if p.is_file() and "__pycache__" not in p.parts:
                newest = max(newest, p.stat().st_mtime)
    for name in ("__init__.py", "blender_manifest.toml"):
        if (ROOT / name).is_file():
            newest = max(newest, (ROOT / name).stat().st_mtime)
    return newest


def build_extension_zip(*, reuse_if_fresh: bool = False) -> Path:
    """The linux-x64 extension zip, built with Blender's tool (``tools/build_extension.py``);
    with ``reuse_if_fresh`` an existing zip newer than every source file is taken as it is."""
    sys.path.insert(0, str(ROOT))
    from engine import __version__

    zip_path = ROOT / "dist" / f"{EXT_ID}-{__version__}-linux_x64.zip"
    if reuse_if_fresh and zip_path.is_file() and zip_path.stat().st_mtime > newest_source():
        return zip_path
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "build_extension.py"),
            "--platforms",
            "linux-x64",
        ],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert zip_path.is_file(), proc.stdout
    return zip_path


def phase_dirs(tmp_path_factory, name: str) -> tuple[Path, Path]:
    """A throwaway Blender user folder and a work folder for the reports."""
    base = tmp_path_factory.mktemp(name)
    user, work = base / "user", base / "work"
    user.mkdir()
    work.mkdir()
    return user, work


def run_phase(script, args, user_dir: Path, report_path: Path, timeout: float) -> dict:
    """Run ``python SCRIPT ARGS`` with the throwaway user folder ``user_dir``
    (``BLENDER_USER_RESOURCES``, so the user's own Blender config is never touched) and no
    ``PYTHONPATH``; the JSON report it wrote, with ``_output`` (the end of its output)."""
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user_dir))
    env.pop("PYTHONPATH", None)  # the extension must work from its installed copy alone
    proc = subprocess.run(
        [sys.executable, str(Path(script).resolve()), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=str(user_dir),
    )
    if not report_path.is_file():
        raise AssertionError(
            f"{report_path.stem}: no report (rc {proc.returncode}):\n{proc.stdout[-4000:]}\n"
            f"{proc.stderr[-4000:]}"
        )
    report = json.loads(report_path.read_text())
    report["_output"] = proc.stdout[-3000:] + proc.stderr[-3000:]
    return report


def check(report: dict, name: str, where: str = "phase"):
    """The check ``name`` of a report; fails if the phase did not reach it or it failed."""
    found = report["checks"].get(name)
    assert found is not None, f"{where} did not reach {name!r}:\n{report.get('_output', '')}"
    assert found["ok"], f"{where} {name}: {found.get('detail')}"
    return found


# =============================================================================================
# Blender side (runs in the subprocesses; bpy is passed in)


class Checks:
    """Collects named checks; a failing step is recorded with its traceback, not raised."""

    def __init__(self, out_path: Path):
        self.out_path = out_path
        self.checks: dict[str, dict] = {}

    def record(self, name: str, ok: bool, detail=None) -> None:
        self.checks[name] = {"ok": bool(ok), "detail": detail}
        self.save()

    def step(self, name: str, fn) -> bool:
        try:
            result = fn()
        except Exception:
            self.record(name, False, traceback.format_exc())
            return False
        ok, detail = result if isinstance(result, tuple) else (True, result)
        self.record(name, ok, detail)
        return ok

    def save(self) -> None:
        self.out_path.write_text(json.dumps({"checks": self.checks}, indent=2, default=str))


class RecordingLayout:
    """A stand-in for ``UILayout``: checks every call against Blender's RNA.

    Each ``prop`` name is checked against its data's RNA properties, each ``operator`` id
    against ``bpy.ops`` (and the properties set on the returned operator against the operator's
    RNA), each keyword and icon against the UILayout function's parameters; sub-layouts (row,
    column, box, split, grid_flow ...) record into the same lists; with ``labels`` (a list)
    the text of every ``label`` call is appended to it, in drawing order.
    """

    def __init__(self, bpy, problems: list, stats: dict, where: str, labels: list | None = None):
        object.__setattr__(self, "_labels", labels)
        object.__setattr__(self, "_bpy", bpy)
        object.__setattr__(self, "_problems", problems)
        object.__setattr__(self, "_stats", stats)
        object.__setattr__(self, "_where", where)
        rna = bpy.types.UILayout.bl_rna
        object.__setattr__(self, "_functions", rna.functions)
        object.__setattr__(self, "_attributes", set(rna.properties.keys()))
        icons = rna.functions["prop"].parameters["icon"].enum_items.keys()
        object.__setattr__(self, "_icons", set(icons))

    SUBLAYOUTS = {"row", "column", "box", "split", "grid_flow", "column_flow", "menu_pie"}

    def __setattr__(self, name, value):
        if name not in self._attributes:
            self._problems.append(f"{self._where}: layout has no attribute {name!r}")

    def __getattr__(self, name):
        if name not in self._functions:
            self._problems.append(f"{self._where}: UILayout has no function {name!r}")
            return lambda *a, **k: RecordingLayout(
                self._bpy, self._problems, self._stats, self._where, self._labels
            )
        params = [p.identifier for p in self._functions[name].parameters if not p.is_output]

        def call(*args, **kwargs):
            bound = dict(zip(params, args, strict=False))
            for key in kwargs:
                if key not in params:
                    self._problems.append(f"{self._where}: {name}() has no argument {key!r}")
            bound.update(kwargs)
            icon = bound.get("icon")
            if icon is not None and icon not in self._icons:
                self._problems.append(f"{self._where}: {name}(): unknown icon {icon!r}")
            self._stats[name] = self._stats.get(name, 0) + 1
            if name == "label" and self._labels is not None:
                self._labels.append(bound.get("text", ""))
            if name in ("prop", "prop_enum", "prop_menu_enum", "props_enum", "prop_tabs_enum"):
                self._check_prop(name, bound.get("data"), bound.get("property"))
            elif name == "operator":
                return self._operator(bound.get("operator", ""))
            if name in self.SUBLAYOUTS:
                return RecordingLayout(
                    self._bpy, self._problems, self._stats, f"{self._where}.{name}", self._labels
                )
            return None

        return call

    def _check_prop(self, fn, data, prop):
        if data is None or not hasattr(data, "bl_rna"):
            self._problems.append(f"{self._where}: {fn}({data!r}, {prop!r}): data has no RNA")
        elif prop not in data.bl_rna.properties.keys():
            self._problems.append(
                f"{self._where}: {fn}(): {type(data).__name__} has no property {prop!r}"
            )
        else:
            self._stats["props_checked"] = self._stats.get("props_checked", 0) + 1

    def _operator(self, op_id: str):
        bpy = self._bpy
        module, _, name = op_id.partition(".")
        rna = None
        if module and name and module in dir(bpy.ops) and name in dir(getattr(bpy.ops, module)):
            try:
                rna = getattr(getattr(bpy.ops, module), name).get_rna_type()
            except (KeyError, AttributeError):
                rna = None
        if rna is None:
            self._problems.append(f"{self._where}: operator {op_id!r} is not in bpy.ops")
        else:
            self._stats["operators_checked"] = self._stats.get("operators_checked", 0) + 1
        return _OperatorStub(rna, op_id, self._problems, self._where)


class _OperatorStub:
    def __init__(self, rna, op_id, problems, where):
        object.__setattr__(self, "_names", set(rna.properties.keys()) if rna else None)
        object.__setattr__(self, "_id", op_id)
        object.__setattr__(self, "_problems", problems)
        object.__setattr__(self, "_where", where)

    def __setattr__(self, name, value):
        if self._names is not None and name not in self._names:
            self._problems.append(f"{self._where}: operator {self._id} has no property {name!r}")


def draw_panel(bpy, panel_cls, where: str = "panel") -> tuple[list[str], list[str]]:
    """Draw one panel into a recording layout: its problems and the texts of its labels."""
    from types import SimpleNamespace

    problems: list[str] = []
    labels: list[str] = []
    layout = RecordingLayout(bpy, problems, {}, where, labels)
    panel_cls.draw(SimpleNamespace(layout=layout), bpy.context)
    return problems, labels


def draw_all_panels(bpy, addon, preferences=None) -> tuple[bool, dict]:
    """Draw every panel of the add-on (and the preferences) into recording layouts."""
    from types import SimpleNamespace

    problems: list[str] = []
    stats: dict = {}
    drawn = []
    for cls in addon.CLASSES:
        if not issubclass(cls, bpy.types.Panel):
            continue
        if hasattr(cls, "poll") and not cls.poll(bpy.context):
            continue
        for method in ("draw_header", "draw"):
            if hasattr(cls, method):
                fake = SimpleNamespace(layout=RecordingLayout(bpy, problems, stats, cls.__name__))
                getattr(cls, method)(fake, bpy.context)
        drawn.append(cls.__name__)
    if preferences is not None:
        fake = SimpleNamespace(layout=RecordingLayout(bpy, problems, stats, "preferences"))
        type(preferences).draw(fake, bpy.context)
        drawn.append("preferences")
    checked = stats.get("props_checked", 0) + stats.get("operators_checked", 0)
    return not problems, {"problems": problems, "drawn": drawn, "checked": checked, "stats": stats}


def undocumented_properties(bpy, addon) -> tuple[list[str], int]:
    """The properties of the add-on's PropertyGroups and operators without a name or a
    description, and how many were looked at (``rna_type`` and ``name`` left out)."""
    missing = []
    count = 0
    for cls in addon.CLASSES:
        if issubclass(cls, bpy.types.PropertyGroup):
            props = cls.bl_rna.properties
        elif issubclass(cls, bpy.types.Operator):
            module, _, name = cls.bl_idname.partition(".")
            props = getattr(getattr(bpy.ops, module), name).get_rna_type().properties
        else:
            continue
        for prop in props:
            if prop.identifier in ("rna_type", "name"):
                continue
            count += 1
            if not prop.name or not prop.description:
                missing.append(f"{cls.__name__}.{prop.identifier}")
    return missing, count
