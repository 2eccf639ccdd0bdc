"""The measured light field as a Mitsuba 3 emitter plugin, and a room to render it in.

The thesis rendered its light fields in a photon mapper (figs. 6.1, 6.20). Here a fitted model
folder (:mod:`model_io`) becomes the Python emitter ``"lightfield"``
(:func:`register_lightfield_emitter`), so Mitsuba's integrators render the measured light and
its indirect light:

* **light tracing** (``sample_ray``, used by ``ptracer``): the photon table of §6.6.1
  (:class:`sampler.PhotonTable`, filter strategy): an alias-table entry (filter ``mn``, pixel
  ``ij`` of M), a position on S distributed as the filter's basis function ``Φ_mn`` and a
  point on M distributed as the pixel's reconstruction filter (bilinear hat or box). The ray's
  weight is the photon's signed power (W, × chroma for colour), i.e. ``Σ|D|·A / pdf`` with the
  sign of ``D`` for bellq's negative lobes — the exact reconstruction ``L̃`` of eq. 6.6;
* **next-event estimation** (``sample_direction``, used by ``path``): the spot-light sum of
  eq. 6.13 (:mod:`direct`): one point light per filter centre ``(u_m, v_n, 0)`` with the
  gobo ``I_mn(ω) = D_mn(s_c, t_c)·d²/cos³θ``, bilinear on M. A spot is picked with
  probability ∝ its ``Σ|I| dω``. The spots are points, so the emitter is ``DeltaPosition``:
  no ray can hit it, ``eval`` is 0, ``pdf_direction`` is 0 (as for Mitsuba's ``point``). S is
  not a surface of the scene (the room puts a black patch behind it).

The two methods are the thesis' two uses of the model (§6.6.1 photons, §6.6.2 spots): with
``path`` the direct light is the spot approximation, with ``ptracer`` the exact
reconstruction. Signed weights: Russian roulette uses the largest channel of the throughput and
would end every negative path, so the room renders with ``rr_depth = max_depth``.

Units: the light-field frame is in mm (S at z = 0, M at z = d, light towards +z); the plugin's
``to_world`` places it, ``scene_unit_mm`` is the length of one scene unit in mm. Powers and
intensities are multiplied by ``(1000/scene_unit_mm)²`` so radiance comes out in W/(m²·sr).
JIT variants only (``llvm_ad_rgb``, ``cuda_ad_rgb``): the plugin's arrays are Dr.Jit arrays.

:func:`room_scene` builds a closed room around the light (the luminaire recessed in the
ceiling) and :func:`render_room` renders it; :func:`validate_room` renders the same room lit by
the luminaire's own geometry (the preset's meshes, as :mod:`reference_renders` does) and
compares. Formats, measured numbers and the command: ``docs/light-source.md``, "The measured
light in Mitsuba".
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import BadInput
from ...units import MM2_TO_M2
from .direct import spot_gobo
from .reconstruction import LightField
from .sampler import PhotonTable, build_photon_table, unpack_alias_table

PLUGIN = "lightfield"
_REGISTERED: set[str] = set()
#: the models the plugin instances read, by key (a model folder path or an in-memory name)
_SOURCES: dict[str, EmitterData] = {}


# ---------------------------------------------------------------------------------------------
# what the plugin needs, as numpy arrays


@dataclass
class EmitterData:
    """Everything the plugin gathers from, in the light-field frame (mm), numpy."""

    # photon table (sample_ray)
    prob: np.ndarray  # (K,) float32: keep probability of the slot
    alias: np.ndarray  # (K,) uint32
    sign: np.ndarray  # (K, 3) float32: per-channel factor (± 1 or the chroma)
    flux_w: float  # total_weight × power_scale: |power| of one photon when n = 1
    views: tuple[int, int]
    spacing: tuple[float, float]
    first_centre: tuple[float, float]
    extent: tuple[float, float, float, float]
    shape: tuple[int, int]
    distance: float
    kind: str
    interp: str
    sensor_follows_filter: bool
    # spot sum (sample_direction)
    spot_pos: np.ndarray  # (S, 3) mm
    spot_origin: np.ndarray  # (S, 2) mm: (s0, t0) of each view's own M
    spot_images: np.ndarray  # (S, ns, nt, 3) D_mn × MM2_TO_M2 (W/sr once × d²/cos³θ)
    spot_weight: np.ndarray  # (S,) Σ|I| dω of each spot: the selection weight
    power_w: np.ndarray  # (3,) the model's total power (eq. 6.9), W
    support_half: tuple[float, float]  # half-size of the region of S the photons leave, mm


def emitter_data(lf: LightField, table: PhotonTable | None = None) -> EmitterData:
    """Arrays of the plugin from a light field (and its photon table; built if missing)."""
    table = table or build_photon_table(lf)
    if table.strategy != "filter":
        raise BadInput(
            f"photon_table.npz: strategy = {table.strategy!r}; the Mitsuba emitter samples "
            "the 'filter' strategy (the one fit writes)"
        )
    prob, alias, negative = unpack_alias_table(table.table)
    k = prob.size
    if table.channels:
        sign = np.asarray(table.chroma, np.float32).reshape(k, -1)
        if sign.shape[1] == 1:
            sign = np.repeat(sign, 3, axis=1)
        elif sign.shape[1] != 3:
            raise BadInput(
                f"photon_table.npz: channels = {sign.shape[1]}; the Mitsuba emitter needs 1 or 3"
            )
    else:
        sign = np.repeat(np.where(negative, -1.0, 1.0)[:, None], 3, axis=1).astype(np.float32)
    nu, nv = lf.grid.shape
    pos, origin, imgs, weights = [], [], [], []
    d5 = lf._images5()
    for m in range(nu):
        for n in range(nv):
            g = spot_gobo(lf, m, n)
            pos.append(g["position"])
            pl = lf.view_plane(m, n)
            origin.append((pl.extent[0], pl.extent[2]))
            img = d5[m, n] * MM2_TO_M2
            if img.shape[-1] == 1:
                img = np.repeat(img, 3, axis=-1)
            imgs.append(img)
            # Σ |I| dω over M's pixels = Σ |D| A (the |power| the spot sends through M)
            weights.append(float(np.abs(d5[m, n]).sum() * pl.pixel_area_m2))
    power = np.atleast_1d(np.asarray(lf.total_power(), float))
    if power.size == 1:
        power = np.repeat(power, 3)
    g = lf.grid
    half = 1.0 if g.kind == "bellq" else 1.5  # basis support half-width in spacings
    sup = tuple(float(np.max(np.abs(b.centres)) + half * b.spacing) for b in (g.u, g.v))
    return EmitterData(
        prob=prob.astype(np.float32),
        alias=alias.astype(np.uint32),
        sign=sign,
        flux_w=float(table.total_weight * table.power_scale),
        views=tuple(int(x) for x in table.views),
        spacing=tuple(float(x) for x in table.spacing),
        first_centre=tuple(float(x) for x in table.first_centre),
        extent=tuple(float(x) for x in table.extent),
        shape=tuple(int(x) for x in table.shape),
        distance=float(table.distance),
        kind=table.kind,
        interp=table.interp,
        sensor_follows_filter=bool(table.sensor_follows_filter),
        spot_pos=np.asarray(pos, float),
        spot_origin=np.asarray(origin, float),
        spot_images=np.ascontiguousarray(np.asarray(imgs, np.float32)),
        spot_weight=np.asarray(weights, float),
        power_w=power[:3],
        support_half=sup,
    )


def load_emitter_data(model_dir: str | Path) -> EmitterData:
    """The plugin's arrays from a light-source model folder (raises :class:`BadInput`)."""
    from .model_io import read_light_model

    index, lf = read_light_model(model_dir)
    rel = (index["results"].get("files") or {}).get("photon_table")
    table = None
    if rel:
        path = Path(model_dir) / rel
        try:
            table = PhotonTable.load(path)
        except (OSError, KeyError, ValueError) as exc:
            raise BadInput(f"{path}: not a photon table written by this engine ({exc})") from None
        if tuple(table.views) != tuple(lf.grid.shape) or tuple(table.shape) != tuple(
            lf.plane.shape
        ):
            raise BadInput(
                f"{path}: views {list(table.views)} × pixels {list(table.shape)}: expected the "
                f"light field's {list(lf.grid.shape)} × {list(lf.plane.shape)}"
            )
    return emitter_data(lf, table)


