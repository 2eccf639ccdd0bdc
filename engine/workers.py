"""Where the frames of a capture run: in this process, on local workers, or on a Dask cluster.

Frames are independent and seeded by ``(seed, frame index)`` only, so any process can render
any frame and the capture is the same (see ``docs/workers.md``):

- ``workers=1`` and no scheduler: one frame after another in this process (the default);
- ``workers=N > 1``: a ``dask.distributed.LocalCluster`` of N worker processes, one thread each;
- ``dask_scheduler="tcp://host:port"``: the workers of a running Dask scheduler.

A task runs in a worker: it opens the capture folder (which must be on a filesystem every worker
shares, under the same path), renders one frame with the rig module's ``simulate_frame``, writes
the frame files atomically (``Capture.write_file``) and *returns* the record. Only this process
adds records to ``capture.json``, so one process writes it; a task that dies with its worker is
rerun elsewhere by Dask and simply writes the same files again.

``dask`` and ``distributed`` are imported only when workers are asked for.
"""

from __future__ import annotations

import hashlib
import json
import numbers
import os
import re
import sys
import time
from pathlib import Path
from typing import Any

from .errors import BadInput, Interrupted

# How long to wait for a scheduler given by address before calling it unreachable.
CONNECT_TIMEOUT = "10s"
# How often the client looks for finished frames and at the cancel flag.
POLL_S = 0.05

_ADDRESS = re.compile(r"^(tcp|tls|ws|wss)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):[0-9]{1,5}$")
# Record fields that measure this run, not the frame; they differ between any two runs.
TIMING_FIELDS = ("seconds", "photons_per_s")


def check_options(workers: Any = 1, dask_scheduler: Any = None) -> None:
    """Raise :class:`BadInput` unless ``workers`` and ``dask_scheduler`` make sense."""
    if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1:
        raise BadInput(
            f"workers = {workers!r} (--workers): expected an integer >= 1 (the number of "
            "local worker processes; 1 renders the frames in this process)"
        )
    if dask_scheduler is None:
        return
    if not isinstance(dask_scheduler, str) or not _ADDRESS.match(dask_scheduler):
        raise BadInput(
            f"dask_scheduler = {dask_scheduler!r} (--dask-scheduler): expected the address of "
            "a running Dask scheduler such as tcp://lab-pc-1:8786"
        )
    if workers != 1:
        raise BadInput(
            f"workers = {workers} with dask_scheduler = {dask_scheduler!r}: give one of them; "
            "with a scheduler, its cluster's workers run the frames"
        )


def run_frames(
    mod,
    rig: dict,
    todo: list[dict],
    capture,
    progress,
    variant: str | None,
    *,
    workers: int = 1,
    dask_scheduler: str | None = None,
    total: int | None = None,
    done_before: int = 0,
) -> None:
    """Render the frames ``todo`` of ``capture`` and record each as it finishes.

    ``total`` frames are planned, ``done_before`` of them were already recorded (a resumed
    capture). Raises :class:`Interrupted` on cancel: the frames finished by then stay recorded.
    """
    check_options(workers, dask_scheduler)
    workers = int(workers)
    total = total if total is not None else done_before + len(todo)
    if workers == 1 and dask_scheduler is None:
        _run_serial(mod, rig, todo, capture, progress, variant, total, done_before)
    elif todo:
        _run_dask(
            rig, todo, capture, progress, variant, workers, dask_scheduler, total, done_before
        )


def _run_serial(mod, rig, todo, capture, progress, variant, total, done_before) -> None:
    for i, frame in enumerate(todo):
        progress.check()
        n = done_before + i
        sub = progress.sub(n / total, (n + 1) / total)
        sub.update(0.0, f"frame {n + 1}/{total}: {frame['id']}", force=True)
        t0 = time.perf_counter()
        record = mod.simulate_frame(rig, frame, capture, sub, variant)
        record.setdefault("id", frame["id"])
        record.setdefault("seconds", round(time.perf_counter() - t0, 3))
        capture.add_frame(record)
        sub.update(1.0, f"frame {n + 1}/{total} done")


# -- Dask ------------------------------------------------------------------------------------


def task_key(capture, frame_id: str) -> str:
    """The Dask key of a frame: the same for the same capture folder, rig and frame, so a
    resubmitted frame is the same task."""
    ident = json.dumps([str(Path(capture.root).resolve()), capture.rig], sort_keys=True)
    return f"acqlab-{hashlib.sha1(ident.encode()).hexdigest()[:12]}-{frame_id}"


def _user_threads() -> int | None:
    env = os.environ.get("ACQLAB_THREADS", "")
    return int(env) if env.isdigit() and int(env) > 0 else None


def _run_dask(rig, todo, capture, progress, variant, workers, address, total, done_before):
    try:
        import distributed
    except ImportError:
        raise BadInput(
            "workers > 1 and dask_scheduler need the `dask` and `distributed` packages: "
            "pip install -r requirements.txt"
        ) from None
    where = address or f"{workers} local workers"
    progress.update(done_before / total, f"starting {where}", force=True)
    cluster = client = None
    pending: set = set()
    try:
        if address:
            client = _connect(distributed, address)
        else:
            cluster = _local_cluster(distributed, workers)
            client = distributed.Client(cluster, set_as_default=False)
        threads = _threads_by_host(distributed, client)
        if not client.scheduler_info().get("workers"):
            progress.warn(f"{where}: no workers yet; frames wait until one joins")
        request = variant or os.environ.get("ACQLAB_MITSUBA_VARIANT") or None
        root = str(Path(capture.root).resolve())
        ids = {}
        for frame in todo:
            fut = client.submit(
                _frame_task,
                rig["kind"],
                rig,
                frame,
                root,
                request,
                threads,
                key=task_key(capture, frame["id"]),
                pure=False,
            )
            ids[fut] = frame["id"]
        pending = set(ids)
        done = done_before
        progress.update(done / total, f"{len(todo)} frames sent to {where}", force=True)
        completed = distributed.as_completed(list(ids), loop=client.loop)
        while pending:
            progress.check()
            finished = completed.next_batch(block=False)
            if not finished:
                time.sleep(POLL_S)
                continue
            results = []
            for fut in finished:
                pending.discard(fut)
                record, warnings = _result(fut, ids[fut])
                capture.add_frame(record)
                results.append((record["id"], warnings))
            for fid, warnings in results:
                done += 1
                for message in warnings:
                    progress.warn(f"frame {fid}: {message}")
                progress.update(done / total, f"frame {done}/{total} done: {fid}", force=True)
    finally:
        _shut_down(client, cluster, pending)


