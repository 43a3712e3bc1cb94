"""docs/results/paper/ (issue 14): the committed analysis is reproducible from the committed per-run numbers, and
the sweep files hold the conditions the docs state.

- fit.json = ``paper_fit.fit_from_csv(runs.csv)`` number by number, and measurements.csv = the measurements
  table with the DEM numbers of runs.csv, in every results folder that has them (the campaign's and the pilot's);
- the sweep files load and run the paper's domain; the measurement sweep holds exactly the measured conditions
  (``measurements.dem_scene_overrides``).
"""
import math
import sys
import tomllib
from pathlib import Path

import pytest

from demcouple.sweep import load_sweep
from postprocess import measurements, paper_fit

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import paper  # noqa: E402

FOLDERS = [f for f in (paper.RESULTS, paper.RESULTS / "pilot") if (f / paper.RUNS_CSV).exists()]


def test_a_committed_analysis_exists():
    assert paper.RESULTS / "pilot" in FOLDERS, "docs/results/paper/pilot/runs.csv is missing: " \
                                              "run .venv/bin/python benchmarks/paper.py --pilot"


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda f: f.relative_to(ROOT).as_posix())
def test_fit_json_is_recomputed_from_runs_csv(folder):
    stored = paper_fit.read_fit_json(folder / "fit.json")
    rows = paper.fit_rows(paper_fit.read_runs_csv(folder / paper.RUNS_CSV), stored["options"]["min_runs"])
    again = paper_fit.fit_paper_models(rows, **stored["options"])
    # reproducible, not bit-identical across machines: a least-squares fit's last bits follow the BLAS's summation
    # order, and the ill-conditioned fits of a pilot amplify them; 1e-6 is 3 orders below every printed digit
    assert paper_fit.compare_fits(again, stored, rtol=1e-6, atol=1e-9) == []


@pytest.mark.parametrize("folder", FOLDERS, ids=lambda f: f.relative_to(ROOT).as_posix())
def test_measurements_csv_is_recomputed_from_runs_csv(folder):
    import csv

    table = paper.measurement_table(paper_fit.read_runs_csv(folder / paper.RUNS_CSV))
    with open(folder / "measurements.csv", newline="") as f:
        stored = list(csv.DictReader(f))
    assert list(stored[0])[:len(measurements.MEASUREMENT_COLUMNS)] == list(measurements.MEASUREMENT_COLUMNS)
    assert len(stored) == len(table)
    variants = [k for k in table[0] if k.startswith("Q_star_dem")]  # the DEM columns of every model variant
    assert [k for k in stored[0] if k.startswith("Q_star_dem")] == variants
    for mine, theirs in zip(table, stored):
        for key in list(measurements.MEASUREMENT_COLUMNS[1:]) + variants:
            a, b = float(mine[key]), float(theirs[key]) if theirs[key] != "" else math.nan
            assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-9), (key, mine["point"])


@pytest.mark.parametrize("path", sorted(paper.SWEEPS.glob("*.toml")), ids=lambda p: p.stem)
def test_sweep_files_load_and_run_the_papers_slab(path):
    sweep = load_sweep(path)
    assert len(sweep.points) >= 6
    for p in sweep.points:  # quasi-2D, 1181 d: the paper's domain (issue 14 item 1)
        assert p.scene.domain.dims == "quasi2d" and p.scene.domain.length == 1181.0
    continuation = tomllib.loads(path.read_text()).get("sweep", {}).get("continue_along")
    if min(p.scene.physics.s for p in sweep.points) >= 10:  # aeolian-like: series step down from saturation
        assert continuation == "physics.Theta"


def test_the_measurement_sweep_runs_the_measured_conditions():
    sweep = load_sweep(paper.SWEEPS / "measurements_creyssels2009.toml")
    wanted = sorted((o["physics.s"], o["physics.Ga"], o["physics.Theta"], o["physics.slope_deg"])
                    for o in map(measurements.dem_scene_overrides, measurements.load_dataset("creyssels2009")))
    got = sorted((p.scene.physics.s, p.scene.physics.Ga, p.scene.physics.Theta, p.scene.physics.slope_deg)
                 for p in sweep.points)
    assert got == wanted


