"""Acquisition Lab engine: rig files, simulated captures, fitting, validation and reports.

No ``bpy`` here. The public API mirrors the CLI verbs (``engine.simulate``, ``engine.fit``,
``engine.validate``, ``engine.run``, ``engine.demo``, ``engine.doctor``) and the rigs' own
functions (``engine.mtf``); see
``engine/api.py`` and README "Scripting". Attributes load lazily so ``import engine`` is cheap.
"""

import importlib

__version__ = "0.1.0"


def __getattr__(name):
    # The verbs (engine/api.py) and the rigs' own functions (engine.mtf ...), loaded on first
    # use so that `import engine` stays cheap.
    # import_module, not `from . import api`: that would look the name up here again.
    if not name.startswith("_"):
        api = importlib.import_module(".api", __name__)
        # Importing the API binds submodules of the same name (engine.doctor the module);
        # the package's attribute is the function, as the API promises.
        globals().update({n: getattr(api, n) for n in api.__all__})
        if name in api.__all__ or name in api.api_functions():
            return getattr(api, name)
    raise AttributeError(f"module 'engine' has no attribute {name!r}")


def __dir__():
    api = importlib.import_module(".api", __name__)
    return sorted({*globals(), *api.__dir__()})


__all__ = ["__version__"]
