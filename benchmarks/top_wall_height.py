"""How high saltating grains go: the measurement behind the automatic ``domain.height`` (issue 10 item 26).

Runs short aeolian scenes (examples/aeolian.toml with --set) under a top wall far above any grain, reads the
highest grain top z + r of every snapshot (every 0.1 time units: near the apex of a hop z changes by
g~ (0.05)^2/2 ~ 1e-3 d between snapshots) and prints it against the ballistic scale u*^2/g~ and the automatic
height of ``demcouple.scene.auto_domain_height``. Cost: a few minutes per scene on one core.

    .venv/bin/python benchmarks/top_wall_height.py --out /tmp/top_height            # the default scenes
    .venv/bin/python benchmarks/top_wall_height.py --cases 30:0.087 5:0.05 --duration 40
      --cases GA:THETA ...   (s = --s, default 2000)
      --height H             top wall of the measuring runs [d], default 10 u*^2 + 100 of each scene
      --no-settle            start from the poured lattice (run.settle = false: no settling at the aeolian
                             stiffness, which costs more than the run); the highest top is then taken from
                             --t-from on (default 10, after the poured grains have come to the bed)
      --length L             domain.length [d] (default 100, the example's)
      --softer F             numerics.stiffness = the automatic value / F (dt sqrt(F) x larger; impacts at 2 u*
                             then overlap sqrt(F) x 4 % d); default 1
      --skip-runs            only read the run folders already in --out
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CASES = ("30:0.087", "30:0.135", "30:0.2", "5:0.05", "5:0.1", "5:0.2")


def run_folder(out: Path, s: float, ga: float, theta: float, seed: int) -> Path:
    return out / f"s{s:g}_Ga{ga:g}_Theta{theta:g}_seed{seed}"


def run_case(folder: Path, s, ga, theta, seed, duration, height, bed_cache, settle=True, length=100.0,
             softer=1.0) -> None:
    if (folder / "run.h5").exists():
        return
    cmd = [sys.executable, "-m", "demcouple", "run", str(ROOT / "examples" / "aeolian.toml"), "--out", str(folder),
           "--force", "--quiet",
           "--set", f"physics.s={s}", "--set", f"physics.Ga={ga}", "--set", f"physics.Theta={theta}",
           "--set", f"domain.height={height}", "--set", f"run.duration={duration}", "--set", f"run.seed={seed}",
           "--set", "run.snapshot_interval=0.1", "--set", "run.vtk_interval=0",
           "--set", "run.fluid_output_interval=0", "--set", f"run.bed_cache={bed_cache}",
           "--set", f"run.settle={'true' if settle else 'false'}", "--set", f"domain.length={length}"]
    if softer != 1.0:
        from demcouple.scene import load_scene

        scene = load_scene(ROOT / "examples" / "aeolian.toml", [f"physics.s={s}", f"physics.Ga={ga}",
                                                                f"physics.Theta={theta}"])
        cmd += ["--set", f"numerics.stiffness={scene.stiffness / softer!r}"]
    subprocess.run(cmd, check=False)


def highest_tops(folder: Path, t_from: float = 0.0):
    """(t (n_s,), highest grain top (n_s,) [d], top wall [d], bed height estimate [d], u* [sqrt(g~ d)])."""
    with h5py.File(folder / "run.h5", "r") as f:
        scene = json.loads(f.attrs["scene_json"])
        radius = f["particles/radius"][...]
        mobile = f["particles/fixed"][...] == 0
        t = f["snapshots/t"][...]
        keep = np.nonzero(t >= t_from)[0]
        tops = np.array([np.max(f["snapshots/position"][k, mobile, 2] + radius[mobile]) for k in keep])
        t = t[keep]
    return t, tops, scene["domain"]["height"], scene["resolved"]["bed_height_estimate"], scene["resolved"]["u_star"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("/tmp/demcouple_top_height"))
    ap.add_argument("--cases", nargs="+", default=list(DEFAULT_CASES))
    ap.add_argument("--s", type=float, default=2000.0)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--height", type=float, default=None)
    ap.add_argument("--no-settle", action="store_true")
    ap.add_argument("--t-from", type=float, default=None)
    ap.add_argument("--length", type=float, default=100.0)
    ap.add_argument("--softer", type=float, default=1.0)
    ap.add_argument("--skip-runs", action="store_true")
    args = ap.parse_args(argv)
    cases = [tuple(float(v) for v in c.split(":")) for c in args.cases]
    bed_cache = args.out / "beds"
    try:
        from demcouple.scene import auto_domain_height, load_scene
    except ImportError:  # the code before the automatic height
        auto_domain_height = load_scene = None
    rows = []
    for ga, theta in cases:
        folder = run_folder(args.out, args.s, ga, theta, args.seed)
        height = args.height or 10.0 * args.s * theta + 100.0
        if not args.skip_runs:
            run_case(folder, args.s, ga, theta, args.seed, args.duration, height, bed_cache, not args.no_settle,
                     args.length, args.softer)
        if not (folder / "run.h5").exists():
            print(f"{folder}: no run.h5", file=sys.stderr)
            continue
        t_from = args.t_from if args.t_from is not None else (10.0 if args.no_settle else 0.0)
        t, tops, wall, bed, u_star = highest_tops(folder, t_from)
        k = int(np.argmax(tops))
        auto = float("nan")
        if load_scene is not None:
            scene = load_scene(ROOT / "examples" / "aeolian.toml",
                               [f"physics.s={args.s}", f"physics.Ga={ga}", f"physics.Theta={theta}"])
            auto = auto_domain_height(scene.physics, scene.domain)
        rows.append((ga, theta, u_star, t[-1], wall, bed, tops[k], t[k], (tops[k] - bed) / u_star**2, auto))
    print(f"s = {args.s:g}, snapshots every 0.1")
    print("| Ga | Theta | u* | t_end | wall [d] | bed est. [d] | highest top [d] | at t | (top - bed)/u*^2 | auto "
          "height [d] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for ga, theta, u_star, t_end, wall, bed, top, t_top, ratio, auto in rows:
        print(f"| {ga:g} | {theta:g} | {u_star:.3g} | {t_end:.0f} | {wall:g} | {bed:.3g} | {top:.1f} | {t_top:.1f} | "
              f"{ratio:.3f} | {auto:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
