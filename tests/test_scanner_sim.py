"""The simulated scanners of the slanted-edge rig: target geometry, known-answer and physical
(laser triangulation) scans, post-processing filters.

Physical scans here use a 160x120 camera with 120 sweep positions and a 2.6 deg field, i.e. the
VI-910's 0.17 mm point spacing at 600 mm on a smaller field (about 0.3 s per scan).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import erf

from engine.errors import BadInput, Interrupted
from engine.rigfile import default_rig
from engine.rigs.slanted_edge import postprocess as pp
from engine.rigs.slanted_edge.scanner import (
    ScannerGeometry,
    _peaks,
    scan_known_answer,
    scan_physical,
    simulate_scan,
)
from engine.rigs.slanted_edge.stripe import STRIPE_ESTIMATORS, stripe_rows
from engine.rigs.slanted_edge.target import (
    Pose,
    edge_line,
    face_normals,
    jitter_pose,
    local_mesh,
    roof_distance,
    target_mesh,
    target_to_scanner,
)

# ---------------------------------------------------------------------------------------------
# Helpers


def small_rig(mode: str = "physical", orientation: str = "vertical", **keys) -> dict:
    """A rig with a small camera (0.17 mm spacing at 600 mm) and a small target."""
    rig = default_rig("slanted_edge", "t", seed=1)
    rig["scanner"].update(
        mode=mode,
        camera_width_px=160,
        camera_height_px=120,
        sweep_positions=120,
        fov_deg=2.6,
        grid_rows=100,
        grid_cols=100,
        laser_sigma_mm=0.12,  # the width these tests' tolerances were measured with
        lens_psf="none",  # ... and without a lens (the lens tests below turn it on)
    )
    rig["target"].update(face_width_mm=8.0, edge_length_mm=16.0, orientation=orientation)
    for key, value in keys.items():
        table = next(
            t for t in ("scanner", "target", "known_answer", "postprocess") if key in rig[t]
        )
        rig[table][key] = value
    return rig


def edge_frame(target: dict, pose: Pose | None, points: np.ndarray):
    """Edge-aligned coordinates of points: along the edge, across it (lateral), and height along
    the outward bisector of the two faces."""
    p0, u = edge_line(target, pose)
    n = face_normals(target, pose)
    bis = (n[0] + n[1]) / np.linalg.norm(n[0] + n[1])
    lat = np.cross(u, bis)
    rel = points - p0
    return rel @ u, rel @ lat, rel @ bis


def blurred_roof(u: np.ndarray, sigma: float, slope: float) -> np.ndarray:
    """The roof ``-slope |u|`` convolved with a Gaussian of ``sigma`` (closed form)."""
    if sigma == 0.0:
        return -slope * np.abs(u)
    return -slope * (
        sigma * math.sqrt(2.0 / math.pi) * np.exp(-(u**2) / (2.0 * sigma**2))
        + u * erf(u / (math.sqrt(2.0) * sigma))
    )


def edge_blur_width(target: dict, pose: Pose | None, points: np.ndarray, half: float = 3.0):
    """A self-contained width metric of the scanned edge: the sigma of the Gaussian-blurred roof
    that fits the points within +-``half`` mm of the edge best (least squares, grid search)."""
    along, lat, height = edge_frame(target, pose, points)
    keep = (
        np.isfinite(height)
        & (np.abs(lat) < half)
        & (np.abs(along) < target["edge_length_mm"] / 2 - 1.0)
    )
    lat, height = lat[keep], height[keep]
    slope = 1.0 / math.tan(math.radians(target["edge_angle_deg"]) / 2.0)
    sigmas = np.geomspace(0.003, 3.0, 240)
    cost = [np.mean((height - blurred_roof(lat, s, slope)) ** 2) for s in sigmas]
    return float(sigmas[int(np.argmin(cost))])


def interior(target: dict, pose: Pose | None, points: np.ndarray, lo: float, hi: float):
    """Mask of valid points between lo and hi mm from the edge (laterally), away from the ends."""
    along, lat, _ = edge_frame(target, pose, points)
    return (
        np.isfinite(points[..., 2])
        & (np.abs(lat) > lo)
        & (np.abs(lat) < hi)
        & (np.abs(along) < target["edge_length_mm"] / 2 - 1.5)
    )


@pytest.fixture
def restore_variant():
    """Put the Mitsuba variant choice back after a test that requests another variant."""
    from engine.sim import mitsuba_env

    saved = mitsuba_env._chosen
    yield
    mitsuba_env._chosen = saved
    if saved is not None:
        mitsuba_env.load_mitsuba(None)


# ---------------------------------------------------------------------------------------------
# Target geometry


@pytest.mark.parametrize(
    "angle, orientation, pose",
    [
        (90.0, "vertical", Pose()),
        (60.0, "horizontal", Pose((1.0, -2.0, 0.5), (3.0, -1.0, 2.0))),
        (150.0, "vertical", Pose((0.3, 0.2, -0.4), (0.0, 0.0, 0.0))),
    ],
)
def test_target_mesh_is_a_closed_prism_with_outward_normals(angle, orientation, pose):
    target = default_rig("slanted_edge", "t")["target"]
    target.update(edge_angle_deg=angle, orientation=orientation, yaw_deg=7.0, offset_x_mm=4.0)
    v, f = target_mesh(target, pose)
    assert v.shape == (6, 3) and f.shape == (8, 3)
    # Closed and consistently wound: every directed edge once, its reverse once.
    directed = [(a, b) for tri in f for a, b in zip(tri, np.roll(tri, -1), strict=True)]
    assert len(set(directed)) == 24
    assert all((b, a) in set(directed) for a, b in directed)
    # Outward: positive volume equal to the prism's, every normal away from the centroid.
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    volume = np.einsum("ij,ij->i", v[f[:, 0]], cross).sum() / 6.0
    w, length = target["face_width_mm"], target["edge_length_mm"]
    assert volume == pytest.approx(0.5 * w * w * math.sin(math.radians(angle)) * length, rel=1e-9)
    centroid = v.mean(axis=0)
    centres = v[f].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", cross, centres - centroid) > 0)
    # Faces A (triangles 0, 1) and B (2, 3) have the normals face_normals() reports.
    normals = cross / np.linalg.norm(cross, axis=1, keepdims=True)
    fn = face_normals(target, pose)
    np.testing.assert_allclose(normals[[0, 1]], fn[[0, 0]], atol=1e-12)
    np.testing.assert_allclose(normals[[2, 3]], fn[[1, 1]], atol=1e-12)
    # The interior angle between the faces is edge_angle_deg.
    interior_angle = 180.0 - math.degrees(math.acos(np.clip(fn[0] @ fn[1], -1, 1)))
    assert interior_angle == pytest.approx(angle, abs=1e-9)
    # The edge line lies on both faces and runs through the ridge vertices.
    point, direction = edge_line(target, pose)
    assert np.linalg.norm(direction) == pytest.approx(1.0)
    for s in (-length / 2, 0.0, length / 2):
        q = point + s * direction
        assert abs(fn[0] @ (q - v[0])) < 1e-9 and abs(fn[1] @ (q - v[0])) < 1e-9
    np.testing.assert_allclose(v[1] - v[0], length * direction, atol=1e-9)
    # The ridge points at the scanner: both faces turn towards +z.
    assert np.all(fn[:, 2] > 0)


def test_target_placement_slant_orientation_yaw_and_pose():
    target = default_rig("slanted_edge", "t")["target"]
    target.update(slant_deg=5.0, distance_mm=600.0, offset_x_mm=3.0, offset_y_mm=-2.0)
    point, direction = edge_line(target, Pose())
    np.testing.assert_allclose(point, [3.0, -2.0, -600.0])
    s = math.radians(5.0)
    np.testing.assert_allclose(direction, [-math.sin(s), math.cos(s), 0.0], atol=1e-12)
    target["orientation"] = "horizontal"
    _, direction = edge_line(target, Pose())
    np.testing.assert_allclose(direction, [-math.cos(s), -math.sin(s), 0.0], atol=1e-12)
    # Pose rotations turn about the edge midpoint, then the shift moves it.
    pose = Pose((2.0, -3.0, 1.0), (0.5, 0.25, -1.0))
    point, _ = edge_line(target, pose)
    np.testing.assert_allclose(point, [3.5, -1.75, -601.0], atol=1e-12)
    m = target_to_scanner(target, pose)
    np.testing.assert_allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-12)
    local_v, _ = local_mesh(target)
    np.testing.assert_allclose(target_mesh(target, pose)[0], local_v @ m[:3, :3].T + m[:3, 3])


def test_jitter_pose_is_seeded_and_scaled():
    a = jitter_pose(np.random.default_rng(4), 0.5, 1.0)
    b = jitter_pose(np.random.default_rng(4), 0.5, 1.0)
    assert a == b
    draws = [jitter_pose(np.random.default_rng(i), 0.5, 2.0) for i in range(300)]
    rot = np.array([d.rot_deg for d in draws])
    shift = np.array([d.shift_mm for d in draws])
    assert rot.std() == pytest.approx(0.5, rel=0.1)
    assert shift.std() == pytest.approx(2.0, rel=0.1)
    assert jitter_pose(np.random.default_rng(1), 0.0, 0.0) == Pose()


# ---------------------------------------------------------------------------------------------
# Known-answer scans


def test_known_answer_points_on_true_planes_within_noise():
    rig = small_rig("known_answer", psf_sigma_mm=0.1, noise_mm=0.005)
    pose = Pose((0.4, -0.3, 0.2), (0.5, -0.5, 1.0))
    pts = scan_known_answer(rig, pose, np.random.default_rng(3))
    assert pts.shape == (100, 100, 3)
    far = interior(rig["target"], pose, pts, 0.6, 5.0)
    assert far.sum() > 3000
    # The noise is along z; the distance to the face plane is z-noise times the normal's |n_z|.
    d = roof_distance(rig["target"], pose, pts)[far]
    nz = np.abs(face_normals(rig["target"], pose)[:, 2]).mean()
    assert abs(d.mean()) < 3e-4
    assert d.std() / nz == pytest.approx(0.005, rel=0.06)
    # x, y lie on the exact grid, centred on the offsets, row 0 at the top.
    xs = (np.arange(100) - 49.5) * 0.17
    valid = np.isfinite(pts[..., 0])
    grid_x = np.broadcast_to(xs, (100, 100))
    np.testing.assert_allclose(pts[..., 0][valid], grid_x[valid], atol=1e-12)
    np.testing.assert_allclose(pts[..., 1][valid], grid_x.T[::-1][valid], atol=1e-12)


@pytest.mark.parametrize(
    "sigma, angle, area, tol",
    [(0.1, 90.0, False, 2e-4), (0.05, 100.0, False, 2e-4), (0.1, 80.0, True, 6e-4)],
)
def test_known_answer_blur_matches_closed_form(sigma, angle, area, tol):
    """Noise-free profile across the edge against the analytic blurred roof (erf/exp form); for
    area sampling against the closed form averaged over the cell."""
    rig = small_rig(
        "known_answer", psf_sigma_mm=sigma, noise_mm=0.0, area_sampling=area, edge_angle_deg=angle
    )
    rig["target"]["slant_deg"] = 5.0
    pose = Pose((0.0, 0.0, 1.5), (0.3, 0.2, 0.7))  # in-plane: the edge stays at constant z
    pts = scan_known_answer(rig, pose, np.random.default_rng(0))
    p0, direction = edge_line(rig["target"], pose)
    normal = np.array([direction[1], -direction[0]])  # lateral, in the xy plane
    slope = 1.0 / math.tan(math.radians(angle) / 2.0)
    u = (pts[..., 0] - p0[0]) * normal[0] + (pts[..., 1] - p0[1]) * normal[1]
    if area:
        g = (np.arange(16) + 0.5) / 16 - 0.5
        h = rig["scanner"]["spacing_mm"]
        zt = np.mean(
            [
                blurred_roof(u + (a * normal[0] + b * normal[1]) * h, sigma, slope)
                for a in g
                for b in g
            ],
            axis=0,
        )
    else:
        zt = blurred_roof(u, sigma, slope)
    err = pts[..., 2] - (p0[2] + zt)
    near = np.isfinite(err) & (np.abs(u) < 3 * sigma)
    assert near.sum() > 100
    assert np.nanmax(np.abs(err)) < tol
    # The blur is really there: the unblurred roof is off by sigma * sqrt(2/pi) at the ridge.
    assert np.max(np.abs(pts[..., 2] - (p0[2] - slope * np.abs(u)))[near]) > 0.3 * sigma


def test_known_answer_holes_outside_target_and_no_bleeding():
    rig = small_rig("known_answer", psf_sigma_mm=0.2, noise_mm=0.0, grid_rows=130, grid_cols=130)
    pts = scan_known_answer(rig, None, np.random.default_rng(0))
    valid = np.isfinite(pts).all(axis=-1)
    assert np.array_equal(valid, np.isfinite(pts).any(axis=-1))  # holes are NaN in all three
    v, _ = target_mesh(rig["target"])
    # The grid (22 mm) is wider than the target (11.3 mm) and taller than the edge (16 mm).
    assert not valid[:, :5].any() and not valid[:, -5:].any()
    assert not valid[:3].any() and not valid[-3:].any()
    inside = (np.abs(pts[..., 0]) < np.abs(v[:, 0]).max()) & (np.abs(pts[..., 1]) < 8.0)
    assert np.all(inside[valid])
    # Holes do not bleed: every returned depth is the exact blurred roof, also at the outline.
    _, lat, height = edge_frame(rig["target"], None, pts)
    err = height - blurred_roof(lat, 0.2, 1.0)
    assert np.nanmax(np.abs(err)) < 3e-4
    # and the outline is eroded by about the kernel support (4 sigma = 0.8 mm), not more.
    row = pts[65]
    width = np.ptp(row[np.isfinite(row[:, 0]), 0])
    outer = 2 * 8.0 * math.sin(math.radians(45.0))
    assert outer - 2 * 0.8 - 0.4 < width < outer - 2 * 0.8 + 0.4


def test_known_answer_deterministic_and_scalar_variant_agrees(restore_variant):
    rig = small_rig("known_answer", grid_rows=14, grid_cols=14, face_width_mm=3.0)
    rig["target"]["edge_length_mm"] = 5.0
    a = scan_known_answer(rig, None, np.random.default_rng(9))
    b = scan_known_answer(rig, None, np.random.default_rng(9))
    np.testing.assert_array_equal(a, b)
    c = scan_known_answer(rig, None, np.random.default_rng(9), variant="scalar")
    from engine.sim.mitsuba_env import chosen_variant

    assert chosen_variant().variant.startswith("scalar")
    assert np.array_equal(np.isfinite(a), np.isfinite(c))
    np.testing.assert_allclose(a, c, atol=2e-5)


# ---------------------------------------------------------------------------------------------
# Physical scans


@pytest.fixture(scope="module")
def physical_scan():
    rig = small_rig("physical")
    pose = Pose((0.3, -0.4, 0.2), (0.4, -0.3, 1.0))
    return rig, pose, scan_physical(rig, pose, np.random.default_rng(11))


def test_physical_scan_points_on_true_planes(physical_scan):
    rig, pose, pts = physical_scan
    assert pts.shape == (120, 160, 3)
    assert np.array_equal(np.isfinite(pts).all(-1), np.isfinite(pts).any(-1))
    far = interior(rig["target"], pose, pts, 1.0, 5.0)
    assert far.sum() > 3000
    d = roof_distance(rig["target"], pose, pts)[far]
    # Measured: rms 0.021 mm, mean < 0.002 mm (spp 4; COM pixel locking 0.012 mm, render noise
    # 0.012 mm, camera noise 0.012 mm, at 0.68 mm range per pixel of disparity).
    assert abs(d.mean()) < 0.01
    assert np.sqrt(np.mean(d**2)) < 0.035
    assert np.mean(np.abs(d) < 0.1) > 0.995


def test_physical_scan_spacing_matches_geometry(physical_scan):
    rig, pose, pts = physical_scan
    geom = ScannerGeometry.from_rig(rig)
    ok = interior(rig["target"], pose, pts, 0.5, 5.0)
    both_x = ok[:, 1:] & ok[:, :-1]
    dx = np.diff(pts[..., 0], axis=1)[both_x]
    zx = -0.5 * (pts[:, 1:, 2] + pts[:, :-1, 2])[both_x]
    # A column step is one pixel: dx = z / f.
    assert np.median(dx / (zx / geom.f_px)) == pytest.approx(1.0, abs=0.01)
    both_y = ok[1:] & ok[:-1]
    dy = -np.diff(pts[..., 1], axis=0)[both_y]
    zy = -0.5 * (pts[1:, :, 2] + pts[:-1, :, 2])[both_y]
    # A row step is one sweep step: dy = z * d(tan theta) (the faces' depth is constant in y
    # for a vertical edge up to the slant), about one pixel at the working distance.
    dtan = np.diff(np.tan(geom.thetas())).mean()
    assert np.median(dy / (zy * -dtan)) == pytest.approx(1.0, abs=0.02)
    assert geom.pixel_pitch_mm == pytest.approx(0.1702, abs=1e-3)
    assert -dtan * geom.distance == pytest.approx(geom.pixel_pitch_mm, rel=1e-9)


def test_physical_scan_holes_outside_target(physical_scan):
    rig, pose, pts = physical_scan
    valid = np.isfinite(pts[..., 2])
    v, _ = target_mesh(rig["target"], pose)
    # Every point lies on the target (close to the roof, inside its extent) ...
    d = roof_distance(rig["target"], pose, pts)
    along, lat, _ = edge_frame(rig["target"], pose, pts)
    assert np.all(np.abs(d[valid]) < 2.0)
    # (a stripe cut by the target's outline has a biased centroid: at the ends, where the
    # laser's +-6 sigma window runs off the target, up to about 1.1 mm; 5 % of this small scan)
    away = valid & (np.abs(along) < rig["target"]["edge_length_mm"] / 2 - 1.0)
    assert np.mean(np.abs(d[away]) < 0.1) > 0.99
    half_width = rig["target"]["face_width_mm"] * math.sin(math.radians(45.0))
    assert np.all(np.abs(lat[valid]) < half_width + 0.3)
    assert np.all(np.abs(along[valid]) < rig["target"]["edge_length_mm"] / 2 + 0.3)
    # ... the columns beyond the target's sides (27 mm field, 11 mm target) are empty, and the
    # target's rows are mostly filled.
    assert not valid[:, :20].any() and not valid[:, -20:].any()
    assert valid[20:100, 60:100].mean() > 0.97


def test_physical_scan_is_deterministic():
    rig = small_rig("physical", camera_width_px=64, camera_height_px=48, sweep_positions=48)
    rig["scanner"]["fov_deg"] = 1.04
    rig["target"].update(face_width_mm=3.0, edge_length_mm=6.0)
    a = scan_physical(rig, None, np.random.default_rng(5))
    b = scan_physical(rig, None, np.random.default_rng(5))
    c = scan_physical(rig, None, np.random.default_rng(6))
    np.testing.assert_array_equal(a, b)
    assert np.isfinite(a).sum() > 500
    assert not np.array_equal(a, c, equal_nan=True)


def test_physical_scan_scalar_variant_tiny(restore_variant):
    rig = small_rig("physical", camera_width_px=48, camera_height_px=36, sweep_positions=36)
    rig["scanner"]["fov_deg"] = 0.78
    rig["target"].update(face_width_mm=2.5, edge_length_mm=5.0)
    pts = scan_physical(rig, None, np.random.default_rng(2), variant="scalar")
    from engine.sim.mitsuba_env import chosen_variant

    assert chosen_variant().variant.startswith("scalar")
    assert pts.shape == (36, 48, 3)
    far = interior(rig["target"], None, pts, 0.3, 1.6)
    assert far.sum() > 150
    d = roof_distance(rig["target"], None, pts)[far]
    assert abs(d.mean()) < 0.015 and np.sqrt(np.mean(d**2)) < 0.04


@pytest.mark.parametrize("estimator", ["gaussian", "parabolic", "blais_rioux"])
def test_physical_scan_other_stripe_estimators(estimator):
    rig = small_rig("physical", stripe_estimator=estimator, sweep_positions=60)
    pts = scan_physical(rig, None, np.random.default_rng(1))
    far = interior(rig["target"], None, pts, 1.0, 5.0)
    assert far.sum() > 1500
    d = roof_distance(rig["target"], None, pts)[far]
    assert abs(d.mean()) < 0.01 and np.sqrt(np.mean(d**2)) < 0.04
    # Half the sweep positions: twice the row spacing (two pixels at the working distance).
    both = far[1:] & far[:-1]
    dy = -np.diff(pts[..., 1], axis=0)[both] / (-pts[1:, :, 2][both])
    geom = ScannerGeometry.from_rig(rig)
    assert np.median(dy) * geom.f_px == pytest.approx(2.0, rel=0.02)


def test_physical_scan_saturation_and_dark_target():
    # Overexposed: the stripe clips at the top code; the plateau centre still gives points.
    rig = small_rig("physical", exposure=30.0, sweep_positions=40, albedo=1.0)
    frames: list = []
    pts = scan_physical(rig, None, np.random.default_rng(1), return_frames=frames)
    top_code = 2 ** rig["scanner"]["bit_depth"] - 1
    assert max(np.mean(dn.max(axis=0) == top_code) for _, _, dn in frames) > 0.3
    far = interior(rig["target"], None, pts, 1.0, 5.0)
    d = roof_distance(rig["target"], None, pts)[far]
    assert far.sum() > 1000 and np.sqrt(np.mean(d**2)) < 0.06
    # Far too dark: the stripe drowns below the detection threshold: (almost) no points.
    rig = small_rig("physical", exposure=0.002, albedo=0.05, sweep_positions=40)
    pts = scan_physical(rig, None, np.random.default_rng(1))
    assert np.isfinite(pts[..., 2]).mean() < 0.01


def test_stripe_profile_has_the_laser_width():
    """On the faces of a vertical edge (depth constant along y) the stripe's image profile has
    sigma_v = f sigma_theta / cos^2(theta) rows, widened by the pixel box: the projector texture
    realises the laser's Gaussian line."""
    quiet = dict(speckle_contrast=0.0, read_noise_e=0.0, full_well_e=1e7, bit_depth=16, spp=16)
    rig = small_rig("physical", laser_sigma_mm=0.6, sweep_positions=30, slant_deg=0.0, **quiet)
    frames: list = []
    scan_physical(rig, None, np.random.default_rng(0), return_frames=frames)
    geom = ScannerGeometry.from_rig(rig)
    thetas = geom.thetas()
    ratios = []
    for k, _, dn in frames:
        if not 8 <= k < 22:  # the middle of the edge, away from its ends
            continue
        prof = dn[:, 90:105].astype(float)  # columns on face A, away from the ridge
        rows = np.arange(dn.shape[0])[:, None] + 0.5
        mass = prof.sum(axis=0)
        mean = (prof * rows).sum(axis=0) / mass
        var = (prof * (rows - mean) ** 2).sum(axis=0) / mass
        expected = geom.f_px * geom.sigma_theta / math.cos(thetas[k]) ** 2
        ratios.append(np.sqrt(var - 1.0 / 12.0) / expected)
    assert len(ratios) >= 10
    assert np.median(ratios) == pytest.approx(1.0, abs=0.01)  # measured 1.0014


