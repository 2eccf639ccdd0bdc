"""A Blender Principled BSDF fitted to a Lafortune BRDF, and the XYZ → Blender colour matrix.

No bpy: the extension calls this when it imports a model folder; tests call it directly.

**The Blender BSDF modelled here** is Cycles' Principled BSDF (Blender 4.x/5.0, "Principled
v2") with Metallic, Transmission, Coat, Sheen, Subsurface and Emission at 0, Specular Tint
white, Specular IOR Level 0.5 (IOR used as is), Anisotropic 0, Diffuse Roughness 0 and
``distribution = "GGX"`` (single scattering; the default "Multiscatter GGX" adds energy this
model does not have). Read from Cycles' ``kernel/closure/bsdf_microfacet.h`` and
``kernel/svm/closure.h``:

    f(wi, wo) = (1 − A(μo)) · base / π                             (Lambert, layered below)
              + D(h) · G2(wi, wo) · F(wi·h) / (4 μi μo)              (the dielectric layer)

- ``D``: GGX with α = roughness² (``alpha = sqr(roughness)``);
- ``G2`` = 1 / (1 + Λ(μi) + Λ(μo)), Λ(μ) = (√(1 + α² tan²θ) − 1)/2 (height-correlated Smith);
- ``F``: the generalised Schlick Fresnel of Principled v2 with ``exponent = −ior``, F0 =
  F0(ior), F90 = 1, which is the real dielectric Fresnel ``fresnel_dielectric_cos`` remapped
  from [F0(ior), 1] onto [F0, F90] — with white tint exactly the dielectric Fresnel;
- ``A(μo)``, the layer's albedo estimate that attenuates the diffuse base
  (``bsdf_microfacet_estimate_albedo``): F0 + (1 − F0) · s(r, μo, ior) with s from the table
  ``ggx_gen_schlick_ior_s`` = ∫ D G · s_real / ∫ D G (the interpolation factor averaged over
  the lobe; Cycles' comment: the lookup assumes the microfacet lobe itself has albedo 1). Here
  s is integrated directly (fixed stratified GGX-distributed half vectors), not read from the
  16³ table: it differs from Cycles only by that table's linear interpolation.

**The spec colour**: the layer is achromatic in Blender's scene-linear RGB, i.e. ∝ the
scene-linear white, which :func:`xyz_d50_to_scene_linear` maps from the D50 white: so in the
model's XYZ the specular term is ``spec · D50_WHITE``.

**The fit** (:func:`fit_principled`): base colour (3, XYZ reflectance), roughness and IOR by
``scipy.optimize.least_squares`` over a fixed set of direction pairs (:func:`fit_directions`:
32 view × 768 light directions, Fibonacci-spaced, equal solid angle), residuals
cos θi · (f_Blender − f_Lafortune) (the reflected radiance per unit normal irradiance) per XYZ channel; reported as the relative RMS
``rel_rms = √(Σ res² / Σ (cos θi f_L)²)``.

**Colour**: :func:`xyz_d50_to_scene_linear` = M_ocio · Bradford(D50 → D65): the model's XYZ
(D50 PCS, white Y = 1) adapted to D65 with the Bradford transform, then CIE XYZ D65 → the
active OCIO config's ``scene_linear`` role, the matrix read from the config itself
(:func:`ocio_xyz_d65_to_scene_linear`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .lafortune import LafortuneModel, evaluate

D50_WHITE = np.array([0.9642, 1.0, 0.8249])  # ICC PCS D50
D65_WHITE = np.array([0.3127 / 0.3290, 1.0, (1.0 - 0.3127 - 0.3290) / 0.3290])  # CIE xy
BRADFORD = np.array(
    [[0.8951, 0.2664, -0.1614], [-0.7502, 1.7135, 0.0367], [0.0389, -0.0685, 1.0296]]
)
# IEC 61966-2-1 XYZ (D65) → linear Rec.709: the fallback when a config cannot be read.
XYZ_D65_TO_REC709 = np.array(
    [
        [3.2409699, -1.5373832, -0.4986108],
        [-0.9692436, 1.8759675, 0.0415551],
        [0.0556301, -0.2039770, 1.0569715],
    ]
)
ROUGHNESS_BOUNDS = (0.03, 1.0)
IOR_BOUNDS = (1.001, 20.0)


# -- the Blender BSDF -------------------------------------------------------------------------


def fresnel_dielectric_cos(cosi: np.ndarray, eta: np.ndarray | float) -> np.ndarray:
    """Cycles' ``fresnel_dielectric_cos`` (unpolarised, light from the outside)."""
    c = np.abs(cosi)
    g = eta * eta - 1.0 + c * c
    pos = g > 0
    g = np.sqrt(np.where(pos, g, 0.0))
    a = (g - c) / (g + c)
    b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0)
    return np.where(pos, 0.5 * a * a * (1.0 + b * b), 1.0)


