"""Reconstruction of the light field from filtered irradiance images (thesis §6.3, eq. 6.3-6.7).

:class:`MeasurementPlane` is M, :class:`LightField` the reconstruction ``L̃`` from the images
``D_mn`` (exact, eq. 6.6, or shift-invariant, eq. 6.7) with its radiance along rays, its power
(eq. 6.9) and its irradiance on planes through exact 1D kernels (:func:`axis_kernel`);
:func:`geometric_relative_error` is fig. 6.3's ``E_r``. Frame, units, the filter on M
(``interp="box"``/``"bilinear"``) and the measured accuracy: ``docs/light-source-math.md``
sections 1 and 4-6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...units import MM2_TO_M2
from .bases import FilterBasis1D, FilterGrid, pad_measurements
from .profiles import BSPLINE_PAD, profile

MODELS = ("exact", "shift_invariant")
INTERPS = ("bilinear", "box")


@dataclass(frozen=True)
class MeasurementPlane:
    """The measurement plane M: a pixel grid at distance ``d`` from S.

    Parameters
    ----------
    distance : float
        ``d`` in mm (table 6.2: 55 mm for setup A, 750 mm for setup B).
    extent : (float, float, float, float)
        ``(s_min, s_max, t_min, t_max)`` in mm.
    shape : (int, int)
        Pixels ``(n_s, n_t)``; the thesis downsamples to 300 × 300 (§6.7.1).
    """

    distance: float
    extent: tuple[float, float, float, float]
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        s0, s1, t0, t1 = self.extent
        if not (self.distance > 0 and s1 > s0 and t1 > t0 and min(self.shape) >= 1):
            raise ValueError("measurement plane needs d > 0, a non-empty extent and shape >= 1")

    @classmethod
    def centred(
        cls, distance: float, size: tuple[float, float], shape: tuple[int, int]
    ) -> MeasurementPlane:
        """A plane of ``size = (width_s, width_t)`` mm centred on the axis."""
        w, h = float(size[0]), float(size[1])
        return cls(float(distance), (-w / 2, w / 2, -h / 2, h / 2), (int(shape[0]), int(shape[1])))

    @property
    def pixel_size(self) -> tuple[float, float]:
        """Pixel pitch ``(Δs, Δt)`` in mm."""
        s0, s1, t0, t1 = self.extent
        return (s1 - s0) / self.shape[0], (t1 - t0) / self.shape[1]

    @property
    def pixel_area_m2(self) -> float:
        """Pixel area in m²."""
        ds, dt = self.pixel_size
        return ds * dt * MM2_TO_M2

    @property
    def s_edges(self) -> np.ndarray:
        """Pixel edges along s, shape (n_s + 1,)."""
        return np.linspace(self.extent[0], self.extent[1], self.shape[0] + 1)

    @property
    def t_edges(self) -> np.ndarray:
        """Pixel edges along t, shape (n_t + 1,)."""
        return np.linspace(self.extent[2], self.extent[3], self.shape[1] + 1)

    @property
    def s_centres(self) -> np.ndarray:
        """Pixel centres along s."""
        e = self.s_edges
        return 0.5 * (e[:-1] + e[1:])

    @property
    def t_centres(self) -> np.ndarray:
        """Pixel centres along t."""
        e = self.t_edges
        return 0.5 * (e[:-1] + e[1:])

    def shifted(self, ds: float, dt: float) -> MeasurementPlane:
        """The same pixel grid moved by ``(ds, dt)`` mm in its plane (Setup A's sensor, §6.5.1)."""
        s0, s1, t0, t1 = self.extent
        return MeasurementPlane(
            self.distance, (s0 + ds, s1 + ds, t0 + dt, t1 + dt), (self.shape[0], self.shape[1])
        )

    def pixel_index(
        self, s: np.ndarray, t: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel indices of points on M (clipped) and a mask of the points inside the extent."""
        s0, s1, t0, t1 = self.extent
        ds, dt = self.pixel_size
        fi = np.floor((np.asarray(s, float) - s0) / ds)
        fj = np.floor((np.asarray(t, float) - t0) / dt)
        inside = (fi >= 0) & (fi < self.shape[0]) & (fj >= 0) & (fj < self.shape[1])
        i = np.clip(fi, 0, self.shape[0] - 1).astype(np.intp)
        j = np.clip(fj, 0, self.shape[1] - 1).astype(np.intp)
        return i, j, inside


def geometric_term(
    u: np.ndarray, v: np.ndarray, s: np.ndarray, t: np.ndarray, distance: float
) -> np.ndarray:
    """``g = cos²θ/R²`` between ``(u, v)`` on S and ``(s, t)`` on M (eq. 6.3), in 1/mm².

    Parameters
    ----------
    u, v, s, t : array_like
        Coordinates in mm (broadcast together).
    distance : float
        ``d`` in mm.

    Returns
    -------
    numpy.ndarray
        ``d²/R⁴``.
    """
    r2 = (np.asarray(s) - u) ** 2 + (np.asarray(t) - v) ** 2 + distance**2
    return distance**2 / (r2 * r2)


def axis_kernel(
    basis: FilterBasis1D,
    edges: np.ndarray,
    x: np.ndarray,
    alpha: float,
    beta: float,
    interp: str = "bilinear",
    offsets: np.ndarray | None = None,
) -> np.ndarray:
    """Exact 1D projection kernel of the filters onto a pixel row of M.

    ``K[m, i, k] = (1/h) ∫ Φ_m(u) · B_k(α·x_i + β·u) du``, the weight of pixel ``k`` of image
    ``m`` for target coordinate ``x_i`` when the ray through ``u`` on S meets M at
    ``α·x_i + β·u``; ``B_k`` is the pixel's reconstruction function on M: the box of the pixel
    (``interp="box"``) or the hat between the neighbouring pixel centres (``"bilinear"``, zero
    beyond the outermost centres' half pixel). Because ``hat = box ∗ box/p``, the bilinear
    kernel is the box kernel averaged over one pixel, computed exactly from the second
    antiderivative of ``Φ``. Planes parallel to S use ``α = d/z``, ``β = 1 − d/z``; the far field
    ``α = d`` (x = tangent of the direction), ``β = 1``.

    Parameters
    ----------
    basis : FilterBasis1D
    edges : numpy.ndarray, shape (n_pix + 1,)
        Increasing, equally spaced pixel edges on M (mm).
    x : numpy.ndarray, shape (n_x,)
        Target coordinates.
    alpha, beta : float
    interp : {"bilinear", "box"}
    offsets : numpy.ndarray, shape (count,), optional
        Where filter ``m``'s pixel row lies: ``edges + offsets[m]`` (Setup A, whose sensor
        moves with the filter, :attr:`LightField.sensor_offsets`); default: all at ``edges``.

    Returns
    -------
    numpy.ndarray, shape (count, n_x, n_pix)
    """
    if interp not in INTERPS:
        raise ValueError(f"interp must be one of {INTERPS}")
    x = np.asarray(x, dtype=np.float64)
    edges = np.asarray(edges, dtype=np.float64)
    pitch = (edges[-1] - edges[0]) / (edges.size - 1)
    off = np.zeros(basis.count) if offsets is None else np.asarray(offsets, dtype=np.float64)
    if abs(beta) < 1e-12:
        # s = α·x whatever u: the rows of the filters differ only by their offsets
        s = alpha * x[None, :, None] - off[:, None, None]  # (count, n_x, 1)
        if interp == "box":
            w = ((s >= edges[None, None, :-1]) & (s < edges[None, None, 1:])).astype(float)
        else:
            centres = 0.5 * (edges[:-1] + edges[1:])
            w = np.maximum(1.0 - np.abs(s - centres[None, None, :]) / pitch, 0.0)
        # ∫ Φ_m du / h = 1 for every filter
        return w
    p = profile(basis.kind)
    # u of each pixel edge of filter m's row: (count, n_x, n_pix + 1)
    ub = (edges[None, None, :] + off[:, None, None] - alpha * x[None, :, None]) / beta
    loc = (ub - basis.centres[:, None, None]) / basis.spacing
    if interp == "box":
        cum = p.integral(loc)  # (count, n_x, n_pix + 1)
    else:
        c = pitch / (beta * basis.spacing)
        cum = (p.integral2(loc + c / 2) - p.integral2(loc - c / 2)) / c
    k = cum[:, :, 1:] - cum[:, :, :-1]
    return k if beta > 0 else -k


def _contract(images: np.ndarray, ku: np.ndarray, kv: np.ndarray) -> np.ndarray:
    """``Σ_mn Ku[m] D_mn Kv[n]ᵀ`` for images (nu, nv, ns, nt, C) → (n_x, n_y, C)."""
    s = np.tensordot(ku, images, axes=([0, 2], [0, 2]))  # (n_x, nv, nt, C)
    out = np.tensordot(s, kv, axes=([1, 2], [0, 2]))  # (n_x, C, n_y)
    return np.moveaxis(out, 1, 2)


@dataclass
class LightField:
    """The reconstructed light field ``L̃`` of a luminaire (eq. 6.6, 6.7).

    Parameters
    ----------
    grid : FilterGrid
        Filter positions and bases on S.
    plane : MeasurementPlane
        The measurement plane M.
    images : numpy.ndarray, shape (nu, nv, n_s, n_t) or (nu, nv, n_s, n_t, C)
        Dual-filtered images ``D_mn`` in W/m² (module docstring).
    sensor_follows_filter : bool
        ``False`` (Setup B): every view was recorded on the one plane M. ``True`` (Setup A,
        §6.5.1: the camera, filter and sensor together, moves to each grid vertex): view
        ``(m, n)`` was recorded on M shifted by the filter centre ``(u_m, v_n)``
        (:meth:`view_plane`); ``plane`` is then the sensor of a camera centred on the axis.
    """

    grid: FilterGrid
    plane: MeasurementPlane
    images: np.ndarray
    sensor_follows_filter: bool = False

    def __post_init__(self) -> None:
        self.images = np.asarray(self.images, dtype=np.float64)
        want = (*self.grid.shape, *self.plane.shape)
        if self.images.shape[:4] != want or self.images.ndim > 5:
            raise ValueError(f"images must have shape {want} (+ one channel axis)")

    @classmethod
    def from_measurements(
        cls,
        grid: FilterGrid,
        plane: MeasurementPlane,
        raw: np.ndarray,
        pad: int | None = None,
        sensor_follows_filter: bool = False,
    ) -> LightField:
        """Build from images measured through the physical filters (applies the dual, §6.4).

        Parameters
        ----------
        grid : FilterGrid
            The measured grid.
        plane : MeasurementPlane
        raw : numpy.ndarray, shape (nu, nv, n_s, n_t[, C])
            Images through the physical filters (bellq: combined ± exposures).
        pad : int, optional
            Zero-padding of the grid before the dual is applied (bspline boundary handling,
            :mod:`bases`); default :data:`bases.BSPLINE_PAD` for bspline, 0 for bellq (its dual
            is local, padding changes nothing). The light field's grid is the padded grid.
        sensor_follows_filter : bool
            Setup A: each view on its own sensor, centred behind its filter (class doc).

        Returns
        -------
        LightField
        """
        if pad is None:
            pad = BSPLINE_PAD if grid.kind == "bspline" else 0
        if pad:
            grid, raw = grid.padded(pad), pad_measurements(raw, pad)
        return cls(grid, plane, grid.apply_dual(raw), bool(sensor_follows_filter))

    # -------------------------------------------------------------------------------------
    @property
    def channel_shape(self) -> tuple[int, ...]:
        """Shape of the trailing channel axis, ``()`` for monochrome data."""
        return self.images.shape[4:]

    def _images5(self) -> np.ndarray:
        return self.images.reshape(*self.images.shape[:4], -1)

    def _finish(self, a: np.ndarray) -> np.ndarray:
        """Reshape a result with a trailing C axis back to the channel shape."""
        return a.reshape(a.shape[:-1] + self.channel_shape)

    @property
    def distance(self) -> float:
        """``d`` in mm."""
        return self.plane.distance

    @property
    def sensor_offsets(self) -> tuple[np.ndarray, np.ndarray]:
        """Shift ``(Δs_m, Δt_n)`` in mm of each view's M from :attr:`plane`, shapes (nu,), (nv,):
        the filter centres when the sensor follows the filter (Setup A), else zeros."""
        g = self.grid
        if self.sensor_follows_filter:
            return np.asarray(g.u.centres, float), np.asarray(g.v.centres, float)
        return np.zeros(g.u.count), np.zeros(g.v.count)

    def view_plane(self, m: int, n: int) -> MeasurementPlane:
        """The measurement plane of view ``(m, n)``: :attr:`plane`, moved with the sensor."""
        du, dv = self.sensor_offsets
        if not self.sensor_follows_filter:
            return self.plane
        return self.plane.shifted(float(du[m]), float(dv[n]))

    def total_power(self) -> np.ndarray | float:
        """Total emitted power in W: ``∫ L̃ cos²θ/R² du dv ds dt`` (eq. 6.9) = ``Σ D·A_pixel``."""
        p = self._images5().sum(axis=(0, 1, 2, 3)) * self.plane.pixel_area_m2
        return self._finish(p) if self.channel_shape else float(p[0])

    def shift_invariant_images(self) -> np.ndarray:
        """``D'_mn = D_mn/g(u_m, v_n, s, t)`` (§6.3.3), in W/m²·mm², shape of :attr:`images`."""
        d = self.distance
        cu, cv = self.grid.u.centres, self.grid.v.centres
        ou, ov = self.sensor_offsets
        ds = self.plane.s_centres[None, :] + (ou - cu)[:, None]  # (nu, ns)
        dt = self.plane.t_centres[None, :] + (ov - cv)[:, None]  # (nv, nt)
        r2 = ds[:, None, :, None] ** 2 + dt[None, :, None, :] ** 2 + d * d
        inv_g = r2 * r2 / (d * d)
        return self.images * inv_g.reshape(inv_g.shape + (1,) * len(self.channel_shape))

    # radiance ----------------------------------------------------------------------------
    def _pixel_values(
        self,
        images5: np.ndarray,
        m: np.ndarray,
        n: np.ndarray,
        s: np.ndarray,
        t: np.ndarray,
        interp: str,
    ) -> np.ndarray:
        """``D_mn(s, t)`` for index arrays m, n and points s, t (all same shape) → (…, C)."""
        pl = self.plane
        if self.sensor_follows_filter:  # into the coordinates of view (m, n)'s own sensor
            ou, ov = self.sensor_offsets
            s, t = s - ou[m], t - ov[n]
        if interp == "box":
            i, j, inside = pl.pixel_index(s, t)
            return images5[m, n, i, j] * inside[..., None]
        if interp != "bilinear":
            raise ValueError(f"interp must be one of {INTERPS}")
        s0, s1, t0, t1 = pl.extent
        ds, dt = pl.pixel_size
        ns, nt = pl.shape
        fs = (s - s0) / ds - 0.5
        ft = (t - t0) / dt - 0.5
        i0 = np.floor(fs).astype(np.intp)
        j0 = np.floor(ft).astype(np.intp)
        a = (fs - i0)[..., None]
        b = (ft - j0)[..., None]
        val = 0.0
        for di, wi in ((0, 1 - a), (1, a)):
            for dj, wj in ((0, 1 - b), (1, b)):
                ii, jj = i0 + di, j0 + dj
                ok = ((ii >= 0) & (ii < ns) & (jj >= 0) & (jj < nt))[..., None]
                v = images5[m, n, np.clip(ii, 0, ns - 1), np.clip(jj, 0, nt - 1)]
                val = val + np.where(ok, wi * wj * v, 0.0)
        return val

    def radiance(
        self,
        u: np.ndarray,
        v: np.ndarray,
        s: np.ndarray,
        t: np.ndarray,
        model: str = "exact",
        interp: str = "bilinear",
    ) -> np.ndarray:
        """Reconstructed radiance ``L̃(u, v, s, t)`` in W/(m²·sr) (eq. 6.6 or 6.7).

        Parameters
        ----------
        u, v : array_like
            Ray intersection with S (mm).
        s, t : array_like
            Ray intersection with M (mm); broadcast with ``u, v``.
        model : {"exact", "shift_invariant"}
            Eq. 6.6 (geometric term per ray) or eq. 6.7 (per filter centre).
        interp : {"bilinear", "box"}
            Reconstruction filter on M (module docstring).

        Returns
        -------
        numpy.ndarray
            Shape ``broadcast.shape + channel_shape``; 0 for rays outside the measured window.
        """
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}")
        u, v, s, t = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (u, v, s, t)))
        shape = u.shape
        u, v, s, t = (a.ravel() for a in (u, v, s, t))
        g = self.grid
        iu, wu = g.u.overlapping(u)
        iv, wv = g.v.overlapping(v)
        d = self.distance
        if model == "exact":
            imgs = self._images5()
        else:
            imgs = self.shift_invariant_images().reshape(self._images5().shape)
        out = np.zeros((u.size, imgs.shape[-1]))
        for a in range(iu.shape[1]):
            for b in range(iv.shape[1]):
                w = wu[:, a] * wv[:, b]
                out += w[:, None] * self._pixel_values(imgs, iu[:, a], iv[:, b], s, t, interp)
        out /= g.cell_area
        if model == "exact":
            out /= geometric_term(u, v, s, t, d)[:, None]
        return self._finish(out.reshape(*shape, -1))

    def radiance_rays(
        self,
        origins: np.ndarray,
        directions: np.ndarray,
        model: str = "exact",
        interp: str = "bilinear",
    ) -> np.ndarray:
        """Radiance along rays given by origins and directions in the light-field frame.

        Parameters
        ----------
        origins, directions : numpy.ndarray, shape (..., 3)
            Any point of the ray and its direction (need not be unit length). Rays with a
            non-positive z component do not cross S → M and get 0.
        model, interp : str
            As in :meth:`radiance`.

        Returns
        -------
        numpy.ndarray, shape ``(...,) + channel_shape``
        """
        o = np.asarray(origins, dtype=np.float64)
        w = np.asarray(directions, dtype=np.float64)
        wz = w[..., 2]
        ok = wz > 1e-12
        wz = np.where(ok, wz, 1.0)
        k0 = -o[..., 2] / wz
        k1 = (self.distance - o[..., 2]) / wz
        u = o[..., 0] + k0 * w[..., 0]
        v = o[..., 1] + k0 * w[..., 1]
        s = o[..., 0] + k1 * w[..., 0]
        t = o[..., 1] + k1 * w[..., 1]
        val = self.radiance(u, v, s, t, model, interp)
        mask = ok.reshape(ok.shape + (1,) * len(self.channel_shape))
        return np.where(mask, val, 0.0)

    # irradiance --------------------------------------------------------------------------
    def irradiance_parallel(
        self, z: float, x: np.ndarray, y: np.ndarray, interp: str = "bilinear"
    ) -> np.ndarray:
        """Irradiance (W/m²) on the plane at distance ``z`` from S facing the light (exact model).

        Exact for the reconstructed light field (module docstring): no quadrature, for both
        reconstruction filters on M. ``x``, ``y`` are the grid coordinates (mm) of the targets.

        Parameters
        ----------
        z : float
            Plane position (mm, > 0; z = d is M itself).
        x, y : numpy.ndarray
            1D coordinates; the result is on the grid ``x × y``.
        interp : {"bilinear", "box"}
            Reconstruction filter on M.

        Returns
        -------
        numpy.ndarray, shape ``(len(x), len(y)) + channel_shape``
        """
        if z <= 0:
            raise ValueError("the receiving plane must lie in front of S (z > 0)")
        d = self.distance
        a = d / z
        ou, ov = self.sensor_offsets
        x, y = np.asarray(x, float), np.asarray(y, float)
        ku = axis_kernel(self.grid.u, self.plane.s_edges, x, a, 1 - a, interp, ou)
        kv = axis_kernel(self.grid.v, self.plane.t_edges, y, a, 1 - a, interp, ov)
        return self._finish(a * a * _contract(self._images5(), ku, kv))

    def quadrature_nodes(self, per_half_cell: int = 2) -> tuple[np.ndarray, ...]:
        """Gauss-Legendre nodes and weights on S covering the supports of all ``Φ_mn``.

        Each filter cell of width h is split at its midpoint (where ``Φ_bellq`` has a knot)
        and gets ``per_half_cell`` nodes per half. Returns ``(u, wu, v, wv)`` (mm, mm).
        """
        gx, gw = np.polynomial.legendre.leggauss(per_half_cell)
        out = []
        for b in (self.grid.u, self.grid.v):
            half = b.spacing / 2
            lo = b.cell_left + half * np.arange(2 * b.cell_count)
            mid = lo + half / 2
            out.append((mid[:, None] + (half / 2) * gx[None, :]).ravel())
            out.append(np.tile((half / 2) * gw, lo.size))
        return tuple(out)

    def irradiance_at_points(
        self,
        points: np.ndarray,
        normals: np.ndarray | None = None,
        model: str = "exact",
        interp: str = "bilinear",
        per_half_cell: int = 3,
        chunk: int = 256,
    ) -> np.ndarray:
        """Irradiance (W/m²) at arbitrary points by quadrature over S (any plane or surface).

        ``E(p) = ∫_S L̃(u, v, s, t) cos θ_S cos θ_p / R² du dv`` with ``(s, t)`` where the ray
        from ``(u, v, 0)`` to ``p`` crosses M. Gauss-Legendre nodes from
        :meth:`quadrature_nodes`; the integrand has kinks (bilinear) or steps (box) where rays
        cross pixel boundaries of M, so the error falls slowly with the number of nodes — use
        :meth:`irradiance_parallel` for exact values on planes parallel to S. Cost:
        ``n_points × n_nodes × overlap²`` gathers, ``n_nodes = (2·q·cells_u)·(2·q·cells_v)``.

        Parameters
        ----------
        points : numpy.ndarray, shape (n, 3)
            Receiver points (z > 0).
        normals : numpy.ndarray, shape (n, 3) or (3,), optional
            Receiver normals; the cosine is taken in absolute value. Default: facing −z.
        model, interp : str
            As in :meth:`radiance`.
        per_half_cell : int
            Gauss nodes per half filter cell per axis.
        chunk : int
            Points processed at a time (memory ≈ chunk × n_nodes × 8 bytes × a few).

        Returns
        -------
        numpy.ndarray, shape ``(n,) + channel_shape``
        """
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        nrm = np.array([0.0, 0.0, -1.0]) if normals is None else np.asarray(normals, float)
        nrm = np.broadcast_to(nrm, p.shape)
        nrm = nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
        un, uw, vn, vw = self.quadrature_nodes(per_half_cell)
        uu, vv = np.meshgrid(un, vn, indexing="ij")
        ww = np.outer(uw, vw).ravel()
        uu, vv = uu.ravel(), vv.ravel()
        d = self.distance
        res = []
        for c0 in range(0, p.shape[0], chunk):
            pc, nc = p[c0 : c0 + chunk], nrm[c0 : c0 + chunk]
            dx = pc[:, None, 0] - uu[None, :]
            dy = pc[:, None, 1] - vv[None, :]
            dz = np.broadcast_to(pc[:, None, 2], dx.shape)
            r2 = dx * dx + dy * dy + dz * dz
            k = d / dz
            s = uu[None, :] + dx * k
            t = vv[None, :] + dy * k
            lval = self.radiance(
                np.broadcast_to(uu, dx.shape), np.broadcast_to(vv, dx.shape), s, t, model, interp
            )
            cos_p = np.abs(dx * nc[:, None, 0] + dy * nc[:, None, 1] + dz * nc[:, None, 2])
            geo = (dz * cos_p / (r2 * r2)) * ww[None, :]  # cosθ_S cosθ_p / R² · weights
            geo = geo.reshape(geo.shape + (1,) * len(self.channel_shape))
            res.append(np.sum(lval * geo, axis=1))
        return np.concatenate(res, axis=0)


