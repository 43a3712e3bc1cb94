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
def test_local_cluster_points_equal_runs_one_by_one(tmp_path, write_sweep, bed_cache):
    extra = {"run.seed": 3, "run.snapshot_interval": 0.1}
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
    for theta, name, row in zip(THETAS, names, rows):
        scene = demcouple.load_scene(FLUVIAL, {**TINY_SET, **extra, "run.bed_cache": bed_cache,
                                               "physics.Theta": theta})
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
