"""Particle state as a structure of arrays (no physics here).

All arrays are float64 (or uint8 flags) in the paper's internal units: d = rho_p = g~ = 1.
Glued grains have ``fixed = 1`` and zero inverse mass and inertia, so the integrator leaves them in place.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Box:
    """Periodic box. ``width = 0`` means no periodicity in y (quasi-2D slab)."""

    length: float  # [d] periodic in x
    width: float  # [d] periodic in y when > 0 (3D); 0 for quasi-2D
    height: float  # [d] reflective top wall; the bottom wall is z = 0


@dataclass
class ParticleState:
    """Positions, velocities, spins and per-grain constants of N spheres.

    Shapes: vectors (N, 3), scalars (N,). ``inv_mass`` is the inverse of the *inertial* mass, which
    includes the added mass C_a rho_f V when that force is active; ``mass`` is the grain mass rho_p V.
    """

    position: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inv_mass: np.ndarray
    inv_inertia: np.ndarray
    fixed: np.ndarray
    box: Box
    force: np.ndarray = field(init=False)
    torque: np.ndarray = field(init=False)

    def __post_init__(self):
        n = self.radius.shape[0]
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))

    @property
    def n(self) -> int:
        return int(self.radius.shape[0])

    @property
    def n_mobile(self) -> int:
        return int(self.n - np.count_nonzero(self.fixed))

    @classmethod
    def from_arrays(cls, position, radius, fixed, box: Box, velocity=None, omega=None,
                    added_mass_ratio: float = 0.0) -> "ParticleState":
        """Build a state; ``added_mass_ratio`` = C_a rho_f / rho_p (0 when added mass is off)."""
        position = np.ascontiguousarray(position, dtype=np.float64)
        radius = np.ascontiguousarray(radius, dtype=np.float64)
        fixed = np.ascontiguousarray(fixed, dtype=np.uint8)
        n = radius.shape[0]
        # r*r*r, not r**3: NumPy's power dispatches to CPU-specific code (AVX-512 vs AVX2 round differently;
        # ARCHITECTURE.md, "Reproducibility across machines")
        mass = (4.0 / 3.0) * math.pi * (radius * radius * radius)
        mobile = fixed == 0
        inv_mass = np.where(mobile, 1.0 / (mass * (1.0 + added_mass_ratio)), 0.0)
        inv_inertia = np.where(mobile, 1.0 / (0.4 * mass * radius**2), 0.0)
        return cls(
            position=position,
            velocity=np.zeros((n, 3)) if velocity is None else np.ascontiguousarray(velocity, dtype=np.float64),
            omega=np.zeros((n, 3)) if omega is None else np.ascontiguousarray(omega, dtype=np.float64),
            radius=radius, mass=mass, inv_mass=inv_mass, inv_inertia=inv_inertia, fixed=fixed, box=box,
        )

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy of the mobile grains [rho_p g~ d^4]."""
        mobile = self.fixed == 0
        inertia = 0.4 * self.mass * self.radius**2
        return float(0.5 * np.sum(self.mass[mobile] * np.sum(self.velocity[mobile] ** 2, axis=1))
                     + 0.5 * np.sum(inertia[mobile] * np.sum(self.omega[mobile] ** 2, axis=1)))
