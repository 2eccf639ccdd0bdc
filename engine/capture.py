"""Capture folders: ``capture.json`` plus frame files, written frame by frame and resumable.

Layout (see ``docs/capture-folder.md``)::

    CAPTURE_DIR/
      capture.json        format, schema, kind, the rig as run, software, calibration,
                          planned frame ids, one record per finished frame, complete flag
      frames/...          frame files (PLY scans, EXR images, .npz arrays)

Every frame file is written under a temporary name and renamed; ``capture.json`` is rewritten
atomically after each frame. A frame counts as done only once its record is in
``capture.json``, so an interrupted run leaves a valid folder that ``simulate`` completes. A
folder that holds a capture of a different rig is refused, never overwritten.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import __version__
from .atomic import atomic_path, write_json
from .errors import BadInput

FORMAT = "acquisition_lab.capture"
SCHEMA = 1
INDEX = "capture.json"


def software_versions() -> dict:
    from importlib import metadata

    def v(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "absent"

    return {
        "acquisition_lab": __version__,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "numpy": v("numpy"),
        "mitsuba": v("mitsuba"),
        "drjit": v("drjit"),
    }


def _rig_difference(a: dict, b: dict, prefix: str = "") -> str | None:
    for key in sorted(set(a) | set(b)):
        where = f"{prefix}{key}"
        if key not in a or key not in b:
            return where
        if isinstance(a[key], dict) and isinstance(b[key], dict):
            diff = _rig_difference(a[key], b[key], where + ".")
            if diff:
                return diff
        elif a[key] != b[key]:
            return where
    return None


class Capture:
    """A capture folder on disk. Use :meth:`create_or_resume` or :meth:`open`."""

    def __init__(self, root: Path, index: dict):
        self.root = Path(root)
        self.index = index

    # -- opening ---------------------------------------------------------------------------
    @classmethod
    def create_or_resume(
        cls,
        root: str | os.PathLike,
        rig: dict,
        planned: list[str],
        calibration: dict,
        rig_root: str | os.PathLike | None = None,
    ) -> "Capture":
        root = Path(root)
        index_path = root / INDEX
        if index_path.exists():
            cap = cls.open(root)
            stored = cap.index["rig"]
            diff = _rig_difference(stored, rig)
            if diff is not None:
                raise BadInput(
                    f"{index_path}: holds a capture of a different rig "
                    f"(name {stored.get('name')!r}, differs at {diff!r}): "
                    "choose another --out folder or delete this one"
                )
            return cap
        if root.exists() and any(root.iterdir()):
            raise BadInput(
                f"{root}: folder exists, is not empty and has no {INDEX}: "
                "expected an empty or new folder for the capture"
            )
        root.mkdir(parents=True, exist_ok=True)
        index = {
            "format": FORMAT,
            "schema": SCHEMA,
            "kind": rig["kind"],
            "rig": rig,
            "software": software_versions(),
            "calibration": calibration,
            "rig_root": str(rig_root) if rig_root is not None else None,
            "planned_frames": list(planned),
            "frames": [],
            "complete": False,
        }
        cap = cls(root, index)
        cap._save()
        return cap

    @classmethod
    def open(cls, root: str | os.PathLike) -> "Capture":
        root = Path(root)
        index_path = root / INDEX
        if not root.is_dir():
            raise BadInput(f"{root}: no such folder: expected a capture folder with {INDEX}")
        try:
            index = json.loads(index_path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise BadInput(f"{index_path}: missing: {root} is not a capture folder") from None
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise BadInput(f"{index_path}: not valid JSON ({exc})") from None
        problems = []
        if not isinstance(index, dict):
            raise BadInput(f"{index_path}: expected a JSON object")
        if index.get("format") != FORMAT:
            problems.append(f"{index_path}: format = {index.get('format')!r}: expected {FORMAT!r}")
        if index.get("schema") != SCHEMA:
            problems.append(f"{index_path}: schema = {index.get('schema')!r}: expected {SCHEMA}")
        for key, typ in (("rig", dict), ("frames", list), ("planned_frames", list)):
            if not isinstance(index.get(key), typ):
                problems.append(f"{index_path}: {key}: missing or not a {typ.__name__}")
        if problems:
            raise BadInput(problems)
        return cls(root, index)

    # -- frames ----------------------------------------------------------------------------
    @property
    def rig(self) -> dict:
        return self.index["rig"]

    @property
    def kind(self) -> str:
        return self.index["kind"]

    @property
    def rig_root(self) -> Path:
        """The folder the rig's ``path`` fields are relative to (the rig file's folder when the
        capture was made; the current folder for a rig given as a table)."""
        return Path(self.index.get("rig_root") or ".")

    @property
    def frames(self) -> list[dict]:
        return self.index["frames"]

    def frame(self, frame_id: str) -> dict:
        for rec in self.frames:
            if rec["id"] == frame_id:
                return rec
        raise KeyError(frame_id)

    def done_ids(self) -> set[str]:
        return {rec["id"] for rec in self.frames}

    def missing_ids(self) -> list[str]:
        done = self.done_ids()
        return [f for f in self.index["planned_frames"] if f not in done]

    def path(self, relative: str) -> Path:
        p = (self.root / relative).resolve()
        if not str(p).startswith(str(self.root.resolve())):
            raise BadInput(
                f"{self.root / INDEX}: frame file {relative!r} leaves the capture folder"
            )
        return p

    def write_file(self, relative: str, writer: Callable[[Path], None]) -> str:
        """Write one frame file atomically: ``writer(tmp_path)`` then rename. Returns ``relative``."""
        target = self.root / relative
        with atomic_path(target) as tmp:
            writer(tmp)
        return relative

    def add_frame(self, record: dict[str, Any]) -> None:
        """Record a finished frame (its files already written) and save ``capture.json``."""
        if record["id"] in self.done_ids():
            raise ValueError(f"frame {record['id']} recorded twice")
        order = {f: i for i, f in enumerate(self.index["planned_frames"])}
        self.frames.append(record)
        self.frames.sort(key=lambda r: order.get(r["id"], len(order)))
        self.index["complete"] = not self.missing_ids()
        self._save()

    def _save(self) -> None:
        write_json(self.root / INDEX, self.index)

    @property
    def complete(self) -> bool:
        return bool(self.index.get("complete")) and not self.missing_ids()

    def require_complete(self) -> None:
        missing = self.missing_ids()
        if missing:
            raise BadInput(
                f"{self.root / INDEX}: capture is incomplete ({len(missing)} of "
                f"{len(self.index['planned_frames'])} frames missing, first {missing[0]!r}): "
                "run `python -m engine simulate` on it again to finish it"
            )
