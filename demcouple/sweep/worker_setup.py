"""Dask preload of a sweep's worker processes: Ctrl-C and SIGTERM never cost a point what it ran.

SIGTERM (a batch system ending the job, ``kill`` of the process group, a cluster scaling down), and SIGINT in a
worker of a cluster (Ctrl-C in the terminal of a ``dask worker``), mean the worker is going away, whether or not
the sweep process heard it too: the running point is asked to stop at its next coupling step with a checkpoint
(``tasks.stop_running_point``). If the sweep asked too, the point is reported interrupted; if only the worker is
ending, the point goes back to the scheduler, which gives it to another worker that resumes it from that
checkpoint. Once the point has returned (at most ``engine.STOP_GRACE`` seconds) the signal is delivered again to
the handler that was there before (the default ends the process; ``dask worker``'s closes the worker). Without a
running point it goes there at once.

The local cluster's workers (``tasks.LOCAL_WORKER_ENV`` in their environment) ignore SIGINT instead: a Ctrl-C in
the terminal reaches every process of the foreground group, and there the sweep process takes it, asks each
running point to stop at a checkpoint (``engine._stop_running``) and closes the cluster itself.

The local cluster preloads this module (``engine._start_cluster``); on a cluster give it to each worker:
``dask worker ADDRESS --nthreads 1 --preload demcouple.sweep.worker_setup`` (docs/sweeps.md).
"""
from __future__ import annotations

import os
import signal
import threading
import time

from demcouple.sweep import tasks
from demcouple.sweep.engine import STOP_GRACE

RESULT_SEND = 2.0  # [s] after the point returned, for its record to reach the scheduler before the worker ends
POLL = 0.1  # [s]


def dask_setup(worker) -> None:
    if threading.current_thread() is not threading.main_thread():
        return  # Python sets signal handlers in the main thread only
    ending = (signal.SIGTERM,) if os.environ.get(tasks.LOCAL_WORKER_ENV) == "1" else (signal.SIGTERM, signal.SIGINT)
    if signal.SIGINT not in ending:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    for sig in ending:
        previous = signal.getsignal(sig)
        signal.signal(sig, _term_handler(signal.SIG_DFL if previous is None else previous, worker))


def _term_handler(previous, worker=None):
    """The handler of a signal that ends the worker: stop the running point at a checkpoint, then hand the signal
    to ``previous``. ``worker``: the Dask worker, told to take no new task meanwhile (None: no Dask worker)."""

    def on_term(signum, frame) -> None:
        signal.signal(signum, previous)  # a second one goes there at once
        if not tasks.stop_running_point(signal.Signals(signum).name):
            os.kill(os.getpid(), signum)
            return
        threading.Thread(target=_pass_on_after_point, args=(signum, worker), name="demcouple-sigterm",
                         daemon=True).start()

    return on_term


def _stop_taking_tasks(worker) -> None:
    """Worker status ``closing_gracefully`` (on the worker's event loop): the scheduler sends it no new task, while
    the running one may still report (as ``Worker.close_gracefully`` begins)."""
    from distributed.core import Status

    if worker.status == Status.running or worker.status == Status.paused:
        worker.status = Status.closing_gracefully


def _pass_on_after_point(signum: int, worker=None) -> None:
    if worker is not None:
        try:
            worker.loop.add_callback(_stop_taking_tasks, worker)
        except Exception:  # noqa: BLE001 - a worker without a loop still gets its point stopped
            pass
    deadline = time.monotonic() + STOP_GRACE
    while tasks.point_running() and time.monotonic() < deadline:
        time.sleep(POLL)
    time.sleep(RESULT_SEND)
    os.kill(os.getpid(), signum)
