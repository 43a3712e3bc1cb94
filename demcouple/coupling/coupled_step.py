"""The per-step coupling work in one pass over the grains (issue 12 item 2).

One DEM step of a coupled run does, per grain i and in this order: the fluid velocity at the centre
(``averaging.interpolate_velocity`` / ``interpolate_velocity_xz``), the backward-Euler drag relaxation
(``fluid_forces.apply_drag``), the sphere-slice deposit of φ, f_x and B (``averaging.deposit_to_cells`` /
``deposit_to_columns``), the x-velocity change for the added-mass reaction and the dissipation sums of paper
Eq. (2) (``diagnostics.dissipation.symmetric_power_sums``). Each of these reads only grain i's own values (and
the column), so one call doing them in two passes (the per-grain work, then the deposit, each grain in order)
gives the same numbers as the five kernels one after the other: the same operations in the same order per
grain, the same additions in the same order per cell and per sum (tests/coupling/test_coupled_step.py checks
the bits against the separate kernels). It saves the per-call argument handling of five kernel calls and the
NumPy temporaries (views of ``position[:, 2]``, the velocity change) of every step, not the deposit's work:
~2r/Δz slices per grain, 80 % of the coupling (benchmarks/coupling_kernels.py). The prefix deposit
(``averaging.deposit_to_cells_prefix``, ``fluid.deposit = "prefix"``, the column's default) is what cuts that.

Layers: the per-grain laws stay where they are (``averaging.column_velocity`` and ``channel_velocity``, which
``interpolate_velocity`` and ``interpolate_velocity_xz`` apply per grain, ``drag_beta``, ``deposit_sphere``,
``added_mass_force``, ``symmetric_power``); the loops are here.
"""
from __future__ import annotations

import math

from demcouple._jit import jit, jit_inline
from demcouple.coupling.averaging import (channel_velocity, column_index, column_velocity, deposit_sphere,
                                          deposit_to_cells_prefix, inverse_cell_volumes)
from demcouple.coupling.drag_laws import drag_beta
from demcouple.coupling.power_laws import added_mass_force, symmetric_power


@jit_inline
def drag_one(i, ui, velocity, radius, inv_mass, fixed, rho_f, nu, c_inf, re_c, dt, fluid_force, beta):
    """``fluid_forces.apply_drag`` for grain i at the fluid velocity ui (the same operations)."""
    wx = ui - velocity[i, 0]
    wy = -velocity[i, 1]
    wz = -velocity[i, 2]
    b = drag_beta(math.sqrt(wx * wx + wy * wy + wz * wz), 2.0 * radius[i], rho_f, nu, c_inf, re_c)
    beta[i] = b
    if fixed[i] == 0:
        c = dt * b * inv_mass[i]
        velocity[i, 0] = (velocity[i, 0] + c * ui) / (1.0 + c)
        velocity[i, 1] = velocity[i, 1] / (1.0 + c)
        velocity[i, 2] = velocity[i, 2] / (1.0 + c)
    fluid_force[i, 0] = b * (ui - velocity[i, 0])
    fluid_force[i, 1] = -b * velocity[i, 1]
    fluid_force[i, 2] = -b * velocity[i, 2]


@jit_inline
def powers_one(i, contact_force, fluid_force, velocity, velocity_before, added_mass, dt):
    """Grain i's terms of ``symmetric_power_sums`` (F^c_(x v_z), F^d_(x v_z)) (the same operations)."""
    vx = velocity[i, 0]
    vz = velocity[i, 2]
    fdx = fluid_force[i, 0] + added_mass_force(added_mass[i], vx, velocity_before[i, 0], dt)
    fdz = fluid_force[i, 2] + added_mass_force(added_mass[i], vz, velocity_before[i, 2], dt)
    return (symmetric_power(contact_force[i, 0], contact_force[i, 2], vx, vz),
            symmetric_power(fdx, fdz, vx, vz))


