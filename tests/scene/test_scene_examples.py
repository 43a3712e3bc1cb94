"""The example scenes load and round-trip through TOML; every key is documented (docs/scene_reference.md)."""
import dataclasses
import tomllib

import pytest

from demcouple.scene import (Domain, Fluid, Material, Numerics, OpenFOAMOptions, Physics, RunControl, Scene,
                             load_scene, scene_from_dict)
from tests.scene.scene_cases import EXAMPLES, ROOT, with_


# --- examples -------------------------------------------------------------------------------------------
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


def test_3d_scene_with_target_error_round_trips():
    scene = scene_from_dict(with_(domain={"dims": "3d", "width": 4.0, "length": 20.0},
                                  run={"target_rel_error": 0.02, "seed": 7}))
    assert scene_from_dict(tomllib.loads(scene.to_toml())) == scene
    assert "target_rel_error = 0.02" in scene.to_toml()


# --- documentation --------------------------------------------------------------------------------------
def test_every_key_is_documented():
    text = (ROOT / "docs" / "scene_reference.md").read_text()
    for cls in (Physics, Domain, Numerics, RunControl, Fluid, OpenFOAMOptions, Material):
        for f in dataclasses.fields(cls):
            assert f"`{f.name}`" in text, f"{cls.__name__}.{f.name} missing from docs/scene_reference.md"