# ---------------------------------------------------------------------------------------------
# storage
# ---------------------------------------------------------------------------------------------


def save_light_field(path: str | Path, lf: LightField) -> Path:
    """Write a light field to an ``.npz`` (arrays and numbers only, no pickles)."""
    path = Path(path)
    g, pl = lf.grid, lf.plane
    np.savez_compressed(
        path,
        kind=np.array(g.kind),
        dual=np.array(g.u.dual),
        spacing=np.array([g.u.spacing, g.v.spacing]),
        views=np.array(g.shape),
        offset=np.array([g.u.offset, g.v.offset]),
        distance=np.array(pl.distance),
        extent=np.array(pl.extent),
        sensor_follows_filter=np.array(lf.sensor_follows_filter),
        images=lf.images,
    )
    return path


def load_light_field(path: str | Path) -> LightField:
    """Read a light field written by :func:`save_light_field`."""
    with np.load(path, allow_pickle=False) as z:
        kind, dual = str(z["kind"]), str(z["dual"])
        h = z["spacing"]
        views = z["views"]
        off = z["offset"]
        grid = FilterGrid(
            FilterBasis1D(kind, float(h[0]), int(views[0]), float(off[0]), dual),
            FilterBasis1D(kind, float(h[1]), int(views[1]), float(off[1]), dual),
        )
        images = z["images"]
        plane = MeasurementPlane(
            float(z["distance"]), tuple(float(e) for e in z["extent"]), images.shape[2:4]
        )
        # files written before Setup A's moving sensor have one plane M for all views
        follows = bool(z["sensor_follows_filter"]) if "sensor_follows_filter" in z.files else False
    return LightField(grid, plane, images, follows)


