"""Simulated measurements of the filter/screen rig with Mitsuba (thesis §6.2-6.5, fig. 6.2).

Three code paths, all in the light-field frame (mm; S at z = 0, M at z = d, light towards +z;
the luminaire's own frame is shifted by ``(offset_x_mm, offset_y_mm, −distance_mm)``):

:func:`photon_pass`
    The measurement *shortcut*: our own photon tracer on Mitsuba's ray-intersection API
    (wavefronts of photons, physics in numpy). Photons leave the emitters (Lambertian
    triangles: area × radiance proportional, cosine-weighted; points inside their cone), bounce
    on mirrors / rough conductors (GGX, Walter et al. 2007) / diffuse surfaces, reflect or
    refract at dielectrics (exact unpolarised Fresnel, the branch chosen with probability F),
    up to ``max_depth`` bounces (Russian roulette from bounce 3). Each photon that leaves the
    luminaire towards +z crosses S at ``(u, v)``; the board is opaque outside the filters'
    support, so the photon is splatted — box filter: its power divided by the pixel area,
    which estimates the box average that :meth:`synthetic.LambertianDisk.measure` integrates —
    into the pixel of M it reaches, for *every* filter position ``(m, n)`` whose support holds
    ``(u, v)``, weighted by that filter's transmittance. One photon set thus fills all
    positions at once (correlated noise across positions, unbiased per position).
    **Left out**: light the board, the film or the screen sends back towards the luminaire and
    that returns (board back-scatter; inter-reflection screen ↔ board/luminaire), and the
    film's own reflection — the films are ideal absorbers with a transmittance.
:func:`reference_position_render`
    A full Mitsuba ``ptracer`` render of *one* filter position: the luminaire, the film as a
    ``mask`` BSDF (opacity ``1 − T``) in an opaque black board, and either (setup B) the
    diffuse screen seen by the camera of :func:`engine.camera.setup_b_camera`, rectified back
    onto M with the known calibration, or (setup A) a white Lambertian M seen from the front
    by an on-axis pinhole camera whose pixels are M's (``E = π·L/ρ``). The reference of the shortcut.
:func:`ground_truth_irradiance`
    The validation truth: the *original* luminaire (no filter, no board) lighting a white
    Lambertian plane at a distance from S, ``ptracer`` render, ``E = π·L``.

Units: W/m² (images), W (photon power), W/(m²·sr) (radiance). Mitsuba scenes are in mm;
radiance and irradiance are scale-free, point intensities are multiplied by 10⁶ (W/sr at mm
distances gives W/mm²).
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import BadInput
from ...sim.runtime import CancelFn, ProgressFn, check_cancel, mitsuba, report
from ...units import MM2_TO_M2
from .bases import FilterBasis1D, FilterGrid, filter_profile, make_grid
from .luminaires import scale_to_power, triangle_areas, validate_luminaire
from .reconstruction import MeasurementPlane

MAT_CODES = {
    "emitter": 0,
    "mirror": 1,
    "rough_conductor": 2,
    "dielectric": 3,
    "diffuse": 4,
    "absorber": 5,
}
MAX_DEPTH = 8
BATCH = 1 << 19


# ---------------------------------------------------------------------------------------------
# geometry of the luminaire in the light-field frame


@dataclass
class _Geometry:
    vertices: np.ndarray  # (N, 3) float64, light-field frame
    faces: np.ndarray  # (M, 3)
    normals: np.ndarray  # (M, 3) unit, counter-clockwise
    areas: np.ndarray  # (M,) mm²
    mat: np.ndarray  # (M,) MAT_CODES
    refl: np.ndarray  # (M, 3)
    alpha: np.ndarray  # (M,)
    ior: np.ndarray  # (M,)
    radiance: np.ndarray  # (M, 3), emitters only
    points: list[dict]
    shapes: list[dict]  # the shapes, vertices moved into the light-field frame
    extent: float


def _geometry(desc: dict, offset: np.ndarray) -> _Geometry:
    vs, fs, nm, ar, mt, rf, al, io, ra, shapes = [], [], [], [], [], [], [], [], [], []
    base = 0
    for s in desc["shapes"]:
        v = np.asarray(s["vertices"], float) + offset
        f = np.asarray(s["faces"], np.int64)
        a, n = triangle_areas(v, f)
        m = s["material"]
        k = len(f)
        vs.append(v)
        fs.append(f + base)
        base += len(v)
        nm.append(n)
        ar.append(a)
        mt.append(np.full(k, MAT_CODES[m["type"]]))
        rf.append(np.tile(np.asarray(m.get("reflectance", [0, 0, 0]), float), (k, 1)))
        al.append(np.full(k, float(m.get("alpha", 0.0))))
        io.append(np.full(k, float(m.get("ior", 1.0))))
        ra.append(np.tile(np.asarray(m.get("radiance", [0, 0, 0]), float), (k, 1)))
        shapes.append({**s, "vertices": v})
    pts = []
    for q in desc["points"]:
        pts.append({**q, "position": np.asarray(q["position"], float) + offset})
    allv = np.concatenate(vs + [np.array([q["position"] for q in pts]).reshape(-1, 3)])
    extent = float(np.max(np.ptp(allv, axis=0))) if len(allv) > 1 else 1.0
    cat = lambda x, w: np.concatenate(x) if x else np.zeros((0, w))  # noqa: E731
    return _Geometry(
        vertices=cat(vs, 3),
        faces=cat(fs, 3).astype(np.int64),
        normals=cat(nm, 3),
        areas=np.concatenate(ar) if ar else np.zeros(0),
        mat=np.concatenate(mt) if mt else np.zeros(0, int),
        refl=cat(rf, 3),
        alpha=np.concatenate(al) if al else np.zeros(0),
        ior=np.concatenate(io) if io else np.zeros(0),
        radiance=cat(ra, 3),
        points=pts,
        shapes=shapes,
        extent=max(extent, 1.0),
    )


def _intersector(mi, geom: _Geometry):
    """A Mitsuba scene holding all triangles as one mesh; returns ``f(o, d) -> (t, prim)``."""
    if len(geom.faces) == 0:
        return lambda o, d: (np.full(len(o), np.inf), np.zeros(len(o), np.int64))
    mesh = mi.Mesh(
        "luminaire",
        int(len(geom.vertices)),
        int(len(geom.faces)),
        has_vertex_normals=False,
        has_vertex_texcoords=False,
    )
    params = mi.traverse(mesh)
    params["vertex_positions"] = type(params["vertex_positions"])(
        np.ascontiguousarray(geom.vertices, np.float32).ravel()
    )
    params["faces"] = type(params["faces"])(np.ascontiguousarray(geom.faces, np.uint32).ravel())
    params.update()
    scene = mi.load_dict({"type": "scene", "luminaire": mesh})

    def intersect(o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        of = np.ascontiguousarray(o, np.float32)
        df = np.ascontiguousarray(d, np.float32)
        ray = mi.Ray3f(
            mi.Point3f(of[:, 0], of[:, 1], of[:, 2]), mi.Vector3f(df[:, 0], df[:, 1], df[:, 2])
        )
        pi = scene.ray_intersect_preliminary(ray)
        t = np.array(pi.t, dtype=np.float64)
        prim = np.array(pi.prim_index, dtype=np.int64)
        return np.where(np.isfinite(t), t, np.inf), prim

    return intersect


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


class _Photons:
    """Emission and transport of photon wavefronts through a luminaire."""

    def __init__(self, mi, desc: dict, offset: np.ndarray, max_depth: int = MAX_DEPTH) -> None:
        self.geom = _geometry(desc, offset)
        self.intersect = _intersector(mi, self.geom)
        self.max_depth = int(max_depth)
        self.eps = 1e-4 * self.geom.extent
        g = self.geom
        emit = np.flatnonzero(g.mat == MAT_CODES["emitter"])
        p_tri = math.pi * g.areas[emit, None] * MM2_TO_M2 * g.radiance[emit]  # (K, 3) W
        p_pts = []
        for q in g.points:
            from .luminaires import point_solid_angle_factor

            p_pts.append(
                point_solid_angle_factor(q["cone_deg"], q["blend_deg"])
                * np.asarray(q["intensity"], float)
            )
        self.src_power = np.concatenate([p_tri, np.array(p_pts).reshape(-1, 3)])  # (K+P, 3)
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

    def emit(self, rng: np.random.Generator, n: int, n_total: int):
        """``n`` photons of a run of ``n_total``: origins, directions, powers (W, (n, 3))."""
        g = self.geom
        r = rng.random((n, 5))
        src = np.minimum(np.searchsorted(self.cdf, r[:, 0], side="right"), len(self.cdf) - 1)
        o = np.empty((n, 3))
        d = np.empty((n, 3))
        w = self.src_power[src] / (self.src_prob[src] * n_total)[:, None]
        k_tri = len(self.emit_faces)
        tri = src < k_tri
        all_tri = bool(tri.all())
        sl = slice(None) if all_tri else np.flatnonzero(tri)
        if all_tri or np.any(tri):
            fi = self.emit_faces[src[sl]]
            f = g.faces[fi]
            a, b, c = g.vertices[f[:, 0]], g.vertices[f[:, 1]], g.vertices[f[:, 2]]
            rt = r[sl]
            su = np.sqrt(rt[:, 1])
            bary_b = (su * (1 - rt[:, 2]))[:, None]
            bary_c = (su * rt[:, 2])[:, None]
            nrm = g.normals[fi]
            o[sl] = a + bary_b * (b - a) + bary_c * (c - a) + self.eps * nrm
            d[sl] = _cosine_dirs(nrm, rt[:, 3], rt[:, 4])
        if all_tri:
            return o, d, w
        pts = ~tri
        if np.any(pts):
            rr = rng.random((int(pts.sum()), 2))
            idx = src[pts] - k_tri
            pos = np.array([q["position"] for q in g.points])[idx]
            axis = np.array([q["direction"] for q in g.points])[idx]
            cone = np.radians([q["cone_deg"] for q in g.points])[idx]
            blend = np.radians([q["blend_deg"] for q in g.points])[idx]
            cos_c = np.cos(cone)
            ct = 1 - rr[:, 0] * (1 - cos_c)
            st = np.sqrt(np.maximum(0, 1 - ct * ct))
            ph = 2 * math.pi * rr[:, 1]
            o[pts] = pos
            d[pts] = _local_to_world(axis, st * np.cos(ph), st * np.sin(ph), ct)
            theta = np.arccos(np.clip(ct, -1, 1))
            a0 = cone - blend
            prof = np.where(theta <= a0, 1.0, (cone - theta) / np.maximum(blend, 1e-12))
            # uniform in the cone: pdf 1/Ω_c; src_power holds ∫ I w dω, so rescale by the ratio.
            om_c = 2 * math.pi * (1 - cos_c)
            i_pts = np.array([q["intensity"] for q in g.points], float)[idx]
            w[pts] = (i_pts * (prof * om_c)[:, None]) / (self.src_prob[src[pts]] * n_total)[:, None]
        return o, d, w

    def trace(self, rng: np.random.Generator, o: np.ndarray, d: np.ndarray, w: np.ndarray):
        """Transport to escape; returns escaping ``(o, d, w)`` with ``d_z > 0`` and stats."""
        g = self.geom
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
            p = o + t[:, None] * d
            mat = g.mat[prim]
            n = g.normals[prim]
            cos = np.einsum("ij,ij->i", d, n)
            nf = np.where((cos < 0)[:, None], n, -n)  # normal on the incoming side
            cos1 = np.abs(cos)
            r = rng.random((len(o), 3))
            nd = d.copy()
            alive = np.zeros(len(o), bool)
            side = np.ones(len(o))  # +1 leave on the incoming side, −1 transmitted

            sel = mat == MAT_CODES["mirror"]
            if np.any(sel):
                nd[sel] = d[sel] + 2 * cos1[sel, None] * nf[sel]
                w[sel] *= g.refl[prim[sel]]
                alive |= sel
            sel = mat == MAT_CODES["rough_conductor"]
            if np.any(sel):
                al = g.alpha[prim[sel]]
                nn = nf[sel]
                tan2 = al * al * r[sel, 0] / np.maximum(1 - r[sel, 0], 1e-12)
                cm = 1 / np.sqrt(1 + tan2)
                sm = np.sqrt(np.maximum(0, 1 - cm * cm))
                ph = 2 * math.pi * r[sel, 1]
                m = _local_to_world(nn, sm * np.cos(ph), sm * np.sin(ph), cm)
                wi = -d[sel]
                wim = np.einsum("ij,ij->i", wi, m)
                wo = 2 * wim[:, None] * m - wi
                won = np.einsum("ij,ij->i", wo, nn)
                ok = (won > 0) & (wim > 0)
                gg = _smith_g1(cos1[sel], al) * _smith_g1(won, al)
                fac = np.where(ok, gg * np.abs(wim) / (cos1[sel] * cm), 0.0)
                nd[sel] = wo
                w[sel] *= g.refl[prim[sel]] * fac[:, None]
                alive[np.flatnonzero(sel)[ok]] = True
            sel = mat == MAT_CODES["dielectric"]
            if np.any(sel):
                ior = g.ior[prim[sel]]
                eta = np.where(cos[sel] < 0, 1.0 / ior, ior)  # entering against the normal
                f, cos_t = _fresnel(cos1[sel], eta)
                refl = r[sel, 0] < f
                dd, nn = d[sel], nf[sel]
                nd[sel] = np.where(
                    refl[:, None],
                    dd + 2 * cos1[sel, None] * nn,
                    eta[:, None] * dd + (eta * cos1[sel] - cos_t)[:, None] * nn,
                )
                side[sel] = np.where(refl, 1.0, -1.0)
                alive |= sel
            sel = mat == MAT_CODES["diffuse"]
            if np.any(sel):
                nd[sel] = _cosine_dirs(nf[sel], r[sel, 0], r[sel, 1])
                w[sel] *= g.refl[prim[sel]]
                alive |= sel
            if depth >= 3:  # Russian roulette on the throughput relative to the emitted power
                q = np.clip(np.max(w, axis=1) / np.maximum(w_ref, 1e-300), 0.0, 1.0)
                survive = r[:, 2] < q
                w = w / np.maximum(q, 1e-300)[:, None]
                alive &= survive
            nd /= np.linalg.norm(nd, axis=1)[:, None]
            o = (p + (self.eps * side)[:, None] * nf)[alive]
            d, w, w_ref = nd[alive], w[alive], w_ref[alive]
        cat = lambda x: np.concatenate(x) if x else np.zeros((0, 3))  # noqa: E731
        return cat(out_o), cat(out_d), cat(out_w), lost


# ---------------------------------------------------------------------------------------------
# the photon pass


def _axis_weights(basis: FilterBasis1D, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices and transmittances ``F_m(x)`` of the filters whose support holds ``x``."""
    loc = (x - basis.centres[0]) / basis.spacing
    if basis.kind == "bellq":
        first, k = np.floor(loc) - 1, 4
    else:
        first, k = np.floor(loc + 0.5) - 1, 3
    idx = first.astype(np.int64)[:, None] + np.arange(k)
    val = filter_profile(basis.kind, basis.dual)(loc[:, None] - idx)
    val = np.where((idx >= 0) & (idx < basis.count), val, 0.0)
    return np.clip(idx, 0, basis.count - 1), val


