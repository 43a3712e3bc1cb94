"""Shared fixtures of the coupled-simulation tests: a session-wide settled-bed cache and a small-scene factory."""
from __future__ import annotations

import copy

import pytest

from demcouple.config import scene_from_dict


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
    """One settled-bed cache for the whole session (beds depend only on domain + contacts + seed)."""
    return str(tmp_path_factory.mktemp("beds"))


@pytest.fixture(scope="session")
def make_scene(bed_cache):
    """``make_scene(physics={...}, domain={...}, ...)``: a small quasi-2D fluvial scene with overrides."""

    def factory(**sections):
        d = _merge(SMALL_SCENE, sections)
        d.setdefault("run", {})["bed_cache"] = bed_cache
        return scene_from_dict(d)

    return factory
