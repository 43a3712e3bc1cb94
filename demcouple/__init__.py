"""demcouple: coupled fluid-DEM simulation of sediment transport (Pähtz & Durán 2020 model).

Public facade: explicit re-exports only, loaded lazily (module ``__getattr__``), so that ``import demcouple``
stays light and imports no Numba kernel (``numerics.threads`` must be set before the kernels load)::

    import demcouple
    scene = demcouple.load_scene("examples/fluvial.toml", {"run.duration": 20})
    summary = demcouple.run(scene, "runs/fluvial")     # what summary.json holds
    data = demcouple.open_run("runs/fluvial")          # run.h5, summary.json, the resolved scene

``postprocess.analyze(run_dirs, out_dir)`` writes what ``demcouple analyze`` writes. See ``demcouple.api``.
"""
__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS = {
    "load_scene": "demcouple.api",
    "run": "demcouple.api",
    "open_run": "demcouple.api",
    "prepare": "demcouple.api",
    "settle": "demcouple.api",
    "StopRequest": "demcouple.api",
    "RunInterrupted": "demcouple.api",
    "RunFolderError": "demcouple.api",
    "Scene": "demcouple.scene",
    "SceneError": "demcouple.scene",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'demcouple' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