def _support(basis: FilterBasis1D) -> tuple[float, float]:
    """The union of the acquisition filters' supports along one axis (mm): the board's hole."""
    c = basis.centres
    half = 0.5 * basis.acquisition_width
    return float(c[0] - half), float(c[-1] + half)


def film_scale(grid: FilterGrid) -> float:
    """Exact normalisation of the printed films (§6.4.1): ``max |F_mn|`` (1 for bspline).

    bellq: ``φ'(0)²`` (1.968 for the "moment" dual). :meth:`FilterGrid.film_images` samples the
    same maximum at pixel centres and may be slightly lower; use this value with
    :func:`bases.combine_exposures` on the arrays of :func:`photon_pass`.
    """
    if grid.kind == "bspline":
        return 1.0
    xs = np.linspace(-2, 2, 8001)
    mu = float(np.max(np.abs(filter_profile("bellq", grid.u.dual)(xs))))
    mv = float(np.max(np.abs(filter_profile("bellq", grid.v.dual)(xs))))
    return mu * mv


def _rig_offset(rig: dict) -> np.ndarray:
    lum = rig["luminaire"]
    return np.array([lum["offset_x_mm"], lum["offset_y_mm"], -lum["distance_mm"]], float)


def photon_pass(
    rig: dict,
    luminaire: dict,
    grid: FilterGrid,
    plane: MeasurementPlane,
    rng: np.random.Generator,
    progress: ProgressFn = None,
    cancelled: CancelFn = None,
    variant: str | None = None,
    photons: int | None = None,
    max_depth: int = MAX_DEPTH,
    batch: int = BATCH,
) -> dict:
    """Simulate the measurements of every filter position by one photon tracing pass (§6.2).

    The shortcut of the module docstring: photons from the luminaire (scaled to
    ``rig["luminaire"]["power_w"]``) cross S; each crossing ``(u, v)`` inside the support of
    filter ``F_mn`` (:meth:`FilterGrid.filter_transmittance`) adds ``P·F_mn(u, v)/A_pixel``
    to the pixel of M it reaches. Board back-scatter and screen inter-reflection are left out.

    Parameters
    ----------
    rig : dict
        A loaded rig (tables ``luminaire``, ``setup``, ``simulation``).
    luminaire : dict
        A luminaire description (:mod:`luminaires`).
    grid : FilterGrid
        ``bases.make_grid(filter.basis, filter.width_mm, (views_u, views_v))``.
    plane : MeasurementPlane
        M (``MeasurementPlane.centred(d, (w, h), (res, res))``).
    rng : numpy.random.Generator
        All randomness; the same generator state gives identical arrays.
    progress, cancelled : callable, optional
        ``progress(fraction, message)`` and ``cancelled() -> bool``, checked every batch.
    variant : str, optional
        Mitsuba variant request.
    photons : int, optional
        Photons to emit; default ``rig["simulation"]["photons"]``.
    max_depth : int
        Bounces inside the luminaire (a photon still inside after that is dropped: ``lost_w``).
    batch : int
        Photons per wavefront.

    Returns
    -------
    dict
        ``raw`` (nu, nv, ns, nt, 3) W/m²: images through the physical, signed filters
        ``F_mn`` — what :meth:`LightField.from_measurements` takes. For bellq also
        ``positive`` and ``negative`` (same shape): the two exposures through the normalised
        films ``F⁺/scale`` and ``F⁻/scale``, with ``scale`` (:func:`film_scale`), so that
        ``combine_exposures(positive, negative, scale) == raw``. ``sigma`` (nu, nv, ns, nt):
        standard error of the channel mean of ``raw`` per pixel (W/m², from the second moment of
        the photon contributions); ``noise_rel``: median of ``sigma/|raw|`` over the pixels
        brighter than 10 % of their image's maximum; ``photons``, ``wall_s``,
        ``photons_per_s``, ``crossed`` (fraction of emitted power leaving towards +z),
        ``lost_w`` (power dropped at ``max_depth``), ``emitted_w`` (3,).
    """
    mi, _ = mitsuba(variant)
    t_start = time.perf_counter()
    desc = scale_to_power(validate_luminaire(luminaire), float(rig["luminaire"]["power_w"]))
    n_total = int(photons if photons is not None else rig["simulation"]["photons"])
    tracer = _Photons(mi, desc, _rig_offset(rig), max_depth)
    d = plane.distance
    nu, nv = grid.shape
    ns, nt = plane.shape
    npix = ns * nt
    nviews = nu * nv
    parts = 2 if grid.kind == "bellq" else 1
    size = parts * nviews * npix
    acc = np.zeros((3, size))
    acc2 = np.zeros(nviews * npix)
    u_lo, u_hi = _support(grid.u)
    v_lo, v_hi = _support(grid.v)
    crossed = np.zeros(3)
    lost = 0.0
    done = 0
    while done < n_total:
        check_cancel(cancelled, "light-source simulation")
        n = min(batch, n_total - done)
        o, dr_, w = tracer.emit(rng, n, n_total)
        o, dr_, w, lost_b = tracer.trace(rng, o, dr_, w)
        lost += lost_b
        crossed += w.sum(axis=0)
        done += n
        if len(o):
            tz = -o[:, 2] / dr_[:, 2]
            u = o[:, 0] + tz * dr_[:, 0]
            v = o[:, 1] + tz * dr_[:, 1]
            s = u + dr_[:, 0] / dr_[:, 2] * d
            t = v + dr_[:, 1] / dr_[:, 2] * d
            i, j, inside = plane.pixel_index(s, t)
            inside &= (u > u_lo) & (u < u_hi) & (v > v_lo) & (v < v_hi)  # the opaque board
            u, v, w, pix = u[inside], v[inside], w[inside], (i * nt + j)[inside]
            iu, fu = _axis_weights(grid.u, u)
            iv, fv = _axis_weights(grid.v, v)
            f2 = (fu[:, :, None] * fv[:, None, :]).reshape(len(u), -1)
            flat = ((iu * nv)[:, :, None] + iv[:, None, :]).reshape(len(u), -1) * npix
            flat += pix[:, None]
            wm = w.mean(axis=1)[:, None] * f2
            acc2 += np.bincount(flat.ravel(), weights=(wm * wm).ravel(), minlength=nviews * npix)
            if parts == 2:
                flat += (f2 < 0) * (nviews * npix)
                f2 = np.abs(f2)
            flat = flat.ravel()
            wmean = w.mean(axis=1)
            chroma = w.sum(axis=0) / max(float(wmean.sum()), 1e-300)
            if tracer.one_colour or np.allclose(w, wmean[:, None] * chroma, rtol=1e-9, atol=0):
                # one colour in this batch (grey reflectors): one histogram, scaled per channel
                h = np.bincount(flat, weights=(f2 * wmean[:, None]).ravel(), minlength=size)
                for c in range(3):
                    acc[c] += chroma[c] * h
            else:
                for c in range(3):
                    wc = (f2 * w[:, c : c + 1]).ravel()
                    acc[c] += np.bincount(flat, weights=wc, minlength=size)
        report(progress, done / n_total, f"photon pass: {done:,} of {n_total:,} photons")
    area = plane.pixel_area_m2
    img = acc.reshape(3, parts, nu, nv, ns, nt).transpose(1, 2, 3, 4, 5, 0) / area
    wall = time.perf_counter() - t_start
    out: dict = {}
    if parts == 2:
        scale = film_scale(grid)
        out["positive"] = img[0] / scale
        out["negative"] = img[1] / scale
        out["scale"] = scale
        out["raw"] = img[0] - img[1]
    else:
        out["scale"] = 1.0
        out["raw"] = img[0]
    sigma = np.sqrt(acc2).reshape(nu, nv, ns, nt) / area
    out["sigma"] = sigma
    out["noise_rel"] = _noise_rel(out["raw"].mean(axis=-1), sigma)
    out.update(
        photons=n_total,
        wall_s=wall,
        photons_per_s=n_total / max(wall, 1e-9),
        crossed=float(crossed.mean() / max(tracer.total_power.mean(), 1e-300)),
        lost_w=lost,
        emitted_w=tracer.total_power,
    )
    return out


