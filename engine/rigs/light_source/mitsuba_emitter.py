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


def room_geometry(mi, room: Room, opening_half: tuple[float, float], lf_patch: bool) -> dict:
    """Mitsuba shapes of the room (mm). ``lf_patch``: a black patch 1 mm behind the opening."""
    w2, d2, h = room.width / 2, room.depth / 2, room.height
    ox, oy = (float(x) for x in opening_half)
    if not (0 < ox < w2 and 0 < oy < d2):
        raise BadInput(
            f"room: the light's opening on S (±{ox:g} × ±{oy:g} mm) does not fit the "
            f"{room.width:g} × {room.depth:g} mm ceiling"
        )
    white, floor = _diffuse([0.7] * 3), _diffuse([0.5] * 3)
    out = {
        "floor": _quad(mi, (0, 0, h), "z", -1, (w2, d2), floor),
        "wall_left": _quad(mi, (-w2, 0, h / 2), "x", +1, (d2, h / 2), _diffuse([0.6, 0.2, 0.2])),
        "wall_right": _quad(mi, (w2, 0, h / 2), "x", -1, (d2, h / 2), _diffuse([0.2, 0.6, 0.2])),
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
        "bsdf": _diffuse([0.6, 0.6, 0.3]),
    }
    if lf_patch:
        out["opening_patch"] = _quad(mi, (0, 0, -1.0), "z", +1, (ox, oy), _diffuse([0, 0, 0]))
    return out


def room_camera(room: Room, width: int, height: int, fov_deg: float = 80.0):
    """A pinhole camera near the front wall under the ceiling, looking at the floor, the box
    and the back and side walls (image rows grow towards the floor)."""
    from ... import camera as cam_mod

    pos = np.array([0.0, -0.45 * room.depth, 0.2 * room.height])
    target = np.array([0.0, 0.15 * room.depth, 0.8 * room.height])
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
    return cam_mod.look_at_camera(pos, target, np.array([0.0, 0.0, 1.0]), width, height, f)


def _integrator(kind: str, max_depth: int) -> dict:
    if kind not in ("path", "ptracer"):
        raise BadInput(f"integrator: {kind!r}; allowed: path, ptracer")
    if max_depth < 2:
        raise BadInput(f"max_depth: {max_depth}; allowed: an integer >= 2 (2 = direct light)")
    # rr_depth = max_depth: no Russian roulette (it would end every path of negative weight)
    return {
        "type": kind,
        "max_depth": int(max_depth),
        "rr_depth": int(max_depth),
        "hide_emitters": True,
    }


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
) -> dict:
    """The Mitsuba scene dict: the room, ``light`` (scene entries), a camera, an integrator."""
    cam = room_camera(room, *resolution)
    return {
        "type": "scene",
        "integrator": _integrator(integrator, max_depth),
        **room_geometry(mi, room, opening_half, lf_patch),
        **light,
        "sensor": cam.mitsuba_sensor(mi, spp),
    }


def lightfield_light(source: str) -> dict:
    """The scene entry of the light field (its own frame is the room's: identity)."""
    return {"light": {"type": PLUGIN, "source": str(source), "scene_unit_mm": 1.0}}


def render_room(
    source: str | Path,
    room: Room = Room(),
    integrator: str = "path",
    max_depth: int = 8,
    resolution: tuple[int, int] = (160, 120),
    spp: int = 64,
    seed: int = 0,
    variant: str | None = None,
) -> np.ndarray:
    """Render the room lit by the light field ``source`` (model folder or :func:`add_source`
    key); returns the radiance image (H, W, 3), W/(m²·sr)."""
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
    integrator: str = "path",
    max_depth: int = 8,
    resolution: tuple[int, int] = (160, 120),
    spp: int = 64,
    seed: int = 0,
    variant: str | None = None,
) -> np.ndarray:
    """The same room lit by the luminaire's own geometry (meshes, emitters, reflectors as
    :mod:`reference_renders` builds them) at ``position_mm`` in the light-field frame, behind
    the same ceiling opening (the ceiling blocks what the grid on S did not measure)."""
    from ...sim.runtime import mitsuba
    from .luminaire_geometry import luminaire_geometry
    from .luminaires import validate_luminaire
    from .reference_renders import _luminaire_scene_dict

    mi, _ = mitsuba(variant)
    geom = luminaire_geometry(validate_luminaire(luminaire), np.asarray(position_mm, float))
    if geom.emitter_positions()[:, 2].max() > 0.0:
        raise BadInput(
            f"luminaire position {list(position_mm)}: the luminaire reaches z = "
            f"{geom.emitter_positions()[:, 2].max():.1f} mm, in front of S (the ceiling)"
        )
    with tempfile.TemporaryDirectory(prefix="acqlab_room_") as tmp:
        light = _luminaire_scene_dict(mi, geom, Path(tmp))
        scene = room_scene(
            mi, room, light, opening_half, False, integrator, max_depth, resolution, spp
        )
        img = mi.render(mi.load_dict(scene), seed=int(seed), spp=int(spp))
    return np.array(img, dtype=np.float64)[..., :3]


