"""Photon emission and transport through a luminaire, in numpy on Mitsuba's ray API (§6.2).

The physics of the measurement shortcut (``docs/light-source.md``, "The photon pass"):
emitters sampled by power, Lambertian triangles and cone-limited point lights, then wavefronts
of photons bounced on mirrors, GGX rough conductors (Walter et al. 2007), dielectrics (exact
unpolarised Fresnel) and diffuse surfaces until they escape. Splatting the escaping photons
into the filter positions is :mod:`photon_pass`.
"""

from __future__ import annotations

import math

import numpy as np

from ...errors import BadInput
from ...sim.meshes import cast_rays, triangle_mesh
from ...units import MM2_TO_M2
from .luminaire_geometry import MAT_CODES, LuminaireGeometry, luminaire_geometry
from .luminaires import point_solid_angle_factor

MAX_DEPTH = 8


def _intersector(mi, geom: LuminaireGeometry):
    """A Mitsuba scene holding all triangles as one mesh; returns ``f(o, d) -> (t, prim)``."""
    if len(geom.faces) == 0:
        return lambda o, d: (np.full(len(o), np.inf), np.zeros(len(o), np.int64))
    mesh = triangle_mesh(mi, "luminaire", geom.vertices, geom.faces)
    scene = mi.load_dict({"type": "scene", "luminaire": mesh})
    return lambda o, d: cast_rays(mi, scene, o, d)


# ---------------------------------------------------------------------------------------------
# sampling helpers (numpy)


def _frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two tangents completing unit normals ``n`` (Duff et al. 2017)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t1 = np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], 1)
    t2 = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], 1)
    return t1, t2