def test_peak_estimators_on_synthetic_profiles():
    rows = np.arange(40)[:, None]
    centre = np.array([[15.3, 20.5, 25.8]])  # pixel-edge coordinates
    profile = 500.0 * np.exp(-0.5 * ((rows + 0.5 - centre) / 1.4) ** 2)
    for estimator, tol in (("center_of_mass", 0.01), ("gaussian", 1e-9), ("parabolic", 0.1)):
        got = _peaks(profile, estimator, 3.0, 6, 1023.0)
        np.testing.assert_allclose(got, centre[0], atol=tol)
    # Saturated plateau rows 10..14 -> centre 12.5 for the 3-point estimators; COM is symmetric.
    plateau = np.zeros((40, 1))
    plateau[10:15] = 1023.0
    plateau[[9, 15]] = 400.0
    for estimator in STRIPE_ESTIMATORS:
        assert _peaks(plateau, estimator, 3.0, 6, 1023.0)[0] == pytest.approx(12.5)
    # Too dark, or cut by the image border: no stripe.
    assert np.isnan(_peaks(np.full((40, 1), 2.0), "center_of_mass", 3.0, 6, 1023.0)[0])
    cut = 500.0 * np.exp(-0.5 * ((rows + 0.5 - 0.2) / 1.4) ** 2)
    for estimator in STRIPE_ESTIMATORS:
        assert np.isnan(_peaks(cut, estimator, 3.0, 6, 1023.0)[0])


