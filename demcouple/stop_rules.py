"""When a run stops: the stop rules of ``[run]`` in one small object, looked at at each coupling boundary.

In this order (the first that holds names the reason, ``Simulation.run()`` returns it and ``summary.json``
``stop_reason`` says it): a signal or stop request (``sim.stop_requested``: "SIGINT", "SIGTERM", ...),
``"duration"`` (t >= duration, with a relative slack of 1e-9), ``"max_wall_time"`` (``run.max_wall_time`` > 0
seconds of wall time, earlier segments of a resumed run included), ``"target_rel_error"`` (once steady, the
blocked relative error of Q over t >= t_s reached ``run.target_rel_error``). Reads the simulation, changes nothing.
"""
from __future__ import annotations

import numpy as np

from demcouple.diagnostics.steady_averages import relative_error_reached


class StopRules:
    """``reason(sim) -> str | None`` for a run to ``duration`` under ``run`` (a ``RunControl``)."""

    def __init__(self, run, duration: float):
        self.duration = float(duration)
        self.max_wall_time = float(run.max_wall_time)
        self.target_rel_error = run.target_rel_error

    def reason(self, sim) -> str | None:
        if sim.stop_requested:
            return sim.stop_requested
        if sim.time >= self.duration - 1e-9 * self.duration:
            return "duration"
        if self.max_wall_time > 0 and sim.wall_seconds() >= self.max_wall_time:
            return "max_wall_time"
        if self.target_rel_error and sim.t_steady is not None:
            t = np.asarray(sim.series["t"])
            q = np.asarray(sim.series["Q"])[t >= sim.t_steady]
            if relative_error_reached(q, self.target_rel_error):
                return "target_rel_error"
        return None

    __call__ = reason
