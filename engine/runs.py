"""Run folders: where a job of a rig works, and the engine command lines of rig jobs.

A run folder is ``<output root>/<slug(rig name)>`` and holds ``rig.toml``, ``inputs/`` (copies
of the files the rig's ``path`` keys name), ``capture/``, ``model/`` and ``report/``. When the
folder already holds a *different* rig, the next free ``<slug>-2``, ``<slug>-3`` ... is used;
when it holds the same rig, the job resumes there. So jobs of one rig resume, and jobs of other
rigs never overwrite each other. The Blender extension stages a rig and calls
:func:`prepare_run`; a script can do the same without Blender.

:func:`job_args` gives the ``python -m engine`` arguments of the rig jobs (``run``,
``simulate``, ``fit``, ``validate``) in a run folder, with the parallel options of the
simulation (``--workers``, ``--dask-scheduler``) only where they differ from the default.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from .errors import BadInput
from .rigfile import field_active, load_rig, save_rig, validate_rig

MAX_RUN_FOLDERS = 999
VERBS = ("run", "simulate", "fit", "validate")
PARALLEL_VERBS = ("run", "simulate")  # the verbs that simulate frames


def slug(name: str) -> str:
    """A folder name for a rig name: letters, digits, ``._-``; at most 60 characters."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._")[:60] or "rig"


def _input_copies(rig: dict, root: Path) -> tuple[dict, list[tuple[Path, Path]], list[str]]:
    """The rig with its path values pointing into ``inputs/``, the copies to make, warnings."""
    from .rigs import get_kind

    rig = {k: (dict(v) if isinstance(v, dict) else v) for k, v in rig.items()}
    schema = get_kind(rig["kind"]).schema
    copies: list[tuple[Path, Path]] = []
    taken: dict[str, Path] = {}
    warnings: list[str] = []
    for section, fields in schema.items():
        for key, field in fields.items():
            if field.kind != "path" or key not in rig.get(section, {}):
                continue
            source = (root / rig[section][key]).resolve()
            if not source.is_file():
                if field_active(field, rig):
                    warnings.append(
                        f"[{section}] {key} = {rig[section][key]!r}: no such file in {root}; "
                        "the job will fail where it reads it"
                    )
                continue
            name = source.name
            if name in taken and taken[name] != source:
                name = f"{section}.{key}.{name}"  # two different files of the same name
            taken[name] = source
            rel = f"inputs/{name}"
            copies.append((source, Path(rel)))
            rig[section][key] = rel
    return rig, copies, warnings


def choose_run_dir(rig: dict, output_root: str | os.PathLike) -> Path:
    """``<output_root>/<slug(name)>``, or the first ``-N`` sibling that is free or holds ``rig``."""
    base = Path(output_root) / slug(rig["name"])
    for n in range(1, MAX_RUN_FOLDERS + 1):
        run_dir = base if n == 1 else base.with_name(f"{base.name}-{n}")
        rig_path = run_dir / "rig.toml"
        if not rig_path.exists():
            return run_dir
        try:
            if load_rig(rig_path) == rig:
                return run_dir
        except BadInput:
            continue  # a broken rig file belongs to nobody: leave it alone
    raise BadInput(
        f"{base}: {MAX_RUN_FOLDERS} run folders of other rigs: clean up the output folder"
    )


def prepare_run(
    rig: dict, root: str | os.PathLike | None, output_root: str | os.PathLike
) -> tuple[dict, Path, list[str]]:
    """Make the run folder of ``rig`` and write its ``rig.toml``; return ``(rig, run_dir,
    warnings)``.

    ``rig`` is validated with ``root`` (the folder its relative paths start from; None: the
    current folder). Files that its ``path`` keys name are copied into ``inputs/`` of the run
    folder and the returned rig points there (a rig file's paths are relative to its own
    folder); a missing file that the rig uses gives a warning. Raises
    :class:`~engine.errors.BadInput` for an invalid rig.
    """
    root_path = Path(root) if root is not None else Path.cwd()
    rig = validate_rig(rig, source=f"rig {rig.get('name', '')!r}".strip(), root=root_path)
    rig, copies, warnings = _input_copies(rig, root_path)
    run_dir = choose_run_dir(rig, output_root)
    run_dir.mkdir(parents=True, exist_ok=True)
    for source, rel in copies:
        target = run_dir / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        if not target.exists() or target.stat().st_size != source.stat().st_size:
            shutil.copyfile(source, target)
    rig_path = run_dir / "rig.toml"
    if not rig_path.exists():
        save_rig(rig, rig_path)
    return rig, run_dir, warnings


def write_fit_rig(run_dir: str | os.PathLike, rig: dict, tables: tuple[str, ...]) -> Path:
    """The rig of a refit: the run folder's ``rig.toml`` with ``tables`` taken from ``rig``.

    Fitting may use other settings than the capture in its kind's fit tables (slanted edge:
    ``analysis``) without simulating again; the other tables stay those of the capture. Writes
    ``fit.toml`` in the run folder and returns its path (``rig.toml`` itself when ``tables``
    is empty).
    """
    d = Path(run_dir)
    if not tables:
        return d / "rig.toml"
    fit = load_rig(d / "rig.toml")
    for table in tables:
        fit[table] = dict(rig[table])
    path = d / "fit.toml"
    save_rig(fit, path)
    return path


def parallel_args(workers: int = 1, dask_scheduler: str = "") -> list[str]:
    """``--workers N`` (only N > 1) and ``--dask-scheduler ADDRESS`` (only when given)."""
    args: list[str] = []
    if workers and int(workers) > 1:
        args += ["--workers", str(int(workers))]
    if dask_scheduler and dask_scheduler.strip():
        args += ["--dask-scheduler", dask_scheduler.strip()]
    return args


def job_args(
    verb: str,
    run_dir: str | os.PathLike,
    *,
    fit_rig: str | os.PathLike | None = None,
    workers: int = 1,
    dask_scheduler: str = "",
) -> list[str]:
    """The ``python -m engine`` arguments of a rig job in ``run_dir``.

    ``run``: the whole pipeline into the run folder; ``simulate``: ``capture/``; ``fit``:
    ``capture/`` → ``model/`` with ``fit_rig`` (default ``rig.toml``) for the fitting tables;
    ``validate``: ``capture/`` against ``model/``. ``workers`` and ``dask_scheduler`` apply to
    the verbs that simulate (:data:`PARALLEL_VERBS`).
    """
    d = Path(run_dir)
    if verb == "run":
        args = ["run", str(d / "rig.toml"), "--out", str(d)]
    elif verb == "simulate":
        args = ["simulate", str(d / "rig.toml"), "--out", str(d / "capture")]
    elif verb == "fit":
        rig = Path(fit_rig) if fit_rig is not None else d / "rig.toml"
        args = ["fit", str(d / "capture"), "--out", str(d / "model"), "--rig", str(rig)]
    elif verb == "validate":
        args = ["validate", str(d / "capture"), str(d / "model")]
    else:
        raise ValueError(f"verb {verb!r}: expected one of {', '.join(VERBS)}")
    if verb in PARALLEL_VERBS:
        args += parallel_args(workers, dask_scheduler)
    return args
