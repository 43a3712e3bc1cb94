"""The Eq. (2) balance of diagnostics/dissipation.py: the one formula of summary.json and postprocess."""
from __future__ import annotations

import math

import numpy as np
import pytest

from demcouple.diagnostics.dissipation import energy_balance_residual, eq2_power_input


@pytest.mark.parametrize("slope_deg", [0.0, 10.0, -25.0])
def test_residual_is_eq2_with_cos_alpha(slope_deg):
    # paper Eq. (2) on a slope (supplement): Q* cos(alpha)/2 = D^c* + D^d*; a balanced set gives residual 0
    c = math.cos(math.radians(slope_deg))
    q, dc = 0.3, 0.1
    dd = 0.5 * q * c - dc
    assert eq2_power_input(q, slope_deg) == pytest.approx(0.5 * q * c, rel=1e-15)
    assert energy_balance_residual(q, dc, dd, slope_deg) == pytest.approx(0.0, abs=1e-14)
    # 10 % missing dissipation is a residual of 0.1 whatever the slope
    assert energy_balance_residual(q, 0.9 * dc, 0.9 * dd, slope_deg) == pytest.approx(0.1, rel=1e-12)


def test_residual_is_undefined_without_transport():
    assert math.isnan(energy_balance_residual(0.0, 0.0, 0.0))
    assert math.isnan(energy_balance_residual(float("nan"), 0.1, 0.0))


def test_power_input_of_a_series():
    q = np.array([0.1, 0.2])
    assert np.allclose(eq2_power_input(q, 60.0), 0.25 * q, rtol=1e-12)
