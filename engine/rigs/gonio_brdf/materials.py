"""Ground-truth materials of the gonio BRDF rig: Mitsuba BSDFs and their exact spectral truth.

:func:`register_plugins` adds the Python BSDF ``acqlab_lafortune`` (thesis §2.4.4 in pbrt's
convention, :mod:`.lafortune`): ``f = kd/π + Σ_j (Cx wi_x wo_x + Cy wi_y wo_y + Cz wi_z wo_z)^n``
per channel, a base ≤ 0 giving 0, one-sided (0 unless wi_z > 0 and wo_z > 0); ``eval``
returns ``f·cos θo`` as Mitsuba expects. Colour in spectral variants:

- ``kd`` goes through Mitsuba's ``srgb`` texture (its rgb2spec upsampling, as any Mitsuba
  reflectance given in RGB);
- the lobes are evaluated per channel in RGB and combined *linearly* in the basis
  ``B_c(λ) = P_c(λ) / Σ_c' P_c'(λ)`` of Mitsuba's upsampled primaries ``P_c = srgb(e_c)``
  (:func:`.spectra.primary_basis`). A lobe's value is not a reflectance in [0, 1] (peaks
  reach tens), so the srgb texture cannot take it; rgb2spec is not linear either, so
  upsampling the lobe sum would not equal the sum of upsampled lobes. A fixed linear basis is
  exact for linearity: the spectral BRDF is ``kd(λ)/π + Σ_c lobes_c(wi, wo)·B_c(λ)``. The
  normalisation Σ B_c = 1 keeps a grey lobe grey (the raw primaries sum to 1.97 at 380 nm).
  In RGB variants the lobes are the channels themselves.

Sampling: cosine-weighted hemisphere (pdf consistent with ``sample``); the rig's ``direct``
integrator with a point light only calls ``eval``/``eval_pdf``.

:func:`mitsuba_bsdf` maps a rig-file material table to a Mitsuba BSDF dict:

- ``gloss_model = "lafortune"``: ``kd`` (linear Rec. 709 RGB in [0, 1]) and ``lobes``
  (:meth:`.LafortuneModel.from_table`); the spectral ``reflectance`` key is not used.
- ``"roughplastic"``: ``diffuse_reflectance`` = the spectral ``reflectance`` (irregular),
  GGX ``alpha`` = ``roughness`` (default 0.1), ``int_ior`` from ``specular`` s (Blender's
  convention: F0 = 0.08·s, ior = (1 + √F0)/(1 − √F0); s = 0.5 ↔ 1.5, the default).
- ``"principled"``: ``base_color`` = the spectral reflectance, ``roughness``, ``specular``.
- a table with ``second`` (a nested material table, the bust's patina) → ``blendbsdf`` of
  the two with weight = the mesh attribute ``vertex_weight`` (0: the material itself, 1: the
  second); ``weight_texture`` must be "" or "vertex_weight".

:func:`true_brdf_xyz` evaluates the *same* BSDFs (built from the same dicts) per wavelength
node in a spectral variant and integrates with D50 and the CIE 1931 CMFs
(docs/gonio-brdf-interfaces.md): the model's space, a Lambertian of reflectance ρ giving
XYZ_D50(ρ)/π. These functions set the process-wide Mitsuba variant to a spectral one when the
current variant is not spectral.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import BadInput
from . import spectra
from .lafortune import LafortuneModel

PLUGIN = "acqlab_lafortune"
GLOSS_MODELS = ("lafortune", "roughplastic", "principled", "diffuse")
WEIGHT_ATTRIBUTE = "vertex_weight"
_REGISTERED: set[str] = set()


def specular_to_ior(specular: float) -> float:
    """Blender/Disney ``specular`` → index of refraction (F0 = 0.08·s)."""
    f0 = 0.08 * float(specular)
    if not 0.0 < f0 < 1.0:
        raise BadInput(f"material.specular: {specular!r} must be in (0, 12.5)")
    r = math.sqrt(f0)
    return (1 + r) / (1 - r)


# ------------------------------------------------------------------------------ the plugin


def register_plugins(mi) -> None:
    """Register ``acqlab_lafortune`` for the current variant (idempotent)."""
    variant = mi.variant()
    if variant in _REGISTERED:
        return
    import drjit as dr

    coeffs = [
        [float(x) for x in mi.srgb_model_fetch(mi.ScalarColor3f(*e))]
        for e in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    ]
    spectral = bool(mi.is_spectral)
    rgb = bool(mi.is_rgb)

    def primary(c, lam):
        v = (c[0] * lam + c[1]) * lam + c[2]
        return dr.maximum(0.0, 0.5 * v * dr.rsqrt(v * v + 1.0) + 0.5)

    class LafortuneBSDF(mi.BSDF):
        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.kd = props["reflectance"]
            lobes = json.loads(props["lobes"]) if "lobes" in props else []
            self.lobes = [tuple([float(x) for x in lobe[k]] for k in "xyzn") for lobe in lobes]
            flags = (
                mi.BSDFFlags.DiffuseReflection
                | mi.BSDFFlags.GlossyReflection
                | mi.BSDFFlags.FrontSide
            )
            self.m_flags = flags
            self.m_components = [flags]

        def _value(self, si, wo, active):
            wi = si.wi
            cos_i = mi.Frame3f.cos_theta(wi)
            cos_o = mi.Frame3f.cos_theta(wo)
            ok = active & (cos_i > 0) & (cos_o > 0)
            px, py, pz = wi.x * wo.x, wi.y * wo.y, wi.z * wo.z
            chan = [mi.Float(0.0), mi.Float(0.0), mi.Float(0.0)]
            for cx, cy, cz, n in self.lobes:
                for c in range(3):
                    base = cx[c] * px + cy[c] * py + cz[c] * pz
                    pos = base > 0
                    chan[c] += dr.select(pos, dr.power(dr.select(pos, base, 1.0), n[c]), 0.0)
            if spectral:
                lam = si.wavelengths
                b = [primary(coeffs[c], lam) for c in range(3)]
                total = b[0] + b[1] + b[2]
                lobe = (chan[0] * b[0] + chan[1] * b[1] + chan[2] * b[2]) / total
            elif rgb:
                lobe = mi.Color3f(chan[0], chan[1], chan[2])
            else:  # monochromatic variants: the luminance of the lobes
                lobe = mi.Spectrum(0.2126 * chan[0] + 0.7152 * chan[1] + 0.0722 * chan[2])
            f = self.kd.eval(si, ok) * dr.inv_pi + lobe
            return dr.select(ok, f * cos_o, 0.0), ok

        def eval(self, ctx, si, wo, active=True):
            return self._value(si, wo, active)[0]

        def pdf(self, ctx, si, wo, active=True):
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0)
            return dr.select(ok, mi.warp.square_to_cosine_hemisphere_pdf(wo), 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def sample(self, ctx, si, sample1, sample2, active=True):
            wo = mi.warp.square_to_cosine_hemisphere(sample2)
            pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
            value, ok = self._value(si, wo, active)
            ok = ok & (pdf > 0)
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = wo
            bs.pdf = dr.select(ok, pdf, 0.0)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.GlossyReflection)
            bs.sampled_component = mi.UInt32(0)
            return bs, dr.select(ok, value / dr.select(ok, pdf, 1.0), 0.0)

        def traverse(self, callback):
            pass

        def to_string(self):
            return f"AcqlabLafortune[lobes={len(self.lobes)}]"

    mi.register_bsdf(PLUGIN, lambda props: LafortuneBSDF(props))
    _REGISTERED.add(variant)


# ------------------------------------------------------------------------------ rig tables


def _where(material: dict) -> str:
    return f"materials[{material.get('name', '?')!r}]"


def lafortune_model(material: dict) -> LafortuneModel:
    model = LafortuneModel.from_table(
        {"kd": material.get("kd"), "lobes": material.get("lobes", [])}, _where(material)
    )
    if np.any((model.kd < 0) | (model.kd > 1)):
        raise BadInput(f"{_where(material)}.kd: {material.get('kd')!r} must be in [0, 1]")
    return model


def single_bsdf(material: dict, rig_root: Path | None) -> dict:
    """The BSDF dict of one material table, ignoring any ``second`` material."""
    where = _where(material)
    model = material.get("gloss_model", "lafortune")
    if model == "lafortune":
        m = lafortune_model(material)
        lobes = [
            {"x": list(lb.cx), "y": list(lb.cy), "z": list(lb.cz), "n": list(lb.n)}
            for lb in m.lobes
        ]
        return {
            "type": PLUGIN,
            "reflectance": {"type": "srgb", "color": [float(v) for v in m.kd]},
            "lobes": json.dumps(lobes),
        }
    refl = spectra.reflectance(
        material.get("reflectance", "colourchecker:dark skin"), rig_root, f"{where}.reflectance"
    )
    if model == "diffuse":
        return {"type": "diffuse", "reflectance": spectra.irregular(refl)}
    rough = float(material.get("roughness", 0.1))
    spec = float(material.get("specular", 0.5))
    if not 0.0 < rough <= 1.0:
        raise BadInput(f"{where}.roughness: {rough!r} must be in (0, 1]")
    if model == "roughplastic":
        return {
            "type": "roughplastic",
            "distribution": "ggx",
            "alpha": rough,
            "int_ior": specular_to_ior(spec),
            "diffuse_reflectance": spectra.irregular(refl),
        }
    if model == "principled":
        if not 0.0 <= spec <= 1.0:
            raise BadInput(f"{where}.specular: {spec!r} must be in [0, 1]")
        return {
            "type": "principled",
            "base_color": spectra.irregular(refl),
            "roughness": rough,
            "specular": spec,
        }
    raise BadInput(f"{where}.gloss_model: {model!r}; allowed: {list(GLOSS_MODELS)}")


def mitsuba_bsdf(material: dict, rig_root: Path | None = None) -> dict:
    """A Mitsuba BSDF dict for one rig-file material table (module doc)."""
    second = material.get("second")
    if not second:
        return single_bsdf(material, rig_root)
    wt = material.get("weight_texture", "") or WEIGHT_ATTRIBUTE
    if wt != WEIGHT_ATTRIBUTE:
        raise BadInput(
            f"{_where(material)}.weight_texture: {wt!r}; allowed: '' or {WEIGHT_ATTRIBUTE!r} "
            "(the object's vertex weights; weight images are not supported yet)"
        )
    if not isinstance(second, dict):
        raise BadInput(f"{_where(material)}.second: {second!r} is not a material table")
    return {
        "type": "blendbsdf",
        "weight": {"type": "mesh_attribute", "name": WEIGHT_ATTRIBUTE},
        "bsdf_0": single_bsdf(material, rig_root),
        "bsdf_1": single_bsdf({"name": f"{material.get('name', '?')}.second", **second}, rig_root),
    }


# ------------------------------------------------------------------------------ the truth


def spectral_mitsuba(variant: str | None = None):
    """``(mi, dr)`` in a spectral variant: ``variant`` (auto/llvm/scalar/cuda or a full name;
    an RGB name is taken in its spectral flavour), or the best usable one."""
    from ...sim.runtime import mitsuba

    return mitsuba(None if variant in (None, "auto") else variant, "spectral")


def _eval_spectral(bsdf_dict: dict, wi: np.ndarray, wo: np.ndarray, variant=None) -> np.ndarray:
    """f(λ; wi, wo) (N, 71) of a BSDF dict at the grid nodes (eval / cos θo)."""
    mi, dr = spectral_mitsuba(variant)
    register_plugins(mi)
    bsdf = mi.load_dict(bsdf_dict)
    wl = np.concatenate([spectra.WAVELENGTHS_NM, spectra.WAVELENGTHS_NM[-1:]]).reshape(-1, 4)
    g = len(wl)  # 18 groups of 4 wavelengths
    wi = np.asarray(wi, float).reshape(-1, 3)
    wo = np.asarray(wo, float).reshape(-1, 3)
    n = len(wi)
    ctx = mi.BSDFContext()
    if mi.variant().startswith("scalar"):
        out = np.zeros((n, g, 4))
        for i in range(n):
            for k in range(g):
                si = mi.SurfaceInteraction3f()
                si.wi = mi.Vector3f(*wi[i])
                si.n = mi.Normal3f(0, 0, 1)
                si.sh_frame = mi.Frame3f(
                    mi.Vector3f(1, 0, 0), mi.Vector3f(0, 1, 0), mi.Vector3f(0, 0, 1)
                )
                si.wavelengths = mi.Spectrum(*wl[k])
                v = bsdf.eval(ctx, si, mi.Vector3f(*wo[i]))
                out[i, k] = [float(v[j]) for j in range(4)]
    else:
        wi_l = np.repeat(wi, g, axis=0).astype(np.float32)
        wo_l = np.repeat(wo, g, axis=0).astype(np.float32)
        wl_l = np.tile(wl, (n, 1)).astype(np.float32)
        si = dr.zeros(mi.SurfaceInteraction3f, n * g)
        si.wi = mi.Vector3f(wi_l[:, 0], wi_l[:, 1], wi_l[:, 2])
        si.n = mi.Normal3f(0, 0, 1)
        si.sh_frame = mi.Frame3f(mi.Vector3f(1, 0, 0), mi.Vector3f(0, 1, 0), mi.Vector3f(0, 0, 1))
        si.wavelengths = mi.Spectrum(*[mi.Float(wl_l[:, j]) for j in range(4)])
        v = bsdf.eval(ctx, si, mi.Vector3f(wo_l[:, 0], wo_l[:, 1], wo_l[:, 2]))
        out = np.stack([np.array(v[j], dtype=float) for j in range(4)], axis=1).reshape(n, g, 4)
    f = out.reshape(n, -1)[:, : spectra.WAVELENGTHS_NM.size]
    cos_o = wo[:, 2]
    ok = (cos_o > 0) & (wi[:, 2] > 0)
    return np.where(ok[:, None], f / np.where(ok, cos_o, 1.0)[:, None], 0.0)


def spectral_brdf(
    material: dict,
    rig_root: Path | None,
    wi: np.ndarray,
    wo: np.ndarray,
    weight: np.ndarray | float | None = None,
    variant: str | None = None,
) -> np.ndarray:
    """The true spectral BRDF f(λ; wi, wo), (N, 71) (1/sr), local frame z = normal.

    ``weight`` (N,) or scalar: the mix with the ``second`` material ((1 − w)·f₀ + w·f₁, as
    ``blendbsdf``); ignored (the material alone) when the table has no ``second``.
    """
    f0 = _eval_spectral(single_bsdf(material, rig_root), wi, wo, variant)
    second = material.get("second")
    if not second or weight is None:
        return f0
    f1 = _eval_spectral(
        single_bsdf({"name": f"{material.get('name', '?')}.second", **second}, rig_root),
        wi,
        wo,
        variant,
    )
    w = np.broadcast_to(np.asarray(weight, float).reshape(-1), (len(f0),))[:, None]
    return (1.0 - w) * f0 + w * f1


def true_brdf_xyz(
    material: dict,
    rig_root: Path | None,
    wi: np.ndarray,
    wo: np.ndarray,
    weight: np.ndarray | float | None = None,
    variant: str | None = None,
) -> np.ndarray:
    """(N, 3) the true BRDF in the model's space: XYZ under D50, perfect diffuser Y = 1."""
    f = spectral_brdf(material, rig_root, wi, wo, weight, variant)
    return spectra.integrate(f[:, None, :], spectra.d50(), spectra.cmfs())


