"""Luminaire descriptions: built-in presets, validation, power scaling (thesis §6.7, fig. 6.16-6.19).

A luminaire is a JSON-able dict (``docs/light-source.md``, "Luminaire files")::

    {"format": "acquisition_lab.luminaire", "schema": 1, "name": "...",
     "shapes": [{"name": ..., "vertices": [[x, y, z], ...], "faces": [[i, j, k], ...],
                 "material": {"type": "emitter", "radiance": [r, g, b]} | ...}],
     "points": [{"name": ..., "position": [x, y, z], "intensity": [r, g, b],
                 "direction": [0, 0, 1], "cone_deg": 180.0, "blend_deg": 0.0}]}

in the luminaire's own frame (mm): it emits towards +z with its front at z = 0. Emitter
triangles are Lambertian with radiance ``L`` (W/(m²·sr)) on the side their normal points to
(counter-clockwise winding, ``n ∝ (v1 − v0) × (v2 − v0)``); their power is ``π·L·A`` per
channel. A point has intensity ``I`` (W/sr) inside a cone of half angle ``cone_deg`` around
``direction``, falling off linearly in angle over the last ``blend_deg`` (Mitsuba's ``spot``
profile); its power is ``2π·I·(1 + (sin a − sin c)/(c − a))`` with ``c`` the cone and
``a = c − blend`` (``2π·I·(1 − cos c)`` without blend, ``4π·I`` for ``cone_deg = 180``).

Pure numpy (no Mitsuba): the photon pass (:mod:`photon_pass`) and the reference renders
(:mod:`reference_renders`) turn a description into a scene.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ...errors import BadInput
from ...units import MM2_TO_M2
from .schema import LUMINAIRE_PRESETS

FORMAT = "acquisition_lab.luminaire"
SCHEMA_VERSION = 1
MATERIALS = ("emitter", "mirror", "rough_conductor", "dielectric", "diffuse", "absorber")

# ---------------------------------------------------------------------------------------------
# mesh builders (numpy, luminaire frame, mm)


def _orient(v: np.ndarray, f: np.ndarray, outward_from: np.ndarray | None) -> np.ndarray:
    """Flip faces whose normal points towards ``outward_from`` (a point inside a closed body)."""
    if outward_from is None:
        return f
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    inward = np.einsum("ij,ij->i", n, (a + b + c) / 3 - outward_from) < 0
    f = f.copy()
    f[inward] = f[inward][:, [0, 2, 1]]
    return f


def _shape(name: str, v: np.ndarray, f: np.ndarray, material: dict) -> dict:
    return {
        "name": name,
        "vertices": np.round(np.asarray(v, float), 9).tolist(),
        "faces": np.asarray(f, int).tolist(),
        "material": material,
    }


def _sphere(centre: tuple[float, float, float], radius: float, rings: int = 12, seg: int = 24):
    """UV sphere, outward normals."""
    th = np.linspace(0, math.pi, rings + 1)[1:-1]
    ph = 2 * math.pi * np.arange(seg) / seg
    ring = np.stack(
        [
            np.outer(np.sin(th), np.cos(ph)).ravel(),
            np.outer(np.sin(th), np.sin(ph)).ravel(),
            np.repeat(np.cos(th), seg),
        ],
        axis=1,
    )
    v = np.vstack([[0, 0, 1], ring, [0, 0, -1]]) * radius + np.asarray(centre, float)
    faces = []
    for j in range(seg):
        faces.append([0, 1 + j, 1 + (j + 1) % seg])
    for k in range(rings - 2):
        for j in range(seg):
            a, b = 1 + k * seg + j, 1 + k * seg + (j + 1) % seg
            faces += [[a, a + seg, b], [b, a + seg, b + seg]]
    last = 1 + (rings - 1) * seg
    base = 1 + (rings - 2) * seg
    for j in range(seg):
        faces.append([base + j, last, base + (j + 1) % seg])
    return v, _orient(v, np.array(faces), np.asarray(centre, float))


def _revolution(r: np.ndarray, z: np.ndarray, seg: int = 96):
    """Surface of revolution about the z axis through the profile ``(r_k, z_k)``."""
    ph = 2 * math.pi * np.arange(seg) / seg
    v = np.stack(
        [np.outer(r, np.cos(ph)).ravel(), np.outer(r, np.sin(ph)).ravel(), np.repeat(z, seg)],
        axis=1,
    )
    faces = []
    for k in range(len(r) - 1):
        for j in range(seg):
            a, b = k * seg + j, k * seg + (j + 1) % seg
            faces += [[a, b, a + seg], [b, b + seg, a + seg]]
    return v, np.array(faces)


def _disk(radius: float, z: float, seg: int = 128, centre=(0.0, 0.0), area_matched=True):
    """A polygon disk facing +z; ``area_matched`` scales it to the area ``π r²``."""
    ph = 2 * math.pi * np.arange(seg) / seg
    if area_matched:
        radius = radius * math.sqrt(2 * math.pi / (seg * math.sin(2 * math.pi / seg)))
    rim = np.stack(
        [centre[0] + radius * np.cos(ph), centre[1] + radius * np.sin(ph), np.full(seg, z)], 1
    )
    v = np.vstack([[centre[0], centre[1], z], rim])
    f = np.array([[0, 1 + j, 1 + (j + 1) % seg] for j in range(seg)])
    return v, f


def _annulus(r0: float, r1: float, z: float, seg: int = 96):
    """A flat ring ``r0 ≤ r ≤ r1`` at height ``z`` facing +z."""
    v, f = _revolution(np.array([r0, r1]), np.array([z, z]), seg)
    return v, _orient_up(v, f)


def _orient_up(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    f = f.copy()
    down = n[:, 2] < 0
    f[down] = f[down][:, [0, 2, 1]]
    return f


def _rect(x0: float, x1: float, y0: float, y1: float, z: float):
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _box(lo, hi):
    """Closed box, outward normals."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)])
    quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    f = np.array([t for q in quads for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))])
    return v, _orient(v, f, (lo + hi) / 2)


