"""DEM throughput benchmark (issue 2): particle-steps per second per core on sheared, settled beds.

(a) the paper's quasi-2D bed (10^4 grains, 1181 d long, ~8.5 layers) and a 3D bed of similar size, sheared by a
    Stokes drag towards a linear shear profile above the bed (the agitation of ../shared/bench/liggghts_q2d);
    per-kernel profile of the quasi-2D case;
(b) cost growth from 10^3 to 10^5 grains (quasi-2D beds of length N/8.5, tiled from the settled beds);
(c) the stored LIGGGHTS bed (../shared/bench/liggghts_q2d from the repository root, or --liggghts-dir;
    SI -> internal units d = 1 mm, rho = 2650, g = 9.81) as a 3D periodic scene with the same contact constants and dt, and LIGGGHTS itself on it when
    `liggghts` is on PATH (ratio printed).

(f) threads (issue 12 item 3): WALL time per step with 1 and 2 threads, interleaved in blocks on the same bed in the
    same run (best block of each), quasi-2D beds of 10^3 to 10^5 grains tiled from the settled 10^3 bed, the
    speed-up, the crossover N where 2 threads first win (constants.THREADS_AUTO_MIN_GRAINS) and the per-phase
    wall split at 3x10^4 grains (what does not scale); `--threads-scaling` runs only this part.

Usage: python benchmarks/dem_throughput.py [--quick] [--cache DIR] [--threads N] [--no-liggghts] [--liggghts-dir DIR]
                                           [--threads-scaling] [--skip-threads-scaling]
Settled beds are cached (npz) in --cache (default demcouple_bench_cache in the system's temporary folder).
Numba compile time is measured on a tiny system first and reported separately; every timed loop starts after a warm-up.
Kernels are serial unless --threads N > 1 (demcouple._jit.use_threads: the parallel compilation of each kernel).
"per core" = rate / threads used. The last line is `particle_steps_per_s_per_core: <rate>` (quasi-2D bed).
"""
from __future__ import annotations

import argparse
import gzip
import math
import os
import resource
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LIGGGHTS_DIR = HERE.parent.parent / "shared" / "bench" / "liggghts_q2d"  # ../shared/bench from the repo root


def parse():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="small beds and short runs (a smoke test)")
    p.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "demcouple_bench_cache"),
                   help="folder for settled beds")
    p.add_argument("--threads", type=int, default=1, help="threads of the kernels in parts (a)-(c) (default 1)")
    p.add_argument("--no-liggghts", action="store_true", help="skip running LIGGGHTS itself")
    p.add_argument("--liggghts-dir", type=Path, default=LIGGGHTS_DIR,
                   help="folder of bench_q2d.data.gz and run.sh (default ../shared/bench/liggghts_q2d from the repo root)")
    p.add_argument("--skip-scaling", action="store_true")
    p.add_argument("--skip-compile", action="store_true", help="skip part (e), the cold/warm compile of a run")
    p.add_argument("--threads-scaling", action="store_true", help="run only part (f), 1 vs 2 threads")
    p.add_argument("--skip-threads-scaling", action="store_true", help="skip part (f)")
    return p.parse_args()


ARGS = parse() if __name__ == "__main__" else None

import numba  # noqa: E402

from demcouple import _jit  # noqa: E402
from demcouple._jit import jit_parallel, prange  # noqa: E402
from demcouple.dem import contact_kernels, integrators, walls  # noqa: E402
from demcouple.dem.system import ContactParameters, DEMSystem  # noqa: E402
from demcouple.dem.timestep import auto_timestep  # noqa: E402
from demcouple.state import Box, ParticleState  # noqa: E402

K_N = 5000.0 * math.pi / 6.0  # model_notes default [rho_p g~ d^2]
E, MU, POLY = 0.9, 0.5, 0.2
SKIN = 0.1


@jit_parallel
def shear_drag(position, velocity, mass, fixed, tau, rate, z0, force):
    """force_i += (m_i / tau) (U(z_i) e_x - v_i), U = rate (z - z0) above z0 (mobile grains only); each
    iteration writes its own grain (parallel like the run's drag, coupling.fluid_forces.apply_drag)."""
    for i in prange(position.shape[0]):
        if fixed[i] != 0:
            continue
        c = mass[i] / tau
        z = position[i, 2]
        u = rate * (z - z0) if z > z0 else 0.0
        force[i, 0] += c * (u - velocity[i, 0])
        force[i, 1] -= c * velocity[i, 1]
        force[i, 2] -= c * velocity[i, 2]


