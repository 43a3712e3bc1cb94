"""What a Dask worker runs for a sweep: prepare one settled bed (``prepare_bed``), run one point (``run_point``).

Module-level functions, sent to the workers by reference (the workers import demcouple). Each returns a plain
record instead of raising, so that a failing point is reported with its reason and stops nothing else. A point's
run folder is an ordinary run folder (``demcouple.run``); ``point_state`` decides what a folder needs: nothing
(finished), ``resume`` from its checkpoint, or a ``fresh`` start.
"""
from __future__ import annotations

import json
import math
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

from demcouple.scene.overrides import flatten_keys

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 only
    import tomli as tomllib

__all__ = ["FINISHED_REASONS", "EVENT_TOPIC", "point_state", "finished", "prepare_bed", "run_point",
           "request_stop", "stop_running_point", "point_running", "scene_from_toml", "one_line"]

# summary.json stop_reason of a run that is finished ("duration" only once t_end reaches the scene's duration)
FINISHED_REASONS = ("duration", "target_rel_error", "max_wall_time")
EVENT_TOPIC = "demcouple-sweep"  # Dask event topic of the "a point started on a worker" messages
CHECKPOINTS = ("checkpoint.npz", "checkpoint.prev.npz")

_current_stop = None  # (sweep token, StopRequest) of the point this worker process runs now (request_stop)
_stop_sources: set[str] = set()  # who asked that point to stop: "sweep" (request_stop), "worker" (its SIGTERM)
_worker_ending = False  # this worker process got the signal that ends it (stop_running_point): it starts no point
LOCAL_WORKER_ENV = "DEMCOUPLE_SWEEP_LOCAL_WORKER"  # "1" in the local cluster's workers (engine._start_cluster)
SWEEP_STOP_WAIT = 5.0  # [s] a point the worker's SIGTERM stopped waits this long for the sweep's own request


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def scene_from_toml(text: str):
    """The Scene of a resolved scene TOML text (``Scene.to_toml``): the form in which points travel."""
    from demcouple.scene import scene_from_dict

    return scene_from_dict(tomllib.loads(text))


def _read_summary(run_dir: Path) -> dict | None:
    from demcouple.io.summary import read_summary_json

    try:
        return read_summary_json(run_dir / "summary.json")
    except (OSError, ValueError):
        return None


def finished(summary: dict | None, scene) -> bool:
    """Whether a run folder's summary says its run is finished for ``scene`` (a longer run.duration than the run
    reached means it is not: it resumes)."""
    if not summary:
        return False
    reason = summary.get("stop_reason")
    if reason == "duration":
        t_end = summary.get("t_end")
        duration = scene.run.duration
        return isinstance(t_end, (int, float)) and t_end >= duration - 1e-9 * duration
    return reason in FINISHED_REASONS


def _scene_difference(old, new) -> str | None:
    """The first key outside [run] in which two scenes differ, as 'key = old there, new here', else None."""
    a, b = old.to_dict(), new.to_dict()
    for d in (a, b):
        d.pop("run", None)
        d.pop("resolved", None)
    fa, fb = flatten_keys(a), flatten_keys(b)
    for key in list(fb) + [k for k in fa if k not in fb]:
        if fa.get(key, "(absent)") != fb.get(key, "(absent)"):
            return f"{key} = {fa.get(key, '(absent)')!r} there, {fb.get(key, '(absent)')!r} in the sweep"
    return None


def point_state(run_dir, scene) -> tuple[str, str]:
    """What a point's folder needs: ("done" | "resume" | "fresh" | "foreign", why).

    done: summary.json says the run finished (``finished``); resume: a checkpoint is there; fresh: no run, or one
    killed before its first checkpoint (its outputs are replaced); foreign: the folder holds a run of another scene
    (a key outside [run] differs: it is left alone and the point fails with the key named).
    """
    from demcouple import load_scene
    from demcouple.scene import SceneError

    run_dir = Path(run_dir)
    resolved = run_dir / "scene.resolved.toml"
    if not resolved.exists():
        return "fresh", ""
    try:
        old = load_scene(resolved)
    except SceneError as exc:
        return "foreign", f"{resolved} cannot be read as a scene ({exc}): remove the folder or choose another --out"
    diff = _scene_difference(old, scene)
    if diff:
        return "foreign", (f"{run_dir} holds a run of another scene ({diff}): remove the folder or choose another "
                           f"--out")
    if finished(_read_summary(run_dir), scene):
        return "done", ""
    if any((run_dir / name).exists() for name in CHECKPOINTS):
        return "resume", ""
    return "fresh", ""


def prepare_bed(scene_toml: str, name: str = "") -> dict:
    """Settle (or find in the cache) the bed of a scene, once for every point that shares its ``bed_key``
    (``name``: the bed's name in the sweep's progress).

    Returns {"ok": True, "cache": path, "reused": bool, "wall_s": ...} or {"ok": False, "reason": one line}.
    """
    t0 = time.monotonic()
    _announce(name, "bed")
    try:
        from demcouple.api import settle

        settled = settle(scene_from_toml(scene_toml))
        cache, reused = settled.cache, settled.reused
        return {"ok": True, "cache": str(cache), "reused": bool(reused), "wall_s": time.monotonic() - t0}
    except Exception as exc:
        return {"ok": False, "reason": one_line(exc), "wall_s": time.monotonic() - t0}


