"""Energy conservation with e = 1, mu_c = 0 and second-order convergence of velocity Verlet.

Total energy = translational + rotational kinetic + 1/2 k_n delta^2 per grain contact and wall contact
(tests/oracles.elastic_energy). With no dashpot and no friction the contact force is conservative and the
scheme symplectic: energy fluctuates during contacts by O((omega dt)^2) of the contact energy but does not
drift, except at contact onsets and ends: the force has a kink at delta = 0, and each collision leaves an
energy error of random sign ~ (omega_0 dt)^3 of the pair's energy (measured for a binary collision over onset
phases: +-1.8e-4 at t_c/28, +-2.3e-5 at t_c/56, +-2.9e-6 at t_c/112, mean positive at ~1/10 of the spread).
At the automatic dt (t_c/20 of the smallest pair) a dense gas with ~50 collisions per time unit therefore
drifts by ~1e-3 per 10^4 steps and 6e-3 per 10^5 steps, above the issue's 1e-4. The energy tests use
dt = t_c/80 (smallest pair), where that error is 64 times smaller. "Drift" compares energies averaged over
the first and last windows, which removes the in-contact fluctuation.
"""
import math

import numpy as np
import pytest

from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.dem.timestep import auto_timestep, contact_time
from demcouple.state import Box, ParticleState
from tests import oracles

K_N = 5000.0 * math.pi / 6.0
ELASTIC = ContactParameters(K_N, 2.0 / 7.0 * K_N, 1.0, 0.0)


def dense_gas(seed=11, n=50, fraction=1.0 / 80.0):
    """50 polydisperse grains in a 6 x 6 x 6 periodic (x, y) box, bottom wall and reflective top, no gravity
    (solid fraction ~0.12: every grain collides every ~1 time unit)."""
    rng = np.random.default_rng(seed)
    box = Box(6.0, 6.0, 6.0)
    g = np.stack(np.meshgrid(np.arange(4), np.arange(4), np.arange(4), indexing="ij"), -1).reshape(-1, 3)
    pos = (g[rng.permutation(len(g))[:n]] + 0.5) * 1.5 + rng.uniform(-0.1, 0.1, (n, 3))
    radius = 0.5 * rng.uniform(0.8, 1.2, n)
    vel = rng.normal(0.0, 1.0, (n, 3))
    omg = rng.normal(0.0, 1.0, (n, 3))
    state = ParticleState.from_arrays(pos, radius, np.zeros(n), box, velocity=vel, omega=omg)
    dt = auto_timestep(K_N, 1.0, 0.2, fraction)
    return DEMSystem(state, ELASTIC, dt, np.zeros(3), 0.2)


def total_energy(system):
    s = system.state
    return s.kinetic_energy() + oracles.elastic_energy(s.position, s.radius, s.fixed, s.box.length, s.box.width,
                                                       K_N)


def energy_series(system, n_steps, every):
    e = []
    for k in range(n_steps):
        system.step()
        if k % every == 0:
            e.append(total_energy(system))
    return np.array(e)


def test_energy_conserved_1e4_steps():
    """10^4 steps (~3 time units, ~150 collisions). Tolerance 1e-4 on the window-averaged drift (the issue's
    bound for 10^5 steps, which the slow test checks): the onset error estimate above gives ~1e-5 here, and a
    wrong force sign, a missing half kick or any dissipative term gives drifts of order 1e-2 and more."""
    system = dense_gas()
    e0 = total_energy(system)
    e = energy_series(system, 10_000, 10)
    assert np.abs(e - e0).max() / e0 < 1e-3  # in-contact fluctuation: (omega dt)^2/8 ~ 1e-4 of a contact
    drift = abs(e[-100:].mean() - e[:100].mean()) / e0
    assert drift < 1e-4
    assert system.neighbors.n_builds > 3  # the list was rebuilt many times on the way


@pytest.mark.slow
def test_energy_conserved_1e5_steps():
    system = dense_gas()
    e0 = total_energy(system)
    e = energy_series(system, 100_000, 50)
    drift = abs(e[-100:].mean() - e[:100].mean()) / e0
    assert drift < 1e-4


E_COLL = 0.5


def collision_error(frac, e_coll=None):
    """Head-on collision of unequal grains (d = 1 and 0.8), dt = frac t_c, the contact starting half-way
    through a step (gap crossed in 10.5 steps). Onsets or ends within round-off of a step boundary are avoided on
    purpose: there the dashpot acts for a whole extra step, an O(dt) error (see test_collisions)."""
    m1, m2 = math.pi / 6.0, math.pi / 6.0 * 0.8**3
    t_c = contact_time(K_N, 1.0, m1 * m2 / (m1 + m2))
    dt = frac * t_c
    v1, v2 = 0.6, -0.4
    gap = 10.5 * dt * (v1 - v2)
    pos = [[10.0, 0.0, 5.0], [10.9 + gap, 0.0, 5.0]]
    state = ParticleState.from_arrays(pos, [0.5, 0.4], [0, 0], Box(40.0, 0.0, 20.0),
                                      velocity=[[v1, 0, 0], [v2, 0, 0]])
    system = DEMSystem(state, ContactParameters(K_N, 2.0 / 7.0 * K_N, E_COLL if e_coll is None else e_coll, 0.0), dt,
                       np.zeros(3), 0.1)
    for _ in range(int(1.5 / frac) + 15):
        system.step()
    want = oracles.head_on_velocities(m1, m2, v1, v2, E_COLL if e_coll is None else e_coll)
    return abs(state.velocity[0, 0] - want[0]) + abs(state.velocity[1, 0] - want[1])


def test_convergence_of_undamped_collision_outcome():
    """e = 1: final velocities vs the elastic closed form, dt = t_c/20 ... t_c/160. Observed order 4.0 (the
    O(dt^2) terms of the symmetric onset and release cancel when both fall mid-step); asserted >= 1.7."""
    fracs = np.array([1 / 20, 1 / 40, 1 / 80, 1 / 160])
    err = np.array([collision_error(f, 1.0) for f in fracs])
    order = np.diff(np.log(err)) / np.diff(np.log(fracs))
    assert np.all(order >= 1.7), (order, err)


def test_damped_collision_outcome_converges():
    """e = 0.5 (dashpot, predicted velocities): final velocities vs the closed form, dt = t_c/20 ... t_c/160.

    Known limitation (documented in issue 2's note): the release of a damped contact (overlap back to 0 while
    the dashpot pulls) costs an O(dt) impulse error that depends on where the release falls within a step, so
    the order falls from ~2.5 (coarse) to below 1 (fine): measured errors 1.0e-2, 1.8e-3, 9.4e-4, 7.2e-4.
    Asserted here: the error decreases with dt and is below 1e-3 from t_c/80 on (the 1 % restitution target of
    the drop test needs t_c/80 for e = 0.5 for the same reason)."""
    fracs = np.array([1 / 20, 1 / 40, 1 / 80, 1 / 160])
    err = np.array([collision_error(f) for f in fracs])
    assert np.all(np.diff(err) < 0.0), err
    assert np.all(err[2:] < 1e-3), err


def test_energy_drift_at_the_automatic_dt_is_bounded():
    """At dt = t_c/20 (smallest pair) the drift over 10^4 steps stays below 5e-3 (measured 1e-3, see top)."""
    system = dense_gas(fraction=1.0 / 20.0)
    e0 = total_energy(system)
    e = energy_series(system, 10_000, 10)
    assert abs(e[-100:].mean() - e[:100].mean()) / e0 < 5e-3
