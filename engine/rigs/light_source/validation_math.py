"""The statistics behind the light-source validation figures (issue 8; ``docs/light-source.md``).

Pure numpy, no Mitsuba: the window rule on the data's weight, the error against a truth with
its own noise removed (two independent truth renders), a block-bootstrap interval, the
photometric centre of the far field, the capture's photon noise carried into the model, and
the power budget of a plane (inside / outside the measured window).
"""

from __future__ import annotations

import math

import numpy as np

from ...units import MM2_TO_M2
from .bases import FilterBasis1D, FilterGrid
from .photon_pass import _Splat, _support
from .reconstruction import LightField, MeasurementPlane

#: Largest |bias| of the data's weight allowed inside the window: the mean of
#: ``W(u)·W(v) − 1`` over the rays from a uniformly bright luminaire (its half extents) to a
#: point of the plane. Two percent: the 5×5 bellq 30 mm grid's data already weigh the centre
#: of a 20 mm luminaire by −1.1 % (−0.55 % per axis: the power deficit of issue 8 §2), so a
#: tighter bound leaves no window; bellq's W leaves 1 steeply (0.95 … 1.23 within one spacing
#: of the outer centre), so the window hardly moves with the exact value.
WEIGHT_TOLERANCE = 0.02


# ---------------------------------------------------------------------------------------------
# item 2: the window's edge rule


def data_weight(basis: FilterBasis1D, x: np.ndarray) -> np.ndarray:
    """``W(x) = Σ_m F_m(x)``: the weight the measured data give the light crossing S at ``x``.

    The model's power is ``∫ W(u) W(v) L dA dω`` (eq. 6.6 with ``Σ Φ_m ∫F_m = Σ F_m``): W is 1
    inside, but bellq's physical filters sum to 0.95 … 1.23 within one spacing of the outer
    filter centre (1.20 at it), then fall to 0 at the support's edge. Light crossing that zone
    is delivered with a bias."""
    return np.asarray(basis.filter_transmittance(np.asarray(x, float)), float).sum(axis=-1)


def unit_weight_interval(
    basis: FilterBasis1D, tol: float = 0.005, samples: int = 4001
) -> tuple[float, float]:
    """The interval of S (mm, along one axis) around the grid's centre where
    ``|W(u) − 1| ≤ tol`` (bellq: one spacing inside the outer filter centres)."""
    c = np.asarray(basis.centres, float)
    mid = 0.5 * (c[0] + c[-1])
    lo_s, hi_s = _support(basis)
    out = []
    for end in (lo_s, hi_s):
        x = np.linspace(mid, end, samples)
        bad = np.abs(data_weight(basis, x) - 1.0) > tol
        k = int(np.argmax(bad)) if bad.any() else samples
        out.append(float(x[max(k - 1, 0)]))
    return out[0], out[1]


def weight_bias(
    basis: FilterBasis1D, p: np.ndarray, z: float, depth: float, half_extent: float, nodes=64
) -> np.ndarray:
    """Mean of ``W(u) − 1`` over the rays from a uniformly bright luminaire (``|q| ≤
    half_extent``, its front ``depth`` behind S) to the plane points ``p`` at ``z`` (one
    axis): the relative bias the data's weight gives the irradiance there. The ray from ``q``
    to ``p`` crosses S at ``u = q + (p − q)·depth/(z + depth)``."""
    gx, gw = np.polynomial.legendre.leggauss(nodes)
    q = half_extent * gx
    p = np.atleast_1d(np.asarray(p, float))
    u = q[None, :] + (p[:, None] - q[None, :]) * depth / (z + depth)
    return (data_weight(basis, u) * (gw / 2)).sum(axis=-1) - 1.0


