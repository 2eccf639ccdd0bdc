"""The gonio rig's renders: object views, the chart, the colorimetric truth (Mitsuba, spectral).

A scene is the object's regions as separate meshes (smooth vertex normals; the bust's
``vertex_weight`` as a mesh attribute), each with its material's BSDF (:mod:`.materials`), a
``point`` emitter at ``view["light_mm"]`` with radiant intensity ``intensity_scale·S(λ)``
(``irregular``, S = :func:`.spectra.light_spd` of the calibration's light, ∫ S ȳ = 1;
``intensity_scale`` = ``calib["light"]["intensity_scale"]``, default 1), and the view's
pinhole camera with a ``specfilm`` whose bands are the camera's sensitivities. Integrator
``direct`` (emitter samples only): single bounce — the thesis' dark room (§3.3), no ambient
light, no inter-reflection; shadows are cast. Units: mm, so a Lambertian of reflectance ρ at
distance r facing the light reads ``intensity_scale·∫ ρ S S_c dλ/(π r²)``.

:func:`render_truth_xyz`: the same view with the CIE 1931 CMFs as bands and D50 (∫ D50 ȳ = 1)
as the light at the same ``intensity_scale``: XYZ in the model's space × the light.

:func:`chart_layout` places the 24-patch ColorChecker (BabelColor Average, 4 × 6 patches on a
dark grey board, reflectance :data:`BOARD_REFLECTANCE`) facing a camera; :func:`render_chart`
renders what that dict describes (the calibration's ``chart``).

All functions take ``variant`` (a spectral variant name or None/"auto"/"llvm"/"scalar"), set
the process-wide Mitsuba variant, and return float64 arrays (H, W, 3).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ...camera import PinholeCamera
from ...errors import BadInput
from ...sim.runtime import report
from . import materials, objects, spectra

BOARD_REFLECTANCE = 0.05
CHART_ROWS, CHART_COLS = 4, 6


def camera_from_json(d: dict) -> PinholeCamera:
    """The inverse of :meth:`PinholeCamera.to_json`."""
    return PinholeCamera(
        np.asarray(d["K"], float),
        np.asarray(d["R_world_to_camera"], float),
        np.asarray(d["position_mm"], float),
        int(d["width_px"]),
        int(d["height_px"]),
    )


def _camera(c) -> PinholeCamera:
    return c if isinstance(c, PinholeCamera) else camera_from_json(c)


def _calib_names(rig: dict, calib: dict) -> tuple[str, str, float]:
    cam = {**rig.get("camera", {}), **(calib.get("camera") or {})}
    light = {**rig.get("light", {}), **(calib.get("light") or {})}
    return (
        cam.get("sensitivities", "Nikon 5100 (NPL)"),
        light.get("spd", "hmi"),
        float(light.get("intensity_scale", 1.0)),
    )


def _mesh(mi, name: str, v: np.ndarray, f: np.ndarray, bsdf, weight=None, smooth=True):
    props = mi.Properties()
    props["bsdf"] = bsdf
    mesh = mi.Mesh(name, len(v), len(f), props, has_vertex_normals=bool(smooth))
    params = mi.traverse(mesh)
    params["vertex_positions"] = type(params["vertex_positions"])(
        np.ascontiguousarray(v, np.float32).ravel()
    )
    params["faces"] = type(params["faces"])(np.ascontiguousarray(f, np.uint32).ravel())
    if smooth:
        n = objects.vertex_normals(np.asarray(v, float), np.asarray(f))
        params["vertex_normals"] = type(params["vertex_normals"])(
            np.ascontiguousarray(n, np.float32).ravel()
        )
    params.update()
    if weight is not None:
        mesh.add_attribute(materials.WEIGHT_ATTRIBUTE, 1, np.asarray(weight, np.float32).tolist())
    return mesh


def _materials_by_region(rig: dict, names: tuple[str, ...]) -> list[dict]:
    table = {m.get("region", m.get("name")): m for m in rig.get("materials", [])}
    missing = [n for n in names if n not in table]
    if missing:
        raise BadInput(
            f"materials: no material for the object's regions {missing}; each region needs a "
            f"[[materials]] table with region = one of {list(names)}"
        )
    return [table[n] for n in names]


def _film(cam: PinholeCamera, bands: dict[str, np.ndarray]) -> dict:
    film = {
        "type": "specfilm",
        "width": int(cam.width),
        "height": int(cam.height),
        "rfilter": {"type": "box"},
    }
    for i, (name, curve) in enumerate(bands.items()):
        film[f"band_{i + 1}_{name}"] = spectra.irregular(curve)
    return film


def _render(mi, shapes: dict, cam, light_mm, intensity, bands, spp, seed) -> np.ndarray:
    sensor = cam.mitsuba_sensor(mi, spp)
    sensor["film"] = _film(cam, bands)
    scene = {
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        "sensor": sensor,
        "light": {
            "type": "point",
            "position": [float(x) for x in light_mm],
            "intensity": spectra.irregular(intensity),
        },
        **shapes,
    }
    img = mi.render(mi.load_dict(scene), seed=int(seed), spp=int(spp))
    return np.array(img, dtype=np.float64)


def object_shapes(mi, rig: dict, rig_root, obj: objects.ObjectMesh | None = None) -> dict:
    """The object's regions as Mitsuba meshes with their BSDFs (``obj`` overrides the rig's)."""
    materials.register_plugins(mi)
    mesh = (
        obj
        if obj is not None
        else objects.build_object(rig, rig_root, segments=rig.get("object", {}).get("segments"))
    )
    mats = _materials_by_region(rig, mesh.region_names)
    shapes = {}
    for r, (name, mat) in enumerate(zip(mesh.region_names, mats, strict=True)):
        d = materials.mitsuba_bsdf(mat, rig_root)
        v, f, w = mesh.region_submesh(r)
        if d["type"] == "blendbsdf" and w is None:
            raise BadInput(
                f"materials[{mat.get('name', name)!r}]: a second material needs the object's "
                "vertex weights (preset 'bust'); this object has none"
            )
        shapes[f"region_{r}"] = _mesh(mi, f"region_{r}", v, f, mi.load_dict(d), w)
    return shapes


def _view_parts(view: dict):
    return _camera(view["camera"]), np.asarray(view["light_mm"], float), int(view.get("seed", 0))


def render_view(
    rig: dict,
    calib: dict,
    view: dict,
    variant: str | None = None,
    spp: int = 16,
    progress=None,
    rig_root: Path | None = None,
    obj: objects.ObjectMesh | None = None,
) -> np.ndarray:
    """(H, W, 3) camera signal in specfilm units (∫ L S_c dλ) of one view (module doc)."""
    mi, _ = materials.spectral_mitsuba(variant)
    sens, spd, scale = _calib_names(rig, calib)
    cam, light, seed = _view_parts(view)
    s = spectra.camera_sensitivities(sens)
    bands = {"R": s[0], "G": s[1], "B": s[2]}
    report(progress, 0.0, f"rendering view {view.get('id', '')}")
    img = _render(
        mi, object_shapes(mi, rig, rig_root, obj), cam, light, scale * spectra.light_spd(spd),
        bands, spp, seed,
    )  # fmt: skip
    report(progress, 1.0, f"rendered view {view.get('id', '')}")
    return img


def render_truth_xyz(
    rig: dict,
    calib: dict,
    view: dict,
    variant: str | None = None,
    spp: int = 16,
    progress=None,
    rig_root: Path | None = None,
    obj: objects.ObjectMesh | None = None,
) -> np.ndarray:
    """(H, W, 3) XYZ (model's space × the light): CMF bands, D50 of equal ∫ S ȳ."""
    mi, _ = materials.spectral_mitsuba(variant)
    _, _, scale = _calib_names(rig, calib)
    cam, light, seed = _view_parts(view)
    c = spectra.cmfs()
    bands = {"X": c[0], "Y": c[1], "Z": c[2]}
    report(progress, 0.0, f"rendering the colorimetric truth of view {view.get('id', '')}")
    img = _render(
        mi, object_shapes(mi, rig, rig_root, obj), cam, light, scale * spectra.d50(), bands,
        spp, seed,
    )  # fmt: skip
    report(progress, 1.0, "rendered the colorimetric truth")
    return img


# ------------------------------------------------------------------------------ the chart


def chart_layout(
    rig: dict,
    camera: PinholeCamera | dict,
    light_mm,
    centre_mm=(0.0, 0.0, 0.0),
    patch_mm: float | None = None,
) -> dict:
    """Chart geometry facing ``camera``: the calibration's ``chart`` dict (JSON-able).

    Keys: ``camera`` (PinholeCamera JSON), ``light_mm``, ``centre_mm``, ``normal`` (unit,
    towards the camera), ``axis_u``/``axis_v`` (unit in-plane axes: columns grow along u,
    rows along v — the image's right and down), ``patch_mm``, ``gap_mm``,
    ``patch_corners_mm`` (24 × 4 × 3, chart order dark skin … black, row-major 4 × 6),
    ``board_corners_mm`` (4 × 3), ``patch_boxes_px`` (24 × [row0, row1, col0, col1], the
    pixels whose centres lie in the middle 60 % of each patch's projection: use
    ``img[row0:row1, col0:col1]``), ``reference_xyz_d50`` (24 × 3 on the rig's grid, white
    Y = 1), ``board_reflectance``.

    ``patch_mm`` default: ``rig["chart"]["patch_px"]`` pixels at the chart's distance (or
    a chart that fills 80 % of the image width).
    """
    cam = _camera(camera)
    c = np.asarray(centre_mm, float)
    n = cam.position - c
    dist = float(np.linalg.norm(n))
    n = n / dist
    u = cam.R[0] - (cam.R[0] @ n) * n
    u /= np.linalg.norm(u)
    v = np.cross(n, u)  # right-handed (u, v, n); v points along the image's down
    if v @ cam.R[1] < 0:
        v = -v
    if patch_mm is None:
        ppx = rig.get("chart", {}).get("patch_px")
        f = float(cam.K[0, 0])
        if ppx:
            patch_mm = float(ppx) * dist / f
        else:
            patch_mm = 0.8 * cam.width * dist / f / (CHART_COLS * 1.25 + 0.25)
    p = float(patch_mm)
    g = 0.25 * p
    w_tot = CHART_COLS * p + (CHART_COLS + 1) * g
    h_tot = CHART_ROWS * p + (CHART_ROWS + 1) * g
    corners = []
    for i in range(CHART_ROWS):
        for j in range(CHART_COLS):
            u0 = -0.5 * w_tot + g + j * (p + g)
            v0 = -0.5 * h_tot + g + i * (p + g)
            quad = [(u0, v0), (u0 + p, v0), (u0 + p, v0 + p), (u0, v0 + p)]
            corners.append([(c + a * u + b * v).tolist() for a, b in quad])
    board = [
        (c + a * u + b * v).tolist()
        for a, b in [(-w_tot / 2, -h_tot / 2), (w_tot / 2, -h_tot / 2), (w_tot / 2, h_tot / 2),
                     (-w_tot / 2, h_tot / 2)]
    ]  # fmt: skip
    boxes = []
    for quad in corners:
        q = np.asarray(quad)
        mid = q.mean(0)
        inner = mid + 0.6 * (q - mid)
        pix, _ = cam.project(inner)
        c0, c1 = pix[:, 0].min(), pix[:, 0].max()
        r0, r1 = pix[:, 1].min(), pix[:, 1].max()
        # pixel centres (k + 0.5) inside [lo, hi]
        boxes.append(
            [
                int(math.ceil(r0 - 0.5)),
                int(math.floor(r1 - 0.5)) + 1,
                int(math.ceil(c0 - 0.5)),
                int(math.floor(c1 - 0.5)) + 1,
            ]
        )
    refl = chart_reflectances()
    xyz = spectra.integrate(refl[:, None, :], spectra.d50(), spectra.cmfs())
    return {
        "camera": cam.to_json(),
        "light_mm": [float(x) for x in light_mm],
        "centre_mm": c.tolist(),
        "normal": n.tolist(),
        "axis_u": u.tolist(),
        "axis_v": v.tolist(),
        "patch_mm": p,
        "gap_mm": g,
        "patch_corners_mm": corners,
        "board_corners_mm": board,
        "patch_boxes_px": boxes,
        "reference_xyz_d50": xyz.tolist(),
        "board_reflectance": BOARD_REFLECTANCE,
    }


def chart_reflectances() -> np.ndarray:
    """(24, 71) BabelColor Average reflectances on the grid, chart order."""
    from .colour_chart import patch_names

    return np.stack([spectra.reflectance(f"colourchecker:{n}") for n in patch_names()])


def _quad_mesh(mi, name: str, quad: np.ndarray, bsdf) -> Any:
    return _mesh(mi, name, np.asarray(quad), np.array([[0, 1, 2], [0, 2, 3]]), bsdf, smooth=False)


def render_chart(
    rig: dict,
    calib: dict,
    variant: str | None = None,
    spp: int = 16,
    progress=None,
    seed: int = 0,
) -> np.ndarray:
    """(H, W, 3) camera signal of the chart described by ``calib["chart"]`` (chart_layout)."""
    mi, _ = materials.spectral_mitsuba(variant)
    chart = calib["chart"]
    sens, spd, scale = _calib_names(rig, calib)
    cam = _camera(chart["camera"])
    n = np.asarray(chart["normal"], float)
    shapes = {}
    board = np.asarray(chart["board_corners_mm"], float) - 0.02 * float(chart["patch_mm"]) * n
    quads = [np.asarray(q, float) for q in chart["patch_corners_mm"]]

    def oriented(q):  # counter-clockwise seen from the normal's side
        if np.cross(q[1] - q[0], q[2] - q[0]) @ n < 0:
            return q[::-1].copy()
        return q

    grey = mi.load_dict(
        {"type": "diffuse", "reflectance": spectra.irregular(np.full(71, BOARD_REFLECTANCE))}
    )
    shapes["board"] = _quad_mesh(mi, "board", oriented(board), grey)
    for k, (q, r) in enumerate(zip(quads, chart_reflectances(), strict=True)):
        bsdf = mi.load_dict({"type": "diffuse", "reflectance": spectra.irregular(r)})
        shapes[f"patch_{k:02d}"] = _quad_mesh(mi, f"patch_{k:02d}", oriented(q), bsdf)
    s = spectra.camera_sensitivities(sens)
    report(progress, 0.0, "rendering the chart")
    img = _render(
        mi, shapes, cam, chart["light_mm"], scale * spectra.light_spd(spd),
        {"R": s[0], "G": s[1], "B": s[2]}, spp, seed,
    )  # fmt: skip
    report(progress, 1.0, "rendered the chart")
    return img


def plane_object(size_mm: float, region: str = "plane") -> objects.ObjectMesh:
    """A square in z = 0 facing +z (tests and known-answer scenes)."""
    h = 0.5 * float(size_mm)
    v = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], float)
    return objects.ObjectMesh(v, np.array([[0, 1, 2], [0, 2, 3]]), np.zeros(2, int), (region,))