def spectro_45_0(
    material: dict,
    rig_root: Path | None,
    weight: float | None = None,
    variant: str | None = None,
) -> np.ndarray:
    """(71,) the reflectance factor π·f(λ; 45°/0°) (light at 45°, detector on the normal)."""
    s = math.sqrt(0.5)
    wi = np.array([[s, 0.0, s]])
    wo = np.array([[0.0, 0.0, 1.0]])
    return math.pi * spectral_brdf(material, rig_root, wi, wo, weight, variant)[0]


def lafortune_spectral_numpy(material: dict, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """The Lafortune truth in numpy (the plugin's formula): (N, 71), for tests and checks."""
    from .lafortune import evaluate

    m = lafortune_model(material)
    kd = spectra.srgb_to_spectrum(m.kd)
    lobes_only = LafortuneModel(kd=np.zeros(3), lobes=m.lobes)
    lob = evaluate(lobes_only, wi, wo)  # (N, 3), one-sided
    ok = ((np.asarray(wi)[..., 2] > 0) & (np.asarray(wo)[..., 2] > 0))[..., None]
    return ok * kd / math.pi + spectra.lobe_rgb_to_spectrum(lob)


__all__: list[Any] = [
    "mitsuba_bsdf",
    "register_plugins",
    "true_brdf_xyz",
    "spectro_45_0",
    "spectral_brdf",
]
