"""The rig contract: what a rig kind gives the spine, typed and checked when it is loaded.

A rig kind is a subpackage of ``engine/rigs`` with one line in the registry
(``engine/rigs/__init__.py``). The package exports ``KIND`` (a :class:`RigKind`) and the stage
functions of :class:`RigModule`; :func:`check_rig_module` runs on first use of a kind, so a rig
that breaks the contract fails at once with a message naming what is wrong, not later inside a
capture. ``docs/adding-a-rig.md`` walks through a new rig with the slanted edge as the example.

Pipeline calls, in order (``engine/pipeline.py``):

``plan_frames(rig)`` → ``calibration(rig)`` → ``simulate_frame(rig, frame, capture, progress,
variant)`` per frame (on any worker) → ``fit(capture, model_dir, progress, rig=...)`` →
``validate(capture, model_dir, progress)`` (the pipeline writes its result to
``model_dir/validation.json``) → ``report(capture, model_dir, validation, report_dir)``;
``resize(rig, size)`` gives the test / demo / full sizes.
"""

from __future__ import annotations

import argparse
import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from ..presets import Preset
from ..rigfile import Schema

if TYPE_CHECKING:  # pragma: no cover
    from ..capture import Capture
    from ..progress import Progress

SIZES = ("test", "demo", "full")


@dataclass(frozen=True)
class FigureSpec:
    """A figure that a scene's validation reports and its regression test tracks.

    ``suffix`` is the end of the figure's name (names are ``"<series label>: <suffix>"`` or the
    bare suffix). The tolerance of a scene test is the seed-to-seed spread, held between a
    floor (room for platform rounding) and a cap — the change a user would call a regression.
    Either bound is the larger of an absolute value (``*_abs``, in ``unit``) and a fraction of
    the figure's value (``*_rel``). See :func:`tolerance`.
    """

    suffix: str
    unit: str
    doc: str
    floor_abs: float = 0.0
    floor_rel: float = 0.0
    cap_abs: float = 0.0
    cap_rel: float = 0.1

    def matches(self, name: str) -> bool:
        return name == self.suffix or name.endswith(": " + self.suffix)

    def tolerance(self, value: float, spread: float) -> tuple[float, str]:
        """The absolute tolerance for ``value`` whose seed-to-seed std is ``spread``, and why.

        Rule: ``min(max(4·spread, floor), cap)`` with ``floor = max(floor_abs, floor_rel·|v|)``
        and ``cap = max(cap_abs, cap_rel·|v|)``; the cap wins over the floor.
        """
        floor = max(self.floor_abs, self.floor_rel * abs(value))
        cap = max(self.cap_abs, self.cap_rel * abs(value))
        tol = min(max(4.0 * spread, floor), cap)
        bound = "cap" if tol == cap else ("4 x spread" if tol == 4.0 * spread else "floor")
        why = (
            f"{bound}: 4 x std over seeds = {4.0 * spread:.3g}, floor {floor:.3g}, "
            f"cap (a regression to a user) {cap:.3g} {self.unit}"
        )
        return tol, why


