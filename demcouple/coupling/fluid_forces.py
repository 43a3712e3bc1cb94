"""Fluid forces on grains: drag (implicit relaxation), with buoyancy and added mass folded in elsewhere.

Buoyancy is vertical only (paper supplement, Eq. S16: no streamwise buoyancy in steady homogeneous flow) and
is part of the reduced gravity g~. Added mass C_a rho_f V (Du/Dt - dv/dt) reduces to -C_a rho_f V dv/dt because
the steady, horizontally homogeneous fluid has Du/Dt = 0; it is therefore carried by the inertial mass in
``ParticleState.inv_mass``. Its reaction enters the fluid's source (Eq. S1) as an interval deposit with a
running mean (``Simulation._update_added_mass_source``).
"""
import math

from demcouple._jit import jit_parallel, prange
from demcouple.coupling.drag_laws import drag_beta


@jit_parallel
def apply_drag(velocity, radius, inv_mass, fixed, u_at_grain, rho_f, nu, c_inf, re_c, dt, fluid_force, beta):
    """Backward-Euler drag relaxation of every mobile grain; records the drag on all grains.

    v_new = (v + c u) / (1 + c), c = dt beta(|u - v|) inv_m, with u = (u_x(z_i), 0, 0) and beta evaluated at
    the pre-update relative velocity. Unconditionally stable when the drag response time m/beta << dt, and
    its fixed point v = u + m g/beta is the exact terminal velocity. Glued grains do not move but feel the drag
    (it is part of the momentum the fluid loses). Writes velocity (mobile rows), fluid_force (N, 3) = beta
    (u - v_new) (the momentum given per unit time, so grain and fluid exchange exactly opposite amounts) and
    beta (N,).
    """
    for i in prange(velocity.shape[0]):
        wx = u_at_grain[i] - velocity[i, 0]
        wy = -velocity[i, 1]
        wz = -velocity[i, 2]
        b = drag_beta(math.sqrt(wx * wx + wy * wy + wz * wz), 2.0 * radius[i], rho_f, nu, c_inf, re_c)
        beta[i] = b
        if fixed[i] == 0:
            c = dt * b * inv_mass[i]
            velocity[i, 0] = (velocity[i, 0] + c * u_at_grain[i]) / (1.0 + c)
            velocity[i, 1] = velocity[i, 1] / (1.0 + c)
            velocity[i, 2] = velocity[i, 2] / (1.0 + c)
        fluid_force[i, 0] = b * (u_at_grain[i] - velocity[i, 0])
        fluid_force[i, 1] = -b * velocity[i, 1]
        fluid_force[i, 2] = -b * velocity[i, 2]