def threads_used() -> int:
    return _jit.threads_in_use()


# ------------------------------------------------------------------ beds
def make_bed(n, length, width, seed):
    """Glued rough layer (spacing 1 d, random heights) and n grains on a loose lattice above it."""
    rng = np.random.default_rng(seed)
    if width > 0:
        gx, gy = np.meshgrid(np.arange(int(length)) + 0.5, np.arange(int(width)) + 0.5, indexing="ij")
        glued = np.column_stack([gx.ravel(), gy.ravel(), rng.uniform(0.3, 0.55, gx.size)])
        nxl, nyl = int(length / 1.15), int(width / 1.15)
    else:
        gx = np.arange(int(length)) + 0.5
        glued = np.column_stack([gx, np.zeros_like(gx), rng.uniform(0.3, 0.55, gx.size)])
        nxl, nyl = int(length / 1.15), 1
    k = np.arange(n)
    layer, kk = k // (nxl * nyl), k % (nxl * nyl)
    x = (kk % nxl) * (length / nxl) + 0.5 + rng.uniform(-0.05, 0.05, n)
    y = (kk // nxl) * (width / nyl) + 0.5 + rng.uniform(-0.05, 0.05, n) if width > 0 else np.zeros(n)
    z = 1.7 + 1.15 * layer
    pos = np.vstack([glued, np.column_stack([x, y, z])])
    radius = np.concatenate([0.5 * rng.uniform(1 - POLY, 1 + POLY, len(glued)),
                             0.5 * rng.uniform(1 - POLY, 1 + POLY, n)])
    fixed = np.r_[np.ones(len(glued)), np.zeros(n)].astype(np.uint8)
    return pos, radius, fixed


def settled_bed(n, length, width, cache: Path, seed=1):
    """Pour (e = 0.5) and damp to rest; cached as npz. Returns (position, radius, fixed, box)."""
    cache.mkdir(parents=True, exist_ok=True)
    f = cache / f"bed_n{n}_L{length:g}_W{width:g}_s{seed}.npz"
    box = Box(float(length), float(width), 1000.0)
    if f.exists():
        d = np.load(f)
        return d["position"], d["radius"], d["fixed"], box
    t0 = time.perf_counter()
    pos, radius, fixed = make_bed(n, length, width, seed)
    state = ParticleState.from_arrays(pos, radius, fixed, box)
    dt = auto_timestep(K_N, 0.5, POLY, 1 / 20)
    system = DEMSystem(state, ContactParameters(K_N, 2 / 7 * K_N, 0.5, MU), dt, np.array([0, 0, -1.0]), 0.2)
    n_fall = int(math.sqrt(2.0 * pos[:, 2].max()) / dt) + 2000
    relax = 1.0 - dt / 0.3
    for step in range(n_fall + 20000):
        system.step()
        if step > n_fall:
            state.velocity *= relax
            state.omega *= relax
            if step % 500 == 0 and state.kinetic_energy() / state.n_mobile < 1e-7:
                break
    np.savez(f, position=state.position, radius=state.radius, fixed=state.fixed)
    print(f"  (settled {n} grains in {time.perf_counter() - t0:.0f} s, {step} steps; cached in {f})", flush=True)
    return state.position, state.radius, state.fixed, box


def tile(pos, radius, fixed, box, times):
    """Repeat a periodic quasi-2D bed `times` times along x."""
    shifts = np.repeat(np.arange(times), len(radius)) * box.length
    p = np.tile(pos, (times, 1))
    p[:, 0] += shifts
    return p, np.tile(radius, times), np.tile(fixed, times), Box(box.length * times, box.width, box.height)


# ------------------------------------------------------------------ timing
class Agitated:
    """A DEMSystem with the Stokes shear drag applied between step_positions and step_velocities."""

    def __init__(self, pos, radius, fixed, box, k_n=K_N, dt=None, tau=5.0, rate=1.5, z0=None, seed=2,
                 velocity=None, skin=SKIN):
        # a copy: ParticleState keeps a float64 array as given, and the cached bed is reused by later cases
        state = ParticleState.from_arrays(np.array(pos, dtype=np.float64), radius, fixed, box,
                                          velocity=None if velocity is None else np.array(velocity))
        if velocity is None:  # random initial agitation of the upper grains
            rng = np.random.default_rng(seed)
            top = np.percentile(pos[fixed == 0, 2], 90)
            upper = (fixed == 0) & (pos[:, 2] > top - 2.0)
            state.velocity[upper] = rng.normal(0.0, 0.3, (upper.sum(), 3))
            if box.width == 0:
                state.velocity[:, 1] = 0.0
        self.dt = auto_timestep(k_n, E, POLY, 1 / 20) if dt is None else dt
        self.system = DEMSystem(state, ContactParameters(k_n, 2 / 7 * k_n, E, MU), self.dt,
                                np.array([0.0, 0.0, -1.0]), skin)
        self.tau, self.rate = tau, rate
        self.z0 = np.percentile(pos[fixed == 0, 2], 90) - 1.0 if z0 is None else z0

    def drag(self, s):
        shear_drag(s.position, s.velocity, s.mass, s.fixed, self.tau, self.rate, self.z0, s.force)

    def step(self, n):
        sy = self.system
        s = sy.state
        for _ in range(n):
            sy.step_positions()
            self.drag(s)
            sy.step_velocities()

    def timed(self, n_warm, n_steps):
        self.step(n_warm)
        b0 = self.system.neighbors.n_builds
        t0 = time.perf_counter()
        self.step(n_steps)
        wall = time.perf_counter() - t0
        s = self.system.state
        return {"N": s.n_mobile, "steps": n_steps, "wall": wall, "steps_per_s": n_steps / wall,
                "pps": s.n_mobile * n_steps / wall, "pps_core": s.n_mobile * n_steps / wall / threads_used(),
                "contacts_per_particle": self.system.n_contacts() / s.n_mobile, "dt": self.dt,
                "rebuild_every": n_steps / max(self.system.neighbors.n_builds - b0, 1)}


def profile(ag: Agitated, n_steps, clock=time.process_time, quiet=False):
    """Per-kernel time of the same step, calling the kernels one by one (as DEMSystem does): CPU time of this
    process by default (other users of a shared machine do not inflate it), or ``clock``. Returns
    {phase: seconds per step}."""
    sy = ag.system
    s, c, nl = sy.state, sy.contacts, sy.neighbors
    box = s.box
    t = dict.fromkeys(["kick_drift", "rebuild check", "neighbour build", "pair forces", "gather", "wall",
                       "shear drag", "kick"], 0.0)
    for _ in range(n_steps):
        t0 = clock()
        integrators.kick_drift(s.position, s.velocity, s.omega, s.force, s.torque, s.mass, s.inv_mass,
                               s.inv_inertia, s.fixed, sy.gravity, sy.dt, box.length, box.width, box.height,
                               s.radius, sy.velocity_predicted, sy.omega_predicted)
        t1 = clock()
        rebuild = nl.needs_rebuild(s)
        t2 = clock()
        if rebuild:
            nl.build(s)
        t3 = clock()
        contact_kernels.compute_pair_forces(s.position, sy.velocity_predicted, sy.omega_predicted, s.radius,
                                            s.inv_mass, nl.row_start, nl.pair_j, nl.spring, nl.length, nl.width,
                                            sy.dt, c.stiffness, c.tangential_stiffness, c.zeta, c.friction,
                                            nl.pair_force, nl.pair_lever, nl.pair_overlap)
        t4 = clock()
        contact_kernels.gather_pair_forces(s.radius, nl.row_start, nl.col_start, nl.col_pair, nl.pair_force,
                                           nl.pair_lever, s.force, s.torque)
        t5 = clock()
        walls.add_bottom_wall_forces(s.position, sy.velocity_predicted, sy.omega_predicted, s.radius, s.inv_mass,
                                     s.fixed, sy.wall_spring, sy.dt, c.stiffness, c.tangential_stiffness, c.zeta,
                                     c.friction, s.force, s.torque, sy.wall_overlap)
        t6 = clock()
        shear_drag(s.position, s.velocity, s.mass, s.fixed, ag.tau, ag.rate, ag.z0, s.force)
        t7 = clock()
        sy.step_velocities()
        t8 = clock()
        for k, a, b in zip(t, (t0, t1, t2, t3, t4, t5, t6, t7), (t1, t2, t3, t4, t5, t6, t7, t8)):
            t[k] += b - a
    total = sum(t.values())
    if not quiet:
        print(f"  per-kernel CPU profile, quasi-2D bed, {n_steps} steps, {nl.n_pairs / s.n:.2f} listed pairs/grain:")
        for k, v in t.items():
            print(f"    {k:16s} {1e6 * v / n_steps:9.1f} us/step  {100 * v / total:5.1f} %")
        print(f"    {'total':16s} {1e6 * total / n_steps:9.1f} us/step")
    return {k: v / n_steps for k, v in t.items()}


# ------------------------------------------------------------------ LIGGGHTS scene
D_SI, RHO_SI, G_SI = 1e-3, 2650.0, 9.81
T_UNIT = math.sqrt(D_SI / G_SI)  # [s]
V_UNIT = math.sqrt(G_SI * D_SI)  # [m/s]
F_UNIT = RHO_SI * D_SI**3 * G_SI  # [N]


def load_liggghts_bed(bench_dir=LIGGGHTS_DIR):
    """bench_q2d.data.gz (id type diameter density x y z; Velocities: id vx vy vz wx wy wz) -> internal units."""
    lines = gzip.open(Path(bench_dir) / "bench_q2d.data.gz", "rt").read().splitlines()
    box = {}
    for ln in lines[:20]:
        parts = ln.split()
        if len(parts) == 4 and parts[2].endswith("lo"):
            box[parts[2][0]] = (float(parts[0]), float(parts[1]))
    a = lines.index("Atoms")
    v = lines.index("Velocities")
    atoms = np.array([ln.split()[:7] for ln in lines[a + 1:v] if ln.strip()], dtype=float)
    vels = np.array([ln.split()[:7] for ln in lines[v + 1:] if ln.strip()], dtype=float)
    atoms = atoms[np.argsort(atoms[:, 0])]
    vels = vels[np.argsort(vels[:, 0])]
    assert np.array_equal(atoms[:, 0], vels[:, 0])
    pos = atoms[:, 4:7] / D_SI
    pos[:, 0] -= box["x"][0] / D_SI
    pos[:, 1] -= box["y"][0] / D_SI
    radius = 0.5 * atoms[:, 2] / D_SI
    fixed = (atoms[:, 1] == 2).astype(np.uint8)
    vel = vels[:, 1:4] / V_UNIT
    vel[fixed != 0] = 0.0
    b = Box((box["x"][1] - box["x"][0]) / D_SI, (box["y"][1] - box["y"][0]) / D_SI, (box["z"][1] - box["z"][0]) / D_SI)
    return pos, radius, fixed, b, vel


def run_liggghts(steps, bench_dir=LIGGGHTS_DIR):
    if shutil.which("liggghts") is None:
        return None
    out = subprocess.run(["bash", str(Path(bench_dir) / "run.sh"), str(steps)], capture_output=True, text=True)
    for ln in out.stdout.splitlines()[::-1]:
        if ln.startswith("liggghts_particle_steps_per_s:"):
            return float(ln.split(":")[1])
    print("  liggghts failed:", out.stderr[-500:])
    return None


# ------------------------------------------------------------------ baseline, memory, compile
def compare_with_issue2(bed, rounds, steps):
    """Today's kernels against the issue-2 kernels (dem_issue2_kernels.py) on two copies of the same bed,
    interleaved in blocks of ``steps`` (so machine load hits both alike); CPU time of this process, and the
    trajectories compared bit for bit."""
    from dem_issue2_kernels import BaselineStepper
    new, old = Agitated(*bed), Agitated(*bed)
    base = BaselineStepper(old)
    clock = time.process_time
    t_new = t_old = 0.0
    new.step(steps)
    base.step(steps)
    for _ in range(rounds):
        t0 = clock()
        base.step(steps)
        t1 = clock()
        new.step(steps)
        t2 = clock()
        t_old += t1 - t0
        t_new += t2 - t1
    a, b = new.system.state, old.system.state
    same = all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("position", "velocity", "omega", "force"))
    n = rounds * steps * a.n_mobile
    print(f"  same bed, issue-2 kernels (baseline, CPU time): {n / t_old:.3e} p-steps/s; today: {n / t_new:.3e}; "
          f"speed-up {t_old / t_new:.2f}x; trajectories bit-identical: {same}")


