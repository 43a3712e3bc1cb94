"""SI material inputs -> the dimensionless numbers (s, Ga, Theta) of the model, and planet presets.

Pure functions, no state. Definitions (Pähtz & Durán 2020; model_notes, "Units"):

    s       = rho_p / rho_f                       density ratio
    g~      = (1 - 1/s) g                         buoyancy-reduced gravity
    Ga      = sqrt(s g~ d^3) / nu                 Galileo number
    Theta   = rho_f u*^2 / (rho_p g~ d)           Shields number
            = u*^2 / (s g~ d)

The internal unit system of the code is d, rho_p, g~; in SI the time unit is sqrt(d/g~) and the velocity
unit sqrt(g~ d).  All arguments are SI: diameter [m], densities [kg m^-3], kinematic viscosity nu
[m^2 s^-1], gravity [m s^-2], shear velocity u* [m s^-1].
"""
from __future__ import annotations

import math

from demcouple.constants import STANDARD_GRAVITY

__all__ = [
    "PLANET_PRESETS",
    "dimensionless_from_si",
    "reduced_gravity",
    "u_star_from_theta",
    "theta_from_u_star",
    "time_unit",
    "velocity_unit",
]


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r}: must be a positive finite number (SI units)")


def reduced_gravity(rho_p: float, rho_f: float, gravity: float) -> float:
    """g~ = (1 - rho_f/rho_p) g [m s^-2]; requires rho_p > rho_f."""
    _check_positive("rho_p", rho_p)
    _check_positive("rho_f", rho_f)
    _check_positive("gravity", gravity)
    if rho_p <= rho_f:
        raise ValueError(f"rho_p = {rho_p!r} <= rho_f = {rho_f!r}: grains must be denser than the fluid")
    return (1.0 - rho_f / rho_p) * gravity


def theta_from_u_star(u_star: float, diameter: float, rho_p: float, rho_f: float, gravity: float) -> float:
    """Shields number Theta = rho_f u*^2 / (rho_p g~ d) [-]."""
    _check_positive("diameter", diameter)
    if not (math.isfinite(u_star) and u_star >= 0):
        raise ValueError(f"u_star = {u_star!r}: must be >= 0 [m s^-1]")
    g_red = reduced_gravity(rho_p, rho_f, gravity)
    return rho_f * u_star**2 / (rho_p * g_red * diameter)


def u_star_from_theta(theta: float, diameter: float, rho_p: float, rho_f: float, gravity: float) -> float:
    """Inverse of :func:`theta_from_u_star`: u* = sqrt(Theta rho_p g~ d / rho_f) [m s^-1]."""
    _check_positive("diameter", diameter)
    if not (math.isfinite(theta) and theta >= 0):
        raise ValueError(f"Theta = {theta!r}: must be >= 0")
    g_red = reduced_gravity(rho_p, rho_f, gravity)
    return math.sqrt(theta * rho_p * g_red * diameter / rho_f)


def dimensionless_from_si(diameter: float, rho_p: float, rho_f: float, nu: float,
                          gravity: float = STANDARD_GRAVITY, u_star: float | None = None,
                          theta: float | None = None) -> tuple[float, float, float]:
    """(s, Ga, Theta) from SI inputs; give exactly one of ``u_star`` [m s^-1] or ``theta`` [-].

    >>> s, ga, th = dimensionless_from_si(242e-6, 2500.0, 1.225, 1.5e-5, 9.81, theta=0.01)
    >>> round(s), round(ga, 1)
    (2041, 35.5)
    """
    _check_positive("diameter", diameter)
    _check_positive("nu", nu)
    if (u_star is None) == (theta is None):
        raise ValueError("give exactly one of u_star [m s^-1] or theta [-]")
    g_red = reduced_gravity(rho_p, rho_f, gravity)
    s = rho_p / rho_f
    ga = math.sqrt(s * g_red * diameter**3) / nu
    if theta is None:
        theta = theta_from_u_star(u_star, diameter, rho_p, rho_f, gravity)
    elif not (math.isfinite(theta) and theta >= 0):
        raise ValueError(f"Theta = {theta!r}: must be >= 0")
    return s, ga, float(theta)


def time_unit(diameter: float, rho_p: float, rho_f: float, gravity: float) -> float:
    """The internal time unit sqrt(d/g~) in seconds."""
    _check_positive("diameter", diameter)
    return math.sqrt(diameter / reduced_gravity(rho_p, rho_f, gravity))


def velocity_unit(diameter: float, rho_p: float, rho_f: float, gravity: float) -> float:
    """The internal velocity unit sqrt(g~ d) in m s^-1."""
    _check_positive("diameter", diameter)
    return math.sqrt(diameter * reduced_gravity(rho_p, rho_f, gravity))


# --- Planet presets -------------------------------------------------------------------------------------
# Typical near-surface values, not site- or season-specific: check them for your case and override any key
# in [material].  Kinematic viscosity nu = mu / rho_f from the dynamic viscosity mu of the main gas at the
# typical surface temperature.  Comparable planetary tables: Durán, Claudin & Andreotti 2011 (Aeolian
# Research 3, 243), Kok et al. 2012 (Rep. Prog. Phys. 75, 106901), Pähtz & Durán 2020 (planetary range).
#
# earth_air:   ISA standard atmosphere at sea level, 15 °C: rho = 1.225 kg/m^3, mu = 1.79e-5 Pa s
#              -> nu ~ 1.5e-5 m^2/s; g = standard gravity; quartz sand 2650 kg/m^3.
# earth_water: fresh water at ~20 °C: rho = 1000 kg/m^3 (998), nu = 1.0e-6 m^2/s; quartz 2650 kg/m^3.
# mars_air:    NASA Mars fact sheet: surface density ~0.020 kg/m^3 (CO2, ~6 mbar, ~210 K), g = 3.71 m/s^2;
#              CO2 mu ~ 1.2e-5 Pa s at ~210-240 K -> nu ~ 6e-4 m^2/s; basaltic sand ~3000 kg/m^3.
# titan:       Huygens HASI (Fulchignoni et al. 2005): N2, 1.5 bar, 94 K, rho ~ 5.3 kg/m^3; g = 1.352 m/s^2
#              (NASA Titan fact sheet); N2 mu ~ 6.7e-6 Pa s at 94 K -> nu ~ 1.3e-6 m^2/s; organic sand
#              ~1000 kg/m^3 (Lorenz et al. 2006 estimates 1000-1500).
# venus:       NASA Venus fact sheet: surface density ~65 kg/m^3 (CO2, 92 bar, 737 K), g = 8.87 m/s^2;
#              CO2 mu ~ 3.3e-5 Pa s at 737 K -> nu ~ 5e-7 m^2/s; basalt ~3000 kg/m^3.
PLANET_PRESETS: dict[str, dict[str, float]] = {
    "earth_air": {"rho_f": 1.225, "nu": 1.5e-5, "gravity": STANDARD_GRAVITY, "rho_p": 2650.0},
    "earth_water": {"rho_f": 1000.0, "nu": 1.0e-6, "gravity": STANDARD_GRAVITY, "rho_p": 2650.0},
    "mars_air": {"rho_f": 0.020, "nu": 1.2e-5 / 0.020, "gravity": 3.71, "rho_p": 3000.0},
    "titan": {"rho_f": 5.3, "nu": 6.7e-6 / 5.3, "gravity": 1.352, "rho_p": 1000.0},
    "venus": {"rho_f": 65.0, "nu": 3.3e-5 / 65.0, "gravity": 8.87, "rho_p": 3000.0},
}