def f0_from_ior(eta: float) -> float:
    return ((eta - 1.0) / (eta + 1.0)) ** 2


def ggx_d(alpha: float, cos_h: np.ndarray) -> np.ndarray:
    a2 = alpha * alpha
    c2 = cos_h * cos_h
    return a2 / (math.pi * (1.0 + c2 * (a2 - 1.0)) ** 2)


def ggx_lambda(alpha: float, mu: np.ndarray) -> np.ndarray:
    mu = np.clip(mu, 1e-9, 1.0)
    tan2 = (1.0 - mu * mu) / (mu * mu)
    return 0.5 * (np.sqrt(1.0 + alpha * alpha * tan2) - 1.0)


def specular(roughness: float, ior: float, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """The dielectric layer D G2 F / (4 μi μo) (…,), 0 below either horizon."""
    alpha = roughness * roughness
    mi_, mo = wi[..., 2], wo[..., 2]
    h = wi + wo
    h = h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-12)
    g = 1.0 / (1.0 + ggx_lambda(alpha, mi_) + ggx_lambda(alpha, mo))
    f = fresnel_dielectric_cos((wi * h).sum(-1), ior)
    val = ggx_d(alpha, h[..., 2]) * g * f / (4.0 * np.maximum(mi_ * mo, 1e-12))
    return np.where((mi_ > 0) & (mo > 0), val, 0.0)


_XI = None


def _stratified(n1: int = 32, n2: int = 64) -> tuple[np.ndarray, np.ndarray]:
    global _XI
    if _XI is None or _XI[0].shape != (n1 * n2,):
        a, b = np.meshgrid((np.arange(n1) + 0.5) / n1, (np.arange(n2) + 0.5) / n2, indexing="ij")
        _XI = (a.ravel(), b.ravel())
    return _XI


def layer_albedo(roughness: float, ior: float, mu_o: np.ndarray) -> np.ndarray:
    """A(μo) = F0 + (1 − F0)·s, s = ∫ D G s_real / ∫ D G over the GGX lobe (see module)."""
    alpha = roughness * roughness
    x1, x2 = _stratified()
    # half vectors distributed as D(h) cos θh: tan²θh = α² ξ / (1 − ξ)
    t2 = alpha * alpha * x1 / (1.0 - x1)
    ch = 1.0 / np.sqrt(1.0 + t2)
    sh = np.sqrt(np.maximum(0.0, 1.0 - ch * ch))
    ph = 2.0 * math.pi * x2
    h = np.stack([sh * np.cos(ph), sh * np.sin(ph), ch], axis=-1)  # (M, 3)
    mu_o = np.atleast_1d(np.asarray(mu_o, float))
    so = np.sqrt(np.maximum(0.0, 1.0 - mu_o**2))
    wo = np.stack([so, np.zeros_like(so), mu_o], axis=-1)  # (N, 3)
    oh = wo @ h.T  # (N, M)
    wi_z = 2.0 * oh * ch[None] - mu_o[:, None]
    ok = (oh > 0) & (wi_z > 0)
    # estimator weight of ∫ D G (…) (wo·h) / (μo cos θh) with h ~ D cos θh
    w = np.where(ok, oh / (mu_o[:, None] * ch[None]), 0.0)
    lam_o = ggx_lambda(alpha, mu_o)[:, None]
    g = 1.0 / (1.0 + ggx_lambda(alpha, np.where(ok, wi_z, 1.0)) + lam_o)
    f0 = f0_from_ior(ior)
    s_real = np.clip((fresnel_dielectric_cos(oh, ior) - f0) / (1.0 - f0), 0.0, 1.0)
    den = (w * g).sum(-1)
    s = np.where(den > 0, (w * g * s_real).sum(-1) / np.maximum(den, 1e-300), 1.0)
    return f0 + (1.0 - f0) * s


