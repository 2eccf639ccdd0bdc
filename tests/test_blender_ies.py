"""Blender's IES light keeps the project's C-plane convention (build_light.build_ies_tree).

An asymmetric IES file (brighter towards C = 0 and C = 90) lights a white plane 1 m below a
point light in Cycles (CPU, 48², bpy as a module, in a subprocess); the render is compared with
the engine's own irradiance ``I(ω) cos θ / r²`` of the same file, and with its mirror images.
Cycles alone reads C as ``atan2(x, y) + π`` in the light's frame (C = 0 at −Y, counting
clockwise seen from above): a mirror of LM-63's counter-clockwise C, which no rotation undoes.
``build_ies_tree`` therefore feeds the IES node the light-local direction with X and Y swapped;
this test fails without that swap (the render then matches the mirror about X = Y).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

from engine.rigs.light_source import ies as IES

pytest.importorskip("bpy")

FILE = ROOT / "tests" / "data" / "ies" / "asymmetric_2019_absolute_utf8.ies"
N = 48
HALF_M = 1.5
FLIPS = ("none", "mirror X", "mirror Y", "rotate 180", "mirror X = -Y", "mirror X = Y")
FLIPS += (
    "rotate +90",
    "rotate -90",
)  # the plane seen by the orthographic camera: ±1.5 m around the light's foot

SCRIPT = r"""
import json, sys
from pathlib import Path
import bpy
import importlib.util
root = Path(sys.argv[1])  # the repository is the extension's package (its __init__.py)
spec = importlib.util.spec_from_file_location(
    "acqlab_pkg", root / "__init__.py", submodule_search_locations=[str(root)]
)
pkg = importlib.util.module_from_spec(spec)
sys.modules["acqlab_pkg"] = pkg
spec.loader.exec_module(pkg)
from acqlab_pkg.blender_addon.rigs.light_source.build_light import build_ies_tree
import numpy as np, OpenEXR

ies_file, out, n, half = Path(sys.argv[2]), Path(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])
scene = bpy.context.scene
for obj in list(scene.objects):
    bpy.data.objects.remove(obj)
scene.render.engine = "CYCLES"
cy = scene.cycles
cy.device, cy.samples, cy.use_adaptive_sampling, cy.use_denoising = "CPU", 16, False, False
cy.filter_width, cy.max_bounces, cy.seed = 0.01, 0, 1
scene.render.resolution_x = scene.render.resolution_y = n
scene.render.resolution_percentage = 100
scene.view_settings.view_transform = "Standard"
scene.render.image_settings.file_format = "OPEN_EXR"
scene.render.image_settings.color_depth = "32"
bpy.ops.mesh.primitive_plane_add(size=2 * half, location=(0, 0, 0))
mat = bpy.data.materials.new("white")
mat.use_nodes = True
mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (1, 1, 1, 1)
mat.node_tree.nodes["Principled BSDF"].inputs["Roughness"].default_value = 1.0
mat.node_tree.nodes["Principled BSDF"].inputs["Specular IOR Level"].default_value = 0.0
bpy.context.object.data.materials.append(mat)
cam = bpy.data.cameras.new("cam")
cam.type, cam.ortho_scale = "ORTHO", 2 * half
co = bpy.data.objects.new("cam", cam)
co.location = (0, 0, 3)  # looking down -Z: image right = +X, image up = +Y
scene.collection.objects.link(co)
scene.camera = co
# the light as build_light places the far-field light: unrotated in the empty's frame, whose
# axes are the light-field frame turned by 180 deg about y (X = -x, Y = y, Z = -z)
light = bpy.data.lights.new("ies", "POINT")
light.energy, light.shadow_soft_size = 1000.0, 0.0
build_ies_tree(light, ies_file)
lo = bpy.data.objects.new("ies", light)
lo.location = (0, 0, 1)
scene.collection.objects.link(lo)
scene.render.filepath = str(out)
bpy.ops.render.render(write_still=True)
with OpenEXR.File(str(out)) as f:
    ch = f.channels()
    px = np.asarray(ch["RGBA"].pixels if "RGBA" in ch else ch["RGB"].pixels, np.float64)
np.save(str(out) + ".npy", px[..., :3].mean(axis=-1))
"""


def _expected(flip: str) -> np.ndarray:
    """The engine's E on the plane (rows from +Y down, columns from −X), or a mirror of it."""
    d = IES.read_ies(FILE)
    c = (np.arange(N) + 0.5) / N * 2 * HALF_M - HALF_M
    wx, wy = np.meshgrid(c, -c)  # world X right, world Y up (row 0 = top)
    # world → light-field frame (x = −X, y = Y, z = −Z), light 1 m above the plane
    v = np.stack([-wx, wy, np.ones_like(wx)], axis=-1)
    r2 = np.sum(v * v, axis=-1)
    e = d.intensity(v) / r2 / np.sqrt(r2)
    return {
        "none": e,
        "mirror X": e[:, ::-1],
        "mirror Y": e[::-1, :],
        "rotate 180": e[::-1, ::-1],
        "mirror X = -Y": e.T,
        "mirror X = Y": e[::-1, ::-1].T,
        "rotate +90": e.T[::-1, :],
        "rotate -90": e.T[:, ::-1],
    }[flip]


def test_cycles_renders_the_ies_light_with_the_project_c_planes(tmp_path):
    script = tmp_path / "render_ies.py"
    script.write_text(SCRIPT)
    out = tmp_path / "ies.exr"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "bl"), PYTHONPATH=str(ROOT))
    r = subprocess.run(
        [sys.executable, str(script), str(ROOT), str(FILE), str(out), str(N), str(HALF_M)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    img = np.load(str(out) + ".npy")
    img = img / img.sum()
    errs = {}
    for flip in FLIPS:
        e = _expected(flip)
        e = e / e.sum()
        errs[flip] = float(np.sqrt(np.mean((img - e) ** 2)) / np.sqrt(np.mean(e**2)))
    print("relative rms against the engine and its mirrors:", json.dumps(errs))
    # measured 0.56 % with bpy 5.0.1 and 2.4 % with bpy 4.2.0 (Cycles' cubic interpolation of
    # the table against our bilinear one, and 16 spp); the nearest other symmetry of the square
    # is 9.5 % off (the mirror about X = Y, which is what Cycles renders without the swap), the
    # rest 20-39 %: 3 % keeps both versions and still fails every wrong orientation
    assert errs["none"] < 0.03, errs
    assert min(v for k, v in errs.items() if k != "none") > 4 * errs["none"], errs
    # the bright side where the project's convention puts it: C = 0 (+x) is world −X
    cols = img.sum(axis=0)
    assert cols[: N // 2].sum() > 1.2 * cols[N // 2 :].sum()
