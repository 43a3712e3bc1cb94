"""Paper Eq. (2), the energy balance of steady transport: Q* cos(alpha)/2 = D^c* + D^d*.

Pure scalar formulas (no Numba), so that postprocess uses the very formula of summary.json without importing
a kernel; the every-step sums D^c, D^d themselves are ``dissipation.symmetric_power_sums``.
"""
import math


def eq2_power_input(Q_star, slope_deg=0.0):
    """Left side of paper Eq. (2) on a bed inclined by alpha: Q* cos(alpha) / 2 [rho_p g~ d sqrt(s g~ d)].

    Q_star: float or array; slope_deg: alpha [deg], positive downhill (Physics.slope_deg).
    """
    return 0.5 * Q_star * math.cos(math.radians(slope_deg))


def energy_balance_residual(Q_star, D_c_star, D_d_star, slope_deg=0.0):
    """Relative residual of paper Eq. (2), (Q* cos(alpha)/2 - D^c* - D^d*) / (Q* cos(alpha)/2).

    The one formula of summary.json's ``energy_balance_residual`` and ``postprocess``'s ``balance_residual``;
    the residual is homogeneous, so Q, D^c, D^d may be in any one unit. NaN when Q* cos(alpha)/2 is 0 or not
    finite (no transport: the relative residual is undefined).
    """
    half = eq2_power_input(Q_star, slope_deg)
    if not (math.isfinite(half) and half != 0.0):
        return float("nan")
    return float((half - D_c_star - D_d_star) / half)
