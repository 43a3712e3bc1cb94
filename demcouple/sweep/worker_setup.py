"""Dask preload of the local cluster's worker processes: they ignore SIGINT.

A Ctrl-C in the terminal reaches every process of the foreground group, the workers too; without this they die at
once and their points lose what they ran since their last checkpoint. The sweep process itself takes the signal
and asks each running point to stop at its next coupling step with a checkpoint (``engine._stop_running``).
"""
from __future__ import annotations

import signal
import threading


def dask_setup(worker) -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