def _paraboloid(f_mm: float, r_in: float, r_out: float, z_rim: float, rings: int = 48, seg=96):
    """``z = r²/(4f) + const`` with the rim ``r_out`` at ``z_rim``; returns also the focus z."""
    r = np.linspace(r_in, r_out, rings + 1)
    z0 = z_rim - r_out**2 / (4 * f_mm)
    v, f = _revolution(r, z0 + r**2 / (4 * f_mm), seg)
    return v, f, z0 + f_mm


# ---------------------------------------------------------------------------------------------
# presets


def _base(name: str, shapes: list[dict], points: list[dict] | None = None) -> dict:
    return {
        "format": FORMAT,
        "schema": SCHEMA_VERSION,
        "name": name,
        "shapes": shapes,
        "points": points or [],
    }


WARM = [1.0, 0.85, 0.62]


def _flashlight() -> dict:
    """Bulb (r 1 mm) 1.5 mm behind the focus of a paraboloid (f 5 mm, aperture ⌀ 24 mm): a
    bright ring around a darker centre. ⌀ 24 mm lies inside the region the 5×5 and 7×7 grids
    of table 6.3 cover completely (filter centres ±15 mm)."""
    v, f, zf = _paraboloid(5.0, 3.0, 12.0, 0.0)
    sv, sf = _sphere((0.0, 0.0, zf - 1.5), 1.0)
    dv, df = _disk(3.0, float(v[:, 2].min()) - 0.01, 48, area_matched=False)
    return _base(
        "flashlight",
        [
            _shape("reflector", v, f, {"type": "mirror", "reflectance": [0.9, 0.9, 0.9]}),
            _shape("bulb", sv, sf, {"type": "emitter", "radiance": WARM}),
            _shape("socket", dv, df, {"type": "absorber"}),
        ],
    )


def _bike_light() -> dict:
    """Faceted parabolic-cylinder reflector (50 × 25 mm, 10 flat strips), bulb (r 0.9) in focus."""
    fmm, half_w, half_h, n = 12.0, 25.0, 12.5, 10
    x = np.linspace(-half_w, half_w, n + 1)
    z = x**2 / (4 * fmm) - half_w**2 / (4 * fmm)
    v = np.concatenate(
        [
            np.stack([x, np.full_like(x, -half_h), z], 1),
            np.stack([x, np.full_like(x, half_h), z], 1),
        ]
    )
    f = np.array(
        [t for k in range(n) for t in ([k, k + 1, n + 1 + k], [k + 1, n + 2 + k, n + 1 + k])]
    )
    shapes = [_shape("reflector", v, f, {"type": "mirror", "reflectance": [0.88, 0.88, 0.88]})]
    for side, y in (("left", -half_h), ("right", half_h)):
        cv = np.vstack([[0.0, y, 0.0], np.stack([x, np.full_like(x, y), z], 1)])
        cf = np.array([[0, 1 + k, 2 + k] for k in range(n)])
        shapes.append(
            _shape(f"cap_{side}", cv, cf, {"type": "mirror", "reflectance": [0.88, 0.88, 0.88]})
        )
    sv, sf = _sphere((0.0, 0.0, float(z.min()) + fmm), 0.9)
    shapes.append(_shape("bulb", sv, sf, {"type": "emitter", "radiance": WARM}))
    return _base("bike_light", shapes)


