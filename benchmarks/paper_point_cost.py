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
      --kick W       upward velocity [sqrt(g~ d)] given to the top-layer grains before the spin-up, so that
                     saltation starts without waiting for the wind to entrain (aeolian at Theta 0.05: from rest
                     only a grain or two leave the bed in 20 time units)
      --triggers     neighbour-list rebuild tests alternated block by block in the same run (the trajectory is
                     the same bits with either): half-skin (default) and two-largest (NeighborList.two_largest_trigger)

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
PAPER_LENGTH = 1181  # [d] the paper's slab
BLOCKS = 5  # interleaved blocks of coupled and bare DEM steps
AIR_HEIGHT = 5.0  # [d] above the provisional bed surface: a grain "in the air" (saltating, far from the bed)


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
# neighbour-list rebuild tests (NeighborList.needs_rebuild): half-skin = any grain moved > skin/2 (the default),
# two-largest = d_1 + d_2 > skin (opt-in NeighborList.two_largest_trigger, issue 12 item 4)
TRIGGERS = ("half-skin", "two-largest")
KICK_LAYER = 1.0  # [d] --kick launches the mobile grains within this depth below the highest one


def measure(example: str, length: float, spin_up: float, duration: float, bed_cache: str,
            mode: str = "one-call", kick: float = 0.0, triggers: tuple[str, ...] = (TRIGGERS[0],)) -> dict:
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
        if kick > 0.0:  # the grains of the top layer launched upward: saltation starts without waiting for it
            s = sim.state
            mobile = s.fixed == 0
            top = mobile & (s.position[:, 2] > s.position[mobile, 2].max() - KICK_LAYER)
            s.velocity[top, 2] += kick
            sim.dem.velocity_predicted[top, 2] += kick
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
        # inside DEM: the neighbour builds and the rebuild test (reported as a part of DEM, not added to it)
        nl = dem.neighbors
        inner = PhaseClock()
        nl.build = inner.wrap("build", nl.build)
        nl.needs_rebuild = inner.wrap("check", nl.needs_rebuild)
        builds0 = nl.n_builds
        air = []  # (grains > AIR_HEIGHT above the bed surface, highest grain above it) at each block end
        bare_cpu = 0.0
        cpu = wall = 0.0
        steps0 = sim.step
        blocks = BLOCKS if len(triggers) == 1 else 2 * BLOCKS
        block = duration / blocks
        per_trigger = {t: {"steps": 0, "builds": 0, "build": 0.0, "check": 0.0, "DEM": 0.0, "cpu": 0.0}
                       for t in triggers}
        try:
            for k in range(blocks):
                # the rebuild test of this block (the trajectory is the same bits with either: the forces do not
                # depend on which non-touching pairs are listed), alternated so that both see the same state
                trigger = triggers[k % len(triggers)]
                nl.two_largest_trigger = trigger == "two-largest"
                before = (nl.n_builds, inner.seconds["build"], inner.seconds["check"], clock.seconds["DEM"])
                # the bed as it is at the block start, stepped without fluid for as many steps
                bare = copy.deepcopy(sim.dem)
                bare.step_positions = type(bare).step_positions.__get__(bare)  # not the timed wrappers
                bare.step_velocities = type(bare).step_velocities.__get__(bare)
                for name in ("build", "needs_rebuild"):  # the copied wrappers would act on sim's own list
                    delattr(bare.neighbors, name)
                c0, w0, s0 = time.process_time(), time.perf_counter(), sim.step
                sim.run(spin_up + (k + 1) * block)
                cpu += time.process_time() - c0
                wall += time.perf_counter() - w0
                acc = per_trigger[trigger]
                acc["cpu"] += time.process_time() - c0
                acc["steps"] += sim.step - s0
                for key, b in zip(("builds", "build", "check", "DEM"), before):
                    now = {"builds": nl.n_builds, "build": inner.seconds["build"], "check": inner.seconds["check"],
                           "DEM": clock.seconds["DEM"]}[key]
                    acc[key] += now - b
                c1 = time.process_time()
                for _ in range(sim.step - s0):
                    bare.step()
                bare_cpu += time.process_time() - c1
                height = sim.state.position[:, 2] - sim.bed_surface()
                air.append((int((height > AIR_HEIGHT).sum()), float(height.max())))
        finally:
            simulation_module.symmetric_power_sums = original_sums
            nl.two_largest_trigger = False
        steps = sim.step - steps0
        phases = dict(clock.seconds)
        phases["other"] = cpu - sum(phases.values())
        n_mobile = int((sim.state.fixed == 0).sum())
        n_builds = nl.n_builds - builds0
        build_vs_height = build_cost_vs_height(sim)
    return {"mode": mode, "example": example, "length": length, "n": sim.state.n, "n_mobile": n_mobile, "dt": sim.dt,
            "steps": steps, "T": steps * sim.dt, "cpu": cpu, "wall": wall, "phases": phases,
            "bare_cpu": bare_cpu, "settle": settle, "bed_reused": reused,
            "n_cells": sim.z_faces.size - 1, "k_n": scene.stiffness, "height": scene.domain.height,
            "n_builds": n_builds, "inner": dict(inner.seconds), "air": air, "build_vs_height": build_vs_height,
            "per_trigger": per_trigger}


