"""The walk of :mod:`.transport` as one Dr.Jit kernel (``dr.while_loop``, llvm or cuda).

Same physics, same tallies, same exits as the numpy wavefront (:func:`.transport._walk`): the
paths run in a symbolic loop with Mitsuba's ray cast inside it, PCG32 random numbers per path
and float32 arithmetic. Used by :mod:`.transport` when the variant is a JIT one
(``backend="auto"``); the numpy walk is the reference (``backend="numpy"``).
"""

from __future__ import annotations

import math

import numpy as np

from .transport import RR_WEIGHT, Exits, TransportMesh, _barycentric

MAX_STEPS_PER_PATH = 1_000_000


def available(tm: TransportMesh) -> bool:
    v = tm.mi.variant() or ""
    return v.startswith(("llvm_", "cuda_"))


def walk(tm, grid, pos, dirs, weight, channel, seed: int):
    """Walk the paths; returns ``(Exits, tallies (3,) dict, steps, real collisions)``."""
    import drjit as dr

    mi = tm.mi
    Float, UInt32, Bool = mi.Float, mi.UInt32, mi.Bool
    n = len(pos)
    f32 = lambda a: Float(np.ascontiguousarray(a, np.float32))  # noqa: E731
    p = mi.Point3f(f32(pos[:, 0]), f32(pos[:, 1]), f32(pos[:, 2]))
    d = mi.Vector3f(f32(dirs[:, 0]), f32(dirs[:, 1]), f32(dirs[:, 2]))
    w = f32(weight)
    ch = UInt32(np.asarray(channel, np.uint32))
    nvox = int(np.prod(grid.shape))
    st_flat = f32(grid.sigma_t.reshape(-1))
    al_flat = f32(grid.albedo.reshape(-1))
    maj = dr.gather(Float, f32(grid.majorant), ch)
    nx, ny, nz = grid.shape
    origin = [dr.opaque(Float, float(x)) for x in grid.origin_mm]
    inv_vox = dr.opaque(Float, 1.0 / grid.voxel_mm)
    fn = f32(tm.face_normals.reshape(-1))
    opq = grid.opaque_faces
    opaque = UInt32(np.zeros(len(tm.faces), np.uint32) if opq is None else opq.astype(np.uint32))
    inv_eta = dr.opaque(Float, 1.0 / float(grid.eta))  # n_t / n_i on the way out
    eta_in = dr.opaque(Float, float(grid.eta))
    eps = dr.opaque(Float, float(tm.eps_mm))
    rr = dr.opaque(Float, RR_WEIGHT)
    idx = dr.arange(mi.UInt64, n)
    rng = mi.PCG32(
        size=n,
        initstate=mi.UInt64(int(seed) * 2654435761 + 12345) + idx * 0,
        initseq=idx + mi.UInt64(int(seed) & 0xFFFF) * n,
    )

    tb = dr.zeros(Float, n)
    prim = dr.zeros(UInt32, n)
    need = dr.full(Bool, True, n)
    active = dr.full(Bool, True, n)
    absorbed = dr.zeros(Float, n)
    lost = dr.zeros(Float, n)
    paint = dr.zeros(Float, n)
    rr_k = dr.zeros(Float, n)
    rr_a = dr.zeros(Float, n)
    ex_w = dr.zeros(Float, n)
    ex_cos = dr.zeros(Float, n)
    ex_p = dr.zeros(mi.Point3f, n)
    steps = dr.zeros(UInt32, n)
    reals = dr.zeros(UInt32, n)

    def normal_of(pr):
        return mi.Vector3f(
            dr.gather(Float, fn, 3 * pr),
            dr.gather(Float, fn, 3 * pr + 1),
            dr.gather(Float, fn, 3 * pr + 2),
        )

    def cond(rng, p, d, w, tb, prim, need, active, *rest):
        return active

    def body(
        rng,
        p,
        d,
        w,
        tb,
        prim,
        need,
        active,
        absorbed,
        lost,
        paint,
        rr_k,
        rr_a,
        ex_w,
        ex_cos,
        ex_p,
        steps,
        reals,
    ):
        cast = need & active
        pi = tm.scene.ray_intersect_preliminary(mi.Ray3f(p, d), coherent=False, active=cast)
        tb = dr.select(cast, pi.t, tb)
        prim = dr.select(cast, pi.prim_index, prim)
        nrm_c = normal_of(prim)
        leak = cast & (~dr.isfinite(pi.t) | (dr.dot(nrm_c, d) <= 0))
        lost = dr.select(leak, w, lost)
        active &= ~leak
        need = Bool(False) & active
        s = -dr.log(1.0 - rng.next_float32()) / maj
        hit = active & (s >= tb)
        inner = active & ~hit
        p = dr.select(inner, dr.fma(d, s, p), p)
        tb = dr.select(inner, tb - s, tb)
        ix = dr.clip(mi.Int32(dr.floor((p.x - origin[0]) * inv_vox)), 0, nx - 1)
        iy = dr.clip(mi.Int32(dr.floor((p.y - origin[1]) * inv_vox)), 0, ny - 1)
        iz = dr.clip(mi.Int32(dr.floor((p.z - origin[2]) * inv_vox)), 0, nz - 1)
        gi = ch * nvox + UInt32((ix * ny + iy) * nz + iz)
        st = dr.gather(Float, st_flat, gi, inner)
        al = dr.gather(Float, al_flat, gi, inner)
        real = inner & (rng.next_float32() * maj < st)
        reals += dr.select(real, 1, 0)
        absorbed += dr.select(real, w * (1.0 - al), 0.0)
        w = dr.select(real, w * al, w)
        z = 1.0 - 2.0 * rng.next_float32()
        phi = 2.0 * math.pi * rng.next_float32()
        sr = dr.safe_sqrt(1.0 - z * z)
        d = dr.select(real, mi.Vector3f(sr * dr.cos(phi), sr * dr.sin(phi), z), d)
        need |= real
        # boundary, Fresnel from inside (eta_t / eta_i = 1 / eta)
        ph = dr.fma(d, tb, p)
        nrm = normal_of(prim)
        cos_i = dr.clip(dr.dot(d, nrm), 0.0, 1.0)
        painted = hit & (dr.gather(UInt32, opaque, prim, hit) > 0)
        sin2_t = (1.0 - cos_i * cos_i) * eta_in * eta_in
        cos_t = dr.safe_sqrt(1.0 - sin2_t)
        rs = (cos_i - inv_eta * cos_t) / (cos_i + inv_eta * cos_t)
        rp = (inv_eta * cos_i - cos_t) / (inv_eta * cos_i + cos_t)
        fr = dr.select(sin2_t >= 1.0, 1.0, 0.5 * (rs * rs + rp * rp))
        u = rng.next_float32()
        refl = hit & ~painted & (u < fr)
        d = dr.select(refl, d - 2.0 * cos_i * nrm, d)
        p = dr.select(refl, ph - eps * nrm, p)
        need |= refl
        out = hit & ~painted & ~refl
        ex_w = dr.select(out, w, ex_w)
        ex_cos = dr.select(out, cos_t, ex_cos)
        ex_p = dr.select(out, ph, ex_p)
        paint = dr.select(painted, w, paint)
        active &= ~(out | painted)
        low = active & (w < rr)
        survive = rng.next_float32() * rr < w
        rr_k += dr.select(low & ~survive, w, 0.0)
        rr_a += dr.select(low & survive, rr - w, 0.0)
        w = dr.select(low & survive, rr, w)
        active &= ~(low & ~survive)
        steps += 1
        over = active & (steps >= MAX_STEPS_PER_PATH)
        lost = dr.select(over, w, lost)
        active &= ~over
        return (
            rng,
            p,
            d,
            w,
            tb,
            prim,
            need,
            active,
            absorbed,
            lost,
            paint,
            rr_k,
            rr_a,
            ex_w,
            ex_cos,
            ex_p,
            steps,
            reals,
        )

    state = (
        rng,
        p,
        d,
        w,
        tb,
        prim,
        need,
        active,
        absorbed,
        lost,
        paint,
        rr_k,
        rr_a,
        ex_w,
        ex_cos,
        ex_p,
        steps,
        reals,
    )
    state = dr.while_loop(state, cond, body)
    (
        _,
        _,
        _,
        _,
        _,
        prim,
        _,
        _,
        absorbed,
        lost,
        paint,
        rr_k,
        rr_a,
        ex_w,
        ex_cos,
        ex_p,
        steps,
        reals,
    ) = state
    dr.eval(prim, absorbed, lost, paint, rr_k, rr_a, ex_w, ex_cos, ex_p, steps, reals)
    dr.sync_thread()
    chn = np.asarray(channel, np.int64)
    np_w = np.array(ex_w, np.float64)
    tal = {
        "absorbed": np.bincount(chn, np.array(absorbed, np.float64), 3),
        "paint": np.bincount(chn, np.array(paint, np.float64), 3),
        "lost": np.bincount(chn, np.array(lost, np.float64), 3),
        "rr_killed": np.bincount(chn, np.array(rr_k, np.float64), 3),
        "rr_added": np.bincount(chn, np.array(rr_a, np.float64), 3),
    }
    m = np_w > 0
    pe = np.array(ex_p, np.float64).reshape(3, -1).T[m]  # drjit gives (3, n)
    fe = np.array(prim, np.int64)[m]
    exits = Exits(
        pe,
        fe,
        _barycentric(tm.vertices[tm.faces[fe]], pe),
        np_w[m],
        np.array(ex_cos, np.float64)[m],
        chn[m],
    )
    return exits, tal, int(np.array(steps, np.int64).sum()), int(np.array(reals).sum())
