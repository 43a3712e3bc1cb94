"""fluid/profile.py: the one τ_f(z) from the steady momentum balance, and the x-mean of a channel."""
import numpy as np
import pytest

from demcouple.fluid.grid import make_grid
from demcouple.fluid.profile import (ChannelProfile, FluidProfile, channel_mean_profile,
                                     shear_stress_from_momentum_balance)


def test_shear_stress_is_the_top_stress_minus_the_force_above():
    """Oracle: cell k's centre carries τ − Σ_{j>k} f_j Δz_j − ½ f_k Δz_k; the wall τ − Σ f Δz (global balance)."""
    faces = make_grid(20.0, dz_fine=0.1, z_fine_top=5.0, stretch=1.1)
    dz = np.diff(faces)
    rng = np.random.default_rng(3)
    f = rng.standard_normal(dz.size) * 0.01
    tau = 0.2
    tau_f = shear_stress_from_momentum_balance(faces, f, tau)
    oracle = np.array([tau - sum(f[j] * dz[j] for j in range(k + 1, dz.size)) - 0.5 * f[k] * dz[k]
                       for k in range(dz.size)])
    np.testing.assert_allclose(tau_f, oracle, rtol=0, atol=1e-14)
    assert tau_f[-1] == tau - 0.5 * f[-1] * dz[-1]
    assert tau_f[0] - 0.5 * f[0] * dz[0] == pytest.approx(tau - np.sum(f * dz), abs=1e-14)
    # rows of a time series: each row as on its own, bit for bit
    rows = np.stack([f, 2 * f, -f])
    out = shear_stress_from_momentum_balance(faces, rows, tau)
    for r, row in zip(out, rows):
        np.testing.assert_array_equal(r, shear_stress_from_momentum_balance(faces, row, tau))


def test_clear_water_stress_is_uniform():
    faces = np.linspace(0.0, 10.0, 11)
    np.testing.assert_array_equal(shear_stress_from_momentum_balance(faces, np.zeros(10), 0.3), np.full(10, 0.3))


def test_channel_mean_profile_averages_the_columns():
    faces = np.linspace(0.0, 4.0, 5)
    nx = 3
    u = np.arange(nx * 5, dtype=float).reshape(nx, 5)
    phi = np.linspace(0.0, 0.5, nx * 4).reshape(nx, 4)
    ch = ChannelProfile(x=np.arange(nx) + 0.5, z=faces, u=u, w=np.zeros_like(u), u_equilibrium=u,
                        l_m=2 * u, phi=phi, iterations=7, change=0.25)
    f = np.ones((nx, 4)) * np.array([[1.0], [2.0], [3.0]])
    p = channel_mean_profile(ch, f, 0.1)
    assert isinstance(p, FluidProfile)
    np.testing.assert_array_equal(p.u, u.mean(axis=0))
    np.testing.assert_array_equal(p.l_m, 2 * u.mean(axis=0))
    np.testing.assert_array_equal(p.phi, phi.mean(axis=0))
    np.testing.assert_array_equal(p.tau_f, shear_stress_from_momentum_balance(faces, f.mean(axis=0), 0.1))
    assert (p.iterations, p.residual) == (7, 0.25)
    assert p.z is not faces and np.array_equal(p.z, faces)


def test_old_import_paths_still_work():
    from demcouple.coupling.backends import FluidProfile as a, FluidSolverError as b
    from demcouple.fluid.profile import FluidSolverError
    from demcouple.simulation import channel_mean_profile as c

    assert a is FluidProfile and b is FluidSolverError and c is channel_mean_profile
