"""NumPy brute-force references for the DEM kernels (written from the model, not from the kernels).

Everything is O(N^2) over all pairs i < j with the minimum-image convention in x (and y when width > 0).
Contact law (model_notes, "Contacts"; Cundall & Strack 1979):
  n = (x_j - x_i)/|x_j - x_i| (from i to j), overlap delta = r_i + r_j - |x_j - x_i|,
  v_c = v_i - v_j + (r_i w_i + r_j w_j) x n (contact-point velocity of i relative to j),
  F_n = k_n delta + 2 zeta sqrt(k_n m_ij) (v_c . n),  m_ij = 1/(1/m_i + 1/m_j) (glued: 1/m = 0),
  xi <- |xi| (xi - (xi.n) n)/|xi - (xi.n) n| + v_t dt,   F_t = -k_t xi - 2 zeta sqrt(k_t m_ij) v_t,
  |F_t| <= mu max(F_n, 0) (sliding: F_t scaled to the cap, xi = -(F_t + gamma_t v_t)/k_t; xi = 0 when the
  cap is 0, i.e. in the slightly attractive end of a damped contact),
  force on i = -F_n n + F_t, on j the opposite; torque on k = r_k n x F_t for both members.
Bottom wall z = 0: the same law with n = (0, 0, -1), m_ij = m_i, only for mobile grains.
"""
from __future__ import annotations

import math

import numpy as np


def minimum_image(d, length, width):
    """Apply the minimum-image convention to separation vectors d (..., 3)."""
    d = np.array(d, dtype=np.float64, copy=True)
    d[..., 0] -= length * np.round(d[..., 0] / length)
    if width > 0.0:
        d[..., 1] -= width * np.round(d[..., 1] / width)
    return d


def all_pairs(n):
    i, j = np.triu_indices(n, k=1)
    return i.astype(np.int64), j.astype(np.int64)


def brute_force_pairs(position, radius, fixed, length, width, skin):
    """Set of (i, j), i < j, with |x_j - x_i| < r_i + r_j + skin, excluding glued-glued pairs."""
    i, j = all_pairs(len(radius))
    d = minimum_image(position[j] - position[i], length, width)
    dist2 = np.einsum("pk,pk->p", d, d)
    cut = radius[i] + radius[j] + skin
    keep = (dist2 < cut * cut) & ~((fixed[i] != 0) & (fixed[j] != 0))
    return set(zip(i[keep].tolist(), j[keep].tolist()))


def _tangential(spring, vt, n, dt, k_t, gamma_t, cap):
    """Vectorised Cundall-Strack update; spring, vt, n (P, 3); gamma_t, cap (P,). Returns (F_t, spring)."""
    s_dot_n = np.einsum("pk,pk->p", spring, n)
    rotated = spring - s_dot_n[:, None] * n
    old = np.linalg.norm(spring, axis=1)
    new = np.linalg.norm(rotated, axis=1)
    scale = np.where(new > 0.0, old / np.where(new > 0.0, new, 1.0), 1.0)
    xi = rotated * scale[:, None] + vt * dt
    ft = -k_t * xi - gamma_t[:, None] * vt
    fmag = np.linalg.norm(ft, axis=1)
    slide = fmag > cap
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = np.where(slide, cap / np.where(fmag > 0.0, fmag, 1.0), 1.0)
    ft = ft * factor[:, None]
    xi = np.where(slide[:, None], -(ft + gamma_t[:, None] * vt) / k_t, xi)
    xi = np.where((slide & (cap <= 0.0))[:, None], 0.0, xi)  # no normal load: no stored spring
    return ft, xi


