"""Far-field (goniometric) reduction of the light field and its IES file (§2.3.5, §6.1).

Intensity
---------
``I(ω) = ∫_S L̃(u, v, ω) cos θ du dv`` (W/sr — radiometric, since the measurement is; multiply
by a luminous efficacy in lm/W for candela). With the exact reconstruction (eq. 6.6) and box
pixels this is, like the irradiance on a plane, a product of exact 1D kernels:

``I(t_x, t_y) = (d²/cos³θ) Σ_mn K^u_m D_mn (K^v_n)ᵀ`` (× 10⁻⁶ for mm² → m²),

``t_x = ω_x/ω_z``, ``t_y = ω_y/ω_z``, ``K^u_m[i, k] = (1/h_u) ∫ Φ_m(u) 1[u + d t_{x,i} ∈ pixel k] du``
(:func:`reconstruction.axis_kernel` with α = d, β = 1). :func:`intensity` evaluates it on a
tangent grid (pitch ``pixel/d/oversample``) and interpolates bilinearly to arbitrary directions.
Only directions whose rays reach M were measured; elsewhere ``I = 0``.

IES angles (photometric type C)
-------------------------------
The luminaire's axis +z is the IES nadir: vertical angle ``γ = θ`` (0° along +z, 180° along −z).
The IES frame (X, Y, Z_up) is right-handed with ``Z_up = −z``: ``X = x``, ``Y = −y``, so the
horizontal angle is ``C = atan2(−y, x)`` mod 360° (C increases counter-clockwise seen from
above, as LM-63 specifies). :func:`direction_to_ies_angles` / :func:`ies_angles_to_direction`
implement the mapping.

The far-field irradiance (:func:`far_field_irradiance`) treats the luminaire as a point at
``centre`` with ``E = I(ω) cos θ' / r²`` — valid beyond about five luminaire sizes (§6 intro).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...units import MM2_TO_M2
from .ies import (  # noqa: F401  (the IES reader moved to ies.py; these names stay importable)
    IESData,
    direction_to_ies_angles,
    ies_angles_to_direction,
    read_ies,
    write_ies,
)
from .reconstruction import LightField, _contract, axis_kernel

# ---------------------------------------------------------------------------------------------
# intensity from the light field
# ---------------------------------------------------------------------------------------------


def intensity_tangent_grid(
    lf: LightField, tx: np.ndarray, ty: np.ndarray, interp: str = "bilinear"
) -> np.ndarray:
    """Exact intensity (W/sr) on the grid of direction tangents ``tx × ty``.

    Parameters
    ----------
    lf : LightField
    tx, ty : numpy.ndarray
        1D arrays of ``ω_x/ω_z`` and ``ω_y/ω_z``.
    interp : {"bilinear", "box"}
        Reconstruction filter on M.

    Returns
    -------
    numpy.ndarray, shape (len(tx), len(ty)) + channel_shape
    """
    tx = np.asarray(tx, dtype=np.float64)
    ty = np.asarray(ty, dtype=np.float64)
    d = lf.distance
    ou, ov = lf.sensor_offsets  # Setup A: each view's sensor sits behind its filter
    ku = axis_kernel(lf.grid.u, lf.plane.s_edges, tx, d, 1.0, interp, ou)
    kv = axis_kernel(lf.grid.v, lf.plane.t_edges, ty, d, 1.0, interp, ov)
    out = _contract(lf._images5(), ku, kv)
    cos3 = (1.0 + tx[:, None] ** 2 + ty[None, :] ** 2) ** -1.5
    return lf._finish(out * (d * d / cos3 * MM2_TO_M2)[..., None])


def measured_tangent_range(lf: LightField) -> tuple[float, float, float, float]:
    """Range of direction tangents ``(tx0, tx1, ty0, ty1)`` whose rays can reach M."""
    (u0, u1), (v0, v1) = lf.grid.u.support(), lf.grid.v.support()
    s0, s1, t0, t1 = lf.plane.extent
    if lf.sensor_follows_filter:  # Setup A: one filter's support in front of each sensor
        r_u, r_v = 0.5 * lf.grid.u.reconstruction_width, 0.5 * lf.grid.v.reconstruction_width
        (u0, u1), (v0, v1) = (-r_u, r_u), (-r_v, r_v)
    ds, dt = lf.plane.pixel_size  # the bilinear filter reaches half a pixel beyond M
    d = lf.distance
    return (
        (s0 - ds / 2 - u1) / d,
        (s1 + ds / 2 - u0) / d,
        (t0 - dt / 2 - v1) / d,
        (t1 + dt / 2 - v0) / d,
    )


@dataclass
class FarField:
    """Intensity on a tangent grid with bilinear interpolation (built by :func:`far_field`)."""

    tx: np.ndarray
    ty: np.ndarray
    values: np.ndarray  # (len(tx), len(ty)) + channels, W/sr

    def __call__(self, directions: np.ndarray) -> np.ndarray:
        """Intensity (W/sr) in the given directions (N, 3) of the light-field frame."""
        w = np.atleast_2d(np.asarray(directions, dtype=np.float64))
        ok = w[:, 2] > 1e-12
        wz = np.where(ok, w[:, 2], 1.0)
        fx = (w[:, 0] / wz - self.tx[0]) / (self.tx[1] - self.tx[0])
        fy = (w[:, 1] / wz - self.ty[0]) / (self.ty[1] - self.ty[0])
        nx, ny = self.tx.size, self.ty.size
        inside = ok & (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
        fx = np.clip(fx, 0, nx - 1)
        fy = np.clip(fy, 0, ny - 1)
        i0 = np.minimum(fx.astype(np.intp), nx - 2)
        j0 = np.minimum(fy.astype(np.intp), ny - 2)
        a = fx - i0
        b = fy - j0
        v = self.values
        extra = (None,) * (v.ndim - 2)
        a = a[(...,) + extra]
        b = b[(...,) + extra]
        val = (
            (1 - a) * (1 - b) * v[i0, j0]
            + a * (1 - b) * v[i0 + 1, j0]
            + (1 - a) * b * v[i0, j0 + 1]
            + a * b * v[i0 + 1, j0 + 1]
        )
        return np.where(inside[(...,) + extra], val, 0.0)


def far_field(lf: LightField, oversample: float = 2.0, interp: str = "bilinear") -> FarField:
    """The far field of a light field on a tangent grid covering all measured directions.

    Parameters
    ----------
    lf : LightField
    oversample : float
        Grid pitch = (pixel pitch / d) / oversample.
    interp : {"bilinear", "box"}
        Reconstruction filter on M.

    Returns
    -------
    FarField
        Callable on direction arrays. Cost: two dense matrix products per call of
        :func:`intensity_tangent_grid` on an ``n_x × n_y`` grid (≈ 2·oversample·n_s points).
    """
    tx0, tx1, ty0, ty1 = measured_tangent_range(lf)
    ds, dt = lf.plane.pixel_size
    d = lf.distance
    nx = int(math.ceil((tx1 - tx0) / (ds / d / oversample))) + 1
    ny = int(math.ceil((ty1 - ty0) / (dt / d / oversample))) + 1
    tx = np.linspace(tx0, tx1, nx)
    ty = np.linspace(ty0, ty1, ny)
    return FarField(tx, ty, intensity_tangent_grid(lf, tx, ty, interp))


def intensity(
    lf: LightField,
    gamma: np.ndarray,
    c: np.ndarray,
    oversample: float = 2.0,
    interp: str = "bilinear",
) -> np.ndarray:
    """Intensity (W/sr) at IES angles (degrees, broadcast together), mono or per channel."""
    ff = far_field(lf, oversample, interp)
    dirs = ies_angles_to_direction(gamma, c)
    shape = dirs.shape[:-1]
    val = ff(dirs.reshape(-1, 3))
    return val.reshape(*shape, *val.shape[1:])


def far_field_ies(
    lf: LightField,
    vertical_step: float = 1.0,
    horizontal_step: float = 5.0,
    efficacy: float | None = None,
    oversample: float = 2.0,
    channel_weights: np.ndarray | None = None,
) -> IESData:
    """Sample the far field on an IES type C grid (γ 0–180°, C 0–360°).

    Parameters
    ----------
    lf : LightField
    vertical_step, horizontal_step : float
        Angular steps in degrees (must divide 180 resp. 360).
    efficacy : float, optional
        Luminous efficacy in lm/W: with it the values are candela, without it W/sr (noted in
        the ``[OTHER]`` keyword).
    oversample : float
        Tangent-grid oversampling of :func:`far_field`.
    channel_weights : numpy.ndarray, optional
        Weights to reduce a channel axis to one value (e.g. luminance weights); default sum.

    Returns
    -------
    IESData
    """
    va = np.linspace(0.0, 180.0, int(round(180.0 / vertical_step)) + 1)
    ha = np.linspace(0.0, 360.0, int(round(360.0 / horizontal_step)) + 1)
    hh, vv = np.meshgrid(ha, va, indexing="ij")
    vals = intensity(lf, vv, hh, oversample)
    if vals.ndim == 3:
        wts = np.ones(vals.shape[-1]) if channel_weights is None else np.asarray(channel_weights)
        vals = vals @ wts
    unit = "W/sr (radiometric)"
    if efficacy is not None:
        vals = vals * float(efficacy)
        unit = f"cd (W/sr x {efficacy:g} lm/W)"
    (u0, u1), (v0, v1) = lf.grid.u.support(), lf.grid.v.support()
    return IESData(
        vertical_angles=va,
        horizontal_angles=ha,
        candela=vals,
        length=(u1 - u0) / 1000.0,
        width=(v1 - v0) / 1000.0,
        keywords={
            "TEST": "simulated light-field acquisition",
            "MANUFAC": "Acquisition Lab",
            "LUMINAIRE": "far field of a measured light field (thesis ch. 6)",
            "OTHER": f"values in {unit}; nadir = light-field +z axis, C = atan2(-y, x)",
        },
    )


def far_field_irradiance(
    source: IESData | FarField,
    points: np.ndarray,
    normals: np.ndarray | None = None,
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Irradiance (W/m², or lx for candela data) of the far field treated as a point source.

    ``E = I(ω) |cos θ'| / r²`` with ``ω = (p − centre)/r``, ``r`` in metres.

    Parameters
    ----------
    source : IESData or FarField
        Intensity distribution (IES angles per :func:`direction_to_ies_angles`).
    points : numpy.ndarray, shape (N, 3), mm
    normals : numpy.ndarray, shape (N, 3) or (3,), optional
        Receiver normals; default facing −z.
    centre : (float, float, float)
        Position of the point source (mm); default the centre of S.

    Returns
    -------
    numpy.ndarray, shape (N,) (+ channels for a multi-channel FarField)
    """
    p = np.atleast_2d(np.asarray(points, dtype=np.float64)) - np.asarray(centre, float)
    nrm = np.array([0.0, 0.0, -1.0]) if normals is None else np.asarray(normals, float)
    nrm = np.broadcast_to(nrm, p.shape)
    nrm = nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
    r = np.linalg.norm(p, axis=1)
    w = p / r[:, None]
    cos_p = np.abs(np.sum(w * nrm, axis=1))
    if isinstance(source, FarField):
        i = source(w)
    else:
        gamma, c = direction_to_ies_angles(w)
        i = source(gamma, c)
    geo = cos_p / (r * r * MM2_TO_M2)
    return i * geo.reshape(geo.shape + (1,) * (np.ndim(i) - 1))
