"""When things happen: the one schedule mechanism of a run, and the plug-ins it drives.

A schedule is a callable ``schedule(sim) -> bool`` (Oceananigans' ``TimeInterval`` / ``IterationInterval`` /
``WallTimeInterval`` idea); it may keep a "next time" state, which it hands to checkpoints through
``state_dict()`` / ``load_state_dict()`` so that a resumed run fires at exactly the steps an uninterrupted one
does. A plug-in is a ``Callback(func, schedule)``: ``func(sim)`` runs when the schedule is due and never changes
the simulation's state (it reads it and writes outputs or diagnostics of its own). ``Simulation`` calls its
callbacks in registration order (the order of ``Simulation.run()``'s docstring).

``TimeInterval.is_due(t)`` and ``WallTimeInterval.is_due()`` stay as the plain-number forms.
"""
from __future__ import annotations

import math
import time as _time
from typing import Any, Callable


class TimeInterval:
    """Due at t = 0 and at the first step at or after each multiple of ``interval`` of simulated time.

    ``interval <= 0`` means never. ``start`` (for resumed runs) skips the multiples already done: the next
    due time is the first multiple strictly after ``start``.
    """

    def __init__(self, interval: float, start: float | None = None):
        self.interval = float(interval)
        if self.interval <= 0.0:
            self.next_time = math.inf
        elif start is None:
            self.next_time = 0.0
        else:
            self.next_time = (math.floor(start / self.interval + 1e-9) + 1) * self.interval

    def is_due(self, t: float) -> bool:
        if t + 1e-9 * max(1.0, abs(t)) < self.next_time:
            return False
        self.next_time = (math.floor(t / self.interval + 1e-9) + 1) * self.interval
        return True

    def __call__(self, sim) -> bool:
        return self.is_due(sim.time)

    def state_dict(self) -> float:
        """The next due time (a checkpoint stores it; inf when never)."""
        return self.next_time

    def load_state_dict(self, next_time: float | None) -> None:
        self.next_time = math.inf if next_time is None else float(next_time)


class IterationInterval:
    """Due when ``(sim.step + offset) % every == 0`` (never when every <= 0); stateless.

    ``offset = 1`` for a plug-in called inside the step, before the step counter moves on (it then fires on
    the steps that end at a multiple of ``every``).
    """

    def __init__(self, every: int, offset: int = 0):
        self.every = int(every)
        self.offset = int(offset)

    def __call__(self, sim) -> bool:
        return self.every > 0 and (sim.step + self.offset) % self.every == 0


class WallTimeInterval:
    """Due every ``seconds`` of wall-clock time (never when seconds <= 0)."""

    def __init__(self, seconds: float, clock=_time.monotonic):
        self.seconds = float(seconds)
        self.clock = clock
        self.last = clock()

    def is_due(self) -> bool:
        if self.seconds <= 0.0:
            return False
        now = self.clock()
        if now - self.last >= self.seconds:
            self.last = now
            return True
        return False

    def __call__(self, sim=None) -> bool:
        return self.is_due()


class Callback:
    """A plug-in: ``func(sim)`` whenever ``schedule(sim)`` is due (and ``active(sim)``, when given, holds).

    ``active`` is looked at before the schedule, so a plug-in that has nothing to write to (no run.h5 open,
    no fluid profile yet) leaves its schedule where it is. ``func`` never changes the simulation's state.
    """

    def __init__(self, func: Callable[[Any], Any], schedule: Callable[[Any], bool], *, name: str | None = None,
                 active: Callable[[Any], bool] | None = None):
        self.func = func
        self.schedule = schedule
        self.name = name if name is not None else getattr(func, "__name__", "callback")
        self.active = active

    def __call__(self, sim) -> bool:
        """Run ``func`` if due; returns whether it ran."""
        if self.active is not None and not self.active(sim):
            return False
        if not self.schedule(sim):
            return False
        self.func(sim)
        return True

    def __repr__(self) -> str:
        return f"Callback({self.name!r}, {type(self.schedule).__name__})"
