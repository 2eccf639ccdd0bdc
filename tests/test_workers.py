"""Frames on many workers: local Dask workers and a real scheduler give the serial capture.

Every cluster here listens on 127.0.0.1 only and is torn down by its fixture.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, run_cli, small_physical_rig

pytest.importorskip("distributed")

from engine import pipeline, workers  # noqa: E402
from engine.errors import BadInput, Interrupted  # noqa: E402
from engine.progress import Progress  # noqa: E402
from engine.rigfile import load_rig, save_rig  # noqa: E402

SCANS = 4


@pytest.fixture(autouse=True)
def _no_parent_on_sys_path(monkeypatch):
    """The repository root is a package (the Blender extension), so pytest puts its parent
    folder first on sys.path; spawned worker processes inherit sys.path, and there a sibling
    folder, or this checkout itself, named like a module they import (a worktree called `dask`)
    would shadow it."""
    parent = ROOT.parent
    monkeypatch.setattr(sys, "path", [p for p in sys.path if Path(p or ".").resolve() != parent])


def _rig(name="workers"):
    return small_physical_rig(name, seed=11, scans=SCANS)


def _index(capture: Path) -> dict:
    return json.loads((capture / "capture.json").read_text())


def assert_same_capture(a: Path, b: Path) -> None:
    """Byte-identical frame files; capture.json equal except the timing fields."""
    ia, ib = _index(a), _index(b)
    assert ia["complete"] and ib["complete"]
    assert [r["id"] for r in ia["frames"]] == [r["id"] for r in ib["frames"]]
    for ra, rb in zip(ia["frames"], ib["frames"], strict=True):
        fa = (a / ra["file"]).read_bytes()
        fb = (b / rb["file"]).read_bytes()
        assert fa == fb, f"frame file {ra['file']} differs"
    for index in (ia, ib):
        for rec in index["frames"]:
            for key in workers.TIMING_FIELDS:
                rec.pop(key, None)
    assert ia == ib


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "capture"
    pipeline.simulate(_rig(), out)
    return out


def _recorder():
    events: list[dict] = []
    return events, Progress("none", callback=events.append)


def _done_messages(events):
    return [e["message"] for e in events if " done: " in e.get("message", "")]


def test_local_workers_equal_serial(serial, tmp_path):
    events, progress = _recorder()
    out = pipeline.simulate(_rig(), tmp_path / "capture", progress, workers=2)
    assert_same_capture(out, serial)
    done = _done_messages(events)
    assert [m.split(":")[0] for m in done] == [f"frame {k}/{SCANS} done" for k in range(1, 5)]
    fractions = [e["fraction"] for e in events if " done: " in e.get("message", "")]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0


def test_light_source_frames_equal_serial(tmp_path):
    """A rig whose frames share a photon pass: each worker redoes it, with the same result."""
    scene = pipeline.scenes_dir() / "light_flashlight_setup_a.toml"
    rig = pipeline.resize(load_rig(scene), "test")
    a = pipeline.simulate(rig, tmp_path / "serial", rig_root=scene.parent)
    b = pipeline.simulate(rig, tmp_path / "workers", rig_root=scene.parent, workers=2)
    assert_same_capture(a, b)


def test_cancel_keeps_finished_frames_and_resumes(serial, tmp_path):
    events: list[dict] = []

    def on_event(event):
        events.append(event)
        if event.get("message", "").startswith("frame 1/"):
            progress.cancel()

    progress = Progress("none", callback=on_event)
    out = tmp_path / "capture"
    t0 = time.perf_counter()
    with pytest.raises(Interrupted):
        pipeline.simulate(_rig(), out, progress, workers=2)
    assert time.perf_counter() - t0 < 60
    index = _index(out)
    assert 1 <= len(index["frames"]) < SCANS and not index["complete"]

    again, progress2 = _recorder()
    pipeline.simulate(_rig(), out, progress2, workers=2)
    assert_same_capture(out, serial)
    done = _done_messages(again)
    assert len(done) == SCANS - len(index["frames"])
    assert done[-1].startswith(f"frame {SCANS}/{SCANS} done")


# -- a real scheduler and workers, as on a lab network -------------------------------------


def _wait_for(predicate, timeout_s: float, what: str):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


@contextlib.contextmanager
def dask_cluster(tmp_path: Path, n_workers: int = 2):
    """`dask scheduler` + n `dask worker` processes on 127.0.0.1; yields (address, workers)."""
    from distributed import Client

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    tmp_path.mkdir(parents=True, exist_ok=True)
    sched_file = tmp_path / "scheduler.json"
    procs: list[subprocess.Popen] = []

    def start(args, log):
        with open(tmp_path / log, "w") as fh:
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", *args],
                    cwd=ROOT,
                    env=env,
                    stdout=fh,
                    stderr=subprocess.STDOUT,
                )
            )
        return procs[-1]

    try:
        start(
            [
                "distributed.cli.dask_scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sched_file),
            ],
            "scheduler.log",
        )
        _wait_for(lambda: sched_file.exists() and sched_file.stat().st_size, 60, "the scheduler")
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker_procs = [
            start(
                [
                    "distributed.cli.dask_worker",
                    address,
                    "--host",
                    "127.0.0.1",
                    "--nworkers",
                    "1",
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--name",
                    f"w{i}",
                    "--local-directory",
                    str(tmp_path / f"w{i}"),
                ],
                f"worker{i}.log",
            )
            for i in range(n_workers)
        ]
        with Client(address, timeout="30s", set_as_default=False) as client:
            client.wait_for_workers(n_workers, timeout=60)
        yield address, worker_procs
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=15)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    with dask_cluster(tmp_path_factory.mktemp("cluster")) as (address, _):
        yield address


def test_scheduler_workers_equal_serial(scheduler, serial, tmp_path):
    events, progress = _recorder()
    out = pipeline.simulate(_rig(), tmp_path / "capture", progress, dask_scheduler=scheduler)
    assert_same_capture(out, serial)
    assert len(_done_messages(events)) == SCANS


def test_capture_folder_missing_on_workers_names_frame(scheduler, tmp_path):
    """A worker that cannot see the capture folder: BadInput naming the frame and the cause."""

    class Elsewhere:  # a capture whose folder the workers cannot see
        root = tmp_path / "not-shared"
        rig = _rig()

        def add_frame(self, record):
            raise AssertionError("no frame can finish")

    from engine import rigs

    mod = rigs.get_module("slanted_edge")
    frames = mod.plan_frames(Elsewhere.rig)
    with pytest.raises(BadInput) as info:
        workers.run_frames(
            mod, Elsewhere.rig, frames, Elsewhere(), Progress(), None, dask_scheduler=scheduler
        )
    message = str(info.value)
    assert message.startswith("frame scan_00") and "filesystem every worker shares" in message


def test_killed_worker_frames_rerun_elsewhere(serial, tmp_path):
    """SIGKILL a worker that holds a frame once the first frame is in: Dask reruns that frame
    on the other worker and the capture is the serial one."""
    from distributed import Client

    killed: dict = {}
    with dask_cluster(tmp_path / "cluster") as (address, worker_procs):
        with Client(address, timeout="30s", set_as_default=False) as spy:

            def on_event(event):
                if killed or not event.get("message", "").startswith("frame 1/"):
                    return
                info = spy.scheduler_info()["workers"]
                for addr, keys in spy.processing().items():
                    frames = [k for k in keys if str(k).startswith("acqlab-")]
                    if frames:
                        victim = worker_procs[int(info[addr]["name"][1:])]
                        victim.send_signal(signal.SIGKILL)
                        killed.update(proc=victim, frames=frames)
                        return

            out = tmp_path / "capture"
            progress = Progress("none", callback=on_event)
            pipeline.simulate(_rig(), out, progress, dask_scheduler=address)
        assert killed, "no worker held a frame after the first one finished"
        assert killed["proc"].wait(timeout=10) == -signal.SIGKILL
        assert_same_capture(out, serial)


def test_unreachable_scheduler_is_bad_input(monkeypatch, tmp_path):
    monkeypatch.setattr(workers, "CONNECT_TIMEOUT", "1s")
    with pytest.raises(BadInput, match=r"'tcp://127\.0\.0\.1:9': no Dask scheduler answered"):
        pipeline.simulate(_rig(), tmp_path / "capture", dask_scheduler="tcp://127.0.0.1:9")


@pytest.mark.parametrize(
    ("workers_", "scheduler_", "match"),
    [
        (0, None, r"workers = 0 \(--workers\): expected an integer >= 1"),
        (1.5, None, r"workers = 1\.5"),
        (1, "127.0.0.1:8786", r"expected the address of a running Dask scheduler"),
        (2, "tcp://127.0.0.1:8786", r"give one of them"),
    ],
)
def test_bad_options_are_bad_input(workers_, scheduler_, match, tmp_path):
    with pytest.raises(BadInput, match=match):
        pipeline.run(_rig(), tmp_path / "run", workers=workers_, dask_scheduler=scheduler_)
    assert not (tmp_path / "run").exists()  # refused before anything is written


# -- CLI -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rig") / "workers.toml"
    save_rig(_rig(), path)
    return path


def test_cli_simulate_with_workers(rig_file, tmp_path):
    out = tmp_path / "capture"
    proc = run_cli(
        "simulate", str(rig_file), "--out", str(out), "--workers", "2", "--progress", "json"
    )
    assert proc.returncode == 0, proc.stderr
    events = [json.loads(line) for line in proc.stdout.splitlines()]
    assert events[-1]["event"] == "done"
    assert len(_done_messages(events)) == SCANS
    # the same rig file serially, in this process (its capture records the file's folder)
    assert_same_capture(out, pipeline.simulate(rig_file, tmp_path / "serial"))


def test_cli_bad_workers_exits_2(rig_file, tmp_path):
    proc = run_cli("simulate", str(rig_file), "--out", str(tmp_path / "c"), "--workers", "0")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert lines == [
        "error: workers = 0 (--workers): expected an integer >= 1 (the number of local worker "
        "processes; 1 renders the frames in this process)"
    ]