def _led_flashlight() -> dict:
    """Three 1.5 mm LED dies in a triangle (r 3 mm) in a shallow rough conical reflector
    (⌀ 20 mm)."""
    z_led = -8.0
    rv, rf = _revolution(np.linspace(6.0, 10.0, 9), np.linspace(z_led, 0.0, 9), 96)
    shapes = [
        _shape(
            "reflector",
            rv,
            rf,
            {"type": "rough_conductor", "reflectance": [0.85, 0.85, 0.85], "alpha": 0.08},
        )
    ]
    bv, bf = _disk(6.0, z_led - 0.01, 48, area_matched=False)
    shapes.append(_shape("board", bv, bf, {"type": "absorber"}))
    for k, ang in enumerate((90.0, 210.0, 330.0)):
        cx, cy = 3.0 * math.cos(math.radians(ang)), 3.0 * math.sin(math.radians(ang))
        lv, lf = _rect(cx - 0.75, cx + 0.75, cy - 0.75, cy + 0.75, z_led + 0.01)
        shapes.append(_shape(f"led_{k}", lv, lf, {"type": "emitter", "radiance": [0.9, 0.95, 1.0]}))
    return _base("led_flashlight", shapes)


def _headlight() -> dict:
    """Paraboloid (f 15 mm, ⌀ 80 mm): specular core, rough outer ring, shielded bulb, glass."""
    fmm = 15.0
    z_rim = -3.0
    v1, f1, zf = _paraboloid(fmm, 6.0, 28.0, z_rim - (40.0**2 - 28.0**2) / (4 * fmm), 36)
    v2, f2, _ = _paraboloid(fmm, 28.0, 40.0, z_rim, 16)
    sv, sf = _sphere((0.0, 0.0, zf), 1.5)
    hv, hf = _disk(3.0, zf + 3.0, 32, area_matched=False)
    gv, gf = _box((-41.0, -41.0, -2.0), (41.0, 41.0, 0.0))
    return _base(
        "headlight",
        [
            _shape("reflector", v1, f1, {"type": "mirror", "reflectance": [0.9, 0.9, 0.9]}),
            _shape(
                "spread_ring",
                v2,
                f2,
                {"type": "rough_conductor", "reflectance": [0.85, 0.85, 0.85], "alpha": 0.25},
            ),
            _shape("bulb", sv, sf, {"type": "emitter", "radiance": [1.0, 0.95, 0.85]}),
            _shape("shield", hv, hf, {"type": "absorber"}),
            _shape("cover_glass", gv, gf, {"type": "dielectric", "ior": 1.5}),
        ],
    )


#: Geometry of the known-answer presets (mm), shared with the tests.
DISK_RADIUS_MM = 10.0
PINHOLE = {"source_depth": 20.0, "plate_depth": 10.0, "radius": 3.0, "can_radius": 8.0}


def _lambertian_disk() -> dict:
    """Disk ``r = 10`` mm at z = 0 facing +z (128-gon with the area ``π r²``)."""
    v, f = _disk(DISK_RADIUS_MM, 0.0, 128)
    return _base(
        "lambertian_disk", [_shape("disk", v, f, {"type": "emitter", "radiance": [1.0, 1.0, 1.0]})]
    )