def test_progress_and_cancel():
    rig = small_rig("physical", sweep_positions=30)
    seen: list[float] = []
    scan_physical(rig, None, np.random.default_rng(0), progress=lambda f, m: seen.append(f))
    assert len(seen) >= 10 and seen == sorted(seen) and seen[-1] == 1.0
    calls = {"n": 0}

    def cancel_after_five() -> bool:
        calls["n"] += 1
        return calls["n"] > 5

    with pytest.raises(Interrupted):
        scan_physical(rig, None, np.random.default_rng(0), cancelled=cancel_after_five)
    with pytest.raises(Interrupted):
        scan_known_answer(
            small_rig("known_answer"), None, np.random.default_rng(0), None, lambda: True
        )


def test_simulate_scan_dispatch_and_postprocess():
    rig = small_rig("known_answer", smoothing_iterations=3)
    raw = scan_known_answer(rig, None, np.random.default_rng(4))
    out = simulate_scan(rig, None, np.random.default_rng(4))
    np.testing.assert_array_equal(out, pp.smooth(raw, 3, 0.5))
    rig["scanner"]["mode"] = "file"
    with pytest.raises(BadInput):
        simulate_scan(rig, None, np.random.default_rng(4))
    rig = small_rig("physical", distance_mm=50.0)
    with pytest.raises(BadInput):
        scan_physical(rig, Pose(shift_mm=(0.0, 0.0, 60.0)), np.random.default_rng(4))


