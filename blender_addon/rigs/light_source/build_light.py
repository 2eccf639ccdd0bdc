"""Build a light-source model folder as a Blender "light-field light" (thesis §6.6.2, eq. 6.13).

Structure of the imported light (all inside the collection "Acquisition Lab"):

- an **Empty** (the parent, "AcqLab Light Field <name>") at the light-field frame's origin, the
  centre of the filter plane S. Its local frame is the light-field frame turned by 180° about
  its y axis: ``X = −x``, ``Y = +y``, ``Z = −z`` (metres). The light therefore travels along the
  empty's **−Z**, like a Blender spot light, and the pattern keeps its "up" (+y) — this is a
  rotation, not a mirror, so the light is reproduced exactly. The luminaire sits on the empty's
  +Z side (``luminaire_position_mm`` z < 0 becomes local Z > 0).
- one **SPOT** light per filter centre ``(u_m, v_n, 0)`` at local ``(−u_m, v_n, 0)/1000``, not
  rotated (its −Z is the light-field +z). Each has a light node tree: Texture Coordinate
  ``Normal`` (the unit direction from the light to the shading point, light-local) → the shared
  group :data:`GOBO_GROUP` (direction and the gobo's tan extents → UV) → Image Texture (the
  spot's gobo EXR, Non-Color, Linear, CLIP) → Emission Color, Strength 1. ``spot_size`` covers
  the image (outside it CLIP gives 0), ``spot_blend = 0``, radius 0 (a radius blurs the gobo).
- a **POINT** light "… Far Field" at the origin with an IES Texture node (the model's
  ``far_field.ies``) for comparison; hidden from renders until "Far field" is chosen.

Units: Cycles gives a point or spot light of power ``P`` (W) the radiant intensity
``I = P / (4π)`` W/sr in every direction of its cone (a spot is not normalised to its cone), and
a light node tree's Emission multiplies it by Color × Strength (verified with bpy 5.0.1: a 100 W
spot at 1 m gives E = 7.88 W/m² on a diffuse plane, P/(4π r²) = 7.96 less the cos³ falloff over
the 0.2 m frame). So each gobo light gets ``energy = 4π · strength`` W and the image values
(W/sr) as its emission colour: its intensity in W/sr *is* the gobo. The IES Texture's ``Fac``
is ``K · candela`` with ``K = 1 / (18 π²)`` per W of light power (measured with bpy 5.0.1:
linear in the candela values, independent of the profile's shape), so the far-field light gets
``energy = 18 π² · strength`` W and intensities equal to the file's values in W/sr.

The light is **clipped to the measured cone**: each gobo covers only M (CLIP), so only light
that crossed the filter grid and reached M is reproduced. The empty says so (``acqlab_note``)
and, where the model folder's ``validation.json`` has it, holds the captured fraction of the
luminaire's forward power (``acqlab_captured_power_fraction``; see :mod:`.coverage`).

One strength control: the empty's custom property ``acqlab_strength`` (1 = the measured
power); every light's ``energy`` follows it through a driver.

The model folder is read by ``engine/rigs/light_source/model_reader.py`` (no bpy); this module
only turns its result into Blender data.

EEVEE ignores light node trees: :func:`import_light` with ``mode="plain"`` makes plain spot
lights instead (per filter centre: aimed at the centre of its gobo, a cone with the solid angle
of the gobo image, the spot's measured power and mean colour) — a coarse stand-in.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
from mathutils import Matrix, Vector

from ....engine.errors import BadInput
from ....engine.rigs.light_source.model_reader import read_light_index
from ...lab_objects import lab_collection
from . import coverage

GOBO_GROUP = "AcqLab Gobo Projection"
STRENGTH_PROP = "acqlab_strength"
MODE_PROP = "acqlab_light_mode"
NOTE_PROP = "acqlab_note"
FRACTION_PROP = "acqlab_captured_power_fraction"
MM_PER_M = 1000.0
FOUR_PI = 4.0 * math.pi
# Cycles' IES Texture: Fac = candela / (18 π²) per W of the light's power (bpy 5.0.1, measured).
IES_WATTS_PER_UNIT = 18.0 * math.pi**2
# Light-field frame (mm) → the empty's local frame (m): rotation by 180° about y.
LF_TO_LOCAL = Matrix(((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)))


def lf_to_local(p_mm) -> Vector:
    """A light-field point (mm) in the empty's local frame (m)."""
    return LF_TO_LOCAL @ Vector(p_mm) / MM_PER_M


def local_to_lf(p_m) -> Vector:
    """Inverse of :func:`lf_to_local`: the empty's local point (m) → light-field (mm)."""
    return LF_TO_LOCAL.transposed() @ Vector(p_m) * MM_PER_M


