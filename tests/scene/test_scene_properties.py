"""Property-based scene validation (issue 10 item 5, hypothesis): every scene drawn from the ranges of
docs/scene_reference.md either loads and runs a few steps or is refused with a SceneError, never another
exception; a value outside its documented range is always a SceneError that names its key."""
from __future__ import annotations

import math
import tempfile

import hypothesis
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from demcouple.scene import SceneError, scene_from_dict

BASE = {"physics": {"s": 2.65, "Ga": 50.0, "Theta": 0.2}}


def log_uniform(lo, hi):
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


# --- scenes from the documented ranges (docs/scene_reference.md), kept small so that a few steps are cheap ---
physics = st.fixed_dictionaries({
    "s": log_uniform(1.05, 5000.0), "Ga": log_uniform(1.0, 1e4), "Theta": st.floats(0.0, 0.5),
}, optional={
    "slope_deg": st.floats(-29.0, 29.0), "restitution": st.floats(0.05, 1.0), "friction": st.floats(0.0, 1.0),
    "polydispersity": st.floats(0.0, 0.49), "drag_c_inf": st.floats(0.1, 2.0), "drag_re_c": st.floats(0.0, 48.0),
    "added_mass": st.sampled_from(["auto", True, False]),
})
domain = st.fixed_dictionaries({
    "dims": st.sampled_from(["quasi2d", "3d"]), "length": st.floats(5.0, 25.0), "bed_layers": st.floats(0.5, 4.0),
}, optional={
    "width": st.floats(0.8, 5.0), "height": st.one_of(st.just("auto"), st.floats(10.0, 400.0)),
})
numerics = st.fixed_dictionaries({}, optional={
    "stiffness": st.one_of(st.just("auto"), log_uniform(300.0, 1e5)), "dt_fraction": st.floats(0.01, 0.5),
    "skin": st.floats(0.05, 2.0), "tangential_stiffness_ratio": st.floats(0.05, 1.0),
})
run = st.fixed_dictionaries({"seed": st.integers(0, 1000)}, optional={
    "profile_every": st.integers(0, 10), "profile_dz": st.floats(0.02, 1.0),
    "profile_stretch": st.floats(1.0, 2.0), "timeseries_interval": st.floats(1e-3, 0.05),
})
fluid = st.fixed_dictionaries({"backend": st.sampled_from(["builtin", "none"])}, optional={
    "coupling_interval": st.integers(1, 40), "grid_dz": st.floats(0.02, 0.2), "grid_fine_height": st.floats(0.0, 10.0),
    "grid_stretch": st.floats(1.0, 1.2), "kappa": st.floats(0.2, 0.6), "R_c": st.floats(1.0, 20.0),
})
scenes = st.fixed_dictionaries({"physics": physics, "domain": domain, "numerics": numerics, "run": run,
                                "fluid": fluid})

QUIET = {"snapshot_interval": 0.0, "vtk_interval": 0.0, "fluid_output_interval": 0.0, "checkpoint_interval": 0.0,
         "settle": False}  # settle = false: the poured lattice, so that an example costs a few steps, not a bed


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=[hypothesis.Phase.explicit, hypothesis.Phase.reuse, hypothesis.Phase.generate])
@given(scenes)
def test_scenes_in_the_documented_ranges_run_or_are_refused_with_a_scene_error(d):
    from demcouple import api

    d["run"].update(QUIET)
    try:
        scene = scene_from_dict(d)
    except SceneError as exc:
        assert "\n" not in str(exc)
        return
    with tempfile.TemporaryDirectory() as run_dir:
        sim = api.prepare(scene, run_dir)
        steps = 2 * scene.fluid.coupling_interval + 1  # two fluid solves after the one at rest
        sim.run(steps * scene.dt)
        sim.close()
    assert sim.step >= steps


# --- one value outside its documented range, the rest valid -------------------------------------------------
def below(x, open_=True):
    """Finite values below a lower bound x of a valid range: <= x when the range is open at x, else < x."""
    return st.floats(max_value=x, exclude_max=not open_, allow_nan=False, allow_infinity=False,
                     min_value=-1e9)


