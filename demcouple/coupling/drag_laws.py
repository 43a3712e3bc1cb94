"""Drag law of the model (model_notes, "Fluid forces", after Durán et al. 2012 / Camenen 2007 form).

F_d = (pi/8) rho_f d^2 C_d |w| w,  C_d = (sqrt(C_inf) + sqrt(Re_c/Re))^2,  Re = |w| d / nu,  w = u - v.
Written as F_d = beta w with beta = (pi/8) rho_f d^2 [C_inf |w| + 2 sqrt(C_inf Re_c nu / d) |w|^(1/2)
+ Re_c nu / d]; at |w| -> 0 beta -> (pi/8) Re_c rho_f nu d = 3 pi rho_f nu d (Stokes) for Re_c = 24.
"""
import math

from demcouple._jit import jit


@jit
def drag_beta(relative_speed, diameter, rho_f, nu, c_inf, re_c):
    """Drag coefficient beta [rho_p d^2 sqrt(g~ d)... i.e. force per relative velocity] so that F_d = beta w.

    relative_speed |u - v| [sqrt(g~ d)], diameter [d], rho_f = 1/s [rho_p], nu = sqrt(s)/Ga [d sqrt(g~ d)].
    """
    viscous = re_c * nu / diameter
    return (math.pi / 8.0) * rho_f * diameter * diameter * (
        c_inf * relative_speed + 2.0 * math.sqrt(c_inf * viscous * relative_speed) + viscous)


def terminal_velocity(Ga: float, c_inf: float, re_c: float) -> float:
    """Terminal settling velocity v_s / sqrt(s g~ d) of a grain of diameter d in still fluid (closed form).

    With V = v_s/sqrt(s g~ d) and x = sqrt(V): sqrt(C_inf) x^2 + sqrt(Re_c/Ga) x - 2/sqrt(3) = 0.
    Stokes limit V -> Ga/18 (Re_c = 24); Ga -> infinity: V -> 2/sqrt(3 C_inf).
    """
    a = math.sqrt(c_inf)
    b = math.sqrt(re_c / Ga)
    c = -2.0 / math.sqrt(3.0)
    x = 2.0 * (-c) / (b + math.sqrt(b * b - 4.0 * a * c))  # cancellation-free root
    return x * x
