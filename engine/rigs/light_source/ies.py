"""IES LM-63 photometric files as they are found in the wild (LM-63-1986 … LM-63-2019).

Reading
-------
:func:`read_ies` accepts every revision: no version line (LM-63-1986, free-text header),
``IESNA91``, ``IESNA:LM-63-1995``, ``IESNA:LM-63-2002``, ``IES:LM-63-2019``; ``[KEYWORD]``
lines with ``[MORE]`` continuations; ``TILT=NONE``, ``TILT=INCLUDE`` and ``TILT=<file>`` (a
tilt file beside the IES file); photometric types 1 (C), 2 (B) and 3 (A); every horizontal
symmetry; non-uniform angle grids; numbers separated by blanks, commas or line breaks, wrapped
anywhere; CRLF, CR or LF line ends; UTF-8 (with or without BOM) or Latin-1; trailing ``END``
lines and a DOS end-of-file byte (``0x1A``: the text after it is ignored). A broken file raises
:class:`engine.errors.BadInput` naming the file, the line, the value and what was expected.

Scale factors
-------------
The intensity of a direction is ``candela × multiplier × ballast factor × tilt factor``, and,
for files before LM-63-2002, × the ballast-lamp photometric factor (the second number of the
ballast line; LM-63-2002 calls it "future use" and LM-63-2019 "file generation type", which is
not a factor, so it is not applied there). The tilt factor is the file's tilt table
interpolated linearly at the luminaire's installed tilt (``tilt_deg``, 0 = as photometered;
LM-63 §TILT: one factor for all candela values, the lamp-to-luminaire geometry 1/2/3 says in
which plane the tilt is meant and is reported, not applied as a rotation).

One internal representation
---------------------------
Every type is expanded to a table on a *plane angle* ``p`` and an *in-plane angle* ``q``
(degrees) with the solid angle ``dΩ = w(q) dq dp`` and a map to a unit direction in the
luminaire frame (the light-field frame: ``+z`` is the IES nadir, the luminaire's emission axis;
the IES frame is ``X = x``, ``Y = −y``, ``Z_up = −z``):

* type C: ``p = C`` (horizontal, counter-clockwise seen from above), ``q = γ`` (vertical, 0 at
  nadir), ``w = sin q``; direction ``(sin γ cos C, −sin γ sin C, cos γ)``.
* type B (LM-63-2002 §3: planes share the horizontal axis; photometric zero ``H = V = 0`` is
  nadir, horizontal angles run clockwise): ``p = V``, ``q = H``, ``w = cos q``; direction
  ``(cos H sin V, sin H, cos H cos V)``.
* type A (planes share the vertical axis; photometric zero is ``H = 0, V = −90``, photometric
  horizontal ``H = V = 0``; horizontal angles clockwise): ``p = H``, ``q = V``, ``w = cos q``;
  direction ``(cos V cos H, cos V sin H, −sin V)``.

Symmetric type C files are mirrored to the full circle (one plane: rotational; 0–90: both
planes; 0–180: about the 0–180 plane; 90–270: about the 90–270 plane; 0–345 without the
closing 360°: closed by the 0° plane); A/B files with horizontal angles 0–90 are mirrored
laterally. Outside the table's in-plane range (and for A/B outside its plane range) the
intensity is zero.

Interpolation and flux
----------------------
Between table points the intensity is bilinear in ``(p, q)``. :func:`zonal_lumens` is the
zonal-lumen method of photometric reports: one zone per in-plane angle, bounded by the
midpoints to its neighbours (the table's ends at the ends), zonal constant
``2π (cos q₁ − cos q₂)`` for type C (``sin q₂ − sin q₁`` per radian of plane for A/B), times
the average over the planes weighted by the angular extent each plane stands for.
:func:`bilinear_lumens` integrates the bilinear interpolant exactly (closed form per cell);
:func:`sphere_lumens` integrates :meth:`IESData.intensity` over a fine sphere grid in the
luminaire frame, independent of the table's angles. Measured differences:
``docs/light-source.md`` ("IES files").
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import BadInput, read_input_bytes

FEET_TO_M = 0.3048
VERSIONS = {
    "IESNA:LM-63-1995": "LM-63-1995",
    "IESNA91": "LM-63-1991",
    "IESNA:LM-63-1991": "LM-63-1991",
    "IESNA:LM-63-2002": "LM-63-2002",
    "IES:LM-63-2019": "LM-63-2019",
}
TYPE_NAMES = {1: "C", 2: "B", 3: "A"}
_EOF = "\x1a"
_ANG_EPS = 1e-6

# ---------------------------------------------------------------------------------------------
# angle conventions (type C), used by the far field of the light field as well


def direction_to_ies_angles(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Directions (N, 3) of the light-field frame → IES type C angles (γ, C) in degrees."""
    w = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    w = w / np.linalg.norm(w, axis=1, keepdims=True)
    gamma = np.degrees(np.arccos(np.clip(w[:, 2], -1.0, 1.0)))
    c = np.degrees(np.arctan2(-w[:, 1], w[:, 0])) % 360.0
    return gamma, c


