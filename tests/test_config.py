"""Scene loading, validation, overrides and the TOML round trip (demcouple/scene/__init__.py)."""
import dataclasses
import json
import math
import re
import tomllib
from pathlib import Path

import pytest

from demcouple import constants as C
from demcouple.scene import (Domain, Fluid, Material, Numerics, OpenFOAMOptions, Physics, RunControl, Scene,
                              SceneError, apply_overrides, load_scene, scene_from_dict)
from demcouple.dem import timestep

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ["fluvial", "aeolian", "mars_wind"]
BASE = {"physics": {"s": 2.65, "Ga": 50.0, "Theta": 0.3}}


def with_(**sections):
    d = {"physics": dict(BASE["physics"])}
    for name, table in sections.items():
        d.setdefault(name, {}).update(table)
    return d


def expect_error(d, *fragments):
    with pytest.raises(SceneError) as info:
        scene_from_dict(d)
    message = str(info.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message
    return message


# --- examples ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", EXAMPLES)
def test_examples_load_and_round_trip(name):
    scene = load_scene(ROOT / "examples" / f"{name}.toml")
    assert isinstance(scene, Scene)
    assert scene.dt < scene.stability_limit
    again = scene_from_dict(tomllib.loads(scene.to_toml()))
    assert again == scene


def test_fluvial_and_aeolian_are_the_paper_conditions():
    fluvial = load_scene(ROOT / "examples" / "fluvial.toml")
    aeolian = load_scene(ROOT / "examples" / "aeolian.toml")
    # the paper's Fig. 2 conditions (issue 2); Theta, sizes and durations are the examples' own choices
    assert (fluvial.physics.s, fluvial.physics.Ga) == (2.65, 50.0)
    assert (aeolian.physics.s, aeolian.physics.Ga) == (2000.0, 5.0)
    assert fluvial.domain.height > fluvial.domain.bed_height_estimate + 5
    assert fluvial.physics.added_mass_enabled and not aeolian.physics.added_mass_enabled


def test_mars_example_uses_the_material_section():
    scene = load_scene(ROOT / "examples" / "mars_wind.toml")
    assert scene.material is not None and scene.material.preset == "mars_air"
    assert scene.physics.s == pytest.approx(3000.0 / 0.02)
    summary = scene.material_summary()
    assert "Ga" in summary and "time unit" in summary and len(summary.splitlines()) > 5


# --- derived values ---------------------------------------------------------------------------------------
def test_physics_derived_values():
    p = Physics(s=4.0, Ga=10.0, Theta=0.25, slope_deg=10.0)
    assert p.rho_f == 0.25 and p.nu == pytest.approx(0.2) and p.tau == 0.25
    assert p.u_star == pytest.approx(1.0) and p.gravity_full == pytest.approx(4.0 / 3.0)
    gx, gy, gz = p.gravity_vector
    a = math.radians(10.0)
    assert gx == pytest.approx(4.0 / 3.0 * math.sin(a)) and gy == 0.0 and gz == pytest.approx(-math.cos(a))
    assert p.added_mass_enabled  # auto, s < 100
    assert not Physics(s=4.0, Ga=10.0, Theta=0.2, added_mass=False).added_mass_enabled
    assert not Physics(s=C.ADDED_MASS_AUTO_MAX_S, Ga=10.0, Theta=0.2).added_mass_enabled
    assert Physics(s=2000.0, Ga=5.0, Theta=0.2, added_mass=True).added_mass_enabled


def test_defaults_come_from_constants():
    p = Physics(s=2.65, Ga=50.0, Theta=0.3)
    assert p.restitution == C.DEFAULT_RESTITUTION and p.friction == C.DEFAULT_FRICTION
    assert p.polydispersity == C.DEFAULT_POLYDISPERSITY
    n = Numerics()
    assert n.stiffness == "auto" and n.dt_fraction == C.DEFAULT_DT_FRACTION
    assert Fluid().kappa == C.KAPPA and Fluid().R_c == C.MIXING_LENGTH_RC


def test_particle_counts_and_bed_height():
    assert Domain(length=1181.0, bed_layers=8.5).n_particles_resolved == round(1181 * 8.5)
    d3 = Domain(dims="3d", length=20.0, width=10.0, bed_layers=5.0)
    assert d3.n_particles_resolved == round(5.0 * 200.0 * 0.6 / (math.pi / 6))
    assert d3.bed_height_estimate == pytest.approx(6.0)
    dn = Domain(length=100.0, n_particles=500)
    assert dn.bed_layers is None and dn.n_particles_resolved == 500
    assert dn.bed_height_estimate == pytest.approx(6.0)
    assert Domain().bed_layers == 8.5 and Domain().area == 100.0


def test_auto_dt_and_resolved_dict():
    scene = scene_from_dict(BASE)
    p = scene.physics
    assert scene.dt == timestep.auto_timestep(scene.stiffness, p.restitution, p.polydispersity,
                                              C.DEFAULT_DT_FRACTION)
    d = scene.to_dict()
    json.dumps(d)
    assert d["resolved"]["dt"] == scene.dt and d["resolved"]["n_particles"] == 850
    assert d["physics"]["s"] == 2.65 and d["fluid"]["grid_top"] == scene.domain.height
    explicit = scene_from_dict(with_(numerics={"dt": 1e-3}))
    assert explicit.dt == 1e-3


# --- validation errors ------------------------------------------------------------------------------------
@pytest.mark.parametrize("key,value", [("s", 0.8), ("s", 1.0), ("Ga", 0.0), ("Ga", -3.0), ("Theta", -0.01),
                                       ("restitution", 0.0), ("restitution", 1.5), ("friction", -0.1),
                                       ("polydispersity", 0.5), ("slope_deg", 30.0), ("drag_c_inf", 0.0),
                                       ("added_mass", "maybe"), ("s", "heavy")])
def test_physics_errors_name_the_key(key, value):
    expect_error(with_(physics={key: value}), f"physics.{key}")


def test_density_ratio_message_explains_the_range():
    message = expect_error(with_(physics={"s": 0.8}), "physics.s = 0.8", "> 1", "heavier than the fluid")
    assert message.startswith("physics.s")


@pytest.mark.parametrize("section,key,value", [
    ("domain", "length", -10.0), ("domain", "length", 3.0), ("domain", "width", 0.0), ("domain", "dims", "2d"),
    ("domain", "bed_layers", -1.0), ("numerics", "stiffness", 0.0), ("numerics", "dt", "fast"),
    ("numerics", "dt", -1e-3), ("numerics", "dt_fraction", 0.6), ("numerics", "skin", 0.0),
    ("numerics", "threads", -1), ("run", "duration", 0.0), ("run", "seed", 1.5), ("run", "settle", "yes"),
    ("run", "target_rel_error", 0.0), ("fluid", "backend", "fenics"), ("fluid", "coupling_interval", 0),
    ("fluid", "grid_dz", 0.5), ("fluid", "grid_stretch", 1.5), ("fluid", "grid_top", 5.0),
])
def test_section_errors_name_the_key(section, key, value):
    expect_error(with_(**{section: {key: value}}), f"{section}.{key}")


def test_3d_needs_a_width_of_two():
    expect_error(with_(domain={"dims": "3d", "width": 1.0}), "domain.width", ">= 2")
    assert scene_from_dict(with_(domain={"dims": "3d", "width": 4.0, "length": 10.0})).domain.periodic_width == 4.0


def test_domain_too_small_for_the_bed():
    expect_error(with_(domain={"height": 12.0, "bed_layers": 8.5}), "domain.height", "14.5")
    expect_error(with_(domain={"height": 30.0, "n_particles": 5000}), "domain.height")


def test_bed_layers_and_n_particles_are_exclusive():
    expect_error(with_(domain={"bed_layers": 5.0, "n_particles": 100}), "domain.bed_layers", "domain.n_particles")


def test_dt_above_the_stability_limit():
    scene = scene_from_dict(BASE)
    limit = scene.stability_limit
    m_ij = timestep.smallest_pair_mass(C.DEFAULT_POLYDISPERSITY)
    k_t = C.TANGENTIAL_STIFFNESS_RATIO * C.DEFAULT_STIFFNESS
    assert limit == min(timestep.stability_limit(C.DEFAULT_STIFFNESS, C.DEFAULT_RESTITUTION, m_ij),
                        timestep.tangential_stability_limit(k_t, C.DEFAULT_RESTITUTION, m_ij),
                        timestep.tangential_stability_limit(k_t, C.DEFAULT_RESTITUTION, m_ij, 0.5 / 2.65))
    message = expect_error(with_(numerics={"dt": 1.01 * limit}), "numerics.dt", "stability limit", '"auto"')
    assert re.search(r"limit [0-9.e-]+", message)
    scene_from_dict(with_(numerics={"dt": 0.99 * limit}))  # just below: fine


def test_auto_dt_fraction_too_large_for_a_damped_contact():
    expect_error(with_(physics={"restitution": 0.05}, numerics={"dt_fraction": 0.5}), "numerics.dt_fraction")


def test_unknown_keys_suggest_the_right_one():
    expect_error(with_(physics={"Thta": 0.2}), "physics.Thta", "did you mean physics.Theta")
    expect_error({**BASE, "domian": {}}, "domian", "did you mean domain")
    expect_error(with_(fluid={"openfoam": {"n_cell": 10}}), "fluid.openfoam.n_cell", "did you mean fluid.openfoam.n_cells")
    expect_error(with_(run={"snapshot_intervall": 1.0}), "run.snapshot_intervall", "run.snapshot_interval")


def test_missing_physics_without_material():
    expect_error({"physics": {"s": 2.65, "Ga": 50.0}}, "physics.Theta", "[material]")


def test_openfoam_options():
    scene = scene_from_dict(with_(fluid={"backend": "openfoam", "openfoam": {"dims": 2, "bed_profile": "bump"}}))
    assert isinstance(scene.fluid.openfoam, OpenFOAMOptions) and scene.fluid.openfoam.dims == 2
    expect_error(with_(fluid={"openfoam": {"dims": 3}}), "fluid.openfoam.dims")
    expect_error(with_(fluid={"openfoam": {"bed_profile": "bump"}}), "fluid.openfoam.bed_profile", "dims = 2")
    expect_error(with_(fluid={"openfoam": {"closure": "kepsilon"}}), "fluid.openfoam.closure")


def test_openfoam_picard_keys_default_and_are_set_by_the_scene():
    opts = scene_from_dict(with_()).fluid.openfoam
    assert (opts.picard_max, opts.picard_tolerance, opts.predictor) == (30, 1e-7, "newton")
    opts = scene_from_dict(apply_overrides(with_(), ["fluid.openfoam.picard_max=5",
                                                     "fluid.openfoam.picard_tolerance=1e-5",
                                                     'fluid.openfoam.predictor="picard"'])).fluid.openfoam
    assert (opts.picard_max, opts.picard_tolerance, opts.predictor) == (5, 1e-5, "picard")
    assert isinstance(opts.picard_max, int) and isinstance(opts.picard_tolerance, float)


@pytest.mark.parametrize("key,value,fragment", [
    ("picard_max", 0, ">= 1"), ("picard_max", -3, ">= 1"), ("picard_max", 2.5, "an integer"),
    ("picard_max", "many", "an integer"), ("picard_tolerance", 0.0, "> 0"), ("picard_tolerance", -1e-7, "> 0"),
    ("picard_tolerance", "tight", "a number"), ("predictor", "euler", '"newton" | "picard"'),
    ("predictor", "Newton", 'did you mean "newton"'), ("predictor", 1, "must be a string"),
])
def test_openfoam_picard_keys_bad_values_name_the_key_and_range(key, value, fragment):
    expect_error(with_(fluid={"openfoam": {key: value}}), f"fluid.openfoam.{key}", fragment)


def test_resolved_scene_without_the_picard_keys_loads_with_defaults(tmp_path):
    """A scene.resolved.toml written before picard_max, picard_tolerance and predictor were keys (an old run
    folder, --resume) still loads, with the defaults."""
    scene = scene_from_dict(with_(fluid={"backend": "openfoam"}))
    text = scene.to_toml()
    old = "\n".join(line for line in text.splitlines()
                    if not line.startswith(("picard_max =", "picard_tolerance =", "predictor =")))
    assert old != text and "picard" not in old
    path = tmp_path / "scene.resolved.toml"
    path.write_text(old)
    assert load_scene(path) == scene


@pytest.mark.parametrize("fluid,digest", [
    ({}, "6c85c5ea6a3081218baad647702f99c5b8943168a10d506474e6f72b5b2eeda2"),
    ({"backend": "openfoam"}, "f685d8652c6a4b4142ed10a063e5a5a94a9915fe3dd4cbcc8328bcd6f713a896"),
])
def test_checkpoint_fingerprint_of_a_scene_is_what_it_was_before_the_picard_keys(fluid, digest):
    """--resume of an old run folder: its checkpoint holds the scene fingerprint computed before
    fluid.openfoam.picard_max, picard_tolerance and predictor existed (digests made with the scene module of
    16b7c87); the same scene, now with the keys at their defaults, must give the same fingerprint, and a
    non-default value a different one."""
    from demcouple.io.checkpoint import scene_fingerprint

    assert scene_fingerprint(scene_from_dict(with_(fluid=fluid))) == digest
    other = scene_from_dict(with_(fluid={**fluid, "openfoam": {"picard_max": 5}}))
    assert scene_fingerprint(other) != digest


# --- material ---------------------------------------------------------------------------------------------
def test_material_and_physics_both_given():
    d = with_(material={"preset": "earth_air", "diameter": 2.5e-4, "u_star": 0.4})
    expect_error(d, "physics.s", "[material]")


def test_material_conversion_into_physics():
    scene = scene_from_dict({"material": {"diameter": 242e-6, "rho_p": 2500.0, "rho_f": 1.225, "nu": 1.5e-5,
                                          "gravity": 9.81, "Theta": 0.02}})
    assert scene.physics.s == pytest.approx(2040.8, rel=1e-4)
    assert scene.physics.Ga == pytest.approx(35.5, rel=2e-3)
    assert scene.physics.Theta == 0.02
    assert scene_from_dict(tomllib.loads(scene.to_toml())) == scene


def test_material_errors():
    expect_error({"material": {"preset": "pluto", "diameter": 1e-4, "u_star": 0.3}}, "material.preset")
    expect_error({"material": {"preset": "earth_air", "diameter": 1e-4}}, "material.u_star", "exactly one")
    expect_error({"material": {"preset": "earth_air", "diameter": 1e-4, "u_star": 0.3, "Theta": 0.1}},
                 "exactly one")
    expect_error({"material": {"preset": "earth_air", "u_star": 0.3}}, "material.diameter")
    expect_error({"material": {"preset": "earth_air", "diameter": -1e-4, "u_star": 0.3}}, "material.diameter")
    expect_error({"material": {"preset": "earth_water", "diameter": 1e-4, "u_star": 0.3, "rho_p": 900.0}},
                 "material.rho_p")


def test_material_preset_is_overridden_by_explicit_keys():
    m = Material(preset="earth_air", diameter=1e-4, u_star=0.3, rho_p=2500.0)
    assert m.rho_p == 2500.0 and m.rho_f == 1.225 and m.gravity == C.STANDARD_GRAVITY


# --- overrides and replace --------------------------------------------------------------------------------
def test_overrides():
    path = ROOT / "examples" / "fluvial.toml"
    scene = load_scene(path, overrides=["physics.Theta=0.1", "fluid.openfoam.dims=2", "physics.added_mass=false",
                                        "run.bed_cache=/tmp/beds", "domain.n_particles=400"])
    assert scene.physics.Theta == 0.1 and scene.fluid.openfoam.dims == 2 and scene.physics.added_mass is False
    assert scene.run.bed_cache == "/tmp/beds" and scene.domain.n_particles_resolved == 400
    assert scene.domain.bed_layers is None


@pytest.mark.parametrize("override,fragment", [("physics.Thta=0.1", "physics.Thta"),
                                                ("phsyics.Theta=0.1", "phsyics"),
                                                ("physics.Theta", "physics.Theta"),
                                                ("physics.Theta=-1", "physics.Theta"),
                                                ("fluid.openfoam.dimz=2", "fluid.openfoam.dimz")])
def test_bad_overrides(override, fragment):
    with pytest.raises(SceneError, match=re.escape(fragment)):
        load_scene(ROOT / "examples" / "fluvial.toml", overrides=[override])


def test_apply_overrides_does_not_modify_its_input():
    d = with_(domain={"length": 50.0})
    out = apply_overrides(d, ["domain.length=60"])
    assert d["domain"]["length"] == 50.0 and out["domain"]["length"] == 60


def test_replace_revalidates():
    scene = scene_from_dict(BASE)
    other = scene.replace(physics={"Theta": 0.1})
    assert other.physics.Theta == 0.1 and scene.physics.Theta == 0.3
    assert scene.replace(domain={"height": 50.0}).fluid.grid_top == 50.0
    with pytest.raises(SceneError, match="physics.s"):
        scene.replace(physics={"s": 0.5})
    with pytest.raises(SceneError, match="physiks"):
        scene.replace(physiks={})
    assert dataclasses.is_dataclass(scene.replace(run=RunControl(duration=5.0)).run)


def test_frozen():
    scene = scene_from_dict(BASE)
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.physics.s = 3.0  # type: ignore[misc]


def test_load_scene_file_errors(tmp_path):
    with pytest.raises(SceneError, match="not found"):
        load_scene(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[physics\ns = 2\n")
    with pytest.raises(SceneError, match="invalid TOML"):
        load_scene(bad)


def test_every_key_is_documented():
    text = (ROOT / "docs" / "scene_reference.md").read_text()
    for cls in (Physics, Domain, Numerics, RunControl, Fluid, OpenFOAMOptions, Material):
        for f in dataclasses.fields(cls):
            assert f"`{f.name}`" in text, f"{cls.__name__}.{f.name} missing from docs/scene_reference.md"


def test_top_level_key_outside_a_section():
    expect_error({"s": 2.65, **BASE}, "s = 2.65", "did you mean physics.s")


def test_3d_scene_with_target_error_round_trips():
    scene = scene_from_dict(with_(domain={"dims": "3d", "width": 4.0, "length": 20.0},
                                  run={"target_rel_error": 0.02, "seed": 7}))
    assert scene_from_dict(tomllib.loads(scene.to_toml())) == scene
    assert "target_rel_error = 0.02" in scene.to_toml()


def test_auto_stiffness_keeps_model_notes_value_at_low_u_star_and_raises_it_for_strong_wind():
    calm = scene_from_dict({**BASE, "physics": {"s": 2.65, "Ga": 50.0, "Theta": 0.05}})
    assert calm.stiffness == C.DEFAULT_STIFFNESS  # u* = 0.36: the model_notes value is stiff enough
    windy = scene_from_dict({**BASE, "physics": {"s": 2000.0, "Ga": 5.0, "Theta": 0.05}})
    k = windy.stiffness
    m_max = math.pi / 6 * (1 + windy.physics.polydispersity) ** 3
    # a head-on impact of the largest grain at 2 u* then overlaps AUTO_STIFFNESS_OVERLAP (undamped bound)
    assert 2 * windy.physics.u_star * math.sqrt(m_max / k) == pytest.approx(C.AUTO_STIFFNESS_OVERLAP)
    fixed = scene_from_dict({**BASE, "physics": {"s": 2000.0, "Ga": 5.0, "Theta": 0.05},
                             "numerics": {"stiffness": 1000.0}})
    assert fixed.stiffness == 1000.0


# --- issue 10: scenes that passed validation and then crashed or ran wrongly --------------------------------
def test_a_bed_without_a_mobile_grain_is_refused_at_load():
    """Item 1: the glued bottom layer of a 10 d slab takes 10 grains; bed.settle raised a ValueError later."""
    expect_error(with_(domain={"length": 10.0, "bed_layers": 1.0, "height": 50.0}), "domain.bed_layers", "> 1.05")
    expect_error(with_(domain={"length": 10.0, "n_particles": 10, "height": 50.0}), "domain.n_particles", ">= 11")
    smallest = scene_from_dict(with_(domain={"length": 10.0, "n_particles": 11, "height": 50.0})).domain
    assert smallest.n_particles_resolved - smallest.n_glued == 1
    assert scene_from_dict(with_(domain={"length": 10.0, "bed_layers": 1.06, "height": 50.0})).domain.n_particles_resolved == 11
    # 3d: 10 x 4 glued grains, 0.6 x 40/(pi/6) = 45.8 grains per layer
    expect_error(with_(domain={"dims": "3d", "length": 10.0, "width": 4.0, "bed_layers": 0.88, "height": 40.0}),
                 "domain.bed_layers", "> 0.8835")


@pytest.mark.parametrize("dims,length,width", [("quasi2d", 10.0, 1.0), ("quasi2d", 37.5, 1.0), ("3d", 10.0, 4.0),
                                               ("3d", 7.3, 2.6), ("3d", 5.0, 12.0)])
def test_the_glued_count_is_the_glued_layer_of_bed(dims, length, width):
    import numpy as np

    from demcouple.bed import glued_layer

    position, _ = glued_layer(np.random.default_rng(1), None, length, width, dims, 0.2)
    assert position.shape[0] == Domain(dims=dims, length=length, width=width, height=50.0).n_glued


def test_cli_refuses_a_bed_without_a_mobile_grain_with_exit_2():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "demcouple", "check", str(ROOT / "examples" / "fluvial.toml"),
                        "--set", "domain.length=10", "--set", "domain.bed_layers=1"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "domain.bed_layers" in r.stderr and "1.05" in r.stderr


def test_periodic_lengths_hold_two_contact_distances():
    """Item 2: the kernels take one (the minimum) image: right while every period >= 2 d_max = 2 (1 + p)."""
    expect_error(with_(domain={"dims": "3d", "length": 10.0, "width": 2.0}), "domain.width", ">= 2.4")
    expect_error(with_(physics={"polydispersity": 0.4}, domain={"dims": "3d", "length": 10.0, "width": 2.7}),
                 "domain.width", ">= 2.8")
    assert scene_from_dict(with_(domain={"dims": "3d", "length": 10.0, "width": 2.4})).domain.periodic_width == 2.4
    # the length is checked too; its own lower bound 5 d already exceeds 2 (1 + p) for every p in [0, 0.5)
    assert 2.0 * (1.0 + 0.5) <= 5.0
    expect_error(with_(domain={"length": 4.0}), "domain.length")


def test_quasi2d_slab_width_has_the_range_of_one_grain_layer():
    """Item 3: W in [pi (1 + p)/4, 1 + p]; phi and the drag density scale with 1/W."""
    expect_error(with_(domain={"width": 0.9}), "domain.width", "[0.942478, 1.2]")
    expect_error(with_(domain={"width": 1.3}), "domain.width", "[0.942478, 1.2]")
    expect_error(with_(physics={"polydispersity": 0.3}), "domain.width", "physics.polydispersity = 0.3")
    for width in (0.95, 1.0, 1.2):
        assert scene_from_dict(with_(domain={"width": width})).domain.area == 100.0 * width
    assert scene_from_dict(with_(physics={"polydispersity": 0.0}, domain={"width": 0.8})).domain.width == 0.8


@pytest.mark.parametrize("polydispersity", [0.0, 0.2, 0.45])
def test_the_slab_width_bound_keeps_phi_below_one(polydispersity):
    """A row of the largest grains side by side, as the fluid coupling deposits it (exact sphere slices): phi of
    the cell at their centres is pi d_max/(4 W) (up to the O(dz^2) cell average), 1 at the lower bound."""
    import numpy as np

    from demcouple.scene import quasi2d_width_range
    from demcouple.coupling.averaging import deposit_to_cells

    lo, hi = quasi2d_width_range(polydispersity)
    d_max = 1.0 + polydispersity
    n, dz = 20, 1e-3
    faces = np.concatenate([[0.0], np.arange(-5, 6) * dz + 2.0 + 0.5 * dz, [5.0]])
    z = np.full(n, 2.0)
    for width, below_one in ((lo, True), (0.97 * lo, False)):
        phi, f, b = np.zeros(faces.size - 1), np.zeros(faces.size - 1), np.zeros(faces.size - 1)
        deposit_to_cells(z, np.full(n, 0.5 * d_max), np.zeros(n), np.zeros(n), faces, n * d_max * width, phi, f, b)
        assert phi.max() == pytest.approx(math.pi * d_max / (4.0 * width), rel=1e-6)
        assert (phi.max() <= 1.0) == below_one
    assert hi == d_max


@pytest.mark.parametrize("ratio", [C.TANGENTIAL_STIFFNESS_RATIO, 0.6, 1.0])
def test_explicit_dt_is_checked_against_the_tangential_spring_too(ratio):
    """Item 4: a dt below the normal mode's limit but above the tangential spring's (tests/dem/test_timestep.py
    shows that spring blowing up there) is refused, naming numerics.dt and the mode."""
    scene = scene_from_dict(with_(numerics={"tangential_stiffness_ratio": ratio}))
    limits = scene.numerics.stability_limits(scene.physics)
    assert limits["tangential"] < limits["normal"] and scene.stability_limit == limits["tangential"]
    dt = 0.5 * (limits["tangential"] + limits["normal"])
    expect_error(with_(numerics={"tangential_stiffness_ratio": ratio, "dt": dt}), "numerics.dt", "tangential",
                 f"{limits['tangential']:.4g}")
    expect_error(with_(numerics={"tangential_stiffness_ratio": ratio, "dt_fraction": 0.5}),
                 "numerics.dt_fraction", "tangential")
    scene_from_dict(with_(numerics={"tangential_stiffness_ratio": ratio, "dt": 0.99 * limits["tangential"]}))
    resolved = scene.to_dict()["resolved"]
    assert resolved["stability_limit_tangential"] == limits["tangential"]
    assert resolved["stability_limit_normal"] == limits["normal"]
