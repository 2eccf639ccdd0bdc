"""What the light-field light leaves out: it is lit only inside the measured cone.

The spot lights of eq. 6.13 carry only the light that crossed the filter grid on S and reached
the measurement plane M: each gobo is clipped to M (the image's CLIP extension), so the imported
light is dark outside the cone from the grid to M, however much the real luminaire sends there.
The validation can say how much that is: ``validation.json`` of the model folder may hold
``captured_power_fraction`` (the fraction of the luminaire's forward power inside the measured
window; a number, or one number per distance keyed like ``near_field_rel_rms``). This module
reads it without bpy, for the panel and for the empty's properties; where the file or the key
is missing it says nothing (``None``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

VALIDATION_FILE = "validation.json"
FRACTION_KEY = "captured_power_fraction"
CONE_LABEL = "Lit only inside the measured cone (filter grid → M)"
CONE_NOTE = (
    "The light is clipped to the measured cone: its spots carry only the light that crossed "
    "the filter grid and reached the measurement plane M; the luminaire's light outside that "
    "cone is missing"
)

_cache: dict[str, tuple[tuple[int, int], float | dict[str, float] | None]] = {}


def _number(x) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def captured_power_fraction(model_dir: str | Path | None) -> float | dict[str, float] | None:
    """``captured_power_fraction`` of ``model_dir/validation.json``: a float, a dict
    ``{distance: float}``, or ``None`` where the folder, the file or the key is missing or
    unreadable. Cached by the file's modification time and size (the panel calls it on every redraw)."""
    if not model_dir:
        return None
    path = Path(model_dir) / VALIDATION_FILE
    try:
        st = path.stat()
    except OSError:
        return None
    key = str(path)
    hit = _cache.get(key)
    stamp = (st.st_mtime_ns, st.st_size)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    try:
        raw = json.loads(path.read_text()).get(FRACTION_KEY)
    except (OSError, ValueError, AttributeError):
        raw = None
    value: float | dict[str, float] | None = _number(raw)
    if value is None and isinstance(raw, dict):
        values = {str(k): _number(v) for k, v in raw.items()}
        value = {k: v for k, v in values.items() if v is not None} or None
    _cache[key] = (stamp, value)
    return value


def fraction_text(value: float | dict[str, float] | None) -> str | None:
    """A short label for the captured fraction (``None`` when there is none)."""
    if value is None:
        return None
    if isinstance(value, dict):
        lo, hi = min(value.values()), max(value.values())
    else:
        lo = hi = value
    if round(100 * lo) == round(100 * hi):
        share = f"{100 * hi:.0f} %"
    else:
        share = f"{100 * lo:.0f}–{100 * hi:.0f} %"
    return f"Carries {share} of the luminaire's forward power"


def fraction_property(value: float | dict[str, float] | None) -> float | None:
    """One number for the empty's custom property: the value, or the smallest per distance."""
    if value is None:
        return None
    return min(value.values()) if isinstance(value, dict) else float(value)


def default_model_folder(group) -> str:
    """The folder Import Light takes without an explicit one: the panel's model folder, else
    the last run's ``model/`` ("" when neither is set). Blender-relative paths stay as they are."""
    if group.model_dir:
        return group.model_dir
    if group.run_dir:
        return str(Path(group.run_dir) / "model")
    return ""
