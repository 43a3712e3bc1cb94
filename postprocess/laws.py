"""Transport-rate laws: Pähtz & Durán 2020 Eq. (4) with its slope correction, and the classic laws.

Owns: the paper's law and slope relations, the fluvial laws in q* form, the aeolian laws in kg/m/s, and the
unit converters. Pure functions of arrays and floats; no file access.

Two nondimensionalisations meet here. Fluvial literature: q* = q/sqrt((s-1) g d^3) with q the *volumetric*
rate per unit width [m^2/s]; the paper: Q* = Q/(rho_p d sqrt(s g~ d)) with Q the *mass* rate [kg/m/s].
Since s g~ = (s - 1) g and Q = rho_p q, the two numbers are equal (Q* = q*); what differs is the dimensional
rate (kg/m/s versus m^2/s). Shields numbers agree too: Theta = tau/((rho_p - rho_f) g d) = tau/(rho_p g~ d).
"""
from __future__ import annotations

import math

import numpy as np

from demcouple.constants import KAPPA

__all__ = [
    "PAPER_C_M", "PAPER_MU_B", "paper_vx_t", "paper_rate", "slope_factor", "theta_alpha", "theta_t_alpha",
    "load_slope", "paper_rate_slope", "meyer_peter_mueller", "wong_parker", "fernandez_luque_van_beek",
    "smart_jaeggi", "bagnold", "kawamura", "lettau_lettau", "duran_kok", "shields_number", "shields_from_ustar",
    "ustar_from_shields", "einstein_number", "qstar_from_volumetric", "volumetric_from_qstar",
    "Qstar_from_mass", "mass_from_Qstar", "Qstar_from_qstar", "qstar_from_Qstar", "density_ratio",
    "galileo_number",
]

PAPER_C_M = 1.7  # [-] Pähtz & Durán 2020, Eq. (1)
PAPER_MU_B = 0.63  # [-] Pähtz & Durán 2020, text before Eq. (4)
BAGNOLD_D_REF = 250e-6  # [m] Bagnold 1941 reference grain diameter
MPM_THETA_C = 0.047  # [-] Meyer-Peter & Müller 1948
WONG_PARKER_THETA_C = 0.0495  # [-] Wong & Parker 2006
SMART_JAEGGI_THETA_C = 0.05  # [-] Smart & Jaeggi 1983


def _pos(x):
    return np.maximum(np.asarray(x, float), 0.0)


# --- Pähtz & Durán 2020 -----------------------------------------------------------------------------------

def paper_vx_t(theta_t, kappa: float = KAPPA):
    """vx*_t = 2 sqrt(Theta_t)/kappa (valid for s^(1/4) Ga >~ 40).

    References
    ----------
    Pähtz, T. & Durán, O. 2020, PRL 124, 168001, doi:10.1103/PhysRevLett.124.168001, supplement Eq. (vxt).
    """
    return 2.0 * np.sqrt(theta_t) / kappa


def paper_rate(theta, theta_t, kappa: float = KAPPA, mu_b: float = PAPER_MU_B, c_M: float = PAPER_C_M):
    """Eq. (4): Q* = 2 sqrt(Theta_t)/(kappa mu_b) (Theta - Theta_t) [1 + c_M (Theta - Theta_t)/mu_b]; 0 below
    threshold. Q* = Q/(rho_p d sqrt(s g~ d)).

    References
    ----------
    Pähtz, T. & Durán, O. 2020, PRL 124, 168001, doi:10.1103/PhysRevLett.124.168001, Eq. (4).
    """
    ex = _pos(np.asarray(theta, float) - theta_t)
    return 2.0 * np.sqrt(theta_t) / (kappa * mu_b) * ex * (1.0 + c_M * ex / mu_b)


def slope_factor(alpha_deg, s, mu_b: float = PAPER_MU_B):
    """cos(alpha) - sin(alpha) s/((s - 1) mu_b), alpha > 0 downhill [deg] (paper Eq. (5), supplement).

    References
    ----------
    Pähtz & Durán 2020, Eq. (5) and supplement Eq. (ThresholdSlope).
    """
    a = np.radians(alpha_deg)
    return np.cos(a) - np.sin(a) / mu_b * s / (s - 1.0)


def theta_alpha(theta, alpha_deg, s, mu_b: float = PAPER_MU_B):
    """Slope-corrected Shields number Theta^alpha = Theta / slope_factor (paper Eq. (5))."""
    return np.asarray(theta, float) / slope_factor(alpha_deg, s, mu_b)


