"""The pipeline behind every CLI verb: simulate → fit → validate → report.

The rig kinds plug in through the rig contract (``engine/rigs/contract.py``: ``RigKind`` and
the stage functions of ``RigModule``); nothing here names a kind. Frames are simulated with a
random generator derived from ``(seed, frame index)`` only, so a resumed capture equals an
uninterrupted one. The pipeline, not the rig, writes ``model/validation.json`` and
``report/report.md``.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from . import rigs
from .atomic import write_json, write_text
from .capture import Capture
from .errors import BadInput
from .progress import Progress, null_progress
from .rigfile import dumps_rig, load_rig, validate_rig
from .rigs.contract import SIZES
from .workers import check_options, run_frames


def _rig_root(rig: Any, rig_root: str | os.PathLike | None) -> Path:
    """The folder that a rig's ``path`` fields are relative to."""
    if rig_root is not None:
        return Path(rig_root).resolve()
    return Path(rig).resolve().parent if not isinstance(rig, dict) else Path.cwd()


def _as_rig(
    rig: dict | str | os.PathLike, root: Path | None = None, size: str | None = None
) -> dict:
    out = validate_rig(rig, source="<rig>", root=root) if isinstance(rig, dict) else load_rig(rig)
    return out if size is None else resize(out, size, root)


def simulate(
    rig: dict | str | os.PathLike,
    out: str | os.PathLike,
    progress: Progress | None = None,
    variant: str | None = None,
    rig_root: str | os.PathLike | None = None,
    *,
    size: str | None = None,
    workers: int = 1,
    dask_scheduler: str | None = None,
) -> Path:
    """Simulate a capture of ``rig`` into the capture folder ``out``; resume if interrupted.

    ``size`` (``test``, ``demo``, ``full``) resizes the rig first, as the tests and the demo do.
    ``workers`` > 1 renders frames on that many local worker processes, ``dask_scheduler``
    (``tcp://host:port``) on a Dask cluster; the capture is the same (``docs/workers.md``).
    Returns the capture folder. Raises :class:`BadInput` if ``out`` holds another rig's capture.
    """
    check_options(workers, dask_scheduler)
    progress = progress or null_progress()
    root = _rig_root(rig, rig_root)
    rig = _as_rig(rig, root, size)
    mod = rigs.get_module(rig["kind"])
    frames = mod.plan_frames(rig)
    ids = [f["id"] for f in frames]
    if len(set(ids)) != len(ids):
        raise RuntimeError("plan_frames returned duplicate frame ids")
    capture = Capture.create_or_resume(out, rig, ids, mod.calibration(rig), rig_root=root)
    missing = set(capture.missing_ids())
    todo = [f for f in frames if f["id"] in missing]
    done_before = len(frames) - len(todo)
    run_frames(
        mod,
        rig,
        todo,
        capture,
        progress,
        variant,
        workers=workers,
        dask_scheduler=dask_scheduler,
        total=len(frames),
        done_before=done_before,
    )
    return capture.root


def fit(
    capture_dir: str | os.PathLike,
    out: str | os.PathLike,
    progress: Progress | None = None,
    rig: dict | str | os.PathLike | None = None,
) -> Path:
    """Fit the model of a finished capture into the model folder ``out``.

    ``rig`` (optional): the same rig with other fitting settings — the tables the kind lists in
    ``KIND.fit_tables`` (slanted edge: ``analysis``) may differ from the capture's rig, nothing
    else may. Without it the capture's own settings are used.
    """
    progress = progress or null_progress()
    capture = Capture.open(capture_dir)
    capture.require_complete()
    mod = rigs.get_module(capture.kind)
    fit_rig = capture.rig
    if rig is not None:
        source = "<rig>" if isinstance(rig, dict) else str(rig)
        fit_rig = _as_rig(rig)
        free = set(mod.KIND.fit_tables)
        for key in sorted(set(fit_rig) | set(capture.rig)):
            if key not in free and key != "name" and fit_rig.get(key) != capture.rig.get(key):
                raise BadInput(
                    f"{source}: [{key}] differs from the rig of capture {capture.root}: only "
                    f"{', '.join(sorted(free)) or 'no tables'} may change between simulate and fit"
                )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    mod.fit(capture, out, progress, rig=fit_rig)
    return out


