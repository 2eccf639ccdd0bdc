"""HDR with response recovery after Robertson, Borman & Stevenson (2003) — the alternative to
the thesis' merge (:mod:`.hdr`), per channel on device codes.

Robertson et al., "Estimation-theoretic approach to dynamic range enhancement using multiple
exposures", J. Electronic Imaging 12(2), 2003. For exposures j with times t_j and a pixel i
whose code in image j is y_ij, the camera maps exposure t_j·x_i to y_ij through an unknown
response f; I = f⁻¹ is the *inverse* response, one value I_m per code m. Two alternating
updates (the paper's Gauss-Seidel relaxation of the weighted least-squares problem):

- radiance: x_i = Σ_j w(y_ij) t_j I(y_ij) / Σ_j w(y_ij) t_j²  (the merge, also used alone
  with a known response: :func:`merge_known_response`);
- response: I_m = (1/|E_m|) Σ_{(i,j) ∈ E_m} t_j x_i, E_m the samples with code m;

then I is rescaled so that I at the middle code is 1 (the scale is not observable: OpenCV's
``CalibrateRobertson`` does the same at ``LDR_SIZE/2``). The weights are OpenCV's
Gaussian-like ``RobertsonWeights``: w(m) = a·exp(−(m/q − 2)²) + b with q = (L−1)/4 and a, b
such that w(0) = w(L−1) = 0 and w(middle) = 1.

Differences from OpenCV (``photo/src/calibrate.cpp``, ``merge.cpp``), each on purpose:

- pixels with no usable sample (every code 0 or L−1, or invalid) are left out of the response
  update (OpenCV merges them to x = 0 and lets them pull I_0 and I_{L−1} towards 0), and are
  NaN in the merge, reported as ``unresolved`` — the convention of :mod:`.hdr`;
- codes that no resolved sample has get I by linear interpolation between their neighbours
  (OpenCV leaves them at 0, which breaks monotonicity);
- the result is made monotonic (non-decreasing) by a weighted isotonic regression (pool
  adjacent violators, weights = sample counts), then normalised again;
- any bit depth: L = 256 for 8-bit, 65536 for 16-bit codes (or ``levels``);
- convergence: the largest change of I over codes with samples, relative to I there, below
  ``tol`` (OpenCV: mean absolute change < 0.01, at most 30 iterations).

Vectorised with numpy only (the engine runs in Blender's Python): per channel and exposure one
look-up (a complex64 table holds numerator and denominator terms together) and one
``bincount``; per iteration that is linear in the number of samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ...errors import BadInput


def robertson_weights(levels: int = 256) -> np.ndarray:
    """OpenCV's ``RobertsonWeights`` for ``levels`` codes: 0 at both ends, 1 in the middle."""
    q = (levels - 1) / 4.0
    e4 = math.exp(4.0)
    v = np.arange(levels, dtype=float) / q - 2.0
    w = e4 / (e4 - 1.0) * np.exp(-v * v) + 1.0 / (1.0 - e4)
    w[[0, -1]] = 0.0  # exactly (the formula leaves ±1e-17 there)
    return np.maximum(w, 0.0)


@dataclass(frozen=True)
class ResponseRecovery:
    """The recovered inverse response and how the iteration went."""

    inverse_response: np.ndarray  # (L, C) float64, non-decreasing, 1 at code L // 2
    counts: np.ndarray  # (L, C) resolved samples per code (0: interpolated)
    iterations: int
    converged: bool
    changes: tuple[float, ...]  # the relative change of each iteration


@dataclass(frozen=True)
class RobertsonMerge:
    """Radiance (H, W, C) in units of the inverse response per second, NaN where a channel
    has no usable sample; Σ w t² (H, W, C); masks (H, W) as :class:`.hdr.HdrMerge`."""

    radiance: np.ndarray
    weight_sum: np.ndarray
    unresolved: np.ndarray
    too_bright: np.ndarray
    too_dark: np.ndarray