def pair_forces(position, velocity, omega, radius, inv_mass, fixed, length, width, dt, k_n, k_t, zeta,
                friction, springs=None):
    """Contact forces and torques of all touching pairs, (N, 3) each, plus the updated springs.

    springs: dict (i, j) -> spring (3,) before the step (missing = zero). Returns (force, torque, new_springs,
    overlaps) with new_springs and overlaps dicts over the touching pairs.
    """
    n_grains = len(radius)
    springs = {} if springs is None else springs
    i, j = all_pairs(n_grains)
    keep = ~((fixed[i] != 0) & (fixed[j] != 0))
    i, j = i[keep], j[keep]
    d = minimum_image(position[j] - position[i], length, width)
    dist = np.sqrt(np.einsum("pk,pk->p", d, d))
    touching = dist < radius[i] + radius[j]
    i, j, d, dist = i[touching], j[touching], d[touching], dist[touching]
    force = np.zeros((n_grains, 3))
    torque = np.zeros((n_grains, 3))
    if len(i) == 0:
        return force, torque, {}, {}
    n = d / dist[:, None]
    overlap = radius[i] + radius[j] - dist
    m_ij = 1.0 / (inv_mass[i] + inv_mass[j])
    w = radius[i][:, None] * omega[i] + radius[j][:, None] * omega[j]
    vc = velocity[i] - velocity[j] + np.cross(w, n)
    closing = np.einsum("pk,pk->p", vc, n)
    vt = vc - closing[:, None] * n
    fn = k_n * overlap + 2.0 * zeta * np.sqrt(k_n * m_ij) * closing
    gamma_t = 2.0 * zeta * np.sqrt(k_t * m_ij)
    cap = friction * np.maximum(fn, 0.0)
    spring = np.array([springs.get((a, b), np.zeros(3)) for a, b in zip(i.tolist(), j.tolist())]).reshape(-1, 3)
    ft, xi = _tangential(spring, vt, n, dt, k_t, gamma_t, cap)
    f_on_i = -fn[:, None] * n + ft
    lever = np.cross(n, ft)
    np.add.at(force, i, f_on_i)
    np.add.at(force, j, -f_on_i)
    np.add.at(torque, i, radius[i][:, None] * lever)
    np.add.at(torque, j, radius[j][:, None] * lever)
    keys = list(zip(i.tolist(), j.tolist()))
    return force, torque, dict(zip(keys, xi)), dict(zip(keys, overlap))


def wall_forces(position, velocity, omega, radius, inv_mass, fixed, dt, k_n, k_t, zeta, friction, wall_spring):
    """Force and torque (N, 3) of the flat bottom wall z = 0 on mobile grains, and the new wall springs."""
    n_grains = len(radius)
    force = np.zeros((n_grains, 3))
    torque = np.zeros((n_grains, 3))
    new_spring = np.zeros((n_grains, 3))
    overlap = radius - position[:, 2]
    idx = np.nonzero((fixed == 0) & (overlap > 0.0))[0]
    if len(idx) == 0:
        return force, torque, new_spring
    n = np.tile([0.0, 0.0, -1.0], (len(idx), 1))
    m = 1.0 / inv_mass[idx]
    vc = velocity[idx] + np.cross(omega[idx], radius[idx][:, None] * n)
    closing = np.einsum("pk,pk->p", vc, n)
    vt = vc - closing[:, None] * n
    fn = k_n * overlap[idx] + 2.0 * zeta * np.sqrt(k_n * m) * closing
    gamma_t = 2.0 * zeta * np.sqrt(k_t * m)
    ft, xi = _tangential(wall_spring[idx], vt, n, dt, k_t, gamma_t, friction * np.maximum(fn, 0.0))
    force[idx] = -fn[:, None] * n + ft
    torque[idx] = radius[idx][:, None] * np.cross(n, ft)
    new_spring[idx] = xi
    return force, torque, new_spring


def elastic_energy(position, radius, fixed, length, width, k_n):
    """Sum of 1/2 k_n delta^2 over touching grain pairs (glued-glued excluded) and grain-wall contacts."""
    i, j = all_pairs(len(radius))
    keep = ~((fixed[i] != 0) & (fixed[j] != 0))
    i, j = i[keep], j[keep]
    d = minimum_image(position[j] - position[i], length, width)
    overlap = np.maximum(radius[i] + radius[j] - np.sqrt(np.einsum("pk,pk->p", d, d)), 0.0)
    wall = np.where(fixed == 0, np.maximum(radius - position[:, 2], 0.0), 0.0)
    return 0.5 * k_n * (np.sum(overlap**2) + np.sum(wall**2))


def head_on_velocities(m1, m2, v1, v2, e):
    """Final velocities of a head-on collision with restitution e (momentum conserved)."""
    v_cm = (m1 * v1 + m2 * v2) / (m1 + m2)
    return v_cm - e * m2 / (m1 + m2) * (v1 - v2), v_cm + e * m1 / (m1 + m2) * (v1 - v2)


def sphere_slab_volume(z_center, radius, z_lo, z_hi):
    """Exact volume of spheres (arrays) between heights z_lo and z_hi."""
    a = np.clip(z_lo - z_center, -radius, radius)
    b = np.clip(z_hi - z_center, -radius, radius)
    return np.pi * (radius**2 * (b - a) - (b**3 - a**3) / 3.0)


def disk_band_area(z_center, radius, z_lo, z_hi):
    """Exact area of disks (centre heights z_center, radii) between heights z_lo and z_hi."""
    def primitive(x, r):  # area of the disk below height x relative to the centre, x in [-r, r]
        return x * np.sqrt(np.maximum(r * r - x * x, 0.0)) + r * r * np.arcsin(x / r)
    a = np.clip(z_lo - z_center, -radius, radius)
    b = np.clip(z_hi - z_center, -radius, radius)
    return primitive(b, radius) - primitive(a, radius)


def grain_mass(diameter):
    return math.pi / 6.0 * diameter**3