# per-grain arrays of a Simulation besides the DEM (simulation.py): fluid_force, velocity_before (N, 3);
# beta, u_at_grain, added_mass (N,)
SIMULATION_BYTES_PER_GRAIN = 2 * 3 * 8 + 3 * 8
# one snapshot frame of run.h5 (io/hdf5.py): position, velocity, omega, contact_force, fluid_force (N, 3)
# float64 per grain; per contact pair_i, pair_j (int32), force, branch (3 float64)
FRAME_BYTES_PER_GRAIN = 5 * 3 * 8
FRAME_BYTES_PER_CONTACT = 2 * 4 + 2 * 3 * 8


def _array_bytes(obj) -> int:
    return sum(v.nbytes for v in vars(obj).values() if isinstance(v, np.ndarray))


def _bytes_per_grain_line(name, b, n):
    print(f"  {name:72s} {b / n:7.0f} B/grain")


def memory_table(ag):
    sy = ag.system
    n = sy.state.n
    state = _array_bytes(sy.state)
    dem = _array_bytes(sy)
    nl = _array_bytes(sy.neighbors)
    contacts = sy.n_contacts()
    frame = FRAME_BYTES_PER_GRAIN * n + FRAME_BYTES_PER_CONTACT * contacts
    rows = [("particle state (state.py)", state), ("DEM system (predicted v, omega; wall springs)", dem),
            (f"neighbour list ({sy.neighbors.n_pairs / n:.2f} pairs/grain, CSR, springs, per-pair slots)", nl),
            ("coupling arrays (simulation.py)", SIMULATION_BYTES_PER_GRAIN * n),
            (f"one output frame (run.h5 snapshot, {contacts / n:.2f} contacts/grain)", frame)]
    rows.append(("neighbour build temporaries (freed after each build)", sy.neighbors.build_scratch_bytes))
    total = sum(b for _, b in rows)
    for name, b in rows:
        _bytes_per_grain_line(name, b, n)
    print(f"  {'total':72s} {total / n:7.0f} B/grain -> 10^6 grains: {total / n * 1e6 / 2**30:.2f} GiB (limit 24 GB)")


