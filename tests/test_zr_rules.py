"""benchmarks/zr_rules.py: the main and the sample-adaptive z_r rule side by side over run folders."""
import math
import sys
from pathlib import Path

import pytest

from demcouple import api, open_run
from demcouple.diagnostics.bed_surface import ZR_MIN_SAMPLES, bed_surface_from_rows

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import zr_rules  # noqa: E402


@pytest.fixture(scope="module")
def tiny_run(make_scene, tmp_path_factory):
    scene = make_scene(run={"duration": 8.0, "profile_interval": 0.25})
    out = tmp_path_factory.mktemp("zr_rules") / "points" / "Theta=0.2"
    api.run(scene, out, progress=False)
    return out


def test_the_main_rule_is_the_summary_and_the_adaptive_one_is_bed_surface_with_min_samples(tiny_run):
    run = open_run(tiny_run)
    # this tiny run holds too few samples for ZR_MIN_SAMPLES (no z_r: NaN) but enough for 100 per window
    for n in (ZR_MIN_SAMPLES, 100.0):
        got = zr_rules.compare(tiny_run, n)
        assert got["main"] == (run.summary["z_r"], run.summary["M_star"])
        adaptive = bed_surface_from_rows(run.profile_rows, run.summary["steady_from"], min_samples=n)
        if adaptive is None:
            assert all(math.isnan(v) for v in got["adaptive"])
        else:
            assert got["adaptive"] == (adaptive.z_r, adaptive.M_star)
    assert all(math.isfinite(v) for v in zr_rules.compare(tiny_run, 100.0)["adaptive"])


def test_a_folder_without_run_h5_is_listed_as_skipped(tiny_run, tmp_path, capsys):
    restored = tmp_path / "points" / "Theta=0.1"
    restored.mkdir(parents=True)
    (restored / "summary.json").write_text("{}")
    assert zr_rules.compare(restored) is None
    assert zr_rules.main([str(tiny_run), str(restored)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].startswith(f"{tiny_run.parent.parent.name}/Theta=0.2")  # <sweep folder>/<point>
    assert out[2].startswith(f"{tmp_path.name}/Theta=0.1") and "skipped" in out[2]
