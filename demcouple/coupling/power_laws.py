"""Per-grain laws of the every-step dissipation sums of paper Eq. (2) (diagnostics/dissipation.py).

They live in coupling/ (below diagnostics in the layers) so that the one-pass coupling kernel
(coupling/coupled_step.py) uses the same functions as ``diagnostics.dissipation.symmetric_power_sums``;
``demcouple.diagnostics.dissipation`` re-exports both names.
"""
from demcouple._jit import jit


@jit
def added_mass_force(added_mass, v, v_before, dt):
    """-m_a dv/dt [rho_p g~ d^3] of one velocity component over one step (m_a = C_a rho_f V; 0 when off)."""
    return -added_mass * (v - v_before) / dt


@jit
def symmetric_power(fx, fz, vx, vz):
    """F_(x v_z) = (F_x v_z + F_z v_x)/2, the symmetrised power of paper Eq. (2)."""
    return 0.5 * (fx * vz + fz * vx)
