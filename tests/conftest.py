"""Shared fixtures. Tests import ``engine`` from the repository root."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def run_cli(*args: str, cwd: Path | None = None, env: dict | None = None, timeout: float = 600):
    """Run ``python -m engine ARGS`` in a subprocess; returns the CompletedProcess."""
    full_env = dict(os.environ, PYTHONPATH=str(ROOT))
    if env:
        full_env.update(env)
    return subprocess.run(
        [sys.executable, "-m", "engine", *args],
        cwd=cwd or ROOT,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def simulate_until_frame(rig_file: Path, out: Path, frame: int) -> subprocess.Popen:
    """Start ``simulate --progress json`` and return once frame ``frame`` has started."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "engine",
            "simulate",
            str(rig_file),
            "--out",
            str(out),
            "--progress",
            "json",
        ],
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    for line in proc.stdout:
        event = json.loads(line)
        if event.get("event") == "progress" and event.get("message", "").startswith(
            f"frame {frame}/"
        ):
            return proc
    raise AssertionError(f"simulate ended before frame {frame}: {proc.stderr.read()}")


@pytest.fixture
def cli():
    return run_cli


def small_physical_rig(
    name: str = "small", seed: int = 3, scans: int = 1, sweeps: int = 72
) -> dict:
    """A physical slanted-edge rig small enough for tests (under a second per scan at 72
    sweep positions; about 2.5 s at 400, for tests that must interrupt a scan)."""
    from engine.rigfile import default_rig

    rig = default_rig("slanted_edge", name, seed)
    s = rig["scanner"]
    s.update(camera_width_px=96, camera_height_px=72, sweep_positions=sweeps, fov_deg=2.4)
    rig["target"].update(face_width_mm=10.0, edge_length_mm=20.0)
    if scans > 1:
        rig["series"].update(type="repeatability", scans=scans)
    return rig


_SCENE_RUNS: dict[str, dict] = {}


def run_scene_once(path: Path, tmp_root: Path) -> dict:
    """Run the scene file ``path`` at test size once per test session; return its summary.

    The scene regression tests, the scene claims and the rig-contract walk all read the same
    runs, so every scene is simulated once however many tests look at it.
    """
    from engine.pipeline import run

    key = str(Path(path).resolve())
    if key not in _SCENE_RUNS:
        _SCENE_RUNS[key] = run(path, Path(tmp_root) / Path(path).stem, size="test")
    return _SCENE_RUNS[key]


@pytest.fixture(scope="session")
def scene_runs_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("scenes")
