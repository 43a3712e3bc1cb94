"""SI -> dimensionless conversion and planet presets (demcouple/material.py)."""
import math

import pytest

from demcouple.material import (PLANET_PRESETS, dimensionless_from_si, reduced_gravity, theta_from_u_star,
                                time_unit, u_star_from_theta, velocity_unit)


def test_wind_tunnel_sand_of_model_notes():
    # model_notes: d = 242 um, rho_p = 2500, air 1.225 kg/m^3, nu = 1.5e-5 -> s ~ 2040, Ga ~ 35
    s, ga, theta = dimensionless_from_si(242e-6, 2500.0, 1.225, 1.5e-5, 9.81, theta=0.01)
    assert s == pytest.approx(2040.8, rel=1e-4)
    assert ga == pytest.approx(35.5, abs=0.1)
    assert theta == 0.01


def test_closed_forms():
    d, rho_p, rho_f, nu, g, u_star = 1e-4, 2650.0, 1000.0, 1e-6, 9.81, 0.02
    s, ga, theta = dimensionless_from_si(d, rho_p, rho_f, nu, g, u_star=u_star)
    g_red = (1 - rho_f / rho_p) * g
    assert s == rho_p / rho_f
    assert ga == pytest.approx(math.sqrt(s * g_red * d**3) / nu, rel=1e-14)
    assert theta == pytest.approx(rho_f * u_star**2 / (rho_p * g_red * d), rel=1e-14)
    assert theta == pytest.approx(u_star**2 / (s * g_red * d), rel=1e-14)
    assert reduced_gravity(rho_p, rho_f, g) == pytest.approx(g_red)
    assert time_unit(d, rho_p, rho_f, g) == pytest.approx(math.sqrt(d / g_red))
    assert velocity_unit(d, rho_p, rho_f, g) == pytest.approx(math.sqrt(g_red * d))


def test_u_star_theta_inverse():
    args = (3e-4, 2650.0, 1.225, 9.81)
    for u in (0.0, 0.2, 0.5, 1.3):
        assert u_star_from_theta(theta_from_u_star(u, *args), *args) == pytest.approx(u, abs=1e-14)


def test_u_star_in_internal_units_is_sqrt_s_theta():
    d, rho_p, rho_f, g = 2e-4, 2650.0, 1.225, 9.81
    s, _, theta = dimensionless_from_si(d, rho_p, rho_f, 1.5e-5, g, u_star=0.35)
    assert 0.35 / velocity_unit(d, rho_p, rho_f, g) == pytest.approx(math.sqrt(s * theta))


def test_exactly_one_of_u_star_and_theta():
    with pytest.raises(ValueError):
        dimensionless_from_si(1e-4, 2650.0, 1.225, 1.5e-5, 9.81)
    with pytest.raises(ValueError):
        dimensionless_from_si(1e-4, 2650.0, 1.225, 1.5e-5, 9.81, u_star=0.3, theta=0.01)


def test_bad_inputs():
    with pytest.raises(ValueError):
        dimensionless_from_si(-1e-4, 2650.0, 1.225, 1.5e-5, 9.81, theta=0.1)
    with pytest.raises(ValueError, match="denser"):
        dimensionless_from_si(1e-4, 900.0, 1000.0, 1e-6, 9.81, theta=0.1)


def test_presets():
    assert set(PLANET_PRESETS) == {"earth_air", "earth_water", "mars_air", "titan", "venus"}
    for name, p in PLANET_PRESETS.items():
        assert set(p) == {"rho_f", "nu", "gravity", "rho_p"}, name
        assert p["rho_p"] > p["rho_f"] > 0 and p["nu"] > 0 and p["gravity"] > 0
    assert PLANET_PRESETS["earth_air"]["rho_f"] == 1.225
    assert PLANET_PRESETS["mars_air"]["gravity"] == 3.71
    assert PLANET_PRESETS["titan"]["nu"] == pytest.approx(1.3e-6, rel=0.05)
    assert PLANET_PRESETS["venus"]["nu"] == pytest.approx(5e-7, rel=0.05)
    assert PLANET_PRESETS["mars_air"]["nu"] == pytest.approx(6e-4, rel=0.05)
    # density ratios span the planetary range: Venus << Titan < Earth air << Mars
    s = {k: v["rho_p"] / v["rho_f"] for k, v in PLANET_PRESETS.items()}
    assert s["earth_water"] < s["venus"] < s["titan"] < s["earth_air"] < s["mars_air"]
