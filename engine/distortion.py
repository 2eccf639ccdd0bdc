"""Brown–Conrady lens distortion (OpenCV's ``k1, k2, p1, p2, k3``) for the pinhole camera.

On normalised image coordinates ``(x, y) = (X/Z, Y/Z)`` of a point in the camera frame
(OpenCV axes: x right, y down, z forward), with ``r² = x² + y²``::

    x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
    y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y

and the pixel is ``K · (x_d, y_d, 1)``. This is OpenCV's model (``cv2.projectPoints``,
``cv2.calibrateCamera`` with its five default coefficients), so a calibration from OpenCV
applies unchanged; only the pixel origin differs: here (as in :mod:`engine.camera`) the
centre of pixel ``(col, row)`` is at ``(col + 0.5, row + 0.5)``, in OpenCV at ``(col, row)``,
so ``K_here = K_opencv`` with ``c_x, c_y`` increased by 0.5 (:func:`k_from_opencv`).

The inverse (:func:`undistort_normalised`) has no closed form; it is the fixed-point iteration
OpenCV's ``undistortPoints`` uses, run until the residual of the forward model is below
1e-12 (about 10 iterations for the distortions of real lenses; tested to 1e-9 px).
"""

from __future__ import annotations

import numpy as np

#: names of the coefficients, in OpenCV's order
COEFFICIENTS = ("k1", "k2", "p1", "p2", "k3")


def as_coefficients(dist) -> np.ndarray:
    """The five coefficients ``(k1, k2, p1, p2, k3)`` as floats (missing trailing ones = 0)."""
    d = np.zeros(5)
    v = np.asarray(dist, float).ravel()
    if v.size > 5:
        raise ValueError(f"Brown–Conrady takes at most 5 coefficients {COEFFICIENTS}, got {v.size}")
    d[: v.size] = v
    return d


def distort_normalised(xy: np.ndarray, dist) -> np.ndarray:
    """Ideal normalised coordinates (…, 2) → distorted normalised coordinates (…, 2)."""
    k1, k2, p1, p2, k3 = as_coefficients(dist)
    p = np.asarray(xy, float)
    x, y = p[..., 0], p[..., 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def undistort_normalised(xy_d: np.ndarray, dist, max_iterations: int = 100) -> np.ndarray:
    """Distorted normalised coordinates (…, 2) → ideal ones (the inverse of
    :func:`distort_normalised`, fixed-point iteration; module doc)."""
    k1, k2, p1, p2, k3 = as_coefficients(dist)
    target = np.asarray(xy_d, float)
    xt, yt = target[..., 0], target[..., 1]
    x, y = xt.copy(), yt.copy()
    if not any((k1, k2, p1, p2, k3)):
        return target.copy()
    for _ in range(max_iterations):
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        # the forward model's residual at the current estimate (before the update)
        res = np.maximum(np.abs(x * radial + dx - xt), np.abs(y * radial + dy - yt))
        if float(np.max(res, initial=0.0)) < 1e-12:
            break
        x, y = (xt - dx) / radial, (yt - dy) / radial
    return np.stack([x, y], axis=-1)


def _to_normalised(K: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    p = np.asarray(pixels, float)
    x = (p[..., 0] - K[0, 2] - K[0, 1] * (p[..., 1] - K[1, 2]) / K[1, 1]) / K[0, 0]
    y = (p[..., 1] - K[1, 2]) / K[1, 1]
    return np.stack([x, y], axis=-1)


def _to_pixels(K: np.ndarray, xy: np.ndarray) -> np.ndarray:
    x, y = xy[..., 0], xy[..., 1]
    return np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=-1)


def distort_pixels(K: np.ndarray, dist, pixels: np.ndarray) -> np.ndarray:
    """Where an ideal (pinhole) pixel position (…, 2) lands in the distorted photograph."""
    K = np.asarray(K, float)
    return _to_pixels(K, distort_normalised(_to_normalised(K, pixels), dist))


def undistort_pixels(K: np.ndarray, dist, pixels: np.ndarray) -> np.ndarray:
    """The ideal (pinhole) pixel position (…, 2) of a position in the distorted photograph."""
    K = np.asarray(K, float)
    return _to_pixels(K, undistort_normalised(_to_normalised(K, pixels), dist))


def project(cam, dist, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (…, 3) → distorted pixel positions (…, 2) of :class:`engine.camera.
    PinholeCamera` ``cam`` with lens ``dist``, and the depth (as ``cam.project``)."""
    ideal, depth = cam.project(points)
    return distort_pixels(cam.K, dist, ideal), depth


def rays(cam, dist, pixels: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Unit world directions through positions (…, 2) of the distorted photograph (default:
    every pixel centre, (H, W, 3)); the origin is the centre of projection."""
    if pixels is None:
        cols, rows = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
        pixels = np.stack([cols, rows], axis=-1)
    return cam.rays(undistort_pixels(cam.K, dist, pixels))


def k_from_opencv(K_cv: np.ndarray) -> np.ndarray:
    """OpenCV's camera matrix (pixel centres at integers) → this module's (centres at +0.5)."""
    K = np.array(K_cv, float)
    K[0, 2] += 0.5
    K[1, 2] += 0.5
    return K


def k_to_opencv(K: np.ndarray) -> np.ndarray:
    """The inverse of :func:`k_from_opencv`."""
    K_cv = np.array(K, float)
    K_cv[0, 2] -= 0.5
    K_cv[1, 2] -= 0.5
    return K_cv
