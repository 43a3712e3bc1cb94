"""Parameter sweeps on Dask distributed: ``demcouple sweep SWEEP.toml --out DIR`` (docs/sweeps.md).

    sweep = load_sweep("examples/sweep_fluvial.toml")      # validated: SweepError names the key
    result = run_sweep(sweep, "runs/sweep_fluvial")          # OUT/points/<name>/, OUT/sweep.csv, OUT/analysis/

Sits above the run API (``demcouple.api``): it imports the API, the scene, the bed cache and the io readers; nothing
in demcouple below the CLI imports it. ``dask.distributed`` is imported only when a sweep runs.
"""
from demcouple.sweep.engine import SweepResult, default_workers, run_sweep
from demcouple.sweep.spec import Sweep, SweepError, SweepPoint, load_sweep, point_name, sweep_from_dict

__all__ = ["Sweep", "SweepPoint", "SweepError", "SweepResult", "load_sweep", "sweep_from_dict", "point_name",
           "run_sweep", "default_workers"]