def ies_angles_to_direction(gamma: np.ndarray, c: np.ndarray) -> np.ndarray:
    """IES type C angles (degrees) → unit directions of the light-field frame, shape (…, 3)."""
    g = np.radians(np.asarray(gamma, dtype=np.float64))
    cc = np.radians(np.asarray(c, dtype=np.float64))
    g, cc = np.broadcast_arrays(g, cc)
    return np.stack([np.sin(g) * np.cos(cc), -np.sin(g) * np.sin(cc), np.cos(g)], axis=-1)


def _pq_to_direction(ptype: int, p_deg: np.ndarray, q_deg: np.ndarray) -> np.ndarray:
    p, q = np.radians(p_deg), np.radians(q_deg)
    if ptype == 1:
        return np.stack([np.sin(q) * np.cos(p), -np.sin(q) * np.sin(p), np.cos(q)], axis=-1)
    if ptype == 2:
        return np.stack([np.cos(q) * np.sin(p), np.sin(q), np.cos(q) * np.cos(p)], axis=-1)
    return np.stack([np.cos(q) * np.cos(p), np.cos(q) * np.sin(p), -np.sin(q)], axis=-1)


def _direction_to_pq(ptype: int, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w = w / np.linalg.norm(w, axis=-1, keepdims=True)
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    if ptype == 1:
        return np.degrees(np.arctan2(-y, x)) % 360.0, np.degrees(np.arccos(np.clip(z, -1, 1)))
    if ptype == 2:
        return np.degrees(np.arctan2(x, z)), np.degrees(np.arcsin(np.clip(y, -1, 1)))
    return np.degrees(np.arctan2(y, x)), np.degrees(np.arcsin(np.clip(-z, -1, 1)))


# ---------------------------------------------------------------------------------------------
# the data


@dataclass
class TiltData:
    """A TILT=INCLUDE block or tilt file: factors by the lamp's tilt angle (LM-63 §TILT)."""

    geometry: int  # 1: vertical lamp; 2: horizontal lamp, tilt in the 0-180 plane; 3: 90-270
    angles_deg: np.ndarray
    factors: np.ndarray
    source: str  # "INCLUDE" or the tilt file's path

    def factor(self, tilt_deg: float) -> float:
        if self.angles_deg.size == 0:
            return 1.0
        lo, hi = float(self.angles_deg[0]), float(self.angles_deg[-1])
        if not lo - _ANG_EPS <= tilt_deg <= hi + _ANG_EPS:
            raise BadInput(
                f"{self.source}: tilt table covers {lo:g}..{hi:g} deg: the installed tilt "
                f"{tilt_deg:g} deg is outside it; allowed: a tilt within the table"
            )
        return float(np.interp(tilt_deg, self.angles_deg, self.factors))


@dataclass
class IESData:
    """Photometric data of an IES LM-63 file.

    ``candela[h, v]`` is the value at ``horizontal_angles[h]``, ``vertical_angles[v]`` as in
    the file, before any factor; :meth:`values` applies them (module docstring).
    """

    vertical_angles: np.ndarray
    horizontal_angles: np.ndarray
    candela: np.ndarray
    multiplier: float = 1.0
    lumens_per_lamp: float = -1.0  # −1: absolute photometry
    n_lamps: int = 1
    photometric_type: int = 1  # 1 = C, 2 = B, 3 = A
    units_type: int = 2  # 1 = feet, 2 = metres
    width: float = 0.0
    length: float = 0.0
    height: float = 0.0
    ballast_factor: float = 1.0
    future_use: float = 1.0  # ballast-lamp photometric factor before LM-63-2002
    input_watts: float = 0.0
    keywords: dict[str, str] = field(default_factory=dict)
    version: str = "LM-63-2002"
    header_text: list[str] = field(default_factory=list)
    tilt: TiltData | None = None
    tilt_deg: float = 0.0
    source: str = ""
    encoding: str = "ascii"
    _grid: tuple | None = field(default=None, repr=False, compare=False)

    # factors ----------------------------------------------------------------------------------
    @property
    def ballast_lamp_factor(self) -> float:
        """The ballast-lamp photometric factor: a factor only before LM-63-2002."""
        return (
            self.future_use if self.version in ("LM-63-1986", "LM-63-1991", "LM-63-1995") else 1.0
        )

    @property
    def tilt_factor(self) -> float:
        return 1.0 if self.tilt is None else self.tilt.factor(self.tilt_deg)

    @property
    def factor(self) -> float:
        """multiplier × ballast factor × ballast-lamp factor (< 2002) × tilt factor."""
        return self.multiplier * self.ballast_factor * self.ballast_lamp_factor * self.tilt_factor

    def values(self) -> np.ndarray:
        """The intensities of the table (cd), all factors applied, shape (n_h, n_v)."""
        return self.factor * np.asarray(self.candela, dtype=np.float64)

    @property
    def rated_lumens(self) -> float | None:
        """Lumens per lamp × lamps; None for absolute photometry (lumens = −1)."""
        if self.lumens_per_lamp <= 0:
            return None
        return float(self.lumens_per_lamp * self.n_lamps)

    def dimensions_m(self) -> tuple[float, float, float]:
        """Width, length, height of the luminous opening in metres (units 1 = feet)."""
        k = FEET_TO_M if self.units_type == 1 else 1.0
        return self.width * k, self.length * k, self.height * k

    # the internal representation ---------------------------------------------------------------
    def grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(p_deg, q_deg, table)``: the table expanded by its symmetry (module docstring)."""
        if self._grid is None:
            self._grid = _expand(self)
        return self._grid

    def intensity(self, directions: np.ndarray) -> np.ndarray:
        """Intensity (cd) in directions (…, 3) of the luminaire frame, bilinear in (p, q)."""
        w = np.asarray(directions, dtype=np.float64)
        p, q = _direction_to_pq(self.photometric_type, w)
        return _bilinear(*self.grid(), p, q, self.photometric_type == 1)

    def __call__(self, gamma: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Intensity at type C angles (γ, C) in degrees (any photometric type)."""
        return self.intensity(ies_angles_to_direction(gamma, c))


def _bilinear(pa, qa, tab, p, q, periodic: bool) -> np.ndarray:
    p = np.asarray(p, float)
    q = np.asarray(q, float)
    if periodic:
        p = p % 360.0
    inside = (q >= qa[0] - _ANG_EPS) & (q <= qa[-1] + _ANG_EPS)
    inside &= (p >= pa[0] - _ANG_EPS) & (p <= pa[-1] + _ANG_EPS)

    def locate(a, x):
        if a.size == 1:
            return np.zeros(x.shape, np.intp), np.zeros(x.shape)
        i = np.clip(np.searchsorted(a, x, side="right") - 1, 0, a.size - 2)
        return i, np.clip((x - a[i]) / (a[i + 1] - a[i]), 0.0, 1.0)

    ip, fp = locate(pa, p)
    iq, fq = locate(qa, q)
    ip1 = np.minimum(ip + 1, pa.size - 1)
    iq1 = np.minimum(iq + 1, qa.size - 1)
    val = (
        (1 - fp) * (1 - fq) * tab[ip, iq]
        + fp * (1 - fq) * tab[ip1, iq]
        + (1 - fp) * fq * tab[ip, iq1]
        + fp * fq * tab[ip1, iq1]
    )
    return np.where(inside, val, 0.0)


def _mirror(angles: np.ndarray, rows: np.ndarray, axis: float) -> tuple[np.ndarray, np.ndarray]:
    """The set with its reflection ``a → 2·axis − a`` added (shared angles kept once)."""
    ang = np.concatenate([angles, 2 * axis - angles[::-1]])
    tab = np.concatenate([rows, rows[::-1]])
    order = np.argsort(ang, kind="stable")
    ang, tab = ang[order], tab[order]
    keep = np.concatenate([[True], np.diff(ang) > _ANG_EPS])
    return ang[keep], tab[keep]


def _expand(d: IESData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mirror/close the horizontal angles; returns (p, q, table[p, q]) with all factors."""
    va = np.asarray(d.vertical_angles, float)
    ha = np.asarray(d.horizontal_angles, float)
    tab = d.values()
    if d.photometric_type == 1:
        h0, h1 = ha[0], ha[-1]
        if ha.size == 1:
            ha, tab = np.array([0.0, 360.0]), np.concatenate([tab, tab])
        else:
            if abs(h0 - 90) < _ANG_EPS and abs(h1 - 270) < _ANG_EPS:
                ha, tab = _mirror(ha, tab, 90.0)  # −90 … 270
                ha = np.where(ha < -_ANG_EPS, ha + 360.0, ha)
                order = np.argsort(ha, kind="stable")
                ha, tab = ha[order], tab[order]
                keep = np.concatenate([[True], np.diff(ha) > _ANG_EPS])
                ha, tab = ha[keep], tab[keep]  # 270 and −90 + 360 are one plane
                ha, tab = np.concatenate([ha, [360.0]]), np.concatenate([tab, tab[:1]])
            elif abs(h1 - 90) < _ANG_EPS:
                ha, tab = _mirror(*_mirror(ha, tab, 90.0), 180.0)
            elif abs(h1 - 180) < _ANG_EPS:
                ha, tab = _mirror(ha, tab, 180.0)
            elif h1 < 360 - _ANG_EPS:  # a full circle without its closing plane
                ha, tab = np.concatenate([ha, [360.0]]), np.concatenate([tab, tab[:1]])
        return ha, va, tab
    if d.photometric_type == 3:  # A: planes are the horizontal angles
        if abs(ha[0]) < _ANG_EPS and ha.size > 1:
            ha, tab = _mirror(ha, tab, 0.0)
        return ha, va, tab
    # B: planes are the vertical angles, the horizontal angles run within them
    if abs(ha[0]) < _ANG_EPS and ha.size > 1:
        ha, tab = _mirror(ha, tab, 0.0)
    return va, ha, np.ascontiguousarray(tab.T)


# ---------------------------------------------------------------------------------------------
# luminous flux


def _zone_bounds(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mid = 0.5 * (a[1:] + a[:-1])
    return np.concatenate([[a[0]], mid]), np.concatenate([mid, [a[-1]]])


def _plane_extent_rad(pa: np.ndarray, periodic: bool) -> np.ndarray:
    """The angular extent each plane stands for (midpoints; the circle closed if periodic)."""
    if pa.size == 1:
        return np.array([2 * math.pi])
    if periodic:  # pa runs 0 … 360 with the last plane a copy of the first
        core = pa[:-1]
        nxt = np.concatenate([core[1:], [core[0] + 360.0]])
        prv = np.concatenate([[core[-1] - 360.0], core[:-1]])
        return np.concatenate([np.radians(0.5 * (nxt - prv)), [0.0]])
    lo, hi = _zone_bounds(pa)
    return np.radians(hi - lo)


def _in_plane_weight(ptype: int, lo_deg, hi_deg) -> np.ndarray:
    lo, hi = np.radians(lo_deg), np.radians(hi_deg)
    if ptype == 1:
        return np.cos(lo) - np.cos(hi)
    return np.sin(hi) - np.sin(lo)


def zonal_lumens(d: IESData) -> float:
    """Luminous flux (lm) by the zonal-lumen method (module docstring)."""
    pa, qa, tab = d.grid()
    periodic = d.photometric_type == 1
    extent = _plane_extent_rad(pa, periodic)
    lo, hi = _zone_bounds(qa) if qa.size > 1 else (qa, qa)
    zone = _in_plane_weight(d.photometric_type, lo, hi)
    return float(extent @ tab @ zone)


def bilinear_lumens(d: IESData) -> float:
    """Luminous flux (lm): the bilinear interpolant integrated exactly, cell by cell."""
    pa, qa, tab = d.grid()
    if qa.size < 2:
        return 0.0
    q0, q1 = np.radians(qa[:-1]), np.radians(qa[1:])
    h = q1 - q0
    if d.photometric_type == 1:  # ∫ sin, ∫ t sin with t = (q − q0)/h
        m0 = np.cos(q0) - np.cos(q1)
        m1 = (np.sin(q1) - np.sin(q0) - h * np.cos(q1)) / h
    else:  # ∫ cos, ∫ t cos
        m0 = np.sin(q1) - np.sin(q0)
        m1 = (h * np.sin(q1) + np.cos(q1) - np.cos(q0)) / h
    per_plane = tab[:, :-1] @ (m0 - m1) + tab[:, 1:] @ m1  # ∫ I(p_i, q) w(q) dq
    if pa.size == 1:
        return float(2 * math.pi * per_plane[0])
    dp = np.radians(np.diff(pa))
    return float(np.sum(dp * 0.5 * (per_plane[:-1] + per_plane[1:])))


def sphere_lumens(d: IESData, n_theta: int = 720) -> float:
    """Luminous flux (lm) from :meth:`IESData.intensity` on a midpoint sphere grid
    (``n_theta × 2 n_theta`` directions in the luminaire frame): the independent check."""
    th = (np.arange(n_theta) + 0.5) * math.pi / n_theta
    ph = (np.arange(2 * n_theta) + 0.5) * math.pi / n_theta
    st = np.sin(th)
    total = 0.0
    for k in range(0, n_theta, 90):  # in bands: memory stays small
        t = th[k : k + 90, None]
        dirs = np.stack(
            np.broadcast_arrays(np.sin(t) * np.cos(ph), np.sin(t) * np.sin(ph), np.cos(t)), -1
        )
        total += float(np.sum(d.intensity(dirs) * st[k : k + 90, None]))
    return total * (math.pi / n_theta) ** 2


def summary(d: IESData, sphere_check: bool = True) -> dict:
    """The photometric data summary printed by ``python -m engine ies FILE --json``."""
    zonal = zonal_lumens(d)
    bil = bilinear_lumens(d)
    table = zonal * d.multiplier / d.factor
    rated = d.rated_lumens
    w, ln, ht = d.dimensions_m()
    va, ha = np.asarray(d.vertical_angles), np.asarray(d.horizontal_angles)
    vals = d.values()
    out = {
        "file": d.source,
        "version": d.version,
        "encoding": d.encoding,
        "keywords": d.keywords,
        "header_text": d.header_text,
        "photometric_type": TYPE_NAMES[d.photometric_type],
        "symmetry": symmetry(d),
        "vertical_angles_deg": {
            "count": int(va.size),
            "first": float(va[0]),
            "last": float(va[-1]),
        },
        "horizontal_angles_deg": {
            "count": int(ha.size),
            "first": float(ha[0]),
            "last": float(ha[-1]),
        },
        "uniform_grid": bool(_uniform(va) and _uniform(ha)),
        "n_lamps": d.n_lamps,
        "lumens_per_lamp": d.lumens_per_lamp if d.lumens_per_lamp > 0 else None,
        "absolute_photometry": d.lumens_per_lamp <= 0,
        "multiplier": d.multiplier,
        "ballast_factor": d.ballast_factor,
        "ballast_lamp_factor": d.ballast_lamp_factor,
        "tilt": None
        if d.tilt is None
        else {
            "source": d.tilt.source,
            "lamp_to_luminaire_geometry": d.tilt.geometry,
            "angles_deg": d.tilt.angles_deg.tolist(),
            "factors": d.tilt.factors.tolist(),
            "installed_tilt_deg": d.tilt_deg,
            "factor_applied": d.tilt_factor,
        },
        "units": "feet" if d.units_type == 1 else "metres",
        "luminous_opening_m": {"width": w, "length": ln, "height": ht},
        "input_watts": d.input_watts,
        "max_candela": float(vals.max()),
        "total_lumens": zonal,
        "total_lumens_method": "zonal-lumen method (zones centred on the vertical angles)",
        "bilinear_lumens": bil,
        "zonal_vs_bilinear_percent": 100.0 * (zonal / bil - 1.0) if bil > 0 else None,
        # the table's own flux (candela × multiplier): what the rated lamp lumens are for;
        # ballast factors and tilt are operating conditions and stay out of the comparison
        "table_lumens": table,
        "rated_lumens": rated,
        "flux_vs_rated_percent": None if rated is None else 100.0 * (table / rated - 1.0),
    }
    if sphere_check:
        sph = sphere_lumens(d)
        out["sphere_grid_lumens"] = sph
        out["sphere_grid_vs_bilinear_percent"] = 100.0 * (sph / bil - 1.0) if bil > 0 else None
    return out


def _uniform(a: np.ndarray) -> bool:
    return a.size < 3 or bool(np.ptp(np.diff(a)) < 1e-6)


def symmetry(d: IESData) -> str:
    ha = np.asarray(d.horizontal_angles, float)
    if d.photometric_type != 1:
        return "lateral (horizontal 0-90 mirrored)" if abs(ha[0]) < _ANG_EPS else "none"
    if ha.size == 1:
        return "rotational (one C-plane)"
    h0, h1 = ha[0], ha[-1]
    if abs(h0 - 90) < _ANG_EPS:
        return "bilateral about the 90-270 plane (C 90-270)"
    if abs(h1 - 90) < _ANG_EPS:
        return "quadrilateral (C 0-90)"
    if abs(h1 - 180) < _ANG_EPS:
        return "bilateral about the 0-180 plane (C 0-180)"
    if abs(h1 - 360) < _ANG_EPS:
        return "none (C 0-360)"
    return f"none (C 0-{h1:g}, closed by the 0 plane)"


# ---------------------------------------------------------------------------------------------
# the tokenizer and the reader


class _Tokens:
    """Numbers after the TILT line, each with its line number, for the error messages."""

    def __init__(self, lines: list[str], first: int, source: str):
        self.items: list[tuple[str, int]] = []
        for k in range(first, len(lines)):
            for tok in re.split(r"[\s,]+", lines[k].strip()):
                if tok:
                    self.items.append((tok, k + 1))
        self.pos = 0
        self.source = source
        self.last_line = len(lines)

    def _next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise BadInput(
                f"{self.source}: line {self.last_line}: the file ends before {what}: "
                "expected more numbers (too few values for the counts the file announces)"
            )
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def number(self, what: str) -> tuple[float, int]:
        tok, line = self._next(what)
        try:
            val = float(tok)
        except ValueError:
            raise BadInput(
                f"{self.source}: line {line}: {what}: {tok!r} is not a number; expected a "
                "number (blanks, commas or line breaks between numbers)"
            ) from None
        if not math.isfinite(val):
            raise BadInput(f"{self.source}: line {line}: {what}: {tok!r}; expected a finite number")
        return val, line

    def integer(self, what: str, allowed: tuple[int, ...] | None = None, low: int = 0) -> int:
        val, line = self.number(what)
        if val != int(val) or (allowed and int(val) not in allowed) or int(val) < low:
            want = f"one of {', '.join(map(str, allowed))}" if allowed else f"an integer >= {low}"
            raise BadInput(f"{self.source}: line {line}: {what}: {val:g}; expected {want}")
        return int(val)

    def array(self, n: int, what: str) -> tuple[np.ndarray, list[int]]:
        vals, lines = [], []
        for k in range(n):
            v, ln = self.number(f"{what} (value {k + 1} of {n})")
            vals.append(v)
            lines.append(ln)
        return np.array(vals, float), lines

    def rest(self) -> list[tuple[str, int]]:
        return self.items[self.pos :]


def _decode(raw: bytes) -> tuple[str, str]:
    if raw.startswith(b"\xef\xbb\xbf"):
        raw, enc = raw[3:], "utf-8-sig"
    else:
        enc = "utf-8"
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text, enc = raw.decode("latin-1"), "latin-1"
    else:
        if enc == "utf-8" and all(b < 128 for b in raw):
            enc = "ascii"
    if _EOF in text:  # DOS end of file: what follows is not part of the file
        text = text[: text.index(_EOF)]
    return text, enc


def _lines(text: str) -> list[str]:
    return re.split(r"\r\n|\r|\n", text)


def _read_tilt(tok: _Tokens) -> tuple[int, np.ndarray, np.ndarray]:
    geometry = tok.integer("lamp-to-luminaire geometry", (1, 2, 3))
    n = tok.integer("number of tilt angles", low=0)
    ang, lines = tok.array(n, "tilt angles")
    fac, flines = tok.array(n, "tilt multiplying factors")
    _increasing(ang, lines, "tilt angles", tok.source)
    if np.any(fac < 0):
        k = int(np.argmax(fac < 0))
        raise BadInput(
            f"{tok.source}: line {flines[k]}: tilt multiplying factor {fac[k]:g}; expected >= 0"
        )
    return geometry, ang, fac


def _increasing(a: np.ndarray, lines: list[int], what: str, source: str) -> None:
    bad = np.flatnonzero(np.diff(a) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise BadInput(
            f"{source}: line {lines[k]}: {what}: {a[k]:g} after {a[k - 1]:g}; expected strictly "
            "increasing angles"
        )


def _check_angles(src: str, ptype: int, va, vl, ha, hl) -> None:
    _increasing(va, vl, "vertical angles", src)
    _increasing(ha, hl, "horizontal angles", src)
    if ptype == 1:
        if va[0] < -_ANG_EPS or va[-1] > 180 + _ANG_EPS:
            raise BadInput(
                f"{src}: line {vl[0]}: type C vertical angles {va[0]:g}..{va[-1]:g}; expected "
                "angles within 0..180"
            )
        h0, h1 = ha[0], ha[-1]
        ok = ha.size == 1 or (abs(h0 - 90) < _ANG_EPS and abs(h1 - 270) < _ANG_EPS)
        if not ok and abs(h0) < _ANG_EPS:
            steps = np.diff(ha)
            full_open = 180 < h1 < 360 - _ANG_EPS and 360 - h1 <= steps.max() + _ANG_EPS
            ok = any(abs(h1 - x) < _ANG_EPS for x in (90, 180, 360)) or full_open
        if not ok:
            raise BadInput(
                f"{src}: line {hl[-1]}: type C horizontal angles {h0:g}..{h1:g}; expected 0 "
                "(one C-plane), 0..90, 0..180, 90..270, 0..360, or a full circle from 0 without "
                "its closing 360 (the gap to 360 no wider than the largest step)"
            )
        return
    name = TYPE_NAMES[ptype]
    if va[0] < -90 - _ANG_EPS or va[-1] > 90 + _ANG_EPS:
        raise BadInput(
            f"{src}: line {vl[0]}: type {name} vertical angles {va[0]:g}..{va[-1]:g}; expected "
            "angles within -90..90"
        )
    lim = 180 if ptype == 3 else 90
    if ha[0] < -lim - _ANG_EPS or ha[-1] > lim + _ANG_EPS or (ha[0] > _ANG_EPS):
        raise BadInput(
            f"{src}: line {hl[0]}: type {name} horizontal angles {ha[0]:g}..{ha[-1]:g}; "
            f"expected -{lim}..{lim} or 0..{lim} (laterally symmetric)"
        )


def read_ies(path: str | Path, tilt_deg: float = 0.0) -> IESData:
    """Read an IES LM-63 file of any revision (module docstring).

    Parameters
    ----------
    path : str or Path
    tilt_deg : float
        The luminaire's installed tilt for the TILT factor (0 = as photometered).

    Returns
    -------
    IESData

    Raises
    ------
    BadInput
        The file, the line, the value and what was expected.
    """
    path = Path(path)
    src = str(path)
    raw = read_input_bytes(path, "an IES LM-63 file")
    text, enc = _decode(raw)
    lines = _lines(text)
    first = lines[0].strip() if lines else ""
    version = VERSIONS.get(first.upper().replace(" ", ""))
    start = 1
    if version is None:
        if first.upper().startswith(("IESNA", "IES:")):
            raise BadInput(
                f"{src}: line 1: version {first!r}; expected one of {', '.join(VERSIONS)} "
                "or no version line (LM-63-1986)"
            )
        version, start = "LM-63-1986", 0
    keywords: dict[str, str] = {}
    free: list[str] = []
    last_key = None
    tilt_line = None
    for k in range(start, len(lines)):
        ln = lines[k].strip()
        if re.match(r"TILT\s*=", ln, re.IGNORECASE):
            tilt_line = k
            break
        m = re.match(r"^\[([^\]]*)\]\s*(.*)$", ln)
        if m and version != "LM-63-1986":
            key, val = m.group(1).strip().upper(), m.group(2).strip()
            if key == "MORE" and last_key is not None:
                keywords[last_key] += "\n" + val
            elif key in keywords:
                keywords[key] += "\n" + val
                last_key = key
            else:
                keywords[key] = val
                last_key = key
        elif ln:
            free.append(ln)
    if tilt_line is None:
        raise BadInput(
            f"{src}: line {len(lines)}: no TILT= line found: expected TILT=NONE, TILT=INCLUDE "
            "or TILT=<file> after the header (LM-63 requires it before the photometric data)"
        )
    tilt_value = lines[tilt_line].split("=", 1)[1].strip()
    tok = _Tokens(lines, tilt_line + 1, src)
    tilt = None
    if tilt_value.upper() == "INCLUDE":
        g, ang, fac = _read_tilt(tok)
        tilt = TiltData(g, ang, fac, "INCLUDE")
    elif tilt_value.upper() != "NONE":
        if not tilt_value:
            raise BadInput(
                f"{src}: line {tilt_line + 1}: TILT= is empty; expected NONE, INCLUDE or a file"
            )
        tpath = path.parent / tilt_value
        if not tpath.is_file():
            raise BadInput(
                f"{src}: line {tilt_line + 1}: TILT={tilt_value}: no such tilt file beside the "
                f"IES file ({tpath}); expected TILT=NONE, TILT=INCLUDE or an existing tilt file"
            )
        ttext, _ = _decode(tpath.read_bytes())
        ttok = _Tokens(_lines(ttext), 0, str(tpath))
        g, ang, fac = _read_tilt(ttok)
        tilt = TiltData(g, ang, fac, str(tpath))
    n_lamps = tok.integer("number of lamps", low=1)
    lumens, _ = tok.number("lumens per lamp")
    mult, ml = tok.number("candela multiplier")
    if mult <= 0:
        raise BadInput(f"{src}: line {ml}: candela multiplier {mult:g}; expected a number > 0")
    nv = tok.integer("number of vertical angles", low=1)
    nh = tok.integer("number of horizontal angles", low=1)
    ptype = tok.integer("photometric type", (1, 2, 3))
    units = tok.integer("units type", (1, 2))
    width, _ = tok.number("width of the luminous opening")
    length, _ = tok.number("length of the luminous opening")
    height, _ = tok.number("height of the luminous opening")
    ballast, bl = tok.number("ballast factor")
    if ballast <= 0:
        raise BadInput(f"{src}: line {bl}: ballast factor {ballast:g}; expected a number > 0")
    future, _ = tok.number("ballast-lamp photometric factor / future use / file generation type")
    watts, _ = tok.number("input watts")
    va, vl = tok.array(nv, "vertical angles")
    ha, hl = tok.array(nh, "horizontal angles")
    _check_angles(src, ptype, va, vl, ha, hl)
    cd, _ = tok.array(nv * nh, "candela values")
    # negative values are kept: far fields of reconstructed light fields ring slightly below 0
    for t, line in tok.rest():
        if t.upper() != "END":
            raise BadInput(
                f"{src}: line {line}: {t!r} after the last of the {nv} x {nh} candela values; "
                "expected nothing more (or an END line): the counts and the values disagree"
            )
    return IESData(
        vertical_angles=va,
        horizontal_angles=ha,
        candela=cd.reshape(nh, nv),
        multiplier=mult,
        lumens_per_lamp=lumens,
        n_lamps=n_lamps,
        photometric_type=ptype,
        units_type=units,
        width=width,
        length=length,
        height=height,
        ballast_factor=ballast,
        future_use=future,
        input_watts=watts,
        keywords=keywords,
        version=version,
        header_text=free,
        tilt=tilt,
        tilt_deg=float(tilt_deg),
        source=src,
        encoding=enc,
    )


# ---------------------------------------------------------------------------------------------
# writing (LM-63-2002, TILT=NONE)


def _fmt(x: float) -> str:
    return f"{x:.10g}"


def _wrap(values: np.ndarray, per_line: int = 8) -> list[str]:
    vals = [_fmt(float(v)) for v in np.ravel(values)]
    return [" ".join(vals[i : i + per_line]) for i in range(0, len(vals), per_line)]


def write_ies(path: str | Path, data: IESData) -> Path:
    """Write an IES LM-63-2002 file (TILT=NONE), atomically.

    Parameters
    ----------
    path : str or Path
    data : IESData
        ``candela`` of shape (n_horizontal, n_vertical).

    Returns
    -------
    Path
    """
    from ...atomic import write_bytes

    va = np.asarray(data.vertical_angles, float)
    ha = np.asarray(data.horizontal_angles, float)
    cd = np.asarray(data.candela, float)
    if cd.shape != (ha.size, va.size):
        raise ValueError("candela must have shape (n_horizontal, n_vertical)")
    lines = ["IESNA:LM-63-2002"]
    for k, v in data.keywords.items():
        lines.append(f"[{k}] {v}")
    lines.append("TILT=NONE")
    lines.append(
        f"{data.n_lamps} {_fmt(data.lumens_per_lamp)} {_fmt(data.multiplier)} {va.size} "
        f"{ha.size} {data.photometric_type} {data.units_type} {_fmt(data.width)} "
        f"{_fmt(data.length)} {_fmt(data.height)}"
    )
    lines.append(f"{_fmt(data.ballast_factor)} {_fmt(data.future_use)} {_fmt(data.input_watts)}")
    lines.extend(_wrap(va))
    lines.extend(_wrap(ha))
    for row in cd:
        lines.extend(_wrap(row))
    path = Path(path)
    text = "\r\n".join(lines) + "\r\n"
    write_bytes(path, text.encode("ascii", errors="replace"))
    return path


# ---------------------------------------------------------------------------------------------
# a point emitter with the file's distribution (the light rig's ``[luminaire] source = "ies"``)


class IESPointEmitter:
    """A point light at ``position`` (mm, light-field frame) with the file's distribution,
    scaled to ``power_w`` watts (the file gives the shape; the rig's power its size).

    Photons are drawn cell by cell of the bilinear table: a cell with probability ∝ its exact
    flux, then a direction uniform in the cell's solid angle (``p`` uniform, ``q`` by the
    inverse of ``∫ w``); each carries ``I(ω) Ω_cell / P_cell`` (mean 1) times the source's
    share, so the estimate is unbiased and noise-free for a table constant within cells.
    """

    def __init__(self, data: IESData, position_mm, power_w: float) -> None:
        self.data = data
        self.position = np.asarray(position_mm, float).reshape(3)
        pa, qa, tab = data.grid()
        if pa.size == 1 or qa.size < 2:
            raise BadInput(f"{data.source}: one vertical angle only: no solid angle to emit into")
        self.pa, self.qa = pa, qa
        q0, q1 = np.radians(qa[:-1]), np.radians(qa[1:])
        omega_q = _in_plane_weight(data.photometric_type, qa[:-1], qa[1:])  # ∫ w dq per row
        dp = np.radians(np.diff(pa))
        # exact flux of each cell of the bilinear interpolant (as in bilinear_lumens)
        h = q1 - q0
        if data.photometric_type == 1:
            m1 = (np.sin(q1) - np.sin(q0) - h * np.cos(q1)) / h
        else:
            m1 = (h * np.sin(q1) + np.cos(q1) - np.cos(q0)) / h
        m0 = omega_q
        col = tab[:, :-1] * (m0 - m1) + tab[:, 1:] * m1  # (P, Q-1) ∫ over q at each plane
        cell = 0.5 * dp[:, None] * (col[:-1] + col[1:])
        cell = np.maximum(cell, 0.0)  # negative ringing of far fields carries no photons
        self.flux_cd_sr = float(cell.sum())
        if not self.flux_cd_sr > 0:
            raise BadInput(f"{data.source}: the table's intensities integrate to no flux")
        self.cell_flux = cell.ravel()
        self.cdf = np.cumsum(self.cell_flux) / self.flux_cd_sr
        self.cdf[-1] = 1.0
        self.cell_omega = (dp[:, None] * omega_q[None, :]).ravel()
        self.power_w = float(power_w)
        self.w_per_cd = self.power_w / self.flux_cd_sr  # W/sr per cd

    def sample(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` directions and their weights ``I(ω)/(pdf(ω) P)`` (mean 1)."""
        r = rng.random((n, 3))
        k = np.minimum(np.searchsorted(self.cdf, r[:, 0], side="right"), self.cdf.size - 1)
        nq = self.qa.size - 1
        ip, iq = k // nq, k % nq
        p = self.pa[ip] + r[:, 1] * (self.pa[ip + 1] - self.pa[ip])
        q0, q1 = np.radians(self.qa[iq]), np.radians(self.qa[iq + 1])
        if self.data.photometric_type == 1:
            q = np.arccos(np.cos(q0) - r[:, 2] * (np.cos(q0) - np.cos(q1)))
        else:
            q = np.arcsin(np.clip(np.sin(q0) + r[:, 2] * (np.sin(q1) - np.sin(q0)), -1, 1))
        d = _pq_to_direction(self.data.photometric_type, p, np.degrees(q))
        i = _bilinear(*self.data.grid(), p, np.degrees(q), self.data.photometric_type == 1)
        pdf = self.cell_flux[k] / (self.flux_cd_sr * self.cell_omega[k])
        return d, np.maximum(i, 0.0) / (pdf * self.flux_cd_sr)

    def intensity_w_sr(self, directions: np.ndarray) -> np.ndarray:
        """Radiant intensity (W/sr) in directions (…, 3)."""
        return self.w_per_cd * np.maximum(self.data.intensity(directions), 0.0)

    def irradiance(self, x: np.ndarray, y: np.ndarray, z: float) -> np.ndarray:
        """Irradiance (W/m²) on the plane at ``z`` (mm from S, normal +z) at ``(x, y)`` (mm):
        ``E = I(ω) cos θ / r²`` (broadcast like ``synthetic.LambertianDisk.irradiance``)."""
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        v = np.stack([x - self.position[0], y - self.position[1], np.full(x.shape, z)], -1)
        v[..., 2] -= self.position[2]
        r2 = np.sum(v * v, axis=-1)
        cos = v[..., 2] / np.sqrt(r2)
        return self.intensity_w_sr(v) * np.maximum(cos, 0.0) / (r2 * 1e-6)

    label = "closed form (IES point emitter, E = I cos / r^2)"


def ies_luminaire(path: str | Path, power_w: float, tilt_deg: float = 0.0) -> dict:
    """The luminaire description of an IES point emitter at the luminaire's origin.

    No shapes and no ordinary points: :class:`photon_transport.Photons` emits its photons
    through :class:`IESPointEmitter` (``desc["ies"]``).
    """
    data = read_ies(path, tilt_deg=tilt_deg)
    name = data.keywords.get("LUMINAIRE") or data.keywords.get("TEST") or Path(path).name
    from .luminaires import FORMAT, SCHEMA_VERSION

    return {
        "format": FORMAT,
        "schema": SCHEMA_VERSION,
        "name": f"IES: {name}",
        "shapes": [],
        "points": [],
        "ies": {"path": str(path), "tilt_deg": float(tilt_deg), "power_w": float(power_w)},
    }


def emitter_from_desc(desc: dict, offset_mm) -> IESPointEmitter | None:
    """The IES point emitter of a luminaire description (None without one)."""
    spec = desc.get("ies")
    if not spec:
        return None
    data = read_ies(spec["path"], tilt_deg=spec.get("tilt_deg", 0.0))
    return IESPointEmitter(data, np.asarray(offset_mm, float), spec["power_w"])
