"""Direct illumination from the light field as a sum of textured spot lights (§6.6.2, eq. 6.13).

With the shift-invariant reconstruction (eq. 6.7) and the geometric term, BRDF and visibility
taken at the centre of each filter support, the light field acts as one textured spot light per
filter position (``u_m, v_n, 0``) (eq. 6.12, 6.13):

``E(x) ≈ Σ_mn g_mn(x) · Ē'_mn(x)``, ``g_mn = cos θ cos θ' / R²`` (spot → x),

where ``Ē'_mn(x)`` is the ``Φ_mn``-weighted average of ``D'_mn = D_mn/g(u_m, v_n, s, t)`` (see
:mod:`reconstruction`) over the rays from the filter support to ``x``; ``A/(h_u h_v) = 1``.
With ``support_samples=1`` the average is replaced by the value on the central ray, which is what
a spot light with a projected texture (a *gobo*) does:

``I_mn(ω) = D_mn(s_c, t_c) · d² / cos³θ`` (W/sr, after converting mm² to m²),
``(s_c, t_c) = (u_m + d ω_x/ω_z, v_n + d ω_y/ω_z)``,

i.e. the gobo of spot ``mn`` is its image ``D_mn`` on M, seen from ``(u_m, v_n, 0)``, weighted by
``d²/cos³θ``. On M itself (``z = d``) the spot sum equals the exact reconstruction; elsewhere the
difference is the error of eq. 6.7 plus the missing support average (``tests``).
"""

from __future__ import annotations

import numpy as np

from ...units import MM2_TO_M2
from .profiles import profile
from .reconstruction import LightField


def spot_positions(lf: LightField) -> np.ndarray:
    """Positions of the spot lights (filter centres on S), shape (nu, nv, 3), mm."""
    c = lf.grid.centres()
    return np.concatenate([c, np.zeros((*c.shape[:2], 1))], axis=-1)


def spot_intensity(lf: LightField, directions: np.ndarray, interp: str = "bilinear") -> np.ndarray:
    """Intensity of every spot light in the given directions (eq. 6.13, central ray).

    Parameters
    ----------
    lf : LightField
    directions : numpy.ndarray, shape (N, 3)
        Directions in the light-field frame (need not be unit length).
    interp : {"bilinear", "box"}
        Reconstruction filter of the gobo on M (a renderer's linear texture filter is
        "bilinear").

    Returns
    -------
    numpy.ndarray, shape (N, nu, nv) + channel_shape
        ``I_mn(ω)`` in W/sr; 0 where the central ray misses M or points backwards.
    """
    w = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    wn = w / np.linalg.norm(w, axis=1, keepdims=True)
    ok = wn[:, 2] > 1e-9
    wz = np.where(ok, wn[:, 2], 1.0)
    d = lf.distance
    g = lf.grid
    nu, nv = g.shape
    mm, nn = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    s = g.u.centres[mm][None] + (d * wn[:, 0] / wz)[:, None, None]
    t = g.v.centres[nn][None] + (d * wn[:, 1] / wz)[:, None, None]
    m_idx = np.broadcast_to(mm, s.shape)
    n_idx = np.broadcast_to(nn, s.shape)
    dval = lf._pixel_values(lf._images5(), m_idx, n_idx, s, t, interp)  # (N, nu, nv, C)
    fac = np.where(ok, d * d / wz**3, 0.0) * MM2_TO_M2
    return lf._finish(dval * fac[:, None, None, None])


def spot_gobo(lf: LightField, m: int, n: int) -> dict[str, object]:
    """Everything a renderer needs for spot light ``(m, n)`` with a projected texture.

    Returns
    -------
    dict
        ``"position"`` (3,) mm; ``"intensity"`` (n_s, n_t[, C]) W/sr on the central rays
        through the pixel centres of M (the gobo); ``"tan_extent"`` ``(tx0, tx1, ty0, ty1)``:
        the image spans the directions with ``ω_x/ω_z ∈ [tx0, tx1]``, ``ω_y/ω_z ∈ [ty0, ty1]``
        (pixel ``(i, j)`` ↔ ``s_i``, ``t_j`` as in :class:`reconstruction.MeasurementPlane`);
        ``"cone_half_angle"`` (radians) covering the whole image; ``"power"`` (W) the power the
        spot emits through M (Σ I·dω over the pixels).
    """
    g, pl = lf.grid, lf.view_plane(m, n)  # Setup A: the view's own sensor
    d = lf.distance
    um, vn = float(g.u.centres[m]), float(g.v.centres[n])
    tx = (pl.s_centres - um) / d
    ty = (pl.t_centres - vn) / d
    cos_t = 1.0 / np.sqrt(1.0 + tx[:, None] ** 2 + ty[None, :] ** 2)
    img = lf._images5()[m, n] * (d * d / cos_t**3 * MM2_TO_M2)[..., None]
    s0, s1, t0, t1 = pl.extent
    corners = (
        np.array([[s0 - um, t0 - vn], [s0 - um, t1 - vn], [s1 - um, t0 - vn], [s1 - um, t1 - vn]])
        / d
    )
    ds, dt = pl.pixel_size
    domega = (ds * dt / (d * d)) * cos_t**3  # solid angle of a pixel seen from the spot
    return {
        "position": np.array([um, vn, 0.0]),
        "intensity": lf._finish(img),
        "tan_extent": ((s0 - um) / d, (s1 - um) / d, (t0 - vn) / d, (t1 - vn) / d),
        "cone_half_angle": float(np.arctan(np.max(np.hypot(corners[:, 0], corners[:, 1])))),
        "power": lf._finish((img * domega[..., None]).sum(axis=(0, 1))),
    }