def _noise_rel(raw: np.ndarray, sigma: np.ndarray) -> float:
    """Median ``σ/|raw|`` over pixels brighter than 10 % of their image's maximum."""
    a = np.abs(raw)
    peak = a.reshape(a.shape[0], a.shape[1], -1).max(axis=2)[:, :, None, None]
    lit = (a >= 0.1 * peak) & (peak > 0)
    return float(np.median(sigma[lit] / a[lit])) if np.any(lit) else float("nan")


# ---------------------------------------------------------------------------------------------
# Mitsuba scenes for the reference renders


def _write_ply(path: Path, v: np.ndarray, f: np.ndarray) -> None:
    head = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    fr = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    fr["n"] = 3
    fr["i"] = f
    with open(path, "wb") as fh:
        fh.write(head.encode("ascii"))
        fh.write(np.ascontiguousarray(v, "<f4").tobytes())
        fh.write(fr.tobytes())


def _bsdf(material: dict) -> dict:
    t = material["type"]
    rgb = lambda k: {"type": "rgb", "value": list(map(float, material[k]))}  # noqa: E731
    if t == "mirror":
        return {
            "type": "twosided",
            "b": {
                "type": "conductor",
                "material": "none",
                "specular_reflectance": rgb("reflectance"),
            },
        }
    if t == "rough_conductor":
        return {
            "type": "twosided",
            "b": {
                "type": "roughconductor",
                "material": "none",
                "distribution": "ggx",
                "alpha": float(material["alpha"]),
                "specular_reflectance": rgb("reflectance"),
            },
        }
    if t == "dielectric":
        return {"type": "dielectric", "int_ior": float(material["ior"]), "ext_ior": 1.0}
    if t == "diffuse":
        return {"type": "twosided", "b": {"type": "diffuse", "reflectance": rgb("reflectance")}}
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}


