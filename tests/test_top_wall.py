"""The reflective top wall (issue 10 item 26): the automatic domain.height, the top-wall contact count of the
drift kernel, and summary.json's z_max_reached / n_top_wall_contacts / clean."""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from demcouple import api
from demcouple import constants as C
from demcouple.scene import SceneError, auto_domain_height, ballistic_top_height, load_scene, scene_from_dict
from demcouple.dem.integrators import kick_drift

ROOT = Path(__file__).resolve().parents[1]
AEOLIAN = {"physics": {"s": 2000.0, "Ga": 30.0, "Theta": 0.087}}


# ---------------------------------------------------------------------------------------- automatic height
def test_default_height_is_the_ballistic_bound_of_the_scene():
    scene = scene_from_dict(AEOLIAN)
    bed, u2 = scene.domain.bed_height_estimate, scene.physics.u_star**2
    expected = bed + C.AUTO_HEIGHT_MARGIN * C.TOP_RISE_PER_U_STAR_SQUARED * u2
    assert scene.height_auto and scene.domain.height == math.ceil(expected)
    assert scene.domain.height == auto_domain_height(scene.physics, scene.domain)
    assert scene.top_wall_bound == pytest.approx(expected) == ballistic_top_height(scene.physics, scene.domain)
    assert scene.fluid.grid_top == scene.domain.height and scene.height_warning() is None
    # measured (docs/scene_reference.md, "The top wall"): at Theta = 0.087 grains reached the top at
    # 300 d (a lower bound of their rise) and 205 d in benchmarks/top_wall_height.py; the automatic top leaves
    # the margin on the larger rise
    assert scene.domain.height - bed >= C.AUTO_HEIGHT_MARGIN * (298.0 - bed)
    assert C.AUTO_HEIGHT_MARGIN >= 2.0
    # it scales with u*^2 = s Theta ...
    windy = scene.replace(physics={"Theta": 0.2})
    assert windy.height_auto and windy.domain.height - bed == pytest.approx(
        (scene.domain.height - bed) * 0.2 / 0.087, abs=1.0 + 0.2 / 0.087)  # each height rounded up to 1 d
    assert windy.fluid.grid_top == windy.domain.height
    # ... and a bedload scene keeps the minimum headroom above its bed
    fluvial = scene_from_dict({"physics": {"s": 2.65, "Ga": 50.0, "Theta": 0.2}})
    assert fluvial.domain.height == math.ceil(fluvial.domain.bed_height_estimate + C.AUTO_HEIGHT_MIN_HEADROOM)
    resolved = scene.to_dict()["resolved"]
    assert resolved["height_auto"] is True and resolved["height_ballistic_bound"] == scene.top_wall_bound


def test_explicit_height_is_kept_and_warned_about_below_the_bound():
    low = scene_from_dict({**AEOLIAN, "domain": {"height": 300.0}})
    assert low.domain.height == 300.0 and not low.height_auto
    message = low.height_warning()
    assert "domain.height = 300" in message and f"{low.top_wall_bound:.0f}" in message and "\n" not in message
    high = scene_from_dict({**AEOLIAN, "domain": {"height": 2000.0}})
    assert high.height_warning() is None
    assert scene_from_dict({**AEOLIAN, "domain": {"height": "auto"}}) == scene_from_dict(AEOLIAN)
    assert low.replace(physics={"Theta": 0.1}).domain.height == 300.0  # an explicit height stays
    with pytest.raises(SceneError, match="domain.height"):
        scene_from_dict({**AEOLIAN, "domain": {"height": "high"}})


def test_auto_height_round_trips_and_the_aeolian_example_uses_it():
    scene = load_scene(ROOT / "examples" / "aeolian.toml")
    assert scene.height_auto and scene.height_warning() is None
    again = scene_from_dict(tomllib.loads(scene.to_toml()))
    assert again == scene and again.domain.height == scene.domain.height