# ---------------------------------------------------------------------------------------------
# Orderings that make physical sense, with the blur-width metric


def test_edge_width_metric_recovers_known_psf():
    rig = small_rig("known_answer", psf_sigma_mm=0.15, noise_mm=0.005)
    pts = scan_known_answer(rig, None, np.random.default_rng(2))
    assert edge_blur_width(rig["target"], None, pts) == pytest.approx(0.15, rel=0.08)


def test_wider_laser_line_blurs_horizontal_edge_more():
    widths = {}
    for orientation in ("horizontal", "vertical"):
        for sigma in (0.12, 0.4):
            rig = small_rig("physical", orientation, laser_sigma_mm=sigma)
            pts = scan_physical(rig, None, np.random.default_rng(3))
            widths[orientation, sigma] = edge_blur_width(rig["target"], None, pts)
    # Measured: horizontal 0.042 -> 0.17 mm; vertical 0.032 -> 0.045 mm.
    assert widths["horizontal", 0.4] > 2.0 * widths["horizontal", 0.12]
    grow_h = widths["horizontal", 0.4] - widths["horizontal", 0.12]
    grow_v = widths["vertical", 0.4] - widths["vertical", 0.12]
    assert grow_h > 3.0 * grow_v


def test_more_smoothing_blurs_more(physical_scan):
    rig, pose, pts = physical_scan
    w = [edge_blur_width(rig["target"], pose, pp.smooth(pts, n, 0.5)) for n in (0, 1, 5, 10)]
    assert w[0] < w[1] < w[2] < w[3]
    assert w[3] > 4 * w[0]
    assert edge_blur_width(rig["target"], pose, pp.noise_filter(pts)) > 1.5 * w[0]


