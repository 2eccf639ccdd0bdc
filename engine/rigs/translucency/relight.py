"""Relighting the hierarchical BSSRDF (thesis §7.8, eq. 7.11, 7.14).

1. Illumination map (§7.8.1): irradiance entering the surface per extended atlas texel (core
   and border, both are surface points), E = E_light ⟨n·ω⟩ F_t(η, θ) with Schlick's Fresnel
   transmittance F_t = 1 − (R₀ + (1 − R₀)(1 − cos θ)⁵), R₀ = ((η − 1)/(η + 1))².
2. Vertex irradiance E_i^g = Σ_s ψ̃_i(s) A(s) E(s) (eq. 7.14), B^g0 = F⁰ᵀ E^g (eq. 7.10,
   sparse §7.8.2), B^d_ν = Σ_s E(s) β_ν(s) w_ν(s) (§7.2.3), both modulated by T_ρ
   (eq. 7.12–7.13) and interpolated to the texels.
3. Local term: each core texel gathers its 7×7 window, B^l(o) = Σ K_o(s) E(s) (§7.8.2), as
   one precomputed sparse product (``HierarchicalBSSRDF.local_matrix``).
4. B = B^l + B^d + B^g0 (eq. 7.11), per core texel; per vertex: the core texel nearest it.

Exitant radiance is L = F_t,o B / π (eq. 7.2); :func:`radiance` applies it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .hierarchy import HierarchicalBSSRDF


@dataclass(frozen=True)
class DirectionalLight:
    """A distant light: ``direction`` towards the light, ``irradiance`` (3,) normal to it."""

    direction: tuple[float, float, float]
    irradiance: tuple[float, float, float]


@dataclass(frozen=True)
class PointLight:
    """An isotropic point light at ``position_mm`` with radiant ``intensity`` (3,) per sr."""

    position_mm: tuple[float, float, float]
    intensity: tuple[float, float, float]


@dataclass(frozen=True)
class Radiosity:
    """``texel`` (Nc, 3) per core texel, ``vertex`` (V, 3), and the three terms per texel."""

    texel: np.ndarray
    vertex: np.ndarray
    local: np.ndarray
    global_: np.ndarray


def schlick_transmittance(cos_theta: np.ndarray, eta: float) -> np.ndarray:
    """F_t = 1 − F_r with Schlick's approximation of the Fresnel reflectance (§2.4.1)."""
    r0 = ((eta - 1.0) / (eta + 1.0)) ** 2
    c = np.clip(cos_theta, 0.0, 1.0)
    return 1.0 - (r0 + (1.0 - r0) * (1.0 - c) ** 5)


def illumination_map(
    model: HierarchicalBSSRDF,
    lights: list[DirectionalLight | PointLight],
    visibility: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """(Ne, 3) irradiance entering the surface at every extended texel (§7.8.1).

    ``visibility(points, directions_to_light) -> (Ne,)`` in [0, 1] casts shadows; default none
    (exact for convex objects)."""
    p, n = model.prep.ext_point, model.prep.ext_normal
    e = np.zeros((len(p), 3))
    for light in lights:
        if isinstance(light, DirectionalLight):
            d = np.broadcast_to(np.asarray(light.direction, float), p.shape)
            d = d / np.linalg.norm(d, axis=1, keepdims=True)
            e_in = np.broadcast_to(np.asarray(light.irradiance, float), p.shape)
        else:
            d = np.asarray(light.position_mm, float) - p
            r2 = (d * d).sum(axis=1, keepdims=True)
            d = d / np.sqrt(r2)
            e_in = np.asarray(light.intensity, float) / r2
        cos = (n * d).sum(axis=1)
        vis = 1.0 if visibility is None else visibility(p, d)
        e += e_in * (np.clip(cos, 0.0, None) * schlick_transmittance(cos, model.eta) * vis)[:, None]
    return e


def relight(
    model: HierarchicalBSSRDF,
    irradiance: np.ndarray | list[DirectionalLight | PointLight],
    precision: str = "float32",
    backend: str = "auto",
) -> Radiosity:
    """Radiosity of the model under ``irradiance``: an (Ne, 3) illumination map (entering
    irradiance per extended texel, W/mm²) or a list of lights (then :func:`illumination_map`).

    F⁰ᵀ runs as one three-channel shared-pattern product (:mod:`.shared_pattern`, Dr.Jit llvm
    where available, else scipy): float32, equal to the interleaved scipy product to round-off
    (``backend="scipy"`` runs that, ``"drjit"`` insists on the kernel). The local gather stays
    the scipy interleaved product (the kernel measured slower there: 8.3 vs 6.1 ms, 49 pairs a
    row). ``precision="float16"`` stores F⁰'s values as scaled halves (half the bytes):
    measured on the 10 k-vertex benchmark (drop 0.01) it adds 4.1e-5 relative rms (9.7e-5 max
    |Δ|/peak) to the F⁰ product and 1.7e-5 relative rms (6.8e-5 max |Δ|/peak) to the relit
    texels (the benchmark prints both).
    """
    if not isinstance(irradiance, np.ndarray):
        irradiance = illumination_map(model, irradiance)
    plan = model.plan
    nc = model.prep.n_core
    e_ext = np.asarray(irradiance, np.float32)
    e_core = e_ext[:nc]
    # global branch (eq. 7.14, 7.10, B^d, 7.12–7.13)
    eg = plan.dual @ e_core
    b = model.F0T_product(precision, backend)(eg)  # one product, 3 channels
    x = (e_core[:, None, :] * model.prep_bary32[:, :, None] * model.w).reshape(3 * nc, 3)
    b += plan.corner @ x
    b /= model.T_vertex
    b_global = model.T_rho * (plan.interp @ b)
    # local branch: 7×7 gather
    b_local = (model.local_matrix @ np.ascontiguousarray(e_ext).ravel()).reshape(nc, 3)
    texel = b_local + b_global
    return Radiosity(texel, texel[plan.vertex_texel], b_local, b_global)


def radiance(model: HierarchicalBSSRDF, b_texel: np.ndarray, cos_out: np.ndarray) -> np.ndarray:
    """Exitant radiance L = F_t,o B / π (eq. 7.2) for outgoing cosines (Nc,)."""
    return b_texel * (schlick_transmittance(cos_out, model.eta) / np.pi)[:, None]
