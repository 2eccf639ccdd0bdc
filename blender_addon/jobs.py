"""The job runner: ``python -m engine VERB ... --progress json`` in a subprocess.

How the subprocess finds the engine and the bundled wheels: it is Blender's own Python
(``sys.executable``), started in the extension folder (``cwd``) with ``PYTHONPATH`` = the
extension folder followed by Blender's ``sys.path``. The extension folder holds ``engine/`` as
a plain top-level package (it uses relative imports only); Blender's ``sys.path`` holds the
folder where Blender unpacked the extension's wheels (``<extensions>/.local/lib/python3.11/
site-packages``) and Blender's own numpy. The Mitsuba variant and thread count go in as
``ACQLAB_MITSUBA_VARIANT`` and ``ACQLAB_THREADS``.

Threads and Blender data. Two reader threads move the process's stdout lines (JSON events)
and stderr lines into a queue and touch nothing else; :func:`poll`, a ``bpy.app.timers``
function, drains the queue in the main thread, updates ``window_manager.acqlab_job`` and the
status-bar progress, and, once the process has ended, calls the job's ``on_done`` (which
imports results) — in the main thread.

Background mode (``blender -b`` and the ``bpy`` module) has no event loop, so timers never
fire: there :func:`start` runs the job to the end before returning, calling :func:`poll` in a
loop. Scripts can therefore call ``bpy.ops.acqlab.*`` operators one after the other. Setting
``SYNC_IN_BACKGROUND = False`` keeps the asynchronous path in background mode; the caller then
drives :func:`poll` itself (the tests do, to kill the engine mid-job).

Cancel sends SIGTERM (the engine stops at its next check, exit 130, finished frames kept) and
SIGKILL after :data:`KILL_AFTER_S`. An engine that dies any other way (a crash, ``kill -9``)
leaves the job FAILED with the exit status and the end of its stderr; the next job starts clean.
"""

from __future__ import annotations

import collections
import json
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import bpy

from ..engine.runs import job_args
from .props import EXTENSION_DIR

POLL_INTERVAL_S = 0.2
KILL_AFTER_S = 5.0
SYNC_IN_BACKGROUND = True
STDERR_TAIL = 60


@dataclass
class JobSpec:
    """What to run. ``args`` follow ``python -m engine``; ``on_done(scene, result)`` runs in
    the main thread after a successful job and may return a message for the panel."""

    title: str
    args: list[str]
    progress_json: bool = True
    scene_name: str = ""
    log_dir: str = ""
    variant: str = "auto"
    threads: int = 0
    on_done: Callable | None = None


def rig_job_spec(
    verb: str,
    run_dir: str | os.PathLike,
    *,
    title: str,
    fit_rig: str | os.PathLike | None = None,
    workers: int = 1,
    dask_scheduler: str = "",
    variant: str = "auto",
    threads: int = 0,
    scene_name: str = "",
    on_done: Callable | None = None,
) -> JobSpec:
    """The job of a rig verb (``run``, ``simulate``, ``fit``, ``validate``) in a run folder.

    The command line is ``engine.runs.job_args``: ``--workers N`` (N > 1) and
    ``--dask-scheduler ADDRESS`` (when set) go to the verbs that simulate. The log goes into the
    run folder.
    """
    return JobSpec(
        title=title,
        args=job_args(
            verb, run_dir, fit_rig=fit_rig, workers=workers, dask_scheduler=dask_scheduler
        ),
        scene_name=scene_name,
        log_dir=str(run_dir),
        variant=variant,
        threads=threads,
        on_done=on_done,
    )


@dataclass
class Job:
    spec: JobSpec
    process: subprocess.Popen
    lines: queue.Queue = field(default_factory=queue.Queue)
    readers: list[threading.Thread] = field(default_factory=list)
    open_streams: int = 2
    stderr_tail: collections.deque = field(
        default_factory=lambda: collections.deque(maxlen=STDERR_TAIL)
    )
    raw_stdout: list[str] = field(default_factory=list)
    log: list[str] = field(default_factory=list)
    result: dict | None = None
    error_event: dict | None = None
    warnings: list[str] = field(default_factory=list)
    started: float = field(default_factory=time.monotonic)
    cancel_at: float | None = None
    killed: bool = False