def check_codes(
    images: Sequence[np.ndarray], times_s: Sequence[float], levels: int | None, what: str
) -> tuple[np.ndarray, np.ndarray, int]:
    """(codes (C, J, N) uint8/uint16, times (J,), levels) of an exposure series, or BadInput."""
    problems: list[str] = []
    if len(images) == 0:
        raise BadInput(f"{what}: no images given")
    if len(images) != len(times_s):
        problems.append(
            f"{what}: {len(images)} images but {len(times_s)} exposure times; give one per image"
        )
    arrs = [np.asarray(im) for im in images]
    arrs = [a[..., None] if a.ndim == 2 else a for a in arrs]
    for j, a in enumerate(arrs):
        if a.ndim != 3:
            problems.append(f"{what}: image {j} has shape {a.shape}; expected (height, width, C)")
        elif a.shape != arrs[0].shape:
            problems.append(
                f"{what}: image {j} is {a.shape[1]}×{a.shape[0]}×{a.shape[2]} but image 0 is "
                f"{arrs[0].shape[1]}×{arrs[0].shape[0]}×{arrs[0].shape[2]}; all exposures "
                "of a view must have one size"
            )
        elif a.dtype.kind not in "ui":
            problems.append(
                f"{what}: image {j} has dtype {a.dtype}; Robertson works on integer codes "
                "(uint8 or uint16)"
            )
    times = np.asarray([float(t) for t in times_s], dtype=float)
    for j, t in enumerate(times):
        if not math.isfinite(t) or t <= 0:
            problems.append(f"{what}: exposure time {j} is {t!r} s; it must be finite and > 0")
    for j in range(1, len(times)):
        if times[j] <= times[j - 1]:
            problems.append(
                f"{what}: exposure times must increase strictly; time {j} = {times[j]!r} s "
                f"follows time {j - 1} = {times[j - 1]!r} s"
            )
    if problems:
        raise BadInput(problems)
    top = max(int(a.max()) for a in arrs)
    low = min(int(a.min()) for a in arrs)
    if levels is None:
        levels = 256 if top < 256 and all(a.dtype.itemsize == 1 for a in arrs) else 65536
    if low < 0 or top >= levels:
        raise BadInput(
            f"{what}: codes span {low}..{top}; expected 0..{levels - 1} ({levels} levels)"
        )
    dtype = np.uint8 if levels <= 256 else np.uint16
    if levels > 65536:
        raise BadInput(f"{what}: levels = {levels}; at most 65536 (16-bit codes)")
    h, w, c = arrs[0].shape
    codes = np.empty((c, len(arrs), h * w), dtype=dtype)
    for j, a in enumerate(arrs):
        codes[:, j, :] = a.reshape(h * w, c).T
    return codes, times, levels


_CHUNK = 32768  # pixels per block: the block's tables and partial sums stay in the CPU cache


def _chunks(n: int):
    for s in range(0, n, _CHUNK):
        yield slice(s, min(n, s + _CHUNK))


def _lut_gather_sum(codes_c: np.ndarray, luts: np.ndarray, out: np.ndarray) -> np.ndarray:
    """out = Σ_j luts[j][codes_c[j]] for codes (J, N) and tables (J, L), block by block.

    Blocks of :data:`_CHUNK` pixels: on whole 1.5 MP arrays the sum is memory bound (about 3×
    slower here, 2 cores); numpy's ``take`` into a preallocated block is the gather.
    """
    n_exp = luts.shape[0]
    tmp = np.empty(min(_CHUNK, codes_c.shape[1]), dtype=out.dtype)
    for sl in _chunks(codes_c.shape[1]):
        acc = out[sl]
        np.take(luts[0], codes_c[0, sl], out=acc)
        t = tmp[: acc.shape[0]]
        for j in range(1, n_exp):
            np.take(luts[j], codes_c[j, sl], out=t)
            acc += t
    return out


def _valid_codes(codes: np.ndarray, valid: np.ndarray | None, levels: int) -> tuple:
    """Codes with invalid samples sent to an extra code ``levels`` (weight 0)."""
    if valid is None:
        return codes, levels
    v = np.asarray(valid, dtype=bool).reshape(codes.shape[1], -1)
    if v.shape != codes.shape[1:]:
        raise BadInput(f"validity masks have shape {np.shape(valid)}; expected one per image")
    dtype = np.uint16 if levels < 65536 else np.uint32
    out = codes.astype(dtype)
    out[:, ~v] = levels
    return out, levels + 1