def add_source(key: str, data: EmitterData) -> str:
    """Make ``data`` available to plugin instances created with ``source = key``."""
    _SOURCES[str(key)] = data
    return str(key)


def _source(key: str) -> EmitterData:
    if key not in _SOURCES:
        _SOURCES[key] = load_emitter_data(key)
    return _SOURCES[key]


# ---------------------------------------------------------------------------------------------
# the plugin


def register_lightfield_emitter(mi) -> None:
    """Register the ``"lightfield"`` emitter for the current (JIT) variant; idempotent.

    Scene dict: ``{"type": "lightfield", "source": MODEL_DIR or a key of add_source,
    "to_world": mi.ScalarTransform4f (light-field frame → scene), "scene_unit_mm": 1.0}``.
    """
    import drjit as dr

    variant = mi.variant()
    if variant in _REGISTERED:
        return
    if not dr.is_jit_v(mi.Float):
        raise BadInput(
            f"mitsuba variant {variant!r}: the light-field emitter needs a JIT variant "
            "(llvm_ad_rgb or cuda_ad_rgb)"
        )

    class LightFieldEmitter(mi.Emitter):
        """Python emitter: photons from the table (``sample_ray``), spot sum for NEE."""

        def __init__(self, props):
            mi.Emitter.__init__(self, props)
            self.m_flags = mi.EmitterFlags.DeltaPosition
            key = props.get("source", "")
            if not key:
                raise BadInput("lightfield emitter: 'source' missing (a model folder)")
            data = _source(str(key))
            unit = float(props.get("scene_unit_mm", 1.0))
            if not unit > 0:
                raise BadInput(f"lightfield emitter: scene_unit_mm = {unit}; must be > 0")
            tw = props.get("to_world", mi.ScalarTransform4f())
            self.to_world = mi.Transform4f(tw)
            self.to_local = mi.Transform4f(tw.inverse())
            self.unit = unit
            self.radiometric = (1000.0 / unit) ** 2  # W → flux in scene units², W/sr likewise
            self._load(data)

        def _load(self, e: EmitterData) -> None:
            self.k = int(e.prob.size)
            self.prob = mi.Float(e.prob)
            self.alias = mi.UInt32(e.alias)
            self.sign = [mi.Float(np.ascontiguousarray(e.sign[:, c])) for c in range(3)]
            self.flux = float(e.flux_w) * self.radiometric
            self.e = e
            self.spot_px = mi.Float(np.ascontiguousarray(e.spot_pos[:, 0], np.float32))
            self.spot_py = mi.Float(np.ascontiguousarray(e.spot_pos[:, 1], np.float32))
            self.spot_s0 = mi.Float(np.ascontiguousarray(e.spot_origin[:, 0], np.float32))
            self.spot_t0 = mi.Float(np.ascontiguousarray(e.spot_origin[:, 1], np.float32))
            self.spot_img = mi.Float(e.spot_images.ravel())
            self.n_spots = int(e.spot_pos.shape[0])
            dr.eval(self.prob, self.alias, self.sign, self.spot_img)

        # ---- light tracing: one photon of the table ---------------------------------------
        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            e = self.e
            rng = mi.PCG32()
            bits = [dr.reinterpret_array(mi.UInt32, x) for x in (sample1, *sample2, *sample3)]
            st = mi.UInt64(bits[0]) << 32 | mi.UInt64(bits[1] ^ (bits[4] << 16))
            sq = mi.UInt64(bits[2]) << 32 | mi.UInt64(bits[3] ^ (bits[4] >> 16))
            rng.seed(st, sq)
            slot = rng.next_uint32_bounded(self.k)
            keep = rng.next_float32() < dr.gather(mi.Float, self.prob, slot, active)
            sel = dr.select(keep, slot, dr.gather(mi.UInt32, self.alias, slot, active))
            ns, nt = e.shape
            nv = e.views[1]
            mn = sel // (ns * nt)
            k = sel - mn * (ns * nt)
            m = mn // nv
            n = mn - m * nv
            i = k // nt
            j = k - i * nt
            half, off = (0.5, 1.0) if e.kind == "bellq" else (1.0, 1.5)
            hu, hv = e.spacing

            def basis(idx, h, c0):  # position on S distributed as Φ (sum of uniforms)
                x = rng.next_float32() + half * (rng.next_float32() + rng.next_float32())
                return c0 - off * h + h * (mi.Float(idx) + x)

            u = basis(m, hu, e.first_centre[0])
            v = basis(n, hv, e.first_centre[1])
            s0, s1, t0, t1 = e.extent
            ds, dt = (s1 - s0) / ns, (t1 - t0) / nt

            def pixel(idx, pitch, lo):  # point on M distributed as the pixel's filter
                if e.interp == "bilinear":
                    x = rng.next_float32() + rng.next_float32() - 0.5
                else:
                    x = rng.next_float32()
                return lo + pitch * (mi.Float(idx) + x)

            s = pixel(i, ds, s0)
            t = pixel(j, dt, t0)
            if e.sensor_follows_filter:  # Setup A: into view mn's own sensor
                s += mi.Float(m) * hu + e.first_centre[0]
                t += mi.Float(n) * hv + e.first_centre[1]
            local_d = dr.normalize(mi.Vector3f(s - u, t - v, e.distance))
            origin = self.to_world @ (mi.Point3f(u, v, 0.0) / self.unit)
            direction = dr.normalize(self.to_world @ local_d)
            ray = mi.Ray3f(origin, direction)
            ray.time = time
            w = mi.Color3f(*[dr.gather(mi.Float, c, sel, active) for c in self.sign])
            return ray, mi.Spectrum(w * self.flux) & active

        # ---- next-event estimation: the spot sum (eq. 6.13) --------------------------------
        def _spot_value(self, idx, p_mm, active):
            """I_mn(ω)·(1000/unit)²/R² (scene units) of spot idx towards the local point p_mm."""
            e = self.e
            ns, nt = e.shape
            d = e.distance
            px = dr.gather(mi.Float, self.spot_px, idx, active)
            py = dr.gather(mi.Float, self.spot_py, idx, active)
            w = p_mm - mi.Vector3f(px, py, 0.0)
            ok = active & (w.z > 1e-6)
            wz = dr.select(ok, w.z, 1.0)
            s = px + d * w.x / wz
            t = py + d * w.y / wz
            s0, s1, t0, t1 = e.extent
            pitch_s, pitch_t = (s1 - s0) / ns, (t1 - t0) / nt
            fs = (s - dr.gather(mi.Float, self.spot_s0, idx, active)) / pitch_s - 0.5
            ft = (t - dr.gather(mi.Float, self.spot_t0, idx, active)) / pitch_t - 0.5
            i0 = mi.Int32(dr.floor(fs))
            j0 = mi.Int32(dr.floor(ft))
            a = fs - mi.Float(i0)
            b = ft - mi.Float(j0)
            val = mi.Color3f(0.0)
            base = mi.Int32(idx) * (ns * nt)
            for di, wi in ((0, 1.0 - a), (1, a)):
                for dj, wj in ((0, 1.0 - b), (1, b)):
                    ii, jj = i0 + di, j0 + dj
                    inside = ok & (ii >= 0) & (ii < ns) & (jj >= 0) & (jj < nt)
                    flat = mi.UInt32((base + ii * nt + jj) * 3)
                    tap = mi.Color3f(
                        *[dr.gather(mi.Float, self.spot_img, flat + c, inside) for c in range(3)]
                    )
                    val += dr.select(inside, wi * wj, 0.0) * tap
            r2 = dr.squared_norm(w)
            cos = wz * dr.rsqrt(r2)
            # I = D d²/cos³θ (W/sr, with MM2_TO_M2 in the images); E = I/R² with R in scene units
            fac = d * d / (cos * cos * cos) * self.radiometric / (r2 / (self.unit * self.unit))
            return dr.select(ok, val * fac, 0.0), mi.Point3f(px, py, 0.0)

        def sample_direction(self, it, sample, active=True):
            # every spot's value towards it.p, then one spot ∝ Σ_c |value| (one shadow ray)
            p_mm = self.to_local @ it.p * self.unit
            vals, poss, mags = [], [], []
            total = mi.Float(0.0)
            for k in range(self.n_spots):
                val, pos = self._spot_value(mi.UInt32(k), p_mm, active)
                mag = dr.abs(val.x) + dr.abs(val.y) + dr.abs(val.z)
                vals.append(val)
                poss.append(pos)
                mags.append(mag)
                total += mag
            target = sample.x * total
            cum = mi.Float(0.0)
            chosen = mi.Bool(False)
            sel_val, sel_pos, sel_mag, sel_idx = (
                mi.Color3f(0.0),
                poss[0],
                mi.Float(0.0),
                mi.UInt32(0),
            )
            for k in range(self.n_spots):
                cum += mags[k]
                take = ~chosen & ((cum > target) | (k == self.n_spots - 1)) & (mags[k] > 0)
                sel_val = dr.select(take, vals[k], sel_val)
                sel_pos = dr.select(take, poss[k], sel_pos)
                sel_mag = dr.select(take, mags[k], sel_mag)
                sel_idx = dr.select(take, k, sel_idx)
                chosen |= take
            ok = active & chosen & (total > 0)
            pdf = dr.select(ok, sel_mag / dr.select(total > 0, total, 1.0), 0.0)
            ds = dr.zeros(mi.DirectionSample3f)
            ds.p = self.to_world @ (sel_pos / self.unit)
            ds.n = mi.Normal3f(0.0)
            ds.uv = mi.Point2f(mi.Float(sel_idx), 0.0)
            ds.time = it.time
            ds.pdf = pdf
            ds.delta = mi.Bool(True)
            vec = ds.p - it.p
            ds.dist = dr.norm(vec)
            ds.d = vec / ds.dist
            weight = sel_val / dr.select(pdf > 0, pdf, 1.0)
            return ds, mi.Spectrum(dr.select(ok, weight, 0.0))

        def pdf_direction(self, it, ds, active=True):
            return mi.Float(0.0)  # delta positions (as Mitsuba's point light)

        def eval_direction(self, it, ds, active=True):
            p_mm = self.to_local @ it.p * self.unit
            val, _ = self._spot_value(mi.UInt32(ds.uv.x), p_mm, active)
            return mi.Spectrum(val)

        def eval(self, si, active=True):
            return mi.Spectrum(0.0)  # no surface: rays cannot hit the spots

        def sample_wavelengths(self, si, sample, active=True):
            wav = dr.zeros(type(mi.Ray3f().wavelengths))
            return wav, mi.Spectrum(1.0)

        def to_string(self):
            e = self.e
            return (
                f"LightFieldEmitter[{e.views[0]}×{e.views[1]} {e.kind}, M {e.shape[0]}×"
                f"{e.shape[1]} at {e.distance:g} mm, {self.k} table entries]"
            )

    mi.register_emitter(PLUGIN, lambda props: LightFieldEmitter(props))
    _REGISTERED.add(variant)


