"""``demcouple.io.run_folder.open_run``, the one reader of a run folder, on a tiny real run (`demcouple run`,
a 12 d slab for 3 time units with snapshots, fluid profiles and on-the-fly profile rows), and
``postprocess.reader.read_run`` reading through it."""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from demcouple.io.hdf5 import RunFileFormatError, Snapshot
from demcouple.io.run_folder import RunFolder, open_run
from demcouple.scene import load_scene

ROOT = Path(__file__).resolve().parents[2]
SCENE = """
[physics]
s = 2.65
Ga = 50.0
Theta = 0.2

[domain]
dims = "quasi2d"
length = 12.0
bed_layers = 4.0
height = 30.0

[run]
duration = 3.0
snapshot_interval = 0.5
vtk_interval = 0.0
fluid_output_interval = 0.5
checkpoint_interval = 0.0
profile_interval = 0.5
"""


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, bed_cache):
    root = tmp_path_factory.mktemp("tiny")
    (root / "scene.toml").write_text(SCENE)
    out = root / "run"
    r = subprocess.run([sys.executable, "-m", "demcouple", "run", str(root / "scene.toml"), "--out", str(out),
                        "--quiet", "--set", f"run.bed_cache={bed_cache}"], cwd=ROOT, capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return out


def test_scene_summary_and_arrays_are_those_of_the_files(tiny_run):
    with open_run(tiny_run) as run:
        assert isinstance(run, RunFolder) and run.path == tiny_run
        assert run.scene == load_scene(tiny_run / "scene.resolved.toml")
        assert run.scene_source == "scene.resolved.toml"
        assert run.scene.physics.Theta == 0.2 and run.scene.domain.length == 12.0
        raw = json.loads((tiny_run / "summary.json").read_text())
        assert set(run.summary) == set(raw)
        for key, value in raw.items():
            if value is None and key in raw["null_reasons"]:
                assert math.isnan(run.summary[key])  # a number not determined reads as NaN
            else:
                assert run.summary[key] == value
        assert run.null_reasons == raw["null_reasons"]
        with h5py.File(tiny_run / "run.h5", "r") as f:
            assert run.scene_dict == json.loads(f.attrs["scene_json"])
            assert run.code_version == f.attrs["code_version"]
            assert set(run.timeseries) == set(f["timeseries"])
            for name, values in run.timeseries.items():
                np.testing.assert_array_equal(values, f["timeseries"][name][...])
            for name in ("radius", "mass", "fixed"):
                np.testing.assert_array_equal(run.particles[name], f["particles"][name][...])
            np.testing.assert_array_equal(run.snapshot_t, f["snapshots/t"][...])
            assert run.n_snapshots == f["snapshots/t"].shape[0] >= 6
            for name in ("z", "t", "u", "l_m", "phi", "tau_f", "drag_force_density"):
                np.testing.assert_array_equal(run.fluid[name], f["fluid"][name][...])
            assert run.fluid["t"].size >= 6
            rows = run.profile_rows
            g = f["profiles_onthefly"]
            assert rows["t"].size == g["t"].shape[0] >= 5
            for name in g:
                np.testing.assert_array_equal(rows[name], g[name][...])
            assert rows["every"] == g.attrs["every"]
            k = run.n_snapshots - 1
            snap = run.snapshot(-1)
            assert isinstance(snap, Snapshot) and snap.t == f["snapshots/t"][k]
            np.testing.assert_array_equal(snap.position, f["snapshots/position"][k])
            np.testing.assert_array_equal(snap.omega, f["snapshots/omega"][k])
            c0, nc = int(f["snapshots/contact_start"][k]), int(f["snapshots/contact_count"][k])
            np.testing.assert_array_equal(snap.pair_i, f["contacts/pair_i"][c0:c0 + nc])
            np.testing.assert_array_equal(snap.pair_force, f["contacts/force"][c0:c0 + nc])
        assert [s.t for s in run.snapshots(1, None, 2)] == list(run.snapshot_t[1::2])
        assert "fluid_force" in run.description("snapshots/fluid_force")
        with pytest.raises(IndexError):
            run.snapshot(run.n_snapshots)


def test_opening_is_lazy_and_the_context_closes_run_h5(tiny_run):
    run = open_run(tiny_run)
    assert run._cache == {}  # nothing read yet: no snapshot, no series, not even the scene
    with run:
        assert run.timeseries is run.timeseries  # read once, kept
        assert set(run._cache) == {"timeseries"}
    assert not run._reader.file.id.valid
    assert run.timeseries["t"].size > 0  # what was read stays


def test_scene_falls_back_to_run_h5(tiny_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(tiny_run, copy)
    (copy / "scene.resolved.toml").unlink()
    (copy / "summary.json").unlink()  # a run killed before its end has none
    with open_run(copy) as run:
        assert run.scene == load_scene(tiny_run / "scene.resolved.toml")
        assert run.scene_source == "run.h5 scene_toml"
        assert run.summary == {} and run.null_reasons == {}


def test_read_run_takes_the_loaded_scene(tiny_run):
    from postprocess.reader import read_run

    run = read_run(tiny_run)
    scene = load_scene(tiny_run / "scene.resolved.toml")
    assert (run.s, run.Ga, run.Theta, run.slope_deg, run.area) == (
        scene.physics.s, scene.physics.Ga, scene.physics.Theta, scene.physics.slope_deg, scene.domain.area)
    assert run.scene_object == scene and run.added_mass_ratio == pytest.approx(0.5 / 2.65)
    with open_run(tiny_run) as folder:
        rows = run.onthefly_rows()
        assert set(rows) == set(folder.profile_rows)
        first, last = next(run.snapshots()), list(run.snapshots())[-1]
        np.testing.assert_array_equal(first.velocity, folder.snapshot(0).velocity)
        np.testing.assert_array_equal(last.contact_force, folder.snapshot(-1).contact_force)


def test_missing_or_foreign_files_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="run.h5"):
        open_run(tmp_path)
    with h5py.File(tmp_path / "run.h5", "w") as f:
        f.attrs["format_version"] = 7
    with pytest.raises(RunFileFormatError, match="format_version 7"):
        open_run(tmp_path)
    (tmp_path / "run.h5").write_text("not hdf5")
    with pytest.raises(ValueError, match="not a readable run.h5"):  # also an OSError
        open_run(tmp_path)
