"""The slanted-edge target object ↔ the ``[target]`` placement (offsets, distance, yaw, slant).

Units: Blender metres ↔ rig millimetres (one Blender unit is one metre).
"""

from __future__ import annotations

import math

from mathutils import Matrix

from ....engine.errors import BadInput
from ...rig_bridge import MM_PER_M

PLACEMENT_KEYS = ("offset_x_mm", "offset_y_mm", "distance_mm", "yaw_deg", "slant_deg")
# A derived value within these of the staged one counts as unchanged (float32 matrices).
_TOLERANCE = {
    "offset_x_mm": 1e-3,
    "offset_y_mm": 1e-3,
    "distance_mm": 1e-3,
    "yaw_deg": 1e-3,
    "slant_deg": 1e-3,
}


def numpy_to_matrix(m) -> Matrix:
    return Matrix([[float(m[i][j]) for j in range(4)] for i in range(4)])


def scanner_matrix_m(m_mm) -> Matrix:
    """A target→scanner transform in mm as a Blender matrix in metres."""
    out = numpy_to_matrix(m_mm)
    out.translation = out.translation / MM_PER_M
    return out


def relative_matrix(scanner_obj, target_obj) -> Matrix:
    """The target object's placement in the scanner frame (metres, rotation without scale)."""
    world = scanner_obj.matrix_world.inverted_safe() @ target_obj.matrix_world
    loc, rot, _scale = world.decompose()
    return Matrix.Translation(loc) @ rot.to_matrix().to_4x4()


def placement_from_matrix(rel: Matrix, orientation: str) -> tuple[dict, float]:
    """Offsets, distance, yaw and slant of a target placed at ``rel`` (scanner frame, metres).

    Inverts ``target_to_scanner`` (rotation ``R_y(yaw) R_z(slant [+90° horizontal])``, edge
    midpoint at ``(offset_x, offset_y, -distance)``). Returns the values and the angle (deg) of
    the rest of the rotation, a tilt the rig cannot express, which is dropped.
    """
    r = rel.to_3x3()
    yaw = math.atan2(r[0][2], r[2][2])
    c, s = math.cos(yaw), math.sin(yaw)
    # R_y(-yaw) @ r; its upper-left block is R_z(slant) when there is no tilt
    r00 = c * r[0][0] - s * r[2][0]
    r10 = r[1][0]
    slant = math.degrees(math.atan2(r10, r00))
    if orientation == "horizontal":
        slant -= 90.0
    slant = (slant + 180.0) % 360.0 - 180.0
    rebuilt = Matrix.Rotation(yaw, 3, "Y") @ Matrix.Rotation(
        math.radians(slant + (90.0 if orientation == "horizontal" else 0.0)), 3, "Z"
    )
    tilt = math.degrees((rebuilt.transposed() @ r).to_quaternion().angle)
    t = rel.translation * MM_PER_M
    # Rounded to 0.1 µm and 0.0001°: far below a viewport move, above float32 matrix noise.
    values = {
        "offset_x_mm": round(float(t.x), 4),
        "offset_y_mm": round(float(t.y), 4),
        "distance_mm": round(float(-t.z), 4),
        "yaw_deg": round(math.degrees(yaw), 4),
        "slant_deg": round(slant, 4),
    }
    return values, tilt


def sync_placement(target_props, scanner_obj, target_obj) -> tuple[list[str], float]:
    """Take the target object's viewport placement into the staged ``[target]`` table.

    Only values that moved beyond the tolerance are written, so an untouched object keeps
    the rig file's exact numbers. Returns the keys that changed and the dropped tilt (deg).
    """
    values, tilt = placement_from_matrix(
        relative_matrix(scanner_obj, target_obj), target_props.orientation
    )
    fields = type(target_props).acqlab_fields
    changed = [
        k for k in PLACEMENT_KEYS if abs(values[k] - getattr(target_props, k)) > _TOLERANCE[k]
    ]
    problems = []
    for key in changed:
        f = fields[key]
        if (f.min is not None and values[key] < f.min) or (
            f.max is not None and values[key] > f.max
        ):
            problems.append(
                f"target object {target_obj.name!r} placed at [target] {key} = {values[key]:.4g}: "
                f"expected {f.allowed()} (move or rotate the object back)"
            )
    if problems:
        raise BadInput(problems)
    for key in changed:
        setattr(target_props, key, values[key])
    return changed, tilt
