"""summary.json of a short real run (`demcouple run`, 5 time units, bed sloped by 10 deg).

Issue 10 item 21: the file is strict JSON (RFC 8259); a quantity that cannot be determined (z_r of so short
a run, t_steady of an unsteady one) is null, with its reason under ``null_reasons`` and in run.log.
Item 11: ``energy_balance_residual`` is paper Eq. (2) with cos(alpha), the formula ``postprocess`` applies to
the same time-series rows.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from postprocess.reader import read_run
from postprocess.transport import every_step_energy_balance

ROOT = Path(__file__).resolve().parents[1]
SLOPE_DEG = 10.0
SCENE = f"""
[physics]
s = 2.65
Ga = 50.0
Theta = 0.2
slope_deg = {SLOPE_DEG}

[domain]
dims = "quasi2d"
length = 12.0
bed_layers = 4.0
height = 30.0

[run]
duration = 5.0
snapshot_interval = 0.0
vtk_interval = 0.0
fluid_output_interval = 0.0
"""


def _refuse(name):
    raise ValueError(f"not JSON: {name}")


@pytest.fixture(scope="module")
def short_run(tmp_path_factory, bed_cache):
    root = tmp_path_factory.mktemp("short")
    (root / "scene.toml").write_text(SCENE)
    out = root / "run"
    r = subprocess.run([sys.executable, "-m", "demcouple", "run", str(root / "scene.toml"), "--out", str(out),
                        "--quiet", "--set", f"run.bed_cache={bed_cache}"], cwd=ROOT, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return out


def test_summary_is_strict_json_with_reasons_for_nulls(short_run):
    text = (short_run / "summary.json").read_text()
    summary = json.loads(text, parse_constant=_refuse)  # as jq or JavaScript: NaN/Infinity are errors
    # every null number has a reason; a "*_reason" text (stop_reason, clean_reason) is null when there is none
    nulls = {k for k, v in summary.items() if v is None and not k.endswith("_reason")}
    assert "z_r" in nulls  # 5 time units give too few on-the-fly rows for z_r
    reasons = summary["null_reasons"]
    assert set(reasons) == nulls, (reasons, nulls)
    log = (short_run / "run.log").read_text()
    for key, why in reasons.items():
        assert why and f"summary.json: {key} is null: {why}" in log


def test_energy_balance_residual_is_eq2_with_cos_alpha_as_in_postprocess(short_run):
    summary = json.loads((short_run / "summary.json").read_text(), parse_constant=_refuse)
    half = 0.5 * summary["Q_star"] * math.cos(math.radians(SLOPE_DEG))
    expected = (half - summary["D_c_star"] - summary["D_d_star"]) / half
    assert summary["energy_balance_residual"] == pytest.approx(expected, rel=1e-9)
    # postprocess on the same rows (t >= steady_from) of run.h5's every-step time series
    run = read_run(short_run)
    pp = every_step_energy_balance(run.timeseries, summary["steady_from"] - 1e-6, math.inf, run.s,
                                   SLOPE_DEG)
    assert pp["balance_residual"] == pytest.approx(summary["energy_balance_residual"], rel=1e-9)