# ---------------------------------------------------------------------------------------------
# error of the shift-invariant approximation (fig. 6.3)
# ---------------------------------------------------------------------------------------------


def geometric_relative_error(
    theta0: np.ndarray | float,
    width_over_distance: float,
    azimuth: float = 0.0,
    support: str = "square",
) -> np.ndarray:
    """Relative error ``E_r(θ₀)`` of the constant geometric term (§6.3.3, fig. 6.3).

    ``E_r = (max_F cos⁴θ − min_F cos⁴θ) / cos⁴θ₀`` over the support ``F`` of ``Φ_ij`` (a
    square of side ``w`` centred on the filter, or the interval ``[−w/2, w/2]`` for
    ``support="interval"``), seen from the point of M at angle ``θ₀`` from the support's centre;
    distance 1 between the planes. ``cos⁴θ = (1 + ρ²)⁻²`` decreases with the distance ``ρ``
    of the point of S from the foot of the perpendicular, so the extremes are at the nearest
    point and the farthest corner: closed form, no search. To first order
    ``E_r ≈ 2 (w/d) sin 2θ₀``, largest at 45° (4.0 % at ``w/d = 0.02``; the thesis' "below 4 %"
    holds over setup B's field of view, ``θ₀ ≤ atan(600/750) = 38.7°``).

    Parameters
    ----------
    theta0 : array_like
        Angles in radians.
    width_over_distance : float
        ``s = w/d`` (reconstruction filter width over the distance S-M).
    azimuth : float
        Direction of the offset in the plane (radians); 0 is along an edge of the square.
    support : {"square", "interval"}

    Returns
    -------
    numpy.ndarray
        ``E_r`` (dimensionless), shape of ``theta0``.
    """
    th = np.asarray(theta0, dtype=np.float64)
    half = 0.5 * float(width_over_distance)
    r = np.tan(th)
    fx, fy = r * math.cos(azimuth), r * math.sin(azimuth)
    if support == "interval":
        fy = np.zeros_like(fx)
        near = np.maximum(np.abs(fx) - half, 0.0) ** 2
        far = (np.abs(fx) + half) ** 2
    elif support == "square":
        near = np.maximum(np.abs(fx) - half, 0.0) ** 2 + np.maximum(np.abs(fy) - half, 0.0) ** 2
        far = (np.abs(fx) + half) ** 2 + (np.abs(fy) + half) ** 2
    else:
        raise ValueError("support must be 'square' or 'interval'")
    c4 = lambda rho2: 1.0 / (1.0 + rho2) ** 2  # noqa: E731
    return (c4(near) - c4(far)) / c4(r * r)