def principled_xyz(
    base_xyz: np.ndarray, roughness: float, ior: float, wi: np.ndarray, wo: np.ndarray
) -> np.ndarray:
    """The modelled Principled BSDF in the model's XYZ: (N, 3) for pairs (N, 3)."""
    # A depends on μo only: evaluate it once per distinct view elevation
    mu, inverse = np.unique(np.clip(wo[:, 2], 1e-6, 1.0), return_inverse=True)
    a = layer_albedo(roughness, ior, mu)[inverse.ravel()]
    up = (wi[:, 2] > 0) & (wo[:, 2] > 0)
    diffuse = ((1.0 - a) * up)[:, None] * np.asarray(base_xyz)[None] / math.pi
    return diffuse + specular(roughness, ior, wi, wo)[:, None] * D50_WHITE[None]


# -- the fit ---------------------------------------------------------------------------------


def fibonacci_hemisphere(n: int, mu_min: float = 0.0) -> np.ndarray:
    """``n`` directions on the upper hemisphere with μ = cos θ in (mu_min, 1], equal areas."""
    k = np.arange(n) + 0.5
    mu = 1.0 - (1.0 - mu_min) * k / n
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    s = np.sqrt(np.maximum(0.0, 1.0 - mu * mu))
    return np.stack([s * np.cos(phi), s * np.sin(phi), mu], axis=-1)


def fit_directions(n_view: int = 32, n_light: int = 768) -> tuple[np.ndarray, np.ndarray]:
    """The fixed pairs (N, 3) × 2: every view direction (θo ≤ 80°) × every light direction."""
    wo = fibonacci_hemisphere(n_view, mu_min=math.cos(math.radians(80.0)))
    wi = fibonacci_hemisphere(n_light)
    return np.repeat(wi[None], len(wo), 0).reshape(-1, 3), np.repeat(wo, len(wi), 0)


@dataclass(frozen=True)
class PrincipledFit:
    """Fitted Principled parameters of one cluster (base colour in the model's XYZ)."""

    base_xyz: np.ndarray
    roughness: float
    ior: float
    rel_rms: float  # √(Σ res² / Σ (cos θi f_L)²) over the fit's pairs
    nfev: int

    def to_json(self) -> dict:
        return {
            "base_xyz": [float(v) for v in self.base_xyz],
            "roughness": self.roughness,
            "ior": self.ior,
            "rel_rms": self.rel_rms,
            "nfev": self.nfev,
        }


