"""Periodic boundaries: a pair straddling x = L (and y = W in 3D) interacts exactly like the same pair inside.

Single evaluation: the same contact (velocities, spins, tangential spring) placed inside and across the
boundary. The only difference is the translation, which perturbs the branch vector by O(L eps) ~ 4e-15 d;
with overlaps ~1e-2 d the forces agree to ~1e-12 relative: tolerance 1e-11 * max|F|.
Whole collision (oblique, spinning, frictional, 800 steps): the positions of the two copies are rounded
differently at every drift (x + dt v at |x| ~ 20 vs ~ 8), so they separate by up to ~ n_steps L eps ~ 4e-12 d;
times k_n ~ 2.6e3 that is ~1e-8 in force against forces ~ 1e1: tolerance 1e-7 * max|F|.
"""
import math

import numpy as np
import pytest

from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.state import Box, ParticleState

K_N = 5000.0 * math.pi / 6.0
PARAMS = ContactParameters(K_N, 2.0 / 7.0 * K_N, 0.9, 0.5)


def pair_system(box, centre, dims):
    """Two grains approaching obliquely, with spin, centred on `centre` (wrapped into the box)."""
    offset = np.array([0.55, 0.2 if dims == "3d" else 0.0, 0.15])
    pos = np.array([centre - offset, centre + offset])
    pos[:, 0] %= box.length
    if box.width > 0:
        pos[:, 1] %= box.width
    vel = np.array([[0.8, 0.3, 0.1], [-0.7, -0.2, -0.1]])
    omg = np.array([[1.0, 3.0, -2.0], [0.5, -1.0, 2.0]])
    if dims != "3d":
        vel[:, 1] = 0.0
        omg[:, [0, 2]] = 0.0
    state = ParticleState.from_arrays(pos, [0.5, 0.45], [0, 0], box, velocity=vel, omega=omg)
    return DEMSystem(state, PARAMS, 1e-3, np.zeros(3), 0.1)


@pytest.mark.parametrize("dims,edge", [("quasi2d", "x"), ("3d", "x"), ("3d", "y"), ("3d", "xy")])
def test_pair_across_the_boundary_equals_interior_pair(dims, edge):
    box = Box(20.0, 10.0 if dims == "3d" else 0.0, 50.0)
    interior = pair_system(box, np.array([8.0, 4.0 if dims == "3d" else 0.0, 5.0]), dims)
    c = np.array([8.0, 4.0 if dims == "3d" else 0.0, 5.0])
    if "x" in edge:
        c[0] = box.length  # the pair straddles x = L = 0
    if "y" in edge:
        c[1] = box.width
    across = pair_system(box, c, dims)
    s0, s1 = interior.state, across.state
    shift = across.state.position[0] - interior.state.position[0]
    assert (s1.position[0, 0] > s1.position[1, 0]) == ("x" in edge)  # really split by the boundary
    touched = 0
    for _ in range(800):
        interior.step()
        across.step()
        scale = max(np.abs(s0.force).max(), 1e-300)
        np.testing.assert_allclose(s1.force, s0.force, rtol=0, atol=1e-7 * scale)
        np.testing.assert_allclose(s1.torque, s0.torque, rtol=0, atol=1e-7 * max(np.abs(s0.torque).max(), 1e-300))
        assert interior.n_contacts() == across.n_contacts()
        touched += interior.n_contacts()
    assert touched > 20  # a real contact took place
    np.testing.assert_allclose(s1.velocity, s0.velocity, rtol=0, atol=1e-10)
    np.testing.assert_allclose(s1.omega, s0.omega, rtol=0, atol=1e-10)
    # positions equal modulo the box
    d = s1.position - s0.position - shift
    d[:, 0] -= box.length * np.round(d[:, 0] / box.length)
    if box.width > 0:
        d[:, 1] -= box.width * np.round(d[:, 1] / box.width)
    np.testing.assert_allclose(d, 0.0, atol=1e-10)
    # wrapped into the box
    assert np.all((s1.position[:, 0] >= 0) & (s1.position[:, 0] < box.length))
    if box.width > 0:
        assert np.all((s1.position[:, 1] >= 0) & (s1.position[:, 1] < box.width))


def test_grain_crossing_the_boundary_keeps_its_contact_history():
    """A sliding grain pressed on a glued grain while crossing x = L keeps its tangential spring."""
    box = Box(10.0, 0.0, 20.0)
    z_eq = 1.5 - math.pi / 6.0 / K_N  # resting overlap m g / k_n
    pos = np.array([[box.length - 0.001, 0.0, 0.5], [box.length - 0.001, 0.0, z_eq]])
    state = ParticleState.from_arrays(pos, [0.5, 0.5], [1, 0], box, velocity=[[0, 0, 0], [0.05, 0, 0]])
    system = DEMSystem(state, PARAMS, 1e-3, np.array([0.0, 0.0, -1.0]), 0.1)
    springs = []
    for _ in range(200):
        system.step()
        springs.append(np.abs(system.neighbors.spring).max())
    assert state.position[1, 0] < 1.0  # crossed
    assert min(springs[50:]) > 0.0  # history never reset