def _support_nodes(lf: LightField, samples: int) -> tuple[np.ndarray, ...]:
    """Φ-weighted Gauss nodes over the support of one filter (offsets from its centre, mm)."""
    out = []
    for b in (lf.grid.u, lf.grid.v):
        p = profile(b.kind)
        gx, gw = np.polynomial.legendre.leggauss(samples)
        bp = p.breakpoints()
        lo, hi = bp[:-1], bp[1:]
        x = ((lo + hi)[:, None] + (hi - lo)[:, None] * gx[None, :]).ravel() / 2
        w = ((hi - lo)[:, None] * gw[None, :]).ravel() / 2 * p(x)
        out.extend([x * b.spacing, w / w.sum()])
    return tuple(out)


def direct_irradiance(
    lf: LightField,
    points: np.ndarray,
    normals: np.ndarray | None = None,
    support_samples: int = 1,
    interp: str = "bilinear",
    chunk: int = 4096,
) -> np.ndarray:
    """Irradiance (W/m²) at points from the textured-spotlight approximation (eq. 6.13).

    Parameters
    ----------
    lf : LightField
    points : numpy.ndarray, shape (N, 3)
        Receiver points in the light-field frame (z > 0), mm.
    normals : numpy.ndarray, shape (N, 3) or (3,), optional
        Receiver normals (|cos| is used); default facing −z.
    support_samples : int
        1: the spot lights' central rays (what a renderer's spot lights with gobos compute).
        > 1: the thesis' support average ``Ē'_mn`` with that many Gauss nodes per piece of
        ``Φ`` and axis.
    interp : {"bilinear", "box"}
        Gobo reconstruction on M.
    chunk : int
        Points per batch.

    Returns
    -------
    numpy.ndarray, shape (N,) + channel_shape
    """
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    nrm = np.array([0.0, 0.0, -1.0]) if normals is None else np.asarray(normals, float)
    nrm = np.broadcast_to(nrm, p.shape)
    nrm = nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
    g = lf.grid
    d = lf.distance
    nu, nv = g.shape
    cu, cv = g.u.centres, g.v.centres
    imgs = lf._images5()
    if support_samples > 1:
        ou, wu, ov, wv = _support_nodes(lf, support_samples)
    else:
        ou = ov = np.zeros(1)
        wu = wv = np.ones(1)
    mm, nn = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    res = []
    for c0 in range(0, p.shape[0], chunk):
        pc, nc = p[c0 : c0 + chunk], nrm[c0 : c0 + chunk]
        # spot centre → point
        dx = pc[:, 0, None, None] - cu[None, :, None]
        dy = pc[:, 1, None, None] - cv[None, None, :]
        dz = np.broadcast_to(pc[:, 2, None, None], (pc.shape[0], nu, nv))
        r2 = dx * dx + dy * dy + dz * dz
        r = np.sqrt(r2)
        cos_s = dz / r
        cos_p = (
            np.abs(
                dx * nc[:, 0, None, None] + dy * nc[:, 1, None, None] + dz * nc[:, 2, None, None]
            )
            / r
        )
        gmn = cos_s * cos_p / r2  # 1/mm²
        ebar = 0.0
        for a, wa in zip(ou, wu, strict=True):
            for b, wb in zip(ov, wv, strict=True):
                # ray from (u_m + a, v_n + b, 0) to the point, crossing M at (s, t)
                uu = cu[None, :, None] + a
                vv = cv[None, None, :] + b
                k = d / dz
                s = uu + (pc[:, 0, None, None] - uu) * k
                t = vv + (pc[:, 1, None, None] - vv) * k
                dm = lf._pixel_values(
                    imgs, np.broadcast_to(mm, s.shape), np.broadcast_to(nn, s.shape), s, t, interp
                )
                # D' = D / g(u_m, v_n, s, t)
                rr2 = (s - cu[None, :, None]) ** 2 + (t - cv[None, None, :]) ** 2 + d * d
                ebar = ebar + (wa * wb) * dm * (rr2 * rr2 / (d * d))[..., None]
        ok = (dz > 0)[..., None]
        res.append(np.sum(np.where(ok, gmn[..., None] * ebar, 0.0), axis=(1, 2)))
    return lf._finish(np.concatenate(res, axis=0))
