"""Neighbour list and contact kernels against the O(N^2) NumPy oracle (tests/oracles.py).

Random overlapping configurations, quasi-2D and 3D, polydisperse, with glued grains and grains far above the
rest (z ~ 500 d, which a dense cell grid would pay for). Tolerances: the oracle sums in another order and
computes n, sqrt, cross products with other operation orders, so forces agree to float64 round-off relative
to the largest force: atol = 1e-11 * max|F| (about 50 ulp).
"""
import copy
import math

import numpy as np
import pytest

from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.state import Box, ParticleState
from tests import oracles

K_N = 5000.0 * math.pi / 6.0
PARAMS = ContactParameters(K_N, 2.0 / 7.0 * K_N, 0.9, 0.5)
SKIN = 0.15


@pytest.fixture
def rng():
    return np.random.default_rng(20240607)


def random_config(rng, dims, n=240, n_high=6):
    """Random grains with many overlaps: a dense random slab plus a few grains near z = 500."""
    if dims == "3d":
        box = Box(12.0, 8.0, 1000.0)
        pos = rng.uniform([0, 0, 0.5], [box.length, box.width, 6.0], size=(n, 3))
    else:
        box = Box(60.0, 0.0, 1000.0)
        pos = rng.uniform([0, 0, 0.5], [box.length, 0, 5.0], size=(n, 3))
    # grains high above the bed, two of them touching each other
    pos[:n_high, 2] = 500.0 + rng.uniform(0.0, 3.0, n_high)
    pos[1] = pos[0] + [0.9, 0.0, 0.1]
    pos[:, 0] %= box.length
    radius = 0.5 * rng.uniform(0.8, 1.2, n)
    fixed = (rng.uniform(size=n) < 0.15).astype(np.uint8)
    fixed[:n_high] = 0
    # grains straddling the periodic boundary in x
    pos[n_high, 0] = box.length - 0.1
    pos[n_high + 1, 0] = 0.2
    pos[n_high + 1, 1:] = pos[n_high, 1:]
    vel = rng.normal(0.0, 1.0, (n, 3))
    omg = rng.normal(0.0, 2.0, (n, 3))
    if dims != "3d":
        pos[:, 1] = 0.0
        vel[:, 1] = 0.0
        omg[:, 0] = 0.0
        omg[:, 2] = 0.0
    vel[fixed != 0] = 0.0
    omg[fixed != 0] = 0.0
    return ParticleState.from_arrays(pos, radius, fixed, box, velocity=vel, omega=omg)


def listed_pairs(nl):
    return set(zip(nl.pair_i().tolist(), nl.pair_j.tolist()))


def spring_dict(nl):
    return {(a, b): nl.spring[p].copy() for p, (a, b) in enumerate(zip(nl.pair_i().tolist(), nl.pair_j.tolist()))}


def oracle_forces(system, springs, wall_spring):
    s, c = system.state, system.contacts
    args = (s.position, system.velocity_predicted, system.omega_predicted, s.radius, s.inv_mass, s.fixed)
    f, t, new_springs, overlaps = oracles.pair_forces(*args, s.box.length, s.box.width, system.dt, c.stiffness,
                                                      c.tangential_stiffness, c.zeta, c.friction, springs)
    fw, tw, new_wall = oracles.wall_forces(*args, system.dt, c.stiffness, c.tangential_stiffness, c.zeta,
                                           c.friction, wall_spring)
    return f + fw, t + tw, new_springs, new_wall, overlaps


