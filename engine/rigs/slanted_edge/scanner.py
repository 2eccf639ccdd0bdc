"""Simulated 3D range scanners producing range grids of the slanted-edge target.

Two modes (``rig["scanner"]["mode"]``):

``known_answer``
    Depth ray-cast by Mitsuba on an orthographic grid, blurred by a lateral Gaussian PSF of known
    sigma, plus Gaussian range noise: the true MTF is ``exp(-2 pi^2 sigma^2 f^2)`` (times the
    pixel sinc when ``area_sampling`` is on). See :func:`scan_known_answer`.

``physical``
    A laser triangulation scanner like the Minolta VI-910 (thesis fig. 3.1): a laser plane swept
    in elevation, each stripe image rendered by Mitsuba, a camera noise model, a sub-pixel peak
    detector per camera column and triangulation against the known laser plane. See
    :func:`scan_physical`.

Conventions (shared with the analysis): scanner frame in mm, camera centre at the origin, x
right, y up, the camera looks along -z. A scan is a (H, W, 3) float64 grid of points, NaN in all
three coordinates for holes; row 0 is the top (largest y), columns increase with x.

Mitsuba is imported lazily through :func:`engine.sim.mitsuba_env.load_mitsuba`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import BadInput
from ...sim.meshes import triangle_mesh
from ...sim.runtime import CancelFn, ProgressFn, check_cancel, mitsuba, report
from .optics import apply_lens, lens_reach_px, speckle_pattern
from .postprocess import apply_postprocess
from .stripe import STRIPE_ESTIMATORS, stripe_rows
from .target import Pose, target_mesh

# Known-answer mode: the fine (sub-grid) ray-cast resolution is chosen so that the PSF spans at
# least this many fine samples per sigma; the blur on the fine grid then equals the continuous
# convolution to well below the range noise (the sampled kernel's spectral aliases sit beyond
# about 3 sigma * m / spacing), instead of the periodised spectrum a kernel sampled at the grid
# spacing would give beyond Nyquist.
_FINE_SAMPLES_PER_SIGMA = 3.0
_MAX_FINE_FACTOR = 16
_AREA_SUPERSAMPLE = 8  # n x n supersample of each cell for area sampling
_KERNEL_RADIUS_SIGMAS = 4.0
_MAX_FINE_RAYS = 40_000_000
_RAY_CHUNK = 4_000_000

# Physical mode.
_LASER_WINDOW_SIGMAS = 6.0  # the projector covers +-6 sigma of the line profile, nothing beyond
_TEXTURE_ROWS_PER_SIGMA = 8.0
_MAX_TEXTURE_WIDTH = 16384
_DARK_THRESHOLD_SIGMAS = 6.0
# Pixel-area integration: at 4 spp the multi-jittered sampler gave the lowest render noise of the
# stripe position (0.012 mm rms vs 0.025 stratified/ldsampler, 0.046 independent, VI-910-like
# geometry); from 16 spp on it is below 0.002 mm.
_SAMPLER = "multijitter"
# The film's reconstruction filter: the box integrates each pixel's area with equal weight (the
# pixel aperture of the camera; tests swap it to show the MTF model notices).
_PIXEL_FILTER = {"type": "box"}


# ---------------------------------------------------------------------------------------------
# Small helpers


# ---------------------------------------------------------------------------------------------
# Known-answer mode


def _ka_fine_factor(sigma_mm: float, spacing_mm: float, area: bool) -> int:
    """Sub-samples per grid spacing for the known-answer ray cast."""
    m = math.ceil(_FINE_SAMPLES_PER_SIGMA * spacing_mm / sigma_mm) if sigma_mm > 0.0 else 1
    m = int(min(max(m, 1), _MAX_FINE_FACTOR))
    return max(m, _AREA_SUPERSAMPLE) if area else m


def _ka_kernel(sigma_mm: float, spacing_mm: float, area: bool, m: int) -> np.ndarray:
    """The 1D fine-grid kernel: the sampled, normalised Gaussian PSF (support +-4 sigma),
    convolved with the cell box (trapezoid rule, m + 1 taps) when ``area``."""
    h = spacing_mm / m
    if sigma_mm > 0.0:
        radius = math.ceil(_KERNEL_RADIUS_SIGMAS * sigma_mm / h)
        k = np.arange(-radius, radius + 1) * h
        kernel = np.exp(-0.5 * (k / sigma_mm) ** 2)
        kernel /= kernel.sum()
    else:
        kernel = np.ones(1)
    if area:
        box = np.ones(m + 1)
        box[[0, -1]] = 0.5
        kernel = np.convolve(kernel, box / m)
    return kernel


def _ka_cast(
    mi, dr, scene, x0: float, y0: float, z0: float, h: float, rows: int, cols: int
) -> np.ndarray:
    """Ray-cast a (rows, cols) grid of -z rays at x0 + c h, y0 - r h, z0; distance t or NaN."""
    if not dr.is_jit_v(mi.Float):
        t = np.full(rows * cols, np.nan)
        d = mi.Vector3f(0.0, 0.0, -1.0)
        for r in range(rows):
            y = y0 - r * h
            for c in range(cols):
                pi = scene.ray_intersect_preliminary(mi.Ray3f(mi.Point3f(x0 + c * h, y, z0), d))
                if pi.is_valid():
                    t[r * cols + c] = pi.t
        return t.reshape(rows, cols)
    out = np.empty(rows * cols)
    n_total = rows * cols
    wf = dr.opaque(mi.UInt32, cols)
    fx0, fy0 = dr.opaque(mi.Float, x0), dr.opaque(mi.Float, y0)
    fz0, fh = dr.opaque(mi.Float, z0), dr.opaque(mi.Float, h)
    for start in range(0, n_total, _RAY_CHUNK):
        n = min(_RAY_CHUNK, n_total - start)
        idx = dr.arange(mi.UInt32, n) + dr.opaque(mi.UInt32, start)
        row = idx // wf
        col = idx - row * wf
        o = mi.Point3f(fx0 + mi.Float(col) * fh, fy0 - mi.Float(row) * fh, fz0)
        ray = mi.Ray3f(o, mi.Vector3f(0.0, 0.0, -1.0))
        pi = scene.ray_intersect_preliminary(ray, coherent=True)
        t = dr.select(pi.is_valid(), pi.t, dr.nan)
        out[start : start + n] = np.asarray(t, dtype=np.float64)
    return out.reshape(rows, cols)


def _decimated_conv(a: np.ndarray, kernel: np.ndarray, step: int, axis: int) -> np.ndarray:
    """Full-overlap correlation of ``a`` with the symmetric ``kernel`` along ``axis``, every
    ``step``-th output only (the coarse grid points)."""
    win = np.lib.stride_tricks.sliding_window_view(a, len(kernel), axis=axis)
    sl = [slice(None)] * a.ndim
    sl[axis] = slice(None, None, step)
    return win[tuple(sl)] @ kernel


def scan_known_answer(
    rig: dict,
    pose: Pose | None,
    rng: np.random.Generator,
    progress: ProgressFn = None,
    cancelled: CancelFn = None,
    variant: str | None = None,
) -> np.ndarray:
    """Ray-cast depth on an orthographic grid, blur it laterally by a Gaussian PSF, add noise.

    The grid has ``scanner.grid_rows x grid_cols`` points at ``scanner.spacing_mm``, centred on
    ``(target.offset_x_mm, target.offset_y_mm)``; rays go along -z. Depth is ray-cast by Mitsuba
    on a finer grid (``m`` sub-samples per spacing, ``m`` chosen so that sigma spans >= 3 fine
    samples; at most 16), convolved there with the sampled Gaussian of sigma
    ``known_answer.psf_sigma_mm`` (support +-4 sigma, normalised) and read out at the grid
    points. This realises the continuous convolution, so the scan's presampling MTF is
    ``exp(-2 pi^2 sigma^2 f^2)`` also beyond Nyquist. With ``known_answer.area_sampling`` the
    kernel is additionally convolved with the cell box (an (m+1)^2-point trapezoid rule, m >= 8),
    which multiplies the MTF by ``sinc(f spacing)``. A grid point whose blur support touches a hole
    (a ray missing the target) is a hole: no extrapolation, holes do not bleed. Finally Gaussian
    range noise of rms ``known_answer.noise_mm`` is added to z; x and y stay on the exact grid.

    Parameters
    ----------
    rig
        A loaded slanted-edge rig.
    pose
        Pose jitter of the target (``None``: none).
    rng
        Randomness for the range noise.
    progress
        Optional ``progress(fraction, message)``.
    cancelled
        Optional ``cancelled() -> bool``; when it returns True, :class:`Interrupted` is raised.
    variant
        Mitsuba variant request passed to ``load_mitsuba``.

    Returns
    -------
    numpy.ndarray
        (grid_rows, grid_cols, 3) float64 points in mm, NaN for holes.
    """
    sc, ka, tg = rig["scanner"], rig["known_answer"], rig["target"]
    rows, cols = int(sc["grid_rows"]), int(sc["grid_cols"])
    spacing = float(sc["spacing_mm"])
    sigma = float(ka["psf_sigma_mm"])
    noise = float(ka["noise_mm"])
    area = bool(ka.get("area_sampling", False))
    if rows < 1 or cols < 1 or spacing <= 0.0:
        raise BadInput("scanner: grid_rows, grid_cols and spacing_mm must be positive")
    m = _ka_fine_factor(sigma, spacing, area)
    while True:
        kernel = _ka_kernel(sigma, spacing, area, m)
        radius = (len(kernel) - 1) // 2
        rows_f, cols_f = (rows - 1) * m + 2 * radius + 1, (cols - 1) * m + 2 * radius + 1
        if rows_f * cols_f <= _MAX_FINE_RAYS or m <= (_AREA_SUPERSAMPLE if area else 1):
            break
        m -= 1
    hf = spacing / m

    check_cancel(cancelled, "scan")
    report(progress, 0.0, "ray-casting depth")
    mi, dr = mitsuba(variant)
    vertices, faces = target_mesh(tg, pose)
    # Ray-cast in a frame centred on the target: Mitsuba works in float32, and coordinates of a
    # few tens of mm keep the depth exact to ~1e-5 mm instead of ~1e-4 mm at 600 mm.
    centre = vertices.mean(axis=0)
    local = vertices - centre
    scene = mi.load_dict(
        {"type": "scene", "target": triangle_mesh(mi, "target", local, faces, 0.5)}
    )
    x_first = float(tg.get("offset_x_mm", 0.0)) - (cols - 1) / 2.0 * spacing
    y_top = float(tg.get("offset_y_mm", 0.0)) + (rows - 1) / 2.0 * spacing
    x0 = x_first - radius * hf - centre[0]
    y0 = y_top + radius * hf - centre[1]
    z0 = float(local[:, 2].max()) + 1.0

    # Cast in bands of fine rows and blur along x at once (keeps memory bounded).
    band = max(1, _RAY_CHUNK // cols_f)
    zx = np.empty((rows_f, cols))
    okx = np.empty((rows_f, cols))
    for r0 in range(0, rows_f, band):
        check_cancel(cancelled, "scan")
        r1 = min(rows_f, r0 + band)
        t = _ka_cast(mi, dr, scene, x0, y0 - r0 * hf, z0, hf, r1 - r0, cols_f)
        valid = np.isfinite(t)
        z = np.where(valid, z0 - t, 0.0)
        zx[r0:r1] = _decimated_conv(z, kernel, m, axis=1)
        okx[r0:r1] = _decimated_conv(valid.astype(np.float64), kernel, m, axis=1)
        report(progress, 0.9 * r1 / rows_f, "ray-casting depth")
    full = 1.0 - 1e-9
    z = _decimated_conv(zx, kernel, m, axis=0)
    ok = _decimated_conv((okx >= full).astype(np.float64), kernel, m, axis=0) >= full
    z = z + centre[2]

    out = np.full((rows, cols, 3), np.nan)
    xs = x_first + np.arange(cols) * spacing
    ys = y_top - np.arange(rows) * spacing
    noise_draw = rng.standard_normal((rows, cols)) * noise
    out[..., 0] = np.where(ok, xs[None, :], np.nan)
    out[..., 1] = np.where(ok, ys[:, None], np.nan)
    out[..., 2] = np.where(ok, z + noise_draw, np.nan)
    report(progress, 1.0, "known-answer scan done")
    return out


# ---------------------------------------------------------------------------------------------
# Physical mode: laser triangulation


@dataclass
class ScannerGeometry:
    """Intrinsics and laser geometry of the simulated triangulation scanner.

    Camera: pinhole at the origin looking along -z, ``width x height`` pixels, focal length
    ``f_px = (width / 2) / tan(fov / 2)`` (``fov`` horizontal), square pixels, principal point
    at the image centre ``(width / 2, height / 2)`` in pixel-edge coordinates (pixel ``(j, i)``
    covers ``[j, j + 1) x [i, i + 1)``; row 0 at the top). Pixel centre ``(j + 0.5, v)`` looks
    along ``((j + 0.5 - width / 2) / f_px, (height / 2 - v) / f_px, -1)``.

    Laser: a light plane through ``L = (0, -baseline, 0)`` containing the x direction, elevation
    ``theta_k`` (``tan(theta_k) = (y_k + baseline) / D``) for sweep position ``k``, where
    ``y_k = D tan(vfov / 2) (1 - (2 k + 1) / N)`` spreads the ``N`` positions evenly over the
    camera's vertical field at the working distance ``D`` (the target's distance); row 0 of the
    range grid is the top position. The plane's normal is ``(0, cos theta, sin theta)``. The
    line's profile across the plane is Gaussian in angle with ``sigma_theta = laser_sigma / D``.
    """

    width: int
    height: int
    f_px: float
    baseline: float
    distance: float
    positions: int
    sigma_theta: float

    @classmethod
    def from_rig(cls, rig: dict) -> ScannerGeometry:
        sc, tg = rig["scanner"], rig["target"]
        width, height = int(sc["camera_width_px"]), int(sc["camera_height_px"])
        fov = math.radians(float(sc["fov_deg"]))
        if not 0.0 < fov < math.pi:
            raise BadInput(f"scanner.fov_deg = {sc['fov_deg']}: must lie in (0, 180)")
        f_px = (width / 2.0) / math.tan(fov / 2.0)
        distance = float(tg["distance_mm"])
        return cls(
            width=width,
            height=height,
            f_px=f_px,
            baseline=float(sc["baseline_mm"]),
            distance=distance,
            positions=int(sc["sweep_positions"]),
            sigma_theta=float(sc["laser_sigma_mm"]) / distance,
        )

    @property
    def laser_origin(self) -> np.ndarray:
        return np.array([0.0, -self.baseline, 0.0])

    @property
    def pixel_pitch_mm(self) -> float:
        """Lateral size of a pixel on a fronto-parallel plane at the working distance."""
        return self.distance / self.f_px

    def thetas(self) -> np.ndarray:
        """Elevation angle of each sweep position's laser plane (radians), top first."""
        n = self.positions
        half_tan = (self.height / 2.0) / self.f_px
        y = self.distance * half_tan * (1.0 - (2.0 * np.arange(n) + 1.0) / n)
        return np.arctan2(y + self.baseline, self.distance)

    def plane_normals(self, thetas: np.ndarray) -> np.ndarray:
        thetas = np.asarray(thetas, dtype=float)
        return np.stack([np.zeros_like(thetas), np.cos(thetas), np.sin(thetas)], axis=-1)

    def rows_of(self, points: np.ndarray) -> np.ndarray:
        """Continuous image row (pixel-edge coordinates) of scanner-frame points."""
        return self.height / 2.0 - self.f_px * points[..., 1] / (-points[..., 2])

    def triangulate(self, cols: np.ndarray, rows: np.ndarray, theta: float) -> np.ndarray:
        """Points where camera rays through (column centre ``cols + 0.5``, continuous row
        ``rows``) meet the laser plane of elevation ``theta``; (..., 3) mm."""
        d = np.stack(
            [
                (np.asarray(cols, dtype=float) + 0.5 - self.width / 2.0) / self.f_px,
                (self.height / 2.0 - np.asarray(rows, dtype=float)) / self.f_px,
                -np.ones(np.shape(rows)),
            ],
            axis=-1,
        )
        n = self.plane_normals(theta)
        t = float(n @ self.laser_origin) / (d @ n)
        return d * t[..., None]