# -- node trees ------------------------------------------------------------------------------


def _socket(ng, name, in_out, socket_type, default=None):
    sock = ng.interface.new_socket(name, in_out=in_out, socket_type=socket_type)
    if default is not None and hasattr(sock, "default_value"):
        sock.default_value = default
    return sock


def ensure_gobo_group() -> bpy.types.NodeTree:
    """The shared node group: light-local direction + tan extents → gobo UV.

    ``t_x = N_x / N_z`` and ``t_y = N_y / (−N_z)`` are the light-field tangents ω_x/ω_z and
    ω_y/ω_z (see the module docstring's frame); ``U = (t_x − tx0)/(tx1 − tx0)``,
    ``V = (t_y − ty0)/(ty1 − ty0)``.
    """
    ng = bpy.data.node_groups.get(GOBO_GROUP)
    if ng is not None and ng.bl_idname == "ShaderNodeTree":
        return ng
    ng = bpy.data.node_groups.new(GOBO_GROUP, "ShaderNodeTree")
    _socket(ng, "Direction", "INPUT", "NodeSocketVector")
    for name, default in (("Tan X0", -1.0), ("Tan X1", 1.0), ("Tan Y0", -1.0), ("Tan Y1", 1.0)):
        _socket(ng, name, "INPUT", "NodeSocketFloat", default)
    _socket(ng, "UV", "OUTPUT", "NodeSocketVector")
    nodes, links = ng.nodes, ng.links
    gin = nodes.new("NodeGroupInput")
    gout = nodes.new("NodeGroupOutput")
    gin.location, gout.location = (-900, 0), (500, 0)
    sep = nodes.new("ShaderNodeSeparateXYZ")
    sep.location = (-700, 150)
    links.new(gin.outputs["Direction"], sep.inputs[0])

    def math_node(op, a, b, loc):
        n = nodes.new("ShaderNodeMath")
        n.operation = op
        n.location = loc
        for i, x in enumerate((a, b)):
            if isinstance(x, (int, float)):
                n.inputs[i].default_value = float(x)
            else:
                links.new(x, n.inputs[i])
        return n.outputs[0]

    neg_z = math_node("MULTIPLY", sep.outputs["Z"], -1.0, (-500, 0))
    tx = math_node(
        "DIVIDE", sep.outputs["X"], math_node("MULTIPLY", neg_z, -1.0, (-350, 0)), (-200, 200)
    )
    ty = math_node("DIVIDE", sep.outputs["Y"], neg_z, (-200, -50))
    du = math_node("SUBTRACT", gin.outputs["Tan X1"], gin.outputs["Tan X0"], (-200, 350))
    dv = math_node("SUBTRACT", gin.outputs["Tan Y1"], gin.outputs["Tan Y0"], (-200, -200))
    u = math_node(
        "DIVIDE", math_node("SUBTRACT", tx, gin.outputs["Tan X0"], (0, 250)), du, (150, 250)
    )
    v = math_node(
        "DIVIDE", math_node("SUBTRACT", ty, gin.outputs["Tan Y0"], (0, -100)), dv, (150, -100)
    )
    comb = nodes.new("ShaderNodeCombineXYZ")
    comb.location = (330, 0)
    links.new(u, comb.inputs["X"])
    links.new(v, comb.inputs["Y"])
    links.new(comb.outputs[0], gout.inputs["UV"])
    return ng


def _light_tree(light: bpy.types.Light) -> bpy.types.NodeTree:
    if light.node_tree is None or not light.use_nodes:
        light.use_nodes = True
    nt = light.node_tree
    nt.nodes.clear()
    return nt


def build_gobo_tree(light, image, tan_extent, group) -> None:
    """Texture Coordinate Normal → gobo group → Image Texture → Emission → Light Output."""
    nt = _light_tree(light)
    nodes, links = nt.nodes, nt.links
    coord = nodes.new("ShaderNodeTexCoord")
    coord.location = (-700, 0)
    grp = nodes.new("ShaderNodeGroup")
    grp.node_tree = group
    grp.location = (-480, 0)
    for name, value in zip(("Tan X0", "Tan X1", "Tan Y0", "Tan Y1"), tan_extent, strict=True):
        grp.inputs[name].default_value = float(value)
    links.new(coord.outputs["Normal"], grp.inputs["Direction"])
    tex = nodes.new("ShaderNodeTexImage")
    tex.location = (-260, 0)
    tex.image = image
    tex.interpolation = "Linear"
    tex.extension = "CLIP"
    links.new(grp.outputs["UV"], tex.inputs["Vector"])
    emission = nodes.new("ShaderNodeEmission")
    emission.location = (40, 0)
    emission.inputs["Strength"].default_value = 1.0
    links.new(tex.outputs["Color"], emission.inputs["Color"])
    out = nodes.new("ShaderNodeOutputLight")
    out.location = (240, 0)
    links.new(emission.outputs[0], out.inputs["Surface"])


