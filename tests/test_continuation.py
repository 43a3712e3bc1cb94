"""Runs that continue from another run (issue 13 item 2, demcouple/continuation.py): ``demcouple run SCENE --out
DIR --from RUN_DIR`` and ``demcouple.run(scene, out, from_run=RUN_DIR)``.

The source: examples/fluvial.toml on a 15 d quasi-2D bed (128 grains, ~ 8.5 layers), run to t = 1 at Theta = 0.3.
The continuation changes Theta (0.2) and s; its first state must be the source's final checkpoint bit for bit.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import demcouple
from demcouple.io.checkpoint import CheckpointError, load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "fluvial.toml"


@pytest.fixture(scope="module")
def overrides(tmp_path_factory):
    cache = tmp_path_factory.mktemp("beds")
    return {"domain.length": 15.0, "domain.height": 40.0, "run.bed_cache": str(cache), "run.duration": 1.0,
            "run.snapshot_interval": 0.5, "run.vtk_interval": 0.0, "run.fluid_output_interval": 0.5}


@pytest.fixture(scope="module")
def source(tmp_path_factory, overrides):
    out = tmp_path_factory.mktemp("source") / "run"
    demcouple.run(demcouple.load_scene(SCENE, {**overrides, "physics.Theta": 0.3}), out, progress=False)
    return out


def _history(i, j, spring) -> dict:
    return {(int(a), int(b)): tuple(s) for a, b, s in zip(i, j, spring)}


def test_first_state_is_the_source_final_state_bit_for_bit(source, overrides, tmp_path):
    meta, arrays, _ = load_checkpoint(source)
    assert meta["time"] >= 1.0 - 1e-9
    scene = demcouple.load_scene(SCENE, {**overrides, "physics.Theta": 0.2, "physics.s": 2.5})
    sim = demcouple.api.prepare(scene, tmp_path / "next", from_run=source)
    try:
        assert sim.time == 0.0 and sim.step == 0
        for name in ("position", "velocity", "omega", "force", "torque"):
            assert np.array_equal(getattr(sim.state, name), arrays[name]), name
        assert np.array_equal(sim.dem.wall_spring, arrays["wall_spring"])
        got = _history(*sim.dem.neighbors.contact_history())
        want = _history(arrays["history_i"], arrays["history_j"], arrays["history_spring"])
        assert len(want) > 10 and got == want
        assert np.array_equal(sim.fluid_profile.u, arrays["profile_u"])  # the source's u(z) is the first fluid state
        assert sim.scene.physics.Theta == 0.2 and np.any(sim.state.mass != 0)
    finally:
        sim.close()


def test_run_from_records_the_source_and_starts_from_its_state(source, overrides, tmp_path):
    meta, arrays, _ = load_checkpoint(source)
    out = tmp_path / "next"
    scene = demcouple.load_scene(SCENE, {**overrides, "physics.Theta": 0.2, "run.duration": 0.5})
    summary = demcouple.run(scene, out, from_run=source, progress=False)
    rec = summary["continued_from"]
    assert rec == {"path": str(source.resolve()), "fingerprint": meta["fingerprint"], "time": meta["time"],
                   "step": meta["step"]}
    assert json.loads((out / "summary.json").read_text())["continued_from"] == rec
    with h5py.File(out / "run.h5", "r") as f:
        assert json.loads(f.attrs["continued_from"]) == rec
        assert f.attrs["continued_from_step"] == meta["step"]
    with demcouple.open_run(out) as run:
        first = run.snapshot(0)
        assert first.t == 0.0
        assert np.array_equal(first.position, arrays["position"])
        assert np.array_equal(first.velocity, arrays["velocity"])
        assert run.timeseries["t"][0] == 0.0  # the clock and the time series start fresh
    assert "continued from" in (out / "run.log").read_text()
    # a continued run resumes from its own checkpoint and still names its source
    more = demcouple.run(demcouple.load_scene(out / "scene.resolved.toml", {"run.duration": 0.75}), out,
                         resume=True, progress=False)
    assert more["continued_from"] == rec


def _cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "demcouple", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_cli_refuses_another_domain_naming_the_key(source, overrides, tmp_path):
    sets = [f"--set={k}={v}" for k, v in overrides.items()]
    r = _cli("run", SCENE, "--out", tmp_path / "a", "--from", source, *sets, "--set", "domain.length=16")
    assert r.returncode == 2, r.stderr
    assert "domain.length" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "a").exists()
    r = _cli("run", SCENE, "--out", tmp_path / "b", "--from", source, *sets, "--set", "physics.friction=0.3")
    assert r.returncode == 2 and "physics.friction" in r.stderr, r.stderr


def test_cli_refuses_a_folder_without_a_checkpoint(overrides, tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    (src / "scene.resolved.toml").write_text(demcouple.load_scene(SCENE, overrides).to_toml())
    sets = [f"--set={k}={v}" for k, v in overrides.items()]
    r = _cli("run", SCENE, "--out", tmp_path / "a", "--from", src, *sets)
    assert r.returncode == 2 and "checkpoint" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    with pytest.raises(CheckpointError):
        demcouple.run(demcouple.load_scene(SCENE, overrides), tmp_path / "b", from_run=tmp_path / "nothing")


# ------------------------------------------------------------------------------------------------ sweeps
TINY = {"domain.length": 15.0, "domain.bed_layers": 3.0, "domain.height": 40.0, "run.duration": 1.0,
        "run.vtk_interval": 0.0, "run.snapshot_interval": 0.25}


def _sweep_file(tmp_path, bed_cache, grid: dict, sweep: str, extra: dict | None = None) -> Path:
    def toml(v):
        return json.dumps(v) if isinstance(v, (str, list)) else repr(v)

    fixed = {**TINY, "run.bed_cache": str(bed_cache), **(extra or {})}
    lines = [f"base = {json.dumps(str(SCENE))}", "[set]"] + [f"{k} = {toml(v)}" for k, v in fixed.items()]
    lines += ["[grid]"] + [f"{k} = {toml(v)}" for k, v in grid.items()] + ["[sweep]", sweep]
    path = tmp_path / "sweep.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_sweep_series_are_ordered_by_the_key_and_checked_at_load(tmp_path):
    from demcouple.sweep import SweepError, load_sweep

    path = _sweep_file(tmp_path, tmp_path / "beds", {"physics.Theta": [0.1, 0.3, 0.2], "run.seed": [1, 2]},
                       'continue_along = "physics.Theta"')
    sweep = load_sweep(path)
    prev = {p.name: p.previous for p in sweep.points}
    assert prev["Theta=0.3_seed=1"] is None and prev["Theta=0.2_seed=1"] == "Theta=0.3_seed=1"
    assert prev["Theta=0.1_seed=1"] == "Theta=0.2_seed=1" and prev["Theta=0.1_seed=2"] == "Theta=0.2_seed=2"
    up = load_sweep(_sweep_file(tmp_path, tmp_path / "beds", {"physics.Theta": [0.1, 0.3]},
                                'continue_along = "physics.Theta"\norder = "ascending"'))
    assert {p.name: p.previous for p in up.points} == {"Theta=0.1": None, "Theta=0.3": "Theta=0.1"}
    with pytest.raises(SweepError, match="sweep.continue_along"):
        load_sweep(_sweep_file(tmp_path, tmp_path / "beds", {"physics.Theta": [0.1, 0.3]},
                               'continue_along = "physics.s"'))
    with pytest.raises(SweepError, match="sweep.order"):
        load_sweep(_sweep_file(tmp_path, tmp_path / "beds", {"physics.Theta": [0.1, 0.3]},
                               'continue_along = "physics.Theta"\norder = "down"'))
    with pytest.raises(SweepError, match="domain.length"):  # a series over the domain cannot continue
        load_sweep(_sweep_file(tmp_path, tmp_path / "beds", {"domain.length": [15.0, 16.0]},
                               'continue_along = "domain.length"'))


@pytest.mark.slow
def test_sweep_series_runs_in_order_each_point_from_the_previous(tmp_path):
    path = _sweep_file(tmp_path, tmp_path / "beds", {"physics.Theta": [0.2, 0.3]}, 'continue_along = "physics.Theta"')
    out = tmp_path / "sweep"
    r = _cli("sweep", path, "--out", out, "--workers", "2")
    assert r.returncode == 0, (r.stdout, r.stderr)
    first, second = out / "points" / "Theta=0.3", out / "points" / "Theta=0.2"
    s1 = json.loads((first / "summary.json").read_text())
    s2 = json.loads((second / "summary.json").read_text())
    assert "continued_from" not in s1
    meta, arrays, _ = load_checkpoint(first)
    assert s2["continued_from"] == {"path": str(first.resolve()), "fingerprint": meta["fingerprint"],
                                    "time": s1["t_end"], "step": s1["steps"]}  # started after the first finished
    assert s2["stop_reason"] == "duration" and "continued from" in (second / "run.log").read_text()
    assert "preparing the bed" not in (second / "run.log").read_text()  # no bed: the predecessor's grains
    r = _cli("sweep", path, "--out", out, "--workers", "2")  # resumable: both finished, skipped
    assert r.returncode == 0 and "2 of 2 points already finished" in r.stdout + r.stderr, (r.stdout, r.stderr)


def test_the_docs_series_sweep_file_loads(tmp_path):
    import re

    from demcouple.sweep import load_sweep

    docs = (ROOT / "docs" / "sweeps.md").read_text()
    (block,) = re.findall(r"```toml continue\n(.*?)```", docs, re.S)
    path = tmp_path / "series.toml"
    path.write_text(block.replace('base = "aeolian.toml"', f'base = "{ROOT / "examples" / "aeolian.toml"}"'))
    sweep = load_sweep(path)
    prev = {p.name: p.previous for p in sweep.points}
    assert len(prev) == 8 and prev["Theta=0.1_seed=1"] is None
    assert prev["Theta=0.02_seed=2"] == "Theta=0.03_seed=2" and prev["Theta=0.05_seed=1"] == "Theta=0.1_seed=1"
    # the pinned values are the Theta = 0.1 scene's automatic ones (the docs' aeolian commands)
    auto = demcouple.load_scene(ROOT / "examples" / "aeolian.toml", {"physics.Theta": 0.1})
    assert auto.domain.height == 690.0 and round(auto.stiffness, 3) == 452389.342
    with pytest.raises(demcouple.SceneError, match="domain.height"):  # auto height differs along Theta
        from demcouple.continuation import check_compatible

        check_compatible(auto, demcouple.load_scene(ROOT / "examples" / "aeolian.toml", {"physics.Theta": 0.05}))


def test_another_fluid_grid_solves_the_first_profile_afresh(source, overrides, tmp_path, caplog):
    meta, arrays, _ = load_checkpoint(source)
    scene = demcouple.load_scene(SCENE, {**overrides, "physics.Theta": 0.2, "fluid.grid_dz": 0.1})
    with caplog.at_level("INFO", logger="demcouple"):
        sim = demcouple.api.prepare(scene, tmp_path / "next", from_run=source)
    try:
        assert sim.fluid_profile is None and sim.last_boundary_step == -1  # the run loop solves it at t = 0
        assert np.array_equal(sim.state.position, arrays["position"])
        assert "fluid: fresh solve (the fluid grids differ)" in caplog.text
    finally:
        sim.close()


def test_a_series_point_does_not_run_after_its_predecessor_failed_or_stopped(tmp_path):
    from demcouple.sweep import tasks

    toml = demcouple.load_scene(SCENE, TINY).to_toml()
    rec = tasks.run_point("b", str(tmp_path / "b"), toml, None, None, "", str(tmp_path / "a"),
                          {"point": "a", "status": "failed", "reason": "x"})
    assert rec["status"] == "failed" and "continues from, a, failed" in rec["reason"]
    rec = tasks.run_point("b", str(tmp_path / "b"), toml, None, None, "", str(tmp_path / "a"),
                          {"point": "a", "status": "interrupted"})
    assert rec["status"] == "interrupted" and "waits for a" in rec["reason"]
    assert not (tmp_path / "b").exists()
