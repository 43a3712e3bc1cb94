"""Issue 11: outputs and diagnostics are plug-ins (schedule + callable) with one schedule mechanism; the stop
rules are one object; checkpoints go through Simulation.state_dict() / load_state_dict()."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from demcouple.schedules import Callback, IterationInterval, TimeInterval, WallTimeInterval
from demcouple.stop_rules import StopRules


def test_time_interval_as_a_schedule_of_the_simulation():
    """schedule(sim) is is_due(sim.time): due at 0 and at the first step at or after each multiple."""
    sch, plain = TimeInterval(0.5), TimeInterval(0.5)
    times = np.arange(0, 60) * 0.03
    due = [sch(SimpleNamespace(time=t)) for t in times]
    assert due == [plain.is_due(t) for t in times]
    assert [t for t, d in zip(times, due) if d][:3] == pytest.approx([0.0, 0.51, 1.02])
    # its state travels in checkpoints as the next due time (inf: never)
    again = TimeInterval(0.5)
    again.load_state_dict(sch.state_dict())
    assert again.next_time == sch.next_time
    never = TimeInterval(0.0)
    assert never.state_dict() == math.inf and not never(SimpleNamespace(time=1.0))
    never.load_state_dict(None)  # how JSON gives back inf from an old checkpoint
    assert never.next_time == math.inf


def test_iteration_interval_and_offset():
    every3 = IterationInterval(3)
    assert [s for s in range(10) if every3(SimpleNamespace(step=s))] == [0, 3, 6, 9]
    inside_step = IterationInterval(3, offset=1)  # called before step += 1
    assert [s for s in range(10) if inside_step(SimpleNamespace(step=s))] == [2, 5, 8]
    assert not any(IterationInterval(0)(SimpleNamespace(step=s)) for s in range(5))


def test_wall_time_interval_as_a_schedule():
    now = [0.0]
    sch = WallTimeInterval(10.0, clock=lambda: now[0])
    now[0] = 5.0
    assert not sch(None)
    now[0] = 10.0
    assert sch(None) and not sch(None)
    assert not WallTimeInterval(0.0)(None)


def test_callback_runs_when_due_and_active_guards_the_schedule():
    calls = []
    sim = SimpleNamespace(time=0.0, writer=None)
    cb = Callback(lambda s: calls.append(s.time), TimeInterval(1.0), name="x",
                  active=lambda s: s.writer is not None)
    assert not cb(sim) and cb.schedule.next_time == 0.0  # inactive: the schedule has not moved
    sim.writer = object()
    for t in (0.0, 0.5, 1.0, 1.5, 2.2):
        sim.time = t
        cb(sim)
    assert calls == [0.0, 1.0, 2.2]
    assert "x" in repr(cb)


def _stop_sim(**kw):
    d = dict(stop_requested=None, time=0.0, t_steady=None, series={"t": [], "Q": []}, wall=0.0)
    d.update(kw)
    sim = SimpleNamespace(**d)
    sim.wall_seconds = lambda: sim.wall
    return sim


def test_stop_rules_in_their_order():
    run = SimpleNamespace(max_wall_time=100.0, target_rel_error=0.0)
    rules = StopRules(run, duration=10.0)
    assert rules.reason(_stop_sim(time=5.0)) is None
    assert rules(_stop_sim(time=10.0 - 1e-12)) == "duration"
    assert rules.reason(_stop_sim(time=5.0, wall=100.0)) == "max_wall_time"
    assert rules.reason(_stop_sim(time=10.0, stop_requested="SIGTERM")) == "SIGTERM"  # a signal first
    assert StopRules(SimpleNamespace(max_wall_time=0.0, target_rel_error=0.0), 10.0).reason(
        _stop_sim(time=5.0, wall=1e9)) is None


def test_stop_rule_target_error_once_steady():
    rng = np.random.default_rng(3)
    t = np.arange(2000) * 0.1
    q = 1.0 + 1e-4 * rng.normal(size=t.size)
    run = SimpleNamespace(max_wall_time=0.0, target_rel_error=0.01)
    rules = StopRules(run, duration=1e3)
    assert rules.reason(_stop_sim(time=200.0, series={"t": list(t), "Q": list(q)})) is None  # not steady yet
    assert rules.reason(_stop_sim(time=200.0, t_steady=10.0, series={"t": list(t), "Q": list(q)})) == \
        "target_rel_error"


def test_simulation_plugins_order_and_state_dict_round_trip(make_scene, tmp_path):
    """The output plug-ins run in the order of run()'s docstring; should_stop is StopRules; state_dict() gives
    the checkpoint's names and load_state_dict() brings a fresh Simulation to the same state."""
    from demcouple.bed import prepare_bed
    from demcouple.simulation import Simulation, make_state

    scene = make_scene(run={"duration": 0.2, "vtk_interval": 0.1,
                                                       "profile_interval": 0.1})
    bed, _, _ = prepare_bed(scene)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    sim = Simulation(scene, make_state(scene, bed), tmp_path / "a")
    sim.open_outputs()
    names = [c.name for c in sim.callbacks]
    assert names == ["timeseries", "snapshots", "fluid", "profile_rows", "vtk", "steady_state"]
    assert [c.name for c in sim.step_callbacks] == ["profile_samples"]
    assert sim.should_stop(0.0) == "duration" and sim.should_stop(1.0) is None
    assert sim.run(0.1) == "duration"
    d = sim.state_dict()
    for key in ("step", "time", "schedules", "counts", "position", "history_spring", "series_t",
                "profile_counters", "profile_u", "fluid_state_u", "profile_iterations"):
        assert key in d
    assert set(d["schedules"]) == {"timeseries_schedule", "snapshot_schedule", "fluid_schedule",
                                   "steady_schedule"}
    fresh = Simulation(scene, make_state(scene, bed), tmp_path / "b")
    fresh.load_state_dict({k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in d.items()})
    again = fresh.state_dict()
    assert again.keys() == d.keys()
    for key, value in d.items():
        if key in ("wall_seconds", "counts"):  # fresh has no run.h5 open; the wall clock moved on
            continue
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(again[key], value, err_msg=key, strict=True)
        else:
            assert again[key] == value, key
    sim.close()
    fresh.close()


def test_progress_report_is_a_wall_clock_plugin():
    """The run loop's progress report: at most every 0.25 s of wall time, the rate since the previous report,
    nothing (and the schedule left alone) while sim.progress is None."""
    from demcouple.progress import ProgressReport

    now = [100.0]
    seen = []
    bar = SimpleNamespace(update=lambda t, rate, steady, t_steady=None: seen.append((t, rate)))
    sim = SimpleNamespace(step=0, time=0.0, steady=None, t_steady=None, progress=None)
    rep = ProgressReport(clock=lambda: now[0])
    rep.start(sim)
    cb = rep.callback()
    now[0], sim.step, sim.time = 101.0, 500, 1.0
    assert not cb(sim) and not seen  # no bar: nothing, the schedule has not moved
    sim.progress = bar
    assert cb(sim) and seen == [(1.0, 500.0)]
    now[0], sim.step = 101.1, 600
    assert not cb(sim)
    now[0], sim.step = 101.5, 700
    assert cb(sim) and seen[-1] == (1.0, pytest.approx(200 / 0.5))