def fit_principled(model: LafortuneModel, pairs=None) -> PrincipledFit:
    """Least-squares Principled parameters for one Lafortune model in XYZ (see module)."""
    from scipy.optimize import least_squares

    wi, wo = pairs if pairs is not None else fit_directions()
    target = evaluate(model, wi, wo)
    sw = np.maximum(wi[:, 2], 0.0)[:, None]
    # starts: the roughness of a Blinn-Phong lobe equivalent to the sharpest Lafortune lobe
    # (exponent about 4 n on the half vector: α ≈ √(2 / (4n + 2))), and two broad ones
    starts = [0.3, 0.7]
    if model.lobes:
        n_max = float(max(np.max(lobe.n) for lobe in model.lobes))
        starts.insert(0, (2.0 / (4.0 * n_max + 2.0)) ** 0.25)

    def residual(x):
        return ((principled_xyz(x[:3], x[3], x[4], wi, wo) - target) * sw).ravel()

    lo = [0.0, 0.0, 0.0, ROUGHNESS_BOUNDS[0], IOR_BOUNDS[0]]
    hi = [np.inf, np.inf, np.inf, ROUGHNESS_BOUNDS[1], IOR_BOUNDS[1]]
    sol = None
    for r0 in starts:
        x0 = np.concatenate([np.maximum(model.kd, 0.0) / 0.95, [r0, 1.5]])
        x0 = np.clip(x0, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
        s_ = least_squares(residual, x0, bounds=(lo, hi), x_scale=[0.1, 0.1, 0.1, 0.1, 0.5])
        if sol is None or s_.cost < sol.cost:
            sol = s_
    norm = float(np.sqrt(((target * sw) ** 2).sum()))
    rel = float(np.sqrt((sol.fun**2).sum()) / norm) if norm > 0 else 0.0
    return PrincipledFit(
        base_xyz=sol.x[:3].copy(),
        roughness=float(sol.x[3]),
        ior=float(sol.x[4]),
        rel_rms=rel,
        nfev=int(sol.nfev),
    )


# -- colour ----------------------------------------------------------------------------------


def bradford(src_white: np.ndarray, dst_white: np.ndarray) -> np.ndarray:
    """The von Kries adaptation in the Bradford cone space, XYZ(src) → XYZ(dst)."""
    s = BRADFORD @ np.asarray(src_white, float)
    d = BRADFORD @ np.asarray(dst_white, float)
    return np.linalg.inv(BRADFORD) @ np.diag(d / s) @ BRADFORD


class OcioUnsupported(ValueError):
    """The config uses a transform this reader does not turn into a matrix."""


_TAG = re.compile(r"!<(\w+)>\s*(\{.*\})?")


def _parse_config(text: str):
    roles: dict[str, str] = {}
    spaces: dict[str, dict] = {}
    views: dict[str, dict] = {}
    default_view = None
    section = None
    block: dict | None = None
    key = None
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].rstrip() if not raw.lstrip().startswith("- !<") else raw
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        s = line.strip()
        if indent == 0:
            section, block, key = s.split(":", 1)[0], None, None
            if section == "default_view_transform":
                default_view = s.split(":", 1)[1].strip()
            continue
        if section == "roles" and indent == 2 and ":" in s:
            k, v = s.split(":", 1)
            roles[k.strip()] = v.strip()
            continue
        if section in ("colorspaces", "display_colorspaces", "view_transforms"):
            if s.startswith("- !<ColorSpace>") or s.startswith("- !<ViewTransform>"):
                block = {"display": section == "display_colorspaces", "transforms": {}}
                key = None
                continue
            if block is None:
                continue
            if s.startswith("name:"):
                name = s[5:].strip()
                (views if section == "view_transforms" else spaces)[name] = block
                block["name"] = name
            elif s.startswith("aliases:"):
                block["aliases"] = [a.strip() for a in s[8:].strip(" []").split(",")]
            elif re.match(r"(to|from)_(scene_|display_)?reference:", s):
                key, rest = s.split(":", 1)
                m = _TAG.search(rest)
                block["transforms"][key] = (
                    []
                    if m and m.group(1) == "GroupTransform"
                    else [(m.group(1), m.group(2) or "") if m else ("?", rest)]
                )
            elif s.startswith("- !<") and key is not None:
                m = _TAG.search(s)
                block["transforms"][key].append((m.group(1), m.group(2) or ""))
            elif not s.startswith("children:"):
                key = None
    return roles, spaces, views, default_view