@jit
def coupled_step_column(position, velocity, velocity_before, contact_force, radius, inv_mass, fixed, added_mass,
                        faces, u, area, rho_f, nu, c_inf, re_c, dt, u_at_grain, fluid_force, beta,
                        phi_out, f_out, b_out, velocity_change_x, feed_added_mass, prefix_work):
    """One step's coupling for a single fluid column, in one call (module docstring).

    position, velocity, velocity_before (velocity at the step start), contact_force (N, 3); radius, inv_mass,
    added_mass (N,); fixed (N,) uint8; faces, u (n_cells + 1,); area [d²]; rho_f, nu, c_inf, re_c, dt as for
    ``apply_drag``. Writes velocity (mobile rows), u_at_grain (N,), fluid_force (N, 3), beta (N,); adds to
    phi_out, f_out, b_out (n_cells,) and, when feed_added_mass, v_x − v_x(before) to velocity_change_x (N,).
    prefix_work: None = the exact-slice deposit (``deposit_to_cells``, the same bits as the separate kernels);
    a (9, n_cells + 1) zero array = ``deposit_to_cells_prefix`` (O(1) per grain, the same to ~1e-12; the column's default).
    Returns (Σ F^c_(x v_z), Σ F^d_(x v_z)) over mobile grains, as ``symmetric_power_sums``.

    Two passes inside the call: the per-grain work, then the deposit (measured: one loop doing both was
    1.3-1.5x slower than the separate kernels, its deposit loop compiled worse; benchmarks/coupling_kernels.py).
    """
    dc = 0.0
    dd = 0.0
    for i in range(position.shape[0]):
        ui = column_velocity(faces, u, position[i, 2])
        u_at_grain[i] = ui
        drag_one(i, ui, velocity, radius, inv_mass, fixed, rho_f, nu, c_inf, re_c, dt, fluid_force, beta)
        if feed_added_mass:
            velocity_change_x[i] += velocity[i, 0] - velocity_before[i, 0]
        if fixed[i] == 0:
            pc, pd = powers_one(i, contact_force, fluid_force, velocity, velocity_before, added_mass, dt)
            dc += pc
            dd += pd
    if prefix_work is None:
        deposit_grains(position, radius, fluid_force, beta, faces, area, phi_out, f_out, b_out)
    else:
        deposit_to_cells_prefix(position[:, 2], radius, fluid_force[:, 0], beta, faces, area, phi_out, f_out,
                                b_out, prefix_work)
    return dc, dd


@jit
def deposit_grains(position, radius, fluid_force, beta, faces, area, phi_out, f_out, b_out):
    """``deposit_to_cells`` reading z and F_x from the (N, 3) arrays (the same operations and order)."""
    inv_volume = inverse_cell_volumes(faces, 1.0 / area)
    for i in range(position.shape[0]):
        r = radius[i]
        v_sphere = (4.0 / 3.0) * math.pi * r * r * r
        deposit_sphere(position[i, 2], r, fluid_force[i, 0] / v_sphere, beta[i] / v_sphere, faces, inv_volume,
                       phi_out, f_out, b_out)
    return 0


@jit
def coupled_step_channel(position, velocity, velocity_before, contact_force, radius, inv_mass, fixed, added_mass,
                         faces, u, length, area, rho_f, nu, c_inf, re_c, dt, u_at_grain, fluid_force, beta,
                         phi_out, f_out, b_out, velocity_change_x, feed_added_mass):
    """``coupled_step_column`` for an x–z channel: u (nx, n_cells + 1), phi_out, f_out, b_out (nx, n_cells),
    length [d]; interpolation of ``interpolate_velocity_xz``, deposit of ``deposit_to_columns``."""
    n_columns = phi_out.shape[0]
    inv_volume = inverse_cell_volumes(faces, n_columns / area)
    dc = 0.0
    dd = 0.0
    for i in range(position.shape[0]):
        ui = channel_velocity(faces, u, length, position[i, 0], position[i, 2])
        u_at_grain[i] = ui
        drag_one(i, ui, velocity, radius, inv_mass, fixed, rho_f, nu, c_inf, re_c, dt, fluid_force, beta)
        if feed_added_mass:
            velocity_change_x[i] += velocity[i, 0] - velocity_before[i, 0]
        if fixed[i] == 0:
            pc, pd = powers_one(i, contact_force, fluid_force, velocity, velocity_before, added_mass, dt)
            dc += pc
            dd += pd
    for i in range(position.shape[0]):  # the deposit, a second pass (as in coupled_step_column)
        c = column_index(position[i, 0], length, n_columns)
        r = radius[i]
        v_sphere = (4.0 / 3.0) * math.pi * r * r * r
        deposit_sphere(position[i, 2], r, fluid_force[i, 0] / v_sphere, beta[i] / v_sphere, faces, inv_volume,
                       phi_out[c], f_out[c], b_out[c])
    return dc, dd
