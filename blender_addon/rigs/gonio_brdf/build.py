"""A gonio-BRDF model folder as Blender data: the atlas mesh, the weight images and a material.

:func:`import_svbrdf` (the function an "Import BRDF model" operator calls) builds, in the
collection "Acquisition Lab":

- a mesh object from ``atlas_vertices``/``atlas_faces`` (mm → m), shaded with the model's
  corner normals as custom split normals when it has them, else flat with the geometric
  normal — as ``model_render.py`` shades —, UV map "Atlas" from ``atlas_uv``;
- one image per ``weights_{g}.exr`` (loaded from the folder, Non-Color, alpha channel-packed,
  Linear, EXTEND), looked up at the UV map "Atlas";
- the node group **"Lafortune BRDF (fitted)"** (one per import; Blender adds ".001" to repeats)
  with the group inputs, per cluster j, "Cluster j Base Color", "Cluster j
  Roughness", "Cluster j IOR" (the fitted Principled parameters, in scene-linear RGB) — and the
  cluster's Lafortune table as custom properties on the group (``acqlab_clusters``: a JSON
  list of ``{"kd", "lobes": [{"cx", "cy", "cz", "n"}]}`` in XYZ; ``acqlab_fit``: the
  Principled fit per cluster with its residual; ``acqlab_colour``: the colour matrix and its
  source). Inside: Image Texture per EXR → Separate Color → weights t_j; per cluster a
  Principled BSDF (GGX, everything but base/specular at 0); the cluster shaders mixed by the
  normalised weights t_j / Σ t (cascaded Mix Shaders), then scaled by min(Σ t, 1);
- a material "AcqLab BRDF <name>" with the group → Material Output, assigned to the object.

The approximation is the least-squares fit of :mod:`engine.rigs.gonio_brdf.blender_approx`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import bpy
import numpy as np

from ....engine.rigs.gonio_brdf import blender_approx
from ....engine.rigs.gonio_brdf.model_io import read_svbrdf_model, weight_file_names
from ...lab_objects import lab_collection

GROUP_NAME = "Lafortune BRDF (fitted)"
MM_PER_M = 1000.0


def ocio_config_path() -> Path | None:
    """The OCIO config Blender uses: ``$OCIO`` if set, else the bundled one."""
    env = os.environ.get("OCIO")
    if env and Path(env).is_file():
        return Path(env)
    p = Path(bpy.utils.resource_path("LOCAL")) / "datafiles" / "colormanagement" / "config.ocio"
    return p if p.is_file() else None


def _input(node, *names):
    """The first of ``names`` that the node has (Principled input names changed in 4.0)."""
    for n in names:
        if n in node.inputs:
            return node.inputs[n]
    return None


def _set(node, names, value):
    sock = _input(node, *((names,) if isinstance(names, str) else names))
    if sock is not None:
        sock.default_value = value


def _principled(nodes, loc):
    p = nodes.new("ShaderNodeBsdfPrincipled")
    p.location = loc
    p.distribution = "GGX"  # single scattering, as blender_approx models it
    _set(p, "Metallic", 0.0)
    _set(p, ("Specular IOR Level", "Specular"), 0.5)
    tint = _input(p, "Specular Tint")
    if tint is not None and hasattr(tint.default_value, "__len__"):  # 4.x: a colour
        tint.default_value = (1.0, 1.0, 1.0, 1.0)
    elif tint is not None:  # 3.x: a float
        tint.default_value = 0.0
    for names in (
        ("Transmission Weight", "Transmission"),
        ("Coat Weight", "Clearcoat"),
        ("Sheen Weight", "Sheen"),
        ("Subsurface Weight", "Subsurface"),
        ("Emission Strength",),
        ("Anisotropic",),
        ("Diffuse Roughness",),
    ):
        _set(p, names, 0.0)
    return p


def _mesh_object(model, name):
    mesh = bpy.data.meshes.new(name)
    v = model.vertices / MM_PER_M
    f = model.faces
    mesh.vertices.add(len(v))
    mesh.vertices.foreach_set("co", v.astype(np.float32).ravel())
    mesh.loops.add(f.size)
    mesh.loops.foreach_set("vertex_index", f.astype(np.int32).ravel())
    mesh.polygons.add(len(f))
    mesh.polygons.foreach_set("loop_start", np.arange(0, f.size, 3, dtype=np.int32))
    if hasattr(mesh.polygons[0], "loop_total") and bpy.app.version < (4, 0, 0):
        mesh.polygons.foreach_set("loop_total", np.full(len(f), 3, np.int32))
    mesh.update()
    uv_layer = mesh.uv_layers.new(name="Atlas")
    uv = model.uv[f.ravel()].astype(np.float32)
    uv_layer.data.foreach_set("uv", uv.ravel())
    smooth = model.normals is not None
    mesh.polygons.foreach_set("use_smooth", np.full(len(f), smooth, bool))
    mesh.validate()
    mesh.update()
    if smooth:
        # the capture's shading normals (the model's corner normals, what render_model
        # shades with) as custom split normals, one per face corner = loop
        if hasattr(mesh, "use_auto_smooth"):  # Blender < 4.1 needs it for custom normals
            mesh.use_auto_smooth = True
        mesh.normals_split_custom_set(
            [tuple(n) for n in np.asarray(model.normals, np.float32).reshape(-1, 3)]
        )
        mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    return obj


def _cluster_sockets(iface, j: int, fit: dict, rgb_matrix) -> None:
    """The group inputs of cluster ``j``: Base Color, Roughness and IOR (Principled) or Base
    Color, Specular Color and Roughness (Diffuse + Glossy)."""

    def colour(label, xyz):
        rgb = np.clip(rgb_matrix @ np.asarray(xyz, float), 0.0, None)
        s = iface.new_socket(f"Cluster {j} {label}", in_out="INPUT", socket_type="NodeSocketColor")
        s.default_value = (*[float(c) for c in rgb], 1.0)

    def number(label, value, lo, hi):
        s = iface.new_socket(f"Cluster {j} {label}", in_out="INPUT", socket_type="NodeSocketFloat")
        s.default_value, s.min_value, s.max_value = float(value), lo, hi

    colour("Base Color", fit["base_xyz"])
    if fit["model"] == "diffuse_glossy":
        colour("Specular Color", fit["spec_xyz"])
        number("Roughness", fit["roughness"], 0.0, 1.0)
    else:
        number("Roughness", fit["roughness"], 0.0, 1.0)
        number("IOR", fit["ior"], 1.0, 1000.0)


def _diffuse_glossy(nodes, links, gin, j: int, loc):
    """Diffuse BSDF (roughness 0: Lambert) + Glossy BSDF (GGX, single scattering)."""
    x, y = loc
    d = nodes.new("ShaderNodeBsdfDiffuse")
    d.location = (x - 200, y)
    _set(d, "Roughness", 0.0)
    g = nodes.new("ShaderNodeBsdfGlossy")
    g.location = (x - 200, y - 250)
    g.distribution = "GGX"
    _set(g, "Anisotropy", 0.0)
    add = nodes.new("ShaderNodeAddShader")
    add.location = (x, y)
    links.new(gin.outputs[f"Cluster {j} Base Color"], d.inputs["Color"])
    links.new(gin.outputs[f"Cluster {j} Specular Color"], g.inputs["Color"])
    links.new(gin.outputs[f"Cluster {j} Roughness"], g.inputs["Roughness"])
    links.new(d.outputs[0], add.inputs[0])
    links.new(g.outputs[0], add.inputs[1])
    return add.outputs[0]


def build_group(model, model_dir: Path, fits, rgb_matrix, colour_source) -> bpy.types.NodeTree:
    """The node group "Lafortune BRDF (fitted)" (see the module docstring); ``fits``: one
    dict per cluster as :func:`engine.rigs.gonio_brdf.blender_approx.fit_clusters` gives."""
    ng = bpy.data.node_groups.new(GROUP_NAME, "ShaderNodeTree")
    iface = ng.interface
    iface.new_socket("BSDF", in_out="OUTPUT", socket_type="NodeSocketShader")
    k = len(model.clusters)
    nodes, links = ng.nodes, ng.links
    gin, gout = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    gin.location, gout.location = (-1400, 0), (1200, 0)
    for j, fit in enumerate(fits):
        _cluster_sockets(iface, j, fit, rgb_matrix)
    ng["acqlab_clusters"] = json.dumps([c.to_table() for c in model.clusters])
    ng["acqlab_fit"] = json.dumps(list(fits))
    ng["acqlab_colour"] = json.dumps(
        {"xyz_d50_to_scene_linear": rgb_matrix.tolist(), "source": colour_source}
    )
    ng["acqlab_model_dir"] = str(model_dir)
    # the object's UV map "Atlas"
    uvmap = nodes.new("ShaderNodeUVMap")
    uvmap.uv_map = "Atlas"
    uvmap.location = (-1400, -300)
    weights = []
    for g, fname in enumerate(weight_file_names(k)):
        img = bpy.data.images.load(str(model_dir / fname), check_existing=False)
        img.colorspace_settings.name = "Non-Color"
        tex = nodes.new("ShaderNodeTexImage")
        tex.image, tex.interpolation, tex.extension = img, "Linear", "EXTEND"
        tex.location = (-1150, -300 * g)
        links.new(uvmap.outputs["UV"], tex.inputs["Vector"])
        sep = nodes.new("ShaderNodeSeparateColor")
        sep.location = (-900, -300 * g)
        links.new(tex.outputs["Color"], sep.inputs["Color"])
        chans = [sep.outputs[0], sep.outputs[1], sep.outputs[2], tex.outputs["Alpha"]]
        weights += chans[: min(4, k - 4 * g)]
    # alpha of a Non-Color float EXR is straight (not premultiplied) for "Alpha": keep it raw
    for img in {n.image for n in nodes if n.bl_idname == "ShaderNodeTexImage"}:
        img.alpha_mode = "CHANNEL_PACKED"

    def math(op, a, b, loc):
        n = nodes.new("ShaderNodeMath")
        n.operation, n.location = op, loc
        for i, x in enumerate((a, b)):
            if isinstance(x, float):
                n.inputs[i].default_value = x
            else:
                links.new(x, n.inputs[i])
        return n.outputs[0]

    shader, total = None, None
    for j in range(k):
        if fits[j]["model"] == "diffuse_glossy":
            out = _diffuse_glossy(nodes, links, gin, j, (-300, -700 * j))
        else:
            p = _principled(nodes, (-300, -700 * j))
            links.new(gin.outputs[f"Cluster {j} Base Color"], p.inputs["Base Color"])
            links.new(gin.outputs[f"Cluster {j} Roughness"], p.inputs["Roughness"])
            links.new(gin.outputs[f"Cluster {j} IOR"], p.inputs["IOR"])
            out = p.outputs[0]
        if shader is None:
            shader, total = out, weights[0]
            continue
        total = math("ADD", total, weights[j], (-600, -700 * j + 200))
        fac = math("DIVIDE", weights[j], total, (0, -700 * j + 200))  # 0/0 gives 0 in Blender
        mix = nodes.new("ShaderNodeMixShader")
        mix.location = (300, -700 * j)
        links.new(fac, mix.inputs[0])
        links.new(shader, mix.inputs[1])
        links.new(out, mix.inputs[2])
        shader = mix.outputs[0]
    scale = nodes.new("ShaderNodeMixShader")  # min(Σt, 1) · mix (Fac clamps at 1)
    scale.location = (900, 0)
    links.new(total, scale.inputs[0])
    links.new(shader, scale.inputs[2])
    links.new(scale.outputs[0], gout.inputs["BSDF"])
    return ng


FIT_KEYS = {
    "principled": ("base_xyz", "roughness", "ior", "rel_rms"),
    "diffuse_glossy": ("base_xyz", "spec_xyz", "roughness", "rel_rms"),
}


def stored_fits(model_dir: Path, clusters: int) -> list[dict] | None:
    """``results["blender_principled"]`` of the folder's model.json (the fit stage's
    :func:`blender_approx.fit_clusters`), or None where it is missing or does not fit the
    clusters (an entry without ``model`` is a Principled fit)."""
    try:
        res = json.loads((Path(model_dir) / "model.json").read_text(encoding="utf-8"))["results"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    fits = res.get("blender_principled") if isinstance(res, dict) else None
    if not isinstance(fits, list) or len(fits) != clusters:
        return None
    out = []
    for f in fits:
        if not isinstance(f, dict):
            return None
        f = {"model": "principled", **f}
        keys = FIT_KEYS.get(f["model"])
        if keys is None or any(key not in f for key in keys):
            return None
        out.append(f)
    return out


def import_svbrdf(model_dir, context, name: str | None = None) -> bpy.types.Object:
    """Import a gonio-BRDF model folder (raises BadInput for a broken folder); the new object."""
    model_dir = Path(model_dir).resolve()
    model = read_svbrdf_model(model_dir)
    name = name or model_dir.name
    fits = stored_fits(model_dir, len(model.clusters))
    if fits is None:  # a model folder from before the fit stage stored them: fit now
        fits = blender_approx.fit_clusters(model.clusters)
    rgb_matrix, source = blender_approx.xyz_d50_to_scene_linear(ocio_config_path())
    obj = _mesh_object(model, f"AcqLab BRDF {name}")
    ng = build_group(model, model_dir, fits, rgb_matrix, source)
    mat = bpy.data.materials.new(f"AcqLab BRDF {name}")
    if mat.node_tree is None:
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    grp = nt.nodes.new("ShaderNodeGroup")
    grp.node_tree = ng
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    out.location = (300, 0)
    nt.links.new(grp.outputs["BSDF"], out.inputs["Surface"])
    obj.data.materials.append(mat)
    obj["acqlab_model_dir"] = str(model_dir)
    obj["acqlab_fit_rel_rms"] = [float(f["rel_rms"]) for f in fits]
    lab_collection(context.scene).objects.link(obj)
    return obj
