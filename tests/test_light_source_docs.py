"""The luminaire presets table of ``docs/light-source.md`` says what the code builds: every
number in a row is measured here from the preset's own mesh (``luminaires.preset_luminaire``)
and must appear in that row."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from engine.rigs.light_source import luminaires

DOC = ROOT / "docs" / "light-source.md"


def _row(preset: str) -> str:
    for line in DOC.read_text().splitlines():
        if line.startswith(f"| `{preset}` |"):
            return line
    raise AssertionError(f"{DOC}: no row for preset {preset!r}")


def _shape(preset: str, name: str) -> dict:
    desc = luminaires.preset_luminaire(preset)
    return next(s for s in desc["shapes"] if s["name"] == name)


def _radial(shape: dict) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(shape["vertices"], float)
    return np.hypot(v[:, 0], v[:, 1]), v[:, 2]


def _paraboloid(shape: dict) -> tuple[float, float, float, float]:
    """Focal length, focus z, inner and outer radius of a paraboloid of revolution."""
    r, z = _radial(shape)
    a, z0 = np.polyfit(r * r, z, 1)  # z = r²/(4f) + z0
    f = 1 / (4 * a)
    return float(f), float(z0 + f), float(r.min()), float(r.max())


def _sphere(shape: dict) -> tuple[np.ndarray, float]:
    v = np.asarray(shape["vertices"], float)
    c = 0.5 * (v.min(axis=0) + v.max(axis=0))
    return c, float(np.max(np.linalg.norm(v - c, axis=1)))


def _num(x: float) -> str:
    return f"{round(x, 2):g}"


def _expect(preset: str, fragments: list[str]) -> None:
    row = _row(preset)
    missing = [f for f in fragments if f not in row]
    assert not missing, f"{DOC}, preset {preset}: the code says {missing}; the row: {row}"


def test_flashlight_row():
    f, focus, hole, rim = _paraboloid(_shape("flashlight", "reflector"))
    centre, r_bulb = _sphere(_shape("flashlight", "bulb"))
    _expect(
        "flashlight",
        [
            f"bulb r {_num(r_bulb)} mm",
            f"{_num(focus - centre[2])} mm behind the focus",
            f"f {_num(f)} mm",
            f"⌀ {_num(2 * rim)} mm",
            f"hole r {_num(hole)} mm",
        ],
    )


def test_led_flashlight_row():
    r, _ = _radial(_shape("led_flashlight", "reflector"))
    die = np.asarray(_shape("led_flashlight", "led_0")["vertices"], float)
    centres = [
        np.asarray(_shape("led_flashlight", f"led_{k}")["vertices"], float)[:, :2].mean(axis=0)
        for k in range(3)
    ]
    alpha = _shape("led_flashlight", "reflector")["material"]["alpha"]
    _expect(
        "led_flashlight",
        [
            f"three {_num(np.ptp(die[:, 0]))} mm square LED dies",
            f"(r {_num(float(np.mean([np.hypot(*c) for c in centres])))} mm)",
            f"(α {_num(alpha)})",
            f"⌀ {_num(2 * r.max())} mm",
        ],
    )


def test_headlight_row():
    f, _, _, core = _paraboloid(_shape("headlight", "reflector"))
    _, _, _, rim = _paraboloid(_shape("headlight", "spread_ring"))
    glass = np.asarray(_shape("headlight", "cover_glass")["vertices"], float)
    mat = _shape("headlight", "cover_glass")["material"]
    alpha = _shape("headlight", "spread_ring")["material"]["alpha"]
    _expect(
        "headlight",
        [
            f"paraboloid f {_num(f)} mm",
            f"⌀ {_num(2 * rim)} mm",
            f"(r ≤ {_num(core)})",
            f"(α {_num(alpha)})",
            f"{_num(np.ptp(glass[:, 2]))} mm glass cover (ior {_num(mat['ior'])})",
        ],
    )


def test_bike_light_row():
    v = np.asarray(_shape("bike_light", "reflector")["vertices"], float)
    _, r_bulb = _sphere(_shape("bike_light", "bulb"))
    strips = len(_shape("bike_light", "reflector")["faces"]) // 2
    _expect(
        "bike_light",
        [
            f"{strips} flat strips",
            f"{_num(np.ptp(v[:, 0]))} × {_num(np.ptp(v[:, 1]))} mm",
            f"bulb r {_num(r_bulb)} mm",
        ],
    )


@pytest.mark.parametrize("preset", ["lambertian_disk", "pinhole_point"])
def test_known_answer_rows(preset):
    if preset == "lambertian_disk":
        r = luminaires.DISK_RADIUS_MM
        _expect(preset, [f"r = {_num(r)} mm", f"LambertianDisk({_num(r)}, "])
    else:
        p = luminaires.PINHOLE
        _expect(
            preset,
            [
                f"{_num(p['source_depth'])} mm behind the front",
                f"plate at {_num(p['plate_depth'])} mm",
                f"hole r {_num(p['radius'])} mm",
                f"distance + {_num(p['source_depth'])}, distance + {_num(p['plate_depth'])}, "
                f"{_num(p['radius'])})",
            ],
        )
