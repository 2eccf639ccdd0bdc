"""Unit conversions used across rigs.

Rig files and the engine's geometry are in millimetres (key suffix ``_mm``), angles in degrees
in files (``_deg``) and radians inside the code; radiometric results are SI (W, W/m², W/sr).
One name per conversion, so that a factor of 10⁶ is never retyped with the wrong sign.
"""

from __future__ import annotations

MM_PER_M = 1000.0
MM2_TO_M2 = 1e-6  # an area in mm² times this is in m²
M2_TO_MM2 = 1e6
MM_PER_INCH = 25.4
MM_PER_FOOT = 304.8


def mm_to_m(x_mm: float) -> float:
    return x_mm / MM_PER_M


def m_to_mm(x_m: float) -> float:
    return x_m * MM_PER_M


def metres_label(x_mm: float) -> str:
    """A distance in mm written in metres as people read it (``750.0`` → ``"0.75 m"``)."""
    return f"{x_mm / MM_PER_M:g} m"
