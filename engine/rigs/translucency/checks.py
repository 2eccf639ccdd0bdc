"""Known answers for the transport simulator: shapes, radial profiles, volpath, the dipole.

Used by ``tests/test_translucency_transport.py`` (small path counts) and
``benchmarks/bench_translucency_transport.py`` (the heavier cross-checks).
"""

from __future__ import annotations

import numpy as np

from ...sim.runtime import mitsuba
from .dipole import dipole_Rd
from .media import HomogeneousMedium
from .transport import Response


def box_mesh(half_mm) -> tuple[np.ndarray, np.ndarray]:
    """Closed box centred at the origin, top face at ``z = +half[2]``, outward faces."""
    hx, hy, hz = (float(x) for x in half_mm)
    v = np.array([[x, y, z] for z in (-hz, hz) for y in (-hy, hy) for x in (-hx, hx)], dtype=float)
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    f = []
    for a, b, c, d in quads:
        f += [(a, b, c), (a, c, d)]
    return v, np.array(f, np.int64)


def radial_profile(resp: Response, centre_mm, edges_mm, channel: int, top_z: float):
    """Radiosity ``B(r)`` (W/mm² per W) and its standard error in annuli on the top face."""
    e = resp.exits
    m = (e.channel == channel) & (np.abs(e.pos[:, 2] - top_z) < 1e-3)
    r = np.linalg.norm(e.pos[m, :2] - np.asarray(centre_mm)[:2], axis=1)
    n = int(
        (resp.tallies["incident"][channel] > 0)
        * resp.n_paths
        / max(1, int(np.count_nonzero(resp.tallies["incident"])))
    )
    area = np.pi * (edges_mm[1:] ** 2 - edges_mm[:-1] ** 2)
    s1 = np.histogram(r, edges_mm, weights=e.weight[m])[0]
    s2 = np.histogram(r, edges_mm, weights=e.weight[m] ** 2)[0]
    return s1 / (n * area), np.sqrt(s2) / (n * area)


def normal_radiance_per_irradiance(resp: Response, channel: int, cone_deg: float):
    """Exitant radiance near the normal under uniform unit irradiance (by translation
    invariance, the impulse response's flux into a cone about the normal over the cone's
    projected solid angle ``π sin²θ``), and its standard error."""
    e = resp.exits
    n = resp.n_paths // max(1, int(np.count_nonzero(resp.tallies["incident"])))
    m = (e.channel == channel) & (e.cos_out > np.cos(np.radians(cone_deg)))
    omega = np.pi * np.sin(np.radians(cone_deg)) ** 2
    w = e.weight[m]
    return w.sum() / (n * omega), np.sqrt((w**2).sum()) / (n * omega)


def volpath_normal_radiance(
    sigma_t: float, albedo: float, half_mm, spp: int = 256, res: int = 16, seed: int = 0
) -> tuple[float, float]:
    """Mitsuba ``volpath``: radiance seen straight down at the centre of a slab (index-matched
    ``null`` boundary, homogeneous isotropic medium) lit by a unit-irradiance directional light
    from above; ``(mean, standard error over pixels)``."""
    mi, _ = mitsuba()
    hx, hy, hz = (float(x) for x in half_mm)
    T = mi.ScalarTransform4f
    scene = mi.load_dict(
        {
            "type": "scene",
            "integrator": {"type": "volpath", "max_depth": 100000, "rr_depth": 100000},
            "sensor": {
                "type": "orthographic",
                "to_world": T().look_at(origin=[0, 0, hz + 10], target=[0, 0, 0], up=[0, 1, 0])
                @ T().scale([1.0, 1.0, 1.0]),
                "film": {
                    "type": "hdrfilm",
                    "width": res,
                    "height": res,
                    "rfilter": {"type": "box"},
                },
                "sampler": {"type": "independent", "sample_count": int(spp), "seed": int(seed)},
            },
            "light": {"type": "directional", "direction": [0, 0, -1], "irradiance": 1.0},
            "slab": {
                "type": "cube",
                "to_world": T().scale([hx, hy, hz]),
                "bsdf": {"type": "null"},
                "interior": {
                    "type": "homogeneous",
                    "sigma_t": float(sigma_t),
                    "albedo": float(albedo),
                    "phase": {"type": "isotropic"},
                },
            },
        }
    )
    img = np.array(mi.render(scene))[..., 0].ravel()
    return float(img.mean()), float(img.std(ddof=1) / np.sqrt(img.size))


def dipole_ratio(resp: Response, medium: HomogeneousMedium, edges_mm, channel: int, top_z: float):
    """``B(r) / (T_entry R_d(r))`` per annulus, with its standard error (the dipole's R_d is per
    unit flux that entered)."""
    b, se = radial_profile(resp, (0, 0), edges_mm, channel, top_z)
    rc = 0.5 * (edges_mm[1:] + edges_mm[:-1])
    # R_d averaged over each annulus (it is steep): 64-point average in r·dr
    rr = np.linspace(edges_mm[:-1], edges_mm[1:], 65)
    rd = dipole_Rd(
        rr, medium.sigma_s_prime_per_mm[channel], medium.sigma_a_per_mm[channel], medium.eta
    )
    rd_bin = np.trapz(rd * rr, rr, axis=0) / np.trapz(rr, rr, axis=0)
    t = resp.tallies["entered"][channel]
    return rc, b / (t * rd_bin), se / (t * rd_bin)
