"""Grids of filter positions on S: 1D grids, their 2D tensor products, the printed films.

A :class:`FilterBasis1D` places the profiles of :mod:`profiles` at ``count`` centres
``u_m = offset + (m − (count − 1)/2)·h``; a :class:`FilterGrid` is the tensor product of two
(thesis eq. 6.2 in 2D, §6.4). The films are split into positive and negative exposures and
normalised (§6.4.1: :func:`split_filter`, :func:`combine_exposures`, :func:`film_scale`);
B-spline grids are zero-padded before the Gram inversion (:func:`pad_measurements`). The
spacing follows table 6.2 (:func:`make_grid`). Conventions and boundary handling:
``docs/light-source-math.md`` sections 1-3.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .profiles import (
    BELLQ,
    OVERLAP,
    SPACING_FRACTION,
    check_kind,
    filter_profile,
    gram_matrix,
    profile,
)

#: left edge of the first sampling cell, in spacings relative to the first centre (fig. 6.12)
_CELL_LEFT = {"bellq": -1.0, "bspline": -1.5}


def filter_spacing(kind: str, acquisition_width: float) -> float:
    """Filter spacing on S: 1/4 (bellq) resp. 1/3 (bspline) of the acquisition width (table 6.2).

    Parameters
    ----------
    kind : {"bellq", "bspline"}
    acquisition_width : float
        Width of the physical acquisition filter in mm (the dual's support for bellq, the
        basis' support for bspline).

    Returns
    -------
    float
        Spacing ``h`` in mm.
    """
    check_kind(kind)
    return float(acquisition_width) * SPACING_FRACTION[kind]


def filter_centres(count: int, spacing: float, offset: float = 0.0) -> np.ndarray:
    """Centres ``u_m = offset + (m − (count − 1)/2)·spacing`` of a 1D filter grid (mm)."""
    return offset + (np.arange(count) - (count - 1) / 2.0) * spacing


@dataclass(frozen=True)
class FilterBasis1D:
    """A finite 1D grid of filter positions with its reconstruction basis and dual.

    Parameters
    ----------
    kind : {"bellq", "bspline"}
        Basis type.
    spacing : float
        Filter spacing ``h`` in mm.
    count : int
        Number of filter positions.
    offset : float
        Position of the grid's centre on the axis (mm).
    dual : {"moment", "half_knot"}
        Which finite-support dual is printed on the film (bellq only; :mod:`profiles`).
    """

    kind: str
    spacing: float
    count: int
    offset: float = 0.0
    dual: str = "moment"
    _dual_matrix: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_kind(self.kind)
        if self.count < 1 or self.spacing <= 0:
            raise ValueError("a filter grid needs count >= 1 and spacing > 0")
        filter_profile(self.kind, self.dual)  # validates the dual's name
        if self.kind == "bspline":
            a = np.linalg.inv(gram_matrix("bspline", self.count))
        else:
            a = np.eye(self.count)
        object.__setattr__(self, "_dual_matrix", a)

    # geometry ---------------------------------------------------------------------------
    @property
    def centres(self) -> np.ndarray:
        """Filter centres in mm, shape (count,)."""
        return filter_centres(self.count, self.spacing, self.offset)

    @property
    def overlap(self) -> int:
        """Number of reconstruction functions that are non-zero at a point (2 or 3)."""
        return OVERLAP[self.kind]

    @property
    def reconstruction_width(self) -> float:
        """Support width of ``Φ_m`` in mm (2h resp. 3h; table 6.3 'basis Φ_i')."""
        return float((BELLQ.right - BELLQ.left) if self.kind == "bellq" else 3.0) * self.spacing

    @property
    def acquisition_width(self) -> float:
        """Support width of the physical filter in mm (4h resp. 3h; table 6.2)."""
        return self.spacing / SPACING_FRACTION[self.kind]

    @property
    def cell_left(self) -> float:
        """Left edge (mm) of the first sampling cell of width ``h`` (fig. 6.12)."""
        return float(self.centres[0] + _CELL_LEFT[self.kind] * self.spacing)

    @property
    def cell_count(self) -> int:
        """Number of cells of width h covering the union of the supports of all ``Φ_m``."""
        return self.count + self.overlap - 1

    @property
    def dual_matrix(self) -> np.ndarray:
        """Matrix ``a`` with ``Φ'_m = (1/h) Σ_j a_mj F_j``, ``F_j`` the physical filters.

        The identity for bellq (the filter is the dual); ``G⁻¹`` for bspline (§6.4.2).
        """
        return self._dual_matrix

    def padded(self, pad: int) -> FilterBasis1D:
        """The same grid extended by ``pad`` filter positions on each side (same centre)."""
        return FilterBasis1D(
            self.kind, self.spacing, self.count + 2 * int(pad), self.offset, self.dual
        )

    def support(self) -> tuple[float, float]:
        """Interval (mm) covered by the reconstruction functions."""
        c = self.centres
        r = 0.5 * self.reconstruction_width
        return float(c[0] - r), float(c[-1] + r)

    # evaluation --------------------------------------------------------------------------
    def _local(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        return (x[..., None] - self.centres) / self.spacing

    def phi(self, x: np.ndarray | float) -> np.ndarray:
        """Reconstruction functions ``Φ_m(x)`` (dimensionless), shape ``x.shape + (count,)``."""
        return profile(self.kind)(self._local(x))

    def phi_integral(self, lo: np.ndarray | float, hi: np.ndarray | float) -> np.ndarray:
        """``(1/h) ∫_lo^hi Φ_m(u) du`` for every m, shape ``broadcast(lo, hi).shape + (count,)``."""
        p = profile(self.kind)
        return p.integral(self._local(hi)) - p.integral(self._local(lo))

    def filter_transmittance(self, x: np.ndarray | float) -> np.ndarray:
        """Signed transmittance ``F_m(x)`` of the physical filters (before the ±split).

        bellq: ``Φ'_bellq((x − u_m)/h)``; bspline: ``Φ_b-spline((x − u_m)/h)``. Shape
        ``x.shape + (count,)``.
        """
        return filter_profile(self.kind, self.dual)(self._local(x))

    def dual_functions(self, x: np.ndarray | float) -> np.ndarray:
        """Dual functions ``Φ'_m(x)`` in 1/mm, with ``∫ Φ'_m Φ_j dx = δ_mj`` (eq. 6.2).

        Shape ``x.shape + (count,)``.
        """
        f = self.filter_transmittance(x)
        if self.kind == "bspline":
            f = f @ self._dual_matrix.T
        return f / self.spacing

    def overlapping(self, x: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """The ``k = overlap`` reconstruction functions that can be non-zero at ``x``.

        Parameters
        ----------
        x : array_like
            Positions in mm.

        Returns
        -------
        index : numpy.ndarray of intp, shape ``x.shape + (k,)``
            Filter indices, clipped into ``[0, count)`` so that they can be used for gathers.
        value : numpy.ndarray, shape ``x.shape + (k,)``
            ``Φ_index(x)``; 0 where the true index lies outside the grid.
        """
        x = np.asarray(x, dtype=np.float64)
        k = self.overlap
        cell = np.floor((x - self.cell_left) / self.spacing).astype(np.intp)
        idx = cell[..., None] - (k - 1) + np.arange(k)
        loc = (x[..., None] - (self.centres[0] + idx * self.spacing)) / self.spacing
        val = profile(self.kind)(loc)
        valid = (idx >= 0) & (idx < self.count)
        return np.clip(idx, 0, self.count - 1), np.where(valid, val, 0.0)


@dataclass(frozen=True)
class FilterGrid:
    """The 2D grid of filter positions on S: a tensor product of two :class:`FilterBasis1D`.

    Parameters
    ----------
    u : FilterBasis1D
        Basis along the first axis of S (x).
    v : FilterBasis1D
        Basis along the second axis of S (y); same kind as ``u``.
    """

    u: FilterBasis1D
    v: FilterBasis1D

    def __post_init__(self) -> None:
        if self.u.kind != self.v.kind:
            raise ValueError("both axes of a filter grid must use the same basis kind")

    @property
    def kind(self) -> str:
        """Basis kind, ``"bellq"`` or ``"bspline"``."""
        return self.u.kind

    @property
    def shape(self) -> tuple[int, int]:
        """Number of views ``(nu, nv)``."""
        return (self.u.count, self.v.count)

    @property
    def cell_area(self) -> float:
        """Area of a filter cell ``h_u·h_v`` in mm² (= ∫∫ Φ_mn du dv)."""
        return self.u.spacing * self.v.spacing

    def centres(self) -> np.ndarray:
        """Filter centres, shape (nu, nv, 2), mm."""
        uu, vv = np.meshgrid(self.u.centres, self.v.centres, indexing="ij")
        return np.stack([uu, vv], axis=-1)

    def phi(self, u: np.ndarray | float, v: np.ndarray | float) -> np.ndarray:
        """``Φ_mn(u, v) = Φ_m(u)·Φ_n(v)``, shape ``broadcast(u, v).shape + (nu, nv)``."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        return self.u.phi(u)[..., :, None] * self.v.phi(v)[..., None, :]

    def padded(self, pad: int) -> FilterGrid:
        """The grid extended by ``pad`` positions on every side (:data:`BSPLINE_PAD`)."""
        return FilterGrid(self.u.padded(pad), self.v.padded(pad))

    def dual_functions(self, u: np.ndarray | float, v: np.ndarray | float) -> np.ndarray:
        """Dual ``Φ'_mn(u, v)`` in 1/mm², shape ``broadcast(u, v).shape + (nu, nv)``."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        return self.u.dual_functions(u)[..., :, None] * self.v.dual_functions(v)[..., None, :]

    def filter_transmittance(self, u: np.ndarray | float, v: np.ndarray | float) -> np.ndarray:
        """Signed physical filters ``F_mn(u, v) = F_m(u) F_n(v)``, shape ``… + (nu, nv)``."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        fu = self.u.filter_transmittance(u)
        fv = self.v.filter_transmittance(v)
        return fu[..., :, None] * fv[..., None, :]

    def apply_dual(self, raw: np.ndarray) -> np.ndarray:
        """Turn images measured through the physical filters into dual-filtered images (§6.4).

        With ``Ê_ij = ∫ F_ij L cos²θ/R² du dv`` (W/m²) measured through the dimensionless
        filters ``F_ij`` (the combined ± exposures for bellq), the dual of eq. 6.2 is
        ``Φ'_mn = (1/(h_u h_v)) Σ_ij a_mi b_nj F_ij`` (``a``, ``b`` the per-axis
        :attr:`FilterBasis1D.dual_matrix`: identity for bellq, inverse Gram for bspline), so the
        thesis' ``E_mn`` of eq. 6.3 is ``D_mn/(h_u h_v)`` with ``D_mn = Σ_ij a_mi b_nj Ê_ij``.
        This function returns ``D_mn`` (W/m², the units of a measured image); the
        reconstruction divides by the cell area (:mod:`reconstruction`, eq. 6.6).

        Parameters
        ----------
        raw : numpy.ndarray, shape (nu, nv, …)
            Irradiance images measured through the physical filters.

        Returns
        -------
        numpy.ndarray, same shape
        """
        raw = np.asarray(raw, dtype=np.float64)
        if self.kind == "bellq":
            return raw.copy()
        out = np.tensordot(self.u.dual_matrix, raw, axes=([1], [0]))
        out = np.tensordot(self.v.dual_matrix, out, axes=([1], [1]))
        return np.swapaxes(out, 0, 1)

    def film_images(self, resolution: int = 256) -> dict[str, np.ndarray | float]:
        """Images of one printed filter (centred), split into exposures (§6.4.1, fig. 6.4, 6.6).

        Parameters
        ----------
        resolution : int
            Pixels per side across the acquisition filter's support.

        Returns
        -------
        dict
            ``"positive"`` and ``"negative"`` (each in [0, 1], shape (resolution, resolution)),
            ``"scale"`` (the factor to multiply the normalised transmittance by, i.e. the
            maximum |F|; §6.4.1 "rescale … and correct for it in software"), ``"extent_mm"``
            (the half-width of the image). For bspline ``"negative"`` is all zero.
        """
        half = 0.5 * self.u.acquisition_width, 0.5 * self.v.acquisition_width
        xs = (np.arange(resolution) + 0.5) / resolution * 2 - 1
        fu = filter_profile(self.kind, self.u.dual)(xs * half[0] / self.u.spacing)
        fv = filter_profile(self.kind, self.v.dual)(xs * half[1] / self.v.spacing)
        f = fu[:, None] * fv[None, :]
        pos, neg = split_filter(f)
        scale = float(max(np.max(pos), np.max(neg)))
        return {
            "positive": pos / scale,
            "negative": neg / scale,
            "scale": scale,
            "extent_mm": half,
        }


def split_filter(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split a signed filter into its positive and negative exposures (§6.4.1).

    Parameters
    ----------
    values : array_like
        Signed transmittance ``Φ'``.

    Returns
    -------
    positive, negative : numpy.ndarray
        ``Φ'^(+) = max(Φ', 0)`` and ``Φ'^(−) = max(−Φ', 0)``; ``Φ' = Φ'^(+) − Φ'^(−)``.
    """
    values = np.asarray(values, dtype=np.float64)
    return np.maximum(values, 0.0), np.maximum(-values, 0.0)


def combine_exposures(positive: np.ndarray, negative: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Images through the signed filter from the two exposures: ``scale·(E⁺ − E⁻)`` (§6.4.1).

    Parameters
    ----------
    positive, negative : numpy.ndarray
        Images measured through the normalised positive and negative films.
    scale : float
        The normalisation factor of :meth:`FilterGrid.film_images` (``"scale"``).

    Returns
    -------
    numpy.ndarray
    """
    return float(scale) * (np.asarray(positive, float) - np.asarray(negative, float))


