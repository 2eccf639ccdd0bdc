"""Luminaire export: Blender objects → a luminaire file (``acquisition_lab.luminaire``, mm),
and preview objects of the engine's built-in luminaires.

A collection of objects (emissive meshes; metallic, transmissive and diffuse geometry) or one
Blender point/spot/area light becomes a luminaire description in the frame of the chosen
"luminaire frame" object (an empty; default: the light's or first object's own frame): the
luminaire emits towards that frame's **+Z**, and z is shifted so that the front (the largest z)
is at 0. Presets make preview objects from ``engine/rigs/light_source/luminaires.py``.
"""

from __future__ import annotations

import math

import bpy
from mathutils import Matrix, Vector

from ....engine.errors import BadInput
from ...lab_objects import lab_collection

MM_PER_M = 1000.0


def _node_input(node, name, default):
    sock = node.inputs.get(name)
    if sock is None or not hasattr(sock, "default_value"):
        return default
    value = sock.default_value
    try:
        return [float(x) for x in value][:3]
    except TypeError:
        return float(value)


def _surface_node(material):
    if material is None or material.node_tree is None:
        return None
    out = next(
        (
            n
            for n in material.node_tree.nodes
            if n.bl_idname == "ShaderNodeOutputMaterial" and n.is_active_output
        ),
        None,
    )
    if out is None or not out.inputs["Surface"].is_linked:
        return None
    return out.inputs["Surface"].links[0].from_node


def classify_material(material) -> dict:
    """A luminaire material from a Blender material (the node feeding the Surface output)."""
    node = _surface_node(material)
    kind = node.bl_idname if node is not None else ""
    if kind == "ShaderNodeEmission":
        colour = _node_input(node, "Color", [1.0, 1.0, 1.0])
        s = _node_input(node, "Strength", 1.0)
        return {"type": "emitter", "radiance": [c * s for c in colour]}
    if kind == "ShaderNodeBsdfPrincipled":
        base = _node_input(node, "Base Color", [0.8, 0.8, 0.8])
        em = _node_input(node, "Emission Color", [0.0, 0.0, 0.0])
        em_s = _node_input(node, "Emission Strength", 0.0)
        if em_s > 0 and max(em) > 0:
            return {"type": "emitter", "radiance": [c * em_s for c in em]}
        rough = _node_input(node, "Roughness", 0.5)
        if _node_input(node, "Metallic", 0.0) >= 0.5:
            if rough < 0.05:
                return {"type": "mirror", "reflectance": base}
            return {"type": "rough_conductor", "reflectance": base, "alpha": rough * rough}
        if _node_input(node, "Transmission Weight", 0.0) >= 0.5:
            return {"type": "dielectric", "ior": _node_input(node, "IOR", 1.5)}
        if max(base) < 0.01:
            return {"type": "absorber"}
        return {"type": "diffuse", "reflectance": base}
    if kind in ("ShaderNodeBsdfGlossy", "ShaderNodeBsdfAnisotropic", "ShaderNodeBsdfMetallic"):
        colour = _node_input(node, "Color", _node_input(node, "Base Color", [0.9, 0.9, 0.9]))
        rough = _node_input(node, "Roughness", 0.0)
        if rough < 0.05:
            return {"type": "mirror", "reflectance": colour}
        return {"type": "rough_conductor", "reflectance": colour, "alpha": rough * rough}
    if kind in ("ShaderNodeBsdfGlass", "ShaderNodeBsdfRefraction"):
        return {"type": "dielectric", "ior": _node_input(node, "IOR", 1.5)}
    if kind == "ShaderNodeBsdfDiffuse":
        colour = _node_input(node, "Color", [0.8, 0.8, 0.8])
        return (
            {"type": "absorber"}
            if max(colour) < 0.01
            else {"type": "diffuse", "reflectance": colour}
        )
    return {"type": "absorber"}


