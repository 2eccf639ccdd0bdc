"""Synthetic gonio-BRDF models for the model I/O, render and Blender tests (no bpy).

Imported by ``test_gonio_brdf_model_io.py``, ``test_gonio_brdf_model_render.py`` and the Blender
subprocess of ``test_blender_gonio_brdf.py`` (with the repository root on ``sys.path``).
"""

from __future__ import annotations

import numpy as np

from engine.rigs.gonio_brdf.lafortune import LafortuneModel, normalised_phong_lobe
from engine.rigs.gonio_brdf.model_io import SvbrdfModel

D50 = np.array([0.9642, 1.0, 0.8249])  # ICC PCS white


def lambertian(kd) -> LafortuneModel:
    return LafortuneModel(kd=np.asarray(kd, float), lobes=())


def glossy(kd, rho_s: float, n: float) -> LafortuneModel:
    """kd plus one normalised Phong-like forward lobe, achromatic in D50 (ρ_s · D50 white)."""
    lobe = normalised_phong_lobe(rho_s * D50, n)
    return LafortuneModel(kd=np.asarray(kd, float), lobes=(lobe,))


def plane_mesh(half_mm: float = 50.0, z_mm: float = 0.0):
    """A square (two triangles, normal +z) and its UVs covering the whole atlas."""
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float) * half_mm
    v[:, 2] = z_mm
    f = np.array([[0, 1, 2], [0, 2, 3]], np.int64)
    uv = (v[:, :2] / half_mm + 1.0) / 2.0
    return v, f, uv


def plane_model(clusters, weights=None, px: int = 8, half_mm: float = 50.0) -> SvbrdfModel:
    """A plane with ``clusters``; ``weights`` (H, W, K) or uniform 1/K."""
    v, f, uv = plane_mesh(half_mm)
    k = len(clusters)
    if weights is None:
        weights = np.full((px, px, k), 1.0 / k, np.float32)
    return SvbrdfModel(
        clusters=list(clusters),
        vertices=v,
        faces=f,
        uv=uv,
        weights=np.asarray(weights, np.float32),
        mask=np.ones(weights.shape[:2], bool),
    )


def split_weights(px: int) -> np.ndarray:
    """Two clusters: cluster 0 on the left half of the atlas (u < 0.5), cluster 1 on the right,
    a one-texel blend in between; every texel sums to 1."""
    u = (np.arange(px) + 0.5) / px
    t1 = np.clip((u - 0.5) * px + 0.5, 0.0, 1.0)
    w = np.zeros((px, px, 2), np.float32)
    w[..., 1] = t1[None, :]
    w[..., 0] = 1.0 - w[..., 1]
    return w
