"""OpenFOAM x-z channel (solve_2d): a uniform bed reproduces the 1D column; a bed bump accelerates the flow."""

import numpy as np
import pytest

from openfoam_support import (GA, NU, OPENFOAM_MARKS, RHO_F, S, TAU, THETA, U_STAR,  # noqa: F401
                              porous_bump_inputs)

pytestmark = OPENFOAM_MARKS
L = 40.0


def _channel(tmp_path, nx, h):
    from demcouple.coupling.openfoam import OpenFOAMFluid
    from demcouple.fluid.grid import make_grid

    faces = make_grid(20.0, dz_fine=0.1, z_fine_top=8.0, stretch=1.1)
    z = 0.5 * (faces[1:] + faces[:-1])
    x = (np.arange(nx) + 0.5) * L / nx
    zb = 5.0 + h * np.cos(np.pi * (x - L / 2) / L) ** 2      # crest h above the trough at x = L/2
    phi = 0.6 * 0.5 * (1.0 - np.tanh((z[None, :] - zb[:, None]) / 0.5))
    B = 10.0 * 18.0 * NU * RHO_F * phi / (1.0 - phi) ** 3.1
    # per-column closure: a smooth, resolved bed shape (the default x-mean closure is for grain-scale bed noise)
    of = OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp_path, nx=nx, lx=L, max_iterations=3000,
                                       closure_filter=1)
    u = np.zeros((nx, faces.size))
    for _ in range(6):   # fixed bed: f = B u_prev
        prof = of.solve_2d(phi, B * 0.5 * (u[:, 1:] + u[:, :-1]), B)
        u = prof.u
    return faces, x, zb, phi, B, prof


def test_uniform_bed_reproduces_the_1d_column(tmp_path):
    from demcouple.coupling.backends import BuiltinFluid

    faces, _, _, phi, B, prof = _channel(tmp_path, 4, 0.0)
    bi = BuiltinFluid.from_parameters(RHO_F, NU, TAU, faces, tolerance=1e-12)
    ub = np.zeros(faces.size)
    for _ in range(6):
        ub = bi.solve(phi[0], B[0] * 0.5 * (ub[1:] + ub[:-1]), B[0]).u
    assert np.ptp(prof.u, axis=0).max() < 1e-8 * U_STAR         # no x variation (measured 3e-11)
    assert np.abs(prof.w).max() < 1e-8 * U_STAR
    # measured 8e-14 u* (1 SIMPLE iteration in the last call); 1.4e-4 u* before the consistent drag (the
    # lumped B_j (u_j - u_prev,j) of the first version, not the U relaxation 0.9 as first thought)
    assert np.abs(prof.u - ub[None, :]).max() < 1e-9 * U_STAR


def test_bump_accelerates_the_flow_over_the_crest(tmp_path):
    """A 1.5 d bump (cos^2, wavelength 40 d) on a porous bed under a 15 d deep flow driven by the top stress.

    Expectation: over the crest the flow at a given height above the local bed is faster than over the
    trough (sign), by less than the depth-limited continuity bound H/(H - h) - 1 = 11 % at the top and by
    more near the bed, where the crest sits in faster fluid (the trough is sheltered). The case's top is open
    (p = 0, zero-gradient U), so the column flux is not exactly conserved (measured 1.2 %) and the inviscid
    estimate is an upper bound for the top, not a target. Measured: u(z_b + 2)/.. = 1.937, u(z_b + 4)/.. = 1.242,
    u_top ratio 1.0016 (the same with residual 1e-12; 1.941, 1.241, 1.0014 before the 2D predictor: a run
    started from u_prev stopped on the residual 1e-9 before the slow modes of the relaxed SIMPLE had gone)."""
    faces, x, zb, _, _, prof = _channel(tmp_path, 20, 1.5)
    ic, it = int(np.argmin(np.abs(x - L / 2))), 0
    ratio = {dz: np.interp(zb[ic] + dz, faces, prof.u[ic]) / np.interp(zb[it] + dz, faces, prof.u[it])
             for dz in (2.0, 4.0)}
    assert ratio[2.0] > ratio[4.0] > 1.05
    assert ratio[4.0] < 1.6
    top = prof.u[ic, -1] / prof.u[it, -1]
    assert 1.0 < top < (faces[-1] - zb[it]) / (faces[-1] - zb[ic])
    assert prof.change < 1e-3                                    # the calls have converged


def _resume_inputs(faces, nx):
    """A porous bed with a 1.5 d bump (the test above), per column; f = B ū_prev follows each column's u_prev."""
    return porous_bump_inputs(faces, nx, L)


@pytest.mark.parametrize("rre_interval", [250, 50])   # 250: one plain run of 150; 50: 3 snapshots + RRE
def test_channel_resume_from_its_state_is_bit_identical(tmp_path, rre_interval):
    """Three calls in one backend against: one call, ``state_dict`` (the checkpoint), a second call with other
    inputs (the run went on past the checkpoint and was killed, so the case's latest time directory is newer),
    then a new backend on the same case, ``load_state_dict`` and calls 2 and 3. The calls stop at 150 SIMPLE
    iterations (not converged), so everything OpenFOAM restarts from matters: U (with w), p, the face flux phi,
    the laminar ν_OF (lowered in this stiff bed), and the last call's local-equilibrium columns (the start
    u_eq + (u_prev − u_eq,prev)). Per-column closure (closure_filter 1): the x-mean closure over this resolved
    bump diverges from the first call (u ~ 600 u*). Before the fix the first call after the resume differed
    (the state held u only). With rre_interval 50 each call is one run of 3 snapshots and their extrapolation
    (written back as U: the checkpointed time directory holds it)."""
    from demcouple.coupling.openfoam import OpenFOAMFluid
    from demcouple.fluid.grid import make_grid

    nx = 4
    faces = make_grid(15.0, dz_fine=0.2, z_fine_top=8.0, stretch=1.15)
    phi, B = _resume_inputs(faces, nx)

    def backend(run_dir):
        return OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, run_dir, nx=nx, lx=L, max_iterations=150,
                                             residual=1e-14, closure_filter=1, rre_interval=rre_interval)

    def call(of, scale=1.0):
        u = of.last_u if of.last_u is not None else np.zeros((nx, faces.size))
        return of.solve_2d(phi, scale * B * 0.5 * (u[:, 1:] + u[:, :-1]), scale * B)

    ref = backend(tmp_path / "ref")
    ref_u = [call(ref).u for _ in range(3)]
    run = backend(tmp_path / "run")
    call(run)
    state = {k: np.array(v) for k, v in run.state_dict().items()}   # what the checkpoint stores
    call(run, scale=1.3)                                             # past the checkpoint, then killed
    again = backend(tmp_path / "run")
    again.load_state_dict(state)
    for i in (1, 2):
        prof = call(again)
        assert prof.iterations == 150
        assert np.isfinite(again.last_rre_step) == (rre_interval == 50)   # extrapolated, or one plain run
        assert np.abs(prof.w).max() > 1e-6 * U_STAR                  # a real 2D flow
        np.testing.assert_array_equal(prof.u, ref_u[i], err_msg=f"call {i + 1} after the resume")