@dataclass(frozen=True)
class RigVerb:
    """A CLI verb of one rig (``python -m engine mtf SCAN``), and the API function behind it.

    ``add_arguments(parser)`` declares the verb's arguments; ``run(args, progress)`` does the
    work and returns the exit code (it reports the result with ``progress.done``). ``api`` is
    exposed as ``engine.<api.__name__>`` for scripts.
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, Any], int]
    description: str = ""
    api: Callable[..., Any] | None = None


@dataclass(frozen=True)
class RigKind:
    """What the spine knows about a rig kind: its rig file, its figures, its verbs, its presets.

    ``check(rig) -> problems`` runs after the per-key validation of a rig file (cross-field
    rules, each problem a line without the file name). ``fit_tables`` are the tables that may
    differ between the rig a capture was made with and the rig it is fitted with (``fit
    --rig``). ``figures(validation) -> {name: value}`` are the numbers a scene's regression test
    tracks, each name matched by one of ``figure_specs``. ``presets`` are the named partial
    rigs a user picks from (:mod:`engine.presets`; ``engine/rigs/<kind>/presets.py``).
    """

    name: str
    schema: Schema
    doc: str = ""
    label: str = ""
    check: Callable[[dict], list[str]] | None = None
    fit_tables: tuple[str, ...] = ()
    figures: Callable[[dict], dict[str, float]] | None = None
    figure_specs: tuple[FigureSpec, ...] = ()
    verbs: tuple[RigVerb, ...] = ()
    presets: Mapping[str, Preset] = field(default_factory=dict)

    @property
    def title(self) -> str:
        return self.label or self.name.replace("_", " ").title()

    def figure_spec(self, name: str) -> FigureSpec:
        """The spec of figure ``name`` (the longest matching suffix wins)."""
        found = [s for s in self.figure_specs if s.matches(name)]
        if not found:
            raise KeyError(f"rig kind {self.name!r} declares no figure matching {name!r}")
        return max(found, key=lambda s: len(s.suffix))

    def scene_figures(self, validation: dict) -> dict[str, float]:
        """The tracked figures of one validation, each checked against its spec."""
        if self.figures is None:
            return {}
        out = self.figures(validation)
        for name, value in out.items():
            self.figure_spec(name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{self.name}: figure {name!r} = {value!r} is not a finite number")
        return out

    def apply_preset(self, rig: dict, name: str) -> dict:
        """A copy of ``rig`` with preset ``name`` applied (:func:`engine.presets.apply`)."""
        from ..presets import apply

        return apply(self.presets, rig, name)


@runtime_checkable
class RigModule(Protocol):
    """The stage functions a rig package exports beside ``KIND`` (see the module docstring)."""

    KIND: RigKind

    def plan_frames(self, rig: dict) -> list[dict]:
        """The frames of a capture, each a dict with a unique ``"id"``; seeded by the rig only."""

    def calibration(self, rig: dict) -> dict:
        """What a real lab would have calibrated (intrinsics, poses), stored in capture.json."""

    def simulate_frame(
        self, rig: dict, frame: dict, capture: Capture, progress: Progress, variant: str | None
    ) -> dict:
        """Render one frame, write its files with ``capture.write_file``, return its record.

        Must depend on ``(rig, frame)`` only (the random state from ``(seed, frame index)``), so
        that frames can run on any worker, in any order, and a resumed capture is the same."""

    def fit(self, capture: Capture, model_dir: Path, progress: Progress, rig: dict) -> dict:
        """Write the model folder from a complete capture; ``rig`` may differ from the
        capture's in ``KIND.fit_tables`` only. Returns a summary."""

    def validate(self, capture: Capture, model_dir: Path, progress: Progress) -> dict:
        """Errors of the model against the capture's independent truth (JSON-able); the
        pipeline writes them to ``model_dir/validation.json``."""

    def report(self, capture: Capture, model_dir: Path, validation: dict, report_dir: Path) -> str:
        """A Markdown section; images it links are copied into ``report_dir``."""

    def resize(self, rig: dict, size: str) -> dict:
        """The rig at ``size`` in :data:`SIZES` (a new dict; ``full`` is the rig as stored)."""


STAGES = tuple(
    name for name, v in vars(RigModule).items() if callable(v) and not name.startswith("_")
)


def _parameters(fn: Callable) -> list[str]:
    return [
        p.name
        for p in inspect.signature(fn).parameters.values()
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    ]


def check_rig_module(module: ModuleType, name: str) -> list[str]:
    """Every way ``module`` breaks the rig contract for registry name ``name`` (empty: none)."""
    problems: list[str] = []
    where = f"rig kind {name!r} ({module.__name__})"
    kind = getattr(module, "KIND", None)
    if not isinstance(kind, RigKind):
        problems.append(f"{where}: KIND is {type(kind).__name__}, expected a RigKind")
    elif kind.name != name:
        problems.append(
            f"{where}: KIND.name = {kind.name!r}, expected {name!r} (its registry name)"
        )
    for stage in STAGES:
        fn = getattr(module, stage, None)
        if not callable(fn):
            problems.append(f"{where}: missing stage function {stage}()")
            continue
        want = [p for p in _parameters(getattr(RigModule, stage)) if p != "self"]
        got = _parameters(fn)
        if got[: len(want)] != want:
            problems.append(f"{where}: {stage}({', '.join(got)}): expected ({', '.join(want)})")
    if isinstance(kind, RigKind):
        for table in kind.fit_tables:
            if table not in kind.schema:
                problems.append(f"{where}: fit table [{table}] is not a table of its schema")
        if kind.figures is not None and not kind.figure_specs:
            problems.append(f"{where}: figures() given without figure_specs")
        names = [v.name for v in kind.verbs]
        if len(set(names)) != len(names):
            problems.append(f"{where}: verb names repeat: {names}")
        for name, preset in kind.presets.items():
            if not isinstance(preset, Preset) or preset.name != name:
                problems.append(f"{where}: presets[{name!r}] is not a Preset named {name!r}")
                continue
            for table, values in preset.values.items():
                unknown = set(values) - set(kind.schema.get(table, {}))
                if table not in kind.schema or unknown:
                    problems.append(
                        f"{where}: preset {name} sets [{table}] "
                        f"{sorted(unknown) or ''}: not in the schema"
                    )
    return problems
