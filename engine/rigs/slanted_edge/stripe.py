"""Sub-pixel stripe-centre estimators of the simulated laser scanner, behind one front door.

``STRIPE_ESTIMATORS`` maps a name to an estimator (as ``estimators.ESTIMATORS`` does for the
MTF); the rig schema's ``scanner.stripe_estimator`` choices are its keys. Each estimator gets
one stripe image (rows × camera columns, digital numbers), the row of each column's maximum and
the detection settings, and returns the sub-pixel stripe row per column (pixel-edge
coordinates: pixel ``i`` covers ``[i, i + 1)``) and a mask of the columns where it found one.
:func:`stripe_rows` wraps them with what every estimator shares: the dark threshold and the
saturated run. The ripple each leaves (pixel locking) and its MTF: docs/slanted-edge.md
("Stripe-centre estimators"), ``benchmarks/stripe_ripple.py``.

* ``center_of_mass`` — centroid of ``(I − T)+`` over ±``half_window`` rows around the maximum,
  ``T = max(dark threshold, 0.1·max)``.
* ``gaussian`` — the vertex of the parabola through the logarithms of the three pixels at the
  maximum (exact for a point-sampled Gaussian profile).
* ``parabolic`` — the vertex of the parabola through the three pixels at the maximum.
* ``blais_rioux`` — the zero crossing of the 4th-order derivative filter
  ``g(i) = I(i−2) + I(i−1) − I(i+1) − I(i+2)``, linearly interpolated (F. Blais and M. Rioux,
  "Real-time numerical peak detector", *Signal Processing* 11(2), 145–155, 1986).

numpy only.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

COM_REL_THRESHOLD = 0.1  # centre of mass over the pixels above 10 % of the column's maximum

# (dn, r, peak, dark_thr, half_window) -> (row in pixel-edge coordinates, ok)
StripeEstimator = Callable[
    [np.ndarray, np.ndarray, np.ndarray, float, int], tuple[np.ndarray, np.ndarray]
]


def _take(dn: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``dn[idx, column]`` for an (n, cols) array of row indices; 0 and False outside."""
    rows, cols = dn.shape
    inside = (idx >= 0) & (idx < rows)
    vals = np.where(inside, dn[np.clip(idx, 0, rows - 1), np.arange(cols)[None, :]], 0.0)
    return vals, inside


def center_of_mass(dn, r, peak, dark_thr, half_window):
    """Centroid of ``(I − T)+`` over ±``half_window`` rows, ``T = max(dark_thr, 0.1·max)``."""
    rows = dn.shape[0]
    offs = np.arange(-half_window, half_window + 1)
    idx = r[None, :] + offs[:, None]  # (2w + 1, cols)
    vals, _ = _take(dn, idx)
    thr = np.maximum(dark_thr, COM_REL_THRESHOLD * peak)
    wts = np.clip(vals - thr[None, :], 0.0, None)
    total = wts.sum(axis=0)
    ok = total > 0.0
    # A stripe cut by the image border has a biased centroid: no point.
    ok &= ~((idx[0] < 0) & (dn[0] > thr)) & ~((idx[-1] >= rows) & (dn[-1] > thr))
    with np.errstate(invalid="ignore", divide="ignore"):
        centre = (wts * idx).sum(axis=0) / total
    return centre + 0.5, ok


def _three_point(dn, r, log: bool):
    rows = dn.shape[0]
    ok = (r >= 1) & (r <= rows - 2)
    vals, _ = _take(dn, np.clip(r, 1, rows - 2)[None, :] + np.arange(-1, 2)[:, None])
    if log:
        vals = np.log(np.maximum(vals, 0.5))
    a, b, c = vals
    denom = a - 2.0 * b + c
    with np.errstate(invalid="ignore", divide="ignore"):
        delta = np.where(denom < 0.0, 0.5 * (a - c) / denom, np.nan)
    ok &= np.abs(delta) <= 1.0
    return np.clip(r, 1, rows - 2) + delta + 0.5, ok


