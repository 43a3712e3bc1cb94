"""On-the-fly diagnostics that need every DEM step (read-only on the state).

The dissipation rates of paper Eq. (2), D^c = (1/Δ) <Σ_i F^ci_(x v_z)> and D^d = (1/Δ) <Σ_i F^di_(x v_z)>
(symmetrised: F_(x v_z) = (F_x v_z + F_z v_x)/2), are dominated by collisions that last ~t_c, so snapshots
every 0.5 time units sample them too sparsely to test ½ Q* = D^c* + D^d* to 5 % (docs/results/README.md).
They are summed here at every step and written as interval means to the time series; ``energy_balance_residual``
(diagnostics/energy_balance.py) is the balance of Eq. (2) formed from them (summary.json and postprocess use
this one formula).
"""
from demcouple._jit import jit
from demcouple.coupling.power_laws import added_mass_force, symmetric_power  # noqa: F401 (re-exported)
from demcouple.diagnostics.energy_balance import energy_balance_residual, eq2_power_input  # noqa: F401 (re-exported)


@jit
def symmetric_power_sums(contact_force, fluid_force, velocity, velocity_before, fixed, added_mass, dt):
    """(Σ F^c_(x v_z), Σ F^d_(x v_z)) over mobile grains [rho_p g~ d^3 sqrt(g~ d)], end-of-step velocities.

    The fluid force includes the added-mass force -m_a dv/dt (m_a = C_a rho_f V, 0 when off), so that
    m dv/dt = F^c + m g + F^d with the grain mass m, as in the paper's derivation of Eq. (2).
    contact_force, fluid_force, velocity, velocity_before (N, 3); fixed (N,) uint8; added_mass (N,).
    """
    dc = 0.0
    dd = 0.0
    for i in range(velocity.shape[0]):
        if fixed[i] != 0:
            continue
        vx = velocity[i, 0]
        vz = velocity[i, 2]
        fdx = fluid_force[i, 0] + added_mass_force(added_mass[i], vx, velocity_before[i, 0], dt)
        fdz = fluid_force[i, 2] + added_mass_force(added_mass[i], vz, velocity_before[i, 2], dt)
        dc += symmetric_power(contact_force[i, 0], contact_force[i, 2], vx, vz)
        dd += symmetric_power(fdx, fdz, vx, vz)
    return dc, dd
