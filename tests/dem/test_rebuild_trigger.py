"""The opt-in Verlet-list rebuild test (issue 12 item 4, NeighborList.two_largest_trigger): rebuild when the two
largest displacements add up to more than the skin (neighbors.two_largest_displacements), against a NumPy oracle
and the brute-force contact set.

A pair farther apart than r_i + r_j + skin at the build cannot touch while d_1 + d_2 <= skin; one fast grain
(saltation) then uses the whole skin before a rebuild instead of half of it. Forces do not depend on which
non-touching pairs are listed (tests/dem/test_neighbors.py, test_summation_order_does_not_depend_on_rebuilds),
so the trajectories must be the same bits as with the older skin/2 test, with fewer builds.
"""
import copy
import math

import numpy as np
import pytest

from demcouple.dem.neighbors import two_largest_displacements
from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.state import Box, ParticleState
from tests import oracles

K_N = 5000.0 * math.pi / 6.0
PARAMS = ContactParameters(K_N, 2.0 / 7.0 * K_N, 0.9, 0.5)
SKIN = 0.3


def listed_pairs(nl):
    return set(zip(nl.pair_i().tolist(), nl.pair_j.tolist()))


@pytest.mark.parametrize("width", [0.0, 6.0])
def test_two_largest_displacements_equal_a_sort_of_the_minimum_image_displacements(width):
    rng = np.random.default_rng(7)
    length = 10.0
    reference = rng.uniform([0, 0, 0], [length, width, 5.0], size=(300, 3))
    position = reference + rng.normal(0.0, 0.3, reference.shape)
    position[5] = reference[5] + [length - 0.1, 0.0, 0.0]  # wrapped: a displacement of 0.1, not L - 0.1
    position[:, 0] %= length
    if width > 0:
        position[:, 1] %= width
    else:
        position[:, 1] = reference[:, 1] = 0.0
    d = oracles.minimum_image(position - reference, length, width)
    want = np.sort(np.sqrt(np.einsum("pk,pk->p", d, d)))[::-1]
    first, second = two_largest_displacements(position, reference, length, width)
    assert math.isclose(first, want[0], rel_tol=1e-15) and math.isclose(second, want[1], rel_tol=1e-15)


def test_no_contact_is_missed_by_two_grains_closing_head_on():
    """The worst case of the bound: two grains moving straight at each other, each by d per step, just
    outside the listed distance r_i + r_j + skin at the build: they must be listed by the step they touch."""
    box = Box(50.0, 0.0, 100.0)
    gap = 2 * 0.5 + SKIN + 1e-9
    pos = np.array([[20.0, 0.0, 10.0], [20.0 + gap, 0.0, 10.0]])
    speed = 3.0
    state = ParticleState.from_arrays(pos, np.full(2, 0.5), np.zeros(2, np.uint8), box,
                                      velocity=np.array([[speed, 0.0, 0.0], [-speed, 0.0, 0.0]]))
    system = DEMSystem(state, PARAMS, 1e-3, np.zeros(3), SKIN)
    system.neighbors.two_largest_trigger = True
    assert system.neighbors.n_pairs == 0
    touched = 0
    for _ in range(200):
        system.step()
        touching = oracles.brute_force_pairs(state.position, state.radius, state.fixed, box.length, box.width, 0.0)
        assert touching <= listed_pairs(system.neighbors)
        touched += bool(touching)
    assert touched > 10 and state.velocity[0, 0] < 0.0  # they collided and bounced back


def saltation_bed(rng, n_bed=160, n_fast=2):
    """A random dense slab at rest plus a few fast grains in free flight, one diving into the bed."""
    box = Box(40.0, 0.0, 400.0)
    pos = rng.uniform([0, 0, 0.5], [box.length, 0, 4.0], size=(n_bed + n_fast, 3))
    pos[n_bed:, 2] = 9.0 + 3.0 * np.arange(n_fast)
    radius = 0.5 * rng.uniform(0.8, 1.2, n_bed + n_fast)
    fixed = np.zeros(n_bed + n_fast, np.uint8)
    fixed[:20] = 1
    vel = rng.normal(0.0, 0.05, (n_bed + n_fast, 3))
    vel[n_bed:] = [12.0, 0.0, -4.0]  # diving into the bed: contacts while it moves fast
    vel[:, 1] = 0.0
    vel[fixed != 0] = 0.0
    return ParticleState.from_arrays(pos, radius, fixed, box, velocity=vel)


def test_fast_grains_rebuild_less_and_give_the_same_bits_as_the_half_skin_test():
    state = saltation_bed(np.random.default_rng(11))
    old = DEMSystem(state, PARAMS, 1e-3, np.array([0.0, 0.0, -1.0]), SKIN)
    new = copy.deepcopy(old)
    new.neighbors.two_largest_trigger = True
    builds_new, builds_old = new.neighbors.n_builds, old.neighbors.n_builds
    contacts_of_fast = 0
    for step in range(600):
        new.step()
        old.step()
        for name in ("position", "velocity", "omega", "force", "torque"):
            assert np.array_equal(getattr(new.state, name), getattr(old.state, name)), (step, name)
        if step % 20 == 0:
            s = new.state
            touching = oracles.brute_force_pairs(s.position, s.radius, s.fixed, s.box.length, s.box.width, 0.0)
            assert touching <= listed_pairs(new.neighbors)
            contacts_of_fast += sum(1 for i, j in touching if j >= s.n - 2)
    assert np.array_equal(new.wall_spring, old.wall_spring)
    assert contacts_of_fast > 0  # the fast grains did hit the bed
    rebuilds_new = new.neighbors.n_builds - builds_new
    rebuilds_old = old.neighbors.n_builds - builds_old
    assert 0 < rebuilds_new < rebuilds_old
