"""``numerics.threads`` (issue 12 item 3): "auto" (the default) is serial below the measured crossover
(constants.THREADS_AUTO_MIN_GRAINS) and every core at or above it unless the load average says the cores are
busy; integers keep their old meaning; bad values name the key and the fix; run.log and ``demcouple check`` say
the count chosen and why."""
from __future__ import annotations

import logging

import pytest

from demcouple import api
from demcouple import constants as C
from demcouple.cli import _numerics_report
from demcouple.scene import SceneError, load_scene, scene_from_dict
from demcouple.scene import numerics
from demcouple.scene.numerics import Numerics, available_cores

TINY = {"physics": {"s": 2.65, "Ga": 50.0, "Theta": 0.2},
        "domain": {"dims": "quasi2d", "length": 10.0, "bed_layers": 3.0, "height": 30.0}}


def _scene(numerics=None, domain=None):
    d = {k: dict(v) for k, v in TINY.items()}
    d["numerics"] = dict(numerics or {})
    d["domain"].update(domain or {})
    return scene_from_dict(d)


def test_the_default_is_auto():
    assert Numerics().threads == "auto"
    assert _scene().numerics.threads == "auto"


@pytest.mark.parametrize("cores", [1, 2, 16])
def test_auto_is_serial_below_the_crossover_and_every_idle_core_at_it(cores):
    nm = Numerics()
    crossover = C.THREADS_AUTO_MIN_GRAINS
    threads, why = nm.resolved_threads(crossover - 1, cores, load=0.0)
    assert threads == 1 and f"{crossover - 1} grains < {crossover}" in why and "auto" in why
    threads, why = nm.resolved_threads(crossover, cores, load=0.5)
    assert threads == cores and "auto" in why
    assert nm.resolved_threads(10 * crossover, cores, load=cores - 0.5)[0] == cores


@pytest.mark.parametrize("cores", [2, 16])
def test_auto_is_serial_when_the_cores_are_busy(cores):
    threads, why = Numerics().resolved_threads(10 * C.THREADS_AUTO_MIN_GRAINS, cores, load=float(cores))
    assert threads == 1 and f"load average {cores:.1f} >= {cores} cores" in why
    # an explicit count is the user's choice, load or not
    assert Numerics(threads=2).resolved_threads(10, cores, load=100.0)[0] == 2


@pytest.mark.parametrize("value,cores,expected", [(1, 8, 1), (2, 8, 2), (0, 8, 8), (0, 1, 1), (12, 4, 4)])
def test_an_integer_keeps_its_meaning(value, cores, expected):
    threads, why = Numerics(threads=value).resolved_threads(10, cores, load=0.0)
    assert threads == expected and f"numerics.threads = {value}" in why
    if value > cores:
        assert f"only {cores} cores" in why


def test_available_cores_follows_numba_pool_size(monkeypatch):
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    every = available_cores()
    assert every >= 1
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    assert available_cores() == 1


@pytest.mark.parametrize("value", ["two", "Auto", -1, 1.5, True])
def test_bad_values_name_the_key_and_the_fix(value):
    with pytest.raises(SceneError) as err:
        _scene(numerics={"threads": value})
    message = str(err.value)
    assert message.startswith("numerics.threads")
    assert "auto" in message or "integer" in message


def test_old_scenes_with_an_integer_load_and_round_trip():
    for value in (0, 1, 4):
        scene = _scene(numerics={"threads": value})
        assert scene.numerics.threads == value
        again = scene_from_dict(scene.to_dict())
        assert again.numerics.threads == value
        assert f"threads = {value}" in scene.to_toml()
    assert scene_from_dict(_scene().to_dict()).numerics.threads == "auto"
    assert _scene(numerics={"threads": 2.0}).numerics.threads == 2


def test_the_default_fluvial_run_stays_serial():
    scene = load_scene("examples/fluvial.toml")
    assert scene.domain.n_particles_resolved < C.THREADS_AUTO_MIN_GRAINS
    assert scene.numerics.resolved_threads(scene.domain.n_particles_resolved)[0] == 1


def test_check_prints_the_thread_count_and_why(monkeypatch):
    monkeypatch.setattr(numerics, "_load_average", lambda: 0.25)
    lines = _numerics_report(_scene())
    threads = [ln for ln in lines if ln.startswith("threads: ")]
    assert threads == [f"threads: 1 (numerics.threads = auto: serial kernels "
                       f"({_scene().domain.n_particles_resolved} grains < {C.THREADS_AUTO_MIN_GRAINS}))"]
    big = _scene(domain={"length": 1000.0, "bed_layers": 1.2 * C.THREADS_AUTO_MIN_GRAINS / 1000.0, "height": 200.0})
    threads, why = big.numerics.resolved_threads(big.domain.n_particles_resolved)
    assert f"threads: {threads} ({why})" in _numerics_report(big)


def test_run_log_says_the_thread_count_and_why(make_scene, tmp_path, caplog):
    scene = make_scene()
    with caplog.at_level(logging.INFO, logger="demcouple"):
        sim = api.prepare(scene, tmp_path)
        sim.close()
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("threads: ")]
    assert lines == [f"threads: 1 (numerics.threads = auto: serial kernels ({scene.domain.n_particles_resolved} "
                     f"grains < {C.THREADS_AUTO_MIN_GRAINS}))"]
