"""Reading numbers off sampled MTF curves: one rule for the measured and the true MTF50/MTF10."""

from __future__ import annotations

import numpy as np


def first_crossing(
    f: np.ndarray, m: np.ndarray, level: float, *, at_zero: float | None = 1.0
) -> float | None:
    """The frequency where the curve ``m(f)`` first falls below ``level`` (MTF50: ``level=0.5``).

    Rule: the first sample ``i`` with ``m[i] < level`` whose predecessor is at or above the
    level; the crossing is linearly interpolated between the two. Non-finite samples are
    skipped. An MTF is 1 at zero frequency by definition (thesis §4.2: the transfer of a
    constant), and the analysis' frequencies start at ``1/N`` cycles per sample, not at 0: the
    curve is therefore taken to start at ``(0, at_zero)`` when ``f[0] > 0``, so a curve whose
    first sample is already below the level crossed it between 0 and ``f[0]``, interpolated
    from ``MTF(0) = 1`` — not at ``f[0]``, and not "never". ``at_zero=None`` drops that point:
    a curve that then starts below the level has no downward crossing before it and the first
    one after a rise above the level counts.

    Parameters
    ----------
    f : numpy.ndarray
        Increasing frequencies (any unit; the result is in it).
    m : numpy.ndarray
        The curve at ``f``.
    level : float
        The level, e.g. 0.5 for MTF50, 0.1 for MTF10.
    at_zero : float or None
        The curve's value at ``f = 0`` (1 for an MTF), used when ``f[0] > 0``.

    Returns
    -------
    float or None
        The crossing frequency; None when the curve never falls below the level (or, with
        ``at_zero=None``, never crosses it downwards).

    Examples
    --------
    >>> first_crossing(np.array([1.0, 2.0, 3.0]), np.array([0.9, 0.7, 0.3]), 0.5)
    2.5
    >>> first_crossing(np.array([1.0, 2.0]), np.array([0.4, 0.2]), 0.5)  # from MTF(0) = 1
    0.8333333333333334
    >>> first_crossing(np.array([1.0, 2.0]), np.array([0.9, 0.6]), 0.5) is None
    True
    """
    f = np.asarray(f, dtype=np.float64).ravel()
    m = np.asarray(m, dtype=np.float64).ravel()
    ok = np.isfinite(f) & np.isfinite(m)
    f, m = f[ok], m[ok]
    if f.size and at_zero is not None:
        if f[0] <= 0.0 and m[0] < level:
            return float(f[0])  # given at f = 0 and already below: it crossed there
        if f[0] > 0.0:
            f = np.concatenate([[0.0], f])
            m = np.concatenate([[float(at_zero)], m])
    down = np.flatnonzero((m[1:] < level) & (m[:-1] >= level))
    if down.size == 0:
        return None
    i = int(down[0]) + 1
    f0, f1, m0, m1 = f[i - 1], f[i], m[i - 1], m[i]
    return float(f0 + (m0 - level) * (f1 - f0) / (m0 - m1))