def _luminaire_scene_dict(mi, geom: _Geometry, folder: Path) -> dict:
    """Mitsuba scene entries of the luminaire (PLY meshes with flat normals, point/spot lights)."""
    T = mi.ScalarTransform4f
    out: dict = {}
    for k, s in enumerate(geom.shapes):
        path = folder / f"shape_{k}.ply"
        _write_ply(path, np.asarray(s["vertices"], float), np.asarray(s["faces"], np.int64))
        entry = {"type": "ply", "filename": str(path), "face_normals": True}
        entry["bsdf"] = _bsdf(s["material"])
        if s["material"]["type"] == "emitter":
            entry["emitter"] = {
                "type": "area",
                "radiance": {"type": "rgb", "value": list(map(float, s["material"]["radiance"]))},
            }
        out[f"shape_{k}"] = entry
    for k, q in enumerate(geom.points):
        inten = {"type": "rgb", "value": [float(x) * 1e6 for x in q["intensity"]]}
        pos = [float(x) for x in q["position"]]
        if q["cone_deg"] >= 180.0:
            out[f"point_{k}"] = {"type": "point", "position": pos, "intensity": inten}
        else:
            if q["cone_deg"] > 90.0:
                raise BadInput(
                    f"points[{k}].cone_deg: {q['cone_deg']}; Mitsuba's spot allows at most 90 "
                    "(or 180 for an isotropic point) in a reference render"
                )
            dirn = np.asarray(q["direction"], float)
            up = [0.0, 1.0, 0.0] if abs(dirn[1]) < 0.9 else [1.0, 0.0, 0.0]
            out[f"point_{k}"] = {
                "type": "spot",
                "to_world": T().look_at(origin=pos, target=list(np.asarray(pos) + dirn), up=up),
                "intensity": inten,
                "cutoff_angle": float(q["cone_deg"]),
                "beam_width": float(q["cone_deg"] - q["blend_deg"]),
            }
    return out