def validate(
    capture_dir: str | os.PathLike, model_dir: str | os.PathLike, progress: Progress | None = None
) -> dict:
    """Compare a fitted model against the independent truth of its capture.

    Returns the rig's validation and writes it to ``model_dir/validation.json``.
    """
    progress = progress or null_progress()
    capture = Capture.open(capture_dir)
    mod = rigs.get_module(capture.kind)
    model_dir = Path(model_dir)
    validation = mod.validate(capture, model_dir, progress)
    write_json(validation_path(model_dir), validation)
    return validation


def validation_path(model_dir: str | os.PathLike) -> Path:
    """Where :func:`validate` writes its result."""
    return Path(model_dir) / "validation.json"


def run(
    rig: dict | str | os.PathLike,
    out: str | os.PathLike,
    progress: Progress | None = None,
    variant: str | None = None,
    rig_root: str | os.PathLike | None = None,
    *,
    size: str | None = None,
    workers: int = 1,
    dask_scheduler: str | None = None,
) -> dict:
    """Simulate, fit, validate and report ``rig`` into ``out``; returns the report summary.

    Layout: ``out/rig.toml`` (the rig as run, after ``size``), ``out/capture/``,
    ``out/model/``, ``out/report/``. ``workers``, ``dask_scheduler``: where the frames run, as
    in :func:`simulate`.
    """
    check_options(workers, dask_scheduler)
    progress = progress or null_progress()
    root = _rig_root(rig, rig_root)
    rig = _as_rig(rig, root, size)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    mod = rigs.get_module(rig["kind"])
    rig_path = out / "rig.toml"
    if rig_path.exists():
        existing = load_rig(rig_path)
        if existing != rig:
            raise BadInput(
                f"{rig_path}: this folder holds a run of a different rig "
                f"(name {existing['name']!r}): choose another --out folder or delete it"
            )
    else:
        write_text(rig_path, dumps_rig(rig))
    stages = ("simulate", "fit", "validate", "report")
    progress.stage(stages[0], 0, len(stages))
    capture_dir = simulate(
        rig,
        out / "capture",
        progress,
        variant,
        rig_root=root,
        workers=workers,
        dask_scheduler=dask_scheduler,
    )
    progress.stage(stages[1], 1, len(stages))
    model_dir = fit(capture_dir, out / "model", progress)
    progress.stage(stages[2], 2, len(stages))
    validation = validate(capture_dir, model_dir, progress)
    progress.stage(stages[3], 3, len(stages))
    report_dir = out / "report"
    report_dir.mkdir(exist_ok=True)
    capture = Capture.open(capture_dir)
    section = mod.report(capture, model_dir, validation, report_dir)
    write_text(report_dir / "report.md", f"# {rig['name']}\n\n{section}\n")
    summary = {
        "name": rig["name"],
        "kind": rig["kind"],
        "capture": str(capture_dir),
        "model": str(model_dir),
        "report": str(report_dir / "report.md"),
        "validation": validation,
    }
    write_json(report_dir / "report.json", summary)
    progress.update(1.0, "report written")
    return summary


def scenes_dir() -> Path:
    """The embedded default scenes (``scenes/`` beside the engine)."""
    return Path(__file__).resolve().parent.parent / "scenes"


def scene_files() -> list[Path]:
    return sorted(scenes_dir().glob("*.toml"))


