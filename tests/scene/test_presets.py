"""numerics.preset (issue 13 item 4): each preset loads, runs a few steps and sets the knobs its docs say; explicit
keys override it; "balanced" is the defaults; `demcouple check` prints the preset, its knobs, the expected error
and the projected wall time; the expected error is read from the trade's presets.json, never invented."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from demcouple import api
from demcouple.scene import SceneError, load_scene, scene_from_dict, without_later_defaults
from demcouple.scene import presets

ROOT = Path(__file__).resolve().parents[2]
FLUVIAL = ROOT / "examples" / "fluvial.toml"
# what docs/scene_reference.md says each preset sets (the table "numerics.preset")
DOCUMENTED = {
    "fast": {"numerics.dt_fraction": 0.1, "fluid.coupling_interval": 100, "fluid.grid_dz": 0.05,
             "run.profile_every": 100},
    "balanced": {"numerics.dt_fraction": 0.05, "fluid.coupling_interval": 20, "fluid.grid_dz": 0.05,
                 "run.profile_every": 5},
    "accurate": {"numerics.dt_fraction": 0.02, "fluid.coupling_interval": 5, "fluid.grid_dz": 0.025,
                 "run.profile_every": 1},
}
TINY = {"physics": {"s": 2.65, "Ga": 50.0, "Theta": 0.2},
        "domain": {"dims": "quasi2d", "length": 10.0, "bed_layers": 3.0, "height": 30.0},
        "run": {"snapshot_interval": 0.0, "vtk_interval": 0.0, "fluid_output_interval": 0.0,
                "checkpoint_interval": 0.0}}


def _value(scene, dotted):
    section, key = dotted.split(".")
    return getattr(getattr(scene, section), key)


def _preset(name):
    return [f'numerics.preset="{name}"']


@pytest.mark.parametrize("name", list(DOCUMENTED))
def test_each_preset_sets_the_knobs_its_docs_say(name):
    scene = load_scene(FLUVIAL, _preset(name))
    assert scene.numerics.preset == name
    assert {k: _value(scene, k) for k in DOCUMENTED[name]} == DOCUMENTED[name]


def test_the_documented_table_is_the_code_table():
    """docs/scene_reference.md's preset table holds the values of presets.PRESETS (one row per knob)."""
    text = (ROOT / "docs" / "scene_reference.md").read_text()
    for key in DOCUMENTED["fast"]:
        row = next(line for line in text.splitlines() if line.startswith(f"| `{key}` |") and line.count("|") == 6)
        cells = [c.strip().strip("`") for c in row.strip("|").split("|")]
        assert [float(c) for c in cells[1:4]] == [DOCUMENTED[n][key] for n in ("fast", "balanced", "accurate")]


def test_balanced_is_exactly_the_defaults():
    plain = load_scene(FLUVIAL)
    balanced = load_scene(FLUVIAL, _preset("balanced"))
    assert plain == balanced and plain.numerics.preset == "balanced" and presets.PRESETS["balanced"] == {}
    # what identifies a trajectory of an old run folder (io.checkpoint.scene_fingerprint) is unchanged
    assert "preset" not in without_later_defaults(plain.to_dict())["numerics"]


def test_explicit_keys_override_the_preset(tmp_path):
    scene = load_scene(FLUVIAL, _preset("fast") + ["fluid.coupling_interval=50"])
    assert scene.fluid.coupling_interval == 50 and scene.numerics.dt_fraction == 0.1
    d = tomllib.loads(FLUVIAL.read_text())
    d.setdefault("numerics", {}).update(preset="accurate", dt_fraction=0.04)
    scene = scene_from_dict(d)
    assert scene.numerics.dt_fraction == 0.04 and scene.fluid.coupling_interval == 5
    rows = {r["key"]: r for r in presets.knob_report(scene)}
    assert rows["numerics.dt_fraction"]["overridden"] and not rows["fluid.coupling_interval"]["overridden"]


def test_a_preset_scene_round_trips_through_its_resolved_toml():
    scene = load_scene(FLUVIAL, _preset("fast") + ["run.profile_every=3"])
    assert scene_from_dict(tomllib.loads(scene.to_toml())) == scene


def test_an_unknown_preset_is_one_line_naming_the_key():
    with pytest.raises(SceneError) as exc:
        load_scene(FLUVIAL, _preset("quick"))
    msg = str(exc.value)
    assert "\n" not in msg and "numerics.preset" in msg and '"fast" | "balanced" | "accurate"' in msg


