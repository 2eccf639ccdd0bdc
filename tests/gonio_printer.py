"""The model printer profile for the gonio BRDF ICC/output tests, built once per test process
(about 4-6 s with colprof -ql) in a temporary folder, so the user's cache is not touched."""

from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from pathlib import Path


@functools.lru_cache(maxsize=1)
def model_printer_icc() -> Path:
    from engine.rigs.gonio_brdf import output

    folder = Path(tempfile.mkdtemp(prefix="acqlab-test-printer-"))
    atexit.register(shutil.rmtree, folder, True)
    return output.build_model_printer_profile(folder / "model_printer.icc")