def paper_size_minutes(r: dict) -> float:
    """CPU minutes per PROJECTED_DURATION at PAPER_LENGTH: measured, or the per-grain phases scaled by length
    (the grain count grows with L at the same bed depth; the fluid column and the Python loop do not)."""
    ph, T = r["phases"], r["T"]
    scale = PAPER_LENGTH / r["length"]
    per_grain = ph["DEM"] + ph["coupling"] + ph["sums"]
    return (per_grain * scale + ph["fluid"] + ph["other"]) / T * PROJECTED_DURATION / 60


def build_cost_vs_height(sim, repeats: int = 20) -> tuple[float, float]:
    """CPU seconds of one neighbour build of the current state, and of the same state with every grain more
    than AIR_HEIGHT above the bed lifted 10x higher above it (the cost must not grow with the layer's height)."""
    state = copy.deepcopy(sim.state)
    nl = type(sim.dem.neighbors)(state, sim.dem.neighbors.skin)
    surface = sim.bed_surface()
    out = []
    for lift in (1.0, 10.0):
        height = sim.state.position[:, 2] - surface
        up = height > AIR_HEIGHT
        state.position[:, 2] = sim.state.position[:, 2]
        state.position[up, 2] = surface + lift * height[up]
        best = float("inf")
        for _ in range(repeats):
            c0 = time.process_time()
            nl.build(state)
            best = min(best, time.process_time() - c0)
        out.append(best)
    return out[0], out[1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--examples", nargs="+", default=["fluvial", "aeolian"], choices=sorted(THETA))
    p.add_argument("--length", type=float, default=1181.0)
    p.add_argument("--spin-up", type=float, default=40.0)
    p.add_argument("--measure", type=float, default=10.0)
    p.add_argument("--bed-cache", default="")
    p.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    p.add_argument("--kick", type=float, default=0.0,
                   help="upward velocity [sqrt(g~ d)] given to the top-layer grains before the spin-up (0 = none)")
    p.add_argument("--triggers", nargs="+", default=[TRIGGERS[0]], choices=TRIGGERS,
                   help="rebuild tests alternated block by block in the same run (the same trajectory bits)")
    a = p.parse_args(argv)
    rows = [measure(ex, a.length, a.spin_up, a.measure, a.bed_cache, mode, a.kick, tuple(a.triggers))
            for ex in a.examples for mode in a.modes]
    print(f"one core, serial kernels; measured {a.measure:g} time units after {a.spin_up:g}; CPU seconds per time "
          "unit by phase; projected = CPU per time unit x 200")
    print(f"{'mode':9} {'example':8} {'L':>6} {'N':>6} {'k_n':>9} {'dt':>9} {'cells':>5} {'DEM':>7} {'coupl':>7} {'sums':>7} "
          f"{'fluid':>7} {'other':>7} {'total':>7} {'wall':>7} {'proj min':>8} {'at ' + str(PAPER_LENGTH) + ' d':>9}")
    for r in rows:
        T = r["T"]
        ph = r["phases"]
        print(f"{r['mode']:9} {r['example']:8} {r['length']:6.0f} {r['n']:6d} {r['k_n']:9.4g} {r['dt']:9.3g} {r['n_cells']:5d} "
              f"{ph['DEM'] / T:7.3f} {ph['coupling'] / T:7.3f} {ph['sums'] / T:7.3f} {ph['fluid'] / T:7.3f} "
              f"{ph['other'] / T:7.3f} {r['cpu'] / T:7.3f} {r['wall'] / T:7.3f} "
              f"{r['cpu'] / T * PROJECTED_DURATION / 60:8.1f} {paper_size_minutes(r):9.1f}")
    print(f"(at {PAPER_LENGTH} d: measured when L = {PAPER_LENGTH}, else projected per grain: DEM, coupl and sums "
          f"x {PAPER_LENGTH}/L, fluid and other as measured, minutes per {PROJECTED_DURATION:g} time units)")
    print("(coupl = interpolation + drag + deposit; fluid = averaging at coupling boundaries + fluid solves; "
          "other = outputs, checks and the Python loop; bed settling: " + ", ".join(
              f"{r['example']} {r['settle']:.0f} s" + (" (reused)" if r["bed_reused"] else "") for r in rows) + ")")
    for r in rows:
        ratio = r["cpu"] / r["bare_cpu"]
        step_ratio = (r["phases"]["DEM"] + r["phases"]["coupling"] + r["phases"]["sums"]) / r["phases"]["DEM"]
        print(f"{r['mode']} {r['example']}: coupled step (DEM + coupling + sums) / its DEM part = {step_ratio:.2f}; "
              f"whole coupled run / bare DEM steps of a copy of the bed, same number of steps:")
        print(f"coupled_over_dem_only: {ratio:.3g}")
    print(f"where the DEM time goes (builds = neighbour-list rebuilds, a part of DEM; air = grains > {AIR_HEIGHT:g} d "
          "above the bed surface at the block ends):")
    for r in rows:
        T, steps, inner = r["T"], r["steps"], r["inner"]
        air_n = [a[0] for a in r["air"]]
        print(f"{r['mode']} {r['example']}: dt {r['dt']:.4g} (k_n {r['k_n']:.4g}), {steps / T:.0f} steps per time "
              f"unit, {r['n_builds']} builds in {steps} steps = {steps / max(r['n_builds'], 1):.1f} steps per build; "
              f"build {inner['build'] / T:.3f} + rebuild test {inner['check'] / T:.3f} CPU s per time unit "
              f"({inner['build'] / max(r['n_builds'], 1) * 1e3:.2f} ms per build); one build {r['build_vs_height'][0] * 1e3:.2f} ms, "
              f"air grains 10x higher {r['build_vs_height'][1] * 1e3:.2f} ms; fluid grid {r['n_cells']} cells, "
              f"domain height {r['height']:.0f} d, fluid {r['phases']['fluid'] / r['cpu'] * 100:.1f} % of the run; "
              f"air grains {min(air_n)}-{max(air_n)} of {r['n_mobile']} mobile, highest "
              f"{max(a[1] for a in r['air']):.0f} d above the bed")
    if len(a.triggers) > 1:
        print("rebuild tests alternated block by block (same trajectory): CPU s per time unit")
        print(f"{'mode':9} {'example':8} {'trigger':12} {'steps/build':>11} {'build':>7} {'test':>7} {'DEM':>7} "
              f"{'total':>7} {'proj min':>8}")
        for r in rows:
            for name, acc in r["per_trigger"].items():
                T = acc["steps"] * r["dt"]
                print(f"{r['mode']:9} {r['example']:8} {name:12} {acc['steps'] / max(acc['builds'], 1):11.1f} "
                      f"{acc['build'] / T:7.3f} {acc['check'] / T:7.3f} {acc['DEM'] / T:7.3f} {acc['cpu'] / T:7.3f} "
                      f"{acc['cpu'] / T * PROJECTED_DURATION / 60:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
