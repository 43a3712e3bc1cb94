"""examples/walkthrough.py (scene -> run -> open_run -> analyze -> a figure) runs as a script on a tiny scene."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_walkthrough_runs_on_a_tiny_scene(tmp_path):
    out = tmp_path / "walk"
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "walkthrough.py"), str(out), "run.duration=1",
                        "domain.length=15", f"run.bed_cache={tmp_path / 'beds'}", "run.snapshot_interval=0.25",
                        "run.profile_interval=0.25"], cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    assert "Q* = " in r.stdout
    png = out / "walkthrough.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "run" / "summary.json").read_text())
    assert summary["stop_reason"] == "duration"
    transport = json.loads((out / "analysis" / "run" / "transport.json").read_text())
    assert transport["Q_star"] > 0
    assert (out / "analysis" / "run" / "profiles.csv").is_file()