def preview_material(material: dict) -> bpy.types.Material:
    """A Principled BSDF material that looks like (and exports back as) a luminaire material."""
    kind = material.get("type", "absorber")
    name = f"AcqLab Luminaire {kind}"
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    bsdf = next((n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled"), None)
    if bsdf is None:
        return mat
    colour = list(material.get("reflectance", [0.8, 0.8, 0.8]))[:3]
    if kind == "absorber":
        colour = [0.0, 0.0, 0.0]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Metallic"].default_value = 1.0 if kind in ("mirror", "rough_conductor") else 0.0
    alpha = float(material.get("alpha", 0.0))
    bsdf.inputs["Roughness"].default_value = (
        math.sqrt(alpha)
        if kind == "rough_conductor"
        else (0.0 if kind in ("mirror", "dielectric") else 1.0)
    )
    if "Transmission Weight" in bsdf.inputs:
        bsdf.inputs["Transmission Weight"].default_value = 1.0 if kind == "dielectric" else 0.0
    bsdf.inputs["IOR"].default_value = float(material.get("ior", 1.5))
    if kind == "emitter":
        radiance = list(material.get("radiance", [1.0, 1.0, 1.0]))[:3]
        peak = max(max(radiance), 1e-12)
        bsdf.inputs["Emission Color"].default_value = (*[c / peak for c in radiance], 1.0)
        bsdf.inputs["Emission Strength"].default_value = peak
    else:
        bsdf.inputs["Emission Strength"].default_value = 0.0
    return mat


def _frame_matrix(frame_obj, objects) -> Matrix:
    """World → luminaire frame (Blender units), emitting towards the frame's +Z."""
    if frame_obj is not None:
        return frame_obj.matrix_world.inverted()
    first = objects[0]
    m = first.matrix_world.inverted()
    if first.type == "LIGHT":  # lights emit along their -Z: turn it to +Z
        m = Matrix.Rotation(math.pi, 4, "X") @ m
    return m


def _mesh_shapes(obj, to_frame, depsgraph) -> list[dict]:
    ev = obj.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    try:
        mesh.calc_loop_triangles()
        m = to_frame @ obj.matrix_world
        verts = [list(m @ v.co * MM_PER_M) for v in mesh.vertices]
        by_slot: dict[int, list] = {}
        for tri in mesh.loop_triangles:
            by_slot.setdefault(tri.material_index, []).append([int(i) for i in tri.vertices])
        shapes = []
        for slot, faces in sorted(by_slot.items()):
            mat = obj.material_slots[slot].material if slot < len(obj.material_slots) else None
            used = sorted({i for f in faces for i in f})
            remap = {old: new for new, old in enumerate(used)}
            shapes.append(
                {
                    "name": obj.name if len(by_slot) == 1 else f"{obj.name}.{slot}",
                    "vertices": [verts[i] for i in used],
                    "faces": [[remap[i] for i in f] for f in faces],
                    "material": classify_material(mat),
                }
            )
        return shapes
    finally:
        ev.to_mesh_clear()


def _light_entry(obj, to_frame) -> tuple[list[dict], list[dict]]:
    """(shapes, points) of a Blender light in the luminaire frame."""
    light = obj.data
    m = to_frame @ obj.matrix_world
    colour = list(light.color)
    if light.type in ("POINT", "SPOT"):
        direction = (m.to_3x3() @ Vector((0.0, 0.0, -1.0))).normalized()
        half = math.degrees(light.spot_size / 2) if light.type == "SPOT" else 180.0
        blend = half * light.spot_blend if light.type == "SPOT" else 0.0
        return [], [
            {
                "name": obj.name,
                "position": list(m.translation * MM_PER_M),
                "intensity": [light.energy / (4 * math.pi) * c for c in colour],
                "direction": list(direction),
                "cone_deg": half,
                "blend_deg": blend,
            }
        ]
    if light.type == "AREA":
        sx = light.size
        sy = light.size_y if light.shape in ("RECTANGLE", "ELLIPSE") else light.size
        corners = [(-sx / 2, -sy / 2), (sx / 2, -sy / 2), (sx / 2, sy / 2), (-sx / 2, sy / 2)]
        verts = [list(m @ Vector((x, y, 0.0)) * MM_PER_M) for x, y in corners]
        area = sx * sy * (m.to_3x3().determinant() ** (2 / 3))
        # Cycles: an area light of power P is a Lambertian emitter of radiance P / (π A).
        radiance = [light.energy / (math.pi * area) * c for c in colour] if area > 0 else colour
        # faces wound so that their normal is the light's -Z (its emitting side)
        return [
            {
                "name": obj.name,
                "vertices": verts,
                "faces": [[0, 2, 1], [0, 3, 2]],
                "material": {"type": "emitter", "radiance": radiance},
            }
        ], []
    raise BadInput(
        f"{obj.name}: a {light.type.lower()} light cannot be a luminaire "
        "(point, spot or area lights only)"
    )


def luminaire_description(name: str, objects, frame_obj=None, depsgraph=None) -> dict:
    """The luminaire description (dict) of Blender objects, in mm, front at z = 0."""
    objects = [o for o in objects if o.type in ("MESH", "LIGHT") and o is not frame_obj]
    if not objects:
        raise BadInput("no mesh or light objects to export as a luminaire")
    to_frame = _frame_matrix(frame_obj, objects)
    shapes, points = [], []
    for obj in objects:
        if obj.type == "MESH":
            shapes += _mesh_shapes(obj, to_frame, depsgraph)
        else:
            s, p = _light_entry(obj, to_frame)
            shapes += s
            points += p
    zs = [v[2] for s in shapes for v in s["vertices"]] + [p["position"][2] for p in points]
    front = max(zs)
    for s in shapes:
        for v in s["vertices"]:
            v[2] -= front
    for p in points:
        p["position"][2] -= front
    if not any(s["material"]["type"] == "emitter" for s in shapes) and not points:
        raise BadInput(
            "the luminaire has no emitter: give a mesh an Emission material or add "
            "a point, spot or area light"
        )
    return {
        "format": "acquisition_lab.luminaire",
        "schema": 1,
        "name": name,
        "shapes": shapes,
        "points": points,
    }


def luminaire_objects(context, group) -> tuple[str, list]:
    """The luminaire's name and objects: the panel's collection, else the active object."""
    if group.luminaire_collection is not None:
        return group.luminaire_collection.name, list(group.luminaire_collection.all_objects)
    obj = context.active_object
    return (obj.name, [obj]) if obj is not None else ("", [])


def preset_preview(context, preset: str, label: str) -> bpy.types.Object:
    """A mesh object of a built-in luminaire (one material per shape), emitting along world −Z
    like the rig's light."""
    from ....engine.rigs.light_source.luminaires import luminaire_mesh, preset_luminaire

    soup = luminaire_mesh(preset_luminaire(preset))
    name = f"AcqLab Luminaire {label}"
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata((soup["vertices"] / MM_PER_M).tolist(), [], soup["faces"].tolist())
    for mat in soup["materials"]:
        mesh.materials.append(preview_material(mat))
    mesh.polygons.foreach_set("material_index", soup["shape_index"].astype("int32"))
    mesh.update()
    obj = bpy.data.objects.get(name)
    if obj is None or obj.type != "MESH":
        obj = bpy.data.objects.new(name, mesh)
        lab_collection(context.scene).objects.link(obj)
    else:
        obj.data = mesh
    # the luminaire emits towards +z of its frame; the rig's light travels along world -Z
    obj.matrix_world = Matrix.Rotation(math.pi, 4, "X")
    return obj