def geometric_error_curves(
    lf: LightField | None = None,
    ratios: tuple[float, ...] = (0.01, 0.02, 0.04),
    theta_max_deg: float = 60.0,
    support: str = "square",
) -> dict:
    """The data of fig. 6.3: ``E_r(θ₀)`` (per cent) for several width/distance ratios.

    The width is that of the *reconstruction* filter ``Φ_ij`` (its support, over which eq. 6.7
    holds the geometric term constant): 2h for bellq, 3h for bspline
    (:attr:`bases.FilterBasis1D.reconstruction_width`) — for bellq half the acquisition
    filter's width (table 6.3: 15 mm basis, 30 mm dual). Fig. 6.3's Setup B: 15 mm at 750 mm,
    ``w/d = 0.02``.

    Parameters
    ----------
    lf : LightField, optional
        If given, its ratio ``w/d`` (the wider axis' reconstruction filter over ``d``) comes
        first, followed by the thesis' 0.02; ``ratios`` is then ignored. The field-of-view
        mark is then M's half-extent seen from a filter centre facing it (``atan(W/2d)``).
    ratios : tuple of float
        Values of ``w/d`` when no light field is given.
    theta_max_deg : float
        Largest angle.
    support : {"square", "interval"}
        As in :func:`geometric_relative_error`.

    Returns
    -------
    dict
        ``theta_deg`` (361,), ``curves`` {ratio: E_r in per cent}, ``field_of_view_deg``.
    """
    if lf is not None:
        width = max(lf.grid.u.reconstruction_width, lf.grid.v.reconstruction_width)
        ratios = (width / lf.distance, 0.02)
        s0, s1, t0, t1 = lf.plane.extent
        fov = math.degrees(math.atan(max(-s0, s1, -t0, t1) / lf.distance))
    else:
        fov = math.degrees(math.atan(600 / 750))  # setup B: the 1.2 m screen at 750 mm
    th = np.linspace(0.0, math.radians(theta_max_deg), 361)
    curves = {float(r): 100 * geometric_relative_error(th, r, support=support) for r in ratios}
    return {"theta_deg": np.degrees(th), "curves": curves, "field_of_view_deg": fov}


