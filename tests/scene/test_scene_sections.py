"""The sections (scene/physics.py, domain.py, numerics.py, run_control.py, fluid.py, material.py): defaults,
derived values, validation errors that name the key."""
import json
import math
import tomllib

import pytest

from demcouple import constants as C
from demcouple import contact_time as timestep
from demcouple.scene import (Domain, Fluid, Material, Numerics, OpenFOAMOptions, Physics, apply_overrides,
                             scene_from_dict)
from tests.scene.scene_cases import BASE, expect_error, with_


# --- derived values -------------------------------------------------------------------------------------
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


# --- validation errors ----------------------------------------------------------------------------------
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


def test_unknown_keys_suggest_the_right_one():
    expect_error(with_(physics={"Thta": 0.2}), "physics.Thta", "did you mean physics.Theta")
    expect_error({**BASE, "domian": {}}, "domian", "did you mean domain")
    expect_error(with_(fluid={"openfoam": {"n_cell": 10}}), "fluid.openfoam.n_cell", "did you mean fluid.openfoam.n_cells")
    expect_error(with_(run={"snapshot_intervall": 1.0}), "run.snapshot_intervall", "run.snapshot_interval")


def test_missing_physics_without_material():
    expect_error({"physics": {"s": 2.65, "Ga": 50.0}}, "physics.Theta", "[material]")


# --- [fluid.openfoam] -----------------------------------------------------------------------------------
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


def test_channel_convergence_and_deposit_keys_default_and_are_set_by_the_scene():
    """Issue 12: fluid.deposit and the x-z call's fluid.openfoam.rre_interval / channel_tolerance / p_solver_2d
    (defaults from demcouple.constants where they are measured numbers)."""
    from demcouple import constants as C

    scene = scene_from_dict(with_())
    opts = scene.fluid.openfoam
    assert scene.fluid.deposit == "prefix"
    assert (opts.rre_interval, opts.channel_tolerance, opts.p_solver_2d) == (C.RRE_INTERVAL, C.CHANNEL_TOLERANCE,
                                                                             "GAMG")
    scene = scene_from_dict(apply_overrides(with_(), ['fluid.deposit="slices"', "fluid.openfoam.rre_interval=0",
                                                      "fluid.openfoam.channel_tolerance=1e-4",
                                                      'fluid.openfoam.p_solver_2d="PCG"']))
    opts = scene.fluid.openfoam
    assert (scene.fluid.deposit, opts.rre_interval, opts.channel_tolerance, opts.p_solver_2d) == \
        ("slices", 0, 1e-4, "PCG")


@pytest.mark.parametrize("key,value,fragment", [
    ("openfoam.rre_interval", -1, ">= 0"), ("openfoam.rre_interval", 2.5, "an integer"),
    ("openfoam.channel_tolerance", 0.0, "> 0"), ("openfoam.p_solver_2d", "GMRES", '"GAMG" | "PCG"'),
    ("deposit", "exact", '"prefix" | "slices"'),
])
def test_channel_convergence_and_deposit_keys_bad_values_name_the_key(key, value, fragment):
    section, _, name = key.rpartition(".")
    fluid = {section: {name: value}} if section else {name: value}
    expect_error(with_(fluid=fluid), f"fluid.{key}", fragment)


# --- material -------------------------------------------------------------------------------------------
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
