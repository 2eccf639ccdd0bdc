"""Frames on many workers: speed-up of local Dask workers over the serial loop, and the
scheduler's cost per frame.

Run from the repository root::

    .venv/bin/python benchmarks/bench_workers.py [--workers 2] [--scans 8] [--repeat 2] [--json]

Measured in one process, against a baseline measured in the same run:

1. The baseline: a slanted-edge capture (physical scanner, 128x96 camera, 200 sweep
   positions, ``--scans`` frames) simulated serially in this process (``workers=1``), after
   one warm-up frame so that Mitsuba's import and kernel compiles are not counted.
2. The same capture on ``--workers`` local worker processes (``LocalCluster``, one thread each,
   Mitsuba threads = cores // workers): wall time including the cluster's start and close,
   and the speed-up ``serial / workers``. Each worker process imports Mitsuba and compiles its
   kernels once, which a short capture feels.
   With ``--repeat``, serial and worker runs alternate and the fastest of each counts (other
   people's jobs on a shared machine slow single runs); each pair's ratio is printed too.
3. The scheduler's cost per frame: a no-op task on the same kind of cluster, submit → result
   one at a time (latency) and many at once (seconds per task), against a direct call, and as
   a fraction of the serial seconds per frame.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from engine import pipeline  # noqa: E402
from engine.rigfile import default_rig  # noqa: E402


def bench_rig(scans: int, seed: int = 7) -> dict:
    rig = default_rig("slanted_edge", f"bench-workers-{scans}", seed)
    rig["scanner"].update(
        camera_width_px=128, camera_height_px=96, sweep_positions=200, fov_deg=2.4
    )
    rig["target"].update(face_width_mm=10.0, edge_length_mm=20.0)
    if scans > 1:
        rig["series"].update(type="repeatability", scans=scans)
    return rig


def timed_capture(rig: dict, out: Path, workers: int) -> float:
    t0 = time.perf_counter()
    pipeline.simulate(rig, out, workers=workers)
    return time.perf_counter() - t0


def noop(x):
    return x


def scheduler_overhead(workers: int, tasks: int = 200) -> dict:
    from distributed import Client, LocalCluster, wait

    t0 = time.perf_counter()
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    start_s = time.perf_counter() - t0
    try:
        client.submit(noop, 0, pure=False).result()  # warm-up: the function reaches the workers
        lat = []
        for i in range(tasks // 4):
            t = time.perf_counter()
            client.submit(noop, i, pure=False).result()
            lat.append(time.perf_counter() - t)
        t = time.perf_counter()
        futures = [client.submit(noop, i, pure=False) for i in range(tasks)]
        wait(futures)
        batch_s = (time.perf_counter() - t) / tasks
        t = time.perf_counter()
        for i in range(tasks):
            noop(i)
        direct_s = (time.perf_counter() - t) / tasks
    finally:
        t = time.perf_counter()
        client.close()
        cluster.close()
        close_s = time.perf_counter() - t
    return {
        "cluster_start_s": start_s,
        "cluster_close_s": close_s,
        "latency_s": statistics.median(lat),
        "batch_s_per_task": batch_s,
        "direct_s": direct_s,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scans", type=int, default=8)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    rig = bench_rig(args.scans)
    serial, parallel, same = [], [], True
    with tempfile.TemporaryDirectory(prefix="bench-workers-") as tmp:
        tmp = Path(tmp)
        timed_capture(bench_rig(1, seed=99), tmp / "warm-up", 1)
        for k in range(args.repeat):
            serial.append(timed_capture(rig, tmp / f"serial{k}", 1))
            parallel.append(timed_capture(rig, tmp / f"workers{k}", args.workers))
            same = same and all(
                (tmp / f"serial{k}" / "frames" / p.name).read_bytes() == p.read_bytes()
                for p in (tmp / f"workers{k}" / "frames").iterdir()
            )
    serial_s, workers_s = min(serial), min(parallel)
    over = scheduler_overhead(args.workers)
    per_frame_s = serial_s / args.scans
    result = {
        "cores": os.cpu_count(),
        "workers": args.workers,
        "frames": args.scans,
        "serial_s": round(serial_s, 3),
        "serial_s_per_frame": round(per_frame_s, 3),
        "workers_s": round(workers_s, 3),
        "speed_up": round(serial_s / workers_s, 3),
        "frames_identical": same,
        "serial_runs_s": [round(x, 3) for x in serial],
        "workers_runs_s": [round(x, 3) for x in parallel],
        "pairwise_speed_ups": [round(a / b, 3) for a, b in zip(serial, parallel, strict=True)],
        "cluster_start_s": round(over["cluster_start_s"], 3),
        "cluster_close_s": round(over["cluster_close_s"], 3),
        "task_latency_ms": round(over["latency_s"] * 1e3, 3),
        "task_batch_ms": round(over["batch_s_per_task"] * 1e3, 3),
        "direct_call_us": round(over["direct_s"] * 1e6, 3),
        "latency_vs_direct": round(over["latency_s"] / over["direct_s"]),
        "latency_vs_frame": round(over["latency_s"] / per_frame_s, 5),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f"{result['cores']} cores, {args.workers} local workers, {args.scans} frames, "
        f"best of {args.repeat} (serial {result['serial_runs_s']}, workers "
        f"{result['workers_runs_s']}), load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"baseline: serial capture {serial_s:.2f} s ({per_frame_s:.3f} s per frame, 1.00x)\n"
        f"workers:  {workers_s:.2f} s including cluster start/close: speed-up "
        f"{result['speed_up']:.2f}x; frames identical to serial: {same}\n"
        f"cluster:  start {over['cluster_start_s']:.2f} s, close {over['cluster_close_s']:.2f} s\n"
        f"per task: submit->result {result['task_latency_ms']:.2f} ms one at a time "
        f"({result['latency_vs_direct']}x a direct call of {result['direct_call_us']:.2f} us; "
        f"{100 * result['latency_vs_frame']:.2f} % of a serial frame), "
        f"{result['task_batch_ms']:.2f} ms per task when {200} are in flight"
    )
    print(f"speed-up of each alternating pair: {result['pairwise_speed_ups']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
