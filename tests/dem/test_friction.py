"""Tangential law on a flat wall and on a rough incline of glued grains (mu_c = 0.5, e = 0.9).

Closed forms for a sphere (I = 2/5 m r^2) on a plane tilted by alpha, gravity (sin a, 0, -cos a):
rolling without slip while tan a < (7/2) mu_c, acceleration (5/7) g sin a; sliding above, acceleration
g (sin a - mu_c cos a) and slip velocity growing at g (sin a - (7/2) mu_c cos a).
Launched sliding (v0, omega = 0) on a level wall: decelerates at mu_c g, rolls from t = 2 v0/(7 mu_c g) at
(5/7) v0. Tolerance 1 %: accelerations are fitted after the tangential spring's transient (it rings at
omega_0 ~ 70 and decays at zeta omega_0 ~ 2.4 per unit time, so its velocity ripple is < 1e-3 after t = 1).
"""
import math

import numpy as np
import pytest

from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.dem.timestep import auto_timestep
from demcouple.state import Box, ParticleState

K_N = 5000.0 * math.pi / 6.0
MU = 0.5
PARAMS = ContactParameters(K_N, 2.0 / 7.0 * K_N, 0.9, MU)
DT = auto_timestep(K_N, 0.9, 0.2, 1.0 / 20.0)
MASS = math.pi / 6.0


def on_wall(alpha_deg, velocity=(0.0, 0.0, 0.0)):
    a = math.radians(alpha_deg)
    z = 0.5 - MASS * math.cos(a) / K_N  # resting overlap
    state = ParticleState.from_arrays([[5.0, 0.0, z]], [0.5], [0], Box(1000.0, 0.0, 20.0), velocity=[velocity])
    return DEMSystem(state, PARAMS, DT, np.array([math.sin(a), 0.0, -math.cos(a)]), 0.1)


def slip(state):
    return state.velocity[0, 0] - 0.5 * state.omega[0, 1]  # contact-point velocity on the wall


def trace(system, t_end):
    t, v, s = [], [], []
    for k in range(int(t_end / DT)):
        system.step()
        t.append((k + 1) * DT)
        v.append(system.state.velocity[0, 0])
        s.append(slip(system.state))
    return np.array(t), np.array(v), np.array(s)


@pytest.mark.parametrize("alpha_deg", [20.0, 45.0, 55.0])  # tan a = 0.36, 1.0, 1.43 < 1.75
def test_rolls_without_slipping_below_the_limit(alpha_deg):
    a = math.radians(alpha_deg)
    t, v, s = trace(on_wall(alpha_deg), 3.0)
    late = t > 1.0
    accel = np.polyfit(t[late], v[late], 1)[0]
    assert accel == pytest.approx(5.0 / 7.0 * math.sin(a), rel=0.01)
    assert np.abs(s[late]).max() < 1e-3 * v[-1]  # no slip (a ring-down residue only)


@pytest.mark.parametrize("alpha_deg", [62.0, 70.0])  # tan a = 1.88, 2.75 > 1.75
def test_slides_above_the_limit(alpha_deg):
    a = math.radians(alpha_deg)
    t, v, s = trace(on_wall(alpha_deg), 3.0)
    late = t > 1.0
    accel = np.polyfit(t[late], v[late], 1)[0]
    assert accel == pytest.approx(math.sin(a) - MU * math.cos(a), rel=0.01)
    slip_rate = np.polyfit(t[late], s[late], 1)[0]
    assert slip_rate == pytest.approx(math.sin(a) - 3.5 * MU * math.cos(a), rel=0.02)
    assert s[-1] > 0.0


def test_launched_sliding_decelerates_then_rolls():
    v0 = 1.0
    system = on_wall(0.0, velocity=(v0, 0.0, 0.0))
    t, v, s = trace(system, 1.5)
    t_roll = 2.0 * v0 / (7.0 * MU)
    sliding = (t > 0.1) & (t < t_roll - 0.1)
    accel = np.polyfit(t[sliding], v[sliding], 1)[0]
    assert accel == pytest.approx(-MU, rel=0.01)
    assert v[-1] == pytest.approx(5.0 / 7.0 * v0, rel=0.01)
    assert abs(s[-1]) < 1e-3 * v0
    # the slip stops when predicted (within a few ring-down periods of the spring, ~0.02)
    t_stop = t[np.argmax(np.abs(s) < 1e-2 * v0)]
    assert t_stop == pytest.approx(t_roll, abs=0.03)


def rough_incline(alpha_deg, n=40):
    """A sphere resting in a pocket of a row of touching glued grains, gravity tilted by alpha."""
    a = math.radians(alpha_deg)
    glued = np.column_stack([np.arange(n) + 0.5, np.zeros(n), np.full(n, 0.5)])
    top = [[20.0, 0.0, 0.5 + math.sqrt(0.75) - 0.0002]]  # in the pocket between grains 19 and 20
    state = ParticleState.from_arrays(np.vstack([glued, top]), np.full(n + 1, 0.5),
                                      np.r_[np.ones(n), 0].astype(np.uint8), Box(float(n), 0.0, 50.0))
    return DEMSystem(state, PARAMS, DT, np.array([math.sin(a), 0.0, -math.cos(a)]), 0.1)


def test_sticks_on_a_rough_incline_below_the_limit():
    system = rough_incline(20.0)
    start = system.state.position[-1].copy()
    for _ in range(int(3.0 / DT)):
        system.step()
    s = system.state
    assert np.linalg.norm(s.position[-1] - start) < 1e-3
    assert np.abs(s.velocity[-1]).max() < 1e-4 and np.abs(s.omega[-1]).max() < 1e-3
    assert system.n_contacts() == 2


def test_rolls_off_a_rough_incline_above_the_pocket_angle():
    """The pocket holds up to 30 deg (geometry); at 50 deg the sphere leaves it downhill."""
    system = rough_incline(50.0)
    x0 = system.state.position[-1, 0]
    for _ in range(int(3.0 / DT)):
        system.step()
    assert (system.state.position[-1, 0] - x0) % 40.0 > 1.0  # past the crest of the next grain (+0.5)