class JobError(Exception):
    """A job could not start or did not finish (the message says why)."""


_job: Job | None = None
_last_outcome: dict = {}
_in_timer = False


# -- the subprocess --------------------------------------------------------------------------


def engine_environment(variant: str = "auto", threads: int = 0) -> dict[str, str]:
    env = dict(os.environ)
    paths = [str(EXTENSION_DIR)] + [p for p in sys.path if p]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONIOENCODING"] = "utf-8"
    if variant and variant != "auto":
        env["ACQLAB_MITSUBA_VARIANT"] = variant
    if threads and threads > 0:
        env["ACQLAB_THREADS"] = str(threads)
    return env


def engine_command(args: list[str], progress_json: bool = True) -> list[str]:
    cmd = [sys.executable, "-m", "engine", *args]
    if progress_json:
        cmd += ["--progress", "json"]
    return cmd


def _reader(stream, tag: str, lines: queue.Queue) -> None:
    # Runs in a worker thread: only reads the pipe and fills the queue, never touches bpy.
    try:
        for line in iter(stream.readline, ""):
            lines.put((tag, line.rstrip("\r\n")))
    except (OSError, ValueError):
        pass
    finally:
        lines.put((tag, None))


def is_running() -> bool:
    return _job is not None


def current() -> Job | None:
    return _job


def last_outcome() -> dict:
    """``{"status", "error", "result", "exit_code"}`` of the last finished job."""
    return dict(_last_outcome)


def _window_manager():
    wms = bpy.data.window_managers
    return wms[0] if len(wms) else None


def _job_props():
    wm = _window_manager()
    return getattr(wm, "acqlab_job", None) if wm is not None else None


def _redraw() -> None:
    wm = _window_manager()
    if wm is None:
        return
    for window in wm.windows:
        screen = window.screen
        if screen is None:
            continue
        for area in screen.areas:
            if area.type in ("VIEW_3D", "PREFERENCES"):
                area.tag_redraw()


def start(spec: JobSpec) -> Job:
    """Start a job; in background mode run it to the end (see the module docstring)."""
    global _job
    if _job is not None:
        raise JobError(f"a job is running ({_job.spec.title}): wait for it or cancel it")
    cmd = engine_command(spec.args, spec.progress_json)
    try:
        process = subprocess.Popen(
            cmd,
            cwd=str(EXTENSION_DIR),
            env=engine_environment(spec.variant, spec.threads),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            encoding="utf-8",
            errors="replace",
            bufsize=1,
        )
    except OSError as exc:
        raise JobError(f"cannot start the engine ({sys.executable}): {exc}") from None
    job = Job(spec=spec, process=process)
    for stream, tag in ((process.stdout, "out"), (process.stderr, "err")):
        t = threading.Thread(
            target=_reader, args=(stream, tag, job.lines), daemon=True, name=f"acqlab-{tag}"
        )
        t.start()
        job.readers.append(t)
    _job = job
    props = _job_props()
    if props is not None:
        props.status = "RUNNING"
        props.title = spec.title
        props.stage = ""
        props.fraction = 0.0
        props.message = "starting the engine"
        props.error = ""
        props.exit_code = 0
        props.result = ""
        props.warnings = ""
        props.log_path = ""
        props.cancel_requested = False
    wm = _window_manager()
    if wm is not None:
        wm.progress_begin(0.0, 1.0)
    if bpy.app.background and SYNC_IN_BACKGROUND:
        try:
            while poll() is not None:
                time.sleep(0.02)
        except KeyboardInterrupt:
            cancel()
            while poll() is not None:
                time.sleep(0.02)
    elif not bpy.app.timers.is_registered(_timer):
        bpy.app.timers.register(_timer, first_interval=POLL_INTERVAL_S)
    return job