def rel_rms(a: np.ndarray, b: np.ndarray) -> float:
    """``√(Σ(a − b)²/Σ b²)`` over all pixels and channels (b is the reference)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    den = float(np.sum(b * b))
    return float(np.sqrt(np.sum((a - b) ** 2) / den)) if den > 0 else float("nan")


def validate_room(
    source: str | Path,
    luminaire: dict,
    position_mm: tuple[float, float, float],
    room: Room = Room(),
    resolution: tuple[int, int] = (160, 120),
    spp: int = 64,
    max_depth: int = 8,
    integrators: tuple[str, ...] = ("path", "ptracer"),
    variant: str | None = None,
) -> dict:
    """The light field's room against the luminaire's own room, direct and indirect.

    Renders: the truth (``path``) with seeds 1 and 2 at ``max_depth`` 2 (direct light: emitter
    → surface → camera) and at ``max_depth`` (all), and the light field with each of
    ``integrators`` at seeds 3 and 4 likewise. Indirect = all − direct. ``rel_rms_<i>_<part>``
    (:func:`rel_rms`) compares the mean of the light field's two seeds with the mean of the
    truth's two; ``truth_noise`` is ``rel_rms(seed 1, seed 2)/√2`` (one truth image's noise),
    ``truth_mean_noise`` and ``lightfield_mean_noise`` half of the two seeds' ``rel_rms`` (the
    means' noise); ``excess`` = ``√(rel_rms² − both means' noise²)`` (0 if negative): the
    difference that noise does not explain. The luminaire's internal bounces (reflectors)
    count as depth in the truth, so its direct part is exact for luminaires without
    reflectors only (``reflector_bounces`` says whether the luminaire has any).

    Returns
    -------
    dict
        ``truth`` / ``lightfield_<integrator>``: ``{"direct", "indirect", "all"}`` images;
        ``figures``: ``rel_rms_<integrator>_<part>``, ``lightfield_mean_noise_<i>_<part>``,
        ``excess_<i>_<part>``, ``truth_noise_<part>``, ``truth_mean_noise_<part>``,
        ``power_ratio_<integrator>_<part>`` (Σ light field / Σ truth), ``wall_s``.
    """
    t0 = time.perf_counter()
    data = _source(str(source))
    opening = _opening(data)
    common = {"room": room, "resolution": resolution, "spp": spp, "variant": variant}
    truth = {}
    for seed in (1, 2):
        d = render_room_truth(luminaire, position_mm, opening, max_depth=2, seed=seed, **common)
        a = render_room_truth(
            luminaire, position_mm, opening, max_depth=max_depth, seed=seed, **common
        )
        truth[seed] = {"direct": d, "all": a, "indirect": a - d}
    out: dict = {"truth": {k: 0.5 * (truth[1][k] + truth[2][k]) for k in truth[1]}}
    fig: dict = {}
    for part in ("direct", "indirect", "all"):
        diff = rel_rms(truth[1][part], truth[2][part])
        fig[f"truth_noise_{part}"] = diff / math.sqrt(2.0)
        fig[f"truth_mean_noise_{part}"] = diff / 2.0
    for integ in integrators:
        runs = {}
        for seed in (3, 4):
            d = render_room(source, room, integ, 2, resolution, spp, seed, variant)
            a = render_room(source, room, integ, max_depth, resolution, spp, seed, variant)
            runs[seed] = {"direct": d, "all": a, "indirect": a - d}
        imgs = {k: 0.5 * (runs[3][k] + runs[4][k]) for k in runs[3]}
        out[f"lightfield_{integ}"] = imgs
        for part, img in imgs.items():
            ref = out["truth"][part]
            err = rel_rms(img, ref)
            lf_noise = rel_rms(runs[3][part], runs[4][part]) / 2.0
            fig[f"rel_rms_{integ}_{part}"] = err
            fig[f"lightfield_mean_noise_{integ}_{part}"] = lf_noise
            # what the noise of both means does not explain (0 when noise explains it all)
            excess = err**2 - lf_noise**2 - fig[f"truth_mean_noise_{part}"] ** 2
            fig[f"excess_{integ}_{part}"] = math.sqrt(max(excess, 0.0))
            fig[f"power_ratio_{integ}_{part}"] = float(img.sum() / ref.sum())
    desc_shapes = luminaire.get("shapes", [])
    fig["reflector_bounces"] = any(
        s.get("material", {}).get("type") in ("mirror", "rough_conductor", "dielectric", "diffuse")
        for s in desc_shapes
    )
    fig["wall_s"] = time.perf_counter() - t0
    out["figures"] = fig
    return out