def compile_times():
    """Wall of `demcouple run` on a tiny scene (bed settled beforehand) with a fresh NUMBA_CACHE_DIR (cold: every
    kernel compiled, as on a fresh clone) and again with the cache it filled (warm), in subprocesses. The
    printed times are whole runs (import, scene, 2 time units of a 20 d bed, outputs)."""
    root = HERE.parent
    exe = root / ".venv" / "bin" / "demcouple"
    cmd = [str(exe) if exe.exists() else "demcouple", "run", str(root / "examples" / "fluvial.toml"),
           "--set", "run.duration=2", "--set", "domain.length=20"]
    with tempfile.TemporaryDirectory() as tmp:
        fresh = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "numba_cache"))
        walls = {}
        # first settle the bed (user's cache), so that cold and warm differ only by the compile
        cpu = {}
        for label, env in (("settle", dict(os.environ)), ("cold", fresh), ("warm", fresh)):
            t0 = time.perf_counter()
            c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            done = subprocess.run(cmd + ["--out", str(Path(tmp) / label), "--set", f"run.bed_cache={tmp}/beds"],
                                  env=env, capture_output=True, text=True)
            walls[label] = time.perf_counter() - t0
            c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu[label] = c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime
            if done.returncode != 0:
                print(f"  {label} run failed: {done.stderr.strip().splitlines()[-1:]}")
                return
        print(f"  empty cache (a fresh clone's first run): {walls['cold']:.1f} s wall, {cpu['cold']:.1f} s CPU; "
              f"filled cache: {walls['warm']:.1f} s wall, {cpu['warm']:.1f} s CPU; compile = difference = "
              f"{cpu['cold'] - cpu['warm']:.1f} s CPU")
        print(f"compile_seconds_cold: {cpu['cold']:.1f}  compile_seconds_warm: {cpu['warm']:.1f}  (CPU s, whole run)")


