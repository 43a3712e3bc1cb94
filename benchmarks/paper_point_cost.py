"""Cost of one paper point (issue 12, items 2 and 4): a coupled run of the paper's size, its split by phase, the
wall projected to 200 time units on one core, and the coupled step against the bare DEM step of the same bed.

    .venv/bin/python benchmarks/paper_point_cost.py                      # both scenes at 1181 d (~10^4 grains)
    .venv/bin/python benchmarks/paper_point_cost.py --length 100 --spin-up 5 --measure 2    # a quick look
      --examples fluvial aeolian   the fluvial (s 2.65, Ga 50, Theta 0.2) and aeolian (s 2000, Ga 5,
                                   Theta 0.05) scenes, examples/*.toml with domain.length and physics.Theta set
      --spin-up T    time units run first (steady transport: ~40 for the fluvial example, more for aeolian)
      --measure T    time units timed after the spin-up, projected to 200
      --bed-cache    settled beds (run.bed_cache), default the scene's
      --modes        coupling kernels, each a run of its own from the same bed (the baseline in the same run):
                     separate = the five kernels called one by one (before issue 12 item 2), one-call =
                     coupling/coupled_step.py (the default, the same bits), prefix = one-call with the O(1)-per-grain
                     deposit (Simulation.prefix_deposit, opt-in, the same to ~1e-12)

Phases (CPU time of this process, so that other users of a shared machine inflate nothing; wall printed too):
DEM = the velocity-Verlet step with contacts (DEMSystem.step_positions + step_velocities); coupling = u at the
grains + drag relaxation + sphere-slice deposit (Simulation._apply_fluid_forces; with one-call and prefix also
the dissipation sums, done in the same call); sums = every-step dissipation sums (diagnostics.symmetric_power_sums,
separate mode only) and on-the-fly profiles (ProfileSums.accumulate);
fluid = averaging + fluid solves at coupling boundaries (Simulation.solve_fluid); other = the rest of
Simulation.run (outputs off: checks, steady-state tests, the Python loop).
`coupled_over_dem_only: <ratio>` = CPU time of a coupled step / that of a bare DEM step on a copy of the same
bed (no drag, no fluid), timed in interleaved blocks in the same run (target <= 1.3: coupling and sums <= 30 %
of the DEM step).
"""
from __future__ import annotations

import argparse
import copy
import tempfile
import time
from pathlib import Path

import demcouple.simulation as simulation_module
from demcouple import api

ROOT = Path(__file__).resolve().parents[1]
THETA = {"fluvial": 0.2, "aeolian": 0.05}
PROJECTED_DURATION = 200.0
BLOCKS = 5  # interleaved blocks of coupled and bare DEM steps


class PhaseClock:
    """CPU seconds spent in wrapped callables, by phase name."""

    def __init__(self):
        self.seconds: dict[str, float] = {}

    def wrap(self, phase: str, fn):
        self.seconds.setdefault(phase, 0.0)

        def timed(*args, **kwargs):
            t0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[phase] += time.process_time() - t0
        return timed


MODES = ("separate", "one-call", "prefix")


