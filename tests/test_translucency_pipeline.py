"""The translucency foundation end to end on a small homogeneous sphere (issue 10, not yet a rig).

Path-traced impulse responses at the laser spots (transport) → laser images in 8 views
(capture.render_laser_images) → spot finding and resampling back to vertices and texels →
the measured hierarchical model (measured.build_from_responses) → relit under a back light the
capture never used, against the path-traced truth of that light (two independent runs: their
difference is the truth's own noise) and against the dipole of the true medium.

What this checks is that the parts compose, in the units each one documents, and that the
measured model is as good as the dipole of the true medium on this homogeneous sphere (its best
case). Measured (80 spots × 3000 paths, 642 vertices, skin1, 8 views of 128 px): relit power
1.004 / 1.011 / 1.012 of the truth per channel, per-vertex relit_rel_rms 0.153 against a truth
noise of 0.024, the dipole of the true medium 0.146. Before the spot profiles and the residual
interpolation (measured.py) it was 0.29; the thesis' m(d) local term alone (``local =
"two_exponential"``) still gives 0.29. The bounds: power within 5 % (measured ≤ 1.2 %), per
vertex below 0.2 and within 0.05 of the dipole (a regression to the old interpolation
exceeds both).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from engine.rigs.translucency import (
    capture,
    dipole,
    measured,
    mesh_prep,
    relight,
    synthetic,
    transport,
)
from engine.rigs.translucency.media import jensen_medium


def _rel_rms(a, b) -> float:
    return float(np.sqrt(((a - b) ** 2).sum() / (b**2).sum()))


def test_capture_to_relit_model_against_the_path_traced_truth():
    v, f = mesh_prep.icosphere(15.0, 3)
    prep = mesh_prep.prepare_mesh(v, f, target_vertices=len(v))
    V, F = prep.vertices, prep.faces
    med = jensen_medium("skin1")
    geo = capture.geometry(V, F)
    mesh = transport.prepare_mesh(SimpleNamespace(vertices=V, faces=F))
    spots = capture.laser_spots(geo, None, 6.0, 4, {"position_mm": [0.0, -200.0, 0.0]}, 1)
    cams = capture.camera_views(8, 150.0, 128, 128, 18.0, 2)
    r0 = ((med.eta - 1) / (med.eta + 1)) ** 2
    responses, patches = {}, {}
    n, h = prep.atlas_px, 3
    for k, s in enumerate(spots):
        b = transport.impulse_response(mesh, med, s["point_mm"], s["direction"], 3000, 100 + k)
        imgs = capture.render_laser_images(
            geo, None, b, cams, None, [1.0], np.random.default_rng(k), eta=med.eta
        )
        spot = capture.find_spot(imgs, cams, geo, None)
        p = np.asarray(s["point_mm"], float)
        cos = abs(float(np.asarray(s["direction"]) @ (p / np.linalg.norm(p))))
        t = 1 - (r0 + (1 - r0) * (1 - cos) ** 5)  # Schlick: the power that entered
        kv = int(spot["nearest_vertex"])
        responses[kv] = (
            capture.resample_to_vertices(imgs, cams, geo, None, med.eta, "schlick", 0.2) / t
        )
        sp = capture.spot_patch(imgs, cams, prep, spot, half=h, eta=med.eta, capture_geometry=geo)
        rc, cc = sp["texel"]
        ids, vals = [], []
        for i in range(-h, h + 1):
            for j in range(-h, h + 1):
                r, c = rc + i, cc + j
                val = sp["values"][i + h, j + h]
                if 0 <= r < n and 0 <= c < n and prep.ext_index_image[r, c] >= 0:
                    if np.all(np.isfinite(val)):
                        ids.append(int(prep.ext_index_image[r, c]))
                        vals.append(val / t)
        if ids:
            patches[kv] = (np.asarray(spot["point_mm"], float), np.asarray(ids), np.asarray(vals))
    model = measured.build_from_responses(prep, responses, patches, eta=med.eta)
    light = relight.DirectionalLight((-1.0, 0.0, 0.2), (1e-3, 1e-3, 1e-3))
    relit = relight.relight(model, [light]).vertex
    ld = np.asarray(light.direction) / np.linalg.norm(light.direction)
    normal = V / np.linalg.norm(V, axis=1, keepdims=True)
    e = np.clip(normal @ ld, 0, None)[:, None] * np.asarray(light.irradiance)[None]
    ta = transport.response_to_irradiance(mesh, med, e, 200_000, 7, direction=-ld)
    tb = transport.response_to_irradiance(mesh, med, e, 200_000, 8, direction=-ld)
    truth = 0.5 * (ta + tb)
    noise = 0.5 * _rel_rms(ta, tb)
    rd = lambda r: dipole.dipole_Rd(  # noqa: E731
        np.asarray(r)[..., None], np.asarray(med.sigma_s_prime_per_mm),
        np.asarray(med.sigma_a_per_mm), med.eta,
    )  # fmt: skip
    dip = relight.relight(synthetic.synthetic_model(prep, rd, eta=med.eta), [light]).vertex
    ratio = relit.sum(axis=0) / truth.sum(axis=0)
    err, err_dip = _rel_rms(relit, truth), _rel_rms(dip, truth)
    print(
        f"{len(responses)} spots, power ratio {ratio}, relit_rel_rms {err:.3f}, dipole {err_dip:.3f}, noise {noise:.3f}"
    )
    assert len(responses) > 40 and noise < 0.05
    assert np.all(np.abs(ratio - 1) < 0.05), ratio  # measured within 1.2 %
    assert err < 0.2 and err < err_dip + 0.05, (err, err_dip)
