"""The sweep engine on Dask distributed: beds first, then the points, ``sweep.csv`` as they finish, the analysis.

``run_sweep(sweep, out_dir)`` lays out ``OUT/points/<name>/`` (ordinary run folders), ``OUT/sweep.csv``
(``table.py``) and ``OUT/analysis/`` (``postprocess.analyze`` of the finished points). Points whose folder says
finished are skipped without a cluster; the others go to Dask: a local cluster by default (one worker process per
core, one thread each, so Numba kernels do not fight), or the scheduler at ``scheduler`` ("tcp://host:port", any
cluster Dask runs on; the workers must see OUT and the bed cache on a shared file system). One ``prepare_bed`` task
per distinct ``bed.bed_key`` runs first, the points of that bed after it (the bed cache is written atomically, so
the points then read it instead of settling it again). Points carry a Dask priority in the order the sweep lists
them: one worker runs them in that order; with several, Dask's placement and work stealing interleave them, so
the order is a preference (docs/sweeps.md). A worker that dies mid-point has its point rescheduled by Dask on
another worker, where it resumes from its checkpoint (or starts afresh when it had none); a point that
fails is reported with its reason and stops nothing else. With ``[sweep] continue_along`` a point of a series is
submitted with its predecessor's task as an argument, so that Dask starts it only once that one has finished (a
predecessor that failed or was interrupted leaves it not run); it starts from the predecessor's folder
(``run_point``'s ``from_run``) and needs no bed. Progress (done / running / failed, ETA) goes to
``progress`` (stderr) one line per change. With ``archive`` (``--archive ARCHIVE``, ``archive.py``) each point that
finishes is copied to ``ARCHIVE/<name>/`` (summary.json, scene.resolved.toml; its checkpoint.npz while a point
continuing from it has not finished), and a point whose folder is missing but whose archived copy fits its scene is
restored from there and counted as done (a restored predecessor without a checkpoint whose successor must run is
run again). sweep.csv keeps the rows of points outside this sweep whose folder is still in OUT/points (a sweep
over a subset of a campaign's points loses none of the others' rows, failures included).
"""
from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import shutil
import sys
import threading
import time
import uuid
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from demcouple.sweep import archive as archive_files
from demcouple.sweep import tasks
from demcouple.sweep.spec import Sweep, SweepError, SweepPoint
from demcouple.sweep.table import TABLE_NAME, read_table, summary_numbers, write_table

__all__ = ["SweepResult", "run_sweep", "default_workers", "POINTS_FOLDER", "ANALYSIS_FOLDER", "RUNNING_FOLDER"]

POINTS_FOLDER = "points"
ANALYSIS_FOLDER = "analysis"
RUNNING_FOLDER = ".running"  # <name>.json per point being run: host, pid, worker
STOP_GRACE = 120.0  # [s] how long an interrupted sweep waits for its running points to checkpoint and stop
SCHEDULER_TIMEOUT = "30s"  # how long to try to reach --scheduler
PROGRESS_HEARTBEAT = 60.0  # [s] a progress line at least this often while nothing changes