def _field(body: str, name: str) -> str | None:
    m = re.search(rf"\b{name}:\s*(\[[^\]]*\]|[^,}}]+)", body)
    return m.group(1).strip() if m else None


class _Config:
    def __init__(self, path: Path):
        self.path = Path(path)
        self.roles, self.spaces, self.views, self.default_view = _parse_config(
            self.path.read_text(encoding="utf-8")
        )

    def space(self, name: str) -> dict:
        name = self.roles.get(name, name)
        if name in self.spaces:
            return self.spaces[name]
        for sp in self.spaces.values():
            if name in sp.get("aliases", []):
                return sp
        raise OcioUnsupported(f"{self.path}: no colour space {name!r}")

    def transform(self, steps, depth: int = 0) -> np.ndarray:
        m = np.eye(3)
        for kind, body in steps:
            if kind == "MatrixTransform":
                vals = [float(v) for v in _field(body, "matrix").strip("[]").split(",")]
                t = np.array(vals).reshape(4, 4)[:3, :3]
            elif kind == "FileTransform" and str(_field(body, "src")).endswith(".spimtx"):
                rows = (self.path.parent / "luts" / _field(body, "src")).read_text().split()
                t = np.array([float(v) for v in rows]).reshape(3, 4)[:, :3]
            elif kind == "ColorSpaceTransform":
                src, dst = _field(body, "src"), _field(body, "dst")
                t = np.linalg.inv(self.to_scene_ref(dst, depth + 1)) @ self.to_scene_ref(
                    src, depth + 1
                )
            else:
                raise OcioUnsupported(f"{self.path}: {kind} {body} is not a matrix")
            if _field(body, "direction") == "inverse":
                t = np.linalg.inv(t)
            m = t @ m
        return m

    def to_scene_ref(self, name: str, depth: int = 0) -> np.ndarray:
        """Matrix: colour space ``name`` → the scene reference."""
        if depth > 8:
            raise OcioUnsupported(f"{self.path}: colour spaces refer to each other in a loop")
        sp = self.space(name)
        tr = sp["transforms"]
        if sp["display"]:
            view = self.views.get(self.default_view or "")
            if view is None or "from_scene_reference" not in view["transforms"]:
                raise OcioUnsupported(f"{self.path}: no default view transform to a display")
            disp_from_scene = self.transform(view["transforms"]["from_scene_reference"], depth)
            if "to_display_reference" in tr:
                to_disp = self.transform(tr["to_display_reference"], depth)
            elif "from_display_reference" in tr:
                to_disp = np.linalg.inv(self.transform(tr["from_display_reference"], depth))
            else:
                to_disp = np.eye(3)  # the display reference itself
            return np.linalg.inv(disp_from_scene) @ to_disp
        for k in ("to_scene_reference", "to_reference"):
            if k in tr:
                return self.transform(tr[k], depth)
        for k in ("from_scene_reference", "from_reference"):
            if k in tr:
                return np.linalg.inv(self.transform(tr[k], depth))
        return np.eye(3)  # the reference space


def ocio_xyz_d65_to_scene_linear(config_path: str | Path) -> np.ndarray:
    """CIE XYZ (D65) → the config's ``scene_linear`` role, from the config's own transforms.

    The XYZ colour space is the role ``cie_xyz_d65_interchange`` (OCIO 2.2 configs, Blender
    4.x/5.0), else a colour space named or aliased ``Linear CIE-XYZ D65``/``XYZ``. Raises
    :class:`OcioUnsupported` where a transform on the way is not a matrix.
    """
    cfg = _Config(Path(config_path))
    xyz = None
    for name in ("cie_xyz_d65_interchange", "Linear CIE-XYZ D65", "XYZ"):
        try:
            cfg.space(name)
            xyz = name
            break
        except OcioUnsupported:
            continue
    if xyz is None:
        raise OcioUnsupported(f"{config_path}: no CIE XYZ D65 colour space")
    a = cfg.to_scene_ref(xyz)
    b = cfg.to_scene_ref("scene_linear")
    return np.linalg.inv(b) @ a


