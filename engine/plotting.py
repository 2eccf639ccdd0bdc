"""matplotlib for every rig: a headless back-end and atomic PNG files.

matplotlib is imported inside :func:`pyplot`, so importing a plots module is cheap and works
without a display (inside Blender, on a cluster worker). :func:`save_png` writes under a
temporary name and renames, so an interrupted report never leaves half a PNG behind, and it
closes the figure (pyplot keeps every open figure alive otherwise).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .atomic import atomic_path


def pyplot():
    """``matplotlib.pyplot`` on the Agg (file-only) back-end."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig: Any, path: str | os.PathLike, dpi: int = 100) -> Path:
    """Write ``fig`` as a PNG atomically, close it and return the path."""
    import matplotlib.pyplot as plt

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return Path(path)
