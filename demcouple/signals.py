"""SIGINT/SIGTERM as an exception, for commands that are not one simulation (``demcouple sweep``, the campaign
scripts in ``benchmarks/``).

A single run catches the signals itself and stops at a checkpoint (``cli._run``, ``api.StopRequest``). A sweep's
process runs no simulation: there the signal must unwind the sweep engine, which then asks every running point
to stop at a checkpoint (``sweep.engine._stop_running``). Python turns SIGINT into KeyboardInterrupt but leaves
SIGTERM (what a batch system or ``kill`` sends) at its default, which ends the process at once and loses what
the running points computed since their last checkpoint: ``raise_on_signals`` makes both raise ``Interrupted``.
"""
from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager

EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}  # 128 + signal number, the shell's convention
SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived (``reason``: its name). A BaseException, so that ``except Exception`` clauses on
    the way up do not swallow it (as KeyboardInterrupt)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def _raise_interrupted(signum, frame) -> None:
    raise Interrupted(signal.Signals(signum).name)


@contextmanager
def raise_on_signals():
    """Inside the block SIGINT and SIGTERM raise ``Interrupted`` (main thread only: elsewhere Python cannot set
    handlers, and the block runs unchanged); the handlers before are restored at its end."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {sig: signal.signal(sig, _raise_interrupted) for sig in SIGNALS}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def main_stopping_points(main, argv=None, name: str = "") -> int:
    """Run a campaign script's ``main(argv)`` with ``raise_on_signals``; an interrupt ends it with one line and
    exit status 130/143 (the running points stopped at a checkpoint: the same command resumes them)."""
    try:
        with raise_on_signals():
            return main(argv)
    except Interrupted as exc:
        print(f"{name or 'demcouple'}: interrupted by {exc.reason}; the running points stopped at a checkpoint: "
              "run the same command again to resume them", file=sys.stderr)
        return EXIT_SIGNAL[exc.reason]
