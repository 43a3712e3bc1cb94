"""Tiny sweeps: examples/fluvial.toml on a 15 d slab of 3 grain layers (45 grains), a few time units per point."""
from __future__ import annotations

import pytest
from sweep_helpers import FLUVIAL, TINY_SET


def _toml(value) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


@pytest.fixture
def write_sweep(tmp_path, bed_cache):
    """``write_sweep(grid={...}, set={...}, text="")`` -> path of a sweep file over the tiny fluvial scene."""

    def factory(grid=None, set=None, text="", name="sweep.toml"):
        fixed = {**TINY_SET, "run.bed_cache": bed_cache, **(set or {})}
        lines = [f'base = "{FLUVIAL}"', "[set]"] + [f"{k} = {_toml(v)}" for k, v in fixed.items()]
        if grid:
            lines += ["[grid]"] + [f"{k} = {_toml(v)}" for k, v in grid.items()]
        path = tmp_path / name
        path.write_text("\n".join(lines) + "\n" + text)
        return path

    return factory
