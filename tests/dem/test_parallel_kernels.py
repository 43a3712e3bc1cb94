"""The serial and the parallel compilation of every ``jit_parallel`` kernel give the same bits (issue 12 item 3).

Each ``prange`` iteration writes only its own slot (and ``kick_drift``'s top-wall count is an integer sum), so
the thread count cannot change a result. Checked on whole trajectories: a poured, colliding bed (neighbour
rebuilds, history transfer, wall contacts, top-wall reflections, drag relaxation) stepped once with the serial
kernels and once with the parallel ones, then a short coupled run of the pipeline both ways. The parallel runs
use 2 threads where numba's pool has them (on a 1-core machine the parallel compilation runs on 1 thread: the
compiled code is still the parallel one).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from demcouple import _jit, api
from demcouple.coupling.fluid_forces import apply_drag
from demcouple.dem import contact_kernels, integrators, neighbors, walls
from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.state import Box, ParticleState

K_N = 5000.0 * math.pi / 6.0
PARAMS = ContactParameters(K_N, 2.0 / 7.0 * K_N, 0.7, 0.5)
KERNELS = [integrators.kick_drift, integrators.kick, contact_kernels.compute_pair_forces,
           contact_kernels.gather_pair_forces, walls.add_bottom_wall_forces, neighbors.count_pairs,
           neighbors.fill_pairs, neighbors.transfer_history, apply_drag]


@pytest.fixture
def threads(monkeypatch):
    """``threads(parallel)``: this thread's kernels run serially (False) or with the parallel compilation."""

    def choose(parallel: bool) -> None:
        _jit.use_threads(2 if parallel else 1)
        # a 1-thread pool: use_threads gave 1; run the parallel compilation anyway (on its one thread)
        monkeypatch.setattr(_jit._CHOICE, "threads", 2 if parallel else 1)

    yield choose
    _jit.use_threads(1)


def poured_bed(n=400, seed=5):
    """Grains dropped in a short, low quasi-2D box onto a sparse glued layer (grains reach the wall between its
    grains): collisions, rebuilds, wall contacts, top-wall hits."""
    rng = np.random.default_rng(seed)
    box = Box(30.0, 0.0, 12.0)
    glued = np.column_stack([3.0 * np.arange(10) + 0.5, np.zeros(10), rng.uniform(0.3, 0.5, 10)])
    mobile = np.column_stack([rng.uniform(0.0, box.length, n), np.zeros(n), rng.uniform(1.5, 11.0, n)])
    pos = np.vstack([glued, mobile])
    radius = 0.5 * rng.uniform(0.8, 1.2, len(pos))
    fixed = np.r_[np.ones(10), np.zeros(n)].astype(np.uint8)
    velocity = np.zeros_like(pos)
    velocity[10:] = rng.normal(0.0, 2.0, (n, 3))
    velocity[:, 1] = 0.0
    return ParticleState.from_arrays(pos, radius, fixed, box, velocity=velocity)


def step_bed(n_steps: int):
    """The poured bed after n_steps velocity-Verlet steps with a drag relaxation toward u = 0.3 z."""
    state = poured_bed()
    system = DEMSystem(state, PARAMS, 2e-3, np.array([0.0, 0.0, -1.0]), 0.2)
    fluid_force = np.zeros((state.n, 3))
    beta = np.zeros(state.n)
    for _ in range(n_steps):
        system.step_positions()
        system.step_velocities()
        u_at = 0.3 * state.position[:, 2]
        apply_drag(state.velocity, state.radius, state.inv_mass, state.fixed, u_at, 1 / 2.65, 0.03, 0.5, 24.0,
                   system.dt, fluid_force, beta)
    return system, fluid_force


def test_every_jit_parallel_kernel_has_both_compilations():
    for kernel in KERNELS:
        assert isinstance(kernel, _jit.ParallelKernel), kernel
        assert kernel.serial is not kernel.parallel


def test_serial_and_parallel_kernels_step_a_bed_to_the_same_bits(threads):
    threads(False)
    serial, ff_serial = step_bed(600)
    threads(True)
    parallel, ff_parallel = step_bed(600)
    assert serial.neighbors.n_builds > 3 and serial.top_wall_contacts > 0  # the bed did exercise every path
    assert serial.n_contacts() > 0 and np.any(serial.wall_overlap > 0.0)
    a, b = serial.state, parallel.state
    for name in ("position", "velocity", "omega", "force", "torque"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(ff_serial, ff_parallel)
    assert np.array_equal(serial.neighbors.pair_j, parallel.neighbors.pair_j)
    assert np.array_equal(serial.neighbors.spring, parallel.neighbors.spring)
    assert np.array_equal(serial.wall_spring, parallel.wall_spring)
    assert serial.top_wall_contacts == parallel.top_wall_contacts
    assert serial.neighbors.n_builds == parallel.neighbors.n_builds


def test_a_coupled_run_is_bit_identical_with_threads(make_scene, tmp_path, threads):
    scene = make_scene(run={"duration": 1.0})
    finals = []
    for parallel in (False, True):
        sim = api.prepare(scene, tmp_path / f"parallel_{parallel}")
        threads(parallel)  # after prepare, which chose serial for this small scene
        try:
            sim.run()
            s = sim.state
            finals.append([s.position.copy(), s.velocity.copy(), s.omega.copy(), sim.fluid_force.copy(),
                           sim.fluid_profile.u.copy()])
        finally:
            sim.close()
    for a, b in zip(*finals):
        assert np.array_equal(a, b)