# ---------------------------------------------------------------------------------------------
# Post-processing filters


def _plane_grid(h: int = 30, w: int = 32) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w].astype(float)
    return np.stack([x * 0.2, -y * 0.2, -600.0 + 0.3 * x - 0.1 * y], axis=-1)


def test_noise_filter_removes_spikes_keeps_holes_and_planes():
    pts = _plane_grid()
    spiky = pts.copy()
    spiky[5, 7, 2] += 3.0
    spiky[12, 3:6] = np.nan
    out = pp.noise_filter(spiky)
    assert np.array_equal(np.isnan(out), np.isnan(spiky))
    assert abs(out[5, 7, 2] - pts[5, 7, 2]) < 0.2
    inner = np.isfinite(out[..., 2])
    inner[[0, -1]] = False
    inner[:, [0, -1]] = False
    inner[11:14] = False
    inner[4:7, 6:9] = False  # the spike's neighbours see one high value
    # A symmetric kernel keeps a plane exactly away from holes and borders (x, y untouched).
    np.testing.assert_allclose(out[inner], pts[inner], atol=1e-12)
    np.testing.assert_array_equal(out[..., :2][inner], spiky[..., :2][inner])


@pytest.mark.parametrize("f,gain", [(0.5, 0.0), (0.25, 0.5), (0.125, np.cos(np.pi / 8) ** 2)])
def test_noise_filter_transfer_is_binomial(f, gain):
    # Range ripple along x of f cycles/sample: the binomial kernel's transfer cos^2(pi f) —
    # zero at Nyquist, the band the thesis' noise filter suppresses (fig. 4.9).
    pts = _plane_grid(20, 64)
    j = np.arange(64)
    ripple = 0.01 * np.cos(2 * np.pi * f * j)
    pts[..., 2] = -600.0 + ripple[None, :]
    out = pp.noise_filter(pts)
    inner = out[2:-2, 2:-2, 2] + 600.0
    np.testing.assert_allclose(inner, gain * ripple[None, 2:-2].repeat(16, 0), atol=1e-9)