def pad_measurements(raw: np.ndarray, pad: int) -> np.ndarray:
    """Zero-pad a stack of images (nu, nv, …) by ``pad`` filter positions on every side.

    The padded positions stand for filters through which no light reaches M
    (``docs/light-source-math.md`` §3.2, "Boundary handling").
    """
    raw = np.asarray(raw, dtype=np.float64)
    pad = int(pad)
    if pad <= 0:
        return raw
    widths = [(pad, pad), (pad, pad)] + [(0, 0)] * (raw.ndim - 2)
    return np.pad(raw, widths)


def make_grid(
    kind: str,
    acquisition_width: float,
    views: tuple[int, int],
    offset: tuple[float, float] = (0.0, 0.0),
    dual: str = "moment",
) -> FilterGrid:
    """A filter grid with the thesis' spacing (table 6.2) for a number of views (table 6.3).

    Parameters
    ----------
    kind : {"bellq", "bspline"}
    acquisition_width : float
        Width of the acquisition filter in mm (e.g. 30 for the bike light, 49 for the car
        headlight).
    views : (int, int)
        Filter positions along u and v (e.g. (5, 5) … (13, 9)).
    offset : (float, float)
        Centre of the grid on S, mm.
    dual : {"moment", "half_knot"}
        The bellq dual printed on the film (ignored for bspline).

    Returns
    -------
    FilterGrid
    """
    h = filter_spacing(kind, acquisition_width)
    return FilterGrid(
        FilterBasis1D(kind, h, int(views[0]), float(offset[0]), dual),
        FilterBasis1D(kind, h, int(views[1]), float(offset[1]), dual),
    )


def film_scale(grid: FilterGrid) -> float:
    """Exact normalisation of the printed films (§6.4.1): ``max |F_mn|`` (1 for bspline).

    bellq: ``φ'(0)²`` (1.968 for the "moment" dual). :meth:`FilterGrid.film_images` samples the
    same maximum at pixel centres and may be slightly lower; use this value with
    :func:`combine_exposures` on the arrays of :func:`photon_pass.photon_pass`.
    """
    if grid.kind == "bspline":
        return 1.0
    xs = np.linspace(-2, 2, 8001)
    mu = float(np.max(np.abs(filter_profile("bellq", grid.u.dual)(xs))))
    mv = float(np.max(np.abs(filter_profile("bellq", grid.v.dual)(xs))))
    return mu * mv