@pytest.mark.parametrize("dims", ["quasi2d", "3d"])
def test_pair_list_is_exactly_the_brute_force_set(rng, dims):
    state = random_config(rng, dims)
    system = DEMSystem(state, PARAMS, 1e-3, np.zeros(3), SKIN)
    want = oracles.brute_force_pairs(state.position, state.radius, state.fixed, state.box.length,
                                     state.box.width, SKIN)
    got = listed_pairs(system.neighbors)
    assert len(got) == system.neighbors.n_pairs  # no duplicates
    assert got == want
    assert (0, 1) in got  # the pair at z ~ 500
    # rows sorted by partner index (the gather relies on it)
    nl = system.neighbors
    for i in range(state.n):
        row = nl.pair_j[nl.row_start[i]:nl.row_start[i + 1]]
        assert np.all(np.diff(row) > 0)


@pytest.mark.parametrize("dims", ["quasi2d", "3d"])
def test_forces_and_torques_equal_the_oracle(rng, dims):
    state = random_config(rng, dims)
    system = DEMSystem(state, PARAMS, 2e-3, np.zeros(3), SKIN)
    nl = system.neighbors
    # random tangential springs (some contacts stick, some slide) and random predicted velocities
    nl.spring[:] = rng.normal(0.0, 2e-3, nl.spring.shape)
    system.wall_spring[:] = rng.normal(0.0, 2e-3, system.wall_spring.shape)
    if dims != "3d":
        nl.spring[:, 1] = 0.0
        system.wall_spring[:, 1] = 0.0
    system.velocity_predicted[:] = state.velocity
    system.omega_predicted[:] = state.omega
    springs, wall_spring = spring_dict(nl), system.wall_spring.copy()
    system.compute_forces()
    f, t, new_springs, new_wall, overlaps = oracle_forces(system, springs, wall_spring)
    assert len(overlaps) > 50  # the test is only meaningful with many contacts
    scale_f = np.abs(f).max()
    scale_t = np.abs(t).max()
    np.testing.assert_allclose(state.force, f, rtol=0, atol=1e-11 * scale_f)
    np.testing.assert_allclose(state.torque, t, rtol=0, atol=1e-11 * scale_t)
    # updated springs of touching pairs, zero springs for the others
    got = spring_dict(nl)
    for key, xi in got.items():
        if key in new_springs:
            np.testing.assert_allclose(xi, new_springs[key], rtol=0, atol=1e-13)
        else:
            assert np.all(xi == 0.0)
    np.testing.assert_allclose(system.wall_spring, new_wall, rtol=0, atol=1e-13)
    # contact bookkeeping
    assert system.n_contacts() == len(overlaps) + int(np.count_nonzero(new_wall.any(axis=1)
                                                                       | (system.wall_overlap > 0)))
    assert system.max_overlap() == pytest.approx(max(max(overlaps.values()), system.wall_overlap.max()),
                                                 rel=1e-12)


@pytest.mark.parametrize("dims", ["quasi2d", "3d"])
def test_forces_equal_the_oracle_after_many_steps(rng, dims):
    """Springs built up by the dynamics, list rebuilt on the way (grains moved by more than skin/2)."""
    state = random_config(rng, dims, n=150)
    state.velocity *= 3.0
    system = DEMSystem(state, PARAMS, 2e-3, np.array([0.0, 0.0, -1.0]), SKIN)
    builds = system.neighbors.n_builds
    for _ in range(60):
        system.step()
    assert system.neighbors.n_builds > builds
    # every pair within the contact distance is listed (Verlet criterion)
    touching = oracles.brute_force_pairs(state.position, state.radius, state.fixed, state.box.length,
                                         state.box.width, 0.0)
    assert touching <= listed_pairs(system.neighbors)
    springs, wall_spring = spring_dict(system.neighbors), system.wall_spring.copy()
    assert sum(np.any(v != 0) for v in springs.values()) > 10
    system.compute_forces()
    f, t, _, _, _ = oracle_forces(system, springs, wall_spring)
    np.testing.assert_allclose(state.force, f, rtol=0, atol=1e-11 * np.abs(f).max())
    np.testing.assert_allclose(state.torque, t, rtol=0, atol=1e-11 * np.abs(t).max())