# ---------------------------------------------------------------------------------------- drift kernel
def test_kick_drift_counts_the_grains_reflected_at_the_top():
    n = 4
    position = np.array([[1.0, 0.0, 9.45], [2.0, 0.0, 9.6], [3.0, 0.0, 5.0], [4.0, 0.0, 9.45]])
    velocity = np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 1.0], [0.0, 0.0, 30.0], [0.0, 0.0, 0.0]])
    radius = np.full(n, 0.5)
    mass = np.ones(n)
    zeros = np.zeros((n, 3))
    args = (position, velocity, np.zeros((n, 3)), zeros, zeros, mass, mass, mass, np.zeros(n, np.uint8),
            np.zeros(3), 0.01, 10.0, 0.0, 10.0, radius, np.zeros((n, 3)), np.zeros((n, 3)))
    # tops after the drift (dt = 0.01): 9.95 + 0.1 (hit), 10.1 + 0.01 (hit), 5.5 + 0.3 (free), 9.95 (at rest)
    assert kick_drift(*args) == 2
    assert np.all(position[:, 2] + radius <= 10.0) and velocity[0, 2] < 0 and velocity[1, 2] < 0


# ---------------------------------------------------------------------------------------- summary.json
def launched_sim(make_scene, run_dir, speed):
    """Small fluvial scene without fluid (30 d top); the 5 highest mobile grains launched upwards at ``speed``
    [sqrt(g~ d)]: they rise speed^2/2 above their start (ballistic)."""
    scene = make_scene(fluid={"backend": "none"}, run={"duration": 12.0, "timeseries_interval": 0.05})
    sim = api.prepare(scene, run_dir)
    top = np.argsort(sim.state.position[:, 2])[-5:]
    sim.state.velocity[top, 2] = speed
    return sim, top


def test_summary_marks_a_run_whose_grains_touched_the_top_as_not_clean(make_scene, tmp_path):
    sim, _ = launched_sim(make_scene, tmp_path / "hit", 12.0)  # rise 72 d above ~6 d: far above the 30 d top
    sim.run(4.0)
    out = sim.summary("duration")
    assert out["n_top_wall_contacts"] >= 5 and out["clean"] is False
    assert out["z_max_reached"] == sim.scene.domain.height == out["domain_height"] == 30.0
    assert "top wall" in out["clean_reason"] and "domain.height" in out["clean_reason"]
    top_keys = ("domain_height", "z_max_reached", "n_top_wall_contacts", "clean", "clean_reason")
    assert json.loads(json.dumps({k: out[k] for k in top_keys}, allow_nan=False)) == {k: out[k] for k in top_keys}


def test_summary_of_a_run_below_the_top_is_clean_and_records_the_highest_grain(make_scene, tmp_path):
    speed = 4.0  # rise 8 d: the grains' tops stay below 30 d
    sim, top = launched_sim(make_scene, tmp_path / "free", speed)
    start = float(np.max(sim.state.position[top, 2] + sim.state.radius[top]))
    sim.run(4.0)
    out = sim.summary("duration")
    assert out["n_top_wall_contacts"] == 0 and out["clean"] is True and out["clean_reason"] is None
    # the highest sample is the ballistic apex speed^2/(2 g~) above the start, up to the sampling error
    # g~ (dt_s/2)^2/2 = 3e-4 d and the release of the resting contacts (dashpot impulse: ~3e-3 d)
    apex = start + speed**2 / 2.0
    assert out["z_max_reached"] == pytest.approx(apex, abs=0.02)
    assert out["z_max_reached"] < out["domain_height"] - 2.0


def test_check_warns_about_an_explicit_height_below_the_bound():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "demcouple", "check", str(ROOT / "examples" / "aeolian.toml"),
                        "--set", "domain.height=300"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "domain.height = 300" in r.stderr and "ballistic bound" in r.stderr
    r = subprocess.run([sys.executable, "-m", "demcouple", "check", str(ROOT / "examples" / "aeolian.toml")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "warning" not in r.stderr and "height = 350.0" in r.stdout
