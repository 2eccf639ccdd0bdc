"""Every registered rig kind keeps the rig contract (engine/rigs/contract.py).

The walk over the registry: the module's stage functions and ``KIND`` fields, its figures and
presets, its CLI verbs and API functions, and every scene file of the kind through the whole
pipeline (the runs are shared with the scene regression tests). The contract check itself is
shown to fail on modules that break it.
"""

from __future__ import annotations

import json
import types
from pathlib import Path

import pytest
from conftest import run_scene_once

from engine import rigs
from engine.pipeline import scene_files
from engine.presets import Preset
from engine.rigfile import default_rig, load_rig
from engine.rigs.contract import (
    SIZES,
    STAGES,
    FigureSpec,
    RigKind,
    RigModule,
    check_rig_module,
)

KINDS = rigs.kind_names()


def _scenes_of(kind: str):
    return [p for p in scene_files() if load_rig(p)["kind"] == kind]


def test_the_protocol_is_what_the_spine_calls():
    """Every stage of RigModule is called by the pipeline or the frame runner, with the
    protocol's arguments in order (so the protocol documents the real calls, not a wish)."""
    import ast
    import inspect

    from engine import pipeline, workers

    calls: dict[str, list[tuple[int, set[str]]]] = {}
    for module in (pipeline, workers):
        for node in ast.walk(ast.parse(inspect.getsource(module))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                if node.func.attr in STAGES:
                    keywords = {k.arg for k in node.keywords}
                    calls.setdefault(node.func.attr, []).append((len(node.args), keywords))
    assert set(calls) == set(STAGES)
    for stage, seen in calls.items():
        params = [p for p in inspect.signature(getattr(RigModule, stage)).parameters][1:]
        for n, keywords in seen:  # every parameter given, positionally or by its name
            assert keywords <= set(params[n:]), (stage, n, keywords, params)
            assert set(params) == set(params[:n]) | keywords, (stage, n, keywords, params)


@pytest.mark.parametrize("kind", KINDS)
def test_kind_keeps_the_contract(kind):
    mod = rigs.get_module(kind)
    assert check_rig_module(mod, kind) == []
    assert isinstance(mod, RigModule)
    k = mod.KIND
    assert isinstance(k, RigKind) and k.name == kind and k.doc and k.schema
    for table in k.fit_tables:
        assert table in k.schema
    # resize gives a valid rig at every size, and "full" is the rig as stored
    rig = load_rig(_scenes_of(kind)[0])
    for size in SIZES:
        from engine.pipeline import resize

        resized = resize(rig, size, _scenes_of(kind)[0].parent)
        assert resized["kind"] == kind
    assert resize(rig, "full", _scenes_of(kind)[0].parent) == rig


@pytest.mark.parametrize("kind", KINDS)
def test_presets_apply_to_a_valid_rig(kind):
    from engine.rigfile import validate_rig

    k = rigs.get_kind(kind)
    base = load_rig(_scenes_of(kind)[0])
    for name, preset in k.presets.items():
        rig = k.apply_preset(base, name)
        validate_rig(rig, source=f"<{kind} preset {name}>", root=_scenes_of(kind)[0].parent)
        for table, values in preset.values.items():
            for key, value in values.items():
                assert rig[table][key] == value


@pytest.mark.parametrize("kind", KINDS)
def test_verbs_reach_the_cli_and_the_api(kind):
    import engine
    from engine.cli import build_parser

    parser = build_parser()
    verbs = parser._subparsers._group_actions[0].choices
    for verb in rigs.get_kind(kind).verbs:
        assert verb.name in verbs
        assert verbs[verb.name].get_default("rig_verb") is verb
        if verb.api is not None:
            assert getattr(engine, verb.api.__name__) is verb.api


def test_every_kind_has_scene_files():
    for kind in KINDS:
        assert _scenes_of(kind), f"no scenes/*.toml of kind {kind!r}"


@pytest.mark.parametrize("path", scene_files(), ids=lambda p: p.stem)
def test_every_scene_runs_and_reports_its_declared_figures(path, scene_runs_dir):
    summary = run_scene_once(path, scene_runs_dir)
    kind = rigs.get_kind(summary["kind"])
    figures = kind.scene_figures(summary["validation"])
    assert figures, f"{path.name}: no tracked figures"
    for name in figures:
        kind.figure_spec(name)  # every figure is declared, with its unit and tolerance rule
    # the pipeline, not the rig, wrote validation.json and the report
    model = summary["model"]
    stored = json.loads((Path(model) / "validation.json").read_text())
    assert stored == json.loads(json.dumps(summary["validation"]))
    report = Path(summary["report"]).read_text(encoding="utf-8")
    assert report.startswith(f"# {summary['name']}")
    for line in report.splitlines():  # every linked image was copied beside the report
        if line.startswith("!["):
            target = line[line.index("(") + 1 : line.rindex(")")]
            assert (Path(summary["report"]).parent / target).is_file()


# --- the check fails for the right reasons ------------------------------------------------


def _module_like(kind: str, **changes) -> types.ModuleType:
    real = rigs.get_module(kind)
    fake = types.ModuleType("fake_rig")
    for name in ("KIND", *STAGES):
        setattr(fake, name, getattr(real, name))
    for name, value in changes.items():
        if value is None:
            delattr(fake, name)
        else:
            setattr(fake, name, value)
    return fake


def test_contract_check_names_a_missing_stage():
    problems = check_rig_module(_module_like("slanted_edge", validate=None), "slanted_edge")
    assert problems == ["rig kind 'slanted_edge' (fake_rig): missing stage function validate()"]


def test_contract_check_names_a_wrong_signature():
    def fit(capture, out, progress):  # the pipeline passes rig= as well
        return {}

    problems = check_rig_module(_module_like("slanted_edge", fit=fit), "slanted_edge")
    assert len(problems) == 1 and "fit(capture, out, progress)" in problems[0]
    assert "expected (capture, model_dir, progress, rig)" in problems[0]


def test_contract_check_names_bad_kind_fields():
    real = rigs.get_kind("slanted_edge")
    bad = RigKind(
        name="other",
        schema=real.schema,
        fit_tables=("nonsense",),
        figures=lambda v: {},
        presets={"x": Preset("x", "X", "", "scanner", {"scanner": {"no_such_key": 1}})},
    )
    problems = check_rig_module(_module_like("slanted_edge", KIND=bad), "slanted_edge")
    text = "\n".join(problems)
    assert "KIND.name = 'other', expected 'slanted_edge'" in text
    assert "fit table [nonsense]" in text
    assert "figures() given without figure_specs" in text
    assert "preset x sets [scanner] ['no_such_key']" in text
    assert len(problems) == 4


def test_registry_refuses_a_module_that_breaks_the_contract(monkeypatch):
    import sys

    fake = _module_like("slanted_edge", report=None)
    monkeypatch.setitem(sys.modules, "fake_rig_pkg", fake)
    monkeypatch.setitem(rigs._KINDS, "slanted_edge", "fake_rig_pkg")
    monkeypatch.delitem(rigs._checked, "slanted_edge", raising=False)
    with pytest.raises(rigs.RigContractError, match="missing stage function report"):
        rigs.get_module("slanted_edge")
    monkeypatch.delitem(rigs._checked, "slanted_edge", raising=False)


def test_figure_tolerance_rule():
    spec = FigureSpec("x", "1", "", floor_abs=0.01, floor_rel=0.0, cap_abs=0.0, cap_rel=0.1)
    assert spec.tolerance(1.0, 0.001)[0] == 0.01  # the floor
    assert spec.tolerance(1.0, 0.005)[0] == pytest.approx(0.02)  # 4 x spread
    tol, why = spec.tolerance(1.0, 0.5)  # a noisy figure: capped at what is a regression
    assert tol == pytest.approx(0.1) and why.startswith("cap")
    assert spec.matches("0.75 m: x") and spec.matches("x") and not spec.matches("0.75 m: xy")


def test_an_unknown_preset_is_refused_with_the_allowed_names():
    from engine.errors import BadInput

    with pytest.raises(BadInput, match="allowed: vi910, vi700"):
        rigs.get_kind("slanted_edge").apply_preset(default_rig("slanted_edge"), "vi9100")


@pytest.mark.parametrize(
    "first",
    [
        "import engine",
        "from engine.pipeline import run",  # pipeline's `from . import rigs` must not loop
        "import engine.cli",
        "from engine.rigs import get_kind",
        "from engine import mtf",
    ],
)
def test_engine_package_exposes_the_api_functions_not_submodules(first):
    import subprocess
    import sys

    from conftest import ROOT

    # A fresh interpreter per import order: importing engine.api binds the submodule
    # engine.doctor, and a submodule imported first must not pull the API in circularly.
    code = (
        f"{first}\nimport engine, engine.api, inspect\n"
        "assert list(engine.API) == engine.api.__all__\n"
        "assert inspect.isfunction(engine.mtf) and inspect.isfunction(engine.run)\n"
        "assert inspect.isfunction(engine.doctor) and inspect.isfunction(engine.doctor)\n"
        "print('ok')"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert out.stdout.strip() == "ok", out.stderr