# ---------------------------------------------------------------------------------------------
# a room to render it in


@dataclass(frozen=True)
class Room:
    """A closed box room in the light-field frame (mm): the ceiling is S (z = 0), the floor at
    z = ``height`` (light towards +z is "down"), walls at ``x = ±width/2``, ``y = ±depth/2``.
    A diffuse box stands on the floor; the left wall is red, the right one green (so the
    indirect light has colour). The ceiling has an opening of ``opening_half`` around the
    light (the recessed luminaire); behind it the light-field scene has a black patch."""

    width: float = 3000.0
    depth: float = 3000.0
    height: float = 2500.0
    box_size: float = 500.0
    box_centre: tuple[float, float] = (450.0, 300.0)


def _diffuse(rgb) -> dict:
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": [float(x) for x in rgb]}}


#: a Lambertian BSDF that reflects towards the camera (``eval``) but ends the path (``sample``
#: has weight 0): in a light-tracing render it keeps the light's first diffuse hit only
DIFFUSE_ONCE = "diffuse_once"
_ONCE_REGISTERED: set[str] = set()


def _diffuse_once(rgb) -> dict:
    return {"type": DIFFUSE_ONCE, "reflectance": [float(x) for x in rgb]}


def register_diffuse_once(mi) -> None:
    """Register :data:`DIFFUSE_ONCE` (``{"type": "diffuse_once", "reflectance": [r, g, b]}``)
    for the current variant; idempotent. ``eval``/``pdf`` are Mitsuba's ``diffuse`` (one-sided,
    ρ/π cos θ_o); ``sample`` returns weight 0, so ``ptracer`` splats the first room hit of
    every light path to the camera and goes no further (the luminaire's own mirrors, lenses
    and diffusers keep their BSDFs: their bounces do not end the path)."""
    import drjit as dr

    variant = mi.variant()
    if variant in _ONCE_REGISTERED:
        return

    class DiffuseOnce(mi.BSDF):
        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            r = props["reflectance"]
            self.refl = mi.Color3f(float(r[0]), float(r[1]), float(r[2]))
            flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
            self.m_components = [flags]
            self.m_flags = flags

        def sample(self, ctx, si, sample1, sample2, active=True):
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
            bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
            bs.sampled_component = mi.UInt32(0)
            return bs, mi.Spectrum(0.0)  # the path ends here

        def _ok(self, si, wo):
            return (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)

        def eval(self, ctx, si, wo, active=True):
            val = self.refl * dr.inv_pi * mi.Frame3f.cos_theta(wo)
            return dr.select(self._ok(si, wo), val, 0.0)

        def pdf(self, ctx, si, wo, active=True):
            p = mi.warp.square_to_cosine_hemisphere_pdf(wo)
            return dr.select(self._ok(si, wo), p, 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def traverse(self, callback):
            pass

        def to_string(self):
            return f"DiffuseOnce[reflectance={self.refl}]"

    mi.register_bsdf(DIFFUSE_ONCE, lambda props: DiffuseOnce(props))
    _ONCE_REGISTERED.add(variant)


def _quad(mi, centre, normal_axis: str, sign: float, half, bsdf: dict) -> dict:
    """A rectangle centred at ``centre`` facing ``sign·axis`` with half-sizes ``half``."""
    T = mi.ScalarTransform4f
    tr = T().translate([float(c) for c in centre])
    if normal_axis == "z":
        rot = T() if sign > 0 else T().rotate([1.0, 0.0, 0.0], 180.0)
        sx, sy = half
    elif normal_axis == "x":
        rot = T().rotate([0.0, 1.0, 0.0], 90.0 if sign > 0 else -90.0)
        sy, sx = half  # rotated local x is along −/+z, local y along y
    else:
        rot = T().rotate([1.0, 0.0, 0.0], -90.0 if sign > 0 else 90.0)
        sx, sy = half
    return {"type": "rectangle", "to_world": tr @ rot @ T().scale([sx, sy, 1.0]), "bsdf": bsdf}


def room_geometry(
    mi,
    room: Room,
    opening_half: tuple[float, float],
    lf_patch: bool,
    once: bool = False,
    shade: tuple[float, float, float, float, float] | None = None,
) -> dict:
    """Mitsuba shapes of the room (mm). ``lf_patch``: a black patch 1 mm behind the opening.

    ``once``: every room surface is :data:`DIFFUSE_ONCE` (it reflects towards the camera but
    ends the light path: a light-tracing render then holds only light whose first hit outside
    the luminaire is the visible surface). ``shade = (s0, s1, t0, t1, d)``: a black shade
    (:func:`shade_mesh`) from the opening to the measured region M at ``z = d``."""
    if once:
        register_diffuse_once(mi)
    diffuse = _diffuse_once if once else _diffuse
    w2, d2, h = room.width / 2, room.depth / 2, room.height
    ox, oy = (float(x) for x in opening_half)
    if not (0 < ox < w2 and 0 < oy < d2):
        raise BadInput(
            f"room: the light's opening on S (±{ox:g} × ±{oy:g} mm) does not fit the "
            f"{room.width:g} × {room.depth:g} mm ceiling"
        )
    white, floor = diffuse([0.7] * 3), diffuse([0.5] * 3)
    out = {
        "floor": _quad(mi, (0, 0, h), "z", -1, (w2, d2), floor),
        "wall_left": _quad(mi, (-w2, 0, h / 2), "x", +1, (d2, h / 2), diffuse([0.6, 0.2, 0.2])),
        "wall_right": _quad(mi, (w2, 0, h / 2), "x", -1, (d2, h / 2), diffuse([0.2, 0.6, 0.2])),
        "wall_back": _quad(mi, (0, d2, h / 2), "y", -1, (w2, h / 2), white),
        "wall_front": _quad(mi, (0, -d2, h / 2), "y", +1, (w2, h / 2), white),
        # the ceiling (facing +z, into the room) around the opening
        "ceil_l": _quad(mi, ((-w2 - ox) / 2, 0, 0), "z", +1, ((w2 - ox) / 2, d2), white),
        "ceil_r": _quad(mi, ((w2 + ox) / 2, 0, 0), "z", +1, ((w2 - ox) / 2, d2), white),
        "ceil_b": _quad(mi, (0, (-d2 - oy) / 2, 0), "z", +1, (ox, (d2 - oy) / 2), white),
        "ceil_t": _quad(mi, (0, (d2 + oy) / 2, 0), "z", +1, (ox, (d2 - oy) / 2), white),
    }
    bx, by = room.box_centre
    s = room.box_size / 2
    T = mi.ScalarTransform4f
    out["box"] = {
        "type": "cube",
        "to_world": T().translate([bx, by, h - s]) @ T().scale([s, s, s]),
        "bsdf": diffuse([0.6, 0.6, 0.3]),
    }
    if lf_patch:
        out["opening_patch"] = _quad(mi, (0, 0, -1.0), "z", +1, (ox, oy), _diffuse([0, 0, 0]))
    if shade is not None:
        out["shade"] = shade_mesh(mi, room, (ox, oy), shade)
    return out


def shade_mesh(mi, room: Room, opening_half, shade) -> object:
    """A black (absorbing, both sides) shade: the four sides of the frustum from the ceiling
    opening ``±opening_half`` at z = 0 to the measured region ``M = [s0, s1] × [t0, t1]`` at
    ``z = d``. A straight ray that enters the frustum through the opening leaves it through M
    or through a side (it is convex), so the shade passes exactly the light the light field
    holds and absorbs the light through the opening that misses M; it is open at the bottom."""
    from ...sim.meshes import triangle_mesh

    s0, s1, t0, t1, d = (float(x) for x in shade)
    ox, oy = (float(x) for x in opening_half)
    if (
        not (0 < d < room.height)
        or max(abs(s0), abs(s1)) >= room.width / 2
        or max(abs(t0), abs(t1)) >= room.depth / 2
    ):
        raise BadInput(
            f"room: the shade down to M ([{s0:g}, {s1:g}] × [{t0:g}, {t1:g}] mm at {d:g} mm) "
            f"does not fit the {room.width:g} × {room.depth:g} × {room.height:g} mm room"
        )
    top = [(-ox, -oy, 0.0), (ox, -oy, 0.0), (ox, oy, 0.0), (-ox, oy, 0.0)]
    bottom = [(s0, t0, d), (s1, t0, d), (s1, t1, d), (s0, t1, d)]
    v = np.array(top + bottom, float)
    f = np.array(
        [[k, (k + 1) % 4, 4 + k] for k in range(4)]
        + [[(k + 1) % 4, 4 + (k + 1) % 4, 4 + k] for k in range(4)]
    )
    return triangle_mesh(mi, "shade", v, f, albedo=0.0)


def room_camera(room: Room, width: int, height: int, fov_deg: float = 80.0):
    """A pinhole camera near the front wall under the ceiling, looking at the floor, the box
    and the back and side walls (image rows grow towards the floor)."""
    from ... import camera as cam_mod

    pos = np.array([0.0, -0.45 * room.depth, 0.2 * room.height])
    target = np.array([0.0, 0.15 * room.depth, 0.8 * room.height])
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
    return cam_mod.look_at_camera(pos, target, np.array([0.0, 0.0, 1.0]), width, height, f)


#: bounces a truth path may take inside the luminaire (mirrors, lenses) on top of the room's
#: depth: the same allowance as the ptracer references of ``reference_renders``
LUMINAIRE_DEPTH = 16


def _integrator(kind: str, max_depth: int, roulette: bool = False) -> dict:
    if kind not in ("path", "ptracer"):
        raise BadInput(f"integrator: {kind!r}; allowed: path, ptracer")
    if max_depth < 2:
        raise BadInput(f"max_depth: {max_depth}; allowed: an integer >= 2 (2 = direct light)")
    # rr_depth = max_depth: no Russian roulette for the light field (it would end every path
    # of negative weight); the truth's weights are positive and keep Mitsuba's default (5)
    out = {"type": kind, "max_depth": int(max_depth), "hide_emitters": True}
    if not roulette:
        out["rr_depth"] = int(max_depth)
    return out


def room_scene(
    mi,
    room: Room,
    light: dict,
    opening_half: tuple[float, float],
    lf_patch: bool,
    integrator: str,
    max_depth: int,
    resolution: tuple[int, int],
    spp: int,
    once: bool = False,
    shade=None,
    roulette: bool = False,
) -> dict:
    """The Mitsuba scene dict: the room, ``light`` (scene entries), a camera, an integrator.
    ``once``, ``shade``: :func:`room_geometry`."""
    cam = room_camera(room, *resolution)
    return {
        "type": "scene",
        "integrator": _integrator(integrator, max_depth, roulette),
        **room_geometry(mi, room, opening_half, lf_patch, once, shade),
        **light,
        "sensor": cam.mitsuba_sensor(mi, spp),
    }


def lightfield_light(source: str) -> dict:
    """The scene entry of the light field (its own frame is the room's: identity)."""
    return {"light": {"type": PLUGIN, "source": str(source), "scene_unit_mm": 1.0}}


def measured_region(data: EmitterData) -> tuple[float, float, float, float, float]:
    """``(s0, s1, t0, t1, d)``: the region of the plane z = d that the light field holds
    (Setup A: the union of the views' own M, moved by the filter centres)."""
    s0, s1, t0, t1 = data.extent
    if data.sensor_follows_filter:
        (nu, nv), (hu, hv), (cu, cv) = data.views, data.spacing, data.first_centre
        s0, s1 = s0 + cu, s1 + cu + (nu - 1) * hu
        t0, t1 = t0 + cv, t1 + cv + (nv - 1) * hv
    return (float(s0), float(s1), float(t0), float(t1), float(data.distance))


def render_room(
    source: str | Path,
    room: Room = Room(),
    integrator: str = "path",
    max_depth: int = 8,
    resolution: tuple[int, int] = (160, 120),
    spp: int = 64,
    seed: int = 0,
    variant: str | None = None,
    shade: bool = False,
) -> np.ndarray:
    """Render the room lit by the light field ``source`` (model folder or :func:`add_source`
    key); returns the radiance image (H, W, 3), W/(m²·sr). ``max_depth`` 2 is the direct
    light (the light field starts outside the luminaire); ``shade``: :func:`shade_mesh`."""
    from ...sim.runtime import mitsuba

    mi, _ = mitsuba(variant)
    register_lightfield_emitter(mi)
    data = _source(str(source))
    scene = room_scene(
        mi,
        room,
        lightfield_light(str(source)),
        _opening(data),
        True,
        integrator,
        max_depth,
        resolution,
        spp,
        shade=measured_region(data) if shade else None,
    )
    img = mi.render(mi.load_dict(scene), seed=int(seed), spp=int(spp))
    return np.array(img, dtype=np.float64)[..., :3]


def _opening(data: EmitterData) -> tuple[float, float]:
    """Half-size of the ceiling opening: the region of S the photons leave, + 1 mm."""
    return (data.support_half[0] + 1.0, data.support_half[1] + 1.0)


def render_room_truth(
    luminaire: dict,
    position_mm: tuple[float, float, float],
    opening_half: tuple[float, float],
    room: Room = Room(),
    part: str = "all",
    max_depth: int = 8,
    resolution: tuple[int, int] = (160, 120),
    spp: int = 64,
    seed: int = 0,
    variant: str | None = None,
    shade=None,
) -> np.ndarray:
    """The same room lit by the luminaire's own geometry (meshes, emitters, reflectors as
    :mod:`reference_renders` builds them) at ``position_mm`` in the light-field frame, behind
    the same ceiling opening (the ceiling blocks what the grid on S did not measure).

    Light tracing (``ptracer``: a path tracer from the camera cannot find a bulb behind a
    mirror). Depth counts the luminaire's internal bounces too, so the truth gets
    :data:`LUMINAIRE_DEPTH` more than ``max_depth``. ``part``: ``"all"`` (the room diffuse)
    or ``"direct"`` (the room :data:`DIFFUSE_ONCE`: light whose first hit outside the
    luminaire is the visible surface, however often it bounced inside). ``shade``: the region
    ``(s0, s1, t0, t1, d)`` of :func:`shade_mesh`, or None."""
    from ...sim.runtime import mitsuba
    from .luminaire_geometry import luminaire_geometry
    from .luminaires import validate_luminaire
    from .reference_renders import _luminaire_scene_dict

    if part not in ("all", "direct"):
        raise BadInput(f"part: {part!r}; allowed: all, direct")
    mi, _ = mitsuba(variant)
    geom = luminaire_geometry(validate_luminaire(luminaire), np.asarray(position_mm, float))
    if geom.emitter_positions()[:, 2].max() > 0.0:
        raise BadInput(
            f"luminaire position {list(position_mm)}: the luminaire reaches z = "
            f"{geom.emitter_positions()[:, 2].max():.1f} mm, in front of S (the ceiling)"
        )
    depth = (2 if part == "direct" else max_depth) + LUMINAIRE_DEPTH
    with tempfile.TemporaryDirectory(prefix="acqlab_room_") as tmp:
        light = _luminaire_scene_dict(mi, geom, Path(tmp))
        scene = room_scene(
            mi,
            room,
            light,
            opening_half,
            False,
            "ptracer",
            depth,
            resolution,
            spp,
            once=part == "direct",
            shade=shade,
            roulette=True,
        )
        img = mi.render(mi.load_dict(scene), seed=int(seed), spp=int(spp))
    return np.array(img, dtype=np.float64)[..., :3]


def opening_light(
    luminaire: dict,
    position_mm: tuple[float, float, float],
    opening_half: tuple[float, float],
    region: tuple[float, float, float, float, float],
    photons: int = 400_000,
    seed: int = 0,
    variant: str | None = None,
) -> dict:
    """The luminaire's light through the ceiling opening, and how much of it misses M.

    Photons traced through the luminaire's geometry (:class:`photon_transport.Photons`),
    followed in straight lines from where they leave it: through the opening ``±opening_half``
    at z = 0, then to ``z = d`` inside ``region = (s0, s1, t0, t1, d)`` or not. Returns the
    mean-channel powers (W) ``emitted``, ``through_opening``, ``missing_m`` (through the
    opening, outside M at z = d: light the light field cannot hold), ``missing_fraction`` =
    missing_m / through_opening and its binomial standard error."""
    from ...sim.runtime import mitsuba
    from .luminaires import validate_luminaire
    from .photon_transport import Photons

    mi, _ = mitsuba(variant)
    ph = Photons(mi, validate_luminaire(luminaire), np.asarray(position_mm, float))
    rng = np.random.default_rng([int(seed), 6_13])
    o, d, w = ph.emit(rng, int(photons), int(photons))
    o, d, w, _ = ph.trace(rng, o, d, w)
    w = w.mean(axis=1)
    t0 = -o[:, 2] / d[:, 2]  # escaping photons have d_z > 0 and start behind S
    p0 = o + t0[:, None] * d
    ox, oy = opening_half
    through = (np.abs(p0[:, 0]) <= ox) & (np.abs(p0[:, 1]) <= oy) & (t0 >= 0)
    s0, s1, q0, q1, dist = region
    p1 = o + ((dist - o[:, 2]) / d[:, 2])[:, None] * d
    in_m = (p1[:, 0] >= s0) & (p1[:, 0] <= s1) & (p1[:, 1] >= q0) & (p1[:, 1] <= q1)
    p_open = float(w[through].sum())
    p_miss = float(w[through & ~in_m].sum())
    frac = p_miss / p_open if p_open > 0 else float("nan")
    n_open = int(through.sum())
    return {
        "emitted_w": float(ph.total_power.mean()),
        "through_opening_w": p_open,
        "missing_m_w": p_miss,
        "missing_fraction": frac,
        "missing_fraction_se": math.sqrt(frac * (1 - frac) / n_open) if n_open else float("nan"),
        "photons": int(photons),
    }


def rel_rms(a: np.ndarray, b: np.ndarray) -> float:
    """``√(Σ(a − b)²/Σ b²)`` over all pixels and channels (b is the reference)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    den = float(np.sum(b * b))
    return float(np.sqrt(np.sum((a - b) ** 2) / den)) if den > 0 else float("nan")


def _compare(fig: dict, key: str, mine: dict, truth: dict, noise_truth: dict) -> None:
    """Figures of the two-seed means ``mine`` (seeds 3, 4) against ``truth`` (seeds 1, 2)."""
    for part in ("direct", "indirect", "all"):
        a = 0.5 * (mine[3][part] + mine[4][part])
        ref = 0.5 * (truth[1][part] + truth[2][part])
        err = rel_rms(a, ref)
        lf_noise = rel_rms(mine[3][part], mine[4][part]) / 2.0
        fig[f"rel_rms_{key}_{part}"] = err
        fig[f"lightfield_mean_noise_{key}_{part}"] = lf_noise
        # what the noise of both means does not explain (0 when noise explains it all)
        excess = err**2 - lf_noise**2 - noise_truth[part] ** 2
        fig[f"excess_{key}_{part}"] = math.sqrt(max(excess, 0.0))
        fig[f"power_ratio_{key}_{part}"] = float(a.sum() / ref.sum())


def validate_room(
    source: str | Path,
    luminaire: dict,
    position_mm: tuple[float, float, float],
    room: Room = Room(),
    resolution: tuple[int, int] = (160, 120),
    spp: int = 64,
    max_depth: int = 24,
    integrators: tuple[str, ...] = ("path", "ptracer"),
    variant: str | None = None,
    truth_spp: int | None = None,
    shades: tuple[bool, ...] = (False, True),
    photons: int = 400_000,
) -> dict:
    """The light field's room against the luminaire's own room, direct and indirect.

    For each of ``shades`` (False: the open room; True: with the black shade of
    :func:`shade_mesh` in both renders, so the truth holds only the light the light field can
    hold): the truth (:func:`render_room_truth`, ``ptracer``, ``truth_spp``) at seeds 1 and 2,
    direct (room :data:`DIFFUSE_ONCE`) and all (``max_depth`` room depth), and the light field
    with each of ``integrators`` at seeds 3 and 4, direct (``max_depth`` 2) and all.
    Indirect = all − direct. ``rel_rms_<i>[_shade]_<part>`` (:func:`rel_rms`) compares the mean
    of the light field's two seeds with the mean of the truth's two; ``truth_noise`` is
    ``rel_rms(seed 1, seed 2)/√2`` (one truth image's noise), ``truth_mean_noise`` and
    ``lightfield_mean_noise`` half of the two seeds' ``rel_rms`` (the means' noise);
    ``excess`` = ``√(rel_rms² − both means' noise²)`` (0 if negative): the difference that
    noise does not explain. ``opening``: :func:`opening_light` (the fraction of the truth's
    light through the opening that misses M). With ``max_depth`` 24 and albedos ≤ 0.7, the
    light beyond the depth limit is < 0.7²³ ≈ 3·10⁻⁴ of the direct light on either side.

    Returns
    -------
    dict
        ``truth[_shade]`` / ``lightfield_<integrator>[_shade]``: ``{"direct", "indirect",
        "all"}`` images (two-seed means); ``figures``; ``settings``.
    """
    t0 = time.perf_counter()
    data = _source(str(source))
    opening = _opening(data)
    region = measured_region(data)
    truth_spp = int(truth_spp or spp)
    common = {"room": room, "resolution": resolution, "variant": variant}
    out: dict = {}
    fig: dict = {}
    for shade in shades:
        suffix = "_shade" if shade else ""
        truth = {}
        for seed in (1, 2):
            kw = {**common, "spp": truth_spp, "seed": seed, "shade": region if shade else None}
            d = render_room_truth(luminaire, position_mm, opening, part="direct", **kw)
            a = render_room_truth(luminaire, position_mm, opening, max_depth=max_depth, **kw)
            truth[seed] = {"direct": d, "all": a, "indirect": a - d}
        out[f"truth{suffix}"] = {k: 0.5 * (truth[1][k] + truth[2][k]) for k in truth[1]}
        noise = {}
        for part in ("direct", "indirect", "all"):
            diff = rel_rms(truth[1][part], truth[2][part])
            fig[f"truth_noise{suffix}_{part}"] = diff / math.sqrt(2.0)
            fig[f"truth_mean_noise{suffix}_{part}"] = noise[part] = diff / 2.0
        for integ in integrators:
            runs = {}
            for seed in (3, 4):
                kw = {**common, "spp": spp, "seed": seed, "shade": shade}
                d = render_room(source, integrator=integ, max_depth=2, **kw)
                a = render_room(source, integrator=integ, max_depth=max_depth, **kw)
                runs[seed] = {"direct": d, "all": a, "indirect": a - d}
            out[f"lightfield_{integ}{suffix}"] = {
                k: 0.5 * (runs[3][k] + runs[4][k]) for k in runs[3]
            }
            _compare(fig, integ + suffix, runs, truth, noise)
    out["opening"] = opening_light(luminaire, position_mm, opening, region, photons, 0, variant)
    fig["missing_fraction"] = out["opening"]["missing_fraction"]
    fig["wall_s"] = time.perf_counter() - t0
    out["figures"] = fig
    out["settings"] = {
        "room_mm": [room.width, room.depth, room.height],
        "box_mm": [room.box_size, *room.box_centre],
        "resolution": list(resolution),
        "spp": spp,
        "truth_spp": truth_spp,
        "max_depth": max_depth,
        "truth_extra_depth": LUMINAIRE_DEPTH,
        "integrators": list(integrators),
        "shades": list(shades),
        "opening_half_mm": list(opening),
        "measured_region_mm": list(region),
        "luminaire_position_mm": [float(x) for x in position_mm],
    }
    return out
