"""Velocity Verlet for translation and rotation, split around the force evaluation.

One DEM step (see Simulation.run):
  1. ``kick_drift``:  v += dt/2 a,  omega += dt/2 T/I,  x += dt v   (a = F inv_m + g_i)
  2. forces at the new positions (contacts use the half-step velocities)
  3. ``kick``:        v += dt/2 a,  omega += dt/2 T/I
  4. fluid forces, applied as an implicit (backward-Euler) drag relaxation, see coupling/fluid_forces.py.
Without drag and damping the scheme is symplectic and second order. Gravity enters as the force m g
(m the grain mass) divided by the inertial mass, so added mass slows every acceleration alike.
"""
from demcouple._jit import jit, jit_parallel, prange


@jit
def half_kick(i, force, torque, mass, inv_mass, inv_inertia, gravity, dt, k):
    """Velocity and spin increments of grain i, component k, over dt/2: (F inv_m + m g inv_m, T/I) dt/2."""
    dv = 0.5 * dt * inv_mass[i] * (force[i, k] + mass[i] * gravity[k])
    dw = 0.5 * dt * inv_inertia[i] * torque[i, k]
    return dv, dw


@jit_parallel
def kick_drift(position, velocity, omega, force, torque, mass, inv_mass, inv_inertia, fixed, gravity, dt,
               length, width, height, radius, velocity_predicted, omega_predicted):
    """Half kick then drift; wraps x (and y when width > 0) and reflects at the top wall z = height.

    gravity (3,) [g~]: (g sin(alpha), 0, -cos(alpha)) in internal units (net of buoyancy vertically).
    Also writes the predicted end-of-step velocities v_half + dt/2 a(t) (and spins), which the velocity-
    dependent contact forces (dashpot, tangential spring) use: with the half-step velocity instead, the
    restitution has an O(dt) error (3 % for e = 0.5 at dt = t_c/20); with the prediction it is O(dt^2).
    Returns the number of grains reflected at the top wall in this step (top-wall contacts).
    """
    n = position.shape[0]
    top_hits = 0
    for i in prange(n):
        if fixed[i] != 0:
            continue
        for k in range(3):
            dv, dw = half_kick(i, force, torque, mass, inv_mass, inv_inertia, gravity, dt, k)
            velocity[i, k] += dv
            omega[i, k] += dw
            velocity_predicted[i, k] = velocity[i, k] + dv
            omega_predicted[i, k] = omega[i, k] + dw
            position[i, k] += dt * velocity[i, k]
        x = position[i, 0]
        if x < 0.0 or x >= length:
            position[i, 0] = x - length * (x // length)
        if width > 0.0:
            y = position[i, 1]
            if y < 0.0 or y >= width:
                position[i, 1] = y - width * (y // width)
        top = height - radius[i]
        if position[i, 2] > top:
            top_hits += 1
            position[i, 2] = 2.0 * top - position[i, 2]
            if velocity[i, 2] > 0.0:
                velocity[i, 2] = -velocity[i, 2]
                velocity_predicted[i, 2] = -velocity_predicted[i, 2]
    return top_hits


@jit_parallel
def kick(velocity, omega, force, torque, mass, inv_mass, inv_inertia, fixed, gravity, dt):
    """Second half kick: v += dt/2 (F inv_m + m g inv_m), omega += dt/2 T/I (mobile grains only)."""
    n = velocity.shape[0]
    for i in prange(n):
        if fixed[i] != 0:
            continue
        for k in range(3):
            dv, dw = half_kick(i, force, torque, mass, inv_mass, inv_inertia, gravity, dt, k)
            velocity[i, k] += dv
            omega[i, k] += dw