def test_smoothing_keeps_holes_and_planes_and_shrinks_noise():
    pts = _plane_grid()
    holed = pts.copy()
    holed[20:22, 20:23] = np.nan
    out = pp.smooth(holed, 4, 0.5)
    assert np.array_equal(np.isnan(out), np.isnan(holed))
    # A point farther than 4 steps from any border stays on the plane (umbrella operator);
    # the borders do move (one-sided neighbourhoods), as in mesh smoothing.
    np.testing.assert_allclose(out[4:16, 4:16], pts[4:16, 4:16], atol=1e-9)
    assert np.abs(out[0, 5:10] - pts[0, 5:10]).max() > 1e-3
    np.testing.assert_array_equal(pp.smooth(holed, 0, 0.5), holed)
    noisy = pts.copy()
    noisy[..., 2] += np.random.default_rng(0).normal(0, 0.01, noisy.shape[:2])
    assert np.std((pp.smooth(noisy, 5, 0.5) - pts)[4:-4, 4:-4, 2]) < 0.5 * 0.01
    post = {"noise_filter": True, "smoothing_iterations": 2, "smoothing_weight": 0.3}
    np.testing.assert_array_equal(
        pp.apply_postprocess(noisy, post), pp.smooth(pp.noise_filter(noisy), 2, 0.3)
    )
    np.testing.assert_array_equal(pp.apply_postprocess(noisy, {}), noisy)


# ---------------------------------------------------------------------------------------------
# Optics: the lens PSF and the static laser speckle (engine/rigs/slanted_edge/optics.py)


def test_bessel_j1_matches_scipy():
    from scipy.special import j1

    from engine.rigs.slanted_edge.optics import bessel_j1

    x = np.linspace(0.0, 50.0, 2001)
    # measured 5e-16
    assert np.max(np.abs(bessel_j1(x) - j1(x))) < 1e-13


@pytest.mark.parametrize("psf, keys", [("airy", {"f_number": 8.0}), ("airy", {"f_number": 4.0}),
                                       ("gaussian", {"sigma_um": 3.0})])  # fmt: skip
