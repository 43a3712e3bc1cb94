"""The default local Dask cluster: the points' summary.json numbers are bit-identical to running the same scenes one
by one with ``demcouple.run``; sweep.csv holds them in full precision; the analysis of the finished points runs."""
from __future__ import annotations

import json

import pytest
from sweep_helpers import FLUVIAL, TIMING_KEYS, TINY_SET, cli, read_csv

import demcouple
from demcouple.sweep import load_sweep

THETAS = [0.1, 0.2, 0.3]


@pytest.mark.slow
def test_local_cluster_points_equal_runs_one_by_one(tmp_path, write_sweep):
    beds = tmp_path / "beds"  # a fresh cache: the sweep settles the one bed the three points share
    extra = {"run.seed": 3, "run.snapshot_interval": 0.1, "run.bed_cache": str(beds)}
    path = write_sweep(grid={"physics.Theta": THETAS}, set=extra)
    out = tmp_path / "sweep"
    r = cli("sweep", path, "--out", out, "--workers", "2")
    assert r.returncode == 0, (r.stdout, r.stderr)
    assert "3 of 3 points finished" in r.stdout
    rows = read_csv(out / "sweep.csv")
    names = [p.name for p in load_sweep(path).points]
    assert [row["point"] for row in rows] == names == [f"Theta={t}" for t in THETAS]
    assert all(row["status"] == "done" and row["stop_reason"] == "duration" for row in rows)
    assert any((out / "analysis").iterdir())
    assert len(list(beds.glob("bed_*.npz"))) == 1  # settled once (the bed task), before the points
    for name in names:
        assert "settled bed reused from" in (out / "points" / name / "run.log").read_text()
    for theta, name, row in zip(THETAS, names, rows):
        # a cache of their own: the runs one by one settle their bed themselves (in this process)
        scene = demcouple.load_scene(FLUVIAL, {**TINY_SET, **extra, "physics.Theta": theta,
                                               "run.bed_cache": str(tmp_path / "beds_one_by_one")})
        alone = tmp_path / "one_by_one" / name
        demcouple.run(scene, alone, progress=False)
        swept = json.loads((out / "points" / name / "summary.json").read_text())
        single = json.loads((alone / "summary.json").read_text())
        assert set(swept) == set(single)
        for key in single:
            if key not in TIMING_KEYS:
                assert swept[key] == single[key], (name, key, swept[key], single[key])
        assert float(row["Q_star"]) == single["Q_star"] and float(row["M_star"]) == single["M_star"]
        assert float(row["physics.Theta"]) == theta


@pytest.mark.slow
def test_a_failing_point_is_reported_and_the_others_finish(tmp_path, write_sweep):
    path = write_sweep(grid={"physics.Theta": THETAS})
    out = tmp_path / "sweep"
    (out / "points").mkdir(parents=True)
    (out / "points" / "Theta=0.2").write_text("a file where the run folder should be")  # fails on the worker
    other = demcouple.load_scene(FLUVIAL, {"physics.Theta": 0.5})
    (out / "points" / "Theta=0.3").mkdir()
    (out / "points" / "Theta=0.3" / "scene.resolved.toml").write_text(other.to_toml())  # another scene's run
    r = cli("sweep", path, "--out", out, "--workers", "1", "--no-analysis")
    assert r.returncode == 3, (r.stdout, r.stderr)
    rows = {row["point"]: row for row in read_csv(out / "sweep.csv")}
    assert rows["Theta=0.1"]["status"] == "done" and rows["Theta=0.1"]["Q_star"]
    assert rows["Theta=0.2"]["status"] == "failed" and "RunFolderError" in rows["Theta=0.2"]["reason"]
    assert rows["Theta=0.3"]["status"] == "failed" and "another scene" in rows["Theta=0.3"]["reason"]
    assert "physics.Theta" in rows["Theta=0.3"]["reason"]
    assert "FAILED Theta=0.2" in r.stderr and "FAILED Theta=0.3" in r.stderr
    assert (out / "points" / "Theta=0.3" / "scene.resolved.toml").read_text() == other.to_toml()  # left alone


