"""``--archive``: finished points' small files kept in a folder that survives a fresh machine; the same command on a
fresh out folder restores them instead of running them (docs/sweeps.md, 'Campaigns across machines')."""
from __future__ import annotations

import json
import shutil

import pytest
from sweep_helpers import FLUVIAL, cli, read_csv

import demcouple
from demcouple.sweep import load_sweep, run_sweep
from demcouple.sweep.archive import ARCHIVED_FILES, CHECKPOINT, MARKER

THETAS = [0.1, 0.2]
SERIES = '[sweep]\ncontinue_along = "physics.Theta"\n'


@pytest.mark.slow
def test_a_deleted_out_folder_is_restored_from_the_archive(tmp_path, write_sweep):
    path = write_sweep(grid={"physics.Theta": THETAS}, set={"run.snapshot_interval": 0.25})  # for the analysis
    out, archive = tmp_path / "sweep", tmp_path / "archive"
    r = cli("sweep", path, "--out", out, "--archive", archive, "--workers", "1")
    assert r.returncode == 0, (r.stdout, r.stderr)
    names = [p.name for p in load_sweep(path).points]
    for name in names:
        assert sorted(f.name for f in (archive / name).iterdir()) == sorted(ARCHIVED_FILES)  # no series: no checkpoint
        # committed and read on other machines: no line names this machine's bed cache
        assert "bed_cache" not in (archive / name / "scene.resolved.toml").read_text()
    first = read_csv(out / "sweep.csv")
    shutil.rmtree(out)  # a fresh machine: only the archive is left
    r = cli("sweep", path, "--out", out, "--archive", archive, "--workers", "1")
    assert r.returncode == 0, (r.stdout, r.stderr)
    assert "2 restored from the archive" in r.stdout and "points to run" not in r.stderr  # no point ran
    assert "have only their summaries" in r.stderr
    again = read_csv(out / "sweep.csv")
    assert list(again[0]) == list(first[0])  # the same columns in the same order
    for before, after in zip(first, again):
        assert {k: v for k, v in before.items() if k != "wall_s"} == {k: v for k, v in after.items() if k != "wall_s"}
    for name in names:
        folder = out / "points" / name
        assert (folder / MARKER).exists() and not (folder / "run.h5").exists()
    r = cli("sweep", path, "--out", out, "--archive", archive, "--workers", "1", "--no-analysis")  # then: skipped
    assert r.returncode == 0 and "2 skipped" in r.stdout, (r.stdout, r.stderr)
    # --restore-only: a campaign's tables from its archive while a point is still to run; that point is not run
    shutil.rmtree(out)
    shutil.rmtree(archive / names[1])
    r = cli("sweep", path, "--out", out, "--archive", archive, "--restore-only", "--no-analysis")
    assert r.returncode == 0 and "1 restored from the archive, 1 not run" in r.stdout, (r.stdout, r.stderr)
    assert "points to run" not in r.stderr and not (out / "points" / names[1]).exists()
    assert r.stderr.splitlines()[-1].endswith("1/2 done, 0 running, 0 failed, 0 waiting, 1 not run (restore only)")
    assert [row["point"] for row in read_csv(out / "sweep.csv")] == [names[0]]


@pytest.mark.slow
def test_an_archived_copy_of_another_scene_is_not_restored(tmp_path, write_sweep):
    path = write_sweep(grid={"physics.Theta": [0.1]})
    out, archive = tmp_path / "sweep", tmp_path / "archive"
    (point,) = load_sweep(path).points
    other = demcouple.load_scene(FLUVIAL, {"physics.Theta": 0.5})
    (archive / point.name).mkdir(parents=True)
    (archive / point.name / "scene.resolved.toml").write_text(other.to_toml())
    (archive / point.name / "summary.json").write_text(json.dumps({"stop_reason": "max_wall_time"}))
    result = run_sweep(load_sweep(path), out, workers=1, analysis=False, progress=None, archive=archive)
    assert result.done == [point.name] and not result.restored
    assert (out / "points" / point.name / "run.h5").exists()  # it ran
    archived = demcouple.load_scene(archive / point.name / "scene.resolved.toml")  # and replaced the copy
    assert archived.physics.Theta == 0.1


def _series(tmp_path, write_sweep):
    """A two-point continue_along series: (sweep, first point, its successor, out dir, archive dir)."""
    sweep = load_sweep(write_sweep(grid={"physics.Theta": [0.2, 0.3]}, set={"domain.height": 40.0}, text=SERIES))
    (start,) = [p.name for p in sweep.points if p.previous is None]
    (successor,) = [p.name for p in sweep.points if p.previous is not None]
    return sweep, start, successor, tmp_path / "sweep", tmp_path / "archive"


@pytest.mark.slow
def test_a_series_checkpoint_is_archived_while_a_successor_needs_it(tmp_path, write_sweep):
    sweep, start, successor, out, archive = _series(tmp_path, write_sweep)
    (out / "points").mkdir(parents=True)
    (out / "points" / successor).write_text("a file where the run folder should be")  # the successor fails
    result = run_sweep(sweep, out, workers=1, analysis=False, progress=None, archive=archive)
    assert result.done == [start] and result.failed == [successor]
    assert (archive / start / CHECKPOINT).exists()  # needed: its successor has not finished
    shutil.rmtree(out)  # a fresh machine
    result = run_sweep(sweep, out, workers=1, analysis=False, progress=None, archive=archive)
    assert result.restored == [start] and result.done == [successor], result.rows
    summary = json.loads((out / "points" / successor / "summary.json").read_text())
    assert summary["continued_from"]["path"] == str((out / "points" / start).resolve())
    assert not (archive / start / CHECKPOINT).exists()  # every successor finished: removed
    assert sorted(f.name for f in (archive / successor).iterdir()) == sorted(ARCHIVED_FILES)


@pytest.mark.slow
def test_a_restored_predecessor_without_checkpoint_is_run_again(tmp_path, write_sweep):
    sweep, start, successor, out, archive = _series(tmp_path, write_sweep)
    run_sweep(sweep, out, workers=1, analysis=False, progress=None, archive=archive)
    shutil.rmtree(archive / successor)  # the successor's copy lost: it must run, its predecessor's checkpoint gone
    shutil.rmtree(out)
    result = run_sweep(sweep, out, workers=1, analysis=False, progress=None, archive=archive)
    assert not result.restored and sorted(result.done) == sorted([start, successor]) and not result.failed