# ------------------------------------------------------------------ threads (f)
SCALING_TILES = (1, 3, 10, 30, 100)  # copies of the settled 10^3 bed: 10^3 ... 10^5 grains


def _wall_per_step(ag: Agitated, threads: int, steps: int) -> float:
    _jit.use_threads(threads)
    t0 = time.perf_counter()
    ag.step(steps)
    return (time.perf_counter() - t0) / steps


def _build_phases(ag: Agitated, rounds: int) -> dict:
    """Wall seconds per neighbour build, by phase (the serial parts and the parallel kernels of
    NeighborList.build), the list rebuilt from the current positions ``rounds`` times."""
    from demcouple.dem import neighbors as nb

    nl, st = ag.system.neighbors, ag.system.state
    t = dict.fromkeys(["cell keys + argsort", "cell ranges", "sorted copies", "count + fill (parallel)",
                       "transfer (parallel)", "transpose", "per-pair arrays"], 0.0)
    clock = time.perf_counter
    for _ in range(rounds):
        c0 = clock()
        nb.compute_cell_keys(st.position, nl.cell_size, nl.nx, nl.ny, nl.length, nl.width, nl.keys)
        order = np.argsort(nl.keys, kind="stable")
        sorted_keys = nl.keys[order]
        c1 = clock()
        cell_of_sorted, ranges, n_ranges = nb.cell_neighbor_ranges(sorted_keys, nl.nx, nl.ny)
        c2 = clock()
        sp, sr, sf = st.position[order], st.radius[order], st.fixed[order]
        c3 = clock()
        row_count = np.zeros(st.n, dtype=np.int64)
        nb.count_pairs(order, sp, sr, sf, cell_of_sorted, ranges, n_ranges, nl.length, nl.width, nl.skin, row_count)
        row_start = np.zeros(st.n + 1, dtype=np.int64)
        np.cumsum(row_count, out=row_start[1:])
        pair_j = np.zeros(int(row_start[-1]), dtype=np.int64)
        nb.fill_pairs(order, sp, sr, sf, cell_of_sorted, ranges, n_ranges, nl.length, nl.width, nl.skin, row_start,
                      pair_j)
        c4 = clock()
        spring = np.zeros((pair_j.shape[0], 3))
        nb.transfer_history(nl.row_start, nl.pair_j, nl.spring, row_start, pair_j, spring)
        c5 = clock()
        col_start = np.zeros(st.n + 1, dtype=np.int64)
        col_pair = np.zeros(pair_j.shape[0], dtype=np.int64)
        nb.build_transpose(st.n, row_start, pair_j, col_start, col_pair)
        c6 = clock()
        for _k in range(3):
            np.zeros((pair_j.shape[0], 3))
        c7 = clock()
        for k, a, b in zip(t, (c0, c1, c2, c3, c4, c5, c6), (c1, c2, c3, c4, c5, c6, c7)):
            t[k] += b - a
    return {k: v / rounds for k, v in t.items()}


