"""Checkpoint / restart: a resumed run is bit-identical to the uninterrupted one (clean stop, SIGTERM, SIGKILL),
run.h5 has no gap and no duplicated samples, and damaged or foreign checkpoints give a clear error.

All runs are `demcouple run` subprocesses on a 15 d quasi-2D fluvial bed (128 grains) to T_END = 2 (about 1800
steps, 90 coupling intervals); the run stopped at T_HALF = 1 (or killed in between) is resumed to T_END.
"""
from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from demcouple.io.checkpoint import CHECKPOINT_NAME, PREVIOUS_NAME, load_checkpoint, save_checkpoint
from demcouple.io.hdf5 import RunFileReader

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "examples" / "fluvial.toml"
T_HALF, T_END = 1.0, 2.0
# meta entries that must agree between an uninterrupted and a resumed run (wall-clock timings excluded)
META_KEYS = ("step", "time", "last_boundary_step", "t_steady", "warned", "schedules", "counts", "n_particles",
             "fingerprint", "profile_iterations", "profile_residual")


def cli(*args, timeout=240):
    return subprocess.run([sys.executable, "-m", "demcouple", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A copy of the example taken once, so that all runs of this module use the same scene."""
    path = tmp_path_factory.mktemp("scene") / "fluvial.toml"
    shutil.copyfile(SCENE, path)
    return path


@pytest.fixture(scope="module")
def options(tmp_path_factory):
    cache = tmp_path_factory.mktemp("beds")
    return ["--quiet", "--set", "domain.length=15", "--set", f"run.bed_cache={cache}",
            "--set", "run.vtk_interval=0.5", "--set", "run.snapshot_interval=0.5",
            "--set", "run.fluid_output_interval=0.5", "--set", "run.profile_interval=0.7"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory, scene, options):
    """The uninterrupted run to T_END."""
    out = tmp_path_factory.mktemp("ref") / "run"
    r = cli("run", scene, "--out", out, *options, "--set", f"run.duration={T_END}")
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def half(tmp_path_factory, scene, options):
    """The same scene stopped cleanly at T_HALF (final checkpoint written)."""
    out = tmp_path_factory.mktemp("half") / "run"
    r = cli("run", scene, "--out", out, *options, "--set", f"run.duration={T_HALF}")
    assert r.returncode == 0, r.stderr
    return out


def copy_run(src, tmp_path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(src, dst)
    return dst


def checkpoint_of(run_dir):
    meta, arrays, _ = load_checkpoint(run_dir)
    return meta, arrays


def assert_identical_runs(ref, other):
    """Final state bit for bit, and every sample of run.h5 (time series, snapshots, contacts, fluid)."""
    m_ref, a_ref = checkpoint_of(ref)
    m, a = checkpoint_of(other)
    assert m["step"] > 0 and m["time"] >= T_END - 1e-9
    assert a.keys() == a_ref.keys()
    for key in a_ref:
        assert a[key].dtype == a_ref[key].dtype, key
        np.testing.assert_array_equal(a[key], a_ref[key], err_msg=f"checkpoint array {key}", strict=True)
    for key in META_KEYS:
        assert m.get(key) == m_ref.get(key), key
    with RunFileReader(ref / "run.h5") as r_ref, RunFileReader(other / "run.h5") as r:
        ts_ref, ts = r_ref.timeseries(), r.timeseries()
        t = ts["t"]
        assert t.size > 30 and np.all(np.diff(t) > 0)  # no duplicated sample, in order
        for key in ts_ref:
            np.testing.assert_array_equal(ts[key], ts_ref[key], err_msg=f"time series {key}", strict=True)
        assert r.n_snapshots == r_ref.n_snapshots >= 4
        for k in range(r_ref.n_snapshots):
            s_ref, s = r_ref.snapshot(k), r.snapshot(k)
            for key in s_ref:
                np.testing.assert_array_equal(s[key], s_ref[key], err_msg=f"snapshot {k} {key}", strict=True)
        f_ref, f = r_ref.fluid(), r.fluid()
        for key in f_ref:
            np.testing.assert_array_equal(f[key], f_ref[key], err_msg=f"fluid {key}", strict=True)
        assert r.file["contacts/pair_i"].shape == r_ref.file["contacts/pair_i"].shape
        # on-the-fly profile rows (profile_interval 0.7: T_HALF = 1 falls inside an interval, whose partial sums
        # travel in the checkpoint)
        p_ref, p = r_ref.profiles(), r.profiles()
        assert p_ref["t"].size == p["t"].size == 2
        for key in p_ref:
            np.testing.assert_array_equal(p[key], p_ref[key], err_msg=f"profiles {key}", strict=True)


def assert_one_line_error(r, *words):
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("demcouple: error:")]
    assert len(errors) == 1, r.stderr
    assert "\n" not in errors[0]
    for w in words:
        assert w in errors[0], (w, errors[0])


# ----------------------------------------------------------------------------------------- restarts
def test_clean_stop_and_resume_is_bit_identical(reference, half, tmp_path):
    run = copy_run(half, tmp_path)
    meta, _ = checkpoint_of(run)
    assert T_HALF - 1e-9 <= meta["time"] < T_END - 0.5  # really stopped half way
    r = cli("run", "--resume", run, "--quiet", "--set", f"run.duration={T_END}")
    assert r.returncode == 0, r.stderr
    assert "resuming from checkpoint.npz" in (run / "run.log").read_text()
    assert_identical_runs(reference, run)


def test_resume_from_the_previous_checkpoint_when_the_newest_is_damaged(reference, half, tmp_path):
    run = copy_run(half, tmp_path)
    shutil.copyfile(run / CHECKPOINT_NAME, run / PREVIOUS_NAME)
    (run / CHECKPOINT_NAME).write_bytes(b"\x00garbage" * 1000)
    r = cli("run", "--resume", run, "--quiet", "--set", f"run.duration={T_END}")
    assert r.returncode == 0, r.stderr
    assert "resuming from the previous checkpoint" in r.stderr
    log = (run / "run.log").read_text()
    assert "WARNING" in log and "resuming from the previous checkpoint" in log  # warnings reach run.log
    assert_identical_runs(reference, run)


def test_resuming_a_finished_run_adds_nothing(reference, tmp_path):
    run = copy_run(reference, tmp_path)
    r = cli("run", "--resume", run, "--quiet")  # same duration: already reached
    assert r.returncode == 0, r.stderr
    assert json.loads((run / "summary.json").read_text())["stop_reason"] == "duration"
    assert_identical_runs(reference, run)


def _wait_for(proc, condition, what, timeout=120.0):
    """Poll condition() (which may raise OSError while files are being created) until true."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            pytest.fail(f"the run ended (status {proc.returncode}) before {what}: {proc.stderr.read()}")
        try:
            if condition():
                return
        except (OSError, KeyError, ValueError):
            pass
        time.sleep(0.01)
    proc.kill()
    pytest.fail(f"timed out waiting for {what}")


def _snapshots_written(run):
    with RunFileReader(run / "run.h5") as r:  # read while the run writes it (SWMR)
        return r.n_snapshots


def _start(scene, options, run, *extra):
    # the killed runs are asked for 2 T_END so that they cannot end before the signal; resumed to T_END
    return subprocess.Popen([sys.executable, "-m", "demcouple", "run", str(scene), "--out", str(run), *options,
                             "--set", f"run.duration={2 * T_END}", *extra], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("sig, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
def test_signal_checkpoints_and_resumes_bit_identical(sig, status, reference, scene, options, tmp_path):
    run = tmp_path / "run"
    proc = _start(scene, options, run)
    try:
        _wait_for(proc, lambda: _snapshots_written(run) >= 2, "the t = 0.5 snapshot")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, err
    assert f"interrupted by {sig.name}" in err and "Traceback" not in err
    meta, _ = checkpoint_of(run)
    assert 0.5 <= meta["time"] < T_END, f"the {sig.name} came too late to test a restart"
    assert json.loads((run / "summary.json").read_text())["stop_reason"] == sig.name
    r = cli("run", "--resume", run, "--quiet", "--set", f"run.duration={T_END}")
    assert r.returncode == 0, r.stderr
    assert_identical_runs(reference, run)


def test_sigkill_after_a_checkpoint_then_read_and_resume(reference, scene, options, tmp_path):
    run = tmp_path / "run"
    proc = _start(scene, options, run, "--set", "run.checkpoint_interval=0.2")

    def progressed_past_a_checkpoint():
        ck = np.load(run / CHECKPOINT_NAME)
        n_ck = json.loads(str(ck["meta"]))["counts"]["snapshots"]
        return _snapshots_written(run) > n_ck >= 1

    try:
        _wait_for(proc, progressed_past_a_checkpoint, "a checkpoint followed by more output")
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    meta, _ = checkpoint_of(run)
    assert meta["time"] < T_END, "the SIGKILL came too late to test a restart"
    # the killed run's file opens and reads, and what it holds is the reference run's prefix
    with RunFileReader(run / "run.h5") as r, RunFileReader(reference / "run.h5") as r_ref:
        ts, ts_ref = r.timeseries(), r_ref.timeseries()
        n = ts["t"].size
        assert n >= meta["counts"]["timeseries"]
        for key in ts:
            np.testing.assert_array_equal(ts[key], ts_ref[key][:n], err_msg=key)
        k = r.n_snapshots - 1
        assert k >= meta["counts"]["snapshots"]  # data after the checkpoint, to be dropped on resume
        last = r.snapshot(k)
        np.testing.assert_array_equal(last["position"], r_ref.snapshot(k)["position"])
        r.fluid()
        r.particles()
    r = cli("run", "--resume", run, "--quiet", "--set", f"run.duration={T_END}")
    assert r.returncode == 0, r.stderr
    assert "rebuilding" in (run / "run.log").read_text()
    assert_identical_runs(reference, run)


# ----------------------------------------------------------------------------------------- bad checkpoints
def test_truncated_checkpoint_is_a_clear_error(half, tmp_path):
    run = copy_run(half, tmp_path)
    data = (run / CHECKPOINT_NAME).read_bytes()
    (run / CHECKPOINT_NAME).write_bytes(data[: len(data) // 2])
    assert_one_line_error(cli("run", "--resume", run, "--quiet"), CHECKPOINT_NAME, "corrupt or truncated")


def test_garbage_checkpoint_is_a_clear_error(half, tmp_path):
    run = copy_run(half, tmp_path)
    (run / CHECKPOINT_NAME).write_bytes(np.random.default_rng(0).bytes(5000))
    (run / PREVIOUS_NAME).write_bytes(b"PK\x03\x04 not really a zip")
    assert_one_line_error(cli("run", "--resume", run, "--quiet"), "corrupt or truncated",
                          "previous checkpoint is unusable")


def test_checkpoint_of_another_scene_is_a_clear_error(half, scene, options, tmp_path):
    other = tmp_path / "other"
    r = cli("run", scene, "--out", other, *options, "--set", "run.duration=0.05", "--set", "physics.Theta=0.25")
    assert r.returncode == 0, r.stderr
    run = copy_run(half, tmp_path)
    shutil.copyfile(other / CHECKPOINT_NAME, run / CHECKPOINT_NAME)
    assert_one_line_error(cli("run", "--resume", run, "--quiet"), "another scene")


def test_resume_refuses_physics_overrides_and_missing_checkpoints(half, tmp_path):
    run = copy_run(half, tmp_path)
    assert_one_line_error(cli("run", "--resume", run, "--set", "physics.Theta=0.1"), "physics.Theta")
    (run / CHECKPOINT_NAME).unlink()
    assert_one_line_error(cli("run", "--resume", run), "nothing to resume")
    assert_one_line_error(cli("run", "--resume", tmp_path / "nowhere"), "scene.resolved.toml")


# ----------------------------------------------------------------------------------------- in process
def _simulation(run, arrays):
    from demcouple.bed import Bed
    from demcouple.scene import load_scene
    from demcouple.simulation import Simulation, make_state

    scene = load_scene(run / "scene.resolved.toml")
    bed = Bed(arrays["position"], arrays["radius"], arrays["fixed"], 0.0)
    return Simulation(scene, make_state(scene, bed), run)


STATE_KEYS = ("position", "velocity", "omega", "force", "torque", "wall_spring", "history_i", "history_j",
              "history_spring", "profile_u", "profile_phi", "last_drag_force_density", "fluid_state_u", "series_t",
              "series_Q")


def test_save_load_restore_in_process(half, tmp_path):
    """Everything saved comes back (wall springs included, which this bed never loads), and save_checkpoint is
    atomic and keeps the previous checkpoint."""
    from demcouple.io.checkpoint import restore

    run = copy_run(half, tmp_path)
    meta, arrays = checkpoint_of(run)
    sim = _simulation(run, arrays)
    restore(sim, meta, arrays)
    mobile = sim.state.fixed == 0
    sim.dem.wall_spring[mobile] = np.random.default_rng(1).normal(size=(int(mobile.sum()), 3))
    sim.dem.wall_spring[:, 2] = 0.0
    path = save_checkpoint(sim, run / "again.npz")
    assert path == run / "again.npz"
    save_checkpoint(sim)  # the old checkpoint.npz becomes checkpoint.prev.npz
    sim.close()
    assert not list(run.glob("*.tmp*"))
    with np.load(run / PREVIOUS_NAME) as f:
        np.testing.assert_array_equal(f["wall_spring"], arrays["wall_spring"])  # the previous one, unchanged
    meta2, arrays2 = checkpoint_of(run)
    assert np.count_nonzero(arrays2["wall_spring"]) > 0
    sim2 = _simulation(run, arrays2)
    restore(sim2, meta2, arrays2)
    path = save_checkpoint(sim2, run / "third.npz")
    sim2.close()
    with np.load(run / "again.npz") as a, np.load(path) as b:
        for key in STATE_KEYS:
            np.testing.assert_array_equal(b[key], a[key], err_msg=key, strict=True)
        m_a, m_b = json.loads(str(a["meta"])), json.loads(str(b["meta"]))
    for key in META_KEYS:
        assert m_b[key] == m_a[key], key


# the checkpoint file of format 1 as written at 16b7c87 (before Simulation.state_dict, issue 11) for this scene:
# its meta keys and array members, in order. Keeping them keeps old checkpoints resumable (a 16b7c87 checkpoint of
# this scene at T_HALF, resumed by the state_dict code to T_END, was checked bit-identical to 16b7c87's own run).
FORMAT_1_META = ("format", "fingerprint", "step", "time", "last_boundary_step", "t_steady", "warned",
                 "wall_seconds", "dem_seconds", "fluid_seconds", "coupling_seconds", "schedules", "counts",
                 "n_particles", "dissipation_sums", "top_wall_contacts", "z_max_reached", "profile_iterations",
                 "profile_residual")
FORMAT_1_ARRAYS = ("position", "velocity", "omega", "force", "torque", "radius", "fixed", "wall_spring",
                   "history_i", "history_j", "history_spring", "series_t", "series_kinetic_energy",
                   "series_momentum_x_per_area", "series_n_contacts", "series_Q", "series_M", "series_Q_star",
                   "series_M_star", "series_max_overlap", "series_z_bed", "series_n_top_grains", "series_D_c_star",
                   "series_D_d_star", "profile_z", "profile_u", "profile_l_m", "profile_tau_f", "profile_phi",
                   "last_drag_force_density", "fluid_state_u", "fluid_state_z_faces", "added_mass_source",
                   "profile_sums", "profile_edges", "profile_counters")


def test_checkpoint_file_keeps_the_format_1_keys(half):
    """save_checkpoint writes Simulation.state_dict() under the keys (and in the order) of the checkpoints written
    before it, with the same schedule names, so that those checkpoints still load and resume."""
    with np.load(half / CHECKPOINT_NAME) as f:
        meta = json.loads(str(f["meta"]))
        assert tuple(f.files) == ("meta", *FORMAT_1_ARRAYS)
    assert tuple(meta) == FORMAT_1_META
    assert set(meta["schedules"]) == {"timeseries_schedule", "snapshot_schedule", "fluid_schedule",
                                      "steady_schedule"}
