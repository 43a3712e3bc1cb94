"""Cost of one on-the-fly profile sample (demcouple/diagnostics/box_profiles.py) against a DEM + coupling step, split into
contacts, sphere slices and grain sums; with ``--compare`` also the sampling error of the momentum balance:
the same trajectory run with run.profile_every = 1, 5, 20 (the sums do not change the trajectory) and the x and
z residuals of the steady box balance compared with the every-step ones.

    .venv/bin/python benchmarks/profile_sums_cost.py [--lengths 25 100] [--compare --duration 120 --start 60]

Timings are minima over repetitions (a loaded machine inflates the mean); the step time is a whole
Simulation step (DEM, drag, deposit, fluid solves, outputs off).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from demcouple import api
from demcouple.diagnostics.box_profiles import ProfileSums, accumulate_profile_sums, profile_edges

ROOT = Path(__file__).resolve().parents[1]


def cost(length: float, bed_cache: str) -> str:
    scene = api.load_scene(ROOT / "examples/fluvial.toml", [f"domain.length={length}", "physics.Theta=0.2",
                                                            "run.vtk_interval=0", "run.snapshot_interval=0",
                                                            f"run.bed_cache={bed_cache}", "run.profile_every=0"])
    sim = api.prepare(scene, tempfile.mkdtemp())
    sim.run(10.0)  # into transport
    ps = ProfileSums(profile_edges(scene), scene.domain.area, 1, 1.0, sim.state.n, sim.dt)
    step_t, acc_t = [], []
    for _ in range(6):
        n0, t0 = sim.step, time.perf_counter()
        sim.run(sim.time + 1.0)
        step_t.append((time.perf_counter() - t0) / (sim.step - n0))
        t0 = time.perf_counter()
        for _ in range(2000):
            ps.accumulate(sim)
        acc_t.append((time.perf_counter() - t0) / 2000)
    s, nl = sim.state, sim.dem.neighbors
    args = [ps.edges, s.position, s.velocity, sim.velocity_before, s.force, sim.fluid_force, s.mass,
            s.radius, sim.added_mass, s.fixed, sim.dem.gravity, sim.dt, nl.row_start, nl.pair_j, nl.pair_force,
            nl.pair_overlap, s.box.length, sim.dem.wall_overlap, ps.pair_sum, ps.sums]

    def best(a, n=2000):
        out = np.inf
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n):
                accumulate_profile_sums(*a)
            out = min(out, (time.perf_counter() - t0) / n)
        return out * 1e6

    full = best(args)
    no_pairs = list(args)
    no_pairs[13] = np.zeros_like(nl.row_start)
    t_np = best(no_pairs)
    tiny = list(no_pairs)
    tiny[8] = np.full_like(s.radius, 1e-9)
    t_grains = best(tiny)
    st, ac = min(step_t) * 1e6, min(acc_t) * 1e6
    touching = int(np.count_nonzero(nl.pair_overlap > 0))
    return (f"L = {length:g} d, {s.n} grains, {touching} contacts, {ps.n_boxes} boxes: step {st:.1f} us, one sample "
            f"{ac:.1f} us = {ac / st:.1%} of a step ({ac / st / 5:.1%} at every 5); kernel {full:.1f} us = contacts "
            f"{full - t_np:.1f} + sphere slices {t_np - t_grains:.1f} + grain sums {t_grains:.1f}")


def compare(duration: float, start: float, bed_cache: str, out: Path) -> None:
    from postprocess.onthefly import onthefly_profiles
    from postprocess.reader import read_run
    from postprocess.transport import glued_layer_top

    base = None
    for every in (1, 5, 20):
        run_dir = out / f"every_{every}"
        subprocess.run([sys.executable, "-m", "demcouple", "run", str(ROOT / "examples/fluvial.toml"), "--out",
                        str(run_dir), "--quiet", "--set", "domain.length=25", "--set", "physics.Theta=0.2",
                        "--set", f"run.duration={duration:g}", "--set", "run.snapshot_interval=0", "--set",
                        "run.vtk_interval=0", "--set", f"run.bed_cache={bed_cache}", "--set",
                        f"run.profile_every={every}"], check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        run = read_run(run_dir)
        fly = onthefly_profiles(run.onthefly_rows(), start)
        keep = fly.z >= glued_layer_top(run.radius, run.fixed)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = (fly.P[:, 2, :] - fly.load)[keep] / np.abs(fly.P[keep, 2, :]).max(axis=0)
        base = r if base is None else base
        print(f"every {every:2d}: max|r_zx| {np.nanmax(np.abs(r[:, 0])):.3%}, max|r_zz| {np.nanmax(np.abs(r[:, 2])):.3%}; "
              f"vs every step: zx {np.nanmax(np.abs(r - base)[:, 0]):.3%}, zz {np.nanmax(np.abs(r - base)[:, 2]):.3%}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--lengths", type=float, nargs="+", default=[25.0, 100.0])
    p.add_argument("--compare", action="store_true")
    p.add_argument("--duration", type=float, default=120.0)
    p.add_argument("--start", type=float, default=60.0)
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        for length in a.lengths:
            print(cost(length, tmp))
        if a.compare:
            compare(a.duration, a.start, tmp, Path(tmp))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
