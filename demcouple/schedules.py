"""When things happen: small schedule objects ``is_due(t) -> bool`` (Oceananigans' TimeInterval idea)."""
from __future__ import annotations

import math
import time as _time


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
