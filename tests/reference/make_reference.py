"""Regenerate the stored reference ensemble of a small fluvial scene (tests/reference/fluvial_small.json).

A deliberate act (tests/reference/README.md): run it after a change that is meant to move Q* or M*, look at the
numbers, and commit the new JSON together with that change. The runs use the code of one commit, exported with
``git archive`` into a scratch folder (never the working tree with other people's uncommitted edits), and the JSON
records that commit, the command and the scene.

    .venv/bin/python tests/reference/make_reference.py                 # HEAD, seeds 1..16 (~1.5 min per seed, serial)
    .venv/bin/python tests/reference/make_reference.py --rev abc1234 --seeds 1 2 3 4 5 6 7 8

Per seed: one ``demcouple run`` of ``SCENE`` (summary.json: Q*, M* with their block errors, steady, t_steady).
Stored: the per-seed numbers, the ensemble mean, the sample standard deviation over seeds (``std``, ddof = 1:
the spread of one realisation) and the standard error of the ensemble mean (std / sqrt(n)); and the error-bar
check of issue 10 item 23: ``std`` over the root-mean-square of the per-run error bars (about 1 when the per-run
errors are honest; the ratio of one ensemble of n seeds scatters by about 1/sqrt(2 (n - 1))).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import shlex
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_OUT = Path(__file__).with_name("fluvial_small.json")
# The scene: examples/fluvial.toml with these overrides (quasi-2D slab 20 d long, ~170 grains, Theta = 0.2).
BASE_SCENE = "examples/fluvial.toml"
SCENE = {"domain.length": 20.0, "physics.Theta": 0.2, "run.duration": 80.0, "run.snapshot_interval": 0.0,
         "run.vtk_interval": 0.0}
DEFAULT_SEEDS = list(range(1, 17))
QUANTITIES = ("Q_star", "M_star")


def git(*args: str, cwd: Path = ROOT) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, text=True).stdout.strip()


def export_commit(rev: str, dest: Path) -> str:
    """Extract the tree of ``rev`` into ``dest`` (git archive); returns the full commit hash."""
    commit = git("rev-parse", "--verify", f"{rev}^{{commit}}")
    archive = dest / "src.tar"
    with open(archive, "wb") as fh:
        subprocess.run(["git", "archive", "--format=tar", commit], cwd=ROOT, check=True, stdout=fh)
    with tarfile.open(archive) as tar:
        tar.extractall(dest / "src")
    archive.unlink()
    return commit


def run_command(scene_overrides: dict, seed: int, out: Path, bed_cache: Path) -> list[str]:
    """The ``demcouple run`` command line of one realisation (also used by tests/test_reference_ensemble.py)."""
    cmd = ["-m", "demcouple", "run", BASE_SCENE, "--out", str(out), "--quiet", "--force"]
    for key, value in {**scene_overrides, "run.seed": seed, "run.bed_cache": str(bed_cache)}.items():
        cmd += ["--set", f"{key}={value:g}" if isinstance(value, float) else f"{key}={value}"]
    return cmd


def ensemble_statistics(values: list[float], errors: list[float]) -> dict:
    """Mean, spread (ddof = 1), standard error of the mean, and spread / rms(per-run error)."""
    n = len(values)
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else float("nan")
    rms_err = math.sqrt(sum(e * e for e in errors) / n)
    return {"mean": mean, "std": std, "sem": std / math.sqrt(n), "rms_run_error": rms_err,
            "spread_over_run_error": std / rms_err if rms_err > 0 else float("nan")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rev", default="HEAD", help="commit whose code runs the ensemble (default HEAD)")
    ap.add_argument("--seeds", type=int, nargs="+", default=DEFAULT_SEEDS)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="the JSON to write")
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "reference" / "fluvial_small",
                    help="folder for the run folders (kept, to look at afterwards)")
    args = ap.parse_args(argv)
    if len(args.seeds) < 2 or len(set(args.seeds)) != len(args.seeds):
        print("make_reference: --seeds needs at least 2 distinct seeds", file=sys.stderr)
        return 2
    args.work.mkdir(parents=True, exist_ok=True)
    runs = []
    with tempfile.TemporaryDirectory(prefix="demcouple-reference-") as tmp:
        commit = export_commit(args.rev, Path(tmp))
        src = Path(tmp) / "src"
        env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_NUM_THREADS": "1"}
        for seed in args.seeds:
            out = args.work / f"seed_{seed}"
            cmd = [sys.executable, *run_command(SCENE, seed, out, args.work / "beds")]
            t0 = time.monotonic()
            proc = subprocess.run(cmd, cwd=src, env=env, capture_output=True, text=True)
            if proc.returncode != 0:
                print(f"seed {seed}: exit {proc.returncode}\n{proc.stderr[-2000:]}", file=sys.stderr)
                return 1
            summary = json.loads((out / "summary.json").read_text())
            row = {"seed": seed, "wall_seconds": round(time.monotonic() - t0, 1)}
            for key in QUANTITIES:
                row[key], row[key + "_err"] = summary[key], summary[key + "_err"]
            row.update(steady=summary["steady"], t_steady=summary["t_steady"],
                       steady_from=summary["steady_from"], t_end=summary["t_end"])
            runs.append(row)
            print(json.dumps(row), flush=True)
    ref = {
        "description": "reference ensemble of a small fluvial scene (tests/reference/README.md); produced by "
                       "tests/reference/make_reference.py, checked by tests/test_reference_ensemble.py",
        "base_scene": BASE_SCENE, "overrides": SCENE, "seeds": args.seeds, "n_seeds": len(args.seeds),
        "commit": commit, "commit_subject": git("log", "-1", "--format=%s", commit),
        "command": " ".join(shlex.quote(a) for a in [".venv/bin/python", "tests/reference/make_reference.py",
                                                      "--rev", args.rev, "--seeds", *map(str, args.seeds)]),
        "run_command": "demcouple " + " ".join(run_command(SCENE, 0, Path("OUT"), Path("BEDS"))[2:])
                       .replace("run.seed=0", "run.seed=SEED"),
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "python": sys.version.split()[0],
        "steady_fraction": sum(r["steady"] for r in runs) / len(runs),
        "runs": runs,
    }
    for key in QUANTITIES:
        ref[key] = ensemble_statistics([r[key] for r in runs], [r[key + "_err"] for r in runs])
    args.out.write_text(json.dumps(ref, indent=2) + "\n")
    for key in QUANTITIES:
        st = ref[key]
        print(f"{key}: mean {st['mean']:.4f}  std {st['std']:.4f}  sem {st['sem']:.4f}  "
              f"rms run error {st['rms_run_error']:.4f}  spread/error {st['spread_over_run_error']:.2f}")
    print(f"wrote {args.out} (commit {commit[:10]}, {len(runs)} seeds)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