def _pav(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted isotonic (non-decreasing) least-squares fit of y (pool adjacent violators)."""
    w = np.where(w > 0, w, 1e-9)
    vals: list[float] = []
    wts: list[float] = []
    lens: list[int] = []
    for yi, wi in zip(y.tolist(), w.tolist(), strict=True):
        vals.append(yi)
        wts.append(wi)
        lens.append(1)
        while len(vals) > 1 and vals[-2] > vals[-1]:
            wsum = wts[-2] + wts[-1]
            v = (vals[-2] * wts[-2] + vals[-1] * wts[-1]) / wsum
            n = lens[-2] + lens[-1]
            del vals[-1], wts[-1], lens[-1]
            vals[-1], wts[-1], lens[-1] = v, wsum, n
    return np.repeat(np.asarray(vals), lens)


def _fill_and_normalise(resp: np.ndarray, counts: np.ndarray, what: str) -> np.ndarray:
    """Interpolate codes without samples, divide by the middle code's value (per channel)."""
    levels = resp.shape[0]
    m = np.arange(levels)
    out = np.empty_like(resp)
    for c in range(resp.shape[1]):
        seen = counts[:, c] > 0
        if seen.sum() < 2:
            raise BadInput(
                f"{what}: channel {c} has usable samples at {int(seen.sum())} code(s); "
                "response recovery needs well-exposed pixels at several codes"
            )
        out[:, c] = np.interp(m, m[seen], resp[seen, c])
        mid = out[levels // 2, c]
        if not mid > 0:
            raise BadInput(
                f"{what}: channel {c}: the recovered response is {mid!r} at the middle code "
                f"{levels // 2}; the series does not constrain it (check the exposure times)"
            )
        out[:, c] /= mid
    return out


def recover_response(
    images: Sequence[np.ndarray],
    times_s: Sequence[float],
    *,
    levels: int | None = None,
    max_iter: int = 30,
    tol: float = 1e-3,
    sample_pixels: int | None = None,
    valid: Sequence[np.ndarray] | None = None,
    seed: int = 0,
    what: str = "Robertson response recovery",
) -> ResponseRecovery:
    """The inverse camera response per channel from an exposure series of integer codes.

    ``images``: J arrays (H, W, C) or (H, W) of uint8/uint16 codes, ``times_s`` increasing.
    ``sample_pixels``: run the iteration on that many randomly chosen pixels (seeded) instead
    of all (the response has only L values per channel; a few hundred thousand pixels fix
    it); None: all pixels. ``valid``: optional (H, W) masks per image (False: sample unused).
    Starts from OpenCV's linear response (m / (L/2)).
    """
    codes, times, levels = check_codes(images, times_s, levels, what)
    n_pix = codes.shape[2]
    if valid is not None:
        valid = np.stack([np.asarray(v, dtype=bool).reshape(-1) for v in valid])
    if sample_pixels is not None and sample_pixels < n_pix:
        rng = np.random.default_rng(seed)
        pick = np.sort(rng.choice(n_pix, size=int(sample_pixels), replace=False))
        codes = codes[:, :, pick]
        if valid is not None:
            valid = valid[:, pick]
    codes, lut_len = _valid_codes(codes, valid, levels)
    n_ch, n_exp, _ = codes.shape
    w = np.zeros(lut_len)
    w[:levels] = robertson_weights(levels)
    resp = np.zeros((levels, n_ch))
    resp[:] = (np.arange(levels) / (levels / 2.0))[:, None]
    # the denominators Σ_j w t_j² do not depend on the response: once per channel
    den_luts = (w[None, :] * (times**2)[:, None]).astype(np.float32)  # (J, lut_len)
    n = codes.shape[2]
    inv_dens = []
    counts = np.zeros((levels, n_ch))
    for c in range(n_ch):
        den = _lut_gather_sum(codes[c], den_luts, np.empty(n, np.float32))
        ok = den > 0
        inv_dens.append(np.divide(1.0, den, out=np.zeros(n, np.float32), where=ok))
        okf = ok.astype(np.float32)
        for j in range(n_exp):
            counts[:, c] += np.bincount(codes[c, j], weights=okf, minlength=lut_len)[:levels]
    resp = _fill_and_normalise(resp, counts, what)
    changes: list[float] = []
    converged = False
    seen = counts > 0
    x = np.empty(n, np.float32)
    for _ in range(max_iter):
        new = np.zeros_like(resp)
        for c in range(n_ch):
            num_luts = np.zeros((n_exp, lut_len), dtype=np.float32)
            num_luts[:, :levels] = w[None, :levels] * times[:, None] * resp[None, :, c]
            acc = np.zeros((n_exp, lut_len))
            tmp = np.empty(min(_CHUNK, n), np.float32)
            for sl in _chunks(n):
                xs = x[sl]
                t = tmp[: xs.shape[0]]
                np.take(num_luts[0], codes[c, 0, sl], out=xs)
                for j in range(1, n_exp):
                    np.take(num_luts[j], codes[c, j, sl], out=t)
                    xs += t
                xs *= inv_dens[c][sl]  # x = Σ w t I / Σ w t² (0 where unresolved)
                for j in range(n_exp):
                    acc[j] += np.bincount(codes[c, j, sl], weights=xs, minlength=lut_len)
            new[:, c] = np.divide(
                times @ acc[:, :levels], counts[:, c], out=np.zeros(levels), where=seen[:, c]
            )
        new = _fill_and_normalise(new, counts, what)
        change = float(np.max(np.abs(new - resp)[seen] / np.maximum(np.abs(new[seen]), 1e-12)))
        changes.append(change)
        resp = new
        if change < tol:
            converged = True
            break
    mono = np.stack([_pav(resp[:, c], counts[:, c]) for c in range(n_ch)], axis=1)
    mono = _fill_and_normalise(mono, np.maximum(counts, 1.0), what)
    return ResponseRecovery(mono, counts, len(changes), converged, tuple(changes))


def merge_known_response(
    images: Sequence[np.ndarray],
    times_s: Sequence[float],
    inverse_response: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    valid: Sequence[np.ndarray] | None = None,
    what: str = "Robertson merge",
) -> RobertsonMerge:
    """x = Σ_j w(y_j) t_j I(y_j) / Σ_j w(y_j) t_j² per channel with a given inverse response.

    ``inverse_response``: (L,) or (L, C) (e.g. :attr:`ResponseRecovery.inverse_response`, or
    ``np.arange(L) / (L - 1)`` for a linear camera); ``weights``: (L,), default
    :func:`robertson_weights`. ``valid``: optional (H, W) masks per image.
    """
    inv = np.asarray(inverse_response, dtype=float)
    if inv.ndim == 1:
        inv = inv[:, None]
    levels = inv.shape[0]
    arr0 = np.asarray(images[0]) if len(images) else np.zeros((0, 0, 1))
    shape = arr0.shape if arr0.ndim == 3 else (*arr0.shape, 1)
    codes, times, levels = check_codes(images, times_s, levels, what)
    n_ch, n_exp, n_pix = codes.shape
    if inv.shape[1] == 1 and n_ch > 1:
        inv = np.repeat(inv, n_ch, axis=1)
    if inv.shape[1] != n_ch:
        raise BadInput(
            f"{what}: the inverse response has {inv.shape[1]} channels; the images have {n_ch}"
        )
    if not np.all(np.isfinite(inv)):
        raise BadInput(f"{what}: the inverse response has non-finite values")
    wt = robertson_weights(levels) if weights is None else np.asarray(weights, dtype=float)
    if wt.shape != (levels,):
        raise BadInput(f"{what}: weights have shape {wt.shape}; expected ({levels},)")
    first, last = codes[:, 0, :], codes[:, -1, :]
    codes, lut_len = _valid_codes(codes, valid, levels)
    w = np.zeros(lut_len)
    w[:levels] = wt
    radiance = np.empty((n_ch, n_pix), dtype=np.float32)
    wsum = np.empty((n_ch, n_pix), dtype=np.float32)
    acc = np.empty(n_pix, dtype=np.complex64)
    unresolved = np.zeros(n_pix, dtype=bool)
    too_bright = np.zeros(n_pix, dtype=bool)
    too_dark = np.zeros(n_pix, dtype=bool)
    for c in range(n_ch):
        # one complex64 look-up per sample: real part numerator, imaginary part denominator
        luts = np.zeros((n_exp, lut_len), dtype=np.complex64)
        luts[:, :levels] = (w[None, :levels] * times[:, None] * inv[None, :, c]) + 1j * (
            w[None, :levels] * (times**2)[:, None]
        )
        _lut_gather_sum(codes[c], luts, acc)
        wsum[c] = acc.imag
        bad = wsum[c] <= 0
        with np.errstate(invalid="ignore", divide="ignore"):
            np.divide(acc.real, acc.imag, out=radiance[c])  # 0/0 = NaN: no usable sample
        radiance[c][bad] = np.nan
        unresolved |= bad
        too_bright |= bad & (first[c] >= levels - 1)
        too_dark |= bad & (last[c] <= 0)
    h, wd = shape[0], shape[1]
    return RobertsonMerge(
        radiance.T.reshape(h, wd, n_ch),
        wsum.T.reshape(h, wd, n_ch),
        unresolved.reshape(h, wd),
        too_bright.reshape(h, wd),
        too_dark.reshape(h, wd),
    )


def merge(
    images: Sequence[np.ndarray],
    times_s: Sequence[float],
    **options,
) -> tuple[RobertsonMerge, ResponseRecovery]:
    """Recover the response (:func:`recover_response` ``**options``) and merge all pixels."""
    valid = options.get("valid")
    rec = recover_response(images, times_s, **options)
    return merge_known_response(images, times_s, rec.inverse_response, valid=valid), rec
