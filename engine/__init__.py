"""Acquisition Lab engine: rig files, simulated captures, fitting, validation and reports.

No ``bpy`` here. The public API mirrors the CLI verbs (``engine.simulate``, ``engine.fit``,
``engine.validate``, ``engine.run``, ``engine.demo``, ``engine.doctor``) and the rigs' own
functions (``engine.mtf``); see
``engine/api.py`` and README "Scripting". Attributes load lazily so ``import engine`` is cheap.
"""

import importlib
import importlib.util

__version__ = "0.1.0"

# The verbs of engine/api.py (its __all__ is this list).
API = (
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
    # The verbs and the rigs' own functions (engine.mtf ...), loaded on first use so that
    # `import engine` stays cheap. A submodule that is not a verb (`from . import rigs` inside
    # the engine) is left to the import system: importing the API for it would be circular.
    if name in API:
        api = importlib.import_module(".api", __name__)
        # Importing the API binds submodules of the same name (engine.doctor the module);
        # the package's attribute is the function, as the API promises.
        globals().update({n: getattr(api, n) for n in API})
        return globals()[name]
    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is None:
        functions = importlib.import_module(".rigs", __name__).api_functions()
        if name in functions:
            return functions[name]
    raise AttributeError(f"module 'engine' has no attribute {name!r}")


def __dir__():
    functions = importlib.import_module(".rigs", __name__).api_functions()
    return sorted({*globals(), *API, *functions})


__all__ = ["__version__", *API]
