"""Importance sampling of photons from the reconstructed light field (thesis §6.6.1, eq. 6.9-6.10).

Walker/Vose alias tables over (filter, pixel) entries (``strategy="filter"``) or the thesis'
4D cells of fig. 6.12 (``"cell"``), signed or clamped negative lobes, O(1) per photon:
:func:`build_photon_table` → :meth:`PhotonTable.emit_photons`. The strategies, the biases of
clamping and the measured speed: ``docs/light-source-math.md`` section 7.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .profiles import OVERLAP, profile
from .reconstruction import LightField

STRATEGIES = ("filter", "cell")
NEGATIVES = ("signed", "clamp")
_INDEX_BITS = 30
_INDEX_MASK = np.uint64((1 << _INDEX_BITS) - 1)
_LOW32 = np.uint64(0xFFFFFFFF)
_TWO32 = float(2**32)
# packed table word (uint64): bits 0-31 keep threshold (prob·2³²), bits 32-61 alias index,
# bit 62 entry negative, bit 63 alias negative — one random gather per photon.


def pack_alias_table(prob: np.ndarray, alias: np.ndarray, negative: np.ndarray) -> np.ndarray:
    """Pack an alias table and the signs of its entries into one uint64 word per entry."""
    prob = np.asarray(prob, dtype=np.float64)
    alias = np.asarray(alias, dtype=np.int64)
    negative = np.asarray(negative, dtype=bool)
    if alias.size >= (1 << _INDEX_BITS):
        raise ValueError("table too large for 30-bit indices")
    # an entry kept with probability 1 has itself as alias, so the clip to 2³² − 1 is exact
    thr = np.minimum(np.round(prob * _TWO32), _TWO32 - 1).astype(np.uint64)
    word = thr | (alias.astype(np.uint64) << np.uint64(32))
    word |= negative.astype(np.uint64) << np.uint64(62)
    word |= negative[alias].astype(np.uint64) << np.uint64(63)
    return word


def unpack_alias_table(table: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`pack_alias_table`: ``(prob, alias, negative)``."""
    t = np.asarray(table, dtype=np.uint64)
    prob = (t & _LOW32).astype(np.float64) / _TWO32
    alias = ((t >> np.uint64(32)) & _INDEX_MASK).astype(np.int64)
    negative = ((t >> np.uint64(62)) & np.uint64(1)).astype(bool)
    prob = np.where(alias == np.arange(t.size), 1.0, prob)
    return prob, alias, negative