def cancel() -> bool:
    """Ask the running job to stop (SIGTERM now, SIGKILL after KILL_AFTER_S)."""
    job = _job
    if job is None:
        return False
    if job.cancel_at is None:
        job.cancel_at = time.monotonic()
        try:
            job.process.terminate()
        except OSError:
            pass
        props = _job_props()
        if props is not None:
            props.cancel_requested = True
            props.message = "cancelling: the engine stops after the current step"
    return True


def _handle_event(job: Job, event: dict, props) -> None:
    kind = event.get("event")
    if kind == "start" and props is not None:
        props.message = f"started {event.get('job', '')}".strip()
    elif kind == "stage" and props is not None:
        i, n = int(event.get("index", 0)), int(event.get("count", 1))
        props.stage = f"{event.get('stage', '')} ({i + 1}/{n})"
    elif kind == "progress":
        fraction = min(max(float(event.get("fraction", 0.0)), 0.0), 1.0)
        if props is not None:
            props.fraction = fraction
            props.message = str(event.get("message") or event.get("stage") or "")
        wm = _window_manager()
        if wm is not None:
            wm.progress_update(fraction)
    elif kind == "warning":
        job.warnings.append(str(event.get("message", "")))
        if props is not None:
            props.warnings = "\n".join(job.warnings[-20:])
    elif kind == "done":
        job.result = event.get("result") if isinstance(event.get("result"), dict) else {}
    elif kind == "error":
        job.error_event = event


def _drain(job: Job, props) -> None:
    while True:
        try:
            tag, line = job.lines.get_nowait()
        except queue.Empty:
            return
        if line is None:
            job.open_streams -= 1
            continue
        job.log.append(("" if tag == "out" else "stderr: ") + line)
        if tag == "err":
            if line.strip():
                job.stderr_tail.append(line)
            continue
        event = None
        if job.spec.progress_json and line.startswith("{"):
            try:
                event = json.loads(line)
            except ValueError:
                event = None
        if isinstance(event, dict) and "event" in event:
            _handle_event(job, event, props)
        else:
            job.raw_stdout.append(line)


def _signal_name(rc: int) -> str:
    try:
        return signal.Signals(-rc).name
    except ValueError:
        return f"signal {-rc}"


def _failure_message(job: Job, rc: int) -> str:
    problems = [ln[len("error: ") :] for ln in job.stderr_tail if ln.startswith("error: ")]
    if rc == 2 and problems:
        return "bad input: " + "; ".join(problems)
    if job.error_event and job.error_event.get("message"):
        text = str(job.error_event["message"])
        return text if rc != 1 else f"internal error in the engine: {text}"
    if rc < 0:
        tail = " | ".join(list(job.stderr_tail)[-3:])
        return (
            f"the engine process was killed ({_signal_name(rc)}) before it finished"
            + (f"; its last output: {tail}" if tail else "")
            + ". Finished frames are kept: run the job again to resume"
        )
    tail = " | ".join(list(job.stderr_tail)[-3:]) or "no output"
    return f"the engine exited with code {rc}: {tail}"


def _write_log(job: Job) -> str:
    folder = Path(job.spec.log_dir) if job.spec.log_dir else Path(tempfile.gettempdir())
    try:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "acqlab-job.log"
        head = " ".join(engine_command(job.spec.args, job.spec.progress_json))
        path.write_text(head + "\n" + "\n".join(job.log) + "\n", encoding="utf-8")
        return str(path)
    except OSError:
        return ""


