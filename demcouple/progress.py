"""A dependency-free progress bar for the simulation loop.

On a terminal it rewrites one line with ``\\r`` at most ``min_interval`` (0.25 s) apart::

    [##########--------------]  42% t = 42.0/100 sqrt(d/g~) | 3.1e+04 steps/s | steady: yes (t_s=40.1) | ETA 1m05s

When the stream is not a TTY (a log file, CI) the bar is off and a plain line is printed at most every
10 % of progress (and once more at ``close()`` if the last line was not at 100 %).
"""
from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

from demcouple.schedules import Callback, WallTimeInterval

__all__ = ["ProgressBar", "ProgressReport"]

REPORT_SECONDS = 0.25  # [s] of wall time between the run loop's progress reports


def _is_tty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def _fmt_duration(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    if h:
        return f"{h}h{m:02d}m"
    if m:
        return f"{m}m{s:02d}s"
    return f"{s}s"


class ProgressBar:
    """Progress of simulated time ``t`` towards ``total_time`` [sqrt(d/g~)].

    ``stream``: where to write (default ``sys.stderr`` at construction).  ``enabled``: ``None`` = the
    rewriting bar when ``stream`` is a TTY, else plain lines; ``True`` forces the bar; ``False`` forces plain
    lines.  ``clock`` (default ``time.monotonic``) is injectable for tests.  Usable as a context manager.
    """

    def __init__(self, total_time: float, stream: TextIO | None = None, enabled: bool | None = None, *,
                 width: int = 24, min_interval: float = 0.25, plain_step: float = 0.1,
                 clock: Callable[[], float] = time.monotonic):
        self.total_time = float(total_time)
        self.stream = sys.stderr if stream is None else stream
        self.enabled = _is_tty(self.stream) if enabled is None else bool(enabled)
        self.width = int(width)
        self.min_interval = float(min_interval)
        self.plain_step = float(plain_step)
        self._clock = clock
        self._t0_wall = clock()
        self._t0_sim: float | None = None
        self._last_render = -float("inf")
        self._last_len = 0
        self._next_plain = 0.0
        self._last_line = ""
        self._last_fraction_printed = -1.0
        self._pending: tuple | None = None
        self.closed = False

    # --- formatting ---
    def _fraction(self, t: float) -> float:
        if self.total_time <= 0:
            return 1.0
        return min(max(t / self.total_time, 0.0), 1.0)

    def format(self, t: float, steps_per_s: float | None, steady=None, extra: str = "",
               t_steady: float | None = None, now: float | None = None) -> str:
        """The status line (without ``\\r`` or newline)."""
        frac = self._fraction(t)
        parts = []
        if self.enabled:
            filled = int(round(frac * self.width))
            parts.append(f"[{'#' * filled}{'-' * (self.width - filled)}] {100 * frac:3.0f}%")
        else:
            parts.append(f"{100 * frac:3.0f}%")
        parts[-1] += f" t = {t:.4g}/{self.total_time:.4g} sqrt(d/g~)"
        if steps_per_s is not None:
            parts.append(f"{steps_per_s:.3g} steps/s")
        if steady is not None and not isinstance(steady, bool) and hasattr(steady, "steady"):
            t_steady = getattr(steady, "t_steady", t_steady)
            steady = bool(steady.steady)
        if steady is not None:
            if steady:
                parts.append("steady: yes" + (f" (t_s={t_steady:.4g})" if t_steady is not None else ""))
            else:
                parts.append("steady: not yet")
        now = self._clock() if now is None else now
        if self._t0_sim is not None and t > self._t0_sim and frac < 1.0:
            rate = (t - self._t0_sim) / max(now - self._t0_wall, 1e-9)
            parts.append(f"ETA {_fmt_duration((self.total_time - t) / rate)}")
        if extra:
            parts.append(extra)
        return " | ".join(parts)

    # --- output ---
    def update(self, t: float, steps_per_s: float | None = None, steady=None, extra: str = "", *,
               t_steady: float | None = None) -> None:
        """Report progress at simulated time ``t``.

        ``steady``: ``None`` (not shown), a bool, or a ``statistics.SteadyState``; ``t_steady`` is shown
        with "steady: yes" when known.  Rate-limited; cheap to call every step.
        """
        if self.closed:
            return
        now = self._clock()
        if self._t0_sim is None:
            self._t0_sim, self._t0_wall = float(t), now
        self._pending = (t, steps_per_s, steady, extra, t_steady)
        frac = self._fraction(t)
        if self.enabled:
            if now - self._last_render < self.min_interval and frac < 1.0:
                return
            self._render_bar(self.format(t, steps_per_s, steady, extra, t_steady, now))
            self._last_render = now
        else:
            if frac + 1e-12 < self._next_plain:
                return
            self._write_line(self.format(t, steps_per_s, steady, extra, t_steady, now), frac)

    def _render_bar(self, line: str) -> None:
        pad = max(self._last_len - len(line), 0)
        self.stream.write("\r" + line + " " * pad)
        self.stream.flush()
        self._last_len = len(line)
        self._last_line = line

    def _write_line(self, line: str, frac: float) -> None:
        self.stream.write(line + "\n")
        self.stream.flush()
        self._last_line = line
        self._last_fraction_printed = frac
        step = self.plain_step
        self._next_plain = (int(frac / step + 1e-9) + 1) * step if step > 0 else 0.0

    def close(self) -> None:
        """Show the final state and end the line (idempotent)."""
        if self.closed:
            return
        self.closed = True
        if self._pending is not None:
            t, sps, steady, extra, t_steady = self._pending
            line = self.format(t, sps, steady, extra, t_steady)
            if self.enabled:
                self._render_bar(line)
                self.stream.write("\n")
                self.stream.flush()
            elif self._last_fraction_printed < self._fraction(t):
                self._write_line(line, self._fraction(t))
        elif self.enabled:
            self.stream.flush()

    def __enter__(self) -> "ProgressBar":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ProgressReport:
    """The run loop's progress report as a plug-in (schedules.py): ``sim.progress.update(t, steps/s, steady,
    t_steady=...)`` at the coupling boundaries at least ``seconds`` of wall time apart, while ``sim.progress``
    is set (a ``ProgressBar`` or anything with that ``update``). ``start(sim)`` when a ``run()`` begins: the
    rate is steps per wall second since the previous report or that start."""

    def __init__(self, seconds: float = REPORT_SECONDS, clock: Callable[[], float] = time.monotonic):
        self.clock = clock
        self.schedule = WallTimeInterval(seconds, clock=clock)
        self.last_time = self.schedule.last
        self.last_step = 0

    def start(self, sim) -> None:
        self.last_time = self.schedule.last = self.clock()
        self.last_step = sim.step

    def report(self, sim) -> None:
        now = self.clock()
        rate = (sim.step - self.last_step) / max(now - self.last_time, 1e-12)
        sim.progress.update(sim.time, rate, sim.steady, t_steady=sim.t_steady)
        self.last_time, self.last_step = now, sim.step

    def callback(self) -> Callback:
        return Callback(self.report, self.schedule, name="progress", active=lambda sim: sim.progress is not None)