def test_the_flume_sweep_runs_measured_continuous_conditions():
    """Every point of the MPM sweep is exactly one measured uniform-gravel run with Theta^alpha >= 2 Theta_t."""
    theta_t = measurements.THRESHOLDS["mpm1948"][0]
    measured = {(o["physics.s"], o["physics.Ga"], o["physics.Theta"], o["physics.slope_deg"]): m
                for m in measurements.load_dataset("mpm1948") for o in [measurements.dem_scene_overrides(m)]}
    sweep = load_sweep(paper.SWEEPS / "measurements_mpm1948.toml")
    got = [(p.scene.physics.s, p.scene.physics.Ga, p.scene.physics.Theta, p.scene.physics.slope_deg)
           for p in sweep.points]
    assert len(set(got)) == len(got) >= 6
    for key in got:
        assert key in measured and measured[key].Theta_alpha >= 2 * theta_t, key
    assert len({measured[k].group for k in got}) == 2  # both grain sizes


def test_a_measured_theta_series_is_a_group_of_the_fit_and_single_measured_points_are_not():
    """fit_rows: the runs of the law sweeps always; of a measurements_* sweep only a series of >= min_runs runs of
    one (s, Ga, slope) and one model (the Creyssels series is the aeolian Ga ~ 35 group), never lone flume points."""
    def row(sweep, s, Ga, Theta, alpha=0.0, **extra):
        return {"sweep": sweep, "point": f"Theta={Theta}", "s": s, "Ga": Ga, "alpha_deg": alpha, "Theta": Theta,
                **extra}

    law = [row("aeolian_s2000", 2000.0, 5.0, th) for th in (0.05, 0.07)]  # fewer than 3: the fit skips it itself
    creyssels = [row("measurements_creyssels2009", 2040.8, 35.5, th) for th in (0.1, 0.07, 0.05)]
    flume = [row("measurements_mpm1948", 2.68, 1522.2, 0.1, alpha=a) for a in (0.3, 0.56, 0.75)]
    damped = [row("measurements_mpm1948_phi_damped", 2.68, 1522.2, 0.1, alpha=0.3, mixing_length_bed="phi_damped")]

    def kept(rows, **options):
        return [(r["sweep"], r["point"]) for r in paper.fit_rows(rows, **options)]

    def names(rows):
        return [(r["sweep"], r["point"]) for r in rows]

    assert kept(law + creyssels[:2] + flume + damped) == names(law)  # two Creyssels runs: not a series yet
    assert kept(law + creyssels + flume + damped) == names(law + creyssels)
    assert kept(law + creyssels[:2], min_runs=2) == names(law + creyssels[:2])
    variant = [dict(r, mixing_length_bed="phi_damped") for r in creyssels[:2]]  # one model's runs are one series
    assert kept(creyssels[:2] + variant) == []


def test_collect_adds_finished_runs_and_keeps_rows_run_elsewhere(make_scene, tmp_path):
    from demcouple import api
    from demcouple.sweep import archive as archive_files

    out, results = tmp_path / "runs", tmp_path / "results"
    results.mkdir()
    folder = out / "fluvial_s2.65" / "points" / "Theta=0.2"
    api.run(make_scene(run={"duration": 6.0, "profile_interval": 0.25}), folder, progress=False)
    names = {"fluvial_s2.65": paper.SWEEPS / "fluvial_s2.65.toml"}
    rows = paper.collect(out, names, results, say=lambda *_: None)
    assert [(r["sweep"], r["point"], r["group"]) for r in rows] == [("fluvial_s2.65", "Theta=0.2",
                                                                     "fluvial_s2.65_Ga50_a0")]
    stored = paper_fit.read_runs_csv(results / paper.RUNS_CSV)
    text = (results / paper.RUNS_CSV).read_text()
    assert stored[0]["Q_star"] == rows[0]["Q_star"] and stored[0]["M_star@zr_w0"] == rows[0]["M_star@zr_w0"]
    # the z_r convergence table of any finished run folder (issue 14 item 2), and a folder without a run: exit 2
    assert paper.main(["--zr-convergence", str(folder), "any_run", "--results", str(results)]) == 0
    assert {p.suffix for p in (results / "zr_convergence").glob("any_run.*")} == {".csv", ".png", ".json"}
    assert paper.main(["--zr-convergence", str(tmp_path), "none", "--results", str(results)]) == 2
    # on the next machine the point is only restored from the archive (no run.h5 there): its row is kept as is
    (folder / "run.h5").unlink()
    (folder / archive_files.MARKER).write_text("restored")
    again = paper.collect(out, names, results, say=lambda *_: None)
    assert len(again) == 1 and again[0]["Q_star"] == stored[0]["Q_star"]
    assert (results / paper.RUNS_CSV).read_text() == text


