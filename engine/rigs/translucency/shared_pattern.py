"""Three-channel sparse products whose channels share one sparsity pattern (the relight's F⁰ᵀ,
:mod:`.relight`): ``y[r, c] = Σ_p v[p, c] x[col_p, c]`` over the pairs
``p`` of output row ``r``.

The scipy form is a (3R, 3C) CSR with the channels interleaved: it streams a column index per
*stored entry*, three per pair (8 bytes of index and value per entry, 24 per pair). The Dr.Jit
kernel (``drjit.llvm``, multi-threaded) streams each pair once as one 16-byte packet ``[col,
v_R, v_G, v_B]`` (float32, the same values, summed in float32: equal to the scipy product to
round-off, measured max |Δ|/peak 1.2e-6 on the benchmark's F⁰) and reads the input's three
channels of that column as one 16-byte packet (x padded to (C, 4)).

Layout: the pairs sorted by output row, each row cut into segments of ``SEG`` pairs (the last
one zero-padded, col 0 and value 0), one SIMD lane per segment in a uniform symbolic loop of
``SEG`` steps, ``UNROLL`` pairs a step; the segments of ``LANES`` consecutive lanes stored
interleaved (step t of lanes 0..15 adjacent), so a packet of lanes reads contiguous memory.
Each lane's three sums go to its row with one ``scatter_reduce`` (a few per row).

``precision="float16"`` (opt-in, fewer bytes): each pair as 8 bytes, a 16-bit column index
(needs C ≤ 65 536, else float32 is used) and three IEEE halves of the values scaled by one
power of two (max |v| → 2¹⁴; entries below 2⁻²⁸ of the largest flushed to 0). It adds a
rounding error of ≤ 2⁻¹¹ relative per entry; measured on the benchmark's F⁰ (drop 0.01):
4.1e-5 relative rms, 9.7e-5 max |Δ|/peak over the product, 1.7e-5 / 6.8e-5 over the relit
texels (the benchmark prints both).

Measured (2 cores, 10 k vertices, 7.2 M pairs): 19 ms float32 and 16 ms float16 against 31 ms
for the scipy interleaved product. For the local 7×7 gather (49 pairs a row) the kernel was
slower than scipy (8.3 vs 6.1 ms), so the relight keeps scipy there.

The kernel is traced each call but compiled once per process (Dr.Jit's kernel cache: the
sizes and the scale are not part of it). Without Dr.Jit or its LLVM backend, or when the
kernel fails, the scipy interleaved product is used (``backend`` reports which).
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp

SEG = 64  # pairs per lane
LANES = 16  # interleaving width of the stored segments (a packet of AVX-512 lanes)
UNROLL = 4  # pairs per loop step (SEG % UNROLL == 0)


AUTO_MIN_PAIRS = 1_000_000  # below this ``backend="auto"`` keeps scipy (a few ms either way)


def drjit_llvm_available() -> bool:
    """True where ``drjit`` imports and its LLVM backend initialises. Before the first import
    of drjit in this process the project's variant probe runs (:mod:`engine.sim.mitsuba_env`,
    in a subprocess, cached): it sets ``DRJIT_LIBLLVM_PATH`` where the default libLLVM would
    abort, and says whether an LLVM variant works here at all."""
    import sys

    try:
        if "drjit" not in sys.modules:
            from ...sim.mitsuba_env import choose_variant

            if not choose_variant("llvm").variant.startswith("llvm"):
                return False
        import drjit as dr

        return bool(dr.has_backend(dr.JitBackend.LLVM))
    except Exception:  # ImportError, no usable variant, or a missing libLLVM
        return False


def interleaved_csr(
    rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, n_rows: int, n_cols: int
) -> sp.csr_matrix:
    """The scipy form: (3 n_rows, 3 n_cols) float32 CSR, entry (3r + c, 3 col + c) = v[c],
    int32 indices."""
    r = (3 * np.asarray(rows, np.int64)[:, None] + np.arange(3)).ravel()
    q = (3 * np.asarray(cols, np.int64)[:, None] + np.arange(3)).ravel()
    m = sp.csr_matrix(
        (np.asarray(vals, np.float32).ravel(), (r, q)), shape=(3 * n_rows, 3 * n_cols)
    )
    m.indices = m.indices.astype(np.int32)
    m.indptr = m.indptr.astype(np.int32) if m.nnz < 2**31 else m.indptr
    return m


class SharedPatternProduct:
    """``y = A x`` for x (n_cols, 3) → y (n_rows, 3), pairs (rows, cols) with values (P, 3).

    ``backend``: ``"auto"`` (Dr.Jit llvm where available and the product holds at least
    ``AUTO_MIN_PAIRS`` pairs, else scipy), ``"drjit"`` or
    ``"scipy"``; ``precision``: ``"float32"`` (default) or ``"float16"`` (Dr.Jit only, see the
    module docstring). Duplicate pairs are summed, as scipy does."""

    def __init__(
        self,
        rows: np.ndarray,
        cols: np.ndarray,
        vals: np.ndarray,
        n_rows: int,
        n_cols: int,
        backend: str = "auto",
        precision: str = "float32",
        seg: int = SEG,
    ):
        if backend not in ("auto", "drjit", "scipy"):
            raise ValueError(f"backend {backend!r}: expected auto, drjit or scipy")
        if precision not in ("float32", "float16"):
            raise ValueError(f"precision {precision!r}: expected float32 or float16")
        if seg <= 0 or seg % UNROLL:
            raise ValueError(f"seg {seg}: expected a positive multiple of {UNROLL}")
        self.n_rows, self.n_cols, self.seg = int(n_rows), int(n_cols), int(seg)
        self.n_pairs = len(rows)
        self._pairs = (np.asarray(rows), np.asarray(cols), np.asarray(vals, np.float32))
        self._csr: sp.csr_matrix | None = None
        self.precision = "float32"
        big = len(rows) >= AUTO_MIN_PAIRS
        use_dr = backend == "drjit" or (backend == "auto" and big and drjit_llvm_available())
        if use_dr and not drjit_llvm_available():
            raise RuntimeError("backend='drjit': drjit or its LLVM backend is not available")
        self.backend = "drjit" if use_dr else "scipy"
        self._strict = backend == "drjit"
        if use_dr:
            if precision == "float16" and self.n_cols <= 1 << 16:
                self.precision = "float16"
            self._build_drjit()
            self._pairs = None  # the packed copy holds them
        else:
            self._csr = interleaved_csr(*self._pairs, self.n_rows, self.n_cols)
            self._pairs = None

    # --- scipy -------------------------------------------------------------------------
    def _scipy(self, x: np.ndarray) -> np.ndarray:
        if self._csr is None:  # only after a failed Dr.Jit call: unpack what was stored
            self._csr = interleaved_csr(*self._unpack(), self.n_rows, self.n_cols)
        return (self._csr @ np.ascontiguousarray(x, np.float32).ravel()).reshape(-1, 3)

    # --- Dr.Jit ------------------------------------------------------------------------
    def _build_drjit(self) -> None:
        import drjit as dr
        from drjit.llvm import UInt32

        rows, cols, vals = self._pairs
        order = np.lexsort((cols, rows))
        rows, cols, vals = rows[order], cols[order], vals[order]
        n = np.bincount(rows, minlength=self.n_rows)
        nseg = -(-n // self.seg)
        s_used = int(nseg.sum())
        s_pad = max(-(-s_used // LANES) * LANES, LANES)
        seg_row = np.zeros(s_pad, np.uint32)
        seg_row[:s_used] = np.repeat(np.arange(self.n_rows, dtype=np.uint32), nseg)
        seg_start = np.concatenate([[0], np.cumsum(nseg)[:-1]])
        row_start = np.concatenate([[0], np.cumsum(n)[:-1]])
        k = np.arange(len(rows)) - row_start[rows]
        s = seg_start[rows] + k // self.seg
        pos = (s // LANES) * (self.seg * LANES) + (k % self.seg) * LANES + s % LANES
        total = s_pad * self.seg
        if self.precision == "float16":
            peak = float(np.abs(vals).max()) if len(vals) else 1.0
            self._scale = 2.0 ** (14 - np.ceil(np.log2(peak))) if peak > 0 else 1.0
            h = (vals * np.float32(self._scale)).astype(np.float16)
            h[np.abs(h) < np.float16(2.0**-14)] = 0  # no subnormals: the decode assumes normals
            hb = h.view(np.uint16).astype(np.uint32)
            packed = np.zeros((total, 2), np.uint32)
            packed[pos, 0] = cols.astype(np.uint32) | (hb[:, 0] << 16)
            packed[pos, 1] = hb[:, 1] | (hb[:, 2] << 16)
        else:
            self._scale = 1.0
            packed = np.zeros((total, 4), np.uint32)
            packed[pos, 0] = cols
            packed[pos, 1:] = vals.view(np.uint32)
        self._packed = UInt32(packed.ravel())
        self._row3 = UInt32(seg_row * 3)
        lane = dr.arange(UInt32, s_pad)
        self._base = (lane // LANES) * (self.seg * LANES) + lane % LANES
        self._n_lanes, self._seg_row = s_pad, seg_row
        dr.eval(self._packed, self._row3, self._base)

    def _unpack(self):
        """(rows, cols, vals) of every stored slot, the zero padding included (read back)."""
        width = 2 if self.precision == "float16" else 4
        p = np.asarray(self._packed.numpy()).reshape(-1, width)
        slot = np.arange(len(p))
        lane = (slot // (self.seg * LANES)) * LANES + slot % LANES
        rows = self._seg_row[lane]
        if self.precision == "float16":
            cols = p[:, 0] & 0xFFFF
            h = np.stack([p[:, 0] >> 16, p[:, 1] & 0xFFFF, p[:, 1] >> 16], axis=1)
            vals = h.astype(np.uint16).view(np.float16).astype(np.float32) / self._scale
        else:
            cols, vals = p[:, 0], p[:, 1:].copy().view(np.float32)
        return rows, cols, vals

    def _drjit(self, x: np.ndarray) -> np.ndarray:
        import drjit as dr
        from drjit.llvm import Array2u, Array4f, Array4u, Float, UInt32

        x4 = np.zeros((self.n_cols, 4), np.float32)
        x4[:, :3] = x
        xd = Float(x4.ravel())
        packed, half, seg = self._packed, self.precision == "float16", self.seg
        inv = dr.opaque(Float, 1.0 / self._scale)

        def h2f(h):  # IEEE half bits (normals and zero) → float32, times 1 / scale
            e = h & 0x7FFF
            bits = ((h & 0x8000) << 16) | ((e + ((127 - 15) << 10)) << 13)
            return dr.select(e == 0, 0.0, dr.reinterpret_array(Float, bits)) * inv

        def cond(t, b, a0, a1, a2):
            return t < seg

        def body(t, b, a0, a1, a2):
            acc = [a0, a1, a2]
            for u in range(UNROLL):
                if half:
                    w = dr.gather(Array2u, packed, b + u * LANES)
                    col = w[0] & 0xFFFF
                    v = (h2f(w[0] >> 16), h2f(w[1] & 0xFFFF), h2f(w[1] >> 16))
                else:
                    w = dr.gather(Array4u, packed, b + u * LANES)
                    col = w[0]
                    v = [dr.reinterpret_array(Float, w[c + 1]) for c in range(3)]
                xv = dr.gather(Array4f, xd, col)
                acc = [dr.fma(v[c], xv[c], acc[c]) for c in range(3)]
            return (t + UNROLL, b + UNROLL * LANES, *acc)

        zero = [dr.zeros(Float, self._n_lanes) for _ in range(3)]
        _, _, *acc = dr.while_loop((UInt32(0), UInt32(self._base), *zero), cond, body)
        y = dr.zeros(Float, 3 * self.n_rows)
        for c in range(3):
            dr.scatter_reduce(dr.ReduceOp.Add, y, acc[c], self._row3 + c)
        return y.numpy().reshape(self.n_rows, 3)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(n_rows, 3) float32 product of x (n_cols, 3)."""
        x = np.asarray(x, np.float32).reshape(self.n_cols, 3)
        if self.backend == "drjit":
            try:
                return self._drjit(x)
            except Exception as exc:  # a JIT failure: the scipy product from here on
                if self._strict:
                    raise
                warnings.warn(
                    f"Dr.Jit sparse product failed ({exc}); using scipy", RuntimeWarning, 2
                )
                self.backend = "scipy"
        return self._scipy(x)
