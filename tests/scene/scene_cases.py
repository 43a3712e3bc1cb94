"""Shared cases of the scene tests: a minimal valid scene dict, a section-override helper and the error check."""
from pathlib import Path

import pytest

from demcouple.scene import SceneError, scene_from_dict

ROOT = Path(__file__).resolve().parents[2]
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
