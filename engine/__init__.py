"""Acquisition Lab engine: rig files, simulated captures, fitting, validation and reports.

No ``bpy`` here. The public API mirrors the CLI verbs (``engine.simulate``, ``engine.fit``,
``engine.validate``, ``engine.run``, ``engine.demo``, ``engine.doctor``) and the rigs' own
functions (``engine.mtf``); see
``engine/api.py`` and README "Scripting". Attributes load lazily so ``import engine`` is cheap.
"""

__version__ = "0.1.0"

_API = (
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
)


def __getattr__(name):
    # The verbs, and the rigs' own functions (engine.mtf ...) from the rig registry.
    if name in _API:
        from . import api

        return getattr(api, name)
    if not name.startswith("_"):
        from .rigs import api_functions

        functions = api_functions()
        if name in functions:
            return functions[name]
    raise AttributeError(f"module 'engine' has no attribute {name!r}")


__all__ = ["__version__", *_API]
