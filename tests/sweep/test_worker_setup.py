"""The SIGTERM handler of a sweep's worker processes (demcouple/sweep/worker_setup.py): the running point stops at
a checkpoint before the worker ends."""
from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from demcouple.api import StopRequest
from demcouple.sweep import tasks, worker_setup


def test_a_worker_sigterm_stops_the_running_point_then_passes_the_signal_on(monkeypatch):
    """The handler asks the running point to stop (its StopRequest gets the reason), keeps the process alive
    while the point runs, then delivers SIGTERM again to the handler that was there before."""
    kills = []
    monkeypatch.setattr(worker_setup.os, "kill", lambda pid, sig: kills.append((pid, sig)))
    monkeypatch.setattr(worker_setup, "RESULT_SEND", 0.0)
    monkeypatch.setattr(worker_setup, "POLL", 0.01)

    def previous(signum, frame):  # stands for Dask's or the default handler
        pass

    stop = StopRequest()
    monkeypatch.setattr(tasks, "_current_stop", ("another sweep's token", stop))  # any sweep's point stops
    monkeypatch.setattr(tasks, "_worker_ending", False)
    original = signal.getsignal(signal.SIGTERM)
    try:
        worker_setup._term_handler(previous)(signal.SIGTERM, None)
        assert stop.reason == "SIGTERM"
        assert signal.getsignal(signal.SIGTERM) is previous  # a second SIGTERM goes there at once
        time.sleep(0.2)
        assert kills == []  # the point has not returned yet
        tasks._current_stop = None  # run_point returned (its record goes to the scheduler)
        deadline = time.monotonic() + 5.0
        while not kills and time.monotonic() < deadline:
            time.sleep(0.01)
        assert kills == [(os.getpid(), signal.SIGTERM)]
        assert tasks._worker_ending  # a task that reaches this worker now goes to another one
    finally:
        signal.signal(signal.SIGTERM, original)
        for t in threading.enumerate():
            if t.name == "demcouple-sigterm":
                t.join(timeout=5.0)


def test_a_worker_sigterm_without_a_running_point_passes_on_at_once(monkeypatch):
    kills = []
    monkeypatch.setattr(worker_setup.os, "kill", lambda pid, sig: kills.append((pid, sig)))
    monkeypatch.setattr(tasks, "_current_stop", None)
    monkeypatch.setattr(tasks, "_worker_ending", False)
    original = signal.getsignal(signal.SIGTERM)
    try:
        worker_setup._term_handler(signal.SIG_DFL)(signal.SIGTERM, None)
        assert kills == [(os.getpid(), signal.SIGTERM)]
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    finally:
        signal.signal(signal.SIGTERM, original)


def test_the_local_clusters_workers_ignore_ctrl_c_and_a_clusters_workers_checkpoint_on_it(monkeypatch):
    original = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        monkeypatch.setenv(tasks.LOCAL_WORKER_ENV, "1")
        worker_setup.dask_setup(None)
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN  # the sweep process takes the terminal's Ctrl-C
        assert callable(signal.getsignal(signal.SIGTERM))
        for sig, handler in original.items():
            signal.signal(sig, handler)
        monkeypatch.delenv(tasks.LOCAL_WORKER_ENV)
        worker_setup.dask_setup(None)
        assert all(callable(signal.getsignal(sig)) and signal.getsignal(sig) is not original[sig]
                   for sig in (signal.SIGINT, signal.SIGTERM))
    finally:
        for sig, handler in original.items():
            signal.signal(sig, handler)


def test_a_point_goes_back_to_the_scheduler_only_when_its_worker_alone_asked(monkeypatch):
    monkeypatch.setattr(tasks, "SWEEP_STOP_WAIT", 0.05)
    for sources, alone in (({"worker"}, True), ({"worker", "sweep"}, False), ({"sweep"}, False), (set(), False)):
        monkeypatch.setattr(tasks, "_stop_sources", set(sources))
        assert tasks._only_the_worker_asked() is alone, sources


def test_a_worker_on_its_way_out_sends_a_new_point_back_to_the_scheduler(monkeypatch):
    from distributed import Reschedule

    monkeypatch.setattr(tasks, "_worker_ending", True)
    with pytest.raises(Reschedule):
        tasks.run_point("Theta=0.1", "/nonexistent/points/Theta=0.1", "")
