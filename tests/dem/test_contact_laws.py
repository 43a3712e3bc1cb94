"""Pointwise contact laws against closed forms (demcouple/dem/contact_laws.py)."""
import math

import numpy as np
import pytest

from demcouple.dem.contact_laws import normal_force, tangential_force


def test_normal_force_is_spring_plus_dashpot():
    k, zeta, m = 2618.0, 0.2, 0.3
    assert normal_force(1e-3, 0.0, k, zeta, m) == pytest.approx(k * 1e-3, rel=1e-15)
    assert normal_force(0.0, 2.0, k, zeta, m) == pytest.approx(2.0 * zeta * math.sqrt(k * m) * 2.0, rel=1e-15)
    # not clipped: attractive at the end of a damped contact (the closed-form e relies on it)
    assert normal_force(1e-4, -2.0, k, zeta, m) < 0.0


def test_tangential_spring_sticks_below_the_cap():
    k_t, dt = 700.0, 1e-3
    fx, fy, fz, sx, sy, sz = tangential_force(1e-4, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0, dt, k_t, 0.0, 10.0)
    assert (sx, sy, sz) == pytest.approx((1e-4 + 0.1 * dt, 0.0, 0.0), rel=1e-14)
    assert (fx, fy, fz) == pytest.approx((-k_t * sx, 0.0, 0.0), rel=1e-14)


def test_tangential_force_capped_and_spring_reset_when_sliding():
    k_t, gamma, dt, cap = 700.0, 3.0, 1e-3, 0.05
    vt = (0.2, -0.1, 0.0)
    fx, fy, fz, sx, sy, sz = tangential_force(1e-3, 2e-3, 0.0, *vt, 0.0, 0.0, 1.0, dt, k_t, gamma, cap)
    assert math.hypot(fx, fy) == pytest.approx(cap, rel=1e-14) and fz == 0.0
    # direction: opposite to the trial force -k_t xi - gamma v_t
    trial = -k_t * np.array([1e-3 + 0.2 * dt, 2e-3 - 0.1 * dt]) - gamma * np.array(vt[:2])
    assert np.array([fx, fy]) == pytest.approx(cap * trial / np.linalg.norm(trial), rel=1e-13)
    # spring is the elastic part that gives the capped force
    assert -k_t * sx - gamma * vt[0] == pytest.approx(fx, rel=1e-13)
    assert -k_t * sy - gamma * vt[1] == pytest.approx(fy, rel=1e-13)


def test_zero_cap_gives_zero_force_and_spring():
    assert tangential_force(1e-3, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 1e-3, 700.0, 1.0, 0.0) == (0.0,) * 6


def test_spring_rotated_into_the_new_tangent_plane_keeps_its_length():
    n = np.array([0.0, 0.6, 0.8])
    xi = np.array([3e-4, 4e-4, 0.0])  # not perpendicular to n
    out = tangential_force(*xi, 0.0, 0.0, 0.0, *n, 1e-3, 700.0, 0.0, 1e9)
    s = np.array(out[3:])
    assert abs(s @ n) < 1e-18
    assert np.linalg.norm(s) == pytest.approx(np.linalg.norm(xi), rel=1e-14)
    assert np.array(out[:3]) == pytest.approx(-700.0 * s, rel=1e-14)
