"""The engine's public Python API: one function per CLI verb.

import engine
engine.run("scenes/slanted_edge_90.toml", "out/se90")
capture = engine.simulate(rig, "out/cap")
model = engine.fit(capture, "out/model")
figures = engine.validate(capture, model)
engine.demo("demo-out")
engine.doctor()
result = engine.mtf("scan.ply")          # slanted-edge analysis of a real scan

Rig-specific functions (``mtf`` ...) come from the rigs' registered verbs
(``RigVerb.api``), so a new rig adds its own without editing this file.
"""

from __future__ import annotations

from .doctor import doctor
from .pipeline import demo, fit, run, simulate, validate
from .rigfile import default_rig, dumps_rig, load_rig, save_rig
from .rigs import api_functions

__all__ = [  # the same names as engine.API
    "simulate",
    "fit",
    "validate",
    "run",
    "demo",
    "doctor",
    "load_rig",
    "save_rig",
    "dumps_rig",
    "default_rig",
]


def __getattr__(name: str):
    functions = api_functions()
    if name in functions:
        return functions[name]
    raise AttributeError(f"module 'engine.api' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*__all__, *api_functions()])
