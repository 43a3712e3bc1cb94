"""Time-step helpers: damping ratio, contact time, and the stability limit of the actual integrator."""
import math

import numpy as np
import pytest

from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.contact_time import (auto_timestep, contact_time, damping_ratio, stability_limit,
                                    tangential_stability_limit)
from demcouple.state import Box, ParticleState

K_N = 5000.0 * math.pi / 6.0
MASS = math.pi / 6.0


@pytest.mark.parametrize("e", [0.05, 0.3, 0.5, 0.9, 0.99, 0.999999])
def test_damping_ratio_inverts_restitution(e):
    z = damping_ratio(e)
    assert 0.0 < z < 1.0
    assert math.exp(-math.pi * z / math.sqrt(1.0 - z * z)) == pytest.approx(e, rel=1e-12)


def test_damping_ratio_of_elastic_contact_is_zero():
    assert damping_ratio(1.0) == 0.0


def test_contact_time_and_auto_timestep():
    assert contact_time(K_N, 1.0, MASS) == pytest.approx(math.pi * math.sqrt(MASS / K_N), rel=1e-14)
    dt = auto_timestep(K_N, 0.9, 0.2, 1.0 / 20.0)
    m_small = 0.5 * MASS * 0.8**3
    assert dt == pytest.approx(contact_time(K_N, 0.9, m_small) / 20.0, rel=1e-14)
    assert dt < stability_limit(K_N, 0.9, m_small) / 10.0


def oscillator_amplitude(e, dt_factor, n_periods=60):
    """A grain resting on a glued grain (reduced mass m), gravity on, kicked by 1e-4 d of overlap; returns the
    largest |overlap - rest overlap| over the last period relative to the kick (grows when unstable)."""
    dt = dt_factor * stability_limit(K_N, e, MASS)
    rest = MASS / K_N
    pos = [[2.0, 0.0, 0.5], [2.0, 0.0, 1.5 - rest - 1e-4]]
    state = ParticleState.from_arrays(pos, [0.5, 0.5], [1, 0], Box(10.0, 0.0, 1e6))
    system = DEMSystem(state, ContactParameters(K_N, 2.0 / 7.0 * K_N, e, 0.5), dt, np.array([0.0, 0.0, -1.0]),
                       0.1)
    period = 2.0 * math.pi * math.sqrt(MASS / K_N)
    n = int(n_periods * period / dt)
    dev = []
    for _ in range(n):
        system.step()
        dev.append(abs(1.5 - state.position[1, 2] - rest))  # overlap - rest (negative when airborne)
        if not np.isfinite(state.position[1, 2]) or state.position[1, 2] > 1e3:
            return np.inf
    return max(dev[-int(period / dt) - 2:]) / 1e-4


@pytest.mark.parametrize("e", [1.0, 0.9, 0.5])
def test_stability_limit_separates_stable_from_unstable(e):
    """dt = 0.98 x the limit stays bounded, 1.2 x blows up (a stiff contact oscillator).

    The contacts use the predicted velocity v + dt a(t), whose amplification polynomial
    lambda^3 - (2 - h^2 - 3 h zeta) lambda^2 + (1 - 4 h zeta) lambda - h zeta (h = omega_0 dt) crosses
    lambda = -1 at h = 2 (sqrt(1 + 4 zeta^2) - 2 zeta): 1.871 for e = 0.9, 1.316 for e = 0.5.
    """
    # just above the bound the growth per period is small (|lambda| - 1 ~ h - h_c), so the unstable side is
    # probed at 1.2 x within 60 periods; the exact position of the bound is the amplification-matrix test's job
    assert oscillator_amplitude(e, 0.98) < 1.5
    assert oscillator_amplitude(e, 1.2) > 10.0


@pytest.mark.parametrize("e", [0.9, 0.5, 0.1])
def test_stability_limit_matches_the_amplification_matrix(e):
    """The integrator's 1-D amplification matrix (x, v, a) -> next, written from integrators.py."""
    z = damping_ratio(e)

    def spectral_radius(h):
        m = np.zeros((3, 3))
        for k in range(3):
            x, v, a = np.eye(3)[k]
            v_half = v + 0.5 * h * a
            x1 = x + h * v_half
            v_pred = v_half + 0.5 * h * a
            a1 = -x1 - 2.0 * z * v_pred
            m[:, k] = [x1, v_half + 0.5 * h * a1, a1]
        return np.abs(np.linalg.eigvals(m)).max()

    h = stability_limit(1.0, e, 1.0)
    assert spectral_radius(0.99 * h) <= 1.0 + 1e-12
    assert spectral_radius(1.01 * h) > 1.0