def test_expected_error_is_read_from_presets_json_or_not_measured(tmp_path):
    missing = tmp_path / "none.json"
    assert presets.expected_error("fast", 2.65, missing) == f"fluvial: {presets.NOT_MEASURED}"
    path = tmp_path / "presets.json"  # the format benchmarks/trade_analysis.py writes
    path.write_text(json.dumps({"fast": {"fluvial": {"Q_star_rel_err": 0.031, "M_star_rel_err": 0.012,
                                                     "cost_per_time_unit_s": 2.5, "source": "abc123, trade"}}}))
    line = presets.expected_error("fast", 2.65, path)
    assert "Q* 3.1 %" in line and "M* 1.2 %" in line and "2.5 s per time unit" in line and "abc123" in line
    assert presets.expected_error("fast", 2000.0, path) == f"aeolian: {presets.NOT_MEASURED}"
    assert presets.expected_error("accurate", 2.65, path) == f"fluvial: {presets.NOT_MEASURED}"
    path.write_text(json.dumps({"accurate": {"aeolian": {  # with the error bars and seeds trade_analysis adds
        "Q_star_rel_err": 0.01, "M_star_rel_err": 0.02, "cost_per_time_unit_s": 40.0, "Q_star_rel_err_sigma": 0.005,
        "M_star_rel_err_sigma": None, "n_seeds": 4, "source": "def456"}}}))
    line = presets.expected_error("accurate", 2000.0, path)
    assert "Q* 1 % +- 0.5 %" in line and "M* 2 % (relative" in line and "4 seeds" in line and "40 s per time unit" in line


def test_check_prints_the_preset_its_knobs_the_error_and_the_projected_wall_time():
    r = subprocess.run([sys.executable, "-m", "demcouple", "check", str(FLUVIAL), "--set", 'numerics.preset="fast"',
                        "--set", "fluid.coupling_interval=50"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "# numerics.preset = fast" in out
    assert "numerics.dt_fraction = 0.1 (set by the preset)" in out
    assert "fluid.coupling_interval = 50 (overridden: the preset sets 100)" in out
    assert "# expected error: fluvial: " in out
    if not presets.PRESETS_JSON.exists():
        assert presets.NOT_MEASURED in out
    m = re.search(r"projected wall time: (\S+) min on one core = (\S+) particle-steps", out)
    scene = load_scene(FLUVIAL, _preset("fast") + ["fluid.coupling_interval=50"])
    steps = scene.domain.n_particles_resolved * scene.run.duration / scene.dt
    assert m and float(m.group(2)) == pytest.approx(steps, rel=1e-2)
    assert float(m.group(1)) == pytest.approx(steps * presets.STORED_COST["fluvial"]["cpu_s_per_particle_step"] / 60,
                                              rel=1e-2)
    assert "requirements:" in out and "onthefly_profiles on (run.profile_every = 100" in out
    assert scene_from_dict(tomllib.loads(out)) == scene  # the report is TOML comments: still a loadable scene


def test_check_projects_an_aeolian_scene_at_the_aeolian_cost():
    """Per particle-step, saltation costs ~5x less than bedload (a 13x smaller dt, fewer neighbour-list rebuilds):
    an aeolian scene is projected with the aeolian trade's measured cost, not the fluvial one."""
    aeolian = ROOT / "examples" / "aeolian.toml"
    r = subprocess.run([sys.executable, "-m", "demcouple", "check", str(aeolian)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    m = re.search(r"projected wall time: (\S+) min on one core = (\S+) particle-steps", r.stdout)
    scene = load_scene(aeolian)
    steps = scene.domain.n_particles_resolved * scene.run.duration / scene.dt
    assert presets.regime(scene.physics.s) == "aeolian"
    assert m and float(m.group(1)) == pytest.approx(
        steps * presets.STORED_COST["aeolian"]["cpu_s_per_particle_step"] / 60, rel=1e-2)
    assert "stored for aeolian scenes" in r.stdout


@pytest.mark.parametrize("name", list(DOCUMENTED))
def test_each_preset_runs_a_few_steps(name, tmp_path):
    d = json.loads(json.dumps(TINY))
    d["numerics"] = {"preset": name}
    d["run"]["bed_cache"] = str(tmp_path / "beds")
    scene = scene_from_dict(d)
    steps = 2 * scene.fluid.coupling_interval + 1  # two fluid solves after the one at rest
    scene = scene.replace(run={"duration": steps * scene.dt})
    summary = api.run(scene, tmp_path / "run", progress=False)
    assert summary["steps"] >= steps if "steps" in summary else True
    log = (tmp_path / "run" / "run.log").read_text()
    assert f"numerics.preset: {name}; requirements: contacts on" in log
    assert "onthefly_profiles on" in log  # every preset keeps them: off biases M* (presets.py)


def test_check_measure_times_the_scene_itself(tmp_path):
    scene = tmp_path / "tiny.toml"
    scene.write_text('[physics]\ns = 2.65\nGa = 50.0\nTheta = 0.2\n[domain]\ndims = "quasi2d"\nlength = 10.0\n'
                     f'bed_layers = 3.0\nheight = 30.0\n[run]\nduration = 1.0\nbed_cache = "{tmp_path / "beds"}"\n')
    r = subprocess.run([sys.executable, "-m", "demcouple", "check", str(scene), "--measure", "0.5"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    m = re.search(r"projected wall time: .* x (\S+) wall s per particle-step, measured now: this scene, (\d+) steps "
                  r"of (\d+) grains in (\S+) s wall", r.stdout)
    assert m and int(m.group(2)) > 0 and float(m.group(1)) == pytest.approx(
        float(m.group(4)) / (int(m.group(2)) * int(m.group(3))), rel=0.02)
    r = subprocess.run([sys.executable, "-m", "demcouple", "check", str(scene), "--measure", "0"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--measure" in r.stderr
