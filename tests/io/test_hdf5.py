"""run.h5: writer/reader round trip, resume truncation, reading while a writer runs, recovery after SIGKILL."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import h5py
import numpy as np
import pytest

from demcouple.io.hdf5 import (FORMAT_VERSION, SNAPSHOT_VECTORS, TIMESERIES, RunFileError, RunFileReader,
                               RunFileWriter)

N = 7
Z = np.linspace(0.0, 10.0, 6)


def _writer(path, counts=None):
    rng = np.random.default_rng(3)
    radius = rng.uniform(0.4, 0.6, N)
    return RunFileWriter(path, scene_toml="[physics]\ns = 2.65\n", scene_json=json.dumps({"physics": {"s": 2.65}}),
                         code_version="9.9.9-test", radius=radius, mass=radius**3, fixed=np.arange(N) % 2,
                         z_faces=Z, counts=counts)


def _rows(k0, k1):
    return {name: [float(i) + 0.001 * j for i in range(k0, k1)] for j, name in enumerate(TIMESERIES)}


def _snapshot(w, k):
    rng = np.random.default_rng(100 + k)
    vectors = {name: rng.normal(size=(N, 3)) for name in SNAPSHOT_VECTORS}
    nc = k + 1  # a different number of contacts per snapshot
    pi, pj = rng.integers(0, N, nc), rng.integers(0, N, nc)
    force, branch = rng.normal(size=(nc, 3)), rng.normal(size=(nc, 3))
    w.append_snapshot(0.5 * k, vectors, pi, pj, force, branch)
    return dict(vectors, t=0.5 * k, contact_pair_i=pi, contact_pair_j=pj, contact_force=force, contact_branch=branch)


def _profile(k):
    rng = np.random.default_rng(200 + k)
    return types.SimpleNamespace(u=rng.normal(size=6), l_m=rng.normal(size=6), phi=rng.normal(size=5),
                                 tau_f=rng.normal(size=5)), rng.normal(size=5)


def _fill(w, n_rows=30, n_snap=3, n_fluid=2):
    w.append_timeseries(_rows(0, n_rows))
    snaps = [_snapshot(w, k) for k in range(n_snap)]
    fluids = []
    for k in range(n_fluid):
        p, f = _profile(k)
        w.append_fluid(float(k), p, f)
        fluids.append((p, f))
    return snaps, fluids


def test_round_trip(tmp_path):
    path = tmp_path / "run.h5"
    w = _writer(path)
    snaps, fluids = _fill(w)
    w.close()
    with RunFileReader(path) as r:
        assert r.file.attrs["format_version"] == FORMAT_VERSION
        assert r.file.attrs["code_version"] == "9.9.9-test"
        assert r.scene == {"physics": {"s": 2.65}}
        assert "length" in json.loads(r.file.attrs["units"])
        ts = r.timeseries()
        assert set(ts) == set(TIMESERIES)
        for name, values in _rows(0, 30).items():
            np.testing.assert_array_equal(ts[name], values)
            assert r.file["timeseries"][name].attrs["units"] == TIMESERIES[name][0]
        assert r.n_snapshots == 3
        for k, want in enumerate(snaps):
            got = r.snapshot(k)
            assert got.keys() == want.keys()
            for key in want:
                np.testing.assert_array_equal(got[key], want[key], err_msg=key)
        fl = r.fluid()
        np.testing.assert_array_equal(fl["z"], Z)
        np.testing.assert_array_equal(fl["t"], [0.0, 1.0])
        for k, (p, f) in enumerate(fluids):
            for name in ("u", "l_m", "phi", "tau_f"):
                np.testing.assert_array_equal(fl[name][k], getattr(p, name))
            np.testing.assert_array_equal(fl["drag_force_density"][k], f)
        parts = r.particles()
        assert parts["fixed"].dtype == np.uint8 and list(parts["fixed"]) == [0, 1, 0, 1, 0, 1, 0]


def test_resume_truncates_to_the_checkpoint_counts(tmp_path):
    path = tmp_path / "run.h5"
    w = _writer(path)
    w.append_timeseries(_rows(0, 10))
    snaps = [_snapshot(w, 0), _snapshot(w, 1)]
    p, f = _profile(0)
    w.append_fluid(0.0, p, f)
    counts = w.counts()
    assert counts == {"timeseries": 10, "snapshots": 2, "contacts": 3, "fluid": 1}
    w.append_timeseries(_rows(10, 25))  # written after the checkpoint: must disappear on resume
    _snapshot(w, 2)
    w.append_fluid(1.0, *_profile(1))
    w.close()

    w = _writer(path, counts=counts)
    assert w.counts() == counts
    w.append_timeseries(_rows(10, 12))
    snaps.append(_snapshot(w, 5))
    w.close()
    with RunFileReader(path) as r:
        np.testing.assert_array_equal(r.timeseries()["t"], np.arange(12.0))  # no gap, no duplicate
        assert r.n_snapshots == 3
        got = r.snapshot(2)
        assert got["t"] == 2.5
        np.testing.assert_array_equal(got["contact_pair_i"], snaps[2]["contact_pair_i"])
        assert r.file["contacts/pair_i"].shape[0] == 1 + 2 + 6
        assert r.fluid()["t"].tolist() == [0.0]


def test_resume_refuses_a_file_shorter_than_the_checkpoint(tmp_path):
    path = tmp_path / "run.h5"
    w = _writer(path)
    w.append_timeseries(_rows(0, 5))
    w.close()
    with pytest.raises(RunFileError, match="lost data"):
        _writer(path, counts={"timeseries": 8, "snapshots": 0, "contacts": 0, "fluid": 0})
    with pytest.raises(RunFileError, match="missing"):
        _writer(tmp_path / "nothing.h5", counts={"timeseries": 0, "snapshots": 0, "contacts": 0, "fluid": 0})


def test_readable_while_written_and_after_a_killed_writer(tmp_path):
    """A writer in another process appends and then dies without closing (as after SIGKILL): the file is read
    by SWMR readers at every stage, HDF5 refuses "r+", and a resume rebuilds it cut to the checkpoint counts."""
    path = tmp_path / "run.h5"
    code = f"""
        import os, signal, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_hdf5 import _writer, _rows, _snapshot
        w = _writer({str(path)!r})
        w.append_timeseries(_rows(0, 10))
        _snapshot(w, 0)
        print("ready", flush=True)
        sys.stdin.readline()                # the parent reads the file now, while we hold it open for writing
        w.append_timeseries(_rows(10, 20))
        _snapshot(w, 1)
        os.kill(os.getpid(), signal.SIGKILL)
    """
    script = tmp_path / "child.py"
    script.write_text(textwrap.dedent(code))
    child = subprocess.Popen([sys.executable, str(script)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        with RunFileReader(path) as r:  # while the writer is alive
            np.testing.assert_array_equal(r.timeseries()["t"], np.arange(10.0))
            assert r.n_snapshots == 1
        child.stdin.write("go\n")
        child.stdin.flush()
        assert child.wait(timeout=60) == -9
    finally:
        if child.poll() is None:
            child.kill()
    with RunFileReader(path) as r:  # after SIGKILL
        np.testing.assert_array_equal(r.timeseries()["t"], np.arange(20.0))
        assert r.n_snapshots == 2
    with pytest.raises(OSError):
        h5py.File(path, "r+", libver="latest").close()  # the flags the killed SWMR writer left set
    counts = {"timeseries": 10, "snapshots": 1, "contacts": 1, "fluid": 0}
    w = _writer(path, counts=counts)  # rebuilds, then truncates
    assert w.counts() == counts
    w.append_timeseries(_rows(10, 11))
    w.close()
    assert not list(tmp_path.glob("run.h5.rebuild*"))
    with RunFileReader(path) as r:
        np.testing.assert_array_equal(r.timeseries()["t"], np.arange(11.0))
        assert r.n_snapshots == 1
        assert r.file.attrs["code_version"] == "9.9.9-test"
        assert r.file["timeseries/t"].maxshape == (None,)
    with h5py.File(path, "r+", libver="latest"):
        pass  # writable again


def test_reader_rejects_other_files(tmp_path):
    bad = tmp_path / "garbage.h5"
    bad.write_bytes(b"not hdf5 at all" * 10)
    with pytest.raises(OSError, match="not a readable run.h5"):
        RunFileReader(bad)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["format_version"] = 99
    with pytest.raises(OSError, match="format_version"):
        RunFileReader(other)
    with pytest.raises(ValueError, match="format_version"):  # RunFileFormatError is both
        RunFileReader(other)
    with pytest.raises(FileNotFoundError):
        RunFileReader(tmp_path / "absent.h5")


def test_reader_reads_what_a_file_holds(tmp_path):
    """A run.h5 written by hand or by an older version (no format_version, no omega/forces/contacts/fluid/
    profiles): the reader returns the datasets there are, zeros for missing forces, no contacts."""
    path = tmp_path / "old.h5"
    pos = np.arange(2 * N * 3, dtype=float).reshape(2, N, 3)
    with h5py.File(path, "w") as f:
        f["timeseries/t"] = np.arange(5.0)
        f["timeseries/Q_star"] = np.arange(4.0)  # one row short: not complete
        f["snapshots/t"] = np.array([0.5, 1.0])
        f["snapshots/position"] = pos
        f["snapshots/velocity"] = -pos
        f["particles/radius"] = np.full(N, 0.5)
    with RunFileReader(path) as r:
        ts = r.timeseries()
        assert list(ts) == ["t", "Q_star"] and ts["t"].size == 4
        assert r.fluid() == {} and r.profiles() is None and r.scene == {} and r.attribute("code_version") == ""
        np.testing.assert_array_equal(r.snapshot_times(), [0.5, 1.0])
        snaps = list(r.snapshots())
        assert [s.t for s in snaps] == [0.5, 1.0] and snaps[1].omega is None
        np.testing.assert_array_equal(snaps[1].velocity, -pos[1])
        assert not snaps[0].contact_force.any() and snaps[0].pair_i.size == 0 and snaps[0].pair_force.shape == (0, 3)


def test_a_second_writer_is_refused_while_the_first_is_open(tmp_path):
    """HDF5 reports a live SWMR writer like a killed one; the lock keeps a resume from rebuilding a file in use."""
    path = tmp_path / "run.h5"
    w = _writer(path)
    w.append_timeseries(_rows(0, 4))
    counts = w.counts()
    with pytest.raises(RunFileError, match="another process is writing"):
        _writer(path, counts=counts)
    with pytest.raises(RunFileError, match="another process is writing"):
        _writer(path)
    with RunFileReader(path) as r:  # the refused writers changed nothing
        np.testing.assert_array_equal(r.timeseries()["t"], np.arange(4.0))
    w.append_timeseries(_rows(4, 5))
    w.close()
    w = _writer(path, counts=counts)  # free again once the first writer closed
    w.close()
    with RunFileReader(path) as r:
        np.testing.assert_array_equal(r.timeseries()["t"], np.arange(4.0))


# ------------------------------------------------------------------ /profiles_onthefly
EDGES = np.array([0.0, 0.05, 0.1, 0.2, 0.5])


def _profile_writer(path, counts=None, edges=EDGES, every=5):
    rng = np.random.default_rng(3)
    radius = rng.uniform(0.4, 0.6, N)
    return RunFileWriter(path, scene_toml="", scene_json="{}", code_version="t", radius=radius, mass=radius**3,
                         fixed=np.zeros(N), z_faces=Z, counts=counts,
                         profiles={"edges": edges, "attrs": {"every": every, "interval": 1.0}})


def _profile_row(k):
    from demcouple.io.hdf5 import PROFILE_FIELDS

    rng = np.random.default_rng(300 + k)
    row = {name: rng.normal(size=EDGES.size - 1) for name in PROFILE_FIELDS}
    return dict(row, t=float(k + 1), t_start=float(k), n_samples=100 + k)


def test_profile_rows_round_trip_and_resume_truncation(tmp_path):
    from demcouple.io.hdf5 import PROFILE_FIELDS

    path = tmp_path / "run.h5"
    w = _profile_writer(path)
    rows = [_profile_row(k) for k in range(3)]
    w.append_profiles(rows[0])
    w.append_profiles(rows[1])
    counts = w.counts()
    assert counts["profiles"] == 2
    w.append_profiles(rows[2])  # after the checkpoint: dropped on resume
    w.close()
    w = _profile_writer(path, counts=counts)
    w.append_profiles(_profile_row(7))
    w.close()
    with RunFileReader(path) as r:
        p = r.profiles()
        g = r.file["profiles_onthefly"]
        for name, (units, _) in PROFILE_FIELDS.items():
            assert g[name].attrs["units"] == units and g[name].attrs["description"]
    np.testing.assert_array_equal(p["edges"], EDGES)
    np.testing.assert_array_equal(p["t"], [1.0, 2.0, 8.0])
    np.testing.assert_array_equal(p["n_samples"], [100, 101, 107])
    np.testing.assert_array_equal(p["phi"][1], rows[1]["phi"])
    assert p["every"] == 5


def test_profile_group_on_resume(tmp_path):
    """A run.h5 written without the group gets it on resume; other boxes or another cadence are refused."""
    path = tmp_path / "run.h5"
    w = _writer(path)
    w.append_timeseries(_rows(0, 3))
    counts = w.counts()
    w.close()
    w = _profile_writer(path, counts=counts)
    w.append_profiles(_profile_row(0))
    counts = w.counts()
    w.close()
    with RunFileReader(path) as r:
        assert r.profiles()["t"].tolist() == [1.0]
    with pytest.raises(RunFileError, match="other boxes or another cadence"):
        _profile_writer(path, counts=counts, edges=EDGES * 2)
    with pytest.raises(RunFileError, match="other boxes or another cadence"):
        _profile_writer(path, counts=counts, every=1)
    # a checkpoint older than the group (no "profiles" count): its rows are cut to none
    w = _profile_writer(path, counts={k: v for k, v in counts.items() if k != "profiles"})
    assert w.counts()["profiles"] == 0
    w.close()


@pytest.mark.parametrize("short", ["position", "contact_count", "contacts/force", "timeseries/Q"])
def test_a_snapshot_or_row_cut_by_a_kill_is_not_counted(tmp_path, short):
    """A SIGKILL between the appends of one snapshot can leave the datasets with different lengths on disk (HDF5
    writes the extents back in its own order: seen as /snapshots/t one longer than position after a SIGKILL in
    tests/io/test_checkpoint.py). The reader counts only the snapshots (and time-series rows) that every dataset
    holds whole, and reads each of them. Failed before: n_snapshots = len(t), snapshot(k) raised IndexError."""
    path = tmp_path / "run.h5"
    w = _writer(path)
    snaps, _ = _fill(w, n_rows=30, n_snap=3)
    w.close()
    with h5py.File(path, "r+") as f:  # the file as a kill during the third snapshot / last row can leave it
        if short == "timeseries/Q":
            f["timeseries/Q"].resize(29, axis=0)
        elif short.startswith("contacts/"):
            ds = f[short]
            ds.resize(ds.shape[0] - 1, axis=0)  # the last snapshot's contacts are not all there
        else:
            f["snapshots/" + short].resize(2, axis=0)
    with RunFileReader(path) as r:
        ts = r.timeseries()
        assert {v.shape[0] for v in ts.values()} == {29 if short == "timeseries/Q" else 30}
        n = r.n_snapshots
        assert n == (3 if short == "timeseries/Q" else 2)
        last = r.snapshot(n - 1)
        np.testing.assert_array_equal(last["position"], snaps[n - 1]["position"])
        np.testing.assert_array_equal(last["contact_force"], snaps[n - 1]["contact_force"])


def test_a_run_without_fluid_opens_its_run_file(tmp_path):
    """fluid.backend = none has no fluid grid: /fluid holds zero-width profile datasets. Before the fix h5py
    refused their chunk shape (16, 1) for a (0, 0) dataset and every vacuum run stopped with exit 1 while
    opening the outputs."""
    radius = np.full(4, 0.5)
    w = RunFileWriter(tmp_path / "run.h5", scene_toml="", scene_json="{}", code_version="t", radius=radius,
                      mass=radius**3, fixed=np.zeros(4, dtype=np.int32), z_faces=None)
    w.close()
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert f["fluid/z"].shape == (0,)
        assert f["fluid/u"].shape == (0, 0) and f["fluid/phi"].shape == (0, 0)