def test_rebuild_keeps_tangential_springs_of_persisting_pairs(rng):
    state = random_config(rng, "3d")
    system = DEMSystem(state, PARAMS, 1e-3, np.zeros(3), SKIN)
    nl = system.neighbors
    nl.spring[:] = rng.normal(0.0, 1e-3, nl.spring.shape)
    before = spring_dict(nl)
    # move grains a little (pairs appear and disappear from the list) and rebuild
    state.position[:] += rng.uniform(-0.2, 0.2, state.position.shape) * (state.fixed == 0)[:, None]
    state.position[:, 0] %= state.box.length
    state.position[:, 1] %= state.box.width
    nl.build(state)
    after = spring_dict(nl)
    persisting = set(before) & set(after)
    assert len(persisting) > 100 and len(set(after) - set(before)) > 5 and len(set(before) - set(after)) > 5
    for key in persisting:
        assert np.array_equal(after[key], before[key])
    for key in set(after) - set(before):
        assert np.all(after[key] == 0.0)


def test_summation_order_does_not_depend_on_rebuilds(rng):
    """Forces and trajectories bitwise identical whether or not the list is rebuilt at a given step."""
    state = random_config(rng, "3d", n=150)
    a = DEMSystem(state, PARAMS, 2e-3, np.array([0.0, 0.0, -1.0]), SKIN)
    b = copy.deepcopy(a)
    b.neighbors.needs_rebuild = lambda s: True  # rebuild every step
    for step in range(40):
        a.step()
        b.step()
        assert np.array_equal(a.state.force, b.state.force), step
        assert np.array_equal(a.state.torque, b.state.torque), step
    assert a.neighbors.n_builds < b.neighbors.n_builds
    assert np.array_equal(a.state.position, b.state.position)
    assert np.array_equal(a.state.velocity, b.state.velocity)
    assert np.array_equal(a.state.omega, b.state.omega)


def test_cell_keys_do_not_depend_on_domain_height(rng):
    """A grain at z = 1e5 d is found by its partner and costs no cell storage (sorted keys, no grid)."""
    pos = np.array([[3.0, 0.0, 1e5], [3.9, 0.0, 1e5 + 0.1], [3.0, 0.0, 0.5]])
    state = ParticleState.from_arrays(pos, np.full(3, 0.5), np.zeros(3), Box(20.0, 0.0, 2e5))
    system = DEMSystem(state, PARAMS, 1e-3, np.zeros(3), SKIN)
    assert listed_pairs(system.neighbors) == {(0, 1)}
    assert state.force[0, 0] < 0.0 and state.force[1, 0] == -state.force[0, 0]


@pytest.mark.parametrize("dims", ["quasi2d", "3d"])
def test_pair_list_on_the_smallest_periodic_cell_grid(rng, dims):
    """3 cells per periodic direction (the fewest the -1/0/+1 stencil allows): every stencil row wraps, so the
    merged x-ranges of the build (one key range per row, two where it wraps) are all exercised."""
    n = 120
    cell = 2 * 0.6 + SKIN  # 2 r_max + skin (radius below), the NeighborList's cell size
    box = Box(3 * cell + 0.05, 3 * cell + 0.05 if dims == "3d" else 0.0, 100.0)
    pos = rng.uniform([0, 0, 0.5], [box.length, box.width, 8.0], size=(n, 3))
    radius = 0.5 * rng.uniform(0.8, 1.2, n)
    state = ParticleState.from_arrays(pos, radius, np.zeros(n, np.uint8), box)
    system = DEMSystem(state, PARAMS, 1e-3, np.zeros(3), SKIN)
    nl = system.neighbors
    assert nl.nx == 3 and nl.ny == (3 if dims == "3d" else 1)
    want = oracles.brute_force_pairs(state.position, state.radius, state.fixed, box.length, box.width, SKIN)
    assert listed_pairs(nl) == want and nl.n_pairs == len(want)
