"""Fluid forces on single grains, through the kernels the simulation calls each step (Simulation.run):
DEMSystem.step_positions / step_velocities, then coupling.fluid_forces.apply_drag.

Units: d = rho_p = g~ = 1, rho_f = 1/s, nu = sqrt(s)/Ga. A settling velocity in sqrt(g~ d) is V sqrt(s), with
V = v_s/sqrt(s g~ d) the closed form of drag_laws.terminal_velocity.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from demcouple.scene import scene_from_dict
from demcouple.coupling.drag_laws import drag_beta, terminal_velocity
from demcouple.coupling.fluid_forces import apply_drag
from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.state import Box, ParticleState

GA_VALUES = (0.1, 1.0, 10.0, 100.0, 1e3, 1e4)
S_VALUES = (1.1, 2.65, 100.0, 2000.0)
TERMINAL_RTOL = 5e-3  # issue 3: "within 0.5 %"
HEIGHT = 1e6  # [d] the grain falls far from both walls (the bottom wall is at z = 0)


def single_grain_scene(s, Ga, Theta=0.0):
    return scene_from_dict({"physics": {"s": s, "Ga": Ga, "Theta": Theta, "polydispersity": 0.2},
                            "domain": {"dims": "quasi2d", "length": 10.0, "bed_layers": 2.0, "height": 50.0}})


class Grain:
    """One mobile grain of diameter d = 1 in a box far from every wall, advanced like Simulation.run does."""

    def __init__(self, scene, gravity, z0=HEIGHT / 2, v0=(0.0, 0.0, 0.0)):
        ph, nm = scene.physics, scene.numerics
        self.scene = scene
        self.state = ParticleState.from_arrays(np.array([[5.0, 0.0, z0]]), np.array([0.5]), np.zeros(1),
                                               Box(10.0, 0.0, HEIGHT), velocity=np.array([v0], float),
                                               added_mass_ratio=ph.added_mass_ratio)
        contacts = ContactParameters(scene.stiffness, scene.stiffness * nm.tangential_stiffness_ratio,
                                     ph.restitution, ph.friction)
        self.dt = scene.dt  # the automatic dt (numerics.dt = "auto")
        self.dem = DEMSystem(self.state, contacts, self.dt, np.asarray(gravity, float), nm.skin)
        self.fluid_force = np.zeros((1, 3))
        self.beta = np.zeros(1)

    def advance(self, n_steps, u=0.0, record=False):
        s, ph = self.state, self.scene.physics
        u_at = np.array([u])
        out = np.empty((n_steps, 3)) if record else None
        for k in range(n_steps):
            self.dem.step_positions()
            self.dem.step_velocities()
            apply_drag(s.velocity, s.radius, s.inv_mass, s.fixed, u_at, ph.rho_f, ph.nu, ph.drag_c_inf,
                       ph.drag_re_c, self.dt, self.fluid_force, self.beta)
            if record:
                out[k] = s.velocity[0]
        return out


def settling_steps(s, Ga, dt):
    """Steps to settle from rest to well within 0.5 %: 10 relaxation times t_r = v_s (m_eff/m)/g~ (the Stokes
    response time; the quadratic regime relaxes twice as fast), and at least 200 steps."""
    v_s = terminal_velocity(Ga, 0.5, 24.0) * math.sqrt(s)
    m_ratio = 1.0 + (0.5 / s if s < 100 else 0.0)
    return max(200, int(math.ceil(10.0 * v_s * m_ratio / dt)))


def _cases(slow_cost):
    out = []
    for s in S_VALUES:
        for Ga in GA_VALUES:
            scene = single_grain_scene(s, Ga)
            n = settling_steps(s, Ga, scene.dt)
            marks = [pytest.mark.slow] if n > slow_cost else []
            out.append(pytest.param(s, Ga, id=f"s{s:g}-Ga{Ga:g}", marks=marks))
    return out


@pytest.mark.physics
@pytest.mark.parametrize("s, Ga", _cases(slow_cost=60_000))
def test_terminal_velocity(s, Ga):
    scene = single_grain_scene(s, Ga)
    grain = Grain(scene, gravity=(0.0, 0.0, -1.0))
    n = settling_steps(s, Ga, grain.dt)
    grain.advance(n)
    v_expected = -terminal_velocity(Ga, scene.physics.drag_c_inf, scene.physics.drag_re_c) * math.sqrt(s)
    v = grain.state.velocity[0]
    assert np.all(np.isfinite(v))
    assert abs(v[2] - v_expected) <= TERMINAL_RTOL * abs(v_expected), (v[2], v_expected)
    assert v[0] == 0.0 and v[1] == 0.0
    # the recorded fluid force balances the submerged weight m g~ at the terminal velocity
    m = grain.state.mass[0]
    assert abs(grain.fluid_force[0, 2] - m) <= TERMINAL_RTOL * m


def test_added_mass_is_in_the_inertial_mass():
    """s = 2.65: added mass on ("auto"), inverse inertial mass 1/(m (1 + C_a/s)); s = 2000: off."""
    on, off = single_grain_scene(2.65, 50.0), single_grain_scene(2000.0, 50.0)
    g_on, g_off = Grain(on, (0, 0, -1)), Grain(off, (0, 0, -1))
    m = g_on.state.mass[0]
    assert on.physics.added_mass_enabled and not off.physics.added_mass_enabled
    assert g_on.state.inv_mass[0] == pytest.approx(1.0 / (m * (1.0 + 0.5 / 2.65)), rel=1e-14)
    assert g_off.state.inv_mass[0] == pytest.approx(1.0 / m, rel=1e-14)
    # one step from rest under gravity: the grain accelerates at g~ m/m_eff
    g_on.advance(1)
    assert g_on.state.velocity[0, 2] == pytest.approx(-g_on.dt / (1.0 + 0.5 / 2.65), rel=1e-3)


def ode_relaxation(scene, u, t_eval):
    from scipy.integrate import solve_ivp

    ph = scene.physics
    m_eff = (math.pi / 6.0) * (1.0 + ph.added_mass_ratio)

    def rhs(t, y):
        w = u - y[0]
        return [drag_beta(abs(w), 1.0, ph.rho_f, ph.nu, ph.drag_c_inf, ph.drag_re_c) * w / m_eff]

    sol = solve_ivp(rhs, (0.0, t_eval[-1]), [0.0], t_eval=t_eval, rtol=1e-10, atol=1e-12 * u, method="LSODA")
    assert sol.success
    return sol.y[0]


@pytest.mark.physics
@pytest.mark.parametrize("s, Ga, u", [(2.65, 50.0, 3.0), (2000.0, 5.0, 20.0), (100.0, 500.0, 10.0),
                                      (1.1, 0.5, 1.0)])
def test_relaxation_in_uniform_flow_matches_ode(s, Ga, u):
    """A grain at rest in uniform flow u (no gravity) relaxes as m_eff dv/dt = beta(|u - v|)(u - v).

    The kernel is backward Euler with beta lagged one step. For linear drag its global error is
    max_n |e^{-n c} - (1 + c)^{-n}| <= c/(2e) of u (c = dt/t_p), and the lagged beta adds a term of the same
    order, so the tolerance is 0.5 dt/t_p of u with t_p = m_eff/beta(u) the shortest response time
    (at the start). When dt >> t_p (the last case, c ~ 10^3) the scheme must still be monotone and reach u.
    """
    scene = single_grain_scene(s, Ga, Theta=0.0)
    grain = Grain(scene, gravity=(0.0, 0.0, 0.0))
    ph = scene.physics
    m_eff = (math.pi / 6.0) * (1.0 + ph.added_mass_ratio)
    t_p = m_eff / drag_beta(u, 1.0, ph.rho_f, ph.nu, ph.drag_c_inf, ph.drag_re_c)
    n = int(min(200_000, max(200, math.ceil(8.0 * t_p / grain.dt))))
    v = grain.advance(n, u=u, record=True)[:, 0]
    t = grain.dt * np.arange(1, n + 1)
    c = grain.dt / t_p
    assert np.all(np.diff(v) >= 0.0) and np.all(v <= u * (1 + 1e-12)), "relaxation must be monotone, no overshoot"
    if c < 0.2:
        v_ode = ode_relaxation(scene, u, t)
        err = np.max(np.abs(v - v_ode)) / u
        assert err <= 0.5 * c, (err, c)
        assert err >= 1e-3 * c  # sanity: the comparison is not vacuous (a first-order error is there)
    else:
        assert v[-1] == pytest.approx(u, rel=1e-6)
    # the recorded drag is the momentum the grain received: m_eff dv/dt = beta (u - v_new)
    dv = np.diff(np.concatenate([[0.0], v]))
    np.testing.assert_allclose(m_eff * dv[-1] / grain.dt, grain.fluid_force[0, 0], rtol=1e-9, atol=1e-15)


def test_apply_drag_records_drag_on_glued_grains_without_moving_them():
    vel = np.zeros((2, 3))
    ff, beta = np.zeros((2, 3)), np.zeros(2)
    inv_m = np.array([0.0, 6.0 / math.pi])
    apply_drag(vel, np.array([0.5, 0.5]), inv_m, np.array([1, 0], np.uint8), np.array([2.0, 2.0]), 1 / 2.65,
               math.sqrt(2.65) / 50, 0.5, 24.0, 1e-3, ff, beta)
    assert np.all(vel[0] == 0.0) and vel[1, 0] > 0.0
    assert ff[0, 0] == pytest.approx(beta[0] * 2.0, rel=1e-14)
    assert ff[1, 0] == pytest.approx(beta[1] * (2.0 - vel[1, 0]), rel=1e-14)
