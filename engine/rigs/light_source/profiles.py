"""1D filter profiles φ and their duals φ' in spacing units (thesis §6.4, eq. 6.2, 6.8).

``bellq``: Φ_bellq of eq. 6.8 with a constructed finite-support dual (:func:`derive_bellq_dual`,
the "moment" and "half_knot" designs); ``bspline``: the quadratic B-spline of §6.4.2, measured
with the basis itself, its dual applied through the inverted Gram matrix (:func:`gram_matrix`).
Definitions, the dual's construction and its measured properties: ``docs/light-source-math.md``
sections 2-3. The grids of filter positions built from these profiles are :mod:`bases`.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

KINDS = ("bellq", "bspline")

# Gauss-Legendre nodes for exact integration of piecewise polynomials of degree <= 7.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)


class PiecewiseQuadratic:
    """A piecewise quadratic function on uniform pieces, zero outside ``[left, left + n·step]``.

    Parameters
    ----------
    left : float
        Left end of the support.
    step : float
        Width of every piece.
    coeffs : array_like, shape (n, 3)
        Local coefficients ``(a0, a1, a2)`` of each piece: ``a0 + a1·τ + a2·τ²`` with ``τ`` the
        distance from the piece's left end.
    """

    def __init__(self, left: float, step: float, coeffs: np.ndarray) -> None:
        self.left = float(left)
        self.step = float(step)
        self.coeffs = np.asarray(coeffs, dtype=np.float64).reshape(-1, 3)
        self.n = self.coeffs.shape[0]
        self.right = self.left + self.n * self.step
        a0, a1, a2 = self.coeffs.T
        s = self.step
        piece_int = a0 * s + a1 * s**2 / 2 + a2 * s**3 / 3
        self._cum = np.concatenate([[0.0], np.cumsum(piece_int)])
        self.total = float(self._cum[-1])
        piece_int2 = self._cum[:-1] * s + a0 * s**2 / 2 + a1 * s**3 / 6 + a2 * s**4 / 12
        self._cum2 = np.concatenate([[0.0], np.cumsum(piece_int2)])

    @classmethod
    def from_global(cls, left: float, step: float, coeffs: np.ndarray) -> PiecewiseQuadratic:
        """Build from global coefficients ``c0 + c1·x + c2·x²`` per piece (shape (n, 3))."""
        c = np.asarray(coeffs, dtype=np.float64).reshape(-1, 3)
        xl = left + step * np.arange(c.shape[0])
        loc = np.stack(
            [c[:, 0] + c[:, 1] * xl + c[:, 2] * xl**2, c[:, 1] + 2 * c[:, 2] * xl, c[:, 2]], axis=1
        )
        return cls(left, step, loc)

    def _piece(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = np.floor((x - self.left) / self.step)
        inside = (k >= 0) & (k < self.n)
        k = np.clip(k, 0, self.n - 1).astype(np.intp)
        tau = x - (self.left + k * self.step)
        return k, tau, inside

    def __call__(self, x: np.ndarray | float) -> np.ndarray:
        """Evaluate at ``x`` (any shape); 0 outside the support."""
        x = np.asarray(x, dtype=np.float64)
        k, tau, inside = self._piece(x)
        c = self.coeffs[k]
        val = c[..., 0] + tau * (c[..., 1] + tau * c[..., 2])
        return np.where(inside, val, 0.0)

    def integral(self, x: np.ndarray | float) -> np.ndarray:
        """The antiderivative ``∫_{−∞}^{x} f``, 0 left of the support, ``total`` right of it."""
        x = np.asarray(x, dtype=np.float64)
        k, tau, _ = self._piece(x)
        tau = np.clip(tau, 0.0, self.step)
        c = self.coeffs[k]
        val = self._cum[k] + tau * (c[..., 0] + tau * (c[..., 1] / 2 + tau * c[..., 2] / 3))
        val = np.where(x <= self.left, 0.0, val)
        return np.where(x >= self.right, self.total, val)

    def integral2(self, x: np.ndarray | float) -> np.ndarray:
        """The second antiderivative ``∫_{−∞}^{x} ∫_{−∞}^{y} f``; linear right of the support."""
        x = np.asarray(x, dtype=np.float64)
        k, tau, _ = self._piece(x)
        tau = np.clip(tau, 0.0, self.step)
        c = self.coeffs[k]
        val = self._cum2[k] + tau * (
            self._cum[k] + tau * (c[..., 0] / 2 + tau * (c[..., 1] / 6 + tau * c[..., 2] / 12))
        )
        val = np.where(x <= self.left, 0.0, val)
        return np.where(x >= self.right, self._cum2[-1] + self.total * (x - self.right), val)

    def breakpoints(self) -> np.ndarray:
        """The piece boundaries, shape (n + 1,)."""
        return self.left + self.step * np.arange(self.n + 1)


def _mirror(neg_half: list[tuple[Fraction, Fraction, Fraction]]) -> np.ndarray:
    """Global coefficients of an even function from its pieces on the negative half-line."""
    pos = [(c0, -c1, c2) for (c0, c1, c2) in reversed(neg_half)]
    return np.array([[float(v) for v in p] for p in [*neg_half, *pos]])


F = Fraction
#: Φ_bellq (eq. 6.8), pieces of width 1/2 on [−1, 1].
BELLQ = PiecewiseQuadratic.from_global(
    -1.0, 0.5, _mirror([(F(2), F(4), F(2)), (F(1), F(0), F(-2))])
)
#: The half-knot dual (docs/light-source-math.md §3.1): pieces of width 1/2 on [−2, 2], rational.
BELLQ_DUAL_HALF_KNOT = PiecewiseQuadratic.from_global(
    -2.0,
    0.5,
    _mirror(
        [
            (F(7, 52), F(7, 52), F(7, 208)),
            (F(-889, 416), F(-301, 104), F(-203, 208)),
            (F(1483, 416), F(885, 104), F(983, 208)),
            (F(23, 16), F(0), F(-787, 208)),
        ]
    ),
)
#: Quadratic B-spline in spacing units (§6.4.2), pieces of width 1 on [−3/2, 3/2].
BSPLINE = PiecewiseQuadratic.from_global(
    -1.5, 1.0, [[9 / 8, 3 / 2, 1 / 2], [3 / 4, 0.0, -1.0], [9 / 8, -3 / 2, 1 / 2]]
)
del F


def _uniform_bspline2(x: np.ndarray, first_knot: float, step: float) -> np.ndarray:
    """Quadratic uniform B-spline with knots ``first_knot + k·step``, k = 0..3."""
    return BSPLINE((np.asarray(x, dtype=np.float64) - first_knot) / step - 1.5)


@dataclass(frozen=True)
class DualDesign:
    """Result of :func:`derive_bellq_dual`."""

    profile: PiecewiseQuadratic  # the dual φ' in spacing units, support [−2, 2]
    coeffs: np.ndarray  # weights of the even B-spline pairs, outermost pair first
    knot_step: float
    moments: int
    residual: float  # largest violation of the imposed linear conditions
    free: int  # dimensions left to the minimum-norm choice
    norm: float  # ‖φ'‖₂


def derive_bellq_dual(knot_step: float = 0.25, moments: int = 1) -> DualDesign:
    """Construct a finite-support dual of Φ_bellq (eq. 6.2, 6.8); docs/light-source-math.md §3.1.

    The unknown is an even C¹ quadratic spline on the knots ``−2 + k·knot_step`` that vanishes
    with its slope at ±2, written as ``Σ_i c_i (B_i + B_{N−1−i})`` over the ``N`` quadratic
    B-splines on those knots. Linear conditions: biorthogonality ``∫ φ' φ_bellq(· − j) = δ_0j``
    for ``j = 0, 1, 2`` (integrated exactly: 4-point Gauss-Legendre on pieces on which both
    factors are polynomial), and ``Σ_m m^k φ'(x − m) = x^k`` for ``k ≤ moments``, enforced at
    three points of every piece of one period (exact for piecewise quadratics; the identities
    are 1-periodic once the lower ones hold). The remaining freedom is fixed by the least
    ``‖φ'‖₂`` (null-space solution of the equality-constrained least squares).

    Parameters
    ----------
    knot_step : float
        Knot spacing in units of the filter spacing; must divide 1/2.
    moments : int
        Highest moment ``k`` imposed (0: constants only).

    Returns
    -------
    DualDesign
        The profile as a :class:`PiecewiseQuadratic` (pieces of ``knot_step``), the B-spline
        coefficients, the constraint residual, the number of free dimensions and the norm.
    """
    n_int = int(round(4.0 / knot_step))
    if abs(n_int * knot_step - 4.0) > 1e-12 or abs(0.5 / knot_step - round(0.5 / knot_step)) > 1e-9:
        raise ValueError("knot_step must divide 1/2")
    nb = n_int - 2  # quadratic B-splines inside [−2, 2]
    npair = (nb + 1) // 2

    def pairs(x: np.ndarray) -> np.ndarray:
        bs = [_uniform_bspline2(x, -2.0 + knot_step * i, knot_step) for i in range(nb)]
        return np.array(
            [bs[i] + bs[nb - 1 - i] if i != nb - 1 - i else bs[i] for i in range(npair)]
        )

    edges = np.arange(-2.0, 2.0 + 1e-12, knot_step)
    mid, half = (edges[:-1] + edges[1:]) / 2, knot_step / 2
    xs = (mid[:, None] + half * _GL_X[None, :]).ravel()
    ws = np.tile(half * _GL_W, mid.size)
    px = pairs(xs)
    gram = (px * ws) @ px.T
    rows = [(px * ws) @ BELLQ(xs - j) for j in (0, 1, 2)]
    rhs = [1.0, 0.0, 0.0]
    xc = (np.arange(round(1 / knot_step))[:, None] + np.array([0.2, 0.5, 0.8])) * knot_step
    xc = xc.ravel()
    for k in range(moments + 1):
        rows.extend(sum(float(m) ** k * pairs(xc - m) for m in range(-3, 4)).T)
        rhs.extend(xc**k)
    c = np.array(rows)
    b = np.array(rhs)
    _, sv, vt = np.linalg.svd(c)
    rank = int(np.sum(sv > 1e-10 * sv[0]))
    a_p = np.linalg.lstsq(c, b, rcond=None)[0]
    null = vt[rank:].T
    if null.shape[1]:
        a_p = a_p + null @ -np.linalg.solve(null.T @ gram @ null, null.T @ gram @ a_p)
    residual = float(np.max(np.abs(c @ a_p - b)))
    taus = np.array([0.0, 0.5, 1.0]) * knot_step
    vander = np.stack([np.ones(3), taus, taus**2], axis=1)
    local = [np.linalg.solve(vander, a_p @ pairs(e + taus)) for e in edges[:-1]]
    return DualDesign(
        profile=PiecewiseQuadratic(-2.0, knot_step, np.array(local)),
        coeffs=a_p,
        knot_step=float(knot_step),
        moments=int(moments),
        residual=residual,
        free=int(null.shape[1]),
        norm=float(np.sqrt(a_p @ gram @ a_p)),
    )


#: The default ("moment") dual of Φ_bellq: knots every 1/4, moments 0 and 1 (§3.1 of the doc).
BELLQ_DUAL = derive_bellq_dual(0.25, 1).profile
#: The available duals of Φ_bellq, by name.
BELLQ_DUALS = {"moment": BELLQ_DUAL, "half_knot": BELLQ_DUAL_HALF_KNOT}
#: Zero-padding (filters per side) of B-spline grids before inverting the Gram matrix.
BSPLINE_PAD = 3


def phi_bellq(x: np.ndarray | float) -> np.ndarray:
    """Piecewise quadratic reconstruction basis ``Φ_bellq(x)`` (eq. 6.8), x in spacing units.

    Parameters
    ----------
    x : array_like
        Abscissae in units of the filter spacing.

    Returns
    -------
    numpy.ndarray
        Values, same shape as ``x``.
    """
    return BELLQ(x)


def phi_bellq_dual(x: np.ndarray | float, dual: str = "moment") -> np.ndarray:
    """Finite-support dual ``Φ'_bellq(x)`` of eq. 6.8 satisfying eq. 6.2 (docs/light-source-math.md §3.1).

    Parameters
    ----------
    x : array_like
        Abscissae in units of the filter spacing; the support is ``[−2, 2]``.
    dual : {"moment", "half_knot"}
        Which construction.

    Returns
    -------
    numpy.ndarray
        Values, same shape as ``x``.
    """
    return BELLQ_DUALS[dual](x)


def phi_bspline(x: np.ndarray | float) -> np.ndarray:
    """Quadratic B-spline basis ``Φ_b-spline`` (§6.4.2) in spacing units (support ``[−3/2, 3/2]``).

    Parameters
    ----------
    x : array_like
        Abscissae in units of the filter spacing ``h = width/3``.

    Returns
    -------
    numpy.ndarray
        Values; ``phi_bspline(3y/2)`` equals the thesis' form on ``[−1, 1]``.
    """
    return BSPLINE(x)


def phi_bspline_thesis(y: np.ndarray | float) -> np.ndarray:
    """The B-spline exactly as printed in §6.4.2, on the knots ``(…, −1/3, 1/3, 1, …)``.

    Parameters
    ----------
    y : array_like
        Abscissae in units of half the filter width.

    Returns
    -------
    numpy.ndarray
        ``3/4 − 9y²/4`` for ``|y| ≤ 1/3``, ``9(|y| − 1)²/8`` for ``1/3 < |y| ≤ 1``, else 0.
    """
    a = np.abs(np.asarray(y, dtype=np.float64))
    return np.where(a <= 1 / 3, 0.75 - 2.25 * a**2, np.where(a <= 1, 1.125 * (a - 1) ** 2, 0.0))


# --------------------------------------------------------------------------------------------
# profiles per kind
# --------------------------------------------------------------------------------------------

_RECON = {"bellq": BELLQ, "bspline": BSPLINE}
#: reconstruction functions overlapping at any point (2 for bellq, 3 for bspline)
OVERLAP = {"bellq": 2, "bspline": 3}
#: spacing as a fraction of the acquisition filter width (table 6.2)
SPACING_FRACTION = {"bellq": 0.25, "bspline": 1.0 / 3.0}


def check_kind(kind: str) -> None:
    """Raise ``ValueError`` unless ``kind`` is one of :data:`KINDS`."""
    if kind not in KINDS:
        raise ValueError(f"unknown filter basis {kind!r}; choose one of {KINDS}")


def profile(kind: str) -> PiecewiseQuadratic:
    """The reconstruction profile ``φ`` of a basis kind (spacing units)."""
    check_kind(kind)
    return _RECON[kind]


def filter_profile(kind: str, dual: str = "moment") -> PiecewiseQuadratic:
    """The profile of the physical acquisition filter (the dual for bellq, φ for bspline)."""
    check_kind(kind)
    if kind == "bspline":
        return BSPLINE
    if dual not in BELLQ_DUALS:
        raise ValueError(f"unknown bellq dual {dual!r}; choose one of {tuple(BELLQ_DUALS)}")
    return BELLQ_DUALS[dual]


def gram_toeplitz(kind: str) -> np.ndarray:
    """First row of the (spacing-unit) Gram matrix ``∫ φ(x) φ(x − j) dx`` for ``j = 0, 1, …``.

    Parameters
    ----------
    kind : {"bellq", "bspline"}

    Returns
    -------
    numpy.ndarray
        ``[g_0, g_1, …]`` up to the last non-zero offset (bspline: 11/20, 13/60, 1/120;
        bellq: 23/30, 7/60), integrated exactly by Gauss-Legendre per piece.
    """
    p = profile(kind)
    width = p.right - p.left
    jmax = int(np.ceil(width)) - 1
    edges = np.arange(p.left, p.right + jmax + 1e-12, p.step / 2)
    mid, half = (edges[:-1] + edges[1:]) / 2, p.step / 4
    xs = (mid[:, None] + half * _GL_X[None, :]).ravel()
    ws = np.tile(half * _GL_W, mid.size)
    return np.array([np.sum(ws * p(xs) * p(xs - j)) for j in range(jmax + 1)])


def gram_matrix(kind: str, count: int) -> np.ndarray:
    """Gram matrix ``G_ij = (1/h) ∫ Φ_i Φ_j du`` of a finite grid of ``count`` filters (§6.4.2).

    Parameters
    ----------
    kind : {"bellq", "bspline"}
    count : int
        Number of filter positions along the axis.

    Returns
    -------
    numpy.ndarray, shape (count, count)
        Symmetric banded Toeplitz matrix (dimensionless).
    """
    row = gram_toeplitz(kind)
    idx = np.abs(np.arange(count)[:, None] - np.arange(count)[None, :])
    g = np.zeros((count, count))
    mask = idx < row.size
    g[mask] = row[idx[mask]]
    return g