def threads_scaling(cache: Path, quick: bool) -> float | None:
    """Part (f): 1 vs 2 threads, WALL time per step, blocks interleaved on the same bed; returns the speed-up
    at 3x10^4 grains (None when not measured)."""
    import numba

    pool = numba.config.NUMBA_NUM_THREADS
    print(f"\n(f) threads: wall time per step, 1 and 2 threads interleaved in blocks on the same bed (best block); "
          f"numba pool {pool}, threading layer after first use below")
    if pool < 2:
        print("  numba's pool has 1 thread (NUMBA_NUM_THREADS / CPU affinity): nothing to compare")
        return None
    load0 = os.getloadavg()
    print(f"  load average at start: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} (1, 5, 15 min) on "
          f"{os.cpu_count()} cores")
    small = settled_bed(1000, 118.1, 0.0, cache)
    tiles = (1, 3, 10) if quick else SCALING_TILES
    repeats = 3 if quick else 5
    print(f"  {'N':>7s} {'N_mob':>7s} {'steps':>6s} {'1 thr ms/step':>14s} {'2 thr ms/step':>14s} {'speed-up':>9s} "
          f"{'2-thr p-st/s':>13s} {'1 thr best':>10s} {'2 thr best':>10s} {'x single':>9s}", flush=True)
    print(f"  {'':7s} {'':7s} {'':6s} {'(best block)':>14s} {'(best block)':>14s} {'':9s} {'':13s} "
          f"{'1 step, ms':>10s} {'1 step, ms':>10s}")
    rows = []
    ag_30k = None
    for times in tiles:
        bed = tile(*small, times) if times > 1 else small
        ag = Agitated(*bed)
        n, n_mob = ag.system.state.n, ag.system.state.n_mobile
        steps = int(np.clip(1.5e6 / n, 6, 1500)) if not quick else int(np.clip(3e5 / n, 4, 300))
        for threads in (1, 2):  # warm-up: compile (or load) both builds, settle the agitation a little
            _wall_per_step(ag, threads, max(2, steps // 3))
        best = {1: math.inf, 2: math.inf}
        for _ in range(repeats):
            for threads in (1, 2):
                best[threads] = min(best[threads], _wall_per_step(ag, threads, steps))
        # the best single step of many (interleaved): the moments both cores were free, i.e. an idle-machine
        # estimate of the step without a neighbour build
        single = {1: math.inf, 2: math.inf}
        for _ in range(int(np.clip(3e6 / n, 10, 300)) if not quick else 10):
            for threads in (1, 2):
                single[threads] = min(single[threads], _wall_per_step(ag, threads, 1))
        speedup = best[1] / best[2]
        rows.append((n, speedup, single[1] / single[2]))
        print(f"  {n:7d} {n_mob:7d} {steps:6d} {1e3 * best[1]:14.3f} {1e3 * best[2]:14.3f} {speedup:9.2f} "
              f"{n_mob / best[2]:13.3e} {1e3 * single[1]:10.3f} {1e3 * single[2]:10.3f} "
              f"{single[1] / single[2]:9.2f}", flush=True)
        if times == 30:
            ag_30k = ag
    print(f"  threading layer: {numba.threading_layer()}")
    crossover = next((n for n, x, _ in rows if x > 1.0), None)
    idle = next((n for n, _, x in rows if x > 1.0), None)
    print(f"  crossover (first N where 2 threads win, best block): "
          f"{crossover if crossover is not None else 'none in range'}; best single step: "
          f"{idle if idle is not None else 'none in range'}; numerics.threads = auto switches at "
          f"constants.THREADS_AUTO_MIN_GRAINS")
    if ag_30k is not None:
        print("  where the wall goes at 3x10^4 grains, per step (us), 1 and 2 threads:")
        n_prof = 10 if quick else 40
        split = {}
        for threads in (1, 2):
            _jit.use_threads(threads)
            split[threads] = profile(ag_30k, n_prof, clock=time.perf_counter, quiet=True)
        for k in split[1]:
            ratio = split[1][k] / max(split[2][k], 1e-12)
            print(f"    {k:16s} {1e6 * split[1][k]:9.1f} {1e6 * split[2][k]:9.1f}  x{ratio:5.2f}")
        tot = {t: sum(v.values()) for t, v in split.items()}
        print(f"    {'total':16s} {1e6 * tot[1]:9.1f} {1e6 * tot[2]:9.1f}  x{tot[1] / tot[2]:5.2f}")
        print("  one neighbour build at 3x10^4 grains by phase, wall us, 1 and 2 threads:")
        build = {}
        for threads in (1, 2):
            _jit.use_threads(threads)
            build[threads] = _build_phases(ag_30k, 3 if quick else 10)
        for k in build[1]:
            print(f"    {k:24s} {1e6 * build[1][k]:9.1f} {1e6 * build[2][k]:9.1f}")
        print(f"    {'total':24s} {1e6 * sum(build[1].values()):9.1f} {1e6 * sum(build[2].values()):9.1f}")
    _jit.use_threads(1)
    load1 = os.getloadavg()
    print(f"  load average at end: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    return next((x for n, x, _ in rows if n >= 30_000), None)


# ------------------------------------------------------------------ main
def row(name, r):
    print(f"{name:34s} {r['N']:8d} {r['steps']:6d} {r['steps_per_s']:9.1f} {r['pps']:11.3e} {r['pps_core']:11.3e} "
          f"{r['contacts_per_particle']:6.2f} {r['dt']:9.3e} {r['rebuild_every']:8.1f}", flush=True)


def header():
    print(f"{'case':34s} {'N_mob':>8s} {'steps':>6s} {'steps/s':>9s} {'p-steps/s':>11s} {'p-st/s/core':>11s} "
          f"{'Z_c':>6s} {'dt':>9s} {'rebuild':>8s}")


def main():
    args = ARGS
    cache = Path(args.cache)
    quick = args.quick
    if args.threads_scaling:
        x = threads_scaling(cache, quick)
        print(f"threads_speedup_30000: {x:.3g}" if x is not None else "threads_speedup_30000: n/a")
        return
    _jit.use_threads(args.threads)
    print(f"numba {numba.__version__}, kernels {'parallel' if threads_used() > 1 else 'serial'}, "
          f"threads used {threads_used()} (per core = rate / threads), machine cores {os.cpu_count()}")
    # --- compile time (tiny system, not in any timed part)
    t0 = time.perf_counter()
    p, r, f = make_bed(40, 20.0, 0.0, 0)
    Agitated(p, r, f, Box(20.0, 0.0, 100.0)).step(3)
    p, r, f = make_bed(60, 5.0, 5.0, 0)
    Agitated(p, r, f, Box(5.0, 5.0, 100.0)).step(3)
    print(f"numba compile/cache-load time (excluded from timings): {time.perf_counter() - t0:.2f} s", flush=True)

    n_q2d, l_q2d = (1000, 118.1) if quick else (10_000, 1181.0)
    n_3d, l_3d, w_3d = (1000, 20.0, 6.0) if quick else (10_000, 60.0, 20.0)
    n_warm, n_steps = (100, 300) if quick else (300, 2000)
    print("settling / loading beds ...", flush=True)
    bed_q2d = settled_bed(n_q2d, l_q2d, 0.0, cache)
    bed_3d = settled_bed(n_3d, l_3d, w_3d, cache)

    print("\n(a) sheared settled beds (Stokes drag towards U = 1.5 (z - z0) above z0 = top - 1, tau = 5)")
    header()
    ag = Agitated(*bed_q2d)
    r_q2d = ag.timed(n_warm, n_steps)
    row(f"quasi-2D {l_q2d:g} d", r_q2d)
    compare_with_issue2(bed_q2d, 10 if quick else 20, 50)
    r_3d = Agitated(*bed_3d).timed(n_warm, n_steps // 2)
    row(f"3D {l_3d:g} x {w_3d:g} d", r_3d)
    profile(ag, 200 if not quick else 50)

    if not args.skip_scaling:
        print("\n(b) cost growth, quasi-2D beds of length N/8.5 (10^3 settled, larger ones tiled from 10^4)")
        header()
        small = settled_bed(1000, 118.1, 0.0, cache)
        sizes = [(small, 1), (bed_q2d, 1)] if quick else [(small, 1), (bed_q2d, 1), (bed_q2d, 3), (bed_q2d, 10)]
        base = None
        rates = []
        for bed, times in sizes:
            b = tile(*bed, times) if times > 1 else bed
            n_mob = int(np.count_nonzero(b[2] == 0))
            steps = int(np.clip(2e7 / n_mob, 100, 4000)) if not quick else 200
            r = Agitated(*b).timed(min(200, steps // 4), steps)
            rates.append(r["pps"])
            base = base or r["pps"]
            row(f"N = {n_mob}", r)
        print(f"  p-steps/s relative to the smallest bed: {', '.join(f'{x / rates[0]:.2f}' for x in rates)}")

    print(f"\n(c) the LIGGGHTS bed ({args.liggghts_dir}) as a 3D periodic scene")
    pos, radius, fixed, box, vel = load_liggghts_bed(args.liggghts_dir)
    k_si = 1000.0
    k_int = k_si / (F_UNIT / D_SI)
    dt_int = 4e-6 / T_UNIT
    tau_int = (RHO_SI * math.pi / 6 * D_SI**3 / 2.7750735e-5) / T_UNIT  # m / c_d
    ag_l = Agitated(pos, radius, fixed, box, k_n=k_int, dt=dt_int, tau=tau_int, rate=150.0 * T_UNIT, z0=6.15,
                    velocity=vel, skin=0.1)
    print(f"  k_n = 1000 N/m = {k_int:.1f} rho g d^2, dt = 4e-6 s = {dt_int:.4e} sqrt(d/g), c = m/{tau_int:.3f}, "
          f"S = {150 * T_UNIT:.4f}, box {box.length:g} x {box.width:g} x {box.height:g} d")
    header()
    steps_l = 400 if quick else 4000
    r_l = ag_l.timed(500 if not quick else 100, steps_l)
    row("LIGGGHTS bed, demcouple", r_l)
    lig = None if args.no_liggghts else run_liggghts(steps_l, args.liggghts_dir)
    if lig is not None:
        print(f"  LIGGGHTS 3.8 serial, same run: {lig:.3e} particle-steps/s; demcouple / LIGGGHTS per core = "
              f"{r_l['pps_core'] / lig:.2f}")
    else:
        print("  LIGGGHTS not run (not on PATH or --no-liggghts)")

    print("\n(d) memory per grain (arrays held during a run; quasi-2D bed)")
    memory_table(ag)
    if not args.skip_compile:
        print("\n(e) Numba compile: a 2-time-unit fluvial run (20 d), empty then filled cache")
        compile_times()
    x = None if args.skip_threads_scaling else threads_scaling(cache, quick)
    _jit.use_threads(args.threads)
    print(f"threads_speedup_30000: {x:.3g}" if x is not None else "threads_speedup_30000: n/a")
    print(f"liggghts_same_bed_ratio: {r_l['pps_core'] / lig:.3g}" if lig is not None else
          "liggghts_same_bed_ratio: n/a (LIGGGHTS not run)")
    print(f"particle_steps_per_s_per_core: {r_q2d['pps_core']:.4g}")


if __name__ == "__main__":
    main()
