"""The ground truth of the translucency rig: light transport in the object's volume itself.

Not the dipole. A random-walk light tracer from the light entering the surface:

1. **Entry**: the incident beam (or each incident ray) refracts into the medium through a smooth
   dielectric boundary of relative index ``η`` (Snell); the Fresnel transmittance ``1 - R``
   (unpolarised) is carried as the path's weight, ``R`` is tallied as specular reflection.
2. **Multiple scattering** by **delta tracking** in the :class:`~.media.GridMedium`: free flights
   with the channel's majorant ``σ̄``, a real collision with probability ``σt(x)/σ̄`` (else a
   null collision), the path weight multiplied by the voxel's albedo at a real collision
   (absorption tallied) and a new direction from the **isotropic** phase function. The
   coefficients are the reduced ones (``σ′s = σs(1-g)``): this is the similarity-theory medium
   that ``σ′s`` describes (thesis §2.4.5, Jensen et al. 2001), exact for the diffuse regime, not
   the forward-scattering medium itself (its single-scattering lobe near the spot differs).
3. **Boundary**: a flight that reaches the surface (Mitsuba ray cast of the closed triangle mesh,
   :func:`engine.sim.meshes.cast_rays`) meets the Fresnel interface from inside: reflected with
   probability ``R(θ, 1/η)`` (total internal reflection included) and walked on, else it leaves
   and its weight is deposited at the exit point. Painted (opaque) faces absorb.
4. **Termination**: Russian roulette below a weight threshold (unbiased), a step cap (tallied as
   lost; zero in practice).

Deposits: radiosity ``B`` (exitant flux per area, W/mm² per W of incident power) per vertex —
the exit's weight split by its barycentric coordinates and divided by the vertex area (⅓ of the
adjacent faces' areas: the hat basis of the thesis' model) — or per face (divided by the face
area). Units: mm throughout, coefficients mm⁻¹. Channels 0, 1, 2 are the lasers at 635, 532 and
476 nm; ``n_paths`` are traced per channel.

The walk is vectorised numpy over all live paths at once (a wavefront), one ray cast per real
scattering or reflection (null collisions and free flights reuse the distance to the boundary).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import BadInput
from ...sim.meshes import cast_rays, triangle_mesh
from ...sim.runtime import CancelFn, ProgressFn, check_cancel, mitsuba, report
from .media import GridMedium, HomogeneousMedium, build_grid_medium

RR_WEIGHT = 0.05  # Russian roulette below this weight (1 = the entering flux of a path)
MAX_STEPS = 2_000_000  # per wavefront; paths alive after it are tallied as lost


@dataclass
class TransportMesh:
    """A closed, outward-oriented triangle mesh (mm) prepared for ray casting."""

    vertices: np.ndarray
    faces: np.ndarray
    face_normals: np.ndarray
    face_areas: np.ndarray
    vertex_areas: np.ndarray
    mi: Any
    scene: Any
    eps_mm: float

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)


def prepare_mesh(mesh: Any, variant: str | None = None) -> TransportMesh:
    """A :class:`TransportMesh` from a mesh with ``vertices``/``faces`` or a ``(V, F)`` pair."""
    if isinstance(mesh, TransportMesh):
        return mesh
    if isinstance(mesh, tuple):
        v, f = mesh
    else:
        v, f = mesh.vertices, mesh.faces
    v = np.asarray(v, np.float64)
    f = np.asarray(f, np.int64)
    tri = v[f]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cr, axis=1)
    if np.any(area <= 0):
        raise BadInput(f"mesh: {int((area <= 0).sum())} faces have zero area")
    vol = float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6)
    if vol <= 0:
        raise BadInput(f"mesh: signed volume {vol:g} mm³ <= 0: faces must be oriented outward")
    normals = cr / (2 * area[:, None])
    varea = np.bincount(f.ravel(), np.repeat(area / 3, 3), minlength=len(v))
    mi, _ = mitsuba(variant)
    scene = mi.load_dict({"type": "scene", "object": triangle_mesh(mi, "object", v, f)})
    diag = float(np.linalg.norm(v.max(0) - v.min(0)))
    eps = 1e-5 * diag + 1e-6 * float(np.abs(v).max())
    return TransportMesh(v, f, normals, area, varea, mi, scene, eps)


def as_grid(tm: TransportMesh, medium: HomogeneousMedium | GridMedium) -> GridMedium:
    if isinstance(medium, GridMedium):
        return medium
    return build_grid_medium(tm.vertices, tm.faces, medium)


# ------------------------------------------------------------------------------ optics


def fresnel_dielectric(cos_i: np.ndarray, eta: float) -> tuple[np.ndarray, np.ndarray]:
    """Unpolarised Fresnel reflectance and ``cos θt`` for ``eta = n_t / n_i``; TIR gives R = 1."""
    cos_i = np.clip(cos_i, 0.0, 1.0)
    sin2_t = (1.0 - cos_i**2) / eta**2
    cos_t = np.sqrt(np.clip(1.0 - sin2_t, 0.0, None))
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    r = 0.5 * (rs**2 + rp**2)
    return np.where(sin2_t >= 1.0, 1.0, r), cos_t


def refract(d: np.ndarray, m: np.ndarray, cos_i: np.ndarray, cos_t: np.ndarray, eta: float):
    """Refracted direction of ``d`` through a surface whose normal ``m`` points to the incident
    side (``d·m = -cos_i``), ``eta = n_t / n_i``."""
    return d / eta + ((cos_i / eta - cos_t)[:, None]) * m


def isotropic(rng: np.random.Generator, n: int) -> np.ndarray:
    z = 1.0 - 2.0 * rng.random(n)
    phi = 2.0 * math.pi * rng.random(n)
    s = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


def frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents orthogonal to unit ``n`` (n, 3) (Duff et al. 2017)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    s = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, s


def cosine_directions(rng: np.random.Generator, axis: np.ndarray) -> np.ndarray:
    """Cosine-weighted directions about unit ``axis`` (n, 3)."""
    u, phi = rng.random(len(axis)), 2 * math.pi * rng.random(len(axis))
    r = np.sqrt(u)
    t, s = frame(axis)
    return (
        (r * np.cos(phi))[:, None] * t
        + (r * np.sin(phi))[:, None] * s
        + np.sqrt(1 - u)[:, None] * axis
    )


# ------------------------------------------------------------------------------ the walk


@dataclass
class Exits:
    """Where paths left the surface: position (mm), face, barycentrics, weight (fraction of a
    path's incident power), cosine of the exit direction outside, channel."""

    pos: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    weight: np.ndarray
    cos_out: np.ndarray
    channel: np.ndarray


@dataclass
class Response:
    """Radiosity (V or F, 3) in W/mm² per W, its standard error, the energy tallies (each (3,),
    fractions of the incident power per channel) and the cost."""

    radiosity: np.ndarray
    stderr: np.ndarray
    tallies: dict[str, np.ndarray]
    exits: Exits
    n_paths: int
    seconds: float
    steps: int
    real_collisions: int
    extra: dict = field(default_factory=dict)

    @property
    def paths_per_s(self) -> float:
        return self.n_paths / max(self.seconds, 1e-12)


def _walk(
    tm: TransportMesh,
    grid: GridMedium,
    pos: np.ndarray,
    dirs: np.ndarray,
    weight: np.ndarray,
    channel: np.ndarray,
    rng: np.random.Generator,
    progress: ProgressFn = None,
    cancelled: CancelFn = None,
) -> tuple[Exits, dict[str, np.ndarray], int, int]:
    mi, scene = tm.mi, tm.scene
    eta = float(grid.eta)
    maj = grid.majorant
    opaque = grid.opaque_faces
    n0 = len(pos)
    tb = np.zeros(n0)
    fb = np.zeros(n0, np.int64)
    need = np.ones(n0, bool)
    zeros = lambda: np.zeros(3)  # noqa: E731
    tal = {k: zeros() for k in ("absorbed", "paint", "lost", "rr_killed", "rr_added")}
    out: list[tuple] = []
    steps = real_total = 0
    it = 0
    while len(pos):
        it += 1
        if need.any():
            idx = np.flatnonzero(need)
            t, prim = cast_rays(mi, scene, pos[idx], dirs[idx])
            ok = np.isfinite(t)
            # a ray that meets a face from outside started outside: a float32 leak
            ok[ok] = np.einsum("ij,ij->i", tm.face_normals[prim[ok]], dirs[idx[ok]]) > 0
            tb[idx], fb[idx] = t, prim
            lost = idx[~ok]
            if len(lost):
                tal["lost"] += np.bincount(channel[lost], weight[lost], 3)
                weight[lost] = 0.0
                tb[lost] = 0.0
            need[:] = False
        n = len(pos)
        steps += n
        s = -np.log1p(-rng.random(n)) / maj[channel]
        hit = s >= tb
        alive = weight > 0
        # interior: free flight, then a real or a null collision
        ii = np.flatnonzero(~hit & alive)
        if len(ii):
            pos[ii] += s[ii, None] * dirs[ii]
            tb[ii] -= s[ii]
            st, al = grid.lookup(pos[ii], channel[ii])
            real = rng.random(len(ii)) * maj[channel[ii]] < st
            rj = ii[real]
            real_total += len(rj)
            tal["absorbed"] += np.bincount(channel[rj], weight[rj] * (1 - al[real]), 3)
            weight[rj] *= al[real]
            dirs[rj] = isotropic(rng, len(rj))
            need[rj] = True
        # boundary: Fresnel from inside
        bi = np.flatnonzero(hit & alive)
        if len(bi):
            p = pos[bi] + tb[bi, None] * dirs[bi]
            f = fb[bi]
            nrm = tm.face_normals[f]
            cos_i = np.einsum("ij,ij->i", dirs[bi], nrm)
            dead = np.zeros(len(bi), bool)
            if opaque is not None:
                pa = opaque[f]
                tal["paint"] += np.bincount(channel[bi[pa]], weight[bi[pa]], 3)
                dead |= pa
            r, cos_t = fresnel_dielectric(cos_i, 1.0 / eta)
            refl = (rng.random(len(bi)) < r) & ~dead
            rb = bi[refl]
            dirs[rb] = dirs[rb] - 2 * cos_i[refl, None] * nrm[refl]
            pos[rb] = p[refl] - tm.eps_mm * nrm[refl]
            need[rb] = True
            ex = ~refl & ~dead
            if ex.any():
                tri = tm.vertices[tm.faces[f[ex]]]
                out.append(
                    (
                        p[ex],
                        f[ex],
                        _barycentric(tri, p[ex]),
                        weight[bi[ex]].copy(),
                        cos_t[ex],
                        channel[bi[ex]].copy(),
                    )
                )
            weight[bi[~refl]] = 0.0
        # Russian roulette (unbiased: survivors carry RR_WEIGHT)
        low = np.flatnonzero((weight > 0) & (weight < RR_WEIGHT))
        if len(low):
            survive = rng.random(len(low)) * RR_WEIGHT < weight[low]
            k, sv = low[~survive], low[survive]
            tal["rr_killed"] += np.bincount(channel[k], weight[k], 3)
            tal["rr_added"] += np.bincount(channel[sv], RR_WEIGHT - weight[sv], 3)
            weight[k] = 0.0
            weight[sv] = RR_WEIGHT
        if steps > MAX_STEPS * max(1, n0 // 1000):
            keep = weight > 0
            tal["lost"] += np.bincount(channel[keep], weight[keep], 3)
            weight[:] = 0.0
        keep = weight > 0
        if not keep.all():
            pos, dirs, weight, channel = pos[keep], dirs[keep], weight[keep], channel[keep]
            tb, fb, need = tb[keep], fb[keep], need[keep]
        if it % 64 == 0:
            check_cancel(cancelled, "translucency transport")
            report(progress, 1.0 - len(pos) / n0, f"{len(pos)} of {n0} paths walking")
    if out:
        cols = [np.concatenate(c) for c in zip(*out, strict=True)]
        exits = Exits(*cols)
    else:
        e = np.zeros((0, 3))
        exits = Exits(e, np.zeros(0, np.int64), e, np.zeros(0), np.zeros(0), np.zeros(0, int))
    return exits, tal, steps, real_total


def _barycentric(tri: np.ndarray, p: np.ndarray) -> np.ndarray:
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    d00 = np.einsum("ij,ij->i", v0, v0)
    d01 = np.einsum("ij,ij->i", v0, v1)
    d11 = np.einsum("ij,ij->i", v1, v1)
    d20 = np.einsum("ij,ij->i", v2, v0)
    d21 = np.einsum("ij,ij->i", v2, v1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    lam = np.clip(np.stack([1 - v - w, v, w], axis=1), 0, 1)
    return lam / lam.sum(axis=1, keepdims=True)


def _deposit(
    tm: TransportMesh, exits: Exits, power: np.ndarray, per: str
) -> tuple[np.ndarray, np.ndarray]:
    """Radiosity and its standard error per vertex or face: ``power`` (3,) is each path's
    incident power in its channel."""
    nv = tm.n_vertices if per == "vertex" else len(tm.faces)
    area = tm.vertex_areas if per == "vertex" else tm.face_areas
    b = np.zeros((nv, 3))
    se = np.zeros((nv, 3))
    for c in range(3):
        m = exits.channel == c
        if not m.any():
            continue
        w = exits.weight[m] * power[c]
        if per == "vertex":
            idx = tm.faces[exits.face[m]].ravel()
            contrib = (exits.bary[m] * w[:, None]).ravel()
        else:
            idx, contrib = exits.face[m], w
        s1 = np.bincount(idx, contrib, nv)
        s2 = np.bincount(idx, contrib**2, nv)
        b[:, c] = s1 / area
        # each path lands once: Var(sum) ≈ Σx² (the mean per path is tiny next to its spread)
        se[:, c] = np.sqrt(s2) / area
    return b, se


def _check(n_paths: int, channels, per: str) -> tuple[int, ...]:
    problems = []
    if int(n_paths) < 1:
        problems.append(f"n_paths = {n_paths!r}: must be >= 1")
    ch = tuple(int(c) for c in channels)
    if not ch or any(c not in (0, 1, 2) for c in ch):
        problems.append(f"channels = {channels!r}: a non-empty subset of (0, 1, 2)")
    if per not in ("vertex", "face"):
        problems.append(f"per = {per!r}: 'vertex' or 'face'")
    if problems:
        raise BadInput(problems)
    return ch


def _jit_ok(tm: TransportMesh) -> bool:
    from . import transport_drjit

    return transport_drjit.available(tm)


def _run(
    tm,
    grid,
    pos0,
    dir0,
    inside_dir,
    face0,
    power,
    channels,
    n_paths,
    rng,
    per,
    progress,
    cancelled,
    extra=None,
    backend="auto",
) -> Response:
    """Enter every path through the face ``face0`` at ``pos0`` with incident direction ``dir0``
    (all (N, 3), N = n_paths × len(channels)), walk, deposit."""
    t0 = time.perf_counter()
    nrm = tm.face_normals[face0]
    cos_i = -np.einsum("ij,ij->i", dir0, nrm)
    n_tot = len(pos0)
    channel = np.repeat(np.asarray(channels, np.int64), n_paths)
    tal0 = {"incident": np.zeros(3), "specular": np.zeros(3), "entered": np.zeros(3)}
    np.add.at(tal0["incident"], channel, 1.0)
    bad = cos_i <= 0
    if grid.opaque_faces is not None:
        painted = grid.opaque_faces[face0]
    else:
        painted = np.zeros(n_tot, bool)
    r, cos_t = fresnel_dielectric(np.clip(cos_i, 0, 1), float(grid.eta))
    w = np.where(bad | painted, 0.0, 1.0 - r)
    tal0["specular"] = np.bincount(channel, np.where(bad | painted, 0.0, r), 3)
    paint0 = np.bincount(channel, np.where(painted & ~bad, 1.0, 0.0), 3)
    back = np.bincount(channel, np.where(bad, 1.0, 0.0), 3)
    tal0["entered"] = np.bincount(channel, w, 3)
    d = refract(dir0, nrm, cos_i, cos_t, float(grid.eta))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p = pos0 - tm.eps_mm * nrm
    keep = w > 0
    use_jit = backend == "drjit" or (backend == "auto" and _jit_ok(tm))
    if use_jit:
        from . import transport_drjit

        seed = int(rng.integers(0, 2**31 - 1))
        exits, tal, steps, real = transport_drjit.walk(
            tm, grid, p[keep], d[keep], w[keep], channel[keep], seed
        )
    else:
        exits, tal, steps, real = _walk(
            tm, grid, p[keep], d[keep], w[keep], channel[keep], rng, progress, cancelled
        )
    tal.update(tal0)
    tal["paint"] += paint0
    tal["backfacing"] = back
    tal["exited"] = np.bincount(exits.channel, exits.weight, 3)
    counts = np.maximum(tal["incident"], 1.0)
    tal = {k: v / counts for k, v in tal.items()}
    b, se = _deposit(tm, exits, power / np.maximum(np.bincount(channel, minlength=3), 1), per)
    dt = time.perf_counter() - t0
    report(progress, 1.0, f"{n_tot} paths in {dt:.2f} s")
    extra = dict(extra or {}, backend="drjit" if use_jit else "numpy")
    return Response(b, se, tal, exits, n_tot, dt, steps, real, extra)


def impulse_response_detailed(
    mesh: Any,
    medium: HomogeneousMedium | GridMedium,
    point_mm,
    direction=None,
    n_paths: int = 100_000,
    rng_seed: int = 0,
    channels=(0, 1, 2),
    per: str = "vertex",
    variant: str | None = None,
    progress: ProgressFn = None,
    cancelled: CancelFn = None,
    backend: str = "auto",
) -> Response:
    """:func:`impulse_response` with the standard errors, energy tallies, exits and cost."""
    ch = _check(n_paths, channels, per)
    tm = prepare_mesh(mesh, variant)
    grid = as_grid(tm, medium)
    point = np.asarray(point_mm, float).reshape(3)
    if direction is None:
        from scipy.spatial import cKDTree

        _, vi = cKDTree(tm.vertices).query(point)
        faces_v = np.flatnonzero((tm.faces == vi).any(axis=1))
        vn = (tm.face_normals[faces_v] * tm.face_areas[faces_v, None]).sum(0)
        d = -vn / np.linalg.norm(vn)
    else:
        d = np.asarray(direction, float).reshape(3)
        d = d / np.linalg.norm(d)
    delta = 1e-3 * float(np.linalg.norm(tm.vertices.max(0) - tm.vertices.min(0)))
    t, prim = cast_rays(tm.mi, tm.scene, (point - delta * d)[None], d[None])
    if not (np.isfinite(t[0]) and abs(t[0] - delta) < 0.5 * delta):
        raise BadInput(
            f"point_mm = {point.tolist()}: not on the mesh surface seen along direction "
            f"{d.tolist()} (nearest hit {t[0] - delta:+.3g} mm from it)"
        )
    hitp = point - delta * d + t[0] * d
    n_tot = int(n_paths) * len(ch)
    rng = np.random.default_rng([int(rng_seed), 10])
    return _run(
        tm,
        grid,
        np.repeat(hitp[None], n_tot, 0),
        np.repeat(d[None], n_tot, 0),
        None,
        np.full(n_tot, prim[0]),
        np.ones(3),
        ch,
        int(n_paths),
        rng,
        per,
        progress,
        cancelled,
        {"entry_face": int(prim[0]), "entry_point_mm": hitp.tolist()},
        backend,
    )


def impulse_response(
    mesh: Any,
    medium: HomogeneousMedium | GridMedium,
    point_mm,
    direction=None,
    n_paths: int = 100_000,
    rng_seed: int = 0,
    channels=(0, 1, 2),
    **kw,
) -> np.ndarray:
    """Radiosity ``B`` (V, 3) in W/mm² per W for a unit-power laser beam entering at the spot.

    Parameters
    ----------
    mesh : mesh with ``vertices`` (V, 3) mm and ``faces`` (F, 3), closed and outward-oriented,
        a ``(vertices, faces)`` pair or a :class:`TransportMesh` (reuse it across calls).
    medium : :class:`~.media.HomogeneousMedium` or :class:`~.media.GridMedium`.
    point_mm : (3,) the laser spot on the surface.
    direction : (3,) the beam's direction of travel (towards the surface); ``None``: along the
        inward normal at the spot.
    n_paths : paths per channel.
    rng_seed : seeds the walk (``default_rng([seed, 10])``).
    channels : which of the three laser channels to trace; the others stay 0.

    Returns
    -------
    numpy.ndarray (V, 3): exitant radiosity per vertex (hat-basis average), per unit power of
    the incident beam (the specular reflection at the spot is not included).
    """
    return impulse_response_detailed(
        mesh, medium, point_mm, direction, n_paths, rng_seed, channels, **kw
    ).radiosity


def response_to_irradiance_detailed(
    mesh: Any,
    medium: HomogeneousMedium | GridMedium,
    irradiance_per_vertex,
    n_paths: int = 100_000,
    seed: int = 0,
    direction=None,
    per: str = "vertex",
    variant: str | None = None,
    progress: ProgressFn = None,
    cancelled: CancelFn = None,
    backend: str = "auto",
) -> Response:
    """:func:`response_to_irradiance` with errors, tallies and cost."""
    tm = prepare_mesh(mesh, variant)
    grid = as_grid(tm, medium)
    e = np.asarray(irradiance_per_vertex, float)
    if e.shape != (tm.n_vertices, 3) or not np.isfinite(e).all() or (e < 0).any():
        raise BadInput(
            f"irradiance_per_vertex: shape {e.shape}, must be ({tm.n_vertices}, 3), finite, >= 0"
        )
    channels = tuple(c for c in range(3) if e[:, c].sum() > 0)
    _check(n_paths, channels or (0,), per)
    rng = np.random.default_rng([int(seed), 11])
    # linear (hat) interpolation of E over each face: power of face f from vertex k is A_f/3 E_k
    ek = e[tm.faces]  # (F, 3 vertices, 3 channels)
    pk = ek * (tm.face_areas / 3.0)[:, None, None]
    power = pk.sum(axis=(0, 1))
    pos, dirs, face = [], [], []
    for c in channels:
        flat = pk[:, :, c].ravel()
        pick = rng.choice(len(flat), size=int(n_paths), p=flat / flat.sum())
        f, k = pick // 3, pick % 3
        # density ∝ λ_k on the triangle: the area marginal of λ_k is 2(1-λ), times λ gives
        # Beta(2, 2); the other two split the rest uniformly
        lk = rng.beta(2.0, 2.0, int(n_paths))
        v = rng.random(int(n_paths))
        lam = np.zeros((int(n_paths), 3))
        lam[np.arange(len(k)), k] = lk
        lam[np.arange(len(k)), (k + 1) % 3] = (1 - lk) * v
        lam[np.arange(len(k)), (k + 2) % 3] = (1 - lk) * (1 - v)
        tri = tm.vertices[tm.faces[f]]
        pos.append(np.einsum("nk,nkd->nd", lam, tri))
        nrm = tm.face_normals[f]
        if direction is None:
            dirs.append(-cosine_directions(rng, nrm))
        else:
            dd = np.asarray(direction, float)
            dd = np.broadcast_to(dd, (tm.n_vertices, 3)) if dd.ndim == 1 else dd
            dv = np.einsum("nk,nkd->nd", lam, dd[tm.faces[f]])
            dirs.append(dv / np.linalg.norm(dv, axis=1, keepdims=True))
        face.append(f)
    if not channels:
        z = np.zeros((tm.n_vertices if per == "vertex" else len(tm.faces), 3))
        return Response(z, z.copy(), {}, None, 0, 0.0, 0, 0)
    return _run(
        tm,
        grid,
        np.concatenate(pos),
        np.concatenate(dirs),
        None,
        np.concatenate(face),
        power,
        channels,
        int(n_paths),
        rng,
        per,
        progress,
        cancelled,
        {"incident_power_W": power.tolist()},
        backend,
    )


def response_to_irradiance(
    mesh: Any,
    medium: HomogeneousMedium | GridMedium,
    irradiance_per_vertex,
    n_paths: int = 100_000,
    seed: int = 0,
    **kw,
) -> np.ndarray:
    """Radiosity ``B`` (V, 3), W/mm², for incident irradiance ``E`` (V, 3), W/mm².

    ``E`` is the irradiance arriving at the surface (outside, before Fresnel), linear over each
    face between its vertices (the hat basis). Entry points are sampled ∝ E; directions are
    diffuse (cosine-weighted) unless ``direction`` gives one (3,) or one per vertex (V, 3) — a
    projector or a distant light. ``n_paths`` per lit channel.
    """
    return response_to_irradiance_detailed(
        mesh, medium, irradiance_per_vertex, n_paths, seed, **kw
    ).radiosity
