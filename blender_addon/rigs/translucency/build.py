"""A translucency model folder (hierarchical BSSRDF, thesis §7.8) as Blender data.

:func:`import_translucency` builds, in the collection "Acquisition Lab":

- a mesh object "AcqLab Translucency <name>" from the model's atlas mesh (``atlas_vertices``,
  ``atlas_faces``; mm → m), smooth shaded, with the UV map **"Atlas"** (``atlas_uv``);
- a float image "AcqLab Radiosity <name>" (atlas_px², 32-bit float, colour space
  **Non-Color**: Blender applies no transform, the values are used as scene-linear RGB):
  L₀ = B/π in W m⁻² sr⁻¹ per texel, B the model's radiosity for the scene's current lights
  (``relight.relight``), channel 635 nm → R, 532 nm → G, 476 nm → B of the scene-linear space
  (see docs/translucency-blender.md); packed into the .blend;
- the node group **"Hierarchical BSSRDF"** (inputs Radiance, IOR, Specular, Roughness; output
  Shader): Emission(colour = Radiance, strength = Schlick F_t(IOR, N·V)) — exactly
  ``relight.radiance`` — plus a Principled BSDF with black base colour (its dielectric
  specular layer only, Specular IOR Level = 0.5 · Specular);
- the material "AcqLab Translucency <name>" (Image Texture on "Atlas" → group → output),
  assigned to the object, and the alternative material "AcqLab Translucency <name> (Principled
  SSS)": a Principled BSDF with random-walk subsurface fitted to the model's R_d
  (:mod:`engine.rigs.translucency.blender_sss`), kept with a fake user; :func:`set_output`
  swaps them.

The object remembers its model in custom properties (``acqlab_model_dir``,
``acqlab_radiosity_image``, ``acqlab_materials``, ``acqlab_sss_fit``). Relighting happens in the
object's local frame (the model's mm frame): lights are transformed by the inverse of the
object's world matrix, so the object can be moved and rotated (scale is not physical: the
model's size is fixed).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import bpy
import numpy as np

from ....engine.rigs.translucency import blender_sss
from ....engine.rigs.translucency.model_io import read_translucency_model
from ....engine.rigs.translucency.relight import DirectionalLight, PointLight
from ...lab_objects import lab_collection

GROUP_NAME = "Hierarchical BSSRDF"
UV_NAME = "Atlas"
MM_PER_M = 1000.0
OUTPUTS = ("MODEL", "PRINCIPLED_SSS")

_MODELS: dict[str, object] = {}  # model folder → HierarchicalBSSRDF (read once per session)
_FILL: dict[str, np.ndarray] = {}


def load_model(model_dir):
    key = str(Path(model_dir).resolve())
    if key not in _MODELS:
        _MODELS[key] = read_translucency_model(key)
        _FILL[key] = blender_sss.fill_index(_MODELS[key])
    return _MODELS[key]


def _input(node, *names):
    for n in names:
        if n in node.inputs:
            return node.inputs[n]
    return None


def _set(node, names, value):
    sock = _input(node, *((names,) if isinstance(names, str) else names))
    if sock is not None:
        sock.default_value = value


def _mesh_object(prep, name):
    at = prep.atlas
    mesh = bpy.data.meshes.new(name)
    v = np.asarray(at.vertices, float) / MM_PER_M
    f = np.asarray(at.faces, np.int64)
    mesh.vertices.add(len(v))
    mesh.vertices.foreach_set("co", v.astype(np.float32).ravel())
    mesh.loops.add(f.size)
    mesh.loops.foreach_set("vertex_index", f.astype(np.int32).ravel())
    mesh.polygons.add(len(f))
    mesh.polygons.foreach_set("loop_start", np.arange(0, f.size, 3, dtype=np.int32))
    if bpy.app.version < (4, 0, 0):
        mesh.polygons.foreach_set("loop_total", np.full(len(f), 3, np.int32))
    mesh.update()
    uv = mesh.uv_layers.new(name=UV_NAME)
    uv.data.foreach_set("uv", np.asarray(at.uv, np.float32)[f.ravel()].ravel())
    mesh.polygons.foreach_set("use_smooth", np.ones(len(f), bool))
    mesh.validate()
    mesh.update()
    return bpy.data.objects.new(name, mesh)


def build_group() -> bpy.types.NodeTree:
    """The node group "Hierarchical BSSRDF" (see the module docstring)."""
    ng = bpy.data.node_groups.new(GROUP_NAME, "ShaderNodeTree")
    iface = ng.interface
    iface.new_socket("Shader", in_out="OUTPUT", socket_type="NodeSocketShader")
    s = iface.new_socket("Radiance", in_out="INPUT", socket_type="NodeSocketColor")
    s.default_value = (0.0, 0.0, 0.0, 1.0)
    for label, val, lo, hi in (
        ("IOR", 1.3, 1.0, 4.0),
        ("Specular", 1.0, 0.0, 1.0),
        ("Roughness", 0.3, 0.0, 1.0),
    ):
        s = iface.new_socket(label, in_out="INPUT", socket_type="NodeSocketFloat")
        s.default_value, s.min_value, s.max_value = val, lo, hi
    nodes, links = ng.nodes, ng.links
    gin, gout = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    gin.location, gout.location = (-1000, 0), (600, 0)

    def math_node(op, a, b, loc, c=None):
        n = nodes.new("ShaderNodeMath")
        n.operation, n.location = op, loc
        for i, x in enumerate((a, b, c)):
            if x is None:
                continue
            if isinstance(x, float):
                n.inputs[i].default_value = x
            else:
                links.new(x, n.inputs[i])
        return n.outputs[0]

    # R0 = ((η − 1)/(η + 1))²; F_t = 1 − (R0 + (1 − R0)(1 − cos)^5), cos = N·V
    ior = gin.outputs["IOR"]
    r0 = math_node(
        "POWER",
        math_node(
            "DIVIDE",
            math_node("SUBTRACT", ior, 1.0, (-800, 300)),
            math_node("ADD", ior, 1.0, (-800, 150)),
            (-600, 250),
        ),
        2.0,
        (-400, 250),
    )
    lw = nodes.new("ShaderNodeLayerWeight")  # Facing (blend 0.5) = 1 − |N·I|
    lw.location = (-800, -100)
    _set(lw, "Blend", 0.5)
    p5 = math_node("POWER", lw.outputs["Facing"], 5.0, (-600, -100))
    one_m_r0 = math_node("SUBTRACT", 1.0, r0, (-400, 100))
    fr = math_node("MULTIPLY_ADD", p5, one_m_r0, (-200, 0), r0)
    ft = math_node("SUBTRACT", 1.0, fr, (0, 0))
    em = nodes.new("ShaderNodeEmission")
    em.location = (200, 100)
    links.new(gin.outputs["Radiance"], em.inputs["Color"])
    links.new(ft, em.inputs["Strength"])
    spec = nodes.new("ShaderNodeBsdfPrincipled")
    spec.location = (100, -300)
    spec.distribution = "GGX"
    _set(spec, "Base Color", (0.0, 0.0, 0.0, 1.0))
    _set(spec, "Metallic", 0.0)
    for names in (("Subsurface Weight", "Subsurface"), ("Coat Weight", "Clearcoat"),
                  ("Sheen Weight", "Sheen"), ("Transmission Weight", "Transmission")):  # fmt: skip
        _set(spec, names, 0.0)
    links.new(gin.outputs["Roughness"], spec.inputs["Roughness"])
    links.new(ior, spec.inputs["IOR"])
    level = math_node("MULTIPLY", gin.outputs["Specular"], 0.5, (-100, -500))
    links.new(level, _input(spec, "Specular IOR Level", "Specular"))
    add = nodes.new("ShaderNodeAddShader")
    add.location = (400, 0)
    links.new(em.outputs[0], add.inputs[0])
    links.new(spec.outputs[0], add.inputs[1])
    links.new(add.outputs[0], gout.inputs["Shader"])
    return ng


def _new_material(name):
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    mat.node_tree.nodes.clear()
    return mat


def model_material(name, ng, image, eta, roughness=0.3) -> bpy.types.Material:
    mat = _new_material(f"AcqLab Translucency {name}")
    nt = mat.node_tree
    uvmap = nt.nodes.new("ShaderNodeUVMap")
    uvmap.uv_map, uvmap.location = UV_NAME, (-700, 0)
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image, tex.interpolation, tex.extension = image, "Linear", "EXTEND"
    tex.location = (-450, 0)
    grp = nt.nodes.new("ShaderNodeGroup")
    grp.node_tree, grp.location = ng, (-100, 0)
    grp.inputs["IOR"].default_value = eta
    grp.inputs["Roughness"].default_value = roughness
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    out.location = (200, 0)
    nt.links.new(uvmap.outputs["UV"], tex.inputs["Vector"])
    nt.links.new(tex.outputs["Color"], grp.inputs["Radiance"])
    nt.links.new(grp.outputs["Shader"], out.inputs["Surface"])
    return mat


def sss_material(name, fit: blender_sss.SSSFit, roughness=0.3) -> bpy.types.Material:
    """Principled BSDF, random-walk subsurface (Cycles RANDOM_WALK), the fitted colour and
    radius; Subsurface Scale 0.001 so the radius reads in mm."""
    mat = _new_material(f"AcqLab Translucency {name} (Principled SSS)")
    nt = mat.node_tree
    p = nt.nodes.new("ShaderNodeBsdfPrincipled")
    p.subsurface_method = "RANDOM_WALK"
    _set(p, "Base Color", (*fit.base_color, 1.0))
    _set(p, ("Subsurface Weight", "Subsurface"), 1.0)
    _set(p, "Subsurface Radius", fit.radius_mm)
    _set(p, "Subsurface Scale", 0.001)
    _set(p, "Subsurface IOR", fit.ior)
    _set(p, "Subsurface Anisotropy", 0.0)
    _set(p, "IOR", fit.ior)
    _set(p, "Roughness", roughness)
    _set(p, "Metallic", 0.0)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    out.location = (400, 0)
    nt.links.new(p.outputs[0], out.inputs["Surface"])
    mat.use_fake_user = True
    return mat


# ---------------------------------------------------------------------------------------------
# lights → engine


def scene_lights(scene, obj) -> tuple[list, list[str]]:
    """The scene's visible point, sun and spot lights in ``obj``'s local frame (mm, W):
    Cycles' conventions — point/spot of power P W: intensity P/(4π) W/sr × colour; sun of
    strength S W/m²: irradiance S × colour (10⁻⁶ W/mm²); ``2^exposure`` where lights have it.
    Returns (lights, notes): area lights and the spot cone blend shape beyond smoothstep, light
    radius (soft shadows) and shadows in general are not modelled (notes say which)."""
    inv = obj.matrix_world.inverted()
    rot_inv = inv.to_3x3()
    lights, notes = [], []
    for lo in scene.objects:
        if lo.type != "LIGHT" or lo.hide_render:
            continue
        ld = lo.data
        gain = 2.0 ** float(getattr(ld, "exposure", 0.0))
        colour = np.asarray(ld.color, float)[:3] * gain
        if ld.type in ("POINT", "SPOT"):
            pos = np.asarray(inv @ lo.matrix_world.translation, float) * MM_PER_M
            intensity = tuple(colour * ld.energy / (4.0 * math.pi))
            if getattr(ld, "shadow_soft_size", 0.0) > 0:
                notes.append(f"{lo.name}: radius {ld.shadow_soft_size:g} m taken as 0")
            if ld.type == "POINT":
                lights.append(PointLight(tuple(pos), intensity))
            else:
                axis = rot_inv @ (lo.matrix_world.to_3x3() @ _vec((0.0, 0.0, -1.0)))
                lights.append(
                    blender_sss.SpotLight(
                        tuple(pos), intensity, tuple(np.asarray(axis.normalized(), float)),
                        math.cos(ld.spot_size / 2.0), float(ld.spot_blend),
                    )
                )  # fmt: skip
        elif ld.type == "SUN":
            d = rot_inv @ (lo.matrix_world.to_3x3() @ _vec((0.0, 0.0, 1.0)))  # towards the sun
            irr = tuple(colour * ld.energy / MM_PER_M**2)
            lights.append(DirectionalLight(tuple(np.asarray(d.normalized(), float)), irr))
        else:
            notes.append(f"{lo.name}: {ld.type.lower()} light not supported, skipped")
    return lights, notes


def _vec(t):
    from mathutils import Vector

    return Vector(t)


def write_radiance(image, model, radiosity_texel, fill=None) -> None:
    px = blender_sss.radiance_image(model, radiosity_texel, fill)
    image.pixels.foreach_set(px.ravel())
    image.update()
    try:
        image.pack()
    except RuntimeError:  # packing is for saving only; an unpacked image still renders
        pass


def relight_object(obj, scene) -> dict:
    """Relight ``obj`` (an imported translucency object) for ``scene``'s lights and write its
    radiance image; returns {"lights", "notes", "seconds"}."""
    import time

    t0 = time.perf_counter()
    model = load_model(obj["acqlab_model_dir"])
    lights, notes = scene_lights(scene, obj)
    rad = blender_sss.relight_lights(model, lights)
    image = bpy.data.images[obj["acqlab_radiosity_image"]]
    write_radiance(image, model, rad.texel, _FILL[str(Path(obj["acqlab_model_dir"]).resolve())])
    return {"lights": len(lights), "notes": notes, "seconds": time.perf_counter() - t0}


def translucency_objects(scene) -> list:
    return [o for o in scene.objects if o.get("acqlab_radiosity_image") and o.type == "MESH"]


def set_output(obj, output: str) -> None:
    """Material slot 0: "MODEL" (the hierarchical BSSRDF) or "PRINCIPLED_SSS"."""
    if output not in OUTPUTS:
        raise ValueError(f"output {output!r}: expected one of {OUTPUTS}")
    names = json.loads(obj["acqlab_materials"])
    obj.data.materials[0] = bpy.data.materials[names[output]]
    obj["acqlab_output"] = output


def import_translucency(model_dir, context, name: str | None = None) -> bpy.types.Object:
    """Import a translucency model folder (BadInput for a broken one), relit for the scene's
    current lights; the new object."""
    model_dir = Path(model_dir).resolve()
    model = load_model(model_dir)
    name = name or model_dir.name
    obj = _mesh_object(model.prep, f"AcqLab Translucency {name}")
    n = model.prep.atlas_px
    image = bpy.data.images.new(f"AcqLab Radiosity {name}", n, n, alpha=True, float_buffer=True)
    image.colorspace_settings.name = "Non-Color"
    ng = build_group()
    mat = model_material(name, ng, image, model.eta)
    fit, _prof = blender_sss.fit_model(model)
    alt = sss_material(name, fit)
    obj.data.materials.append(mat)
    obj["acqlab_model_dir"] = str(model_dir)
    obj["acqlab_radiosity_image"] = image.name
    obj["acqlab_group"] = ng.name
    obj["acqlab_materials"] = json.dumps({"MODEL": mat.name, "PRINCIPLED_SSS": alt.name})
    obj["acqlab_sss_fit"] = json.dumps(fit.to_json())
    obj["acqlab_output"] = "MODEL"
    lab_collection(context.scene).objects.link(obj)
    context.view_layer.update()  # world matrices of objects made since the last evaluation
    relight_object(obj, context.scene)
    return obj