def _rectangle(mi, cx: float, cy: float, z: float, hx: float, hy: float, bsdf: dict, flip=False):
    T = mi.ScalarTransform4f
    tr = T().translate([cx, cy, z]).scale([hx, hy, 1.0])
    if flip:  # normal −z (facing the luminaire)
        tr = tr @ T().rotate([1.0, 0.0, 0.0], 180.0)
    return {"type": "rectangle", "to_world": tr, "bsdf": bsdf}


_BLACK = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}


def _plane_camera(z: float, w: float, h: float, res: tuple[int, int]):
    """An on-axis pinhole camera halfway between S and the plane ``z``, framing ``w × h`` mm.

    Mitsuba's ``orthographic`` sensor cannot receive particle-tracer splats (no
    ``sample_direction``). A perspective camera whose axis is the plane's normal maps the plane
    affinely onto the image, so every camera pixel is exactly one box of the plane's pixel grid
    when ``w/h = res_x/res_y``; a Lambertian plane's radiance is view-independent. Image
    columns grow with x, rows with y (``down = +y``).
    """
    from ...camera import look_at_camera

    dist = 0.5 * z
    f = 0.5 * res[0] * dist / (0.5 * w)
    cam = look_at_camera(
        np.array([0.0, 0.0, z - dist]),
        np.array([0.0, 0.0, z]),
        np.array([0.0, 1.0, 0.0]),
        int(res[0]),
        int(res[1]),
        f,
    )
    if abs(f * h / dist - res[1]) > 1e-6 * res[1]:
        raise ValueError("the plane camera needs square pixels (w/h = res_x/res_y)")
    return cam


