"""The public Python API (demcouple.api, re-exported by ``demcouple``): load_scene from a path and from a mapping
with overrides, ``run`` of a tiny scene (its returned summary is summary.json's numbers), its errors, and run then
resume equal to one longer run, bit for bit (the pattern of tests/io/test_checkpoint.py, in process).

The runs: examples/fluvial.toml on a 15 d quasi-2D bed (128 grains), T_HALF = 0.5 then resumed to T_END = 1.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

import demcouple

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "fluvial.toml"
T_HALF, T_END = 0.5, 1.0
# summary.json keys that measure the machine, not the physics (tests/reference/pipeline_fingerprint.py)
WALL_KEYS = {"wall_seconds", "dem_seconds", "fluid_seconds", "coupling_seconds", "code_version"}


@pytest.fixture(scope="module")
def overrides(tmp_path_factory):
    cache = tmp_path_factory.mktemp("beds")
    return {"domain.length": 15.0, "run.bed_cache": str(cache), "run.snapshot_interval": 0.25,
            "run.vtk_interval": 0.5, "run.fluid_output_interval": 0.25, "run.profile_interval": 0.35}


def test_import_is_light_and_lists_the_api():
    code = ("import sys, demcouple; assert not [m for m in sys.modules if m.startswith('numba')], 'numba'; "
            "assert 'demcouple.simulation' not in sys.modules; print(sorted(demcouple.__all__))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for name in ("load_scene", "run", "open_run", "prepare", "SceneError"):
        assert name in r.stdout
    with pytest.raises(AttributeError):
        demcouple.no_such_name  # noqa: B018


def test_load_scene_from_path_and_mapping_with_overrides():
    a = demcouple.load_scene(SCENE, ["physics.Theta=0.25", "domain.length=15"])
    b = demcouple.load_scene(SCENE, {"physics.Theta": 0.25, "domain.length": 15})
    mapping = tomllib.loads(SCENE.read_text())
    c = demcouple.load_scene(mapping, {"physics.Theta": 0.25, "domain.length": 15.0})
    assert a.physics.Theta == b.physics.Theta == c.physics.Theta == 0.25
    assert a.domain.length == b.domain.length == c.domain.length == 15
    assert a.to_toml() == b.to_toml() == c.to_toml()
    assert tomllib.loads(SCENE.read_text()) == mapping  # the mapping given is not changed
    d = demcouple.load_scene(mapping, {"run.bed_cache": "/tmp/a folder", "run.settle": False})
    assert d.run.bed_cache == "/tmp/a folder" and d.run.settle is False
    assert demcouple.load_scene(a).to_toml() == a.to_toml()
    with pytest.raises(demcouple.SceneError, match="physics.not_a_key"):
        demcouple.load_scene(SCENE, {"physics.not_a_key": 1})
    with pytest.raises(demcouple.SceneError, match="physics.s"):
        demcouple.load_scene(mapping, ["physics.s=1"])
    with pytest.raises(demcouple.SceneError, match="missing.toml"):
        demcouple.load_scene(ROOT / "missing.toml")


@pytest.fixture(scope="module")
def reference(tmp_path_factory, overrides):
    """One run to T_END through the API."""
    out = tmp_path_factory.mktemp("ref") / "run"
    summary = demcouple.run(demcouple.load_scene(SCENE, {**overrides, "run.duration": T_END}), out, progress=False)
    return out, summary


def test_run_returns_what_summary_json_holds(reference):
    out, summary = reference
    for name in ("run.h5", "summary.json", "checkpoint.npz", "scene.resolved.toml", "run.log"):
        assert (out / name).is_file(), name
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["stop_reason"] == "duration" and on_disk["t_end"] >= T_END - 1e-9
    assert set(on_disk) <= set(summary)
    for key, value in on_disk.items():
        if isinstance(value, float) or value is None:
            got = summary[key]
            assert (value is None and (got is None or math.isnan(got))) or got == value, key
        else:
            assert summary[key] == value, key
    assert "scene: s = 2.65" in (out / "run.log").read_text()
    with demcouple.open_run(out) as run:
        assert run.summary["Q_star"] == summary["Q_star"]
        assert run.scene.to_toml() == demcouple.load_scene(out / "scene.resolved.toml").to_toml()


def test_run_refuses_a_folder_that_holds_a_run(reference, overrides):
    out, _ = reference
    before = (out / "summary.json").read_text()
    with pytest.raises(demcouple.RunFolderError, match="already holds a run"):
        demcouple.run(demcouple.load_scene(SCENE, overrides), out, progress=False)
    assert (out / "summary.json").read_text() == before
    with pytest.raises(demcouple.RunFolderError, match="already holds a run"):  # from_run: issue 13, built
        demcouple.run(demcouple.load_scene(SCENE, overrides), out, from_run=out)
    assert (out / "summary.json").read_text() == before


def test_resume_without_a_checkpoint_is_a_checkpoint_error(tmp_path, overrides):
    from demcouple.io.checkpoint import CheckpointError

    scene = demcouple.load_scene(SCENE, overrides)
    (tmp_path / "scene.resolved.toml").write_text(scene.to_toml())
    with pytest.raises(CheckpointError):
        demcouple.run(None, tmp_path, resume=True, progress=False)


def _numbers(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in WALL_KEYS and k != "null_reasons"}


def test_run_then_resume_is_one_longer_run(reference, overrides, tmp_path):
    ref, ref_summary = reference
    out = tmp_path / "run"
    first = demcouple.run(demcouple.load_scene(SCENE, {**overrides, "run.duration": T_HALF}), out, progress=False)
    assert T_HALF - 1e-9 <= first["t_end"] < T_END - 0.25  # stops at a coupling boundary
    longer = demcouple.load_scene(out / "scene.resolved.toml", {"run.duration": T_END})
    summary = demcouple.run(longer, out, resume=True, progress=False)
    with np.load(ref / "checkpoint.npz") as a, np.load(out / "checkpoint.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            if key != "meta":
                np.testing.assert_array_equal(b[key], a[key], err_msg=key, strict=True)
    with h5py.File(ref / "run.h5", "r") as fa, h5py.File(out / "run.h5", "r") as fb:
        names = []
        fa.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
        assert "timeseries/t" in names and "snapshots/position" in names and "profiles_onthefly/phi" in names
        for name in names:
            np.testing.assert_array_equal(fb[name][()], fa[name][()], err_msg=name, strict=True)
    ref_n, n = _numbers(ref_summary), _numbers(summary)
    assert n.keys() == ref_n.keys()
    for key in ref_n:
        same = n[key] == ref_n[key] or (isinstance(n[key], float) and math.isnan(n[key]) and math.isnan(ref_n[key]))
        assert same, (key, n[key], ref_n[key])
