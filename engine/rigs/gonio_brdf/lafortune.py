"""The Lafortune BRDF (thesis §2.4.4, §5.2.1; Lafortune et al. 1997) in pbrt's convention.

    f(wi, wo) = kd / π + Σ_j [Cx_j·wi_x·wo_x + Cy_j·wi_y·wo_y + Cz_j·wi_z·wo_z] ^ n_j

per colour channel (RGB or XYZ, three values each), in the local shading frame (z = the
normal). A lobe whose base (the bracket) is not positive contributes 0 — pbrt's
``Spectrum::Pow`` (pbrt-v1 ``core/color.h``: ``c > 0 ? pow(c, e) : 0``), so a base of exactly
0 gives 0 even for n = 0. The thesis writes the diffuse term as ``k_d`` (= ρ_d/π, its eq. in
§2.4.4); the rig file follows pbrt and stores the reflectance ``kd`` = ρ_d.

Forward-reflective lobes have Cx = Cy < 0 (the mirror of wo is (−wo_x, −wo_y, wo_z)),
retro-reflective ones Cx = Cy > 0; Cx ≠ Cy is anisotropic (thesis §2.4.4).

The rig-file table (docs/gonio-brdf.md): ``kd = [r, g, b]`` and ``[[lobes]]`` tables each with
``cx``, ``cy``, ``cz``, ``n`` as three-value lists; :meth:`LafortuneModel.from_table` checks it
and :meth:`LafortuneModel.to_table` writes it back unchanged.

All numpy: the engine runs in Blender's Python.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import BadInput

LOBE_KEYS = ("cx", "cy", "cz", "n")

# pbrt-v1 src/materials/bluepaint.cpp (Pharr & Humphreys; a Lafortune et al. 1997 fit of a
# blue paint, three lobes, RGB). pbrt passes ``xy`` as both Cx and Cy, ``z`` as Cz, ``e`` as n
# and ``diffuse`` as R of ``Lafortune(R, 3, xy, xy, z, e)`` whose f adds R·INV_PI.
PBRT_V1_BLUEPAINT: dict[str, Any] = {
    "kd": [0.3094, 0.39667, 0.70837],
    "lobes": [
        {
            "cx": [0.870567, 0.857255, 0.670982],
            "cy": [0.870567, 0.857255, 0.670982],
            "cz": [0.803624, 0.774290, 0.586674],
            "n": [21.820103, 18.597755, 7.472717],
        },
        {
            "cx": [-0.451218, -0.406681, -0.477976],
            "cy": [-0.451218, -0.406681, -0.477976],
            "cz": [0.023123, 0.017625, 0.227295],
            "n": [2.774499, 2.581499, 3.677653],
        },
        {
            "cx": [-1.031545, -1.029426, -1.026588],
            "cy": [-1.031545, -1.029426, -1.026588],
            "cz": [0.706734, 0.696530, 0.687715],
            "n": [66.899060, 63.767912, 57.489181],
        },
    ],
}


@dataclass(frozen=True)
class LafortuneLobe:
    """One lobe: per-channel Cx, Cy, Cz and exponent n, each of shape (channels,)."""

    cx: np.ndarray
    cy: np.ndarray
    cz: np.ndarray
    n: np.ndarray


@dataclass(frozen=True)
class LafortuneModel:
    """kd (the diffuse reflectance ρ_d, shape (channels,)) and the lobes."""

    kd: np.ndarray
    lobes: tuple[LafortuneLobe, ...]

    @property
    def channels(self) -> int:
        return int(self.kd.shape[0])

    @classmethod
    def from_table(cls, table: Mapping[str, Any], where: str = "material") -> LafortuneModel:
        """Build from a rig-file table; every problem is reported at once (BadInput)."""
        problems: list[str] = []
        kd = _channel_values(table.get("kd"), f"{where}.kd", problems)
        lobes_in = table.get("lobes", [])
        if not isinstance(lobes_in, list | tuple):
            problems.append(f"{where}.lobes: {lobes_in!r} is not a list of lobe tables")
            lobes_in = []
        lobes = []
        for j, lobe in enumerate(lobes_in):
            key = f"{where}.lobes[{j}]"
            if not isinstance(lobe, Mapping):
                problems.append(f"{key}: {lobe!r} is not a table with cx, cy, cz, n")
                continue
            unknown = sorted(set(lobe) - set(LOBE_KEYS))
            if unknown:
                problems.append(f"{key}: unknown keys {unknown}; allowed: {list(LOBE_KEYS)}")
            vals = {k: _channel_values(lobe.get(k), f"{key}.{k}", problems) for k in LOBE_KEYS}
            if vals["n"] is not None and np.any(vals["n"] < 0):
                problems.append(f"{key}.n: {lobe.get('n')!r} must be >= 0 in every channel")
            lobes.append(vals)
        if problems:
            raise BadInput(problems)
        assert kd is not None
        return cls(kd=kd, lobes=tuple(LafortuneLobe(**v) for v in lobes))

    def to_table(self) -> dict[str, Any]:
        """The rig-file table (plain lists of floats)."""
        return {
            "kd": [float(v) for v in self.kd],
            "lobes": [
                {k: [float(v) for v in getattr(lobe, k)] for k in LOBE_KEYS} for lobe in self.lobes
            ],
        }


def _channel_values(value: Any, key: str, problems: list[str]) -> np.ndarray | None:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
        problems.append(f"{key}: {value!r} must be three finite numbers (one per channel)")
        return None
    return arr


def lobe_base(lobe: LafortuneLobe, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """The bracket Cx·wi_x·wo_x + Cy·wi_y·wo_y + Cz·wi_z·wo_z, shape (..., channels)."""
    p = wi * wo  # (..., 3): the three products of components
    return p[..., 0:1] * lobe.cx + p[..., 1:2] * lobe.cy + p[..., 2:3] * lobe.cz


def lobe_value(lobe: LafortuneLobe, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """base^n where base > 0, else 0 (pbrt's rule), shape (..., channels)."""
    base = lobe_base(lobe, wi, wo)
    positive = base > 0
    return np.where(positive, np.power(np.where(positive, base, 1.0), lobe.n), 0.0)


def evaluate(
    model: LafortuneModel, wi: np.ndarray, wo: np.ndarray, one_sided: bool = True
) -> np.ndarray:
    """f(wi, wo) for direction pairs in the shading frame: arrays (..., 3) → (..., channels).

    ``one_sided``: 0 unless both directions are above the surface (wi_z > 0 and wo_z > 0) —
    the rig only sees the upper side. ``False`` is pbrt's ``Lafortune::f`` itself, which does
    not test hemispheres (pbrt's ``BSDF::f`` keeps it for any pair on one side of the
    geometric normal).
    """
    wi = np.asarray(wi, dtype=float)
    wo = np.asarray(wo, dtype=float)
    wi, wo = np.broadcast_arrays(wi, wo)
    f = np.broadcast_to(model.kd / math.pi, wi.shape[:-1] + (model.channels,)).copy()
    for lobe in model.lobes:
        f += lobe_value(lobe, wi, wo)
    if one_sided:
        f *= ((wi[..., 2] > 0) & (wo[..., 2] > 0))[..., None]
    return f


def normalised_phong_lobe(rho_s: np.ndarray | float, n: np.ndarray | float) -> LafortuneLobe:
    """A forward lobe −Cx = −Cy = Cz = C with C^n = ρ_s·(n+2)/(2π) (Lafortune 1997, §4).

    Its base is C·cos α (α: angle between wi and the mirror of wo); at normal incidence its
    directional albedo is exactly ρ_s (∫ (n+2)/(2π) cos^(n+1) θ dω = 1 over the hemisphere),
    below ρ_s elsewhere (part of the lobe falls under the horizon): a lobe that conserves
    energy when kd + ρ_s ≤ 1.
    """
    rho = np.broadcast_to(np.asarray(rho_s, dtype=float), (3,))
    nn = np.broadcast_to(np.asarray(n, dtype=float), (3,))
    c = np.power(rho * (nn + 2.0) / (2.0 * math.pi), 1.0 / nn)
    return LafortuneLobe(cx=-c, cy=-c.copy(), cz=c.copy(), n=nn.copy())


def hemisphere_quadrature(n_theta: int = 64, n_phi: int = 128) -> tuple[np.ndarray, np.ndarray]:
    """Directions (N, 3) and weights (N,) for ∫ g(w) cos θ dω over the upper hemisphere.

    Gauss-Legendre in μ = cos θ on (0, 1) (exact for polynomials in μ of degree ≤ 2·n_theta−1)
    times the periodic trapezoid rule in φ (exact for trigonometric polynomials of degree <
    n_phi); the weights include the cos θ factor.
    """
    x, w = np.polynomial.legendre.leggauss(n_theta)
    mu = 0.5 * (x + 1.0)
    w_mu = 0.5 * w
    phi = (np.arange(n_phi) + 0.5) * (2.0 * math.pi / n_phi)
    mu_g, phi_g = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(np.maximum(0.0, 1.0 - mu_g**2))
    dirs = np.stack([s * np.cos(phi_g), s * np.sin(phi_g), mu_g], axis=-1).reshape(-1, 3)
    weights = (w_mu[:, None] * mu_g * (2.0 * math.pi / n_phi)).reshape(-1)
    return dirs, weights


def directional_albedo(
    model: LafortuneModel, wo: np.ndarray, n_theta: int = 64, n_phi: int = 128
) -> np.ndarray:
    """ρ(wo) = ∫ f(wi, wo) cos θi dωi over the upper hemisphere, per channel: (..., channels)."""
    dirs, weights = hemisphere_quadrature(n_theta, n_phi)
    wo = np.asarray(wo, dtype=float)
    f = evaluate(model, dirs, wo[..., None, :])  # (..., N, channels)
    return np.einsum("...nc,n->...c", f, weights)