def _render(mi, scene_dict: dict, seed: int, spp: int) -> np.ndarray:
    scene = mi.load_dict(scene_dict)
    img = mi.render(scene, seed=int(seed), spp=int(spp))
    return np.array(img, dtype=np.float64)[..., :3]


def _board_half(geom: _Geometry, plane_half: float, distance_to_screen: float) -> float:
    """Half-size of the board square that blocks every luminaire→screen ray outside the film."""
    v = np.concatenate(
        [geom.vertices, np.array([q["position"] for q in geom.points]).reshape(-1, 3)]
    )
    rad = float(np.max(np.abs(v[:, :2])))
    depth = float(max(-v[:, 2].min(), 1e-3))
    return rad + (plane_half + rad) * depth / (depth + distance_to_screen) + 10.0


def reference_position_render(
    rig: dict,
    luminaire: dict,
    grid: FilterGrid,
    m: int,
    n: int,
    part: str,
    spp: int,
    variant: str | None = None,
    seed: int = 0,
    film_resolution: int = 256,
) -> dict:
    """Mitsuba ``ptracer`` render of filter position ``(m, n)``, one exposure (§6.4.1, §6.5).

    Setup B: the luminaire, the film (``mask`` BSDF, opacity ``1 − T``, ``T = F^part/scale``
    sampled on ``film_resolution²`` texels over the filter's support) in an opaque black board,
    a diffuse screen (``setup.screen_albedo``) at ``z = d`` and the perspective camera of
    :func:`engine.camera.setup_b_camera`; the camera image is rectified onto M
    (:func:`engine.camera.rectify_to_plane`) and converted to irradiance ``E = π·L/ρ``. Setup A:
    the same with a white Lambertian M seen by an on-axis camera (``E = π·L``).

    Parameters
    ----------
    rig, luminaire, grid
        As for :func:`photon_pass`.
    m, n : int
        Filter position.
    part : {"positive", "negative", "raw"}
        Exposure; ``"raw"`` for bspline (the basis itself).
    spp : int
        Samples per camera pixel (ptracer: light paths = spp × pixels).
    seed : int
        Mitsuba's sampler seed.
    film_resolution : int
        Texels of the film bitmap per side.

    Returns
    -------
    dict
        ``irradiance`` (ns, nt, 3) W/m² on M — comparable to ``photon_pass(...)[part][m, n]``;
        ``camera`` (H, W, 3) the camera's radiance image (setup B) or M's radiance (A);
        ``wall_s``.
    """
    from ... import camera as cam_mod

    if part not in ("positive", "negative", "raw"):
        raise BadInput(f"part: {part!r}; allowed: positive, negative, raw")
    if (part == "raw") != (grid.kind == "bspline"):
        raise BadInput(f"part: {part!r} does not fit filter.basis = {grid.kind!r}")
    mi, _ = mitsuba(variant)
    t0 = time.perf_counter()
    desc = scale_to_power(validate_luminaire(luminaire), float(rig["luminaire"]["power_w"]))
    geom = _geometry(desc, _rig_offset(rig))
    setup = rig["setup"]
    d = float(setup["distance_mm"])
    w_m, h_m = float(setup["width_mm"]), float(setup["height_mm"])
    res = int(rig["filter"]["resolution"])
    plane = MeasurementPlane.centred(d, (w_m, h_m), (res, res))
    # film texture: T on the support square of filter (m, n)
    hu, hv = 0.5 * grid.u.acquisition_width, 0.5 * grid.v.acquisition_width
    cu, cv = float(grid.u.centres[m]), float(grid.v.centres[n])
    xs = (np.arange(film_resolution) + 0.5) / film_resolution * 2 - 1
    fu = filter_profile(grid.kind, grid.u.dual)(xs * hu / grid.u.spacing)
    fv = filter_profile(grid.kind, grid.v.dual)(xs * hv / grid.v.spacing)
    f = fv[:, None] * fu[None, :]  # rows along v, columns along u (symmetric either way)
    if part == "negative":
        f = -f
    trans = np.clip(np.maximum(f, 0.0) / film_scale(grid), 0.0, 1.0)
    opacity = mi.TensorXf(np.ascontiguousarray((1.0 - trans)[..., None], np.float32))
    film_bsdf = {
        "type": "mask",
        "opacity": {"type": "bitmap", "data": opacity, "raw": True, "filter_type": "bilinear"},
        "bsdf": _BLACK,
    }
    half_plane = 0.5 * float(np.hypot(w_m, h_m))
    b = max(_board_half(geom, half_plane, d), abs(cu) + hu + 1, abs(cv) + hv + 1)
    x0, x1, y0, y1 = cu - hu, cu + hu, cv - hv, cv + hv
    board = {
        "board_l": _rectangle(mi, (-b + x0) / 2, 0.0, 0.0, (x0 + b) / 2, b, _BLACK),
        "board_r": _rectangle(mi, (x1 + b) / 2, 0.0, 0.0, (b - x1) / 2, b, _BLACK),
        "board_b": _rectangle(mi, cu, (-b + y0) / 2, 0.0, hu, (y0 + b) / 2, _BLACK),
        "board_t": _rectangle(mi, cu, (y1 + b) / 2, 0.0, hu, (b - y1) / 2, _BLACK),
        "film": _rectangle(mi, cu, cv, 0.0, hu, hv, film_bsdf),
    }
    with tempfile.TemporaryDirectory(prefix="acqlab_lum_") as tmp:
        scene = {
            "type": "scene",
            "integrator": {"type": "ptracer", "max_depth": 16, "hide_emitters": True},
            **_luminaire_scene_dict(mi, geom, Path(tmp)),
            **board,
        }
        if setup["type"] == "A":
            alb = 1.0
            scene["screen"] = _rectangle(mi, 0.0, 0.0, d, w_m / 2, h_m / 2, _white(alb), True)
            if abs(w_m / h_m - 1.0) < 1e-9:
                cam = _plane_camera(d, w_m, h_m, (res, res))
                cam_img = _render(mi, {**scene, "sensor": cam.mitsuba_sensor(mi, spp)}, seed, spp)
                e = math.pi * np.swapaxes(cam_img, 0, 1) / alb
            else:  # non-square M: a square-pixel camera image, rectified onto M's pixels
                ny = 2 * res
                nx = max(1, round(ny * w_m / h_m))
                cam = _plane_camera(d, w_m, w_m * ny / nx, (nx, ny))
                cam_img = _render(mi, {**scene, "sensor": cam.mitsuba_sensor(mi, spp)}, seed, spp)
                e = math.pi * cam_mod.rectify_to_plane(cam_img, cam, plane) / alb
        else:
            alb = float(setup["screen_albedo"])
            cam = cam_mod.setup_b_camera(rig)
            if cam.position[2] <= 0.0:
                raise BadInput(
                    "camera.height_mm/tilt_deg: the camera sits behind the filter plane "
                    f"(z = {cam.position[2]:.0f} mm); a reference render needs "
                    "height_mm·cos(tilt_deg) < setup.distance_mm"
                )
            scene["screen"] = _rectangle(mi, 0.0, 0.0, d, w_m / 2, h_m / 2, _white(alb), True)
            scene["sensor"] = cam.mitsuba_sensor(mi, spp)
            cam_img = _render(mi, scene, seed, spp)
            e = math.pi * cam_mod.rectify_to_plane(cam_img, cam, plane) / alb
    return {"irradiance": e, "camera": cam_img, "wall_s": time.perf_counter() - t0}