def above(x, open_=False):
    """Finite values above an upper bound x: >= x when the range is open at x, else > x."""
    return st.floats(min_value=x, exclude_min=not open_, allow_nan=False, allow_infinity=False, max_value=1e9)


OUT_OF_RANGE = [
    ("physics", "s", below(1.0)), ("physics", "Ga", below(0.0)), ("physics", "Theta", below(0.0, open_=False)),
    ("physics", "slope_deg", st.one_of(below(-30.0), above(30.0, open_=True))),
    ("physics", "restitution", st.one_of(below(0.0), above(1.0))),
    ("physics", "friction", below(0.0, open_=False)),
    ("physics", "polydispersity", st.one_of(below(0.0, open_=False), above(0.5, open_=True))),
    ("physics", "drag_c_inf", below(0.0)), ("physics", "drag_re_c", below(0.0, open_=False)),
    ("physics", "added_mass", st.sampled_from(["yes", "on", 1.5])),
    ("domain", "dims", st.sampled_from(["2d", "3D", "quasi-2d"])), ("domain", "length", below(5.0, open_=False)),
    ("domain", "width", st.one_of(below(0.942, open_=False), above(1.2))),
    ("domain", "bed_layers", below(0.0)), ("domain", "n_particles", st.integers(-1000, 20)),
    ("domain", "height", st.one_of(below(14.5, open_=False), st.sampled_from(["high", "none"]))),
    ("numerics", "stiffness", st.one_of(below(0.0), st.just("stiff"))),
    ("numerics", "dt", st.one_of(below(0.0), st.just("fast"), above(0.5))),
    ("numerics", "dt_fraction", st.one_of(below(0.0), above(0.5))),
    ("numerics", "skin", st.one_of(below(0.0), above(2.0))),
    ("numerics", "threads", st.integers(-100, -1)),
    ("numerics", "tangential_stiffness_ratio", st.one_of(below(0.0), above(1.0))),
    ("run", "duration", below(0.0)), ("run", "seed", st.integers(-100, -1)),
    ("run", "timeseries_interval", below(0.0)), ("run", "snapshot_interval", below(0.0, open_=False)),
    ("run", "checkpoint_interval", below(0.0, open_=False)),
    ("run", "target_rel_error", st.one_of(below(0.0), above(1.0, open_=True))),
    ("run", "profile_dz", st.one_of(below(0.0), above(1.0))),
    ("run", "profile_stretch", st.one_of(below(1.0, open_=False), above(2.0))),
    ("fluid", "backend", st.sampled_from(["fenics", "OpenFOAM", ""])),
    ("fluid", "coupling_interval", st.integers(-10, 0)),
    ("fluid", "grid_dz", st.one_of(below(0.0), above(0.2))),
    ("fluid", "grid_stretch", st.one_of(below(1.0, open_=False), above(1.2))),
    ("fluid", "kappa", below(0.0)), ("fluid", "R_c", below(0.0)),
    ("fluid", "tolerance", st.one_of(below(0.0), above(1.0, open_=True))), ("fluid", "max_iterations", st.integers(-10, 0)),
]


@pytest.mark.parametrize("section,key,values", OUT_OF_RANGE, ids=[f"{s}.{k}" for s, k, _ in OUT_OF_RANGE])
def test_a_value_outside_its_range_is_a_scene_error_naming_the_key(section, key, values):
    @settings(max_examples=15, deadline=None)
    @given(values)
    def check(value):
        d = {"physics": dict(BASE["physics"])}
        d.setdefault(section, {})[key] = value
        if (section, key) == ("domain", "n_particles"):
            d["domain"]["length"] = 20.0  # 20 glued grains: n_particles must be >= 21
        with pytest.raises(SceneError) as info:
            scene_from_dict(d)
        message = str(info.value)
        assert f"{section}.{key}" in message and "\n" not in message

    check()


@pytest.mark.parametrize("section,key", [("physics", "s"), ("physics", "Theta"), ("domain", "length"),
                                         ("numerics", "skin"), ("run", "duration"), ("fluid", "kappa")])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_numbers_are_scene_errors_naming_the_key(section, key, value):
    d = {"physics": dict(BASE["physics"])}
    d.setdefault(section, {})[key] = value
    with pytest.raises(SceneError, match=key):
        scene_from_dict(d)
