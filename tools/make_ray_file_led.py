"""Write scenes/data/led_flashlight_30k.ray: a realistic small TM-25 ray file for the
``light_ray_file_led`` scene.

The led_flashlight preset (three 1.5 mm dies in a rough conical reflector, ⌀ 20 mm) traced
with the rig's photon transport (Mitsuba ray casting); the photons that escape towards +z are
carried on to the luminaire's front (z = 0) where they start below it, and 30 000 of them are
written as rays (x y z kx ky kz, radiant flux in W, total 1 W) by our writer. Run:

    OMP_NUM_THREADS=1 PYTHONPATH=. .venv/bin/python tools/make_ray_file_led.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from engine.rigs.light_source.luminaires import preset_luminaire, scale_to_power
from engine.rigs.light_source.photon_transport import Photons
from engine.rigs.light_source.tm25 import write_tm25
from engine.sim.runtime import mitsuba

N_RAYS = 30_000
OUT = Path(__file__).resolve().parent.parent / "scenes" / "data" / "led_flashlight_30k.ray"


def main() -> None:
    mi, _ = mitsuba(None)
    desc = scale_to_power(preset_luminaire("led_flashlight"), 1.0)
    tracer = Photons(mi, desc, np.zeros(3))
    rng = np.random.default_rng(20251)
    o, d, w, _ = tracer.trace(rng, *tracer.emit(rng, 4 * N_RAYS, 4 * N_RAYS))
    o, d, w = o[:N_RAYS], d[:N_RAYS], w[:N_RAYS].mean(axis=1)
    below = o[:, 2] < 0  # carry the ray on to the front plane z = 0
    t = -o[below, 2] / d[below, 2]
    o[below] += t[:, None] * d[below]
    o[below, 2] = 0.0
    flux = w / w.sum()  # 1 W in all
    write_tm25(
        OUT,
        o,
        d,
        flux,
        flux_unit="W",
        creation_method=0,
        wavelength_nm=555.0,
        date="2026-12-15T12:00:00",
        description={
            "name": "led_flashlight preset, 30k rays",
            "manufacturer": "acquisition_lab (simulated)",
            "model_creator": "acquisition_lab luminaire presets",
            "ray_file_creator": "tools/make_ray_file_led.py",
            "equipment": "acquisition_lab photon transport (Mitsuba 3 ray casting)",
            "operation": "1 W radiant",
            "data_reference": "engine/rigs/light_source/luminaires.py _led_flashlight",
        },
    )
    print(f"{OUT}: {len(flux)} rays, {OUT.stat().st_size} bytes")


if __name__ == "__main__":
    main()