def _plane_row_range(
    geom: ScannerGeometry, vertices: np.ndarray, faces: np.ndarray, thetas: np.ndarray, half: float
) -> tuple[np.ndarray, np.ndarray]:
    """Image row range (min, max) of the part of the mesh lit by each laser wedge
    ``[theta - half, theta + half]``; NaN where the wedge misses the mesh."""
    lo_n = geom.plane_normals(thetas - half)  # (N, 3)
    hi_n = geom.plane_normals(thetas + half)
    rel = vertices - geom.laser_origin  # (V, 3)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    p0, p1 = vertices[edges[:, 0]], vertices[edges[:, 1]]  # (E, 3)
    candidates = []
    masks = []
    # Vertices inside the wedge: above the lower plane, below the upper one.
    s_lo = rel @ lo_n.T  # (V, N)
    s_hi = rel @ hi_n.T
    inside = (s_lo >= 0.0) & (s_hi <= 0.0)
    candidates.append(np.broadcast_to(vertices[:, None, :], (len(vertices), len(thetas), 3)))
    masks.append(inside)
    for normals in (lo_n, hi_n):
        a = (p0 - geom.laser_origin) @ normals.T  # (E, N)
        b = (p1 - geom.laser_origin) @ normals.T
        cross = (a * b) <= 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(cross, a / (a - b), 0.0)
        s = np.nan_to_num(s, nan=0.0)
        pts = p0[:, None, :] + s[..., None] * (p1 - p0)[:, None, :]
        candidates.append(pts)
        masks.append(cross)
    pts = np.concatenate(candidates, axis=0)  # (K, N, 3)
    mask = np.concatenate(masks, axis=0)
    front = pts[..., 2] < -1e-6
    mask &= front
    rows = np.where(mask, geom.rows_of(np.where(front[..., None], pts, -1.0)), np.nan)
    with np.errstate(all="ignore"):
        any_hit = mask.any(axis=0)
        rmin = np.where(any_hit, np.nanmin(np.where(mask, rows, np.inf), axis=0), np.nan)
        rmax = np.where(any_hit, np.nanmax(np.where(mask, rows, -np.inf), axis=0), np.nan)
    return rmin, rmax