def test_lens_psf_has_its_closed_form_mtf(psf, keys):
    """The PSF's own MTF: the spatial PSF (Airy [2 J1(v)/v]² or Gaussian) sampled finely and
    Fourier transformed, against (2/π)(acos ν − ν√(1 − ν²)) or exp(−2π²σ²f²)."""
    from engine.rigs.slanted_edge.optics import airy_psf, lens_mtf

    step_um, n = 0.5, 1024
    t = (np.arange(n) - n // 2) * step_um
    r = np.hypot(*np.meshgrid(t, t))
    if psf == "airy":
        image = airy_psf(r, 690.0, keys["f_number"])
    else:
        image = np.exp(-0.5 * (r / keys["sigma_um"]) ** 2)
    otf = np.abs(np.fft.fft2(np.fft.ifftshift(image)))[0]
    otf /= otf[0]
    f = np.fft.fftfreq(n, step_um * 1e-3)
    sel = (f >= 0) & (f < 300.0)
    want = lens_mtf(f[sel], psf, wavelength_nm=690.0, **keys)
    # measured: Airy 0.004 (its 1/r³ tails beyond the 512 µm window), Gaussian 3e-16
    assert np.max(np.abs(otf[sel] - want)) < 0.01


def test_lens_applied_to_an_image_has_the_lens_mtf():
    """A sine grating across columns through apply_lens keeps its period and loses exactly the
    lens MTF at that frequency (the OTF is applied on the pixel lattice)."""
    from engine.rigs.slanted_edge.optics import apply_lens, lens_mtf

    pitch = 7.4
    cols = np.arange(512)
    for cyc_per_px in (0.1, 0.25, 0.4):
        img = np.tile(1.0 + 0.5 * np.cos(2 * math.pi * cyc_per_px * cols), (64, 1))
        out = apply_lens(img, "airy", pitch, wavelength_nm=690.0, f_number=5.6)
        mid = out[32, 128:384] - 1.0
        amp = np.sqrt(2.0 * np.mean(mid**2)) / 0.5
        want = lens_mtf(cyc_per_px / (pitch * 1e-3), "airy", wavelength_nm=690.0, f_number=5.6)
        assert amp == pytest.approx(want, abs=0.02)  # measured within 0.005 away from the ends
    assert apply_lens(img, "none", pitch) is img


def test_speckle_statistics_and_grain():
    """Fully developed speckle before pixel integration: exponential intensity (contrast 1,
    P(I > 2) = e⁻²), autocorrelation full width at half maximum 1.03 λN (Airy² of the pupil)."""
    from engine.rigs.slanted_edge.optics import speckle_pattern

    lam, n_f, pitch = 690.0, 8.0, 7.4
    fine = speckle_pattern((128, 128), pitch, lam, n_f, 1.0, np.random.default_rng(2),
                           subsamples=8, integrate=False)  # fmt: skip
    # measured 1.003 and 0.136 (1.05 M samples, ~30 k speckles: about 1 % scatter)
    assert fine.mean() == pytest.approx(1.0, rel=1e-9)
    assert fine.std() == pytest.approx(1.0, abs=0.03)
    assert np.mean(fine > 2.0) == pytest.approx(math.exp(-2.0), abs=0.01)
    a = fine - fine.mean()
    ac = np.real(np.fft.ifft2(np.abs(np.fft.fft2(a)) ** 2))[0, :40]
    ac /= ac[0]
    i = int(np.argmax(ac < 0.5))
    half = (i - 1 + (ac[i - 1] - 0.5) / (ac[i - 1] - ac[i])) * pitch / 8
    # theory: v = 1.616 at half maximum of [2 J1(v)/v]², r = 1.616 λN/π; measured 1.037 λN
    assert 2 * half / (lam * 1e-3 * n_f) == pytest.approx(2 * 1.616 / math.pi, rel=0.05)
    # integrated over 7.4 µm pixels the contrast drops, the more the smaller the grain
    contrasts = [
        speckle_pattern((200, 200), pitch, lam, f, 1.0, np.random.default_rng(3)).std()
        for f in (2.8, 5.6, 16.0)
    ]
    # measured 0.25, 0.45, 0.86
    assert contrasts[0] < contrasts[1] < contrasts[2] < 1.0
    assert 0.15 < contrasts[0] < 0.35
    # partial contrast mixes linearly
    half_c = speckle_pattern((200, 200), pitch, lam, 16.0, 0.5, np.random.default_rng(3))
    assert half_c.std() == pytest.approx(0.5 * contrasts[2], rel=1e-9)


def test_speckle_is_static_per_scan_and_seeded(monkeypatch):
    """One pattern per scan (the same for every sweep position), drawn from the scan's rng: the
    same (seed, frame) gives the same scan, another seed another pattern."""
    from engine.rigs.slanted_edge import scanner

    calls = []
    real = scanner.speckle_pattern

    def spy(*args, **kw):
        out = real(*args, **kw)
        calls.append(out)
        return out

    monkeypatch.setattr(scanner, "speckle_pattern", spy)
    rig = small_rig("physical", sweep_positions=24, speckle_contrast=0.5)
    a = scan_physical(rig, None, np.random.default_rng(5))
    b = scan_physical(rig, None, np.random.default_rng(5))
    c = scan_physical(rig, None, np.random.default_rng(6))
    assert len(calls) == 3  # once per scan, not per sweep position
    assert calls[0].shape == (rig["scanner"]["camera_height_px"], rig["scanner"]["camera_width_px"])
    np.testing.assert_array_equal(calls[0], calls[1])
    assert not np.array_equal(calls[0], calls[2])
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c, equal_nan=True)


def test_lens_lowers_the_mtf50():
    """The VI-910 preset's diffraction-limited f/5.6 lens against no lens, vertical edge (set by
    the camera): the lens must lower MTF50. The preset's laser line (σ 0.25 mm, 1.5 pixels): a
    line narrower than a pixel locks the peak to pixels, which a lens' blur partly undoes."""
    from engine.rigs.slanted_edge.mtf import analyse_scan
    from engine.rigs.slanted_edge.schema import SCANNER_PRESETS

    got = {}
    for psf in ("none", "airy"):
        rig = small_rig("physical", sweep_positions=120, laser_sigma_mm=0.25)
        lens = {k: SCANNER_PRESETS["vi910"][k] for k in ("pixel_pitch_um", "f_number")}
        rig["scanner"].update(lens_psf=psf, **lens)
        got[psf] = analyse_scan(scan_physical(rig, None, np.random.default_rng(8)))
    # measured 3.4 -> 2.1 cycles/mm (160x120 camera, 0.17 mm pixels at 600 mm); the VI-910 at
    # 0.3 of its field: 4.0 -> 2.35
    assert got["airy"].mtf50_cyc_per_mm < 0.8 * got["none"].mtf50_cyc_per_mm


# ---------------------------------------------------------------------------------------------
# Stripe-centre estimators (engine/rigs/slanted_edge/stripe.py) and the vertical edge's MTF
# against a model (engine/rigs/slanted_edge/chain_model.py); docs/slanted-edge.md


def _integrated_stripes(centres: np.ndarray, sigma_px: float, rows: int = 40) -> np.ndarray:
    """(rows, n) Gaussian stripes integrated over each pixel's area (erf), peak ~1000 DN."""
    edges = np.arange(rows + 1)[:, None] - centres[None, :]
    cdf = 0.5 * (1.0 + erf(edges / (math.sqrt(2.0) * sigma_px)))
    return np.diff(cdf, axis=0) * math.sqrt(2.0 * math.pi) * sigma_px * 1000.0


def _ripple_px(estimator: str, sigma_px: float = 1.47) -> np.ndarray:
    centres = 20.0 + np.arange(101) / 101
    dn = _integrated_stripes(centres, sigma_px)
    return stripe_rows(dn, estimator, 2.0, math.ceil(4 * sigma_px + 1.5), 65535.0) - centres


# measured largest |error| (pixels) over 101 sub-pixel positions, the VI-910's stripe width
# (σ 1.47 rows), noise off: benchmarks/stripe_ripple.py
_MAX_RIPPLE_PX = {"gaussian": 1e-4, "blais_rioux": 0.0138, "center_of_mass": 0.0185,
                  "parabolic": 0.0215}  # fmt: skip