def _announce(name: str, event: str = "start") -> str:
    """Tell the sweep that point (or bed) ``name`` started (a Dask event); returns the worker's address ("" outside
    Dask)."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return ""
    try:
        worker.log_event(EVENT_TOPIC, {"event": event, "point": name, "worker": worker.address})
    except Exception:  # progress only: never fail a point for it
        pass
    return worker.address


def run_point(name: str, run_dir: str, scene_toml: str, bed: dict | None = None,
              running_dir: str | None = None, token: str = "", from_run: str | None = None,
              after: dict | None = None) -> dict:
    """Run one point into its folder: skip it if finished, resume it from its checkpoint, or start it afresh.

    ``bed``: the record of the ``prepare_bed`` task of the point's bed (None: none was needed). While it runs,
    ``running_dir/<name>.json`` says where (host, pid, worker). ``token``: the sweep invocation's, which
    ``request_stop`` must name. ``from_run``: the folder of the point it continues from ([sweep] continue_along;
    a fresh start begins from that run's final state, a resumed one from its own checkpoint); ``after``: that
    point's record (the Dask dependency; None when it had finished before this invocation): unless it is "done"
    this point does not run ("failed" or "interrupted" as the predecessor). Returns a record: point, status ("done",
    "failed", "interrupted"), reason, action ("done", "resume", "fresh", "foreign"), summary (summary.json or
    None), wall_s (this task's wall time [s]), worker.
    """
    global _current_stop
    if _worker_ending:  # a task that reached a worker on its way out: to another one
        raise _reschedule()
    t0 = time.monotonic()
    run_dir = Path(run_dir)
    record: dict[str, Any] = {"point": name, "status": "failed", "reason": "", "action": "", "summary": None,
                              "wall_s": math.nan, "worker": ""}
    marker = Path(running_dir) / f"{name}.json" if running_dir else None
    try:
        record["worker"] = _announce(name)
        if marker is not None:
            marker.parent.mkdir(parents=True, exist_ok=True)
            marker.write_text(json.dumps({"point": name, "host": socket.gethostname(), "pid": os.getpid(),
                                          "worker": record["worker"], "started": time.time()}))
        if bed is not None and not bed.get("ok", False):
            record["reason"] = f"bed preparation failed: {bed.get('reason', '?')}"
            return record
        if after is not None and after.get("status") != "done":
            previous = after.get("point", "?")
            if after.get("status") == "interrupted":
                record["status"] = "interrupted"
                record["reason"] = f"waits for {previous} (interrupted); run the sweep again to resume them"
            else:
                record["reason"] = f"not run: the point it continues from, {previous}, failed"
            return record
        import demcouple

        scene = scene_from_toml(scene_toml)
        state, why = point_state(run_dir, scene)
        record["action"] = state
        if state == "foreign":
            record["reason"] = why
            return record
        if state != "done":
            stop = demcouple.StopRequest()
            _stop_sources.clear()
            _current_stop = (token, stop)
            if _worker_ending:  # its signal came after the check above: the point must not start here
                raise _WorkerEnding()
            resume = state == "resume"
            demcouple.run(scene, run_dir, resume=resume, progress=False, force=True, stop=stop,
                          from_run=None if resume else from_run)
        record["status"] = "done"
    except Exception as exc:
        if isinstance(exc, _WorkerEnding) or (type(exc).__name__ == "RunInterrupted" and _only_the_worker_asked()):
            raise _reschedule() from None  # to another worker, which resumes it from the checkpoint just written
        if type(exc).__name__ == "RunInterrupted":
            record["status"] = "interrupted"
            record["reason"] = f"{one_line(exc)}; run the sweep again to resume it"
        else:
            record["reason"] = one_line(exc)
    finally:
        _current_stop = None
        if marker is not None:
            marker.unlink(missing_ok=True)
        record["summary"] = _read_summary(run_dir)
        record["wall_s"] = time.monotonic() - t0
    return record


def request_stop(reason: str = "SIGINT", token: str = "") -> bool:
    """Ask the point this worker process runs for the sweep ``token`` to stop at its next step with a checkpoint
    (``Client.run``; a point of another sweep on a shared cluster runs on)."""
    current = _current_stop
    if current is None or current[0] != token:
        return False
    _stop_sources.add("sweep")
    current[1].request(reason)
    return True


def stop_running_point(reason: str = "SIGTERM") -> bool:
    """Ask the point this worker process runs, of whatever sweep, to stop at its next step with a checkpoint: the
    worker itself is going away (``worker_setup``: SIGTERM). False when no point runs here.

    Unless the sweep asks too (a signal to the whole process group reaches both; ``SWEEP_STOP_WAIT``), the point
    then goes back to the scheduler (``distributed.Reschedule``), which gives it to another worker: a worker
    ended by its batch job costs the sweep nothing, and the sweep goes on."""
    global _worker_ending
    _worker_ending = True
    current = _current_stop
    if current is None:
        return False
    _stop_sources.add("worker")
    current[1].request(reason)
    return True


class _WorkerEnding(Exception):
    """The worker process got its ending signal before this point's run began."""


def _reschedule():
    """``distributed.Reschedule``: the scheduler gives the task to another worker (imported here: the workers
    have Dask, this module's other users need not)."""
    from distributed import Reschedule

    return Reschedule()


def _only_the_worker_asked() -> bool:
    """Whether the point stopped because its worker is ending while the sweep goes on (``stop_running_point``)."""
    if "worker" not in _stop_sources:
        return False
    deadline = time.monotonic() + SWEEP_STOP_WAIT
    while "sweep" not in _stop_sources and time.monotonic() < deadline:
        time.sleep(0.05)
    return "sweep" not in _stop_sources


def point_running() -> bool:
    """Whether this worker process is running a point now (its ``run_point`` has not returned)."""
    return _current_stop is not None