def xyz_d50_to_scene_linear(config_path: str | Path | None) -> tuple[np.ndarray, str]:
    """The matrix model XYZ (D50) → Blender scene-linear RGB, and where it came from.

    ``Bradford(D50 → D65)`` then :func:`ocio_xyz_d65_to_scene_linear` of ``config_path``; with
    no readable config, the IEC 61966-2-1 matrix to linear Rec.709 (the source says so).
    """
    adapt = bradford(D50_WHITE, D65_WHITE)
    if config_path is not None:
        try:
            m = ocio_xyz_d65_to_scene_linear(config_path)
            return m @ adapt, f"OCIO config {config_path} (scene_linear), Bradford D50→D65"
        except (OSError, OcioUnsupported, ValueError, TypeError, AttributeError) as exc:
            note = f"fallback ({exc}): "
    else:
        note = "fallback (no config): "
    return XYZ_D65_TO_REC709 @ adapt, note + "IEC 61966-2-1 linear Rec.709, Bradford D50→D65"


# -- Diffuse + Glossy (GGX) ------------------------------------------------------------------
#
# The second Blender form: Add Shader of a Diffuse BSDF (roughness 0: Lambert, colour ``base``)
# and a Glossy BSDF (distribution GGX, single scattering, colour ``spec``), both colours free
# per channel. Cycles' Glossy BSDF has no Fresnel (its colour multiplies D G2 / (4 μi μo)), so
# it follows a Lafortune lobe, which has none either, better than the Principled layer does:
#
#     f(wi, wo) = base / π + spec · D(h) G2(wi, wo) / (4 μi μo)
#
# For a fixed roughness the model is linear in (base_k, spec_k) per channel: each channel is a
# two-unknown non-negative least-squares problem, solved in closed form; the roughness is a
# one-dimensional search (grid, then bounded Brent). Same residual and pairs as the Principled
# fit.


def glossy_ggx(roughness: float, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """Cycles' Glossy BSDF (GGX, colour 1) without the cosine: D G2 / (4 μi μo), (N,)."""
    alpha = roughness * roughness
    mi_, mo = wi[..., 2], wo[..., 2]
    h = wi + wo
    h = h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-12)
    g = 1.0 / (1.0 + ggx_lambda(alpha, mi_) + ggx_lambda(alpha, mo))
    val = ggx_d(alpha, h[..., 2]) * g / (4.0 * np.maximum(mi_ * mo, 1e-12))
    return np.where((mi_ > 0) & (mo > 0), val, 0.0)


def diffuse_glossy_xyz(base_xyz, spec_xyz, roughness: float, wi, wo) -> np.ndarray:
    """The Diffuse + Glossy model in the model's XYZ: (N, 3)."""
    up = ((wi[:, 2] > 0) & (wo[:, 2] > 0))[:, None]
    diffuse = up * np.asarray(base_xyz)[None] / math.pi
    return diffuse + glossy_ggx(roughness, wi, wo)[:, None] * np.asarray(spec_xyz)[None]