@pytest.mark.parametrize("estimator", sorted(_MAX_RIPPLE_PX))
def test_stripe_estimator_finds_known_subpixel_positions(estimator):
    err = _ripple_px(estimator)
    assert np.all(np.isfinite(err))
    assert np.max(np.abs(err)) < 1.15 * _MAX_RIPPLE_PX[estimator] + 1e-5
    # the error is a ripple (pixel locking), not an offset: zero at the pixel centre and edge
    assert abs(np.mean(err)) < 0.2 * _MAX_RIPPLE_PX[estimator] + 1e-6


def test_stripe_estimators_ripple_ordering():
    """Measured rms ripple (pixels, σ 1.47 rows, no lens): gaussian 0.0000, blais_rioux 0.0099,
    center_of_mass 0.0109, parabolic 0.0154."""
    rms = {e: float(np.sqrt(np.mean(_ripple_px(e) ** 2))) for e in STRIPE_ESTIMATORS}
    assert rms["gaussian"] < 0.1 * rms["blais_rioux"]
    assert rms["blais_rioux"] < rms["center_of_mass"] < rms["parabolic"]
    assert set(STRIPE_ESTIMATORS) == {"center_of_mass", "gaussian", "parabolic", "blais_rioux"}


@pytest.fixture(scope="module")
def vi910_quiet():
    """The VI-910 preset at 0.3 of its field (the scenes' test size), noise and speckle off."""
    from engine.rigs.slanted_edge.stages import crop_to_roi

    rig = default_rig("slanted_edge", "t", seed=1)
    rig["scanner"].update(roi_fraction=0.3, speckle_contrast=0.0, read_noise_e=0.0,
                          full_well_e=1e7, bit_depth=16, spp=16)  # fmt: skip
    rig["target"]["face_width_mm"] = 40.0
    return crop_to_roi(rig)


def _model_mtf(rig, **kw):
    from engine.rigs.slanted_edge.chain_model import model_scan
    from engine.rigs.slanted_edge.mtf import analyse_scan

    # the middle 64 of the 144 sweep positions: 5.6 pixel phases of the 5° slant, enough
    return analyse_scan(model_scan(rig, sx=8, sy=2, positions=slice(40, 104), **kw))


def test_vertical_edge_mtf_is_sinc_lens_laser_for_a_linear_centroid(vi910_quiet, monkeypatch):
    """The chain without its nonlinearity — a centroid with no threshold over ±20 rows — has
    the linear model's MTF: pixel sinc × Airy × the laser line's aperture along the slant.
    With the scanner's 10 % threshold and ±8-row window the Airy tails are cut: the MTF rises
    above the model at low frequencies (the scene's 0.04-0.16 near 0.9 cycles/mm)."""
    from engine.rigs.slanted_edge import chain_model, stripe

    real = _model_mtf(vi910_quiet)
    orig = chain_model.detection_params
    monkeypatch.setattr(stripe, "COM_REL_THRESHOLD", 0.0)
    monkeypatch.setattr(
        chain_model, "detection_params", lambda sc, g: (orig(sc, g)[0], 20, orig(sc, g)[2])
    )
    linear = _model_mtf(vi910_quiet)
    f = linear.frequency_cyc_per_mm
    sel = f <= linear.nyquist_cyc_per_mm
    model = chain_model.linear_mtf_model(vi910_quiet, f)
    # measured: max |MTF - model| 0.018 up to Nyquist; without the laser's aperture (sinc x
    # Airy alone) 0.049
    err = np.max(np.abs(linear.mtf - model)[sel])
    sinc_airy = chain_model.linear_mtf_model(
        chain_model.model_rig(vi910_quiet, laser_sigma_mm=0.005), f
    )
    assert err < 0.025
    assert err < 0.6 * np.max(np.abs(linear.mtf - sinc_airy)[sel])
    # the threshold and window lift the MTF near 0.9 cycles/mm (measured +0.077)
    low = np.abs(real.frequency_cyc_per_mm - 0.9) < 0.15
    lift = real.mtf[low] - chain_model.linear_mtf_model(vi910_quiet, real.frequency_cyc_per_mm[low])
    assert lift.mean() > 0.04


def _mitsuba_vs_model(rig, model):
    from engine.rigs.slanted_edge.mtf import analyse_scan

    r = analyse_scan(scan_physical(rig, None, np.random.default_rng(3)))
    f = model.frequency_cyc_per_mm
    sel = f <= model.nyquist_cyc_per_mm
    got = np.interp(f, r.frequency_cyc_per_mm, r.mtf)
    nyq = np.interp(model.nyquist_cyc_per_mm, r.frequency_cyc_per_mm, r.mtf)
    return float(np.max(np.abs(got - model.mtf)[sel])), float(nyq)


def test_physical_vertical_edge_mtf_matches_the_chain_model(vi910_quiet, monkeypatch):
    """Mitsuba's scan of the vertical edge, noise off, against the analytic chain (the same
    lens, estimator and triangulation on an analytic, pixel-integrated render): equal within
    the measured tolerance up to Nyquist. Losing the pixel-area integration (a point-sampling
    pixel filter) moves the MTF at Nyquist from 0.42 to 0.79 and fails the comparison."""
    from engine.rigs.slanted_edge import scanner

    model = _model_mtf(vi910_quiet)
    nyq_model = float(np.interp(model.nyquist_cyc_per_mm, model.frequency_cyc_per_mm, model.mtf))
    err, nyq = _mitsuba_vs_model(vi910_quiet, model)
    # measured 0.037 (the model's own 8x2 sub-sampling and 64 positions: 0.02 of it)
    assert err < 0.06
    monkeypatch.setattr(scanner, "_PIXEL_FILTER", {"type": "gaussian", "stddev": 0.05})
    err_point, nyq_point = _mitsuba_vs_model(vi910_quiet, model)
    assert err_point > 0.15  # measured 0.34
    assert nyq_point > nyq_model + 0.2