def gaussian(dn, r, peak, dark_thr, half_window):
    """Vertex of the parabola through the logs of the 3 pixels at the maximum."""
    return _three_point(dn, r, log=True)


def parabolic(dn, r, peak, dark_thr, half_window):
    """Vertex of the parabola through the 3 pixels at the maximum."""
    return _three_point(dn, r, log=False)


def blais_rioux(dn, r, peak, dark_thr, half_window):
    """Zero crossing of ``g(i) = I(i−2) + I(i−1) − I(i+1) − I(i+2)`` next to the maximum,
    linearly interpolated (Blais & Rioux 1986, the 4th-order operator)."""
    rows = dn.shape[0]
    ok = (r >= 3) & (r <= rows - 4)
    vals, _ = _take(dn, r[None, :] + np.arange(-3, 4)[:, None])  # rows r-3 .. r+3
    g = vals[0:3] + vals[1:4] - vals[3:6] - vals[4:7]  # g(r-1), g(r), g(r+1)
    # g rises through zero at the peak: between r-1 and r, or between r and r+1.
    right = (g[1] <= 0.0) & (g[2] > 0.0)
    left = (g[0] <= 0.0) & (g[1] > 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        x_right = -g[1] / (g[2] - g[1])
        x_left = -1.0 - g[0] / (g[1] - g[0])
    delta = np.where(right, x_right, np.where(left, x_left, np.nan))
    ok &= np.isfinite(delta)
    return r + delta + 0.5, ok


STRIPE_ESTIMATORS: dict[str, StripeEstimator] = {
    "blais_rioux": blais_rioux,
    "center_of_mass": center_of_mass,
    "gaussian": gaussian,
    "parabolic": parabolic,
}


def stripe_rows(
    dn: np.ndarray, estimator: str, dark_thr: float, half_window: int, sat_code: float
) -> np.ndarray:
    """Sub-pixel stripe row per column (pixel-edge coordinates within ``dn``), NaN: no stripe.

    Parameters
    ----------
    dn
        (rows, cols) digital numbers of one stripe image.
    estimator
        A key of :data:`STRIPE_ESTIMATORS`. For all but ``center_of_mass`` a saturated peak is
        located at the middle of its saturated run.
    dark_thr
        Detection threshold (DN): columns whose maximum is below it have no stripe.
    half_window
        Half-width of the centre-of-mass window, and the longest saturated run accepted.
    sat_code
        The saturation code ``2^bits - 1``.
    """
    try:
        fn = STRIPE_ESTIMATORS[estimator]
    except KeyError:
        raise ValueError(
            f"stripe estimator {estimator!r}: expected one of {', '.join(STRIPE_ESTIMATORS)}"
        ) from None
    rows, cols = dn.shape
    r = np.argmax(dn, axis=0)
    ci = np.arange(cols)
    peak = dn[r, ci]
    ok = peak >= dark_thr
    # Saturated run starting at the (first) maximum.
    saturated = dn >= sat_code
    run = np.zeros(cols, dtype=np.int64)
    sat_peak = ok & saturated[r, ci]
    if sat_peak.any():
        below = np.arange(rows)[:, None] >= r[None, :]
        not_sat_after = ~saturated & below
        first_unsat = np.where(not_sat_after.any(axis=0), np.argmax(not_sat_after, axis=0), rows)
        run = np.where(sat_peak, first_unsat - r, 0)
        ok &= run <= 2 * half_window + 1
    row, found = fn(dn, r, peak, dark_thr, half_window)
    if estimator == "center_of_mass":
        ok &= found
    else:
        # Saturated plateau: its middle.
        row = np.where(sat_peak, r + run / 2.0, row)
        ok = (ok & found) | (sat_peak & (run <= 2 * half_window + 1) & (peak >= dark_thr))
    return np.where(ok, row, np.nan)
