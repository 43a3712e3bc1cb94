"""Loading: overrides (scene/overrides.py), files and dicts (scene/loader.py, scene_from_dict), and old run
folders (scene/compat.py: keys added later load with their defaults, checkpoints still match)."""
import re

import pytest

from demcouple.scene import SceneError, apply_overrides, load_scene, scene_from_dict
from tests.scene.scene_cases import BASE, ROOT, expect_error, with_


# --- overrides ------------------------------------------------------------------------------------------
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


# --- files and dicts ------------------------------------------------------------------------------------
def test_load_scene_file_errors(tmp_path):
    with pytest.raises(SceneError, match="not found"):
        load_scene(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[physics\ns = 2\n")
    with pytest.raises(SceneError, match="invalid TOML"):
        load_scene(bad)


def test_top_level_key_outside_a_section():
    expect_error({"s": 2.65, **BASE}, "s = 2.65", "did you mean physics.s")


# --- old run folders ------------------------------------------------------------------------------------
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


def test_old_resolved_scene_without_the_deposit_key_keeps_the_slice_deposit(tmp_path):
    """A run folder's scene.resolved.toml written before fluid.deposit existed ran with the slice deposit: it
    loads with "slices" (the folder resumes and continues as it ran); any other scene file without the key
    gets today's default, "prefix"."""
    text = scene_from_dict(BASE).to_toml()
    old = "\n".join(line for line in text.splitlines() if not line.startswith("deposit ="))
    assert old != text and "deposit" not in old
    for name, expected in (("scene.resolved.toml", "slices"), ("my_scene.toml", "prefix")):
        (tmp_path / name).write_text(old)
        assert load_scene(tmp_path / name).fluid.deposit == expected
    (tmp_path / "scene.resolved.toml").write_text(text)  # a folder written today keeps what it says
    assert load_scene(tmp_path / "scene.resolved.toml").fluid.deposit == "prefix"


@pytest.mark.parametrize("fluid,digest", [
    ({}, "6c85c5ea6a3081218baad647702f99c5b8943168a10d506474e6f72b5b2eeda2"),
    ({"backend": "openfoam"}, "f685d8652c6a4b4142ed10a063e5a5a94a9915fe3dd4cbcc8328bcd6f713a896"),
])
def test_checkpoint_fingerprint_of_a_scene_is_what_it_was_before_the_picard_keys(fluid, digest):
    """--resume of an old run folder: its checkpoint holds the scene fingerprint computed before
    fluid.openfoam.picard_max, picard_tolerance and predictor existed (digests made with the scene module of
    16b7c87); the same scene, now with the keys at their defaults and the keys whose default changed since at
    what every older run did (fluid.deposit = "slices", the plain x-z call: what a run folder's
    scene.resolved.toml without them loads as, compat.with_older_defaults), must give the same fingerprint, and a
    non-default value a different one. Today's defaults give another trajectory, so another fingerprint."""
    from demcouple.io.checkpoint import scene_fingerprint
    from demcouple.scene.compat import with_older_defaults

    assert scene_fingerprint(scene_from_dict(with_older_defaults(with_(fluid=fluid)))) == digest
    assert scene_fingerprint(scene_from_dict(with_(fluid=fluid))) != digest
    other = scene_from_dict(with_older_defaults(with_(fluid={**fluid, "openfoam": {"picard_max": 5}})))
    assert scene_fingerprint(other) != digest