@pytest.mark.slow
@pytest.mark.parametrize("signame, status", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_to_the_group_stops_the_running_points_at_a_checkpoint(tmp_path, write_sweep, signame, status):
    """SIGINT to the whole process group (what Ctrl-C in a terminal does): the workers ignore it, the sweep asks
    the running points to stop with a checkpoint, writes sweep.csv and exits 130; the points then resume.
    SIGTERM to the group (a batch system ending the job, ``kill -TERM -- -PGID``): the sweep does the same and
    exits 143, and the workers, which get it too, stop their point at a checkpoint before they end
    (sweep/worker_setup.py) instead of dying with it."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from sweep_helpers import ROOT

    from demcouple.sweep.tasks import point_state

    path = write_sweep(grid={"physics.Theta": THETAS}, set={"run.duration": 200.0})
    out = tmp_path / "sweep"
    sweep = subprocess.Popen([sys.executable, "-m", "demcouple", "sweep", str(path), "--out", str(out),
                              "--workers", "2", "--no-analysis"], cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and sweep.poll() is None:
            running = list((out / ".running").glob("*.json")) if (out / ".running").exists() else []
            if len(running) == 2 and all((out / "points" / p.stem / "run.h5").exists() for p in running):
                break
            time.sleep(0.5)
        time.sleep(3.0)
        assert sweep.poll() is None, sweep.communicate()
        os.killpg(sweep.pid, getattr(signal, signame))  # the group of the sweep this test started, its workers inside
        stdout, stderr = sweep.communicate(timeout=200)
    finally:
        if sweep.poll() is None:
            os.killpg(sweep.pid, signal.SIGKILL)
            sweep.wait()
    assert sweep.returncode == status, (stdout, stderr)
    rows = read_csv(out / "sweep.csv")
    assert len(rows) == 2 and all(row["status"] == "interrupted" for row in rows), rows
    for point in load_sweep(path).points:
        folder = out / "points" / point.name
        if point.name in {row["point"] for row in rows}:
            summary = json.loads((folder / "summary.json").read_text())
            assert summary["stop_reason"] == signame and 0 < summary["t_end"] < 200
            assert point_state(folder, point.scene)[0] == "resume"
        else:
            assert not (folder / "run.h5").exists()  # the waiting point never started


def test_a_point_whose_run_is_gone_loses_its_old_row_until_it_runs_again():
    from demcouple.sweep.engine import kept_rows

    previous = {"a": {"point": "a", "status": "done", "Q_star": 0.2},  # folder deleted since: no run here
                "b": {"point": "b", "status": "interrupted"},  # resumes from its checkpoint: keeps its row
                "c": {"point": "c", "status": "done"}}  # finished: not to run
    kept = kept_rows(["a", "b"], {"a"}, previous)
    assert kept == {"b": previous["b"]} and kept["b"] is not previous["b"]


def test_a_sweep_over_some_points_keeps_the_rows_of_the_others(tmp_path):
    from demcouple.sweep.engine import other_points_rows

    (tmp_path / "b").mkdir()
    previous = {"a": {"point": "a", "status": "done"},  # in this sweep: its row is this invocation's to write
                "b": {"point": "b", "status": "failed", "reason": "overlap"},  # another sweep's, folder here
                "c": {"point": "c", "status": "done"}}  # another sweep's, folder deleted: its run is gone
    kept = other_points_rows(previous, ["a"], tmp_path)
    assert kept == [previous["b"]] and kept[0] is not previous["b"]


def test_a_restore_only_sweep_over_some_points_leaves_the_failure_row_of_another_in_sweep_csv(tmp_path, write_sweep):
    out = tmp_path / "sweep"
    (out / "points" / "Theta=0.5").mkdir(parents=True)  # a point of a larger campaign that failed in its folder
    (out / "sweep.csv").write_text("point,physics.Theta,status,reason\nTheta=0.5,0.5,failed,overlap too large\n")
    (tmp_path / "archive").mkdir()
    r = cli("sweep", write_sweep(grid={"physics.Theta": [0.1, 0.2]}), "--out", out, "--archive", tmp_path / "archive",
            "--restore-only")
    assert r.returncode in (0, 3), (r.stdout, r.stderr)
    rows = {row["point"]: row for row in read_csv(out / "sweep.csv")}
    assert rows["Theta=0.5"]["status"] == "failed" and rows["Theta=0.5"]["reason"] == "overlap too large"


@pytest.mark.slow
def test_points_start_in_the_order_the_sweep_lists_them(tmp_path, write_sweep):
    """One worker, five points listed out of numeric order: they start in the listed order (a Dask priority;
    without it a measured sweep of six ran them as 1, 5, 6, 3, 2, 4), so a campaign stopped midway has run
    its first-listed points."""
    thetas = [0.3, 0.1, 0.25, 0.15, 0.2]
    out = tmp_path / "sweep"
    r = cli("sweep", write_sweep(grid={"physics.Theta": thetas}), "--out", out, "--workers", "1", "--no-analysis")
    assert r.returncode == 0, (r.stdout, r.stderr)
    started = sorted(thetas, key=lambda t: (out / "points" / f"Theta={t}" / "scene.resolved.toml").stat().st_mtime_ns)
    assert started == thetas
