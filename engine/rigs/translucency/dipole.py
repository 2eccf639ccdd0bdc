"""The dipole diffusion approximation of Jensen et al. 2001 (thesis §2.4.5, figs. 2.9-2.11).

``R_d(r)`` is the radiosity (radiant exitance) at distance ``r`` on the surface of a homogeneous,
optically thick half-space for unit flux entering at the origin (thesis fig. 2.11: "the
radiosity at a distance r in a plane, due to unit incident power at the origin"). Units: per-mm
coefficients, ``r`` in mm, ``R_d`` in mm⁻² (W/mm² per W). It is the model the hierarchical
BSSRDF is compared against and the synthetic path of §7.3 starts from; the ground truth of the
rig is :mod:`.transport`, not this.

The media of Jensen et al. 2001 (Table 1; the same numbers as pbrt's
``GetMediumScatteringProperties``) are in :data:`JENSEN_MEDIA`, σ′s and σa in mm⁻¹ for the R,
G, B channels. Jensen measured them with η = 1.3; the thesis (fig. 2.11) evaluates marble with
η = 1.5, and so does :data:`JENSEN_MEDIA` (``eta`` is a key, override it freely).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

JENSEN_MEDIA: dict[str, dict[str, tuple[float, float, float] | float]] = {
    # name: sigma_s_prime_per_mm (R, G, B), sigma_a_per_mm (R, G, B), eta
    "apple": {"sigma_s_prime": (2.29, 2.39, 1.97), "sigma_a": (0.0030, 0.0034, 0.046)},
    "chicken1": {"sigma_s_prime": (0.15, 0.21, 0.38), "sigma_a": (0.015, 0.077, 0.19)},
    "chicken2": {"sigma_s_prime": (0.19, 0.25, 0.32), "sigma_a": (0.018, 0.088, 0.20)},
    "cream": {"sigma_s_prime": (7.38, 5.47, 3.15), "sigma_a": (0.0002, 0.0028, 0.0163)},
    "ketchup": {"sigma_s_prime": (0.18, 0.07, 0.03), "sigma_a": (0.061, 0.97, 1.45)},
    "marble": {"sigma_s_prime": (2.19, 2.62, 3.00), "sigma_a": (0.0021, 0.0041, 0.0071)},
    "potato": {"sigma_s_prime": (0.68, 0.70, 0.55), "sigma_a": (0.0024, 0.0090, 0.12)},
    "skim_milk": {"sigma_s_prime": (0.70, 1.22, 1.90), "sigma_a": (0.0014, 0.0025, 0.0142)},
    "skin1": {"sigma_s_prime": (0.74, 0.88, 1.01), "sigma_a": (0.032, 0.17, 0.48)},
    "skin2": {"sigma_s_prime": (1.09, 1.59, 1.79), "sigma_a": (0.013, 0.070, 0.145)},
    "whole_milk": {"sigma_s_prime": (2.55, 3.21, 3.77), "sigma_a": (0.0011, 0.0024, 0.014)},
}
for _name, _m in JENSEN_MEDIA.items():
    _m["eta"] = 1.5 if _name == "marble" else 1.3
del _name, _m


def Fdr(eta: ArrayLike) -> np.ndarray:
    """Diffuse Fresnel reflectance, the polynomial fit of thesis fig. 2.10 (Egan & Hilgeman):
    ``F_dr = -1.440/η² + 0.710/η + 0.668 + 0.0636 η`` (fit for η > 1)."""
    e = np.asarray(eta, dtype=float)
    return -1.440 / e**2 + 0.710 / e + 0.668 + 0.0636 * e


def _dipole_terms(sigma_s_prime, sigma_a, eta):
    sp = np.asarray(sigma_s_prime, float)
    sa = np.asarray(sigma_a, float)
    st = sp + sa  # σ′t
    alpha = sp / st  # α′
    fdr = Fdr(eta)
    a = (1 + fdr) / (1 - fdr)
    zr = 1.0 / st
    zv = zr + 4.0 * a / (3.0 * st)  # z_r + 4AD with D = 1/(3σ′t)
    s_tr = np.sqrt(3.0 * sa * st)
    return alpha, zr, zv, s_tr


def dipole_Rd(
    r_mm: ArrayLike, sigma_s_prime: ArrayLike, sigma_a: ArrayLike, eta: ArrayLike
) -> np.ndarray:
    """Diffuse reflectance ``R_d(r)`` of the dipole (thesis §2.4.5, Jensen 2001 eq. 4).

    ``R_d = α′/(4π) [z_r (1 + σ_tr d_r) e^{-σ_tr d_r}/d_r³ + z_v (1 + σ_tr d_v) e^{-σ_tr d_v}/d_v³]``
    with ``d_r = √(r² + z_r²)``, ``d_v = √(r² + z_v²)``.

    Parameters
    ----------
    r_mm : array_like
        Distances on the surface from the point of entry, mm.
    sigma_s_prime, sigma_a : array_like
        Reduced scattering and absorption coefficients, mm⁻¹; broadcast against ``r_mm``
        (three wavelengths: pass ``r[..., None]`` and ``(3,)`` arrays).
    eta : array_like
        Relative index of refraction (medium / outside), > 1.

    Returns
    -------
    numpy.ndarray
        ``R_d`` in mm⁻² (radiosity in W/mm² per W of flux entering at the origin).

    Examples
    --------
    >>> float(dipole_Rd(1.0, 1.0, 0.01, 1.3))  # doctest: +ELLIPSIS
    0.0300...
    """
    alpha, zr, zv, s_tr = _dipole_terms(sigma_s_prime, sigma_a, eta)
    r = np.asarray(r_mm, float)
    dr = np.sqrt(r**2 + zr**2)
    dv = np.sqrt(r**2 + zv**2)
    real = zr * (1 + s_tr * dr) * np.exp(-s_tr * dr) / dr**3
    virt = zv * (1 + s_tr * dv) * np.exp(-s_tr * dv) / dv**3
    return alpha / (4 * np.pi) * (real + virt)


def total_diffuse_reflectance(alpha_prime: ArrayLike, eta: ArrayLike) -> np.ndarray:
    """Total diffuse reflectance of the dipole, ``∫ R_d(r) 2πr dr`` in closed form (Jensen 2001
    eq. 5): ``R_d = α′/2 (1 + e^{-4/3 A √(3(1-α′))}) e^{-√(3(1-α′))}``.

    It depends only on the reduced albedo ``α′ = σ′s/σ′t`` and ``η`` (through A).

    Examples
    --------
    >>> round(float(total_diffuse_reflectance(1.0, 1.3)), 12)
    1.0
    """
    a_p = np.asarray(alpha_prime, float)
    fdr = Fdr(eta)
    a = (1 + fdr) / (1 - fdr)
    s = np.sqrt(3.0 * (1.0 - a_p))
    return 0.5 * a_p * (1.0 + np.exp(-4.0 / 3.0 * a * s)) * np.exp(-s)


def media_names() -> tuple[str, ...]:
    return tuple(JENSEN_MEDIA)