def _laser_texture(t_y: float, rows: int, cols: int, sigma_theta: float) -> np.ndarray:
    """The projector's irradiance image: constant along the line (x), Gaussian across it."""
    tan_v = t_y * (1.0 - 2.0 * (np.arange(rows) + 0.5) / rows)
    profile = np.exp(-0.5 * (np.arctan(tan_v) / sigma_theta) ** 2)
    return np.ascontiguousarray(
        np.broadcast_to(profile[:, None, None], (rows, cols, 1)), dtype=np.float32
    )


def _peaks(
    dn: np.ndarray, estimator: str, dark_thr: float, half_window: int, sat_code: float
) -> np.ndarray:
    """Sub-pixel stripe row per column: :func:`.stripe.stripe_rows` (the estimators of
    :data:`.stripe.STRIPE_ESTIMATORS`, the dark threshold and the saturated run)."""
    return stripe_rows(dn, estimator, dark_thr, half_window, sat_code)


def lens_params(sc: dict) -> dict:
    """The keyword arguments of :func:`.optics.apply_lens` from the rig's ``scanner`` table."""
    return {
        "psf": str(sc["lens_psf"]),
        "pixel_pitch_um": float(sc["pixel_pitch_um"]),
        "sigma_um": float(sc["lens_sigma_um"]),
        "wavelength_nm": float(sc["laser_wavelength_nm"]),
        "f_number": float(sc["f_number"]),
    }