def _pinhole_point() -> dict:
    """Isotropic point 20 mm behind S's side of a plate with a 3 mm hole at 10 mm, in a can."""
    p = PINHOLE
    av, af = _annulus(p["radius"], p["can_radius"], -p["plate_depth"])
    cv, cf = _revolution(
        np.array([p["can_radius"]] * 2), np.array([-p["source_depth"] - 5.0, -p["plate_depth"]])
    )
    bv, bf = _disk(p["can_radius"], -p["source_depth"] - 5.0, 96, area_matched=False)
    absorb = {"type": "absorber"}
    return _base(
        "pinhole_point",
        [
            _shape("plate", av, af, absorb),
            _shape("can", cv, cf, absorb),
            _shape("back", bv, bf, absorb),
        ],
        [
            {
                "name": "point",
                "position": [0.0, 0.0, -p["source_depth"]],
                "intensity": [1.0, 1.0, 1.0],
                "direction": [0.0, 0.0, 1.0],
                "cone_deg": 180.0,
                "blend_deg": 0.0,
            }
        ],
    )


_PRESETS = {
    "flashlight": _flashlight,
    "bike_light": _bike_light,
    "led_flashlight": _led_flashlight,
    "headlight": _headlight,
    "lambertian_disk": _lambertian_disk,
    "pinhole_point": _pinhole_point,
}
assert set(_PRESETS) == set(LUMINAIRE_PRESETS)


def preset_luminaire(name: str) -> dict:
    """A built-in luminaire description (module doc), unscaled (see :func:`scale_to_power`).

    Parameters
    ----------
    name : str
        One of :data:`schema.LUMINAIRE_PRESETS`.

    Returns
    -------
    dict
        A validated description.
    """
    if name not in _PRESETS:
        raise BadInput(
            f"luminaire.preset: unknown preset {name!r}; allowed: {', '.join(LUMINAIRE_PRESETS)}"
        )
    return validate_luminaire(_PRESETS[name](), f"preset {name}")


# ---------------------------------------------------------------------------------------------
# validation and I/O


def _vec(value, n: int) -> np.ndarray | None:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        return None
    return a


def _check_rgb(problems, where, value, lo=0.0, hi=math.inf) -> None:
    a = _vec(value, 3)
    if a is None or np.any(a < lo) or np.any(a > hi):
        problems.append(f"{where}: {value!r} is not 3 numbers in [{lo:g}, {hi:g}]")


