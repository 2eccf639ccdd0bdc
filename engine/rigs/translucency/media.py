"""The medium of a translucent object: what :mod:`.transport` walks through.

Coefficients are per mm and per laser wavelength (635 / 532 / 476 nm, the thesis' three lasers,
§3.3.2), in the similarity-theory form the thesis and Jensen et al. 2001 use: a reduced
scattering coefficient ``σ′s = σs (1 - g)`` with an *isotropic* phase function, and ``σa``.
``η`` is the relative index of refraction of the medium against the outside (air).

- :class:`HomogeneousMedium` (``σ′s``, ``σa`` per channel, ``η``), checked by
  :func:`homogeneous` (σa ≤ 0, σ′s < 0, η ≤ 1 refused with key, value and what is allowed).
- :class:`NoiseMix`: a second medium mixed in by a smooth seeded 3D noise field (the thesis'
  marble mixed with a darker material by Perlin noise, §7.3.4).
- :class:`Crack`: a thin sheet (a plane, or a disc of a radius) of given thickness filled with a
  low-scattering medium.
- ``shell_mm``: the medium only within that distance of the surface, void (no scattering, no
  absorption, index-matched — no inner interface) inside: the hollow duck.
- ``opaque_faces``: painted regions of the surface that absorb what reaches them, from outside
  or inside (the duck's painted beak).

:func:`build_grid_medium` voxelises all of it into a :class:`GridMedium`: σt and single-scattering
albedo per voxel per channel (piecewise constant in voxels: delta tracking against the per-channel
majorant is then exact for the grid) plus the surface mask.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...errors import BadInput

LASER_WAVELENGTHS_NM = (635.0, 532.0, 476.0)


@dataclass(frozen=True)
class HomogeneousMedium:
    sigma_s_prime_per_mm: tuple[float, float, float]
    sigma_a_per_mm: tuple[float, float, float]
    eta: float
    name: str = ""

    @property
    def sigma_t_per_mm(self) -> np.ndarray:
        """Reduced extinction ``σ′t = σ′s + σa`` per channel, mm⁻¹."""
        return np.asarray(self.sigma_s_prime_per_mm) + np.asarray(self.sigma_a_per_mm)

    @property
    def albedo(self) -> np.ndarray:
        """Reduced albedo ``α′ = σ′s / σ′t`` per channel."""
        return np.asarray(self.sigma_s_prime_per_mm) / self.sigma_t_per_mm


def medium_problems(
    sigma_s_prime, sigma_a, eta, where: str = "medium", allow_zero_sigma_a: bool = False
) -> list[str]:
    """One line per invalid parameter, naming ``where.key``, the value and what is allowed."""
    out = []
    for key, val in (("sigma_s_prime_per_mm", sigma_s_prime), ("sigma_a_per_mm", sigma_a)):
        arr = np.atleast_1d(np.asarray(val, dtype=float))
        if arr.shape != (3,):
            out.append(
                f"{where}.{key} = {val!r}: three values are needed "
                f"(at {', '.join(f'{w:g}' for w in LASER_WAVELENGTHS_NM)} nm)"
            )
            continue
        for i, x in enumerate(arr):
            tag = f"{where}.{key}[{i}] = {x:g} ({LASER_WAVELENGTHS_NM[i]:g} nm)"
            if not math.isfinite(x):
                out.append(f"{tag}: must be a finite number")
            elif key == "sigma_a_per_mm" and (x < 0 or (x == 0 and not allow_zero_sigma_a)):
                out.append(f"{tag}: must be > 0 per mm (a medium without absorption is refused)")
            elif key == "sigma_s_prime_per_mm" and x < 0:
                out.append(f"{tag}: must be >= 0 per mm")
    try:
        e = float(eta)
    except (TypeError, ValueError):
        e = float("nan")
    if not math.isfinite(e) or e <= 1.0:
        out.append(f"{where}.eta = {eta!r}: must be a number > 1 (relative index of refraction)")
    return out


def homogeneous(sigma_s_prime, sigma_a, eta, name: str = "", where: str = "medium"):
    """A checked :class:`HomogeneousMedium`; raises :class:`BadInput` listing every problem."""
    problems = medium_problems(sigma_s_prime, sigma_a, eta, where)
    if problems:
        raise BadInput(problems)
    return HomogeneousMedium(
        tuple(float(x) for x in np.asarray(sigma_s_prime, float)),
        tuple(float(x) for x in np.asarray(sigma_a, float)),
        float(eta),
        name,
    )


def jensen_medium(name: str, eta: float | None = None) -> HomogeneousMedium:
    """A named medium of Jensen et al. 2001 (:data:`.dipole.JENSEN_MEDIA`)."""
    from .dipole import JENSEN_MEDIA

    if name not in JENSEN_MEDIA:
        raise BadInput(f"medium.preset = {name!r}: allowed are {', '.join(sorted(JENSEN_MEDIA))}")
    m = JENSEN_MEDIA[name]
    return homogeneous(m["sigma_s_prime"], m["sigma_a"], m["eta"] if eta is None else eta, name)


@dataclass(frozen=True)
class NoiseMix:
    """A second medium mixed in by smooth noise: mix fraction ``m(x)`` in [0, 1].

    ``m = ½(1 + tanh((n(x) - n_c) / sharpness))`` where ``n`` is seeded white noise on a lattice
    of spacing ``feature_mm``, cubic-interpolated and standardised, and ``n_c`` its quantile that
    makes ``coverage`` the volume fraction with ``m > ½``. Coefficients mix linearly.
    """

    other: HomogeneousMedium
    feature_mm: float = 10.0
    seed: int = 0
    coverage: float = 0.3
    sharpness: float = 0.25


@dataclass(frozen=True)
class Crack:
    """A thin sheet ``|n·(x - p)| < thickness/2`` (within ``radius_mm`` of ``p`` in the plane)."""

    point_mm: tuple[float, float, float]
    normal: tuple[float, float, float]
    thickness_mm: float
    medium: HomogeneousMedium
    radius_mm: float = math.inf


@dataclass(frozen=True)
class GridMedium:
    """σt and albedo per voxel per channel, ``(3, nx, ny, nz)``; voxel ``(i, j, k)`` covers
    ``origin_mm + voxel_mm · [i, i+1) × [j, j+1) × [k, k+1)``; points outside are clamped to the
    border voxels. ``opaque_faces`` (F,) marks absorbing painted faces (or ``None``)."""

    origin_mm: np.ndarray
    voxel_mm: float
    sigma_t: np.ndarray
    albedo: np.ndarray
    eta: float
    opaque_faces: np.ndarray | None = None
    notes: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.sigma_t.shape[1:])

    @property
    def majorant(self) -> np.ndarray:
        """Per-channel majorant ``max σt`` (mm⁻¹): delta tracking's free-flight rate."""
        return self.sigma_t.reshape(3, -1).max(axis=1)

    def voxel_index(self, points: np.ndarray) -> np.ndarray:
        """Flat voxel index of each point (clamped to the grid)."""
        ijk = np.floor((np.asarray(points) - self.origin_mm) / self.voxel_mm).astype(np.int64)
        nx, ny, nz = self.shape
        ijk[:, 0] = np.clip(ijk[:, 0], 0, nx - 1)
        ijk[:, 1] = np.clip(ijk[:, 1], 0, ny - 1)
        ijk[:, 2] = np.clip(ijk[:, 2], 0, nz - 1)
        return (ijk[:, 0] * ny + ijk[:, 1]) * nz + ijk[:, 2]

    def lookup(self, points: np.ndarray, channel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(σt, albedo)`` at ``points`` (n, 3) for per-point ``channel`` (n,)."""
        flat = self.voxel_index(points)
        n_vox = int(np.prod(self.shape))
        idx = np.asarray(channel, np.int64) * n_vox + flat
        return self.sigma_t.reshape(-1)[idx], self.albedo.reshape(-1)[idx]


def _coefficients(m: HomogeneousMedium) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(m.sigma_s_prime_per_mm, float), np.asarray(m.sigma_a_per_mm, float)


def smooth_noise(shape, voxel_mm: float, feature_mm: float, seed: int) -> np.ndarray:
    """Seeded smooth noise on a voxel grid, zero mean and unit standard deviation."""
    from scipy.ndimage import map_coordinates

    step = max(feature_mm / voxel_mm, 1e-6)
    lattice = [int(math.ceil(n / step)) + 4 for n in shape]
    white = np.random.default_rng([int(seed), 7]).standard_normal(lattice)
    axes = [(np.arange(n) + 0.5) / step + 1.5 for n in shape]
    coords = np.stack(np.meshgrid(*axes, indexing="ij"))
    n = map_coordinates(white, coords, order=3, mode="nearest")
    return (n - n.mean()) / max(float(n.std()), 1e-12)


def surface_distance(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, spacing: float):
    """Approximate distance of ``points`` to the surface: to a dense sample of it (spacing)."""
    from scipy.spatial import cKDTree

    v = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    per_face = np.maximum(1, np.ceil(area / (0.5 * spacing**2))).astype(np.int64)
    rng = np.random.default_rng(11)
    fi = np.repeat(np.arange(len(faces)), per_face)
    u, w = rng.random(len(fi)), rng.random(len(fi))
    flip = u + w > 1
    u[flip], w[flip] = 1 - u[flip], 1 - w[flip]
    pts = v[fi, 0] + u[:, None] * (v[fi, 1] - v[fi, 0]) + w[:, None] * (v[fi, 2] - v[fi, 0])
    pts = np.vstack([pts, vertices])
    d, _ = cKDTree(pts).query(points)
    return d


def build_grid_medium(
    vertices: np.ndarray,
    faces: np.ndarray,
    base: HomogeneousMedium,
    voxel_mm: float | None = None,
    mix: NoiseMix | None = None,
    cracks: tuple[Crack, ...] = (),
    shell_mm: float | None = None,
    opaque_faces: np.ndarray | None = None,
    where: str = "medium",
) -> GridMedium:
    """Voxelise an object's medium over the bounding box of its mesh (mm).

    A homogeneous medium without structure gets a single voxel (no null collisions). Cracks are
    voxelised with their coverage fraction (a sheet thinner than a voxel becomes a voxel-thick
    sheet of proportionally weaker contrast: choose ``voxel_mm`` ≤ the thickness for a sharp one).
    All media share ``base.eta`` (one interface index).
    """
    problems = []
    for i, c in enumerate(cracks):
        if not (c.thickness_mm > 0):
            problems.append(f"{where}.cracks[{i}].thickness_mm = {c.thickness_mm!r}: must be > 0")
        if not np.linalg.norm(c.normal) > 0:
            problems.append(f"{where}.cracks[{i}].normal = {c.normal!r}: must be non-zero")
    if shell_mm is not None and not shell_mm > 0:
        problems.append(f"{where}.shell_mm = {shell_mm!r}: must be > 0 (or absent: solid)")
    if voxel_mm is not None and not voxel_mm > 0:
        problems.append(f"{where}.voxel_mm = {voxel_mm!r}: must be > 0")
    if opaque_faces is not None and np.shape(opaque_faces) != (len(faces),):
        problems.append(f"{where}.opaque_faces: one flag per face needed ({len(faces)})")
    if problems:
        raise BadInput(problems)
    vertices = np.asarray(vertices, float)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    structured = mix is not None or cracks or shell_mm is not None
    if not structured:
        ext = hi - lo
        pad = 0.01 * float(ext.max()) + 1e-3
        origin = lo - pad
        voxel = float(ext.max()) + 2 * pad
        shape = (1, 1, 1)
    else:
        voxel = float(voxel_mm) if voxel_mm else float((hi - lo).max()) / 64.0
        origin = lo - voxel
        shape = tuple(int(math.ceil(x)) + 2 for x in (hi - lo) / voxel)
    sp, sa = _coefficients(base)
    sp = np.broadcast_to(sp[:, None, None, None], (3, *shape)).copy()
    sa = np.broadcast_to(sa[:, None, None, None], (3, *shape)).copy()
    centres = None
    if structured:
        axes = [origin[k] + (np.arange(shape[k]) + 0.5) * voxel for k in range(3)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    notes: dict = {"voxels": int(np.prod(shape))}
    if mix is not None:
        n = smooth_noise(shape, voxel, mix.feature_mm, mix.seed)
        nc = np.quantile(n, 1.0 - mix.coverage)
        m = 0.5 * (1 + np.tanh((n - nc) / max(mix.sharpness, 1e-6)))
        osp, osa = _coefficients(mix.other)
        sp = (1 - m) * sp + m * osp[:, None, None, None]
        sa = (1 - m) * sa + m * osa[:, None, None, None]
        notes["mix_fraction_mean"] = float(m.mean())
    for c in cracks:
        nrm = np.asarray(c.normal, float) / np.linalg.norm(c.normal)
        rel = centres - np.asarray(c.point_mm, float)
        d = rel @ nrm
        w = voxel * np.abs(nrm).sum()  # projected voxel extent along the normal
        h = 0.5 * c.thickness_mm
        cover = np.clip(np.minimum(d + w / 2, h) - np.maximum(d - w / 2, -h), 0, None) / w
        if math.isfinite(c.radius_mm):
            inplane = np.linalg.norm(rel - d[:, None] * nrm, axis=1)
            cover = cover * (inplane <= c.radius_mm)
        cover = cover.reshape(shape)
        csp, csa = _coefficients(c.medium)
        sp = (1 - cover) * sp + cover * csp[:, None, None, None]
        sa = (1 - cover) * sa + cover * csa[:, None, None, None]
    if shell_mm is not None:
        dist = surface_distance(vertices, np.asarray(faces), centres, spacing=voxel / 2)
        keep = (dist <= shell_mm).reshape(shape)
        sp, sa = sp * keep, sa * keep
        notes["shell_voxel_fraction"] = float(keep.mean())
    st = sp + sa
    albedo = np.divide(sp, st, out=np.zeros_like(sp), where=st > 0)
    of = None if opaque_faces is None else np.asarray(opaque_faces, bool).copy()
    return GridMedium(np.asarray(origin, float), voxel, st, albedo, base.eta, of, notes)