def theta_t_alpha(theta_t, alpha_deg, s, mu_b: float = PAPER_MU_B):
    """Slope-modified threshold Theta_t,alpha = slope_factor * Theta_t (supplement Eq. (ThresholdSlope))."""
    return slope_factor(alpha_deg, s, mu_b) * theta_t


def load_slope(theta, theta_t_alpha_value, alpha_deg, s, mu_b: float = PAPER_MU_B):
    """M* = (Theta - Theta_t,alpha) / (mu_b cos(alpha) - s/(s-1) sin(alpha)) (supplement Eq. (Load)); 0 below."""
    a = np.radians(alpha_deg)
    return _pos(np.asarray(theta, float) - theta_t_alpha_value) / (mu_b * np.cos(a) - s / (s - 1.0) * np.sin(a))


def paper_rate_slope(theta, theta_t, alpha_deg, s, kappa: float = KAPPA, mu_b: float = PAPER_MU_B,
                     c_M: float = PAPER_C_M):
    """Eq. (4) on a slope via Eq. (5): Q* = sqrt(slope_factor) * Eq4(Theta^alpha; Theta_t).

    Eq. (5) replaces Theta by Theta^alpha and Q*^2 by Q*^2/slope_factor, hence Q* = sqrt(f) Q*^alpha.
    """
    f = slope_factor(alpha_deg, s, mu_b)
    return np.sqrt(f) * paper_rate(np.asarray(theta, float) / f, theta_t, kappa, mu_b, c_M)


# --- Fluvial classic laws (q* = q/sqrt((s-1) g d^3), equal to Q*) ----------------------------------------

def meyer_peter_mueller(theta, theta_c: float = MPM_THETA_C):
    """q* = 8 (Theta - 0.047)^1.5.

    References
    ----------
    Meyer-Peter, E. & Müller, R. 1948, Proc. 2nd IAHR Congress, Stockholm, 39-64.
    """
    return 8.0 * _pos(np.asarray(theta, float) - theta_c) ** 1.5


def wong_parker(theta, theta_c: float = WONG_PARKER_THETA_C):
    """q* = 3.97 (Theta - 0.0495)^1.5 (corrected MPM).

    References
    ----------
    Wong, M. & Parker, G. 2006, J. Hydraul. Eng. 132, 1159, doi:10.1061/(ASCE)0733-9429(2006)132:11(1159).
    """
    return 3.97 * _pos(np.asarray(theta, float) - theta_c) ** 1.5


def fernandez_luque_van_beek(theta, theta_c: float):
    """q* = 5.7 (Theta - Theta_c)^1.5.

    References
    ----------
    Fernández Luque, R. & van Beek, R. 1976, J. Hydraul. Res. 14, 127, doi:10.1080/00221687609499677.
    """
    return 5.7 * _pos(np.asarray(theta, float) - theta_c) ** 1.5


def smart_jaeggi(theta, slope: float, u_over_ustar: float, d90_over_d30: float = 1.0,
                 theta_c: float = SMART_JAEGGI_THETA_C):
    """Phi = 4 (d90/d30)^0.2 S^0.6 (U/u*) Theta^0.5 (Theta - Theta_c) (steep channels).

    Parameters
    ----------
    slope : float
        Bed slope S = tan(alpha) [-].
    u_over_ustar : float
        Depth-averaged flow velocity over shear velocity [-].

    References
    ----------
    Smart, G. M. & Jäggi, M. N. R. 1983, Mitteilungen VAW 64, ETH Zürich.
    """
    th = np.asarray(theta, float)
    return 4.0 * d90_over_d30 ** 0.2 * slope ** 0.6 * u_over_ustar * np.sqrt(th) * _pos(th - theta_c)


# --- Aeolian classic laws, Q [kg/m/s] with u* [m/s], rho_f [kg/m^3], g [m/s^2] -----------------------------

def bagnold(u_star, rho_f: float, g: float, d: float, C: float = 1.5, D: float = BAGNOLD_D_REF):
    """Q = C (rho_f/g) sqrt(d/D) u*^3 [kg/m/s], D = 250 um, C = 1.5 (uniform sand).

    References
    ----------
    Bagnold, R. A. 1941, The Physics of Blown Sand and Desert Dunes, Methuen, London.
    """
    return C * rho_f / g * math.sqrt(d / D) * np.asarray(u_star, float) ** 3


def kawamura(u_star, u_star_t: float, rho_f: float, g: float, C: float = 2.78):
    """Q = 2.78 (rho_f/g)(u* - u*t)(u* + u*t)^2 [kg/m/s], 0 below threshold.

    References
    ----------
    Kawamura, R. 1951, Rep. Inst. Sci. Technol. Univ. Tokyo 5, 95-112.
    """
    u = np.asarray(u_star, float)
    return C * rho_f / g * _pos(u - u_star_t) * (u + u_star_t) ** 2