def validate_luminaire(desc: dict, source: str = "luminaire") -> dict:
    """Check a luminaire description; return a normalised copy (defaults filled, unit directions).

    Parameters
    ----------
    desc : dict
        The description (module doc).
    source : str
        Where it came from (file name), for the messages.

    Returns
    -------
    dict

    Raises
    ------
    BadInput
        With one line per problem, ``"<source>: <key path>: <value> …; allowed …"``.
    """
    if isinstance(desc, dict) and "ray_file" in desc:  # an IES TM-25 ray file (tm25.py)
        from .tm25 import validate_ray_luminaire

        return validate_ray_luminaire(desc, source)
    problems: list[str] = []
    p = f"{source}: "
    if not isinstance(desc, dict):
        raise BadInput(f"{p}the luminaire must be a JSON object, got {type(desc).__name__}")
    out = dict(desc)  # shallow: vertex lists are shared, the dicts we fill in are copied
    for key in ("shapes", "points"):
        if isinstance(out.get(key), list):
            out[key] = [dict(x) if isinstance(x, dict) else x for x in out[key]]
    if out.get("format") != FORMAT:
        problems.append(f"{p}format: {out.get('format')!r}; allowed: {FORMAT!r}")
    if out.get("schema") != SCHEMA_VERSION:
        problems.append(f"{p}schema: {out.get('schema')!r}; allowed: {SCHEMA_VERSION}")
    if not isinstance(out.get("name", ""), str):
        problems.append(f"{p}name: {out.get('name')!r} is not a string")
    out.setdefault("name", "luminaire")
    shapes = out.setdefault("shapes", [])
    points = out.setdefault("points", [])
    if not isinstance(shapes, list):
        problems.append(f"{p}shapes: must be a list")
        shapes = []
    if not isinstance(points, list):
        problems.append(f"{p}points: must be a list")
        points = []
    n_emit = 0
    for k, s in enumerate(shapes):
        w = f"{p}shapes[{k}]"
        if not isinstance(s, dict):
            problems.append(f"{w}: must be an object")
            continue
        try:
            v = np.asarray(s.get("vertices"), dtype=float)
            ok = v.ndim == 2 and v.shape[1] == 3 and v.shape[0] >= 3 and np.isfinite(v).all()
        except (TypeError, ValueError):
            ok = False
        if not ok:
            problems.append(f"{w}.vertices: must be a list of ≥ 3 finite [x, y, z] (mm)")
            v = None
        try:
            f = np.asarray(s.get("faces"), dtype=float)
            okf = f.ndim == 2 and f.shape[1] == 3 and f.shape[0] >= 1 and np.all(f == np.round(f))
        except (TypeError, ValueError):
            okf = False
        if not okf:
            problems.append(f"{w}.faces: must be a list of ≥ 1 [i, j, k] vertex indices")
        elif v is not None and (f.min() < 0 or f.max() >= len(v)):
            problems.append(
                f"{w}.faces: index {int(f.min() if f.min() < 0 else f.max())} out of range "
                f"[0, {len(v) - 1}]"
            )
        s.setdefault("name", f"shape_{k}")
        m = s.get("material")
        if not isinstance(m, dict) or m.get("type") not in MATERIALS:
            got = m.get("type") if isinstance(m, dict) else m
            problems.append(f"{w}.material.type: {got!r}; allowed: {', '.join(MATERIALS)}")
            continue
        t, mw = m["type"], f"{w}.material"
        if t == "emitter":
            _check_rgb(problems, f"{mw}.radiance", m.get("radiance"))
            n_emit += 1
        elif t in ("mirror", "rough_conductor", "diffuse"):
            _check_rgb(problems, f"{mw}.reflectance", m.get("reflectance"), 0.0, 1.0)
            if t == "rough_conductor":
                a = m.get("alpha")
                if not isinstance(a, int | float) or not 1e-4 <= a <= 1.0:
                    problems.append(f"{mw}.alpha: {a!r}; allowed: a number in [0.0001, 1]")
        elif t == "dielectric":
            ior = m.get("ior")
            if not isinstance(ior, int | float) or not 1.0 <= ior <= 4.0:
                problems.append(f"{mw}.ior: {ior!r}; allowed: a number in [1, 4]")
    for k, q in enumerate(points):
        w = f"{p}points[{k}]"
        if not isinstance(q, dict):
            problems.append(f"{w}: must be an object")
            continue
        q.setdefault("name", f"point_{k}")
        q.setdefault("direction", [0.0, 0.0, 1.0])
        q.setdefault("cone_deg", 180.0)
        q.setdefault("blend_deg", 0.0)
        if _vec(q.get("position"), 3) is None:
            problems.append(f"{w}.position: {q.get('position')!r} is not 3 numbers (mm)")
        _check_rgb(problems, f"{w}.intensity", q.get("intensity"))
        d = _vec(q.get("direction"), 3)
        if d is None or np.linalg.norm(d) == 0:
            problems.append(f"{w}.direction: {q.get('direction')!r} is not a non-zero 3-vector")
        else:
            q["direction"] = (d / np.linalg.norm(d)).tolist()
        c, b = q.get("cone_deg"), q.get("blend_deg")
        if not isinstance(c, int | float) or not 0.0 < c <= 180.0:
            problems.append(f"{w}.cone_deg: {c!r}; allowed: a number in (0, 180]")
        elif not isinstance(b, int | float) or not 0.0 <= b <= c:
            problems.append(f"{w}.blend_deg: {b!r}; allowed: a number in [0, cone_deg = {c}]")
        n_emit += 1
    if not problems and n_emit == 0 and not out.get("ies"):  # ies: IES point emitter (ies.py)
        problems.append(f"{p}shapes/points: no emitter (a shape of type emitter or a point)")
    if problems:
        raise BadInput(problems)
    return out