def plot_geometric_error(
    path: str | Path,
    ratios: tuple[float, ...] = (0.01, 0.02, 0.04),
    theta_max_deg: float = 60.0,
    support: str = "square",
    lf: LightField | None = None,
) -> Path:
    """Plot ``E_r(θ₀)`` for several width/distance ratios (fig. 6.3) to a PNG/PDF file.

    The curves are :func:`geometric_error_curves` (the reconstruction filter's width).

    Parameters
    ----------
    path : str or Path
        Output file (format from the suffix).
    ratios : tuple of float
        Values of ``w/d`` (reconstruction filter width over d); 0.02 is setup B with the 15 mm
        reconstruction filter at 750 mm. Ignored when ``lf`` is given.
    theta_max_deg : float
        Largest angle plotted.
    support : {"square", "interval"}
        As in :func:`geometric_relative_error`.
    lf : LightField, optional
        Plot this light field's ratio (its reconstruction filter over its ``d``) and 0.02.

    Returns
    -------
    Path
    """
    from ...plotting import pyplot, save_png

    data = geometric_error_curves(lf, ratios, theta_max_deg, support)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for r, e_r in data["curves"].items():
        ax.plot(data["theta_deg"], e_r, label=f"w/d = {r:.3g}")
    ax.axhline(4.0, color="0.5", lw=0.8, ls="--")
    ax.axvline(data["field_of_view_deg"], color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("θ₀ (degrees)")
    ax.set_ylabel("E_r (%)")
    ax.set_title("Geometric term: relative error over the reconstruction filter")
    ax.legend()
    fig.tight_layout()
    return save_png(fig, path, dpi=120)
