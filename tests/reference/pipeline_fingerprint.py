"""Fingerprint of a short default fluvial run: SHA-256 of every run.h5 dataset and every summary.json number
that does not measure wall time (issue 11: the module moves must not change a single number a run writes).

    python tests/reference/pipeline_fingerprint.py RUN_DIR --write FINGERPRINT.json   # make a run, store
    python tests/reference/pipeline_fingerprint.py RUN_DIR --compare FINGERPRINT.json # make a run, compare
    ... --set fluid.deposit=slices                                                    # extra overrides

The run: ``examples/fluvial.toml`` for 3 time units with a snapshot, a fluid profile, a profile row and a VTK
frame every time unit, its own bed cache (so the bed is settled by the code under test).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
OVERRIDES = ["run.duration=3", "run.snapshot_interval=1", "run.vtk_interval=1", "run.fluid_output_interval=1",
             "run.profile_interval=1"]
# summary.json keys that measure the machine, not the physics
WALL_KEYS = {"wall_seconds", "dem_seconds", "fluid_seconds", "coupling_seconds", "code_version"}


def make_run(run_dir: Path, extra: list[str] | tuple[str, ...] = ()) -> None:
    """The run of the fingerprint (``OVERRIDES``), plus ``extra`` overrides (``key=value``)."""
    sets = [*OVERRIDES, *extra, f"run.bed_cache={run_dir.parent / (run_dir.name + '_beds')}"]
    cmd = [sys.executable, "-m", "demcouple", "run", str(ROOT / "examples" / "fluvial.toml"), "--out",
           str(run_dir), "--quiet", "--force"]
    for s in sets:
        cmd += ["--set", s]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"run failed ({done.returncode}): {done.stderr[-2000:]}")


def fingerprint(run_dir: Path) -> dict:
    """{'h5': {dataset: sha256 of its bytes, dtype and shape}, 'summary': {key: number}}."""
    h5: dict[str, str] = {}
    with h5py.File(run_dir / "run.h5", "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                data = np.ascontiguousarray(obj[()])
                digest = hashlib.sha256(data.tobytes()).hexdigest()
                h5[name] = f"{data.dtype.str}{list(data.shape)}:{digest}"
        f.visititems(visit)
    summary = json.loads((run_dir / "summary.json").read_text())

    def numbers(d, prefix=""):
        out = {}
        for k, v in d.items():
            if k in WALL_KEYS:
                continue
            if isinstance(v, dict):
                out.update(numbers(v, prefix + k + "."))
            elif isinstance(v, (int, float, bool)) or v is None:
                out[prefix + k] = v
        return out

    return {"h5": h5, "summary": numbers(summary)}


# summary.json keys added after a stored fingerprint was made: new numbers, no existing one changed; a run may
# write them where the reference has none (and only them: any other new or missing key is a difference)
ADDED_SUMMARY_KEYS = {
    "z_r_err": "2026-12-24, z_r's jackknife error (diagnostics/bed_surface.z_r_jackknife)",
    "M_star_err_zr": "2026-12-24, M*'s jackknife error with z_r re-estimated",
    "z_r_adaptive": "2026-12-25, z_r of the sample-adaptive rule (diagnostics/bed_surface, ZR_MIN_SAMPLES)",
    "M_star_adaptive": "2026-12-25, M* above z_r_adaptive",
}


def compare(a: dict, b: dict) -> list[str]:
    """The differences of fingerprint ``b`` (a run now) from the stored ``a``, as lines; empty: bit-identical.
    A key of ``ADDED_SUMMARY_KEYS`` that ``b`` has and ``a`` lacks is not a difference."""
    diffs = []
    for part in ("h5", "summary"):
        for key in sorted(set(a[part]) | set(b[part])):
            if part == "summary" and key in ADDED_SUMMARY_KEYS and key not in a[part]:
                continue
            if a[part].get(key, "<absent>") != b[part].get(key, "<absent>"):
                diffs.append(f"{part}:{key}: {a[part].get(key, '<absent>')} != {b[part].get(key, '<absent>')}")
    return diffs


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path)
    g.add_argument("--compare", type=Path)
    p.add_argument("--no-run", action="store_true", help="fingerprint an existing run folder")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="an override on top of OVERRIDES (stored in the written file)")
    a = p.parse_args(argv)
    if not a.no_run:
        make_run(a.run_dir, a.set)
    fp = fingerprint(a.run_dir)
    if a.write:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True).stdout.strip()
        a.write.write_text(json.dumps({"commit": commit, "overrides": [*OVERRIDES, *a.set], **fp}, indent=1, sort_keys=True)
                           + "\n")
        print(f"{len(fp['h5'])} datasets, {len(fp['summary'])} summary numbers -> {a.write}")
        return 0
    diffs = compare(json.loads(a.compare.read_text()), fp)
    print("\n".join(diffs) if diffs else f"bit-identical: {len(fp['h5'])} datasets, {len(fp['summary'])} numbers")
    return 1 if diffs else 0


if __name__ == "__main__":
    raise SystemExit(main())