def test_side_by_side_gives_each_sweep_its_series_while_the_cores_last():
    # one-series sweeps on 2 cores: two at once, the third waits; a wide sweep takes the cores that are free
    assert paper.plan_launch([("aeolian", 1), ("creyssels", 1), ("x", 1)], free=2) == ("aeolian", 1)
    assert paper.plan_launch([("creyssels", 1), ("x", 1)], free=1) == ("creyssels", 1)
    assert paper.plan_launch([("x", 1)], free=0) is None
    assert paper.plan_launch([("fluvial", 18), ("aeolian", 1)], free=2) == ("fluvial", 2)
    assert paper.plan_launch([("fluvial", 18)], free=1) == ("fluvial", 1)  # no core idles while a sweep waits
    assert paper.plan_launch([], free=2) is None
    assert paper.independent_series(load_sweep(paper.SWEEPS / "aeolian_s2000.toml")) == 1
    assert paper.independent_series(load_sweep(paper.SWEEPS / "intermediate_s100_Ga10.toml")) == 2
    assert paper.independent_series(load_sweep(paper.SWEEPS / "fluvial_s2.65.toml")) == 18


@pytest.mark.slow
def test_two_one_series_sweeps_run_side_by_side_then_one_analysis(tmp_path):
    """The pilot of two one-series sweeps, side by side on one worker each (tiny slabs, 0.3 time units a point):
    every point of both finishes, and the one collect at the end puts both in runs.csv."""
    import subprocess

    cmd = [sys.executable, str(ROOT / "benchmarks" / "paper.py"), "--pilot", "--side-by-side", "--workers", "2",
           "--sweeps", "aeolian_s2000", "measurements_creyssels2009", "--out", str(tmp_path / "runs"),
           "--results", str(tmp_path / "results"), "--set", "run.duration=0.3", "--set",
           f"run.bed_cache={tmp_path / 'beds'}"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, (r.stdout[-3000:], r.stderr[-3000:])
    started = [line for line in r.stdout.splitlines() if "started side by side on 1 worker" in line]
    assert len(started) == 2, r.stdout
    rows = paper_fit.read_runs_csv(tmp_path / "results" / "runs.csv")
    assert sorted({row["sweep"] for row in rows}) == ["aeolian_s2000", "measurements_creyssels2009"]
    assert len(rows) == 12


@pytest.mark.slow
def test_sigterm_to_a_side_by_side_campaign_stops_every_child_at_a_checkpoint(tmp_path):
    """SIGTERM to the parent alone (its children run in sessions of their own): it passes the signal on once,
    each child's running point stops at a checkpoint, and the parent exits 143 after them."""
    import json
    import signal
    import subprocess
    import time

    out = tmp_path / "runs"
    cmd = [sys.executable, str(ROOT / "benchmarks" / "paper.py"), "--pilot", "--side-by-side", "--workers", "2",
           "--sweeps", "aeolian_s2000", "measurements_creyssels2009", "--out", str(out),
           "--results", str(tmp_path / "results"), "--set", "run.duration=40", "--set",
           f"run.bed_cache={tmp_path / 'beds'}"]
    parent = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 600
        running = []
        while time.monotonic() < deadline and parent.poll() is None:
            running = [m for name in ("aeolian_s2000", "measurements_creyssels2009")
                       for m in ((out / name / ".running").glob("*.json") if (out / name / ".running").exists()
                                 else ())]
            if len(running) == 2 and all((m.parent.parent / "points" / m.stem / "run.h5").exists() for m in running):
                break
            time.sleep(0.2)
        time.sleep(2.0)
        assert parent.poll() is None and len(running) == 2, parent.communicate()
        parent.send_signal(signal.SIGTERM)
        stdout, stderr = parent.communicate(timeout=300)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
    assert parent.returncode == 143, (stdout[-2000:], stderr[-2000:])
    assert "interrupted by SIGTERM" in stderr
    for marker in running:
        folder = marker.parent.parent / "points" / marker.stem
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["stop_reason"] == "SIGTERM" and 0 < summary["t_end"] < 40
        assert (folder / "checkpoint.npz").exists()


def test_dry_run_cost_comes_from_the_sweeps_archived_points_where_there_are_some(tmp_path):
    import json

    assert paper.measured_rate(tmp_path / "none") == (paper.COST_RATE, "the default rate")
    for name, wall in (("a", 10.0), ("b", 30.0), ("c", 20.0)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps({"wall_seconds": wall, "steps": 1000,
                                                                  "n_particles": 100}))
    rate, source = paper.measured_rate(tmp_path)
    assert rate == pytest.approx(20.0 / 1e5) and "3 archived points" in source
