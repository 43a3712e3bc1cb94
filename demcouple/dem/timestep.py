"""Contact time and time-step bounds of the linear spring-dashpot law (no Numba; used by config and owners)."""
import math


def damping_ratio(restitution: float) -> float:
    """Damping ratio zeta of a linear spring-dashpot giving normal restitution e.

    e = exp(-pi zeta / sqrt(1 - zeta^2))  =>  zeta = -ln e / sqrt(pi^2 + ln^2 e).
    """
    if restitution >= 1.0:
        return 0.0
    log_e = math.log(restitution)
    return -log_e / math.sqrt(math.pi**2 + log_e**2)


def smallest_pair_mass(polydispersity: float) -> float:
    """Reduced mass [rho_p d^3] of two of the smallest grains, diameter (1 - p) d."""
    diameter_min = 1.0 - polydispersity
    return 0.5 * math.pi / 6.0 * diameter_min**3


def contact_time(stiffness: float, restitution: float, reduced_mass: float) -> float:
    """Half period t_c = pi / omega_d [sqrt(d/g~)], omega_d = omega_0 sqrt(1 - zeta^2): the usual contact-time
    scale for choosing dt (the clipped contact ends slightly earlier, when the force vanishes)."""
    omega_0 = math.sqrt(stiffness / reduced_mass)
    zeta = damping_ratio(restitution)
    return math.pi / (omega_0 * math.sqrt(1.0 - zeta**2))


def stability_limit(stiffness: float, restitution: float, reduced_mass: float) -> float:
    """Largest stable dt [sqrt(d/g~)] of the integrator for a damped linear spring.

    The dashpot sees the predicted velocity v + dt a(t) (dem/integrators.py); the amplification polynomial
    lambda^3 - (2 - h^2 - 3 h zeta) lambda^2 + (1 - 4 h zeta) lambda - h zeta, h = omega_0 dt, has a root
    crossing -1 at h = 2 (sqrt(1 + 4 zeta^2) - 2 zeta) (2/omega_0 undamped).
    """
    omega_0 = math.sqrt(stiffness / reduced_mass)
    zeta = damping_ratio(restitution)
    return 2.0 * (math.sqrt(1.0 + 4.0 * zeta**2) - 2.0 * zeta) / omega_0


def auto_timestep(stiffness: float, restitution: float, polydispersity: float, fraction: float) -> float:
    """dt = fraction * t_c of the smallest binary pair [sqrt(d/g~)]."""
    return fraction * contact_time(stiffness, restitution, smallest_pair_mass(polydispersity))


def overlap_limited_stiffness(impact_speed: float, polydispersity: float, overlap: float) -> float:
    """k_n [rho_p g~ d^2] for which the largest grain hitting a fixed one at impact_speed overlaps by ``overlap``.

    Undamped bound: delta_max = v sqrt(m/k_n)  =>  k_n = m (v/delta)^2, m = pi (1 + p)^3 / 6.
    """
    mass_max = math.pi / 6.0 * (1.0 + polydispersity) ** 3
    return mass_max * (impact_speed / overlap) ** 2
