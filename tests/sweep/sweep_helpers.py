"""Helpers of the sweep tests (imported by conftest.py and the tests)."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FLUVIAL = ROOT / "examples" / "fluvial.toml"
# the tiny scene of the sweep tests: 45 grains, one time unit (a few seconds once the kernels are compiled)
TINY_SET = {"domain.length": 15.0, "domain.bed_layers": 3.0, "run.duration": 1.0, "run.vtk_interval": 0.0,
            "run.snapshot_interval": 0.0}
TIMING_KEYS = ("wall_seconds", "dem_seconds", "fluid_seconds", "coupling_seconds")  # the only numbers that differ


def cli(*args, timeout=600, **kwargs):
    """``python -m demcouple ARGS`` in the repository root."""
    return subprocess.run([sys.executable, "-m", "demcouple", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, **kwargs)


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))