def detection_params(sc: dict, geom: ScannerGeometry) -> tuple[float, int, float]:
    """``(dark_thr, half_window, sat_code)`` of the stripe detection: 6 sigma of read and
    quantisation noise (at least 2 DN), a window of 4 stripe sigmas + 1.5 rows, the top code."""
    bits = int(sc["bit_depth"])
    sat_code = float(2**bits - 1)
    gain = sat_code / float(sc["full_well_e"])
    sigma_dark = math.sqrt((float(sc["read_noise_e"]) * gain) ** 2 + 1.0 / 12.0)
    dark_thr = max(2.0, _DARK_THRESHOLD_SIGMAS * sigma_dark)
    sigma_px = float(sc["laser_sigma_mm"]) / geom.pixel_pitch_mm
    half_window = int(max(2, math.ceil(4.0 * sigma_px + 1.5)))
    return dark_thr, half_window, sat_code


def scan_physical(
    rig: dict,
    pose: Pose | None,
    rng: np.random.Generator,
    progress: ProgressFn = None,
    cancelled: CancelFn = None,
    variant: str | None = None,
    return_frames: list | None = None,
) -> np.ndarray:
    """Scan the target with a simulated laser triangulation scanner (thesis fig. 3.1).

    Model (see :class:`ScannerGeometry` for the intrinsics and the laser planes):

    * Rendering: per sweep position Mitsuba renders the stripe image (``direct`` integrator, a
      ``projector`` emitter whose raw bitmap is constant along the line and Gaussian across it,
      covering +-6 sigma with >= 8 texture rows per sigma where the width limit allows; a diffuse
      grey target of ``target.albedo``; no other light; box pixel filter, ``scanner.spp``
      multi-jittered samples, the seed of each frame drawn from ``rng``). The scene is loaded
      once; per position only the projector's ``to_world`` and the camera's principal-point
      offset change (no recompilation). Only a band of camera rows is rendered per position: the
      rows onto which the lit wedge (the projector's whole vertical window) can project for the
      target's mesh, plus a margin. No light can reach the other rows, so their pixels hold only
      dark noise, which lies below the detection threshold (6 sigma of read + quantisation
      noise).
    * Lens (:mod:`.optics`): the rendered image's spectrum times the lens MTF (``lens_psf``:
      Gaussian of ``lens_sigma_um`` or Airy at ``f_number`` and ``laser_wavelength_nm``, on
      pixels of ``pixel_pitch_um``).
    * Camera (numpy, per frame): electrons = radiance * k with ``k`` such that a white
      fronto-parallel target at the working distance, lit by the line's peak, gives
      ``exposure * full_well_e``; multiplicative static speckle (one fully developed pattern of
      grain ~ laser_wavelength * f_number per scan, mixed to ``speckle_contrast``, integrated
      over each pixel; camera and target do not move during a sweep, so the same pattern holds
      for every position, drawn from ``rng``); Poisson shot noise; the well
      saturates at ``full_well_e``; Gaussian read noise ``read_noise_e``; quantisation to
      ``bit_depth`` bits (full well = the top code), clipped to the code range.
    * Detection: per camera column the sub-pixel stripe row (``scanner.stripe_estimator``, see
      :mod:`.stripe`); columns whose maximum is below the dark threshold, whose saturated run is
      longer than the centroid window, or whose fit fails are holes.
    * Triangulation: the camera ray through the column centre and the sub-pixel row is
      intersected with the position's laser plane.

    Parameters
    ----------
    rig
        A loaded slanted-edge rig.
    pose
        Pose jitter of the target (``None``: none).
    rng
        Randomness for render seeds and the camera noise; the same seed gives the same scan.
    progress, cancelled, variant
        As in :func:`scan_known_answer`.
    return_frames
        If a list is given, ``(k, top_row, dn_image)`` of every rendered position is appended
        (for inspection and tests; costs memory).

    Returns
    -------
    numpy.ndarray
        (sweep_positions, camera_width_px, 3) float64 points in mm, NaN for holes.
    """
    sc, tg = rig["scanner"], rig["target"]
    geom = ScannerGeometry.from_rig(rig)
    width, height, n_pos = geom.width, geom.height, geom.positions
    spp = int(sc["spp"])
    estimator = str(sc["stripe_estimator"])
    if estimator not in STRIPE_ESTIMATORS:
        raise BadInput(
            f"scanner.stripe_estimator = {estimator!r}: expected one of "
            + ", ".join(STRIPE_ESTIMATORS)
        )
    full_well = float(sc["full_well_e"])
    exposure = float(sc["exposure"])
    read_noise = float(sc["read_noise_e"])
    speckle = float(sc["speckle_contrast"])
    lens = lens_params(sc)
    dark_thr, half_window, sat_code = detection_params(sc, geom)
    gain = sat_code / full_well  # DN per electron

    vertices, faces = target_mesh(tg, pose)
    if np.any(vertices[:, 2] >= -1.0):
        raise BadInput("target: the target reaches behind the scanner (distance_mm too small)")
    thetas = geom.thetas()
    seeds = rng.integers(0, 2**31 - 1, size=n_pos)
    speckle_seed = int(rng.integers(0, 2**63 - 1))

    # Laser window and texture.
    t_y = math.tan(_LASER_WINDOW_SIGMAS * geom.sigma_theta)
    half_window_angle = math.atan(t_y)
    # Horizontal coverage: the target's extent as seen from the laser for every position.
    rel = vertices - geom.laser_origin
    dirs = np.stack([np.zeros_like(thetas), np.sin(thetas), -np.cos(thetas)], axis=-1)
    z_loc = rel @ dirs.T  # (V, N)
    t_x_need = float(np.max(np.abs(rel[:, :1]) / np.maximum(z_loc, 1e-6))) * 1.05 + 1e-4
    t_x_need = min(t_x_need, 10.0)
    tex_rows = 2 * math.ceil(_LASER_WINDOW_SIGMAS * _TEXTURE_ROWS_PER_SIGMA) + 1
    tex_cols = math.ceil(tex_rows * t_x_need / t_y)
    if tex_cols > _MAX_TEXTURE_WIDTH:
        tex_rows = max(13, int(_MAX_TEXTURE_WIDTH * t_y / t_x_need) | 1)
        tex_cols = math.ceil(tex_rows * t_x_need / t_y)
    # Round the width up (fewer distinct kernels between poses) and derive the exact aspect.
    tex_cols = min(_MAX_TEXTURE_WIDTH, 64 * math.ceil(tex_cols / 64))
    t_x = t_y * tex_cols / tex_rows
    if t_x < t_x_need:  # width limit hit: widen the vertical window instead
        t_x = t_x_need
        t_y = t_x * tex_rows / tex_cols
        half_window_angle = math.atan(t_y)
    texture = _laser_texture(t_y, tex_rows, tex_cols, geom.sigma_theta)

    # Stripe width in pixels on a fronto-parallel target, detection window and band of rows.
    margin = half_window + 2 + lens_reach_px(**lens)  # the lens spreads light beyond the band
    rmin, rmax = _plane_row_range(geom, vertices, faces, thetas, half_window_angle)
    lit = np.isfinite(rmin) & (rmax >= 0.0) & (rmin <= height)
    rmin = np.clip(np.where(lit, rmin, 0.0), 0.0, height)
    rmax = np.clip(np.where(lit, rmax, 0.0), 0.0, height)
    need = np.where(lit, np.ceil(rmax) - np.floor(rmin) + 2 * margin, 0)
    band = int(min(height, 16 * math.ceil(max(float(need.max()) if lit.any() else 1.0, 1) / 16)))
    centre = 0.5 * (rmin + rmax)
    tops = np.clip(np.round(centre - band / 2.0), 0, height - band).astype(np.int64)

    check_cancel(cancelled, "scan")
    report(progress, 0.0, "setting up the laser scanner scene")
    mi, dr = mitsuba(variant)
    T = mi.ScalarTransform4f
    laser_origin = [float(v) for v in geom.laser_origin]

    def laser_to_world(theta: float):
        d = [0.0, math.sin(theta), -math.cos(theta)]
        up = [0.0, math.cos(theta), math.sin(theta)]
        target = [laser_origin[i] + d[i] for i in range(3)]
        return T().look_at(origin=laser_origin, target=target, up=up)

    fov_x = 2.0 * math.degrees(math.atan((width / 2.0) / geom.f_px))
    scene = mi.load_dict(
        {
            "type": "scene",
            "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
            "sensor": {
                "type": "perspective",
                "fov": fov_x,
                "fov_axis": "x",
                "near_clip": 1.0,
                "far_clip": 1.0e6,
                "to_world": T().look_at(origin=[0, 0, 0], target=[0, 0, -1], up=[0, 1, 0]),
                "sampler": {"type": _SAMPLER, "sample_count": spp},
                "film": {
                    "type": "hdrfilm",
                    "width": width,
                    "height": band,
                    "rfilter": dict(_PIXEL_FILTER),
                    "pixel_format": "luminance",
                },
            },
            "laser": {
                "type": "projector",
                "fov": 2.0 * math.degrees(math.atan(t_x)),
                "irradiance": {"type": "bitmap", "data": mi.TensorXf(texture), "raw": True},
                "to_world": laser_to_world(math.atan2(geom.baseline, geom.distance)),
            },
            "target": triangle_mesh(mi, "target", vertices, faces, float(tg["albedo"])),
        }
    )
    params = mi.traverse(scene)

    # Exposure calibration: radiance of a white fronto-parallel surface at the line's peak, at
    # the working distance on the optical axis, from Mitsuba's own projector model.
    emitter = scene.emitters()[0]
    it = dr.zeros(mi.Interaction3f)
    z_cal = dr.opaque(mi.Float, -geom.distance) if dr.is_jit_v(mi.Float) else -geom.distance
    it.p = mi.Point3f(0.0, 0.0, z_cal)
    ds, spec = emitter.sample_direction(it, mi.Point2f(0.5, 0.5), True)
    irr = float(np.asarray(spec).ravel()[0])
    cos_in = float(np.asarray(ds.d).ravel()[2])
    white = irr * max(cos_in, 0.0) / math.pi
    if not white > 0.0:
        raise RuntimeError("laser exposure calibration failed (no light at the working distance)")
    electrons_per_unit = exposure * full_well / white

    speckle_img = None
    if speckle > 0.0:
        speckle_img = speckle_pattern(
            (height, width),
            lens["pixel_pitch_um"],
            lens["wavelength_nm"],
            lens["f_number"],
            speckle,
            np.random.default_rng(speckle_seed),
        )

    out = np.full((n_pos, width, 3), np.nan)
    cols = np.arange(width)
    report_every = max(1, n_pos // 50)
    for k in range(n_pos):
        check_cancel(cancelled, "scan")
        if k % report_every == 0:
            report(progress, k / n_pos, f"sweep position {k + 1}/{n_pos}")
        if not lit[k]:
            continue
        top = int(tops[k])
        params["laser.to_world"] = laser_to_world(float(thetas[k]))
        params["sensor.principal_point_offset_y"] = (top + band / 2.0 - height / 2.0) / band
        params.update()
        img = mi.render(scene, seed=int(seeds[k]), spp=spp)
        radiance = np.asarray(img, dtype=np.float64).reshape(band, width)
        radiance = apply_lens(radiance, **lens)
        mean_e = np.clip(radiance, 0.0, None) * electrons_per_unit
        if speckle_img is not None:
            mean_e *= speckle_img[top : top + band]
        lit_px = mean_e > 0.0
        electrons = np.zeros_like(mean_e)
        electrons[lit_px] = rng.poisson(mean_e[lit_px])
        np.minimum(electrons, full_well, out=electrons)
        if read_noise > 0.0:
            electrons += rng.standard_normal(electrons.shape) * read_noise
        dn = np.clip(np.rint(electrons * gain), 0.0, sat_code)
        if return_frames is not None:
            return_frames.append((k, top, dn))
        rows_sub = _peaks(dn, estimator, dark_thr, half_window, sat_code)
        good = np.isfinite(rows_sub)
        if good.any():
            out[k, good] = geom.triangulate(cols[good], top + rows_sub[good], float(thetas[k]))
    report(progress, 1.0, "physical scan done")
    return out


# ---------------------------------------------------------------------------------------------


def simulate_scan(
    rig: dict,
    pose: Pose | None,
    rng: np.random.Generator,
    progress: ProgressFn = None,
    cancelled: CancelFn = None,
    variant: str | None = None,
) -> np.ndarray:
    """Simulate one scan (``scanner.mode`` physical or known_answer) and apply ``postprocess``.

    Returns
    -------
    numpy.ndarray
        (H, W, 3) float64 range grid in mm, NaN for holes.
    """
    mode = rig["scanner"]["mode"]
    if mode == "physical":
        points = scan_physical(rig, pose, rng, progress, cancelled, variant)
    elif mode == "known_answer":
        points = scan_known_answer(rig, pose, rng, progress, cancelled, variant)
    else:
        raise BadInput(
            f"scanner.mode = {mode!r}: simulate_scan handles 'physical' and 'known_answer' "
            "(a 'file' scan is read, not simulated)"
        )
    return apply_postprocess(points, rig.get("postprocess", {}))
