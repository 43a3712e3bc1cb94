"""The ``[run]`` section: duration, seed, output intervals, on-the-fly profiles and stopping rules."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from demcouple.scene.defaults import DEFAULT_BED_CACHE
from demcouple.scene.validation import _range, _Section


@dataclass(frozen=True, kw_only=True)
class RunControl(_Section):
    """Duration, seed, output schedule and stopping rules. Times in sqrt(d/g~) unless stated."""

    _name: ClassVar[str] = "run"

    duration: float = 100.0  # [sqrt(d/g~)]
    seed: int = 1
    timeseries_interval: float = 0.05  # [sqrt(d/g~)]
    snapshot_interval: float = 5.0  # [sqrt(d/g~)], 0 = never
    vtk_interval: float = 5.0  # [sqrt(d/g~)], 0 = never
    fluid_output_interval: float = 1.0  # [sqrt(d/g~)], 0 = never
    checkpoint_interval: float = 600.0  # [s wall clock], 0 = only at exit
    target_rel_error: float | None = None  # stop when SE(Q)/mean(Q) < this after steady state
    settle: bool = True  # prepare and cache a settled bed
    bed_cache: str = ""  # "" = ~/.cache/demcouple/beds
    max_wall_time: float = 0.0  # [s wall clock], 0 = no limit
    profile_every: int = 5  # [DEM steps] between samples of /profiles_onthefly (diagnostics/box_profiles.py), 0 = off
    profile_interval: float = 1.0  # [sqrt(d/g~)] rows of /profiles_onthefly (interval means), 0 = off
    profile_dz: float = 0.05  # [d] box height from the bottom wall to the bed estimate + profile_fine_height
    profile_fine_height: float = 5.0  # [d] above domain.bed_height_estimate kept at profile_dz
    profile_stretch: float = 1.2  # [-] growth of the box height per box above the fine region

    def _validate(self) -> None:
        k = self._key
        _range(k("profile_every"), self.profile_every, 0, meaning="the DEM steps between profile samples",
               fix="0 = no on-the-fly profiles")
        _range(k("profile_interval"), self.profile_interval, 0.0,
               meaning="the on-the-fly profile output interval [sqrt(d/g~)]", fix="0 = never")
        _range(k("profile_dz"), self.profile_dz, 0.0, 1.0, lo_open=True, meaning="the profile box height [d]",
               fix="default 0.05")
        _range(k("profile_fine_height"), self.profile_fine_height, 0.0,
               meaning="the height above the bed estimate with boxes of profile_dz [d]", fix="default 5")
        _range(k("profile_stretch"), self.profile_stretch, 1.0, 2.0,
               meaning="the growth of the profile box height above the fine region", fix="default 1.2")
        _range(k("duration"), self.duration, 0.0, lo_open=True, meaning="the simulated time [sqrt(d/g~)]")
        _range(k("seed"), self.seed, 0, 2**63 - 1, meaning="the random seed")
        _range(k("timeseries_interval"), self.timeseries_interval, 0.0, lo_open=True,
               meaning="the time-series sampling interval [sqrt(d/g~)]", fix="default 0.05")
        for name in ("snapshot_interval", "vtk_interval", "fluid_output_interval"):
            _range(k(name), getattr(self, name), 0.0, meaning="the output interval [sqrt(d/g~)]",
                   fix="0 = never")
        _range(k("checkpoint_interval"), self.checkpoint_interval, 0.0,
               meaning="the checkpoint interval [wall-clock s]", fix="0 = only at exit")
        if self.target_rel_error is not None:
            _range(k("target_rel_error"), self.target_rel_error, 0.0, 1.0, lo_open=True, hi_open=True,
                   meaning="the target relative standard error of Q",
                   fix="omit the key to run for the full duration")
        _range(k("max_wall_time"), self.max_wall_time, 0.0, meaning="the wall-clock limit [s]",
               fix="0 = no limit")

    @property
    def bed_cache_path(self) -> Path:
        """The settled-bed cache directory (``~`` expanded; "" = ~/.cache/demcouple/beds)."""
        return Path(os.path.expanduser(self.bed_cache or DEFAULT_BED_CACHE))
