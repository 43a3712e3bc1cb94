"""Bed preparation (demcouple/bed.py): the cache key holds everything the settled bed depends on (the code
included), the cache file is written atomically, an interrupted settling caches nothing, and
``run.settle = false`` starts from the poured lattice without settling."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from demcouple import bed as bed_module
from demcouple.bed import (SETTLING_MODULES, Bed, SettlingInterrupted, bed_key, load_bed, pour, prepare_bed,
                           save_bed, settle, settling_code_version)


def cache_files(directory):
    return sorted(p.name for p in directory.iterdir()) if directory.exists() else []


def test_key_changes_with_what_the_bed_depends_on(make_scene):
    base = make_scene()
    key = bed_key(base)
    assert key["dt"] == base.dt and key["skin"] == base.numerics.skin and key["code"] == settling_code_version()
    for sections in ({"numerics": {"dt": 0.5 * base.dt}}, {"numerics": {"skin": 0.4}},
                     {"numerics": {"tangential_stiffness_ratio": 0.5}},
                     {"domain": {"length": 21.0}}, {"physics": {"polydispersity": 0.1}},
                     {"physics": {"friction": 0.4}}, {"physics": {"restitution": 0.8}}, {"run": {"seed": 2}}):
        assert bed_key(make_scene(**sections)) != key, sections
    # the fluid, the flow and the domain height do not enter: one bed serves every Theta with the same stiffness
    other_theta = make_scene(physics={"Theta": 0.1})
    assert other_theta.stiffness == base.stiffness
    assert bed_key(other_theta) == key
    assert bed_key(make_scene(domain={"height": 40.0})) == key


def test_settled_bed_does_not_depend_on_the_domain_height(make_scene):
    low, high = make_scene(domain={"height": 12.0}), make_scene(domain={"height": 60.0})
    a = settle(low, np.random.default_rng(low.run.seed))
    b = settle(high, np.random.default_rng(high.run.seed))
    np.testing.assert_array_equal(a.position, b.position, strict=True)


def test_key_changes_with_the_settling_code(make_scene, monkeypatch):
    path = bed_module._cache_file(make_scene())
    monkeypatch.setattr(bed_module, "settling_code_version", lambda: "another law")
    assert bed_module._cache_file(make_scene()) != path


def test_code_version_reads_the_sources(tmp_path, monkeypatch):
    module = tmp_path / "fake_contact_law.py"
    module.write_text("K = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(bed_module, "SETTLING_MODULES", ("demcouple.bed", "fake_contact_law"))
    settling_code_version.cache_clear()
    try:
        first = settling_code_version()
        module.write_text("K = 2\n")
        settling_code_version.cache_clear()
        assert settling_code_version() != first
    finally:
        settling_code_version.cache_clear()


def test_settling_modules_are_the_modules_bed_imports():
    """SETTLING_MODULES must list every demcouple module that ``import demcouple.bed`` loads (a fresh process)."""
    code = "import json, sys, demcouple.bed; print(json.dumps(sorted(m for m in sys.modules " \
           "if m == 'demcouple' or m.startswith('demcouple.'))))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert json.loads(r.stdout) == sorted(SETTLING_MODULES)


def tiny_bed(n=4):
    return Bed(np.arange(3.0 * n).reshape(n, 3), np.full(n, 0.5), np.zeros(n, dtype=np.uint8), 1e-7)


def test_save_bed_interrupted_leaves_no_half_file(tmp_path, monkeypatch):
    target = tmp_path / "beds" / "bed_x.npz"

    def half_write(file, **arrays):
        with open(file, "wb") as f:
            f.write(b"PK\x03\x04 half a zip")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", half_write)
    with pytest.raises(KeyboardInterrupt):
        save_bed(target, tiny_bed(), {"k": 1})
    assert cache_files(target.parent) == []


def test_truncated_cache_file_is_a_miss(tmp_path):
    path = tmp_path / "bed_x.npz"
    save_bed(path, tiny_bed(), {"k": 1})
    assert load_bed(path, {"k": 1}) is not None and load_bed(path, {"k": 2}) is None
    path.write_bytes(path.read_bytes()[:100])
    assert load_bed(path, {"k": 1}) is None


def test_interrupted_settling_caches_nothing(make_scene, tmp_path):
    scene = make_scene(run={"bed_cache": str(tmp_path / "beds")})
    calls = []

    def stop():
        calls.append(1)
        return "SIGINT" if len(calls) == 2 else None

    with pytest.raises(SettlingInterrupted) as info:
        prepare_bed(scene, stop=stop)
    assert info.value.reason == "SIGINT" and info.value.t == pytest.approx(1.0, abs=2 * scene.dt)
    assert "SIGINT" in str(info.value)
    assert cache_files(tmp_path / "beds") == []


def test_settle_false_starts_from_the_poured_lattice(make_scene, tmp_path):
    """No settling and no cache: the grains are where ``pour`` puts them, at rest and without contacts."""
    scene = make_scene(run={"settle": False, "bed_cache": str(tmp_path / "beds")})
    bed, path, reused = prepare_bed(scene)
    assert path is None and not reused and cache_files(tmp_path / "beds") == []
    poured = pour(scene, np.random.default_rng(scene.run.seed))
    np.testing.assert_array_equal(bed.position, poured.position)
    np.testing.assert_array_equal(bed.radius, poured.radius)
    mobile = bed.fixed == 0
    pos, r = bed.position[mobile], bed.radius[mobile]
    dx = pos[:, None, 0] - pos[None, :, 0]
    dx -= scene.domain.length * np.rint(dx / scene.domain.length)
    gap = np.hypot(dx, pos[:, None, 2] - pos[None, :, 2]) - (r[:, None] + r[None, :])
    np.fill_diagonal(gap, np.inf)
    assert gap.min() > 0.0  # the lattice spacing exceeds the largest diameter: no contacts
    settled = settle(scene, np.random.default_rng(scene.run.seed))
    assert settled.top < bed.top - 1.0  # settling would have compacted it


@pytest.mark.parametrize("seed", [1, 4, 6])
def test_settled_bed_stays_at_rest_when_a_run_starts_from_it(make_scene, seed):
    """A run starts from the settled positions alone, at rest and without tangential springs. Restarted so, in
    vacuum and without the settling damping, the bed must stay at rest: after the elastic relaxation of the
    contact network (SETTLE_ELASTIC_TIME) the mean kinetic energy per mobile grain stays below
    SETTLED_UNDAMPED_KE_BOUND for 10 time units (no grain tips off a perch that only the lost friction springs
    held). Failed before the undamped test in ``settle``: seeds 1 and 4 tipped a grain at t = 5-9 (mean KE
    3.7e-4 and 1.5e-3 per grain), and a Theta = 0 run of them crept (tests/test_simulation.py)."""
    from demcouple.dem.system import ContactParameters, DEMSystem
    from demcouple.state import Box, ParticleState

    scene = make_scene(run={"seed": seed})
    bed = settle(scene, np.random.default_rng(seed))
    dm, ph, nm = scene.domain, scene.physics, scene.numerics
    state = ParticleState.from_arrays(bed.position.copy(), bed.radius.copy(), bed.fixed.copy(),
                                      Box(dm.length, dm.periodic_width, dm.height))
    contacts = ContactParameters(scene.stiffness, scene.stiffness * nm.tangential_stiffness_ratio, ph.restitution,
                                 ph.friction)
    system = DEMSystem(state, contacts, scene.dt, np.array([0.0, 0.0, -1.0]), nm.skin)
    mobile = state.fixed == 0
    every = int(round(0.25 / scene.dt))
    worst = 0.0
    for step in range(1, int(round(10.0 / scene.dt)) + 1):
        system.step()
        if step % every == 0 and step * scene.dt >= bed_module.SETTLE_ELASTIC_TIME:
            v2 = np.sum(state.velocity[mobile] ** 2, axis=1)
            worst = max(worst, float(np.mean(0.5 * v2)))  # per unit mass: [g~ d] = [m g~ d] per grain / m
    assert worst < bed_module.SETTLED_UNDAMPED_KE_BOUND, worst
