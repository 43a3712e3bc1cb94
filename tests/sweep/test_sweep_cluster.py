"""A real Dask cluster on loopback: a ``dask scheduler`` process and two ``dask worker --nthreads 1 --preload
demcouple.sweep.worker_setup`` processes started (and stopped) by the test, as docs/sweeps.md tells a cluster user
to start them. Three tiny points run and a second invocation skips them; a worker killed (SIGKILL) mid-point has
that point resumed from its checkpoint on the other worker, once in sweep.csv; a worker ended by SIGTERM (a batch
job at its wall time) first stops its point at a checkpoint, which the other worker resumes."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from sweep_helpers import ROOT, cli, read_csv

pytest.importorskip("distributed")


def _stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=20)


@pytest.fixture
def loopback_cluster(tmp_path):
    """(scheduler address, [worker processes]) of a scheduler and two single-thread workers on 127.0.0.1."""
    from distributed import Client

    info = tmp_path / "scheduler.json"
    logs = open(tmp_path / "cluster.log", "w")
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(info)], cwd=ROOT, stdout=logs,
                              stderr=subprocess.STDOUT)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        workers = [subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                                     "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}",
                                     "--preload", "demcouple.sweep.worker_setup"],
                                    cwd=ROOT, stdout=logs, stderr=subprocess.STDOUT) for i in range(2)]
        procs += workers
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield address, workers
    finally:
        _stop(procs[::-1])
        logs.close()


@pytest.mark.slow
def test_three_points_run_then_a_second_invocation_skips_them(tmp_path, write_sweep, loopback_cluster):
    address, _ = loopback_cluster
    path = write_sweep(grid={"physics.Theta": [0.1, 0.2, 0.3]})
    out = tmp_path / "sweep"
    r = cli("sweep", path, "--out", out, "--scheduler", address, "--no-analysis")
    assert r.returncode == 0, (r.stdout, r.stderr)
    rows = read_csv(out / "sweep.csv")
    assert [row["point"] for row in rows] == ["Theta=0.1", "Theta=0.2", "Theta=0.3"]
    assert all(row["status"] == "done" and row["Q_star"] for row in rows)
    h5 = {p: (out / "points" / p / "run.h5").stat().st_mtime_ns for p in (row["point"] for row in rows)}
    again = cli("sweep", path, "--out", out, "--scheduler", address, "--no-analysis")
    assert again.returncode == 0, (again.stdout, again.stderr)
    assert "3 of 3 points already finished (skipped)" in again.stderr
    assert "points to run" not in again.stderr
    assert {p: (out / "points" / p / "run.h5").stat().st_mtime_ns for p in h5} == h5  # not run again
    assert read_csv(out / "sweep.csv") == rows


def _signal_a_worker_mid_point(tmp_path, write_sweep, address, workers, sig, checkpoint_interval, ready):
    """Run three 40-time-unit points on the loopback cluster, send ``sig`` to the worker running a point once
    ``ready(folder)`` holds for its folder, and let the sweep finish. Returns (duration, the point's folder): the
    sweep exited 0 with every point done once in sweep.csv."""
    pids = {w.pid for w in workers}
    # long enough that a fast, idle CPU cannot finish all three points between two polls (at 6 time units a
    # point took ~1 s there and the poll below missed every running one)
    duration = 40.0
    path = write_sweep(grid={"physics.Theta": [0.1, 0.2, 0.3]},
                       set={"run.duration": duration, "run.checkpoint_interval": checkpoint_interval})
    out = tmp_path / "sweep"
    sweep = subprocess.Popen([sys.executable, "-m", "demcouple", "sweep", str(path), "--out", str(out),
                              "--scheduler", address, "--no-analysis"], cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    hit = None
    try:
        deadline = time.monotonic() + 400
        while hit is None and time.monotonic() < deadline and sweep.poll() is None:
            for marker in (out / ".running").glob("*.json") if (out / ".running").exists() else ():
                try:
                    info = json.loads(marker.read_text())
                except (OSError, ValueError):
                    continue
                folder = out / "points" / info["point"]
                if info["pid"] in pids and ready(folder) and not (folder / "summary.json").exists():
                    os.kill(info["pid"], sig)  # one of the two workers this test started
                    hit = info["point"]
                    break
            time.sleep(0.05)
        assert hit is not None, "no point was seen running (with what ready() asks)"
        stdout, stderr = sweep.communicate(timeout=600)
    finally:
        if sweep.poll() is None:
            sweep.kill()
            sweep.wait()
    assert sweep.returncode == 0, (stdout, stderr)
    rows = read_csv(out / "sweep.csv")
    assert sorted(row["point"] for row in rows) == ["Theta=0.1", "Theta=0.2", "Theta=0.3"]  # none lost or twice
    assert all(row["status"] == "done" and row["stop_reason"] == "duration" for row in rows)
    return duration, out / "points" / hit


@pytest.mark.slow
def test_a_worker_killed_mid_point_has_its_point_resumed_once(tmp_path, write_sweep, loopback_cluster):
    duration, folder = _signal_a_worker_mid_point(tmp_path, write_sweep, *loopback_cluster, signal.SIGKILL, 0.5,
                                                  lambda folder: (folder / "checkpoint.npz").exists())
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["stop_reason"] == "duration" and summary["t_end"] >= duration * (1 - 1e-9)
    assert "resuming from checkpoint" in (folder / "run.log").read_text()


@pytest.mark.slow
def test_a_worker_ended_by_sigterm_checkpoints_its_point_for_the_other_worker(tmp_path, write_sweep,
                                                                              loopback_cluster):
    """No periodic checkpoint (run.checkpoint_interval far above the run): the only checkpoint the other worker
    can resume from is the one written when SIGTERM arrived, at t > 0; the sweep goes on and finishes."""
    import re

    duration, folder = _signal_a_worker_mid_point(tmp_path, write_sweep, *loopback_cluster, signal.SIGTERM, 1e6,
                                                  lambda folder: (folder / "run.h5").exists())
    log = (folder / "run.log").read_text()
    resumed = re.findall(r"resuming from checkpoint.npz at t = ([0-9.eE+-]+)", log)
    assert len(resumed) == 1 and 0 < float(resumed[0]) < duration, log