def build_alias_table(weights: np.ndarray, max_rounds: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Walker/Vose alias table for non-negative weights, built in vectorised rounds, O(K).

    Each round pairs *all* current small entries (``q = K·w/Σw < 1``) with large ones: the
    deficits ``1 − q`` of the small entries, in order, are laid along the cumulative excesses
    ``q − 1`` of the large ones and every small entry takes the large entry its cumulative
    deficit ends in as alias. A large entry receives less than its excess plus one deficit, so
    its remaining mass stays positive; those that fall below 1 are the small entries of the
    next round. Every round is a handful of vectorised passes (the ``searchsorted`` makes it
    O(K log K) in the worst case); rounds are few (≈ 40 for 25.6 M log-normal weights, 5.7 s;
    a sequential Vose pass finishes the rest after ``max_rounds``). The implied probabilities
    (:func:`alias_distribution`) equal the normalised weights to ≈ 1e-9/K (cumulative sums).

    Parameters
    ----------
    weights : numpy.ndarray, shape (K,)
        Non-negative weights, not all zero.
    max_rounds : int
        Vectorised rounds before the sequential fallback.

    Returns
    -------
    prob : numpy.ndarray of float64, shape (K,)
        Probability of keeping entry ``i`` once it is drawn.
    alias : numpy.ndarray of int64, shape (K,)
        Entry returned otherwise.
    """
    w = np.asarray(weights, dtype=np.float64).ravel()
    if w.size == 0 or np.any(w < 0) or not np.isfinite(w).all() or w.sum() <= 0:
        raise ValueError("alias table needs finite non-negative weights with a positive sum")
    k = w.size
    q = w * (k / w.sum())
    prob = np.ones(k)
    alias = np.arange(k, dtype=np.int64)
    small = np.flatnonzero(q < 1.0)
    large = np.flatnonzero(q >= 1.0)
    rounds = 0
    while small.size and large.size and rounds < max_rounds:
        deficit = 1.0 - q[small]
        cd = np.cumsum(deficit)
        ce = np.cumsum(q[large] - 1.0)
        j = np.minimum(np.searchsorted(ce, cd, side="left"), large.size - 1)
        prob[small] = q[small]
        alias[small] = large[j]
        q[large] -= np.bincount(j, weights=deficit, minlength=large.size)
        flip = q[large] < 1.0
        small, large = large[flip], large[~flip]
        rounds += 1
    small, large = list(small), list(large)
    while small and large:  # sequential Vose for whatever is left (rare)
        s, g = small.pop(), large[-1]
        prob[s], alias[s] = q[s], g
        q[g] -= 1.0 - q[s]
        if q[g] < 1.0:
            small.append(large.pop())
    # leftovers carry 1 up to rounding
    for rest in (small, large):
        if rest:
            prob[np.asarray(rest)] = 1.0
    return prob, alias


def sample_alias(
    table: np.ndarray, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``n`` entries from a packed alias table (:func:`pack_alias_table`), O(1) each.

    One float64 uniform per sample: its integer part (× K) picks the slot, its fraction (53 − log₂K
    bits, ≥ 23 for K < 2³⁰) is compared with the slot's 32-bit threshold.

    Returns
    -------
    index : numpy.ndarray of int32, shape (n,)
    negative : numpy.ndarray of bool, shape (n,)
        Sign flag of the drawn entry.
    """
    k = int(table.size)
    x = rng.random(int(n))
    x *= k
    i = x.astype(np.int32)
    np.minimum(i, k - 1, out=i)
    x -= i  # the fraction decides between the slot's entry and its alias
    x *= _TWO32
    word = table.view(np.int64).take(i)
    keep = x < (word & 0xFFFFFFFF).astype(np.float64)
    hi = (word >> 32).astype(np.int32)  # alias | entry-negative bit 30 | alias-negative sign
    sel = np.where(keep, i, hi & 0x3FFFFFFF)
    neg = np.where(keep, (hi & 0x40000000) != 0, hi < 0)
    return sel, neg


def alias_distribution(prob: np.ndarray, alias: np.ndarray) -> np.ndarray:
    """The probabilities an alias table samples: ``(prob_i + Σ_{j: alias_j = i} (1 − prob_j))/K``."""
    prob = np.asarray(prob, dtype=np.float64)
    k = prob.size
    return (prob + np.bincount(np.asarray(alias), weights=1.0 - prob, minlength=k)) / k


@dataclass
class PhotonTable:
    """An alias table over the light field plus everything needed to emit photons.

    Build with :func:`build_photon_table`; store with :meth:`save` / :meth:`load` (``.npz``).
    """

    strategy: str
    negatives: str
    kind: str
    views: tuple[int, int]
    spacing: tuple[float, float]
    first_centre: tuple[float, float]
    extent: tuple[float, float, float, float]
    shape: tuple[int, int]
    distance: float
    table: np.ndarray  # uint64 (K,): packed alias table, see pack_alias_table
    total_weight: float  # Σ |weights| in W (the |power| of n photons is total_weight/n)
    power: np.ndarray  # represented power per channel, W (signed sum)
    power_reconstructed: np.ndarray  # total power of the light field, W
    discarded_fraction: float  # clamp: negative/positive weight; signed: 0
    chroma: np.ndarray | None = None  # filter strategy with channels: (K, C) float32
    coeffs: np.ndarray | None = None  # cell strategy: padded D, (n_pix, NU, NV, C) float32
    channels: int = 0  # 0: monochrome (power (n,)), else C (power (n, C))
    renormalise: bool = False
    interp: str = "bilinear"  # filter on M the photons sample: "bilinear" (hat) or "box"
    sensor_follows_filter: bool = False  # Setup A: view mn's M is centred on (u_m, v_n)

    # -------------------------------------------------------------------------------------
    @property
    def size(self) -> int:
        """Number of table entries K."""
        return int(self.table.size)

    @property
    def power_scale(self) -> float:
        """Factor applied to photon powers (≠ 1 only for ``renormalise`` in clamp mode)."""
        if not self.renormalise:
            return 1.0
        tot = float(np.sum(self.power))
        return float(np.sum(self.power_reconstructed)) / tot if tot else 1.0

    def _select(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Sample n entries: returns (index int32, negative flag bool). O(1) per sample."""
        return sample_alias(self.table, n, rng)

    def emit_photons(
        self,
        n: int,
        rng: np.random.Generator,
        dtype: type = np.float32,
        to_world: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Emit ``n`` photons distributed as ``L̃ cos²θ/R²`` (eq. 6.10).

        Parameters
        ----------
        n : int
            Number of photons.
        rng : numpy.random.Generator
            Source of randomness (``np.random.default_rng(seed)``; ``Generator(SFC64(seed))``
            is ≈ 15 % faster).
        dtype : numpy dtype
            Float type of the returned arrays (float32: ≈ 1e-6 relative position resolution).
        to_world : numpy.ndarray, shape (4, 4), optional
            Affine transform from the light-field frame (mm) to the scene.

        Returns
        -------
        positions : numpy.ndarray, shape (n, 3)
            Emission points on S (mm). Column-major (a transposed view of one buffer, for
            speed); ``np.ascontiguousarray`` if a consumer needs C order.
        directions : numpy.ndarray, shape (n, 3)
            Unit directions (towards +z in the light-field frame), column-major likewise.
        power : numpy.ndarray, shape (n,) or (n, C)
            Photon power in W; their sum estimates the total power of eq. 6.9.
        """
        n = int(n)
        if self.strategy == "cell":
            return self._emit_cell(n, rng, dtype, to_world)
        sel, neg = self._select(n, rng)
        nr = 10 if self.interp == "bilinear" else 8
        r = rng.random((nr, n), dtype=np.float32)
        ns, nt = self.shape
        s0, s1, t0, t1 = self.extent
        ds, dt = (s1 - s0) / ns, (t1 - t0) / nt
        hu, hv = self.spacing
        d = float(self.distance)
        f32 = np.float32
        mn, k = np.divmod(sel, np.int32(ns * nt))
        m, nn = np.divmod(mn, np.int32(self.views[1]))
        i, j = np.divmod(k, np.int32(nt))
        out = np.empty((6, n), dtype=np.float32)
        u, v, z, dx, dy, dz = out
        # (u − u_0)/h = m + X, X ~ φ: bellq r0 + (r1 + r2)/2 − 1, bspline r0 + r1 + r2 − 3/2
        half, off = (0.5, 1.0) if self.kind == "bellq" else (1.0, 1.5)
        for dst, idx, a, h, c0 in (
            (u, m, 0, hu, self.first_centre[0]),
            (v, nn, 3, hv, self.first_centre[1]),
        ):
            np.add(r[a + 1], r[a + 2], out=dst)
            if half != 1.0:
                dst *= f32(half)
            dst += r[a]
            dst += idx.astype(np.float32)
            dst *= f32(h)
            dst += f32(c0 - off * h)
        # (s, t): box uniform in the pixel; bilinear: the hat = sum of two uniforms around it
        for dst, idx, a, b, pitch, lo in ((dx, i, 6, 8, ds, s0), (dy, j, 7, 9, dt, t0)):
            np.add(idx.astype(np.float32), r[a], out=dst)
            if nr == 10:
                dst += r[b]
                dst *= f32(pitch)
                dst += f32(lo - 0.5 * pitch)
            else:
                dst *= f32(pitch)
                dst += f32(lo)
        if self.sensor_follows_filter:  # Setup A: into view mn's own sensor
            dx += m.astype(np.float32) * f32(hu) + f32(self.first_centre[0])
            dy += nn.astype(np.float32) * f32(hv) + f32(self.first_centre[1])
        dx -= u
        dy -= v
        np.multiply(dx, dx, out=z)
        z += dy * dy
        z += f32(d * d)
        np.sqrt(z, out=z)
        np.divide(f32(1.0), z, out=z)
        dx *= z
        dy *= z
        np.multiply(z, f32(d), out=dz)
        z.fill(0.0)
        scale = self.total_weight * self.power_scale / max(n, 1)
        if self.channels:
            power = (self.chroma[sel] * scale).astype(dtype)
        else:
            power = np.full(n, scale, dtype=dtype)
            np.negative(power, out=power, where=neg)
        pos, direc = out[0:3].T, out[3:6].T
        if dtype != np.float32:
            pos, direc = pos.astype(dtype), direc.astype(dtype)
        if to_world is not None:
            pos, direc = _transform(pos, direc, to_world, dtype)
        return pos, direc, power

    def _emit_cell(
        self, n: int, rng: np.random.Generator, dtype: type, to_world: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Emission for the ``"cell"`` strategy (uniform jitter in the 4D cell)."""
        sel, _ = self._select(n, rng)
        r = rng.random((6, n), dtype=np.float32)
        ns, nt = self.shape
        s0, s1, t0, t1 = self.extent
        ds, dt = (s1 - s0) / ns, (t1 - t0) / nt
        scale = self.total_weight * self.power_scale / max(n, 1)
        ab, k = np.divmod(sel, np.int32(ns * nt))
        a, b = np.divmod(ab, np.int32(self.coeffs.shape[2] - OVERLAP[self.kind] + 1))
        u, v, power = self._cell_sample(a, b, k, r, scale)
        i, j = np.divmod(k, np.int32(nt))
        s = s0 + ds * (i.astype(np.float32) + r[4])
        t = t0 + dt * (j.astype(np.float32) + r[5])
        pos = np.zeros((n, 3), dtype=dtype)
        pos[:, 0] = u
        pos[:, 1] = v
        ddx = (s - u).astype(dtype)
        ddy = (t - v).astype(dtype)
        inv = 1.0 / np.sqrt(ddx * ddx + ddy * ddy + dtype(self.distance) ** 2)
        direc = np.empty((n, 3), dtype=dtype)
        direc[:, 0] = ddx * inv
        direc[:, 1] = ddy * inv
        direc[:, 2] = dtype(self.distance) * inv
        if to_world is not None:
            pos, direc = _transform(pos, direc, to_world, dtype)
        return pos, direc, power.astype(dtype)

    def _cell_sample(
        self, a: np.ndarray, b: np.ndarray, k: np.ndarray, r: np.ndarray, scale: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Uniform position in the cell and the exact weight ``f/(Σ c|D|)`` (module doc)."""
        ko = OVERLAP[self.kind]
        hu, hv = self.spacing
        left = -1.0 if self.kind == "bellq" else -1.5
        xu = a.astype(np.float32) + r[0]  # in spacings from the first cell's left edge
        xv = b.astype(np.float32) + r[1]
        u = self.first_centre[0] + hu * (left + xu)
        v = self.first_centre[1] + hv * (left + xv)
        prof = profile(self.kind)
        cells = _cell_integrals(self.kind)
        # filter q of the cell sits at spacing offset (q − (ko − 1)) + cell index from centre 0
        lu = [prof(left + r[0] + (ko - 1) - q) for q in range(ko)]
        lv = [prof(left + r[1] + (ko - 1) - q) for q in range(ko)]
        c = self.coeffs  # (npix, NU, NV, C)
        nu_p, nv_p = c.shape[1], c.shape[2]
        flat = c.reshape(-1, c.shape[3])
        base = (k.astype(np.int64) * nu_p + a) * nv_p + b
        f = 0.0
        norm = 0.0
        for q in range(ko):
            for w in range(ko):
                d = flat[base + q * nv_p + w]
                f = f + (lu[q] * lv[w])[:, None] * d
                norm = norm + (cells[q] * cells[w]) * np.abs(d).sum(axis=1)
        power = scale * f / norm[:, None]
        if self.negatives == "clamp":
            np.maximum(power, 0.0, out=power)
        return u, v, (power if self.channels else power[:, 0])

    # -------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the table to an ``.npz`` (arrays and a JSON header; no pickles)."""
        path = Path(path)
        meta = {
            "strategy": self.strategy,
            "negatives": self.negatives,
            "kind": self.kind,
            "views": list(self.views),
            "spacing": list(self.spacing),
            "first_centre": list(self.first_centre),
            "extent": list(self.extent),
            "shape": list(self.shape),
            "distance": self.distance,
            "total_weight": self.total_weight,
            "discarded_fraction": self.discarded_fraction,
            "channels": self.channels,
            "renormalise": self.renormalise,
            "interp": self.interp,
            "sensor_follows_filter": self.sensor_follows_filter,
        }
        arrays = {
            "meta": np.array(json.dumps(meta)),
            "table": self.table,
            "power": np.asarray(self.power),
            "power_reconstructed": np.asarray(self.power_reconstructed),
        }
        if self.chroma is not None:
            arrays["chroma"] = self.chroma
        if self.coeffs is not None:
            arrays["coeffs"] = self.coeffs
        with open(path, "wb") as fh:
            np.savez(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> PhotonTable:
        """Read a table written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            return cls(
                strategy=meta["strategy"],
                negatives=meta["negatives"],
                kind=meta["kind"],
                views=tuple(meta["views"]),
                spacing=tuple(meta["spacing"]),
                first_centre=tuple(meta["first_centre"]),
                extent=tuple(meta["extent"]),
                shape=tuple(meta["shape"]),
                distance=float(meta["distance"]),
                table=z["table"],
                total_weight=float(meta["total_weight"]),
                power=z["power"],
                power_reconstructed=z["power_reconstructed"],
                discarded_fraction=float(meta["discarded_fraction"]),
                chroma=z["chroma"] if "chroma" in z.files else None,
                coeffs=z["coeffs"] if "coeffs" in z.files else None,
                channels=int(meta["channels"]),
                renormalise=bool(meta["renormalise"]),
                interp=str(meta["interp"]),
                sensor_follows_filter=bool(meta.get("sensor_follows_filter", False)),
            )


def _transform(
    pos: np.ndarray, direc: np.ndarray, to_world: np.ndarray, dtype: type
) -> tuple[np.ndarray, np.ndarray]:
    """Apply a 4 × 4 affine transform to positions and directions (renormalised)."""
    mat = np.asarray(to_world, dtype=np.float64)
    p = (pos @ mat[:3, :3].T + mat[:3, 3]).astype(dtype)
    w = direc @ mat[:3, :3].T
    return p, (w / np.linalg.norm(w, axis=1, keepdims=True)).astype(dtype)


def _cell_integrals(kind: str) -> list[float]:
    """``(1/h) ∫_cell Φ_q`` for the overlapping filters of a cell, in order (fig. 6.12)."""
    return [0.5, 0.5] if kind == "bellq" else [1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0]


def build_photon_table(
    lf: LightField,
    strategy: str = "filter",
    negatives: str = "signed",
    renormalise: bool = False,
    interp: str = "bilinear",
) -> PhotonTable:
    """Build the emission table of a light field (§6.6.1).

    Parameters
    ----------
    lf : LightField
        The reconstructed light field (exact model, eq. 6.6).
    strategy : {"filter", "cell"}
        Table layout (module docstring).
    negatives : {"signed", "clamp"}
        Handling of negative coefficients (module docstring).
    renormalise : bool
        Clamp only: scale photon powers so that they sum to the light field's total power.
    interp : {"bilinear", "box"}
        Reconstruction filter on M that the photons sample (``"filter"`` strategy; the
        ``"cell"`` strategy is box only): bilinear jitters ``(s, t)`` around the pixel centre
        with a triangular density of half-width one pixel (``hat = box ∗ box``).

    Returns
    -------
    PhotonTable
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {STRATEGIES}")
    if negatives not in NEGATIVES:
        raise ValueError(f"negatives must be one of {NEGATIVES}")
    if interp not in ("bilinear", "box"):
        raise ValueError("interp must be 'bilinear' or 'box'")
    if strategy == "cell":
        if lf.sensor_follows_filter:
            raise ValueError(
                "strategy 'cell' needs one plane M for all views (Setup B): a cell mixes "
                "the views' pixels k, which Setup A's moving sensor puts at different places"
            )
        interp = "box"
    g, pl = lf.grid, lf.plane
    nu, nv = g.shape
    ns, nt = pl.shape
    d5 = lf._images5()  # (nu, nv, ns, nt, C)
    nch = d5.shape[-1]
    area = pl.pixel_area_m2
    pos_w = float(np.maximum(d5, 0).sum()) * area
    neg_w = float(np.maximum(-d5, 0).sum()) * area
    clamp = negatives == "clamp"
    d = np.maximum(d5, 0.0) if (clamp and strategy == "filter") else d5
    discarded = neg_w / pos_w if (clamp and pos_w > 0) else 0.0
    power = d.sum(axis=(0, 1, 2, 3)) * area
    chroma = coeffs = None
    if strategy == "filter":
        dk = d.reshape(nu * nv * ns * nt, nch)  # index (m·nv + n)·npix + k
        absw = np.abs(dk).sum(axis=1)
        weights = absw * area
        if nch > 1 or lf.channel_shape:
            chroma = np.divide(dk, absw[:, None], out=np.zeros_like(dk), where=absw[:, None] > 0)
            chroma = chroma.astype(np.float32)
        negative = dk[:, 0] < 0
    else:
        ko = OVERLAP[g.kind]
        padw = ko - 1
        dp = np.pad(d, [(padw, padw), (padw, padw), (0, 0), (0, 0), (0, 0)])
        nup, nvp = dp.shape[0], dp.shape[1]
        ncu, ncv = nu + ko - 1, nv + ko - 1  # cells per axis
        cells = _cell_integrals(g.kind)
        absd = np.abs(dp).sum(axis=-1)  # (nup, nvp, ns, nt)
        wc = np.zeros((ncu, ncv, ns, nt))
        for q in range(ko):
            for w in range(ko):
                wc += cells[q] * cells[w] * absd[q : q + ncu, w : w + ncv]
        weights = wc.reshape(-1) * area  # index (a·ncv + b)·npix + k
        coeffs = np.ascontiguousarray(
            np.transpose(dp, (2, 3, 0, 1, 4)).reshape(ns * nt, nup, nvp, nch), dtype=np.float32
        )
        negative = np.zeros(weights.size, dtype=bool)
    prob, alias = build_alias_table(weights)
    table = pack_alias_table(prob, alias, negative)
    total_power = lf.total_power()
    tab = PhotonTable(
        strategy=strategy,
        negatives=negatives,
        kind=g.kind,
        views=(nu, nv),
        spacing=(g.u.spacing, g.v.spacing),
        first_centre=(float(g.u.centres[0]), float(g.v.centres[0])),
        extent=tuple(float(e) for e in pl.extent),
        shape=(ns, nt),
        distance=pl.distance,
        table=table,
        total_weight=float(weights.sum()),
        power=np.atleast_1d(power),
        power_reconstructed=np.atleast_1d(np.asarray(total_power, dtype=np.float64)),
        discarded_fraction=float(discarded),
        chroma=chroma,
        coeffs=coeffs,
        channels=int(nch) if lf.channel_shape else 0,
        renormalise=bool(renormalise and clamp),
        interp=interp,
        sensor_follows_filter=bool(lf.sensor_follows_filter),
    )
    if clamp and strategy == "cell":  # pointwise clamp: estimate what it removes
        n_pilot = 1 << 20
        tab.negatives = "signed"
        _, _, w = tab.emit_photons(n_pilot, np.random.default_rng(0), dtype=np.float64)
        tab.negatives = "clamp"
        w = w.reshape(n_pilot, -1)
        pos_p = np.maximum(w, 0).sum(axis=0)
        tab.power = pos_p
        tab.discarded_fraction = float(np.maximum(-w, 0).sum() / max(pos_p.sum(), 1e-300))
    return tab