def _local_to_world(n: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    t1, t2 = _frame(n)
    return t1 * x[:, None] + t2 * y[:, None] + n * z[:, None]


def _cosine_dirs(n: np.ndarray, r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    rad = np.sqrt(r1)
    ph = 2 * math.pi * r2
    return _local_to_world(n, rad * np.cos(ph), rad * np.sin(ph), np.sqrt(np.maximum(0, 1 - r1)))


def _fresnel(cos_i: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unpolarised Fresnel reflectance and ``cos θ_t`` (``eta = n_i/n_t``); F = 1 at TIR."""
    sin2t = eta**2 * np.maximum(0.0, 1 - cos_i**2)
    tir = sin2t >= 1
    cos_t = np.sqrt(np.maximum(0.0, 1 - sin2t))
    rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    return np.where(tir, 1.0, 0.5 * (rs * rs + rp * rp)), cos_t


def _smith_g1(cos_v: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    c2 = np.clip(cos_v**2, 1e-12, 1.0)
    return 2.0 / (1.0 + np.sqrt(1.0 + alpha**2 * (1 - c2) / c2))


# ---------------------------------------------------------------------------------------------
# scattering, one material each; they update the new directions ``nd``, the powers ``w``, the
# survivors ``alive`` and the side ``side`` (+1 incoming, −1 transmitted) in place


class _Hits:
    """The photons of one wavefront that hit a triangle, with the local geometry."""

    def __init__(self, geom: LuminaireGeometry, d: np.ndarray, prim: np.ndarray, r: np.ndarray):
        self.geom, self.d, self.prim, self.r = geom, d, prim, r
        self.mat = geom.mat[prim]
        n = geom.normals[prim]
        self.cos = np.einsum("ij,ij->i", d, n)
        self.nf = np.where((self.cos < 0)[:, None], n, -n)  # normal on the incoming side
        self.cos1 = np.abs(self.cos)
        self.nd = d.copy()
        self.alive = np.zeros(len(d), bool)
        self.side = np.ones(len(d))


def _mirror(h: _Hits, w: np.ndarray, sel: np.ndarray) -> None:
    h.nd[sel] = h.d[sel] + 2 * h.cos1[sel, None] * h.nf[sel]
    w[sel] *= h.geom.refl[h.prim[sel]]
    h.alive |= sel


def _rough_conductor(h: _Hits, w: np.ndarray, sel: np.ndarray) -> None:
    """GGX: sample ``D(m) cos θm``, weight ``R·G·|i·m|/(|i·n| cos θm)`` (Walter et al. 2007)."""
    r = h.r
    al = h.geom.alpha[h.prim[sel]]
    nn = h.nf[sel]
    tan2 = al * al * r[sel, 0] / np.maximum(1 - r[sel, 0], 1e-12)
    cm = 1 / np.sqrt(1 + tan2)
    sm = np.sqrt(np.maximum(0, 1 - cm * cm))
    ph = 2 * math.pi * r[sel, 1]
    m = _local_to_world(nn, sm * np.cos(ph), sm * np.sin(ph), cm)
    wi = -h.d[sel]
    wim = np.einsum("ij,ij->i", wi, m)
    wo = 2 * wim[:, None] * m - wi
    won = np.einsum("ij,ij->i", wo, nn)
    ok = (won > 0) & (wim > 0)
    gg = _smith_g1(h.cos1[sel], al) * _smith_g1(won, al)
    fac = np.where(ok, gg * np.abs(wim) / (h.cos1[sel] * cm), 0.0)
    h.nd[sel] = wo
    w[sel] *= h.geom.refl[h.prim[sel]] * fac[:, None]
    h.alive[np.flatnonzero(sel)[ok]] = True


def _dielectric(h: _Hits, w: np.ndarray, sel: np.ndarray) -> None:
    """Reflect with probability F (exact unpolarised Fresnel), else refract; TIR reflects."""
    ior = h.geom.ior[h.prim[sel]]
    eta = np.where(h.cos[sel] < 0, 1.0 / ior, ior)  # entering against the normal
    f, cos_t = _fresnel(h.cos1[sel], eta)
    refl = h.r[sel, 0] < f
    dd, nn = h.d[sel], h.nf[sel]
    h.nd[sel] = np.where(
        refl[:, None],
        dd + 2 * h.cos1[sel, None] * nn,
        eta[:, None] * dd + (eta * h.cos1[sel] - cos_t)[:, None] * nn,
    )
    h.side[sel] = np.where(refl, 1.0, -1.0)
    h.alive |= sel


def _diffuse(h: _Hits, w: np.ndarray, sel: np.ndarray) -> None:
    h.nd[sel] = _cosine_dirs(h.nf[sel], h.r[sel, 0], h.r[sel, 1])
    w[sel] *= h.geom.refl[h.prim[sel]]
    h.alive |= sel


_SCATTER = (
    (MAT_CODES["mirror"], _mirror),
    (MAT_CODES["rough_conductor"], _rough_conductor),
    (MAT_CODES["dielectric"], _dielectric),
    (MAT_CODES["diffuse"], _diffuse),
)


class Photons:
    """Emission and transport of photon wavefronts through a luminaire (§6.2, fig. 6.2)."""

    def __init__(self, mi, desc: dict, offset: np.ndarray, max_depth: int = MAX_DEPTH) -> None:
        self.geom = luminaire_geometry(desc, offset)
        self.intersect = _intersector(mi, self.geom)
        self.max_depth = int(max_depth)
        self.eps = 1e-4 * self.geom.extent
        g = self.geom
        emit = np.flatnonzero(g.mat == MAT_CODES["emitter"])
        p_tri = math.pi * g.areas[emit, None] * MM2_TO_M2 * g.radiance[emit]  # (K, 3) W
        p_pts = [
            point_solid_angle_factor(q["cone_deg"], q["blend_deg"])
            * np.asarray(q["intensity"], float)
            for q in g.points
        ]
        # an IES point emitter ([luminaire] source = "ies") is the last source, if there is one
        from .ies import emitter_from_desc

        self.ies = emitter_from_desc(desc, offset)
        p_ies = [np.full(3, self.ies.power_w)] if self.ies is not None else []
        self.src_power = np.concatenate(
            [p_tri, np.array(p_pts).reshape(-1, 3), np.array(p_ies).reshape(-1, 3)]
        )  # (K+P[+1], 3)
        self.emit_faces = emit
        mean = self.src_power.mean(axis=1)
        self.total_power = self.src_power.sum(axis=0)  # (3,) W
        self.total_mean = float(mean.sum())
        if not self.total_mean > 0:
            raise BadInput(f"luminaire {desc.get('name')!r}: the emitters give off no power")
        self.cdf = np.cumsum(mean) / self.total_mean
        self.cdf[-1] = 1.0
        self.src_prob = mean / self.total_mean
        # every photon has the same RGB ratio: grey reflectors and one emitter chromaticity
        grey = np.all(np.ptp(g.refl[np.isin(g.mat, [1, 2, 4])], axis=1) == 0) if len(g.mat) else 1
        chroma = self.src_power / np.maximum(mean, 1e-300)[:, None]
        self.one_colour = bool(grey) and bool(np.all(np.ptp(chroma[mean > 0], axis=0) < 1e-12))

    # emission --------------------------------------------------------------------------------
    def emit(self, rng: np.random.Generator, n: int, n_total: int):
        """``n`` photons of a run of ``n_total``: origins, directions, powers (W, (n, 3)).

        A source is drawn with probability ∝ its mean power; every photon then carries
        ``P_source/(p_source·n_total)``, scaled by a point light's profile.
        """
        r = rng.random((n, 5))
        src = np.minimum(np.searchsorted(self.cdf, r[:, 0], side="right"), len(self.cdf) - 1)
        o = np.empty((n, 3))
        d = np.empty((n, 3))
        w = self.src_power[src] / (self.src_prob[src] * n_total)[:, None]
        tri = src < len(self.emit_faces)
        all_tri = bool(tri.all())
        sl = slice(None) if all_tri else np.flatnonzero(tri)
        if all_tri or np.any(tri):
            o[sl], d[sl] = self._emit_triangles(src[sl], r[sl])
        if all_tri:
            return o, d, w
        ies = src >= len(self.emit_faces) + len(self.geom.points)
        pts = ~tri & ~ies
        if np.any(pts):
            o[pts], d[pts], w[pts] = self._emit_points(rng, src[pts], n_total)
        if np.any(ies):  # the IES distribution, importance-sampled by its table (ies.py)
            o[ies] = self.ies.position
            d[ies], ratio = self.ies.sample(rng, int(ies.sum()))
            w[ies] *= ratio[:, None]
        return o, d, w

    def _emit_triangles(self, src: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Area-uniform points on the emitting triangles, cosine-weighted directions."""
        g = self.geom
        fi = self.emit_faces[src]
        f = g.faces[fi]
        a, b, c = g.vertices[f[:, 0]], g.vertices[f[:, 1]], g.vertices[f[:, 2]]
        su = np.sqrt(r[:, 1])
        bary_b = (su * (1 - r[:, 2]))[:, None]
        bary_c = (su * r[:, 2])[:, None]
        nrm = g.normals[fi]
        o = a + bary_b * (b - a) + bary_c * (c - a) + self.eps * nrm
        return o, _cosine_dirs(nrm, r[:, 3], r[:, 4])

    def _emit_points(self, rng: np.random.Generator, src: np.ndarray, n_total: int):
        """Directions uniform in each point light's cone, weighted by its linear blend."""
        g = self.geom
        rr = rng.random((len(src), 2))
        idx = src - len(self.emit_faces)
        pos = np.array([q["position"] for q in g.points])[idx]
        axis = np.array([q["direction"] for q in g.points])[idx]
        cone = np.radians([q["cone_deg"] for q in g.points])[idx]
        blend = np.radians([q["blend_deg"] for q in g.points])[idx]
        cos_c = np.cos(cone)
        ct = 1 - rr[:, 0] * (1 - cos_c)
        st = np.sqrt(np.maximum(0, 1 - ct * ct))
        ph = 2 * math.pi * rr[:, 1]
        d = _local_to_world(axis, st * np.cos(ph), st * np.sin(ph), ct)
        theta = np.arccos(np.clip(ct, -1, 1))
        a0 = cone - blend
        prof = np.where(theta <= a0, 1.0, (cone - theta) / np.maximum(blend, 1e-12))
        # uniform in the cone: pdf 1/Ω_c; src_power holds ∫ I w dω, so rescale by the ratio.
        om_c = 2 * math.pi * (1 - cos_c)
        i_pts = np.array([q["intensity"] for q in g.points], float)[idx]
        w = (i_pts * (prof * om_c)[:, None]) / (self.src_prob[src] * n_total)[:, None]
        return pos, d, w

    # transport -------------------------------------------------------------------------------
    def trace(self, rng: np.random.Generator, o: np.ndarray, d: np.ndarray, w: np.ndarray):
        """Transport to escape; returns escaping ``(o, d, w)`` with ``d_z > 0`` and the power
        lost at ``max_depth``. Russian roulette from bounce 3 on the throughput relative to
        the emitted power."""
        out_o, out_d, out_w = [], [], []
        w_ref = np.max(w, axis=1)
        lost = 0.0
        for depth in range(self.max_depth + 1):
            if len(o) == 0:
                break
            t, prim = self.intersect(o, d)
            hit = np.isfinite(t)
            esc = ~hit & (d[:, 2] > 0)
            out_o.append(o[esc])
            out_d.append(d[esc])
            out_w.append(w[esc])
            if depth == self.max_depth:
                lost += float(w[hit].mean(axis=1).sum())
                break
            o, d, w, t, prim, w_ref = o[hit], d[hit], w[hit], t[hit], prim[hit], w_ref[hit]
            o, d, w, w_ref = self._bounce(rng, depth, o, d, w, t, prim, w_ref)
        cat = lambda x: np.concatenate(x) if x else np.zeros((0, 3))  # noqa: E731
        return cat(out_o), cat(out_d), cat(out_w), lost

    def _bounce(self, rng, depth, o, d, w, t, prim, w_ref):
        """One bounce of the photons that hit a triangle: scatter, roulette, offset."""
        p = o + t[:, None] * d
        h = _Hits(self.geom, d, prim, rng.random((len(o), 3)))
        for code, scatter in _SCATTER:
            sel = h.mat == code
            if np.any(sel):
                scatter(h, w, sel)
        alive = h.alive
        if depth >= 3:
            q = np.clip(np.max(w, axis=1) / np.maximum(w_ref, 1e-300), 0.0, 1.0)
            survive = h.r[:, 2] < q
            w = w / np.maximum(q, 1e-300)[:, None]
            alive &= survive
        nd = h.nd / np.linalg.norm(h.nd, axis=1)[:, None]
        o = (p + (self.eps * h.side)[:, None] * h.nf)[alive]
        return o, nd[alive], w[alive], w_ref[alive]


def make_photons(mi, desc: dict, offset: np.ndarray, max_depth: int = MAX_DEPTH):
    """:class:`Photons` of a luminaire description, or for a ray file (``"ray_file"`` in the
    description) its smoothed :class:`tm25.RaySource` (free space, no Mitsuba)."""
    if "ray_file" in desc:
        from .tm25 import ray_source

        return ray_source(desc, offset)
    return Photons(mi, desc, offset, max_depth)