def build_ies_tree(light, ies_path: Path) -> None:
    """Texture Coordinate Normal → X/Y swapped → IES Texture (external file) → Emission
    Strength → Light Output.

    Cycles reads the horizontal angle as ``C = atan2(x, y) + π`` of the light-local direction
    (C = 0 at −Y, clockwise seen from above): the mirror image of LM-63's counter-clockwise C,
    ``C_project = 90° − C_cycles`` in the empty's frame (measured: tests/test_blender_ies.py,
    an asymmetric file matches the engine to 0.6 % with the swap, 10 % without). No rotation
    undoes a mirror; swapping X and Y of the direction does (γ is unchanged).
    """
    nt = _light_tree(light)
    nodes, links = nt.nodes, nt.links
    coords = nodes.new("ShaderNodeTexCoord")
    coords.location = (-700, 0)
    sep = nodes.new("ShaderNodeSeparateXYZ")
    sep.location = (-550, 0)
    comb = nodes.new("ShaderNodeCombineXYZ")
    comb.location = (-400, 0)
    links.new(coords.outputs["Normal"], sep.inputs["Vector"])
    links.new(sep.outputs["X"], comb.inputs["Y"])
    links.new(sep.outputs["Y"], comb.inputs["X"])
    links.new(sep.outputs["Z"], comb.inputs["Z"])
    ies = nodes.new("ShaderNodeTexIES")
    ies.location = (-250, 0)
    ies.mode = "EXTERNAL"
    ies.filepath = str(ies_path)
    links.new(comb.outputs["Vector"], ies.inputs["Vector"])
    emission = nodes.new("ShaderNodeEmission")
    emission.location = (0, 0)
    links.new(ies.outputs["Fac"], emission.inputs["Strength"])
    out = nodes.new("ShaderNodeOutputLight")
    out.location = (200, 0)
    links.new(emission.outputs[0], out.inputs["Surface"])


# -- lights ----------------------------------------------------------------------------------


def _drive_energy(light: bpy.types.Light, empty: bpy.types.Object, factor: float) -> None:
    """``light.energy = factor · empty[acqlab_strength]`` (a simple expression: no Python)."""
    light.driver_remove("energy")
    fcurve = light.driver_add("energy")
    drv = fcurve.driver
    drv.type = "SCRIPTED"
    var = drv.variables.new()
    var.name = "s"
    var.type = "SINGLE_PROP"
    var.targets[0].id_type = "OBJECT"
    var.targets[0].id = empty
    var.targets[0].data_path = f'["{STRENGTH_PROP}"]'
    drv.expression = f"s * {factor!r}"
    light.energy = factor * float(empty.get(STRENGTH_PROP, 1.0))


def _plain_light(light) -> None:
    light.shadow_soft_size = 0.0
    if hasattr(light, "use_soft_falloff"):  # Blender 4.0+
        light.use_soft_falloff = False
    light.color = (1.0, 1.0, 1.0)


def rect_solid_angle(tx0: float, tx1: float, ty0: float, ty1: float) -> float:
    """Solid angle of the directions with ω_x/ω_z ∈ [tx0, tx1], ω_y/ω_z ∈ [ty0, ty1] (sr)."""

    def f(x, y):
        return math.atan(x * y / math.sqrt(1.0 + x * x + y * y))

    return f(tx1, ty1) - f(tx0, ty1) - f(tx1, ty0) + f(tx0, ty0)


def _load_image(path: Path) -> bpy.types.Image:
    img = bpy.data.images.load(str(path), check_existing=True)
    img.colorspace_settings.name = "Non-Color"
    img.alpha_mode = "NONE"
    return img