def _nnls2(a: np.ndarray, b: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """min ‖x a + z b − y‖² over x, z ≥ 0 (closed form): (x, z, residual²)."""
    aa, bb, ab, ay, by, yy = a @ a, b @ b, a @ b, a @ y, b @ y, y @ y
    best = (0.0, 0.0, yy)
    det = aa * bb - ab * ab
    cands = []
    if det > 1e-300:
        x, z = (ay * bb - by * ab) / det, (by * aa - ay * ab) / det
        if x >= 0 and z >= 0:
            cands.append((x, z))
    if aa > 0:
        cands.append((max(ay / aa, 0.0), 0.0))
    if bb > 0:
        cands.append((0.0, max(by / bb, 0.0)))
    for x, z in cands:
        r2 = yy - 2 * (x * ay + z * by) + x * x * aa + z * z * bb + 2 * x * z * ab
        if r2 < best[2]:
            best = (x, z, max(r2, 0.0))
    return best


@dataclass(frozen=True)
class DiffuseGlossyFit:
    """Fitted Diffuse + Glossy parameters of one cluster (colours in the model's XYZ)."""

    base_xyz: np.ndarray
    spec_xyz: np.ndarray
    roughness: float
    rel_rms: float

    def to_json(self) -> dict:
        return {
            "model": "diffuse_glossy",
            "base_xyz": [float(v) for v in self.base_xyz],
            "spec_xyz": [float(v) for v in self.spec_xyz],
            "roughness": self.roughness,
            "rel_rms": self.rel_rms,
        }


def fit_diffuse_glossy(model: LafortuneModel, pairs=None) -> DiffuseGlossyFit:
    """Least-squares Diffuse + Glossy (GGX) for one Lafortune model in XYZ (see above)."""
    from scipy.optimize import minimize_scalar

    wi, wo = pairs if pairs is not None else fit_directions()
    target = evaluate(model, wi, wo)
    sw = np.maximum(wi[:, 2], 0.0)
    up = ((wi[:, 2] > 0) & (wo[:, 2] > 0)).astype(float)
    a = sw * up / math.pi
    ys = [target[:, k] * sw for k in range(3)]
    norm = float(np.sqrt(sum(y @ y for y in ys)))

    def solve(r):
        b = sw * glossy_ggx(r, wi, wo)
        sols = [_nnls2(a, b, y) for y in ys]
        return sols, sum(s[2] for s in sols)

    grid = np.geomspace(ROUGHNESS_BOUNDS[0], ROUGHNESS_BOUNDS[1], 24)
    costs = [solve(r)[1] for r in grid]
    i = int(np.argmin(costs))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    r_best, c_best = float(grid[i]), costs[i]
    if hi > lo:
        res = minimize_scalar(
            lambda r: solve(r)[1], bounds=(lo, hi), method="bounded", options={"xatol": 1e-4}
        )
        if res.fun < c_best:
            r_best, c_best = float(res.x), float(res.fun)
    sols, cost = solve(r_best)
    rel = float(np.sqrt(cost) / norm) if norm > 0 else 0.0
    return DiffuseGlossyFit(
        base_xyz=np.array([s[0] for s in sols]),
        spec_xyz=np.array([s[1] for s in sols]),
        roughness=r_best,
        rel_rms=rel,
    )


def fit_clusters(models: list[LafortuneModel], pairs=None) -> list[dict]:
    """The Blender approximation of every cluster, JSON-able, for ``model.json``'s
    ``results["blender_principled"]``: per cluster the better (smaller ``rel_rms``) of

    - ``{"model": "principled", "base_xyz", "roughness", "ior", "rel_rms", "nfev"}`` (the
      Principled BSDF, :func:`fit_principled`) and
    - ``{"model": "diffuse_glossy", "base_xyz", "spec_xyz", "roughness", "rel_rms"}`` (Diffuse
      + Glossy GGX, :func:`fit_diffuse_glossy`),

    each with ``"alternative"``: the other fit's ``rel_rms``. Colours are the model's XYZ (D50
    PCS); the extension converts them to scene-linear RGB at import.
    """
    pairs = pairs if pairs is not None else fit_directions()
    out = []
    for m in models:
        p = fit_principled(m, pairs).to_json()
        p["model"] = "principled"
        dg = fit_diffuse_glossy(m, pairs).to_json()
        best, other = (dg, p) if dg["rel_rms"] < p["rel_rms"] else (p, dg)
        best["alternative"] = {"model": other["model"], "rel_rms": other["rel_rms"]}
        out.append(best)
    return out