def weight_window_half(
    grid: FilterGrid,
    z: float,
    depth: float,
    half_extent: tuple[float, float],
    limit: float,
    tol: float = WEIGHT_TOLERANCE,
    samples: int = 400,
) -> float:
    """Half side (mm) of the largest centred square, up to ``limit``, on which the weight bias
    (:func:`weight_bias`; the square's edge midpoints and corner) stays within ``tol``."""
    if limit <= 0:
        return 0.0
    p = np.linspace(0.0, limit, samples)
    bu = weight_bias(grid.u, p, z, depth, half_extent[0])
    bv = weight_bias(grid.v, p, z, depth, half_extent[1])
    bad = (np.abs(bu) > tol) | (np.abs(bv) > tol) | (np.abs((1 + bu) * (1 + bv) - 1) > tol)
    bad = np.maximum.accumulate(bad)
    if bad[0]:
        return 0.0
    return float(p[int(np.argmax(bad)) - 1] if bad.any() else limit)


# ---------------------------------------------------------------------------------------------
# item 3: error against a truth with its own noise removed


def _block_sums(a: np.ndarray, block: int) -> np.ndarray:
    n0, n1 = (s // block * block for s in a.shape[:2])
    a = a[:n0, :n1]
    return a.reshape(n0 // block, block, n1 // block, block).sum(axis=(1, 3)).ravel()


def noise_corrected_error(
    model: np.ndarray,
    truth_1: np.ndarray,
    truth_2: np.ndarray,
    rng: np.random.Generator,
    block: int = 4,
    resamples: int = 400,
) -> dict:
    """Relative RMS of ``model`` against the mean ``t̄ = (t₁ + t₂)/2`` of two independent truth
    renders, with the truth's noise removed, and a 95 % block-bootstrap interval.

    With ``t_k = t + n_k`` (independent, each of variance σ² per pixel):
    ``E[(m − t̄)²] = (m − t)² + σ²/2`` and ``E[(t₁ − t₂)²] = 2σ²``, so the noise of ``t̄`` is
    ``mean((t₁ − t₂)²)/4`` and

    ``corrected = √max(0, mean((m − t̄)²) − mean((t₁ − t₂)²)/4) / rms(t̄)``.

    The interval resamples ``block × block`` pixel blocks with replacement (``resamples``
    times; blocks keep the spatial correlation of the model's error) and takes the 2.5 / 97.5
    percentiles of ``corrected``. For a closed-form truth pass the same array twice: the
    noise term is 0.

    Returns
    -------
    dict
        ``rel_rms`` (uncorrected, against ``t̄``), ``truth_noise_rel_rms`` (the noise of
        ``t̄``: √(mean((t₁ − t₂)²)/4)/rms(t̄)), ``noise_corrected``, ``ci95`` [lo, hi].
    """
    m, t1, t2 = (np.asarray(a, float) for a in (model, truth_1, truth_2))
    tbar = 0.5 * (t1 + t2)
    chan = tuple(range(2, m.ndim))
    err2 = np.mean((m - tbar) ** 2, axis=chan) if chan else (m - tbar) ** 2
    dif2 = np.mean((t1 - t2) ** 2, axis=chan) if chan else (t1 - t2) ** 2
    tru2 = np.mean(tbar**2, axis=chan) if chan else tbar**2

    def corrected(a: float, b: float, c: float) -> float:
        return math.sqrt(max(0.0, a - b / 4)) / math.sqrt(c) if c > 0 else math.nan

    a, b, c = float(err2.mean()), float(dif2.mean()), float(tru2.mean())
    sa, sb, sc = (_block_sums(x, block) for x in (err2, dif2, tru2))
    idx = rng.integers(0, sa.size, size=(resamples, sa.size))
    boot = [corrected(sa[k].sum(), sb[k].sum(), sc[k].sum()) for k in idx]
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return {
        "rel_rms": math.sqrt(a / c) if c > 0 else math.nan,
        "truth_noise_rel_rms": math.sqrt(b / 4 / c) if c > 0 else math.nan,
        "noise_corrected": corrected(a, b, c),
        "ci95": [float(lo), float(hi)],
    }


# ---------------------------------------------------------------------------------------------
# item 4: the photometric centre of the far field


def photometric_centre_z(
    far_of_centre,
    planes: list[tuple[np.ndarray, np.ndarray]],
    z_lo: float,
    z_hi: float,
    coarse: int = 41,
    iterations: int = 40,
) -> tuple[float, float]:
    """The point on the axis (z, mm) from which the far field best explains the irradiance of
    the *measured* light field on the validation planes: least squares over the planes, each
    plane's relative error weighing equally.

    ``far_of_centre(z, k)`` is the far field's irradiance on plane ``k`` from a point source at
    ``z``; ``planes[k] = (reconstructed irradiance, _)``. A coarse scan of ``[z_lo, z_hi]``
    then golden-section refinement. Returns ``(z, mean squared relative error)``.
    """

    def cost(z: float) -> float:
        total = 0.0
        for k, (e, _) in enumerate(planes):
            den = float(np.mean(e**2))
            total += float(np.mean((far_of_centre(z, k) - e) ** 2)) / den if den > 0 else 0.0
        return total / max(len(planes), 1)

    zs = np.linspace(z_lo, z_hi, coarse)
    costs = [cost(z) for z in zs]
    k = int(np.argmin(costs))
    a, b = zs[max(k - 1, 0)], zs[min(k + 1, coarse - 1)]
    g = (math.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = cost(c), cost(d)
    for _ in range(iterations):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = cost(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = cost(d)
    z = 0.5 * (a + b)
    return float(z), float(cost(z))


# ---------------------------------------------------------------------------------------------
# items 1 and 3: the luminaire's photons, counted (forward / captured power, lit plane size,
# the capture's photon noise carried into the model)


class PhotonBudget:
    """Accumulates escaping photons of an independent trace of the luminaire.

    ``forward_w``: power leaving towards +z; ``captured_w``: the part that crosses S inside
    the board's hole (the union of the acquisition filters' supports) and reaches M — for
    Setup A the sensor of a view whose filter passes it — what the capture can record. With ``distances`` it also keeps, per plane, the power landing in
    squares of growing half side (for the lit plane that holds 99 % of the forward power).
    With ``signed`` it splats the photons with random signs through the filters, as the
    capture does (:class:`photon_pass._Splat`): the
    model of those images has zero mean and, per pixel, the variance the capture's photon
    noise gives the model (``Var = Σ_p c_p²`` for independent photons ``p``).
    """

    def __init__(
        self,
        grid: FilterGrid,
        plane: MeasurementPlane,
        distances: list[float] = (),
        half_sizes: np.ndarray | None = None,
        signed: bool = False,
        sensor_follows_filter: bool = False,
    ) -> None:
        # the capture's own splat (photon_pass): the same board, filters and sensors (one M,
        # or Setup A's sensor per view), so "captured" means what the capture can record
        self.splat = _Splat(grid, plane, True, sensor_follows_filter)
        self.sensor_follows_filter = sensor_follows_filter
        self.forward_w = 0.0
        self.captured_w = 0.0
        self.distances = list(distances)
        self.half_sizes = np.asarray(half_sizes if half_sizes is not None else [], float)
        self.in_square = np.zeros((len(self.distances), self.half_sizes.size))
        self.signed = signed

    def add(self, o: np.ndarray, d: np.ndarray, w: np.ndarray, rng: np.random.Generator) -> None:
        if not len(o):
            return
        wm = w.mean(axis=1)
        self.forward_w += float(wm.sum())
        for k, z in enumerate(self.distances):
            t = (z - o[:, 2]) / d[:, 2]
            r = np.maximum(np.abs(o[:, 0] + t * d[:, 0]), np.abs(o[:, 1] + t * d[:, 1]))
            idx = np.searchsorted(self.half_sizes, r)  # first square that holds the hit
            self.in_square[k] += np.cumsum(np.bincount(idx, wm, self.half_sizes.size + 1))[:-1]
        inside, f2, flat = self.splat.locate(o, d)
        seen = (f2 != 0).any(axis=1)  # some view records it
        self.captured_w += float(wm[inside][seen].sum())
        if self.signed:
            sign = np.where(rng.random(int(inside.sum())) < 0.5, -1.0, 1.0) * wm[inside]
            self.splat.add_located(f2, flat, np.repeat(sign[:, None], 3, axis=1))

    def noise_light_field(self) -> LightField:
        """The model of the signed images (W/m² per pixel of M, mono)."""
        raw = self.splat.images()["raw"].mean(axis=-1)
        return LightField.from_measurements(
            self.splat.grid,
            self.splat.plane,
            raw,
            sensor_follows_filter=self.sensor_follows_filter,
        )

    def lit_half_size(self, k: int, fraction: float = 0.99) -> float:
        """Half side (mm) of the smallest tabulated square on plane ``k`` that holds
        ``fraction`` of the forward power (the largest tabulated if none does)."""
        frac = self.in_square[k] / max(self.forward_w, 1e-300)
        ok = np.flatnonzero(frac >= fraction)
        return float(self.half_sizes[ok[0]] if ok.size else self.half_sizes[-1])

    def fraction_in_square(self, k: int, half: float) -> float:
        """Fraction of the forward power landing in the square of half side ``half`` (nearest
        tabulated size at or below it)."""
        j = max(int(np.searchsorted(self.half_sizes, half, side="right")) - 1, 0)
        return float(self.in_square[k][j] / max(self.forward_w, 1e-300))


def trace_budget(
    rig: dict,
    luminaire: dict,
    grid: FilterGrid,
    plane: MeasurementPlane,
    photons: int,
    rng: np.random.Generator,
    variant: str | None = None,
    **budget_options,
) -> PhotonBudget:
    """Trace ``photons`` photons of the luminaire (independent of the capture's photon pass)
    and count them in a :class:`PhotonBudget`."""
    from ...sim.runtime import mitsuba
    from .luminaire_geometry import rig_offset, sensor_follows_filter
    from .luminaires import scale_to_power, validate_luminaire
    from .photon_transport import MAX_DEPTH, make_photons

    mi, _ = mitsuba(variant)
    desc = scale_to_power(validate_luminaire(luminaire), float(rig["luminaire"]["power_w"]))
    tracer = make_photons(mi, desc, rig_offset(rig), MAX_DEPTH)
    budget = PhotonBudget(
        grid, plane, sensor_follows_filter=sensor_follows_filter(rig), **budget_options
    )
    done = 0
    batch = 1 << 18
    while done < photons:
        n = min(batch, photons - done)
        o, d, w = tracer.emit(rng, n, photons)
        o, d, w, _ = tracer.trace(rng, o, d, w)
        budget.add(o, d, w, rng)
        done += n
    return budget


# ---------------------------------------------------------------------------------------------
# item 1: the power outside the window


def window_power_split(
    truth: np.ndarray, model: np.ndarray, x_mm: np.ndarray, window_half_mm: float
) -> dict:
    """Power of the truth and the model on a square plane (pixel centres ``x_mm`` on both
    axes), split into the completely measured window (pixel centres within
    ``±window_half_mm``) and the rest.

    Returns ``truth_power_fraction_outside_window`` (truth outside / truth on the plane) and
    ``missing_power_fraction_outside_window`` ((truth − model) outside / truth on the plane):
    the share of the plane's light that lies outside the window and that the model does not
    deliver."""
    t = np.asarray(truth, float)
    m = np.asarray(model, float)
    if t.ndim == 3:
        t, m = t.mean(axis=-1), m.mean(axis=-1)
    inside = np.abs(x_mm) <= window_half_mm
    win = inside[:, None] & inside[None, :]
    area = float(x_mm[1] - x_mm[0]) ** 2 * MM2_TO_M2
    total = float(t.sum()) * area
    t_out = float(t[~win].sum()) * area
    m_out = float(m[~win].sum()) * area
    return {
        "truth_power_on_plane_w": total,
        "truth_power_fraction_outside_window": t_out / total if total > 0 else math.nan,
        "missing_power_fraction_outside_window": (t_out - m_out) / total if total > 0 else math.nan,
    }
