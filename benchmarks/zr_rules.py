"""z_r and M* of finished runs under the main rule and the sample-adaptive rule, side by side (issue 14 item 2).

    .venv/bin/python benchmarks/zr_rules.py runs/paper/*/points/* runs/trade/*/points/*

For each run folder with run.h5 and summary.json: z_r and M* of its on-the-fly profile rows over the summary's
window (t >= steady_from) by ``diagnostics.bed_surface.bed_surface_from_rows`` with the main rule (a ±0.25 d
line fit of <v_x>) and with the sample-adaptive one (fit windows grown to hold ``ZR_MIN_SAMPLES`` grain samples),
and the relative change of M*. Folders without run.h5 (restored from an archive) are listed as skipped.
docs/results/paper/README.md ("z_r on the paper's slab") reports what it printed.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from demcouple import open_run  # noqa: E402
from demcouple.diagnostics.bed_surface import ZR_MIN_SAMPLES, bed_surface_from_rows  # noqa: E402


def compare(run_dir: Path, min_samples: float = ZR_MIN_SAMPLES) -> dict | None:
    """{"main": (z_r, M*), "adaptive": (z_r, M*)} of one run folder (the adaptive rule with ``min_samples``);
    None without run.h5, summary or rows."""
    if not (run_dir / "run.h5").exists():
        return None
    run = open_run(run_dir)
    summary, rows = run.summary, run.profile_rows
    if not summary or rows is None or summary.get("steady_from") is None:
        return None
    out = {}
    for name, n in (("main", 0.0), ("adaptive", min_samples)):
        surface = bed_surface_from_rows(rows, summary["steady_from"], min_samples=n)
        out[name] = (surface.z_r, surface.M_star) if surface else (math.nan, math.nan)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders")
    args = ap.parse_args(argv)
    print(f"{'run':70s} {'z_r main':>9s} {'M* main':>8s} {'z_r adapt':>9s} {'M* adapt':>8s}  change of M*")
    for run_dir in args.runs:
        label = f"{run_dir.parent.parent.name}/{run_dir.name}"[:70]
        got = compare(run_dir)
        if got is None:
            print(f"{label:70s} skipped (no run.h5, summary or profile rows)")
            continue
        (z0, m0), (z1, m1) = got["main"], got["adaptive"]
        if not all(math.isfinite(v) for v in (z0, m0, z1, m1)):
            change = "no z_r under a rule (too few samples or rows)"
        else:
            change = "identical" if (z0, m0) == (z1, m1) else (f"{100 * (m1 / m0 - 1):+.1f} %" if m0 else "")
        print(f"{label:70s} {z0:9.2f} {m0:8.4f} {z1:9.2f} {m1:8.4f}  {change}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