def _finish(job: Job, props) -> None:
    global _job
    rc = job.process.returncode
    outcome = {
        "status": "DONE",
        "error": "",
        "result": job.result,
        "exit_code": rc,
        "warnings": list(job.warnings),
    }
    if rc == 0:
        if job.result is None:
            text = "\n".join(job.raw_stdout).strip()
            try:
                job.result = json.loads(text) if text else {}
            except ValueError:
                job.result = {"output": text}
            outcome["result"] = job.result
    elif rc == 130 or (job.cancel_at is not None and rc != 0):
        outcome["status"] = "CANCELLED"
        outcome["error"] = "cancelled: finished frames are kept; run the job again to resume"
    else:
        outcome["status"] = "FAILED"
        outcome["error"] = _failure_message(job, rc)
    message = ""
    if outcome["status"] == "DONE" and job.spec.on_done is not None:
        scene = bpy.data.scenes.get(job.spec.scene_name) if job.spec.scene_name else None
        try:
            message = job.spec.on_done(scene, job.result or {}) or ""
        except Exception as exc:  # the import failed: say so, keep Blender running
            outcome["status"] = "FAILED"
            outcome["error"] = f"the job finished but its result could not be used: {exc}"
    log_path = _write_log(job)
    _job = None
    _last_outcome.clear()
    _last_outcome.update(outcome, log_path=log_path)
    if props is not None:
        props.status = outcome["status"]
        props.exit_code = rc if rc is not None else 0
        props.error = outcome["error"]
        props.cancel_requested = False
        props.log_path = log_path
        if outcome["status"] == "DONE":
            props.fraction = 1.0
            props.message = message or "done"
            props.result = _result_text(job.result)
        else:
            props.message = outcome["error"]
    wm = _window_manager()
    if wm is not None:
        wm.progress_end()
    # Called from the timer itself, returning None ends it; called directly, unregister it.
    if not _in_timer and bpy.app.timers.is_registered(_timer):
        bpy.app.timers.unregister(_timer)


def _result_text(result) -> str:
    if not isinstance(result, dict):
        return str(result)
    for key in ("report", "model", "capture", "output"):
        if isinstance(result.get(key), str):
            return f"{key}: {result[key]}"
    if "acquisition_lab" in result and "chosen_variant" in result:  # doctor --json
        chosen = result["chosen_variant"] or {}
        return f"engine {result['acquisition_lab']}, Mitsuba variant {chosen.get('variant')}"
    return ", ".join(f"{k}: {v}" for k, v in list(result.items())[:4])


def poll() -> float | None:
    """Move the job's output into Blender; returns the next interval, or None when done.

    The timer function; safe to call directly (background mode, tests).
    """
    job = _job
    if job is None:
        return None
    props = _job_props()
    _drain(job, props)
    if job.cancel_at is not None and not job.killed:
        if time.monotonic() - job.cancel_at > KILL_AFTER_S and job.process.poll() is None:
            job.process.kill()
            job.killed = True
    if job.process.poll() is None or job.open_streams > 0:
        _redraw()
        return POLL_INTERVAL_S
    for t in job.readers:
        t.join(timeout=1.0)
    _drain(job, props)
    _finish(job, props)
    _redraw()
    return None


def _timer() -> float | None:
    global _in_timer
    _in_timer = True
    try:
        return poll()
    except Exception as exc:  # a timer that raises is dropped silently: report instead
        print(f"Acquisition Lab: job poll failed: {exc}", file=sys.stderr)
        return POLL_INTERVAL_S
    finally:
        _in_timer = False


def wait(timeout_s: float | None = None) -> dict:
    """Drive :func:`poll` until the job ends (for scripts and tests); returns the outcome."""
    t0 = time.monotonic()
    while _job is not None:
        if poll() is None:
            break
        if timeout_s is not None and time.monotonic() - t0 > timeout_s:
            raise JobError(f"the job did not finish within {timeout_s:.0f} s")
        time.sleep(0.02)
    return last_outcome()


def shutdown() -> None:
    """Stop everything (unregister): end the process, the timer and the status-bar progress."""
    global _job
    job = _job
    if job is not None:
        try:
            job.process.kill()
            job.process.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            pass
        _job = None
        wm = _window_manager()
        if wm is not None:
            wm.progress_end()
    if bpy.app.timers.is_registered(_timer):
        bpy.app.timers.unregister(_timer)
