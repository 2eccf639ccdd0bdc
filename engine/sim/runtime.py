"""What every simulator of a rig needs around Mitsuba: the module pair, progress, cancel.

Simulators (``engine/rigs/*/scanner.py``, ``photon_pass.py`` ...) take two optional callables
instead of a :class:`~engine.progress.Progress`, so they can run from tests, benchmarks and
Dask workers alike:

- ``progress(fraction, message)`` with ``fraction`` in 0..1 of the simulator's own work;
- ``cancelled() -> bool``, polled between batches (Mitsuba kernels cannot be interrupted).

:func:`report` clamps and forwards, :func:`check_cancel` raises
:class:`~engine.errors.Interrupted`; :func:`stage_callables` makes the pair from a stage's
progress object.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..errors import Interrupted

ProgressFn = Callable[[float, str], None] | None
CancelFn = Callable[[], bool] | None


def mitsuba(variant: str | None = None, flavour: str = "rgb") -> tuple[Any, Any]:
    """``(mitsuba, drjit)`` with the chosen variant set (see :mod:`.mitsuba_env`);
    ``flavour`` is ``"rgb"`` or ``"spectral"`` (the gonio-BRDF rig)."""
    from .mitsuba_env import load_mitsuba

    mi = load_mitsuba(variant, flavour)
    import drjit as dr

    return mi, dr


def check_cancel(cancelled: CancelFn, what: str = "simulation") -> None:
    """Raise :class:`Interrupted` once ``cancelled()`` says so."""
    if cancelled is not None and cancelled():
        raise Interrupted(f"{what} cancelled")


def report(progress: ProgressFn, fraction: float, message: str) -> None:
    """Forward ``fraction`` (clamped to 0..1) and ``message`` to ``progress`` if there is one."""
    if progress is not None:
        progress(float(min(max(fraction, 0.0), 1.0)), message)


def stage_callables(progress: Any) -> tuple[Callable[[float, str], None], Callable[[], bool]]:
    """The ``(progress, cancelled)`` pair for a simulator, from a stage's progress object."""
    return (lambda f, m: progress.update(f, m)), (lambda: progress.cancelled)
