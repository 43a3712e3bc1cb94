"""Cost of the coupled DEM-fluid run per simulated time unit, split into DEM, coupling and fluid solve, and the
time to reach steady state, for the fluvial and aeolian examples (shortened with the options).

    .venv/bin/python benchmarks/coupled_cost.py [--length-fluvial 100] [--length-aeolian 200]
                                                 [--duration 100] [--examples fluvial aeolian]

Split (measured here, not taken from Simulation's counters as they are): ``Simulation.dem_seconds`` times the
whole DEM step *including* step 5 (interpolation + drag + deposit), and ``coupling_seconds`` only the
averaging at a coupling boundary. This script times ``_apply_fluid_forces`` (interpolate_velocity,
apply_drag, deposit_to_cells) per step and moves it from DEM to coupling:
    DEM = dem_seconds - per-step coupling;  coupling = per-step coupling + coupling_seconds;  fluid = fluid_seconds.
"other" = wall - DEM - coupling - fluid (outputs, diagnostics, steady-state tests, Python loop overhead).
t_steady is the summary's (statistics.detect_steady_state on Q, M); "wall to steady" is the wall clock at the
first time sample at or after t_steady.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from demcouple import api

ROOT = Path(__file__).resolve().parents[1]


def measure(example: str, length: float, duration: float, bed_cache: str) -> dict:
    overrides = [f"domain.length={length}", f"run.duration={duration}", f"run.bed_cache={bed_cache}",
                 "run.snapshot_interval=0", "run.vtk_interval=0", "run.fluid_output_interval=0",
                 "run.checkpoint_interval=0"]
    scene = api.load_scene(ROOT / "examples" / f"{example}.toml", overrides)
    t0 = time.perf_counter()
    bed = api.settle(scene)
    settle, reused = time.perf_counter() - t0, bed.reused
    with tempfile.TemporaryDirectory() as d:
        sim = api.prepare(scene, d, bed=bed)
        per_step = {"s": 0.0}
        apply = sim._apply_fluid_forces

        def timed_apply():
            a = time.perf_counter()
            apply()
            per_step["s"] += time.perf_counter() - a

        sim._apply_fluid_forces = timed_apply
        wall_at = []
        record = sim.record_sample

        def timed_record():
            record()
            wall_at.append((sim.time, time.perf_counter()))

        sim.record_sample = timed_record
        start = time.perf_counter()
        sim.run(duration)
        wall = time.perf_counter() - start
        summary = sim.summary()
    t_steady = summary["t_steady"]
    wall_steady = None
    if t_steady is not None:
        wall_steady = next((w - start for t, w in wall_at if t >= t_steady), None)
    dem = sim.dem_seconds - per_step["s"]
    coupling = per_step["s"] + sim.coupling_seconds
    return {"example": example, "length": length, "n": sim.state.n, "dt": sim.dt, "steps": sim.step,
            "T": sim.time, "wall": wall, "dem": dem, "coupling": coupling, "fluid": sim.fluid_seconds,
            "other": wall - dem - coupling - sim.fluid_seconds, "t_steady": t_steady, "wall_steady": wall_steady,
            "settle": settle, "bed_reused": reused, "Q_star": summary["Q_star"], "k_n": scene.stiffness,
            "n_cells": sim.z_faces.size - 1}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--length-fluvial", type=float, default=100.0)
    p.add_argument("--length-aeolian", type=float, default=200.0)
    p.add_argument("--duration", type=float, default=100.0)
    p.add_argument("--examples", nargs="+", default=["fluvial", "aeolian"])
    p.add_argument("--bed-cache", default="")
    a = p.parse_args(argv)
    cache = a.bed_cache or tempfile.mkdtemp(prefix="beds")
    rows = [measure(ex, a.length_fluvial if ex == "fluvial" else a.length_aeolian, a.duration, cache)
            for ex in a.examples]
    print("cost per simulated time unit [wall s per sqrt(d/g~)], one core, serial kernels")
    print(f"{'example':8} {'L':>5} {'N':>5} {'k_n':>9} {'dt':>9} {'cells':>5} {'total':>7} {'DEM':>7} "
          f"{'coupl':>7} {'fluid':>7} {'other':>7} {'t_steady':>8} {'wall@st':>8} {'T':>6} {'Q*':>7}")
    for r in rows:
        T = r["T"]
        ts = f"{r['t_steady']:.1f}" if r["t_steady"] is not None else "not yet"
        ws = f"{r['wall_steady']:.1f}s" if r["wall_steady"] is not None else "-"
        print(f"{r['example']:8} {r['length']:5.0f} {r['n']:5d} {r['k_n']:9.4g} {r['dt']:9.3g} {r['n_cells']:5d} "
              f"{r['wall'] / T:7.3f} {r['dem'] / T:7.3f} {r['coupling'] / T:7.3f} {r['fluid'] / T:7.3f} "
              f"{r['other'] / T:7.3f} {ts:>8} {ws:>8} {T:6.0f} {r['Q_star']:7.3f}")
    print("(bed settling, cached afterwards: " + ", ".join(f"{r['example']} {r['settle']:.1f}s"
                                                         + (" (reused)" if r["bed_reused"] else "") for r in rows) + ")")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
