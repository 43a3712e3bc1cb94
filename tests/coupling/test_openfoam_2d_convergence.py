"""The x–z channel's stop rule (issue 12 item 7): simpleFoam runs with snapshots, their reduced rank extrapolation
(RRE), stopped when an extrapolation moves U by less than CHANNEL_TOLERANCE u*, end within that tolerance of the
fully converged answer; and the extrapolation itself is exact for a linear iteration."""

import numpy as np

from openfoam_support import NU, OPENFOAM_MARKS, RHO_F, TAU, U_STAR, porous_bump_inputs

from demcouple.coupling.openfoam.extrapolation import rre_limit

L = 40.0


def test_rre_limit_is_exact_for_a_linear_iteration_with_few_slow_modes():
    rng = np.random.default_rng(3)
    n = 30
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    # per snapshot (chunk of iterations): three slow modes (the channel's: ~0.9 per 250 iterations), the rest gone
    rates = np.concatenate([[0.95, 0.8, 0.5], np.full(n - 3, 0.0)])
    G = Q @ np.diag(rates) @ Q.T
    fixed = rng.normal(size=n)
    x = fixed + Q[:, :3] @ rng.normal(size=3)   # the error lies in the slow modes
    snaps = [x]
    for _ in range(4):
        x = G @ (x - fixed) + fixed
        snaps.append(x)
    assert np.abs(snaps[-1] - fixed).max() > 0.1                     # plain iterates: far off
    assert np.abs(rre_limit(snaps) - fixed).max() < 1e-6


def _bump_inputs(faces, nx):
    return porous_bump_inputs(faces, nx, L)


def _needs_openfoam(test):
    for mark in OPENFOAM_MARKS:
        test = mark(test)
    return test


@_needs_openfoam
def test_stop_rule_ends_within_its_tolerance_of_the_converged_answer(tmp_path):
    """Three calls on a porous bed with a 1.5 d bump (f = B ū_prev per column, the channel tests' bed), 4 columns:
    the default solver (GAMG, RRE every RRE_INTERVAL iterations, stop at CHANNEL_TOLERANCE) against plain SIMPLE
    runs of the same case converged to the residual 1e-12 (no extrapolation, up to 40000 iterations), each
    call from its own previous answer."""
    from demcouple.coupling.openfoam import OpenFOAMFluid
    from demcouple.constants import CHANNEL_TOLERANCE
    from demcouple.fluid.grid import make_grid

    nx = 4
    faces = make_grid(15.0, dz_fine=0.2, z_fine_top=8.0, stretch=1.15)
    phi, B = _bump_inputs(faces, nx)

    def calls(of):
        out = []
        for _ in range(3):
            u = of.last_u if of.last_u is not None else np.zeros((nx, faces.size))
            out.append(of.solve_2d(phi, B * 0.5 * (u[:, 1:] + u[:, :-1]), B))
        return out

    common = dict(nx=nx, lx=L, closure_filter=1, timeout_s=600.0)
    new = calls(OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp_path / "new", residual=1e-7, **common))
    ref = calls(OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp_path / "ref", residual=1e-12,
                                              max_iterations=40000, rre_interval=0, p_solver_2d="PCG", **common))
    for i, (a, b) in enumerate(zip(new, ref)):
        print(f"call {i + 1}: iterations {a.iterations} / {b.iterations}, "
              f"max|u - u_ref| = {np.abs(a.u - b.u).max() / U_STAR:.1e} u*")
        assert b.iterations < 40000                                   # the reference converged
        assert np.abs(a.u - b.u).max() < CHANNEL_TOLERANCE * U_STAR, f"call {i + 1}"
        assert a.iterations < b.iterations