def load_luminaire(path: str | Path) -> dict:
    """Read and validate a luminaire file (JSON, module doc)."""
    path = Path(path)
    try:
        desc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BadInput(f"{path}: luminaire file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise BadInput(f"{path}: not a readable JSON luminaire file ({e})") from None
    return validate_luminaire(desc, str(path))


# ---------------------------------------------------------------------------------------------
# power, extent, mesh


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Areas (mm²) and unit normals of triangles: returns ``(area (M,), normal (M, 3))``."""
    v = np.asarray(vertices, float)
    f = np.asarray(faces, int)
    c = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n2 = np.linalg.norm(c, axis=1)
    return 0.5 * n2, c / np.maximum(n2, 1e-300)[:, None]


def point_solid_angle_factor(cone_deg: float, blend_deg: float) -> float:
    """``∫ w(θ) dω`` (sr) of a point's profile: full inside ``cone − blend``, linear to the cone."""
    c = math.radians(cone_deg)
    a = math.radians(cone_deg - blend_deg)
    if c - a < 1e-12:
        return 2 * math.pi * (1 - math.cos(c))
    return 2 * math.pi * (1 + (math.sin(a) - math.sin(c)) / (c - a))


def emitted_power(desc: dict) -> np.ndarray:
    """Emitted power per RGB channel (W) before any reflector: ``Σ π L A + Σ ∫ I dω``."""
    if "ray_file" in desc:  # the rays' flux, or what scale_to_power set
        from .tm25 import ray_emitted_power

        return ray_emitted_power(desc)
    total = np.zeros(3)
    for s in desc["shapes"]:
        if s["material"]["type"] == "emitter":
            area = triangle_areas(s["vertices"], s["faces"])[0].sum() * MM2_TO_M2
            total += math.pi * area * np.asarray(s["material"]["radiance"], float)
    for q in desc["points"]:
        om = point_solid_angle_factor(q["cone_deg"], q["blend_deg"])
        total += om * np.asarray(q["intensity"], float)
    if desc.get("ies"):  # an IES point emitter (ies.py): grey, its power as given
        total += float(desc["ies"]["power_w"])
    return total


def scale_to_power(desc: dict, power_w: float) -> dict:
    """Rescale every emitter so that the mean of the RGB emitted powers equals ``power_w``.

    Parameters
    ----------
    desc : dict
        A validated description.
    power_w : float
        Target radiant power (W), before reflectors (rig key ``luminaire.power_w``).

    Returns
    -------
    dict
        A scaled copy.
    """
    p = float(np.mean(emitted_power(desc)))
    if not p > 0:
        raise BadInput(f"luminaire {desc.get('name')!r}: emitters give off no power to scale")
    k = float(power_w) / p
    if "ray_file" in desc:  # every photon of the ray source carries power_w / n
        return {**desc, "ray_file": {**desc["ray_file"], "power_w": float(power_w)}}
    out = dict(desc)
    out["shapes"] = [dict(s, material=dict(s["material"])) for s in desc["shapes"]]
    out["points"] = [dict(q) for q in desc["points"]]
    for s in out["shapes"]:
        if s["material"]["type"] == "emitter":
            s["material"]["radiance"] = (np.asarray(s["material"]["radiance"]) * k).tolist()
    for q in out["points"]:
        q["intensity"] = (np.asarray(q["intensity"], float) * k).tolist()
    if out.get("ies"):
        out["ies"] = dict(out["ies"], power_w=float(out["ies"]["power_w"]) * k)
    return out


def luminaire_mesh(desc: dict) -> dict:
    """All shapes as one triangle soup (Blender preview).

    Returns
    -------
    dict
        ``vertices`` (N, 3) float mm, ``faces`` (M, 3) int, ``shape_index`` (M,) int (index into
        ``desc["shapes"]``), ``materials`` (list of the shapes' material dicts), ``names``.
    """
    vs, fs, idx = [], [], []
    base = 0
    for k, s in enumerate(desc["shapes"]):
        v = np.asarray(s["vertices"], float)
        f = np.asarray(s["faces"], int)
        vs.append(v)
        fs.append(f + base)
        idx.append(np.full(len(f), k))
        base += len(v)
    return {
        "vertices": np.concatenate(vs) if vs else np.zeros((0, 3)),
        "faces": np.concatenate(fs) if fs else np.zeros((0, 3), int),
        "shape_index": np.concatenate(idx) if idx else np.zeros(0, int),
        "materials": [s["material"] for s in desc["shapes"]],
        "names": [s["name"] for s in desc["shapes"]],
    }


def luminaire_diameter_mm(desc: dict) -> float:
    """Largest bounding-box extent across the axis (x or y, mm), shapes and points.

    The thesis' rule of thumb (§6, [Ashdown95]): the far field is faithful beyond about five
    times this size.
    """
    pts = [np.asarray(s["vertices"], float) for s in desc["shapes"]]
    pts += [np.asarray([q["position"]], float) for q in desc["points"]]
    if "ray_file" in desc:  # the ray starts' bounding box
        from .tm25 import ray_extent_xy

        pts = [np.pad(ray_extent_xy(desc), ((0, 0), (0, 1)))]
    pts += [np.zeros((1, 3))] if desc.get("ies") else []  # the IES point at the origin
    allp = np.concatenate(pts)
    ext = allp.max(axis=0) - allp.min(axis=0)
    return float(max(ext[0], ext[1]))