def _connect(distributed, address: str):
    try:
        return distributed.Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise BadInput(
            f"dask_scheduler = {address!r}: no Dask scheduler answered within {CONNECT_TIMEOUT} "
            f"({type(exc).__name__}: {exc}); start one with `dask scheduler` (docs/workers.md)"
        ) from None


def _local_cluster(distributed, workers: int):
    import logging

    try:
        return distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
    except Exception as exc:
        raise RuntimeError(
            f"could not start {workers} local Dask workers ({type(exc).__name__}: {exc}). "
            "Worker processes are spawned and import the main script: a script that calls "
            "simulate/run/demo with workers > 1 must do so under `if __name__ == '__main__':`"
        ) from exc


def _threads_by_host(distributed, client) -> dict[str, int] | int:
    """Mitsuba threads per task: the user's ``ACQLAB_THREADS``, else the host's cores shared by
    the task slots (worker threads) Dask has on that host."""
    user = _user_threads()
    if user is not None:
        return user
    slots: dict[str, int] = {}
    for addr, info in client.scheduler_info().get("workers", {}).items():
        host = info.get("host") or distributed.comm.get_address_host(addr)
        slots[host] = slots.get(host, 0) + int(info.get("nthreads") or 1)
    return slots


def _result(fut, frame_id: str):
    """The task's (record, warnings), or its exception re-raised with the frame id."""
    try:
        return fut.result()
    except (Interrupted, KeyboardInterrupt):
        raise
    except BadInput as exc:
        raise BadInput([f"frame {frame_id}: {line}" for line in str(exc).splitlines()]) from None
    except Exception as exc:
        message = f"frame {frame_id}: {exc}"
        try:
            new = type(exc)(message)
        except Exception:
            new = RuntimeError(f"frame {frame_id}: {type(exc).__name__}: {exc}")
        raise new from exc


def _shut_down(client, cluster, pending) -> None:
    import contextlib

    if client is not None:
        if pending:
            with contextlib.suppress(Exception):
                client.cancel(list(pending), force=True)
        with contextlib.suppress(Exception):
            client.close()
    if cluster is not None:
        with contextlib.suppress(Exception):
            cluster.close()


# -- inside a worker -------------------------------------------------------------------------


class _WorkerProgress:
    """What ``simulate_frame`` gets in a worker: warnings are kept and sent back; cancel is the
    client's business (it cancels the task)."""

    cancelled = False

    def __init__(self):
        self.warnings: list[str] = []

    def update(self, fraction: float, message: str = "", force: bool = False) -> None:
        pass

    def __call__(self, fraction: float, message: str = "") -> None:
        pass

    def sub(self, lo: float, hi: float) -> _WorkerProgress:
        return self

    def check(self) -> None:
        pass

    def warn(self, message: str) -> None:
        self.warnings.append(message)


_applied_threads: int | None = None
_own_threads: list[int | None] = []  # the worker's own ACQLAB_THREADS, read before we set it


def _use_threads(threads: dict[str, int] | int) -> None:
    """Set this worker's Mitsuba threads, before Mitsuba loads or again if it changed.

    An int is the client's ``ACQLAB_THREADS``; a dict (host -> task slots) means the client set
    none: then the worker's own ``ACQLAB_THREADS`` (set where ``dask worker`` was started)
    wins, else the host's cores are shared by its slots.
    """
    global _applied_threads
    if not _own_threads:
        _own_threads.append(_user_threads())
    if isinstance(threads, dict) and _own_threads[0] is not None:
        threads = _own_threads[0]
    if isinstance(threads, dict):
        from distributed import get_worker
        from distributed.comm import get_address_host

        worker = get_worker()
        slots = threads.get(get_address_host(worker.address)) or worker.state.nthreads
        threads = max(1, (os.cpu_count() or 1) // max(1, slots))
    if threads == _applied_threads:
        return
    os.environ["ACQLAB_THREADS"] = str(threads)
    dr = sys.modules.get("drjit")
    if dr is not None:
        dr.set_thread_count(threads)
    _applied_threads = threads


def _frame_task(kind, rig, frame, root, variant, threads):
    """One frame, in a worker process: returns ``(record, warnings)``."""
    from . import rigs
    from .capture import INDEX, Capture

    _use_threads(threads)
    if not (Path(root) / INDEX).is_file():
        import socket

        raise BadInput(
            f"{Path(root) / INDEX}: not found on worker host {socket.gethostname()}: the "
            "capture folder must be on a filesystem every worker shares, under the same path"
        )
    capture = Capture.open(root)
    sink = _WorkerProgress()
    t0 = time.perf_counter()
    record = rigs.get_module(kind).simulate_frame(rig, frame, capture, sink, variant)
    record.setdefault("id", frame["id"])
    record.setdefault("seconds", round(time.perf_counter() - t0, 3))
    return record, sink.warnings
