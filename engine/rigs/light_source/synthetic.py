"""Closed-form luminaires and their filtered measurements, for known-answer tests (§6.3.1).

Two luminaires whose light field is known exactly, in the light-field frame of
:mod:`reconstruction` (S at z = 0, M at z = d, light towards +z; mm, W/m², W/sr):

:class:`LambertianDisk`   a disk of radius ``r`` parallel to S at ``z = −depth``, radiance ``L0``
                          (W/(m²·sr)) towards +z. Its irradiance on a parallel plane is the
                          classical disk-to-point configuration factor (closed form, no
                          integration): on the axis ``π L0 r²/(r² + H²)`` at distance ``H``.
:class:`PinholePointSource` an isotropic point source of intensity ``I0`` (W/sr) at
                          ``z = −depth`` behind a circular aperture (radius ``a``) at
                          ``z = −pinhole_depth``: a hard-edged cone of light.

``measure`` simulates the measurement of eq. 6.3 through the *physical* filters ``F_ij`` of a
grid (the combined ± exposures for bellq, the B-spline itself for bspline); pass the result to
:meth:`reconstruction.LightField.from_measurements`. Each pixel is the box average of the
irradiance over the pixel (Gauss-Legendre ``pixel_samples²`` points). For the disk, the rays
through a point of M that hit the disk cross S in a disk (centre ``(c·d + s·depth)/(d + depth)``,
radius ``r·d/(d + depth)``), integrated with a polar Gauss-Legendre × trapezoid rule; for the
point source the integral over S collapses to the one ray through the source, so
``Ê_ij(s, t) = F_ij(u*, v*)·E_0(s, t)`` exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...units import MM2_TO_M2
from .bases import FilterGrid
from .reconstruction import MeasurementPlane


def _pixel_points(plane: MeasurementPlane, samples: int) -> tuple[np.ndarray, ...]:
    """Gauss-Legendre points/weights inside every pixel: s (ns, q), t (nt, q), w (q,)."""
    gx, gw = np.polynomial.legendre.leggauss(samples)
    ds, dt = plane.pixel_size
    s = plane.s_centres[:, None] + 0.5 * ds * gx[None, :]
    t = plane.t_centres[:, None] + 0.5 * dt * gx[None, :]
    return s, t, 0.5 * gw


@dataclass(frozen=True)
class LambertianDisk:
    """A Lambertian disk luminaire parallel to S.

    Parameters
    ----------
    radius : float
        Disk radius (mm).
    depth : float
        Distance of the disk behind S (mm, > 0).
    radiance : float
        ``L0`` in W/(m²·sr).
    centre : (float, float)
        Disk centre in the (x, y) plane (mm).
    """

    radius: float
    depth: float
    radiance: float = 1.0
    centre: tuple[float, float] = (0.0, 0.0)

    def light_field(
        self, u: np.ndarray, v: np.ndarray, s: np.ndarray, t: np.ndarray, distance: float
    ) -> np.ndarray:
        """``L(u, v, s, t)``: ``L0`` where the ray traced back hits the disk, else 0."""
        k = self.depth / distance
        px = np.asarray(u) - (np.asarray(s) - u) * k - self.centre[0]
        py = np.asarray(v) - (np.asarray(t) - v) * k - self.centre[1]
        return np.where(px * px + py * py <= self.radius**2, self.radiance, 0.0)

    def irradiance(self, x: np.ndarray, y: np.ndarray, z: float) -> np.ndarray:
        """Irradiance (W/m²) on the plane at ``z`` (mm in front of S) facing the disk.

        ``E = (π L0/2)·(1 − (H² + ρ² − r²)/√((H² + ρ² + r²)² − 4r²ρ²))``, ``H = z + depth``,
        ``ρ`` the offset from the disk's axis.
        """
        h2 = (z + self.depth) ** 2
        rho2 = (np.asarray(x) - self.centre[0]) ** 2 + (np.asarray(y) - self.centre[1]) ** 2
        r2 = self.radius**2
        root = np.sqrt((h2 + rho2 + r2) ** 2 - 4 * r2 * rho2)
        return 0.5 * math.pi * self.radiance * (1 - (h2 + rho2 - r2) / root)

    def intensity(self, theta: np.ndarray) -> np.ndarray:
        """Far-field intensity ``I(θ) = L0 π r² cos θ`` in W/sr."""
        c = np.cos(np.asarray(theta, float))
        return self.radiance * math.pi * self.radius**2 * MM2_TO_M2 * np.maximum(c, 0.0)

    def measure(
        self,
        grid: FilterGrid,
        plane: MeasurementPlane,
        radial: int = 12,
        angular: int = 48,
        pixel_samples: int = 2,
    ) -> np.ndarray:
        """Images ``Ê_ij(s, t) = ∫ F_ij L g du dv`` (eq. 6.3) through the physical filters.

        Parameters
        ----------
        grid : FilterGrid
        plane : MeasurementPlane
        radial, angular : int
            Polar quadrature on the visible disk (Gauss-Legendre in r, trapezoid in angle).
        pixel_samples : int
            Gauss-Legendre points per pixel and axis (box average over the pixel).

        Returns
        -------
        numpy.ndarray, shape (nu, nv, n_s, n_t), W/m²
        """
        d = plane.distance
        sq, tq, wq = _pixel_points(plane, pixel_samples)  # (ns, q), (nt, q), (q,)
        gx, gw = np.polynomial.legendre.leggauss(radial)
        rr = 0.5 * (gx + 1)  # on [0, 1]
        rw = 0.5 * gw * rr  # r dr
        ph = 2 * math.pi * np.arange(angular) / angular
        rho = self.radius * d / (d + self.depth)
        nx = (rr[:, None] * np.cos(ph)[None, :]).ravel() * rho
        ny = (rr[:, None] * np.sin(ph)[None, :]).ravel() * rho
        nw = (rw[:, None] * np.full(angular, 2 * math.pi / angular)[None, :]).ravel() * rho * rho
        nw = nw * self.radiance
        # the visible disk on S is centred at c_u(s), c_v(t): u depends on (s, node) only and v
        # on (t, node) only, so the filters factor per axis; only g couples s and t.
        s = sq.reshape(-1)
        t = tq.reshape(-1)
        u = (self.centre[0] * d + s * self.depth)[:, None] / (d + self.depth) + nx[None, :]
        v = (self.centre[1] * d + t * self.depth)[:, None] / (d + self.depth) + ny[None, :]
        fu = grid.u.filter_transmittance(u)  # (Ps, nodes, nu)
        fv = grid.v.filter_transmittance(v)  # (Pt, nodes, nv)
        du2 = (s[:, None] - u) ** 2  # (Ps, nodes)
        dv2 = (t[:, None] - v) ** 2  # (Pt, nodes)
        out = np.empty((s.size, t.size, *grid.shape))
        fvt = np.swapaxes(fv, 0, 1)  # (nodes, Pt, nv)
        for i in range(s.size):
            r2 = du2[i][None, :] + dv2 + d * d  # (Pt, nodes)
            w = nw[None, :] * (d * d) / (r2 * r2)
            a = fu[i][None, :, :] * w[:, :, None]  # (Pt, nodes, nu)
            out[i] = np.matmul(np.swapaxes(a, 1, 2), np.swapaxes(fvt, 0, 1))
        q = wq.size
        out = out.reshape(sq.shape[0], q, tq.shape[0], q, *grid.shape)
        ww = wq[:, None] * wq[None, :]
        out = np.einsum("iajbmn,ab->mnij", out, ww)
        return out


@dataclass(frozen=True)
class PinholePointSource:
    """An isotropic point source behind a circular aperture (a hard-edged spot light).

    Parameters
    ----------
    intensity : float
        ``I0`` in W/sr.
    depth : float
        Distance of the source behind S (mm).
    pinhole_depth : float
        Distance of the aperture plane behind S (mm), ``0 < pinhole_depth < depth``.
    pinhole_radius : float
        Aperture radius (mm); ``inf`` for a bare point source.
    position : (float, float)
        Source (and aperture centre) position in x, y (mm).
    """

    intensity: float
    depth: float
    pinhole_depth: float
    pinhole_radius: float
    position: tuple[float, float] = (0.0, 0.0)

    def _through(self, x: np.ndarray, y: np.ndarray, z: float | np.ndarray) -> np.ndarray:
        """Whether the ray from the source to ``(x, y, z)`` passes the aperture."""
        f = (self.depth - self.pinhole_depth) / (np.asarray(z) + self.depth)
        px = (np.asarray(x) - self.position[0]) * f
        py = (np.asarray(y) - self.position[1]) * f
        return px * px + py * py <= self.pinhole_radius**2

    def irradiance(self, x: np.ndarray, y: np.ndarray, z: float) -> np.ndarray:
        """Irradiance (W/m²) on the plane at ``z`` facing the source: ``I0 cos θ / r²``."""
        dx = np.asarray(x) - self.position[0]
        dy = np.asarray(y) - self.position[1]
        h = z + self.depth
        r2 = dx * dx + dy * dy + h * h
        e = self.intensity * h / (r2 * np.sqrt(r2)) / MM2_TO_M2
        return np.where(self._through(x, y, z), e, 0.0)

    def cone_radius(self, z: float) -> float:
        """Radius of the lit disk on the plane at ``z`` (mm)."""
        return self.pinhole_radius * (z + self.depth) / (self.depth - self.pinhole_depth)

    def measure(
        self, grid: FilterGrid, plane: MeasurementPlane, pixel_samples: int = 4
    ) -> np.ndarray:
        """Images through the physical filters: ``Ê_ij(s, t) = F_ij(u*, v*)·E_0(s, t)``.

        ``(u*, v*)`` is where the ray from the source to ``(s, t, d)`` crosses S; ``E_0`` the
        irradiance the source produces on M (0 outside the cone). Box average over each pixel
        with ``pixel_samples²`` Gauss points (the cone's edge is not resolved more finely).

        Returns
        -------
        numpy.ndarray, shape (nu, nv, n_s, n_t), W/m²
        """
        d = plane.distance
        sq, tq, wq = _pixel_points(plane, pixel_samples)
        k = self.depth / (self.depth + d)
        us = self.position[0] + (sq - self.position[0]) * k  # (ns, q)
        vt = self.position[1] + (tq - self.position[1]) * k  # (nt, q)
        fu = grid.u.filter_transmittance(us)  # (ns, q, nu)
        fv = grid.v.filter_transmittance(vt)  # (nt, q, nv)
        e0 = self.irradiance(sq[:, :, None, None], tq[None, None, :, :], d)  # (ns, q, nt, q)
        e0 = e0 * (wq[None, :, None, None] * wq[None, None, None, :])
        return np.einsum("iam,jbn,iajb->mnij", fu, fv, e0, optimize=True)