def measure(example: str, length: float, spin_up: float, duration: float, bed_cache: str,
            mode: str = "one-call") -> dict:
    overrides = [f"domain.length={length}", f"physics.Theta={THETA[example]}", "run.snapshot_interval=0",
                 "run.vtk_interval=0", "run.fluid_output_interval=0", "run.checkpoint_interval=0"]
    if bed_cache:
        overrides.append(f"run.bed_cache={bed_cache}")
    scene = api.load_scene(ROOT / "examples" / f"{example}.toml", overrides)
    t0 = time.perf_counter()
    bed = api.settle(scene)
    settle, reused = time.perf_counter() - t0, bed.reused
    with tempfile.TemporaryDirectory() as d:
        sim = api.prepare(scene, d, bed=bed)
        sim.fused_coupling = mode != "separate"
        sim.prefix_deposit = mode == "prefix"
        sim.run(spin_up)
        clock = PhaseClock()
        dem = sim.dem
        dem.step_positions = clock.wrap("DEM", dem.step_positions)
        dem.step_velocities = clock.wrap("DEM", dem.step_velocities)
        sim._apply_fluid_forces = clock.wrap("coupling", sim._apply_fluid_forces)
        sim.solve_fluid = clock.wrap("fluid", sim.solve_fluid)
        original_sums = simulation_module.symmetric_power_sums
        simulation_module.symmetric_power_sums = clock.wrap("sums", original_sums)
        if sim.profile_sums is not None:
            sim.profile_sums.add_sample = clock.wrap("sums", sim.profile_sums.add_sample)
        bare_cpu = 0.0
        cpu = wall = 0.0
        steps0 = sim.step
        block = duration / BLOCKS
        try:
            for k in range(BLOCKS):
                # the bed as it is at the block start, stepped without fluid for as many steps
                bare = copy.deepcopy(sim.dem)
                bare.step_positions = type(bare).step_positions.__get__(bare)  # not the timed wrappers
                bare.step_velocities = type(bare).step_velocities.__get__(bare)
                c0, w0, s0 = time.process_time(), time.perf_counter(), sim.step
                sim.run(spin_up + (k + 1) * block)
                cpu += time.process_time() - c0
                wall += time.perf_counter() - w0
                c1 = time.process_time()
                for _ in range(sim.step - s0):
                    bare.step()
                bare_cpu += time.process_time() - c1
        finally:
            simulation_module.symmetric_power_sums = original_sums
        steps = sim.step - steps0
        phases = dict(clock.seconds)
        phases["other"] = cpu - sum(phases.values())
        n_mobile = int((sim.state.fixed == 0).sum())
    return {"mode": mode, "example": example, "length": length, "n": sim.state.n, "n_mobile": n_mobile, "dt": sim.dt,
            "steps": steps, "T": steps * sim.dt, "cpu": cpu, "wall": wall, "phases": phases,
            "bare_cpu": bare_cpu, "settle": settle, "bed_reused": reused,
            "n_cells": sim.z_faces.size - 1, "k_n": scene.stiffness}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--examples", nargs="+", default=["fluvial", "aeolian"], choices=sorted(THETA))
    p.add_argument("--length", type=float, default=1181.0)
    p.add_argument("--spin-up", type=float, default=40.0)
    p.add_argument("--measure", type=float, default=10.0)
    p.add_argument("--bed-cache", default="")
    p.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    a = p.parse_args(argv)
    rows = [measure(ex, a.length, a.spin_up, a.measure, a.bed_cache, mode) for ex in a.examples for mode in a.modes]
    print(f"one core, serial kernels; measured {a.measure:g} time units after {a.spin_up:g}; CPU seconds per time "
          "unit by phase; projected = CPU per time unit x 200")
    print(f"{'mode':9} {'example':8} {'L':>6} {'N':>6} {'k_n':>9} {'dt':>9} {'cells':>5} {'DEM':>7} {'coupl':>7} {'sums':>7} "
          f"{'fluid':>7} {'other':>7} {'total':>7} {'wall':>7} {'proj min':>8}")
    for r in rows:
        T = r["T"]
        ph = r["phases"]
        print(f"{r['mode']:9} {r['example']:8} {r['length']:6.0f} {r['n']:6d} {r['k_n']:9.4g} {r['dt']:9.3g} {r['n_cells']:5d} "
              f"{ph['DEM'] / T:7.3f} {ph['coupling'] / T:7.3f} {ph['sums'] / T:7.3f} {ph['fluid'] / T:7.3f} "
              f"{ph['other'] / T:7.3f} {r['cpu'] / T:7.3f} {r['wall'] / T:7.3f} "
              f"{r['cpu'] / T * PROJECTED_DURATION / 60:8.1f}")
    print("(coupl = interpolation + drag + deposit; fluid = averaging at coupling boundaries + fluid solves; "
          "other = outputs, checks and the Python loop; bed settling: " + ", ".join(
              f"{r['example']} {r['settle']:.0f} s" + (" (reused)" if r["bed_reused"] else "") for r in rows) + ")")
    for r in rows:
        ratio = r["cpu"] / r["bare_cpu"]
        step_ratio = (r["phases"]["DEM"] + r["phases"]["coupling"] + r["phases"]["sums"]) / r["phases"]["DEM"]
        print(f"{r['mode']} {r['example']}: coupled step (DEM + coupling + sums) / its DEM part = {step_ratio:.2f}; "
              f"whole coupled run / bare DEM steps of a copy of the bed, same number of steps:")
        print(f"coupled_over_dem_only: {ratio:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
