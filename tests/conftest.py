"""Shared fixtures of the coupled-simulation tests: a session-wide settled-bed cache and a small-scene factory."""
from __future__ import annotations

import copy
from pathlib import Path

import pytest

from demcouple.scene import scene_from_dict


def _merge(base: dict, extra: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


SMALL_SCENE = {
    "physics": {"s": 2.65, "Ga": 50.0, "Theta": 0.2},
    "domain": {"dims": "quasi2d", "length": 20.0, "bed_layers": 5.0, "height": 30.0},
    "run": {"duration": 10.0, "snapshot_interval": 0.0, "vtk_interval": 0.0, "fluid_output_interval": 0.0,
            "checkpoint_interval": 0.0},
    "fluid": {"backend": "builtin"},
}


@pytest.fixture(scope="session")
def bed_cache(tmp_path_factory):
    """One settled-bed cache per session (its key, bed.bed_key, holds everything a bed depends on, the code too)."""
    return str(tmp_path_factory.mktemp("beds"))


@pytest.fixture(scope="session")
def make_scene(bed_cache):
    """``make_scene(physics={...}, domain={...}, ...)``: a small quasi-2D fluvial scene with overrides.

    The session's bed cache unless the test names its own ``run.bed_cache`` (a test that checks what settling
    writes needs an empty cache: the shared one may already hold its bed from an earlier test).
    """

    def factory(**sections):
        d = _merge(SMALL_SCENE, sections)
        d.setdefault("run", {}).setdefault("bed_cache", bed_cache)
        return scene_from_dict(d)

    return factory


def _named_on_command_line(config) -> set[str]:
    """Node ids given as ``path::name[...]`` arguments, relative to the rootdir like ``item.nodeid``."""
    named = set()
    for arg in config.args:
        path, sep, rest = str(arg).partition("::")
        if sep:
            try:
                rel = Path(path).resolve().relative_to(config.rootpath).as_posix()
            except ValueError:  # outside the rootdir: not one of ours
                continue
            named.add(f"{rel}::{rest}")
    return named


def pytest_collection_modifyitems(config, items):
    """Deselect the stability matrix (marker ``extremes``) except its corners (``ci_corner``), unless the
    ``-m`` expression names ``extremes`` or the test is named on the command line.

    Done here and not by ``addopts = -m 'not extremes'``: a command-line ``-m`` replaces addopts, so
    ``-m "not slow"`` used to bring back all 52 inner cells.
    """
    if "extremes" in (config.option.markexpr or ""):
        return
    named = _named_on_command_line(config)
    keep, drop = [], []
    for item in items:
        inner_cell = item.get_closest_marker("extremes") and not item.get_closest_marker("ci_corner")
        explicit = any(item.nodeid == n or item.nodeid.startswith(n + "[") for n in named)
        (drop if inner_cell and not explicit else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