def tangential_amplification_radius(h, z):
    """Spectral radius of one step of the tangential spring of a sticking contact, written from integrators.py
    and contact_laws.tangential_force: v_half = v + h/2 a, v_pred = v_half + h/2 a, xi += h v_pred,
    a = -xi - 2 zeta_t v_pred, v = v_half + h/2 a (time in 1/omega_t, xi in its own unit)."""
    m = np.zeros((3, 3))
    for k in range(3):
        xi, v, a = np.eye(3)[k]
        v_half = v + 0.5 * h * a
        v_pred = v_half + 0.5 * h * a
        xi1 = xi + h * v_pred
        a1 = -xi1 - 2.0 * z * v_pred
        m[:, k] = [xi1, v_half + 0.5 * h * a1, a1]
    return np.abs(np.linalg.eigvals(m)).max()


@pytest.mark.parametrize("e", [1.0, 0.9, 0.5, 0.1])
@pytest.mark.parametrize("added_mass_ratio", [0.0, 0.5 / 2.65])
def test_tangential_stability_limit_matches_the_amplification_matrix(e, added_mass_ratio):
    """h_t = omega_t dt_t with omega_t^2 = k_t (1/(1 + c) + 5/2)/m_ij, zeta_t = zeta sqrt(1 + 5 (1 + c)/2)."""
    k_t, m_ij = 2.0, 0.3
    omega_t = math.sqrt(k_t * (1.0 / (1.0 + added_mass_ratio) + 2.5) / m_ij)
    z_t = damping_ratio(e) * math.sqrt(1.0 + 2.5 * (1.0 + added_mass_ratio))
    h = omega_t * tangential_stability_limit(k_t, e, m_ij, added_mass_ratio)
    assert tangential_amplification_radius(0.99 * h, z_t) <= 1.0 + 1e-12
    assert tangential_amplification_radius(1.01 * h, z_t) > 1.0


def test_tangential_limit_is_below_the_normal_one_for_the_default_spring():
    """k_t/k_n = 2/7: omega_t = omega_0, and the spring's update xi += dt v_pred is less stable (h = sqrt(2)
    undamped) than the overlap's, which follows the positions (h = 2)."""
    assert tangential_stability_limit(2.0 / 7.0 * K_N, 1.0, MASS) == pytest.approx(
        math.sqrt(2.0) / 2.0 * stability_limit(K_N, 1.0, MASS), rel=1e-12)
    for e in (0.9, 0.5):
        assert tangential_stability_limit(2.0 / 7.0 * K_N, e, MASS) < stability_limit(K_N, e, MASS)


def tangential_oscillator_amplitude(e, k_t, dt_factor, n_periods=60):
    """A grain resting on the bottom wall (reduced mass m, the same contact laws, Coulomb cap far away), kicked
    sideways by 1e-4 sqrt(g~ d): the largest |tangential spring| over the last period relative to the first
    (grows when unstable). Rolling on the flat wall is neutral, so only the sticking mode moves the spring;
    gravity holds the normal force, whose spring is stable at these dt."""
    dt = dt_factor * tangential_stability_limit(k_t, e, MASS)
    state = ParticleState.from_arrays([[2.0, 0.0, 0.5 - MASS / K_N]], [0.5], [0], Box(10.0, 0.0, 1e6),
                                      velocity=np.array([[1e-4, 0.0, 0.0]]))
    system = DEMSystem(state, ContactParameters(K_N, k_t, e, 1e3), dt, np.array([0.0, 0.0, -1.0]), 0.1)
    assert dt < stability_limit(K_N, e, MASS)  # the normal spring is stable
    period = 2.0 * math.pi / math.sqrt(k_t * 3.5 / MASS)
    per = int(period / dt) + 2
    spring = []
    for _ in range(int(n_periods * period / dt)):
        system.step()
        spring.append(float(np.abs(system.wall_spring[0]).max()))
        if not np.all(np.isfinite(state.position)):
            return np.inf
    return max(spring[-per:]) / max(spring[:per])


@pytest.mark.parametrize("e", [1.0, 0.9, 0.5])
@pytest.mark.parametrize("ratio", [2.0 / 7.0, 1.0])
def test_tangential_stability_limit_separates_stable_from_unstable(e, ratio):
    """Issue 10 item 4: the explicit dt was checked against the normal mode only; the tangential spring of a
    sticking contact is bounded at 0.98 x its limit and blows up at 1.2 x (each below the normal limit)."""
    assert tangential_oscillator_amplitude(e, ratio * K_N, 0.98) < 1.5
    assert tangential_oscillator_amplitude(e, ratio * K_N, 1.2) > 10.0