@pytest.mark.parametrize("dims,edge", [("quasi2d", "x"), ("3d", "x"), ("3d", "y"), ("3d", "xy")])
def test_single_evaluation_across_the_boundary_equals_interior(dims, edge):
    rng = np.random.default_rng(7)
    box = Box(20.0, 10.0 if dims == "3d" else 0.0, 50.0)
    for trial in range(20):
        c_in = np.array([8.0, 4.0 if dims == "3d" else 0.0, 5.0])
        c_across = c_in.copy()
        if "x" in edge:
            c_across[0] = 0.0
        if "y" in edge:
            c_across[1] = 0.0
        u = rng.normal(size=3)
        if dims != "3d":
            u[1] = 0.0
        u *= (0.95 - 0.1 * rng.uniform()) / 2.0 / np.linalg.norm(u)  # centre distance 0.85-0.95
        vel = rng.normal(size=(2, 3))
        omg = rng.normal(size=(2, 3))
        spring = rng.normal(0.0, 1e-3, 3)
        if dims != "3d":
            vel[:, 1] = 0.0
            omg[:, [0, 2]] = 0.0
            spring[1] = 0.0
        forces = []
        for c in (c_in, c_across):
            pos = np.array([c - u, c + u])
            pos[:, 0] %= box.length
            if box.width > 0:
                pos[:, 1] %= box.width
            state = ParticleState.from_arrays(pos, [0.5, 0.5], [0, 0], box, velocity=vel, omega=omg)
            system = DEMSystem(state, PARAMS, 1e-3, np.zeros(3), 0.1)
            system.neighbors.spring[:] = spring
            system.compute_forces()
            assert system.n_contacts() == 1
            forces.append((state.force.copy(), state.torque.copy(), system.neighbors.spring.copy()))
        (f0, t0, x0), (f1, t1, x1) = forces
        np.testing.assert_allclose(f1, f0, rtol=0, atol=1e-11 * np.abs(f0).max())
        np.testing.assert_allclose(t1, t0, rtol=0, atol=1e-11 * np.abs(t0).max())
        np.testing.assert_allclose(x1, x0, rtol=0, atol=1e-15)


DRIFT_SPEED = 4.0  # [sqrt(g~ d)] common velocity of the drifting copy: 0.004 d per step, a rebuild every ~12 steps


@pytest.mark.parametrize("dims,edge", [("quasi2d", "x"), ("3d", "xy")])
def test_contact_history_across_the_boundary_through_rebuilds(dims, edge):
    """An oblique, spinning, frictional collision whose pair drifts across x = L (and y = W) while in contact,
    with the neighbour list rebuilt during the contact (the pair's grains straddle the boundary at a rebuild):
    the tangential spring is carried across the boundary and through every rebuild, so the forces equal
    those of the same collision in its rest frame, whose list is not rebuilt during the contact (Galilean
    invariance; the oracle).

    Tolerance as for the whole collision above (1e-7 max|F|): the drifting copy's positions are rounded at
    |x| up to L, those of the rest-frame copy near x = 8.
    """
    box = Box(20.0, 10.0 if dims == "3d" else 0.0, 50.0)
    drift = np.array([DRIFT_SPEED, 0.5 * DRIFT_SPEED if "y" in edge else 0.0, 0.0])
    rest_centre = np.array([8.0, 4.0 if dims == "3d" else 0.0, 5.0])
    rest = pair_system(box, rest_centre, dims)
    # the contact lasts steps 127-154 (measured): put the pair centre on the boundary at step 140
    crossing = np.array([box.length, box.width if "y" in edge else rest_centre[1], rest_centre[2]])
    moving = pair_system(box, crossing - drift * 140 * 1e-3, dims)
    moving.state.velocity[:] += drift
    moving.velocity_predicted[:] += drift
    s0, s1 = rest.state, moving.state
    rebuilds_in_contact_across = 0
    spring_steps = 0
    rest_builds_in_contact = set()
    for _ in range(250):
        builds = moving.neighbors.n_builds
        rest.step()
        moving.step()
        scale = max(np.abs(s0.force).max(), 1e-300)
        np.testing.assert_allclose(s1.force, s0.force, rtol=0, atol=1e-7 * scale)
        np.testing.assert_allclose(s1.torque, s0.torque, rtol=0, atol=1e-7 * max(np.abs(s0.torque).max(), 1e-300))
        assert rest.n_contacts() == moving.n_contacts()
        _, _, spring0 = rest.neighbors.contact_history()
        _, _, spring1 = moving.neighbors.contact_history()
        assert spring0.shape == spring1.shape
        if spring0.size:
            np.testing.assert_allclose(spring1, spring0, rtol=0, atol=1e-7 * np.abs(spring0).max())  # as F_t = k_t spring
        in_contact = moving.n_contacts() > 0
        straddles = abs(s1.position[0, 0] - s1.position[1, 0]) > 0.5 * box.length
        if "y" in edge:
            straddles = straddles or abs(s1.position[0, 1] - s1.position[1, 1]) > 0.5 * box.width
        if in_contact and spring0.size and np.abs(spring0).max() > 0.0:
            spring_steps += 1
            rest_builds_in_contact.add(rest.neighbors.n_builds)
            if straddles and moving.neighbors.n_builds > builds:
                rebuilds_in_contact_across += 1
    assert len(rest_builds_in_contact) == 1  # the oracle's list is not rebuilt during the contact
    assert spring_steps > 10  # a loaded tangential spring for a real contact
    assert rebuilds_in_contact_across >= 1  # rebuilt while the loaded contact straddled the boundary
    np.testing.assert_allclose(s1.velocity - drift, s0.velocity, rtol=0, atol=1e-10)
    np.testing.assert_allclose(s1.omega, s0.omega, rtol=0, atol=1e-10)