def resize(rig: dict, size: str, root: str | os.PathLike | None = None) -> dict:
    """The rig at ``size`` (``test``, ``demo`` or ``full``), via its kind's ``resize``.

    ``root``: the folder its ``path`` fields are relative to (default: the current folder).
    """
    if size not in SIZES:
        raise BadInput(f"size = {size!r}: expected one of {', '.join(map(repr, SIZES))}")
    mod = rigs.get_module(rig["kind"])
    return validate_rig(mod.resize(rig, size), source=f"<{rig['name']} at {size} size>", root=root)


def demo(
    out: str | os.PathLike = "demo-out",
    full: bool = False,
    progress: Progress | None = None,
    variant: str | None = None,
    scenes: list[str | os.PathLike] | None = None,
    *,
    size: str | None = None,
    workers: int = 1,
    dask_scheduler: str | None = None,
) -> Path:
    """Run every embedded scene and write ``out/index.md``, the scenes grouped by rig kind.

    ``size``: ``test``, ``demo`` (the default) or ``full`` (also ``full=True``).
    ``workers``, ``dask_scheduler``: where the frames run, as in :func:`simulate`.
    """
    check_options(workers, dask_scheduler)
    progress = progress or null_progress()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = [Path(s) for s in scenes] if scenes else scene_files()
    if not files:
        raise BadInput(f"{scenes_dir()}: no scene files (*.toml) found")
    size = size or ("full" if full else "demo")
    rigs_in = [(path, load_rig(path)) for path in files]
    order = {k: i for i, k in enumerate(rigs.kind_names())}
    rigs_in.sort(key=lambda pr: order[pr[1]["kind"]])  # stable: file order within a kind
    lines = [
        "# Acquisition Lab demo report",
        "",
        f"Scenes run at **{size}** size. Each section links to its plots and numbers.",
        "",
    ]
    summaries: list[dict[str, Any]] = []
    kind_shown = None
    for i, (path, stored) in enumerate(rigs_in):
        progress.stage(f"scene {path.stem}", i, len(files))
        rig = resize(stored, size, path.parent)
        if rig["kind"] != kind_shown:
            kind_shown = rig["kind"]
            kind = rigs.get_kind(kind_shown)
            lines += [f"# {kind.title}", "", kind.doc, ""]
        t0 = time.perf_counter()
        summary = run(
            rig,
            out / path.stem,
            _ScaledProgress(progress),
            variant,
            path.parent,
            workers=workers,
            dask_scheduler=dask_scheduler,
        )
        summary["seconds"] = round(time.perf_counter() - t0, 1)
        summaries.append(summary)
        rel = Path(path.stem) / "report" / "report.md"
        report_text = (out / rel).read_text(encoding="utf-8")
        # Re-root the scene report's relative links so the index renders its plots too.
        body = report_text.split("\n", 1)[1].replace("](", f"]({path.stem}/report/")
        body = body.replace(f"]({path.stem}/report/http", "](http")
        lines += [f"## {rig['name']} (`{path.name}`, {summary['seconds']} s)", body, ""]
    write_text(out / "index.md", "\n".join(lines))
    write_json(out / "index.json", {"size": size, "scenes": summaries})
    return out / "index.md"


class _ScaledProgress(Progress):
    """Lets a nested ``run`` report its own stages inside one stage of the demo."""

    def __init__(self, parent: Progress):
        super().__init__("none", cancel_event=parent.cancel_event)
        self.parent = parent
        self.warnings = parent.warnings

    def stage(self, name: str, index: int, count: int) -> None:
        self._stage_index, self._stage_count, self._stage = index, max(count, 1), name
        self.update(0.0, name)

    def update(self, fraction: float, message: str = "", force: bool = False) -> None:
        total = (self._stage_index + min(max(fraction, 0.0), 1.0)) / self._stage_count
        text = f"{self._stage}: {message}" if message else self._stage
        self.parent.update(total, f"{self.parent._stage}: {text}", force)

    def warn(self, message: str) -> None:
        self.parent.warn(message)