def import_light(
    context,
    model_dir: str | Path,
    *,
    mode: str = "gobo",
    far_field: bool = True,
    strength: float = 1.0,
    name: str | None = None,
) -> bpy.types.Object:
    """Build the light-field light of a model folder; return its empty.

    ``mode``: ``"gobo"`` (Cycles: textured spot lights) or ``"plain"`` (EEVEE stand-in).
    ``far_field``: also make the IES point light (hidden from renders).
    """
    if mode not in ("gobo", "plain"):
        raise BadInput(f"mode = {mode!r}: expected 'gobo' or 'plain'")
    model = read_light_index(model_dir)
    scene = context.scene
    coll = lab_collection(scene)
    label = name or model.name
    empty = bpy.data.objects.new(f"AcqLab Light Field {label}", None)
    empty.empty_display_type = "ARROWS"  # the light travels along the empty's -Z
    empty.empty_display_size = 0.1
    empty.location = scene.cursor.location.copy()
    empty[STRENGTH_PROP] = float(strength)
    ui = empty.id_properties_ui(STRENGTH_PROP)
    ui.update(
        min=-1e6,
        max=1e6,
        soft_min=0.0,
        soft_max=10.0,
        description="Scale of the light-field light's power (1 = as measured)",
    )
    empty[MODE_PROP] = mode
    empty["acqlab_model_dir"] = str(model.model_dir)
    # The light is clipped to the measured cone (grid → M): say so on the object itself.
    empty[NOTE_PROP] = coverage.CONE_NOTE
    empty.id_properties_ui(NOTE_PROP).update(description=coverage.CONE_NOTE)
    fraction = coverage.fraction_property(coverage.captured_power_fraction(model.model_dir))
    if fraction is not None:
        empty[FRACTION_PROP] = fraction
        empty.id_properties_ui(FRACTION_PROP).update(
            min=0.0,
            max=1.0,
            description="Fraction of the luminaire's forward power inside the measured cone "
            "(validation.json; the smallest over the distances): the rest is not in this light",
        )
    coll.objects.link(empty)
    group = ensure_gobo_group() if mode == "gobo" else None
    for spot in model.spots:
        m, n = int(spot.get("m", 0)), int(spot.get("n", 0))
        light = bpy.data.lights.new(f"AcqLab Spot {label} {m:02d} {n:02d}", "SPOT")
        _plain_light(light)
        light.spot_blend = 0.0
        obj = bpy.data.objects.new(light.name, light)
        obj.parent = empty
        obj.location = lf_to_local(spot["position_mm"])
        tx0, tx1, ty0, ty1 = (float(x) for x in spot["tan_extent"])
        if mode == "gobo":
            half = math.radians(float(spot["cone_half_angle_deg"]))
            light.spot_size = min(math.pi, 2.0 * half * 1.01 + 1e-4)
            image = _load_image(Path(spot["gobo_path"]))
            build_gobo_tree(light, image, (tx0, tx1, ty0, ty1), group)
            _drive_energy(light, empty, FOUR_PI)
        else:
            omega = rect_solid_angle(tx0, tx1, ty0, ty1)
            power = [float(p) for p in spot["power_w"]]
            intensity = [p / omega for p in power] if omega > 0 else [0.0, 0.0, 0.0]
            peak = max(abs(x) for x in intensity)
            light.color = [abs(x) / peak for x in intensity] if peak > 0 else (1.0, 1.0, 1.0)
            light.spot_size = 2.0 * math.acos(max(-1.0, 1.0 - omega / (2.0 * math.pi)))
            aim = LF_TO_LOCAL @ Vector(((tx0 + tx1) / 2, (ty0 + ty1) / 2, 1.0))
            obj.rotation_mode = "QUATERNION"
            obj.rotation_quaternion = aim.to_track_quat("-Z", "Y")
            sign = -1.0 if sum(intensity) < 0 else 1.0
            _drive_energy(light, empty, sign * FOUR_PI * peak)
        obj["acqlab_role"] = "spot"
        coll.objects.link(obj)
    if far_field and model.ies_path is not None:
        light = bpy.data.lights.new(f"AcqLab Far Field {label}", "POINT")
        _plain_light(light)
        build_ies_tree(light, model.ies_path)
        obj = bpy.data.objects.new(light.name, light)
        obj.parent = empty
        obj["acqlab_role"] = "far_field"
        obj.hide_render = True
        _drive_energy(light, empty, IES_WATTS_PER_UNIT)
        coll.objects.link(obj)
    return empty


def set_strength(empty, strength: float) -> None:
    """Set the light-field light's strength (the drivers follow on the next update)."""
    empty[STRENGTH_PROP] = float(strength)
    empty.update_tag()
    for child in empty.children:
        if child.type == "LIGHT":
            child.data.update_tag()


def light_parts(empty) -> dict[str, list]:
    """The spot lights and the far-field light of a light-field empty."""
    parts: dict[str, list] = {"spot": [], "far_field": []}
    for child in empty.children:
        role = child.get("acqlab_role")
        if role in parts:
            parts[role].append(child)
    return parts


def show_far_field(empty, far: bool) -> None:
    """Render either the near-field spot lights (``far=False``) or the far-field IES light."""
    parts = light_parts(empty)
    for role, hidden in (("spot", far), ("far_field", not far)):
        for obj in parts[role]:
            obj.hide_render = hidden
            obj.hide_viewport = hidden