@dataclass
class SweepResult:
    """What a sweep did: ``rows`` (point name -> sweep.csv row), the names ``done``, ``failed``, ``skipped``
    (finished before this invocation), ``interrupted``, ``restored`` (from the archive), ``not_run`` (still to
    run, left so by ``restore_only``); ``analysis`` None (not run), True, or the reason it failed."""

    out_dir: Path
    rows: dict[str, dict] = field(default_factory=dict)
    done: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    interrupted: list[str] = field(default_factory=list)
    restored: list[str] = field(default_factory=list)  # restored from --archive: done, only their summaries here
    not_run: list[str] = field(default_factory=list)  # restore_only: the points neither finished nor archived
    analysis: Any = None

    @property
    def n_finished(self) -> int:
        """Points with a finished run's numbers now: run by this invocation, skipped, or restored."""
        return len(self.done) + len(self.skipped) + len(self.restored)


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def worker_environment(n_workers: int, cores: int | None = None) -> dict[str, str]:
    """Environment of the local cluster's worker processes: each worker's Numba pool gets its share of the cores
    (``NUMBA_NUM_THREADS`` = cores // workers, at least 1), so that ``numerics.threads = "auto"`` in n points at
    once does not put n × cores threads on the cores. A ``NUMBA_NUM_THREADS`` the user set is kept."""
    if os.environ.get("NUMBA_NUM_THREADS", "").strip():
        return {"NUMBA_NUM_THREADS": os.environ["NUMBA_NUM_THREADS"].strip()}
    cores = default_workers() if cores is None else cores
    return {"NUMBA_NUM_THREADS": str(max(1, cores // max(1, n_workers)))}


def _with_absolute_bed_cache(scene):
    """A relative run.bed_cache made absolute (the workers may start elsewhere); the trajectory is unchanged."""
    cache = scene.run.bed_cache
    if cache and not os.path.isabs(os.path.expanduser(cache)):
        return scene.replace(run={"bed_cache": str(Path(cache).resolve())})
    return scene


def _bed_group(scene) -> str | None:
    """The key of the settled bed a point's run starts from (None: run.settle = false, nothing to share)."""
    if not scene.run.settle:
        return None
    from demcouple.bed import bed_key

    text = json.dumps({"key": bed_key(scene), "cache": str(scene.run.bed_cache_path)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class _Progress:
    """Counts and the one-line progress report (thread-safe: Dask events arrive on the client's thread)."""

    def __init__(self, stream: TextIO | None, total: int, n_workers: int, skipped: int):
        self.stream, self.total, self.n_workers = stream, total, n_workers
        self.lock = threading.Lock()
        self.running: dict[str, str] = {}  # point -> worker address
        self.beds: dict[str, str] = {}  # bed being settled -> worker address
        self.beds_ended: set[str] = set()
        self.done = skipped
        self.failed = 0
        self.interrupted = 0
        self.not_run = 0  # restore_only: neither finished nor archived, so not run by this invocation
        self.walls: list[float] = []
        self.last_line = ""
        self.last_time = 0.0

    def started(self, name: str, worker: str = "") -> None:
        """A point started on ``worker``: a worker runs one point at a time (one thread), so a point still listed
        on it has ended (its result may reach the client a moment after this event)."""
        with self.lock:
            for table in (self.running, self.beds):
                for other, where in list(table.items()):
                    if worker and where == worker:
                        del table[other]
            self.running[name] = worker
        self.report()

    def bed_started(self, name: str, worker: str = "") -> None:
        with self.lock:
            if name not in self.beds_ended:  # the event may come after the task's result
                self.beds[name] = worker
        self.report()

    def bed_ended(self, name: str) -> None:
        with self.lock:
            self.beds_ended.add(name)
            self.beds.pop(name, None)

    def finished(self, name: str, status: str, wall: float) -> None:
        with self.lock:
            self.running.pop(name, None)
            if status == "done":
                self.done += 1
            elif status == "interrupted":
                self.interrupted += 1
            else:
                self.failed += 1
            if status == "done" and math.isfinite(wall):
                self.walls.append(wall)

    def say(self, text: str) -> None:
        if self.stream is not None:
            print(f"sweep: {text}", file=self.stream, flush=True)

    def report(self, force: bool = False) -> None:
        with self.lock:
            running = len(self.running)
            ended = self.done + self.failed + self.interrupted + self.not_run
            waiting = max(0, self.total - ended - running)
            line = f"{self.done}/{self.total} done, {running} running, {self.failed} failed, {waiting} waiting"
            if self.interrupted:
                line += f", {self.interrupted} interrupted"
            if self.not_run:
                line += f", {self.not_run} not run (restore only)"
            if self.beds:
                line += f", settling {len(self.beds)} bed{'s' if len(self.beds) > 1 else ''}"
            remaining = self.total - ended
            if self.walls and remaining:
                width = max(1, min(self.n_workers, remaining))
                eta = sum(self.walls) / len(self.walls) * remaining / width
                line += f", ETA {_duration(eta)}"
            now = time.monotonic()
            if not force and line == self.last_line and now - self.last_time < PROGRESS_HEARTBEAT:
                return
            self.last_line, self.last_time = line, now
        self.say(line)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}"


def _row(point: SweepPoint, record: dict, previous: dict | None = None) -> dict:
    row: dict[str, Any] = {"point": point.name, **point.values, "status": record["status"],
                           "reason": record.get("reason", ""), "wall_s": record.get("wall_s")}
    if previous and row["wall_s"] is None:  # skipped: the wall time of the invocation that ran it
        try:
            row["wall_s"] = float(previous.get("wall_s") or "nan")
        except ValueError:
            pass
    summary = record.get("summary") or {}
    row["stop_reason"] = summary.get("stop_reason")
    row.update(summary_numbers(summary))
    return row


def _series_depth(points: dict[str, SweepPoint], name: str) -> int:
    """How many predecessors a point has in its [sweep] continue_along series (0: it starts from its bed)."""
    depth, previous = 0, points[name].previous
    while previous is not None:
        depth, previous = depth + 1, points[previous].previous
    return depth


def _start_cluster(scheduler: str | None, workers: int | None):
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=SCHEDULER_TIMEOUT), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler there "
                             f"({tasks.one_line(exc)})") from None
    n_workers = workers or default_workers()
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                           env={**worker_environment(n_workers),  # the kernels' threads: the worker's share of cores
                                tasks.LOCAL_WORKER_ENV: "1"},  # their Ctrl-C is the sweep's (worker_setup)
                           dashboard_address=":0", silence_logs=logging.ERROR,  # any free port
                           preload=["demcouple.sweep.worker_setup"])  # Ctrl-C: the sweep stops them, at a checkpoint
    return Client(cluster), cluster


def kept_rows(todo: list[str], fresh: set[str], previous: dict[str, dict]) -> dict[str, dict]:
    """The sweep.csv rows of the invocation before that points still to run keep until they finish again: those
    whose run is still in their folder (an interrupted run, or one whose run.duration was raised). A point with
    no run here any more (its folder deleted; an archived copy is restored before this) loses its row: the row
    described a run that is gone, and an analysis of sweep.csv would take it for this scene's."""
    return {n: dict(previous[n]) for n in todo if n in previous and n not in fresh}


def other_points_rows(previous: dict[str, dict], names: Iterable[str], points_dir: Path) -> list[dict]:
    """The sweep.csv rows of points outside this sweep whose folder is still in ``points_dir``: a sweep run on a
    subset of a campaign's points (another file, or a benchmark asked for some of its knobs) keeps the rows of the
    others, their failures included, which no folder records. A row whose folder is gone is dropped (as in
    ``kept_rows``)."""
    inside = set(names)
    return [dict(row) for name, row in previous.items() if name not in inside and (points_dir / name).is_dir()]


def run_sweep(sweep: Sweep, out_dir, *, scheduler: str | None = None, workers: int | None = None,
              analysis: bool = True, progress: TextIO | None = sys.stderr, archive=None,
              restore_only: bool = False) -> SweepResult:
    """Run every point of ``sweep`` that is not finished into ``out_dir/points/<name>``; see the module docstring.

    ``archive``: a folder that keeps the finished points' small files across machines (module docstring).
    ``restore_only``: restore what the archive holds and run nothing (no cluster is started); the points still to
    run are ``result.not_run``: the tables of a campaign on a fresh clone, in seconds, while some points are left.

    Raises what interrupts it (KeyboardInterrupt, the CLI's signal exception) after asking the running points to
    stop at a checkpoint and writing sweep.csv.
    """
    out = Path(out_dir).resolve()
    points_dir, running_dir = out / POINTS_FOLDER, out / RUNNING_FOLDER
    points_dir.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(running_dir, ignore_errors=True)
    table = out / TABLE_NAME
    previous = read_table(table)
    result = SweepResult(out)
    points = {p.name: SweepPoint(p.name, p.values, _with_absolute_bed_cache(p.scene), p.previous)
              for p in sweep.points}
    order = list(points)

    others = other_points_rows(previous, order, points_dir)

    def save() -> None:
        write_table(table, [result.rows[n] for n in order if n in result.rows] + others, sweep.keys)

    prog = _Progress(progress, len(points), workers or 1, 0)
    todo: list[str] = []
    fresh: set[str] = set()  # todo points with no run of their own here (an archived copy may stand in)
    for name, point in points.items():
        state, why = tasks.point_state(points_dir / name, point.scene)
        if state == "done":
            summary = tasks._read_summary(points_dir / name)
            result.rows[name] = _row(point, {"status": "done", "wall_s": None, "summary": summary},
                                     previous.get(name))
            result.skipped.append(name)
        elif state == "foreign":
            result.rows[name] = _row(point, {"status": "failed", "reason": why, "wall_s": math.nan,
                                             "summary": None})
            result.failed.append(name)
        else:
            todo.append(name)
            if state == "fresh" and not (points_dir / name / "run.h5").exists():
                fresh.add(name)
    store = Path(archive).resolve() if archive is not None else None
    successors = {n: [m for m, p in points.items() if p.previous == n] for n in points}

    def is_finished(n: str) -> bool:
        return n in result.skipped or n in result.restored or n in result.done

    def needs_checkpoint(n: str) -> bool:  # a point continuing from n has not finished
        return any(not is_finished(s) for s in successors[n])

    def archive_point(n: str) -> None:
        try:
            archive_files.save(store, n, points_dir / n, needs_checkpoint(n))
            before = points[n].previous
            if before is not None and not needs_checkpoint(before):
                archive_files.drop_checkpoint(store, before)
        except OSError as exc:  # the archive is a copy: never fail the sweep for it
            prog.say(f"archive: cannot copy {n} to {store / n} ({tasks.one_line(exc)})")

    if store is not None:
        _restore(points, points_dir, store, todo, fresh, successors, previous, result, prog)
        for name in result.skipped + result.restored:  # what finished before --archive was given is kept too
            archive_point(name)
    result.rows.update(kept_rows(todo, fresh, previous))
    save()
    client = cluster = None
    prog.done = len(result.skipped) + len(result.restored)
    prog.failed = len(result.failed)
    if result.skipped:
        prog.say(f"{len(result.skipped)} of {len(points)} points already finished (skipped)")
    for name in result.failed:
        prog.say(f"FAILED {name}: {result.rows[name]['reason']}")
    futures: dict[Any, str] = {}
    token = uuid.uuid4().hex[:8]  # this invocation's: task keys, and the stop requests it may send
    if restore_only:
        result.not_run = list(todo)
        prog.not_run = len(todo)
        if todo:
            prog.say(f"{len(todo)} of {len(points)} points neither finished nor archived: not run (restore only)")
        todo = []
    try:
        if todo:
            client, cluster = _start_cluster(scheduler, workers)
            prog.n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            prog.say(f"{len(todo)} points to run on {prog.n_workers} Dask workers "
                     f"({'local cluster' if cluster is not None else scheduler})")

            def on_event(event) -> None:
                msg = event[1] if isinstance(event, (tuple, list)) and len(event) == 2 else event
                if not isinstance(msg, dict):
                    return
                if msg.get("event") == "start" and msg.get("point") in points:
                    prog.started(msg["point"], str(msg.get("worker", "")))
                elif msg.get("event") == "bed" and msg.get("point"):
                    prog.bed_started(msg["point"], str(msg.get("worker", "")))

            beds: dict[str, Any] = {}
            client.subscribe_topic(tasks.EVENT_TOPIC, on_event)
            # a worker runs its ready tasks in priority order, and without one in no order we control (a measured
            # 1-worker sweep ran its 6 points as 1, 5, 6, 3, 2, 4): a point listed earlier goes first, a bed
            # with the priority of its first point
            priority = {n: len(order) - k for k, n in enumerate(order)}
            for name in sorted(todo, key=lambda n: -priority[n]):
                group = None if points[name].previous else _bed_group(points[name].scene)  # a series' later
                if group is not None and group not in beds:  # points start from their predecessor, not a bed
                    beds[group] = client.submit(tasks.prepare_bed, points[name].scene.to_toml(), group,
                                                key=f"sweep-bed-{group}-{token}", pure=False,
                                                priority=priority[name])
                    beds[group].add_done_callback(lambda _f, g=group: prog.bed_ended(g))
            submitted: dict[str, Any] = {}
            for name in sorted(todo, key=lambda n: _series_depth(points, n)):  # a predecessor before its next
                previous = points[name].previous
                group = None if previous else _bed_group(points[name].scene)
                from_run = after = None
                if previous is not None:  # [sweep] continue_along: starts once its predecessor has finished
                    from_run = str(points_dir / previous)
                    after = submitted.get(previous) or ({"point": previous, "status": "failed",
                                                         "reason": result.rows[previous].get("reason", "")}
                                                        if previous in result.failed else None)
                fut = client.submit(tasks.run_point, name, str(points_dir / name), points[name].scene.to_toml(),
                                    beds.get(group), str(running_dir), token, from_run, after,
                                    key=f"sweep-point-{name}-{token}", pure=False, priority=priority[name])
                futures[fut] = name
                submitted[name] = fut
            prog.report(force=True)
            _collect(client, futures, points, result, prog, save, archive_point if store else None)
    except BaseException as exc:
        if client is not None and futures and not isinstance(exc, Exception):
            _stop_running(client, futures, points, result, prog, save, getattr(exc, "reason", "SIGINT"), token,
                          archive_point if store else None)
        raise
    finally:
        save()
        if client is not None:
            for fut in futures:
                fut.release()
            client.close()
        if cluster is not None:
            cluster.close()
    prog.report()
    if analysis:
        result.analysis = _analyze(sweep, out, result, prog)
    return result


def _record_of(fut) -> dict:
    if fut.status == "error":
        exc = fut.exception()
        reason = tasks.one_line(exc)
        if type(exc).__name__ == "KilledWorker":
            reason = f"the workers running it died repeatedly ({reason})"
        return {"status": "failed", "reason": reason, "wall_s": math.nan, "summary": None}
    if fut.status == "cancelled":
        return {"status": "failed", "reason": "cancelled", "wall_s": math.nan, "summary": None}
    return fut.result()


def _restore(points, points_dir: Path, store: Path, todo: list[str], fresh: set[str], successors, previous,
             result: SweepResult, prog: _Progress) -> None:
    """Restore from the archive every point to run whose folder holds no run of its own and whose archived copy
    fits its scene (removed from ``todo``, added to ``result.restored`` with its row). A point restored without a
    checkpoint.npz (now or by an earlier invocation) that a point still to run continues from is run again."""
    restorable: set[str] = set()
    for name in todo:
        fits, why = archive_files.archived_copy(store, name, points[name].scene)
        if fits and name in fresh:
            restorable.add(name)
        elif fits:
            prog.say(f"{name}: not restored from {store / name}: its folder holds a run of its own (run here)")
        elif why:
            prog.say(f"{name}: not restored from {store / name}: {why}; running it")

    def has_checkpoint(n: str) -> bool:
        return (points_dir / n / archive_files.CHECKPOINT).exists() or (
            n in restorable and archive_files.has_checkpoint(store, n))

    changed = True
    while changed:  # running a point again may need its own predecessor's checkpoint: until nothing changes
        changed = False
        must_run = set(todo) - restorable
        earlier = [s for s in result.skipped if archive_files.is_restored(points_dir / s)]
        for name in sorted(restorable) + earlier:
            waiting = [s for s in successors[name] if s in must_run]
            if waiting and not has_checkpoint(name):
                prog.say(f"{name}: restored without checkpoint.npz, which {waiting[0]} continues from: running it "
                         f"again")
                if name in restorable:
                    restorable.discard(name)
                else:  # its folder holds only the restored files
                    shutil.rmtree(points_dir / name)
                    result.skipped.remove(name)
                    del result.rows[name]
                    todo.append(name)
                changed = True
    for name in [n for n in todo if n in restorable]:
        archive_files.restore(store, name, points_dir / name)
        summary = tasks._read_summary(points_dir / name)
        row_before = previous.get(name) or {"wall_s": (summary or {}).get("wall_seconds")}  # the run's wall time
        result.rows[name] = _row(points[name], {"status": "done", "wall_s": None, "summary": summary}, row_before)
        result.restored.append(name)
        todo.remove(name)
    if result.restored:
        prog.say(f"{len(result.restored)} of {len(points)} points restored from the archive {store} (not run)")


def _take(fut, futures, points, result, prog, save, archive_point=None) -> None:
    name = futures[fut]
    record = _record_of(fut)
    if record.get("summary") is None:
        record["summary"] = tasks._read_summary(result.out_dir / POINTS_FOLDER / name)
    result.rows[name] = _row(points[name], record)
    status = record["status"]
    {"done": result.done, "interrupted": result.interrupted}.get(status, result.failed).append(name)
    prog.finished(name, status, record.get("wall_s", math.nan))
    save()
    if status == "done" and archive_point is not None:
        archive_point(name)
    if status == "done":
        s = record.get("summary") or {}
        q = s.get("Q_star")
        q_text = f"Q* = {q:.4g}, " if isinstance(q, (int, float)) else ""
        prog.say(f"done {name} ({q_text}{_duration(record.get('wall_s') or 0.0)})")
    else:
        prog.say(f"{'FAILED' if status == 'failed' else status} {name}: {record.get('reason', '')}")
    prog.report()


def _collect(client, futures, points, result, prog, save, archive_point=None) -> None:
    from distributed import wait

    pending = set(futures)
    while pending:
        try:
            done, pending = wait(pending, timeout=2.0, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        for fut in done:
            _take(fut, futures, points, result, prog, save, archive_point)
        if not done:
            try:
                prog.n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            except Exception:  # progress only
                pass
            prog.report()


def _stop_running(client, futures, points, result, prog, save, reason: str, token: str,
                  archive_point=None) -> None:
    """Ask every worker's running point to stop at a checkpoint; take what comes back within STOP_GRACE."""
    from distributed import wait

    prog.say(f"interrupted ({reason}): asking the running points to stop at a checkpoint (run the sweep again to "
             "resume them)")
    pending = [f for f in futures if not f.done()]
    with prog.lock:
        running = [f for f in pending if futures[f] in prog.running]
    try:
        client.cancel([f for f in pending if f not in running])  # queued points do not start
        client.run(tasks.request_stop, reason, token, wait=True)
        wait(running, timeout=STOP_GRACE)
    except TimeoutError:
        pass
    except BaseException:  # a second signal, or the cluster is gone: leave at once
        return
    done = [f for f in running if f.done()]
    for fut in done:
        if fut.status == "finished":
            _take(fut, futures, points, result, prog, save, archive_point)


def _analyze(sweep: Sweep, out: Path, result: SweepResult, prog: _Progress):
    """``postprocess.analyze`` of the finished points into OUT/analysis (True, or the reason it failed)."""
    done = [out / POINTS_FOLDER / n for n in (p.name for p in sweep.points)
            if result.rows.get(n, {}).get("status") == "done"]
    finished = [p for p in done if (p / "run.h5").exists()]
    summaries_only = [p.name for p in done if p not in finished]
    if summaries_only:  # restored from the archive: their numbers are in sweep.csv, their run.h5 is elsewhere
        prog.say(f"{len(summaries_only)} finished points have only their summaries (no run.h5), left out of the "
                 f"analysis: {', '.join(summaries_only)}")
    if not finished and summaries_only:
        return None
    if not finished:
        prog.say("no finished point: no analysis")
        return "no finished point"
    target = out / ANALYSIS_FOLDER
    prog.say(f"analysis of {len(finished)} finished points -> {target}")
    try:
        from postprocess import analyze

        analyze([str(p) for p in finished], str(target), echo=prog.say)
    except Exception as exc:
        reason = tasks.one_line(exc)
        prog.say(f"analysis failed: {reason}")
        return reason
    return True