def _white(albedo: float) -> dict:
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": [albedo] * 3}}


def ground_truth_irradiance(
    rig: dict,
    luminaire: dict,
    distance_mm: float,
    size_mm: float,
    resolution: int,
    photons: int,
    rng: np.random.Generator,
    variant: str | None = None,
) -> np.ndarray:
    """Irradiance of the *original* luminaire on a plane ``distance_mm`` in front of S.

    Mitsuba ``ptracer`` (independent of :func:`photon_pass`): the luminaire alone (no filter,
    no board) and a white Lambertian square (side ``size_mm``, centred on the axis, facing the
    luminaire), seen from the front by an on-axis pinhole camera (:func:`_plane_camera`: each
    pixel is exactly one plane pixel, box filter); the
    pixel radiance ``L = E/π`` gives ``E = π·L`` (box average over the pixel).

    Parameters
    ----------
    rig : dict
        Loaded rig (``luminaire`` table).
    luminaire : dict
        The description, scaled to ``luminaire.power_w``.
    distance_mm, size_mm : float
        Plane position (z, mm from S) and side.
    resolution : int
        Pixels per side.
    photons : int
        Light paths in total (``spp = ceil(photons / resolution²)``).
    rng : numpy.random.Generator
        Draws Mitsuba's seed.

    Returns
    -------
    numpy.ndarray, shape (resolution, resolution, 3)
        ``E[i, j]`` W/m², ``i`` along x, ``j`` along y (the convention of M's images).
    """
    mi, _ = mitsuba(variant)
    desc = scale_to_power(validate_luminaire(luminaire), float(rig["luminaire"]["power_w"]))
    geom = _geometry(desc, _rig_offset(rig))
    z = float(distance_mm)
    if z <= 0:
        raise BadInput(f"validation.distances_mm: {z}; must be > 0 (in front of S)")
    spp = max(1, math.ceil(int(photons) / resolution**2))
    seed = int(rng.integers(0, 2**31 - 1))
    with tempfile.TemporaryDirectory(prefix="acqlab_lum_") as tmp:
        scene = {
            "type": "scene",
            "integrator": {"type": "ptracer", "max_depth": 16, "hide_emitters": True},
            **_luminaire_scene_dict(mi, geom, Path(tmp)),
            "plane": _rectangle(mi, 0.0, 0.0, z, size_mm / 2, size_mm / 2, _white(1.0), True),
        }
        cam = _plane_camera(z, size_mm, size_mm, (resolution, resolution))
        scene["sensor"] = cam.mitsuba_sensor(mi, spp)
        img = _render(mi, scene, seed, spp)
    return math.pi * np.swapaxes(img, 0, 1)


def measured_cone_size_mm(rig: dict, distance: float) -> float:
    """Side (mm) of the square that M, seen through the filter grid, covers at ``distance``.

    The rays measured join the grid's total filter support on S (half-width ``U``) to M
    (half-width ``W/2`` at ``d``); at ``z`` they cover ``|x| ≤ (W/2)·z/d + U·|1 − z/d|``.
    """
    f = rig["filter"]
    grid = make_grid(f["basis"], float(f["width_mm"]), (int(f["views_u"]), int(f["views_v"])))
    d = float(rig["setup"]["distance_mm"])
    a = float(distance) / d
    sides = []
    for basis, half_m in (
        (grid.u, 0.5 * float(rig["setup"]["width_mm"])),
        (grid.v, 0.5 * float(rig["setup"]["height_mm"])),
    ):
        big_u = float(np.max(np.abs(basis.centres))) + 0.5 * basis.acquisition_width
        sides.append(2 * (half_m * a + big_u * abs(1 - a)))
    return float(max(sides))