def lettau_lettau(u_star, u_star_t: float, rho_f: float, g: float, d: float, C: float = 4.2,
                  D: float = BAGNOLD_D_REF):
    """Q = 4.2 (rho_f/g) sqrt(d/D) u*^2 (u* - u*t) [kg/m/s], 0 below threshold.

    References
    ----------
    Lettau, K. & Lettau, H. 1978, in Exploring the World's Driest Climate, IES Rep. 101, Univ. Wisconsin.
    """
    u = np.asarray(u_star, float)
    return C * rho_f / g * math.sqrt(d / D) * u ** 2 * _pos(u - u_star_t)


def duran_kok(u_star, u_star_t: float, rho_f: float, g: float, C: float = 5.0):
    """Q = 5 (rho_f/g) u*t (u*^2 - u*t^2) [kg/m/s], 0 below threshold.

    References
    ----------
    Durán, O., Claudin, P. & Andreotti, B. 2011, Aeolian Res. 3, 243, doi:10.1016/j.aeolia.2011.07.006;
    Kok, J. F. et al. 2012, Rep. Prog. Phys. 75, 106901, doi:10.1088/0034-4885/75/10/106901.
    """
    u = np.asarray(u_star, float)
    return C * rho_f / g * u_star_t * _pos(u ** 2 - u_star_t ** 2)


# --- Dimensionless groups and converters (SI in, SI out) ------------------------------------------------

def density_ratio(rho_p: float, rho_f: float) -> float:
    """s = rho_p/rho_f."""
    return rho_p / rho_f


def galileo_number(d: float, rho_p: float, rho_f: float, nu: float, g: float) -> float:
    """Ga = sqrt(s g~ d^3)/nu = sqrt((s - 1) g d^3)/nu (paper)."""
    s = rho_p / rho_f
    return math.sqrt((s - 1.0) * g * d ** 3) / nu


def shields_number(tau_b, rho_s: float, rho_f: float, g: float, d: float):
    """Theta = tau/((rho_s - rho_f) g d) = tau/(rho_p g~ d)."""
    return np.asarray(tau_b, float) / ((rho_s - rho_f) * g * d)


def shields_from_ustar(u_star, rho_s: float, rho_f: float, g: float, d: float):
    """Theta from u* (tau = rho_f u*^2)."""
    return shields_number(rho_f * np.asarray(u_star, float) ** 2, rho_s, rho_f, g, d)


def ustar_from_shields(theta, rho_s: float, rho_f: float, g: float, d: float):
    """u* [m/s] from Theta (inverse of ``shields_from_ustar``)."""
    return np.sqrt(np.asarray(theta, float) * (rho_s - rho_f) * g * d / rho_f)


def einstein_number(q_s, s: float, g: float, d: float):
    """q* = q/sqrt((s - 1) g d^3), q volumetric per unit width [m^2/s]."""
    return np.asarray(q_s, float) / math.sqrt((s - 1.0) * g * d ** 3)


qstar_from_volumetric = einstein_number


def volumetric_from_qstar(q_star, s: float, g: float, d: float):
    """q [m^2/s] from q* (inverse of ``einstein_number``)."""
    return np.asarray(q_star, float) * math.sqrt((s - 1.0) * g * d ** 3)


def Qstar_from_mass(Q, rho_p: float, rho_f: float, g: float, d: float):  # noqa: N802
    """Q* = Q/(rho_p d sqrt(s g~ d)) from the mass rate Q [kg/m/s], g~ = (1 - 1/s) g."""
    s = rho_p / rho_f
    return np.asarray(Q, float) / (rho_p * d * math.sqrt(s * (1.0 - 1.0 / s) * g * d))


def mass_from_Qstar(Q_star, rho_p: float, rho_f: float, g: float, d: float):  # noqa: N802
    """Q [kg/m/s] from Q* (inverse of ``Qstar_from_mass``)."""
    s = rho_p / rho_f
    return np.asarray(Q_star, float) * rho_p * d * math.sqrt(s * (1.0 - 1.0 / s) * g * d)


def Qstar_from_qstar(q_star):  # noqa: N802
    """Q* from q*: identical numbers, since rho_p d sqrt(s g~ d) = rho_p sqrt((s-1) g d^3) and Q = rho_p q."""
    return np.asarray(q_star, float)


def qstar_from_Qstar(Q_star):  # noqa: N802
    """q* from Q* (identity; see ``Qstar_from_qstar``)."""
    return np.asarray(Q_star, float)
