"""Blender-side helpers of the translucency rig that need no ``bpy`` (numpy/scipy only).

1. **Radiance image** (:func:`radiance_image`): the relit radiosity per core texel as the
   float RGBA pixels of a Blender image (rows bottom-up, like ``Image.pixels``): L₀ = B/π in
   W m⁻² sr⁻¹ (the engine's W/mm² × 10⁶), every empty texel filled with its nearest core
   texel's value so that bilinear lookups at chart edges never blend with black. The node
   group multiplies by the exit Fresnel transmittance (Schlick, as ``relight.radiance``).
2. **Lights** (:class:`SpotLight`, :func:`illumination`): ``relight.PointLight`` /
   ``DirectionalLight`` plus a spot (a point light times Cycles' smoothstep cone mask).
3. **Principled SSS fit** (:func:`fit_random_walk`): the Principled BSDF's random-walk
   subsurface (Cycles ``RANDOM_WALK``) as the medium Cycles walks in, and the base colour and
   per-channel radius fitted by least squares so that the diffusion (dipole) profile of that
   medium matches the model's radial R_d (:func:`model_radial_profile`: the model's own
   impulse response, relit from single texels).

Cycles' mapping (``intern/cycles/kernel/closure/bssrdf.h`` ``bssrdf_setup_radius`` and
``integrator/subsurface_random_walk.h`` ``subsurface_random_walk_remap``, Blender 4.x/5.0):
for ``RANDOM_WALK`` the radius r (× Subsurface Scale) is first scaled by 1/(4π), then
σ_t = 1 / r_eff (isotropic, anisotropy 0), and the single-scattering albedo α is the
Chiang–Kutz–Burley 2016 fit of the base colour A (the multiple-scattering surface albedo):
α = (1 − A^¼)·a·atan(b·A)^c + A^¼·d·atan(e·A)^f with the g = 0 constants below.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dipole import dipole_Rd, total_diffuse_reflectance
from .hierarchy import HierarchicalBSSRDF
from .relight import DirectionalLight, PointLight, illumination_map, relight

W_PER_M2_PER_W_PER_MM2 = 1.0e6
# subsurface_random_walk_remap at anisotropy g = 0 (the polynomials in g evaluated at 0)
_RW_A, _RW_B, _RW_C = 1.8260523782, 4.98511194385 + 0.127355959438, 1.09686102424
_RW_D, _RW_E, _RW_F = 0.496310210422, 4.23190299701 + 0.00310603949088, 2.40602999408
RW_RADIUS_SCALE = 0.25 / np.pi  # bssrdf_setup_radius for RANDOM_WALK (and BURLEY)


# ---------------------------------------------------------------------------------------------
# radiance image


def fill_index(model: HierarchicalBSSRDF) -> np.ndarray:
    """(H·W,) index of the core texel nearest each atlas pixel (row-major, row 0 = top)."""
    from scipy import ndimage

    n = model.prep.atlas_px
    mask = np.zeros(n * n, bool)
    mask[model.prep.core] = True
    slot = np.full(n * n, -1, np.int64)
    slot[model.prep.core] = np.arange(model.prep.n_core)
    _, (ir, ic) = ndimage.distance_transform_edt(~mask.reshape(n, n), return_indices=True)
    return slot[(ir * n + ic).ravel()]


def radiance_image(
    model: HierarchicalBSSRDF, b_texel: np.ndarray, index: np.ndarray | None = None
) -> np.ndarray:
    """(H, W, 4) float32 RGBA, rows bottom-up (Blender's ``Image.pixels`` order): L₀ = B/π in
    W m⁻² sr⁻¹ for radiosity ``b_texel`` (Nc, 3) in W/mm², alpha 1."""
    n = model.prep.atlas_px
    idx = fill_index(model) if index is None else index
    rgb = np.asarray(b_texel, np.float64)[idx] * (W_PER_M2_PER_W_PER_MM2 / np.pi)
    img = np.ones((n, n, 4), np.float32)
    img[..., :3] = rgb.reshape(n, n, 3)
    return img[::-1].copy()  # atlas row 0 is the top (v = 1); Blender's row 0 is the bottom


def schlick_fresnel_transmittance(cos_theta, eta: float):
    r0 = ((eta - 1.0) / (eta + 1.0)) ** 2
    c = np.clip(cos_theta, 0.0, 1.0)
    return 1.0 - (r0 + (1.0 - r0) * (1.0 - c) ** 5)


# ---------------------------------------------------------------------------------------------
# lights


@dataclass(frozen=True)
class SpotLight:
    """A point light masked by Cycles' spot cone: ``direction`` the spot's axis (where it
    points), ``cos_half`` cos(spot_size / 2), ``blend`` spot_blend (smoothstep over
    (1 − cos_half)·blend inside the edge)."""

    position_mm: tuple[float, float, float]
    intensity: tuple[float, float, float]
    direction: tuple[float, float, float]
    cos_half: float
    blend: float


def spot_mask(light: SpotLight, points: np.ndarray) -> np.ndarray:
    d = points - np.asarray(light.position_mm, float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    axis = np.asarray(light.direction, float)
    c = d @ (axis / np.linalg.norm(axis))
    smooth = (1.0 - light.cos_half) * light.blend
    t = np.clip((c - light.cos_half) / smooth, 0.0, 1.0) if smooth > 0 else (c > light.cos_half)
    t = np.asarray(t, float)
    return np.where(c > light.cos_half, t * t * (3.0 - 2.0 * t), 0.0)


def illumination(model: HierarchicalBSSRDF, lights: list) -> np.ndarray:
    """(Ne, 3) entering irradiance (W/mm²) from Point/Directional/Spot lights (no shadows)."""
    plain = [lt for lt in lights if not isinstance(lt, SpotLight)]
    e = illumination_map(model, plain)
    for lt in lights:
        if isinstance(lt, SpotLight):
            pt = PointLight(lt.position_mm, lt.intensity)
            e += illumination_map(model, [pt]) * spot_mask(lt, model.prep.ext_point)[:, None]
    return e


def relight_lights(model: HierarchicalBSSRDF, lights: list):
    """``relight.relight`` for a list that may hold :class:`SpotLight` (plain lists go straight
    through, so the result equals ``relight(model, lights)``)."""
    if any(isinstance(lt, SpotLight) for lt in lights):
        return relight(model, illumination(model, lights))
    return relight(model, list(lights))


__all__ = ["DirectionalLight", "PointLight", "SpotLight"]


# ---------------------------------------------------------------------------------------------
# the Principled random-walk fit


def rw_single_scattering_albedo(base: np.ndarray) -> np.ndarray:
    """Cycles' ``subsurface_random_walk_remap`` at g = 0: surface albedo A → α (clamped)."""
    a = np.clip(np.asarray(base, float), 0.0, 1.0)
    blend = a**0.25
    alpha = (1.0 - blend) * _RW_A * np.arctan(_RW_B * a) ** _RW_C + blend * _RW_D * np.arctan(
        _RW_E * a
    ) ** _RW_F
    return np.clip(alpha, 0.0, 0.999999)


def rw_medium(base, radius_mm) -> tuple[np.ndarray, np.ndarray]:
    """(σ's, σa) in 1/mm of the medium Cycles' RANDOM_WALK walks in for Base Color ``base``
    and Subsurface Radius × Scale ``radius_mm`` (per channel)."""
    sigma_t = 1.0 / np.maximum(np.asarray(radius_mm, float) * RW_RADIUS_SCALE, 1e-16)
    alpha = rw_single_scattering_albedo(base)
    return alpha * sigma_t, (1.0 - alpha) * sigma_t


RW_BOUNDARY_ETA = 1.0


def rw_profile(r_mm: np.ndarray, base, radius_mm, eta: float = RW_BOUNDARY_ETA) -> np.ndarray:
    """(…, 3) dipole R_d(r) of that medium: the diffusion profile the fit matches.

    ``eta`` is the boundary the walk sees, not the model's η: Cycles' RANDOM_WALK enters by a
    cosine-sampled direction and leaves at the first surface hit (no internal Fresnel
    reflection), an index-matched boundary, and its albedo remap is calibrated for that (the
    walk's total albedo ≈ Base Color). The dipole supplies the *shape*; it is rescaled so that
    ∫R 2πr dr = Base Color, as the remap makes the walk do (the dipole's own total for that α
    is higher). With the model's η = 1.3 and no rescaling the Cycles render came out ~1.7×
    too bright (measured)."""
    ssp, sa = rw_medium(base, radius_mm)
    shape = dipole_Rd(np.asarray(r_mm, float)[..., None], ssp, sa, eta)
    total = total_diffuse_reflectance(ssp / (ssp + sa), eta)
    return shape * (np.clip(np.asarray(base, float), 0.0, 1.0) / total)


@dataclass(frozen=True)
class RadialProfile:
    """The model's radial R_d: bin centres ``r_mm`` (B,), ``rd`` (B, 3) 1/mm², annulus areas
    ``area_mm2`` (B,) (2π r Δr), ``sources`` the texels relit."""

    r_mm: np.ndarray
    rd: np.ndarray
    area_mm2: np.ndarray
    sources: int


def model_radial_profile(
    model: HierarchicalBSSRDF,
    n_sources: int = 24,
    r_max_mm: float | None = None,
    n_bins: int = 40,
    seed: int = 0,
) -> RadialProfile:
    """R_d(r) of the model itself: relight with unit power on one core texel (irradiance
    1/A(s) there, 0 elsewhere), radiosity at every core texel vs its straight distance to the
    source, averaged over ``n_sources`` random texels in distance bins (from one texel edge,
    where the source texel's own footprint stops dominating, to ``r_max_mm``: default
    36 texel edges or 0.4 of the object's size, the smaller)."""
    prep = model.prep
    rng = np.random.default_rng(seed)
    src = rng.choice(prep.n_core, size=min(n_sources, prep.n_core), replace=False)
    h = prep.texel_mm
    size = float(np.ptp(prep.vertices, axis=0).max())
    r_max = r_max_mm or min(36.0 * h, 0.4 * size)
    edges = np.linspace(h, r_max, n_bins + 1)
    acc = np.zeros((n_bins, 3))
    cnt = np.zeros(n_bins)
    ne = len(prep.ext_point)
    pts = prep.ext_point[: prep.n_core]
    for s in src:
        e = np.zeros((ne, 3))
        e[s] = 1.0 / prep.ext_area[s]
        b = relight(model, e).texel
        r = np.linalg.norm(pts - prep.ext_point[s], axis=1)
        k = np.digitize(r, edges) - 1
        ok = (k >= 0) & (k < n_bins)
        np.add.at(acc, k[ok], b[ok])
        cnt += np.bincount(k[ok], minlength=n_bins)
    good = cnt > 0
    centre = 0.5 * (edges[1:] + edges[:-1])
    area = np.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
    return RadialProfile(centre[good], acc[good] / cnt[good, None], area[good], int(len(src)))


@dataclass(frozen=True)
class SSSFit:
    """Principled inputs: ``base_color`` (3,) (scene-linear, channel c = primary c),
    ``radius_mm`` (3,) (Subsurface Radius with Subsurface Scale 0.001 m/mm), ``ior``; the fit's
    energy-weighted relative rms residual per channel ``rel_rms`` and the medium it implies."""

    base_color: tuple[float, float, float]
    radius_mm: tuple[float, float, float]
    ior: float
    rel_rms: tuple[float, float, float]
    sigma_s_prime: tuple[float, float, float]
    sigma_a: tuple[float, float, float]

    def to_json(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def fit_random_walk(profile: RadialProfile, eta: float) -> SSSFit:
    """Least squares per channel over (logit A, log r): residual
    √(2π r Δr) · (R_rw(r) − R_model(r)) — the radiosity error each annulus carries under a
    uniform irradiance, so near and far field count by their energy."""
    from scipy.optimize import least_squares

    w = np.sqrt(profile.area_mm2)
    base, rad, rel = [], [], []
    for c in range(3):
        target = profile.rd[:, c]

        def res(x, c=c, target=target):
            a = 1.0 / (1.0 + np.exp(-x[0]))
            rd = rw_profile(profile.r_mm, np.full(3, a), np.full(3, np.exp(x[1])))[:, c]
            return w * (rd - target)

        best = None
        for a0 in (0.3, 0.7, 0.95):
            for r0 in (1.0, 10.0, 60.0):
                x0 = np.array([np.log(a0 / (1 - a0)), np.log(r0)])
                sol = least_squares(res, x0, method="lm", x_scale=[1.0, 1.0])
                if best is None or sol.cost < best.cost:
                    best = sol
        a = float(1.0 / (1.0 + np.exp(-best.x[0])))
        base.append(a)
        rad.append(float(np.exp(best.x[1])))
        rel.append(float(np.linalg.norm(best.fun) / np.linalg.norm(w * target)))
    ssp, sa = rw_medium(np.array(base), np.array(rad))
    return SSSFit(
        tuple(base), tuple(rad), float(eta), tuple(rel), tuple(map(float, ssp)),
        tuple(map(float, sa)),
    )  # fmt: skip


def fit_model(model: HierarchicalBSSRDF, **profile_kw) -> tuple[SSSFit, RadialProfile]:
    prof = model_radial_profile(model, **profile_kw)
    return fit_random_walk(prof, model.eta), prof
