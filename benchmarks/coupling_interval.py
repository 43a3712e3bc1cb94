"""Q* and cost against the fluid coupling interval (the measurement behind fluid.coupling_interval = 20).

Runs the fluvial example (shortened: --length d, --duration time units) once per interval n (DEM steps between
fluid solves) from the same settled bed and seed, and prints Q*, M* (block-averaging errors over the steady
part), the wall time and the fluid solver's share. Usage:
    .venv/bin/python benchmarks/coupling_interval.py [--length 40] [--duration 150] [--intervals 1 5 20 100]
Measured on the shared 2-core machine (length 40, duration 150, Theta = 0.2):
    n = 1: Q* 0.184 +- 0.005, 143 s (fluid 106 s);  n = 5: 0.171 +- 0.005, 68 s;
    n = 20: 0.184 +- 0.008, 48 s (fluid 9 s);       n = 100: 0.177 +- 0.007, 31 s (fluid 1.5 s).
Q* does not depend on n within its errors up to n = 100 (0.1 time units); n = 20 keeps the fluid lag at 0.02
time units (well below a grain's drag response time in water, ~0.1) for a fifth of the cost of n = 1.
"""
import argparse
import tempfile
import time
from pathlib import Path

from demcouple import api

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--length", type=float, default=40.0)
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--intervals", type=int, nargs="+", default=[1, 5, 20, 100])
    args = ap.parse_args()
    print(f"{'n':>5} {'Q*':>8} {'err':>7} {'M*':>8} {'err':>7} {'steady':>6} {'wall s':>8} {'fluid s':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.intervals:
            scene = api.load_scene(ROOT / "examples" / "fluvial.toml", [
                f"domain.length={args.length}", f"run.duration={args.duration}", f"fluid.coupling_interval={n}",
                f"run.bed_cache={tmp}/beds", "run.vtk_interval=0", "run.snapshot_interval=0"])
            s = api.run(scene, Path(tmp) / f"n{n}", progress=False)  # what summary.json holds
            wall = s["wall_seconds"]
            print(f"{n:5d} {s['Q_star']:8.4f} {s['Q_star_err']:7.4f} {s['M_star']:8.4f} {s['M_star_err']:7.4f} "
                  f"{str(s['steady']):>6} {wall:8.1f} {s['fluid_seconds']:8.2f}")


if __name__ == "__main__":
    main()
