"""Reduced reproduction of Pähtz & Durán 2020: a Theta sweep at the fluvial condition, then the analysis.

Physics: steady transport over a flat bed of ~8 grain layers, s = 2.65, Ga = 50 (the paper's Fig. 2 fluvial
example; s^(1/2) Ga = 81, s^(1/4) Ga = 64, so Eq. (1) and vx*_t = 2 sqrt(Theta_t)/kappa should hold).
Non-dimensional groups: s, Ga, Theta (swept), slope 0.

Reduced sizes (this machine: 2 shared cores, ~15 min CPU for the whole sweep):
- domain: length 100 d (the paper: 1181 d), quasi-2D slab 1 d wide, 8.5 bed layers (850 grains), height 60 d;
- per Theta: DURATION = 200 sqrt(d/g~) simulated (~1.5-3 min wall each); the analysis starts at
  max(summary.json ``steady_from``, TRANSIENT = 50) (``--start`` is the floor);
- Theta = 0.08, 0.12, 0.2, 0.3, 0.45 (paper threshold at this condition ~0.03-0.05).
Files: run.h5 snapshots every 0.5 sqrt(d/g~) (400 snapshots of 850 grains plus contacts, ~30 MB per run).
Runs that already have a summary.json are not rerun (the sweep resumes).

Run:  .venv/bin/python benchmarks/reproduce_paper.py [--dry-run] [--out runs/sweep] [--results docs/results]
Then: ``docs/results/`` holds report.md, fit.json and the figures.
"""
from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

# Scene
SCENE = "examples/fluvial.toml"
THETAS = (0.08, 0.12, 0.2, 0.3, 0.45)
DOMAIN_LENGTH = 100.0  # [d]
DURATION = 200.0  # [sqrt(d/g~)]
TRANSIENT = 50.0  # [sqrt(d/g~)] discarded at least (steady_from when later)
SNAPSHOT_EVERY = 0.5  # [sqrt(d/g~)]
BED_CACHE = "/tmp/beds"  # settled beds are shared by all Theta (same domain, seed)


def run_commands(out: Path, python: str, thetas=THETAS, length: float = DOMAIN_LENGTH,
                 duration: float = DURATION, snapshot_every: float = SNAPSHOT_EVERY,
                 scene: str = SCENE) -> list[list[str]]:
    """``demcouple run`` command lines of the sweep."""
    exe = str(Path(python).with_name("demcouple"))
    cmds = []
    for th in thetas:
        cmds.append([exe, "run", scene, "--out", str(out / f"theta_{th:g}"), "--set", f"physics.Theta={th:g}",
                     "--set", f"run.duration={duration:g}", "--set", f"domain.length={length:g}",
                     "--set", f"run.snapshot_interval={snapshot_every:g}", "--set", "run.vtk_interval=0",
                     "--set", f"run.bed_cache={BED_CACHE}"])
    return cmds


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("runs/sweep"))
    p.add_argument("--results", type=Path, default=Path("docs/results/fluvial_s2.65_Ga50"))
    p.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    p.add_argument("--skip-runs", action="store_true", help="only analyse existing runs")
    p.add_argument("--thetas", type=float, nargs="+", default=list(THETAS), help="Shields numbers of the sweep")
    p.add_argument("--length", type=float, default=DOMAIN_LENGTH, help="domain length [d]")
    p.add_argument("--duration", type=float, default=DURATION, help="simulated time per run [sqrt(d/g~)]")
    p.add_argument("--scene", default=SCENE, help="scene file of the sweep (default: the fluvial example)")
    p.add_argument("--snapshot-every", type=float, default=SNAPSHOT_EVERY, help="snapshot interval [sqrt(d/g~)]")
    args = p.parse_args(argv)
    # Simulation
    runs = run_commands(args.out, sys.executable, args.thetas, args.length, args.duration, args.snapshot_every,
                        args.scene)
    cmds = [] if args.skip_runs else [c for c in runs
                                      if not (Path(c[c.index("--out") + 1]) / "summary.json").exists()]
    analyze = [sys.executable, "-c", "import sys; from postprocess.cli import analyze_main; "
               "sys.exit(analyze_main(sys.argv[1:]))",
               *[str(args.out / f"theta_{th:g}") for th in args.thetas], "--out", str(args.results),
               "--start", f"{TRANSIENT:g}", "--start-rule", "max"]
    # Run
    for c in cmds + [analyze]:
        print(shlex.join(c), flush=True)
        if not args.dry_run:
            rc = subprocess.call(c)
            if rc != 0:
                print(f"failed with status {rc}", file=sys.stderr)
                return rc
    # Outputs
    if not args.dry_run:
        print(f"report: {args.results / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
