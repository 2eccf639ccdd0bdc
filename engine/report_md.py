"""Markdown helpers for the rigs' report sections: numbers, tables, images.

A report section is Markdown that ``pipeline.run`` writes to ``report/report.md`` and the demo
stitches into ``index.md``; images are copied beside it and linked by file name, so a report
folder can be moved or zipped as a whole.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any


def fmt(x: Any, digits: int = 3) -> str:
    """A number for a table cell: ``digits`` significant digits, ``—`` for a missing value."""
    if x is None:
        return "—"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def percent(x: float | None, digits: int = 2) -> str:
    """A fraction written as a percentage (``0.0249`` → ``"2.49 %"``)."""
    return "—" if x is None else f"{x * 100:.{digits}f} %"


def table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    """A Markdown table as lines; cells that are not strings go through :func:`fmt`."""

    def cell(v: Any) -> str:
        return (v if isinstance(v, str) else fmt(v)).replace("|", "\\|")

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return lines


def copy_images(paths: Iterable[str | Path], report_dir: Path, alt: str | None = None) -> list[str]:
    """Copy each image into ``report_dir`` and return one Markdown image line per image.

    The alt text is ``alt`` or the file's stem. Two sources with the same file name would
    overwrite each other in the report: that is refused.
    """
    lines, seen = [], set()
    for p in paths:
        src = Path(p)
        if src.name in seen:
            raise ValueError(f"two report images are both called {src.name!r}")
        seen.add(src.name)
        shutil.copyfile(src, report_dir / src.name)
        lines.append(f"![{alt or src.stem}]({src.name})")
    return lines


def grouped_warnings(warnings: Iterable[str], unit: str = "scans") -> list[str]:
    """One bullet per kind of warning (numbers replaced), with how many times it occurred."""
    kinds: dict[str, list[str]] = {}
    for w in warnings:
        kinds.setdefault(re.sub(r"[-+]?\d[\d.,]*", "#", w), []).append(w)
    out = []
    for examples in kinds.values():
        more = f" ({len(examples)} {unit})" if len(examples) > 1 else ""
        out.append(f"- {examples[0]}{more}")
    return out
