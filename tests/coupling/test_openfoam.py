"""OpenFOAM backend (Debian's openfoam v1912): agreement with the built-in column, balances, failures."""
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from openfoam_support import GA, NU, OPENFOAM_MARKS, RHO_F, S, TAU, THETA, U_STAR  # noqa: F401

pytestmark = OPENFOAM_MARKS


@pytest.fixture(scope="module")
def faces():
    from demcouple.fluid.grid import make_grid

    return make_grid(50.0, dz_fine=0.05, z_fine_top=5.0, stretch=1.1)


def _backends(faces, tmp_path, **kw):
    from demcouple.coupling.backends import BuiltinFluid
    from demcouple.coupling.openfoam import OpenFOAMFluid

    of = OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp_path, **kw)
    bi = BuiltinFluid.from_parameters(RHO_F, NU, TAU, faces, tolerance=1e-12)
    return of, bi


def _intercept(z, u, lo=30.0, hi=200.0):
    zp = z * U_STAR / NU
    sel = (zp > lo) & (zp < hi)
    return float(np.mean(u[sel] / U_STAR - np.log(zp[sel]) / 0.4))


def test_clear_water_matches_builtin_from_a_perturbed_start(faces, tmp_path):
    of, bi = _backends(faces, tmp_path, predictor="picard")
    n = faces.size - 1
    zero = np.zeros(n)
    ref = bi.solve(zero, zero, zero)
    of.load_state_dict({"z_faces": faces, "u": 0.9 * ref.u})   # OpenFOAM must do the converging itself
    prof = of.solve(zero, zero, zero)
    assert of.last_picard > 1
    assert np.abs(prof.u - ref.u).max() < 1e-3 * U_STAR
    assert abs(_intercept(faces, prof.u) - _intercept(faces, ref.u)) < 0.1
    assert np.allclose(prof.tau_f, TAU, rtol=1e-12)
    # case hygiene: one time directory, phi written there, marker last
    from demcouple.coupling import exchange_format as xf

    times = xf.time_directories(of.case_dir)
    assert len(times) == 1 and (times[0][1] / "alpha.particles").is_file()
    assert xf.read_step_marker(of.case_dir)["state"] == "solved"


def test_fixed_bed_matches_builtin_and_balances(faces, tmp_path):
    of, bi = _backends(faces, tmp_path)
    z = 0.5 * (faces[1:] + faces[:-1])
    phi = 0.6 * 0.5 * (1.0 - np.tanh((z - 5.0) / 0.5))
    B = 10.0 * 18.0 * NU * RHO_F * phi / (1.0 - phi) ** 3.1
    n = z.size
    u_b = bi.solve(np.zeros(n), np.zeros(n), np.zeros(n)).u
    of.load_state_dict({"u": u_b})
    u_o = u_b.copy()
    for _ in range(4):  # grains at rest: f = B (u_prev - 0), same sequence for both backends
        u_b = bi.solve(phi, B * 0.5 * (u_b[1:] + u_b[:-1]), B).u
        prof = of.solve(phi, B * 0.5 * (u_o[1:] + u_o[:-1]), B)
        u_o = prof.u
    assert np.abs(u_o - u_b).max() < 1e-3 * U_STAR
    # discrete momentum balance with (1 - phi), from OpenFOAM's velocities alone
    h = np.diff(faces)
    g = np.diff(u_o) / h
    lc = 0.5 * (prof.l_m[1:] + prof.l_m[:-1])
    tau_f = RHO_F * (1.0 - phi) * (NU + lc ** 2 * np.abs(g)) * g
    f_now = 0.5 * h * B * 0.5 * (u_o[1:] + u_o[:-1])      # half-cell shares of the drag at u = u_prev
    lumped = f_now.copy()
    lumped[:-1] += f_now[1:]
    res = np.append(tau_f[1:] - tau_f[:-1], TAU - tau_f[-1]) - lumped
    # u_prev of the last call is the previous profile: the residual is the B (u - u_prev) term
    assert np.abs(res).max() < 1e-4 * TAU
    assert tau_f[0] < 0.2 * TAU   # the bed takes most of the stress


MOVING_BED = Path(__file__).resolve().parent / "data" / "moving_bed_inputs.npz"


def _consistent_residual(faces, d, i, u, l_m):
    """Node balances of the built-in discretisation (consistent drag, ½ of each cell's F to each node) / τ."""
    h = np.diff(faces)
    g = np.diff(u) / h
    lc = 0.5 * (l_m[1:] + l_m[:-1])
    t = d["rho_f"] * np.maximum(1.0 - d["phi"][i], 1e-3) * (d["nu"] + lc ** 2 * np.abs(g)) * g
    up = d["u_prev"][i]
    F = h * (d["f"][i] + d["B"][i] * 0.5 * ((u[1:] + u[:-1]) - (up[1:] + up[:-1])))
    share = 0.5 * F
    share[:-1] += 0.5 * F[1:]
    return (np.append(t[1:] - t[:-1], d["tau"] - t[-1]) - share) / d["tau"]


@pytest.mark.parametrize("predictor", ["newton", "picard"])
def test_moving_bed_inputs_match_builtin(tmp_path, predictor):
    """(φ, f, B, u_prev) of two calls of a real mobile-bed run (data/make_moving_bed_inputs.py), solved offline.

    Here u differs from u_prev by 0.3–0.8 u*, so the form of the drag's B (u − u_prev) term matters. The
    built-in solver gives each node half of each neighbouring cell's B (ū − ū_prev) (a consistent, tridiagonal
    drag); OpenFOAM's porosity term is diagonal only. Before the fix OpenFOAM had the lumped B_j (u_j − u_prev,j)
    and came out 2.4e-3 and 1.2e-2 u* from the built-in (converged Picard loop, ~12 runs per call). Now the
    difference (a divergence of ¼Δz B (u_k+1 − u_k)) is in the face viscosities and the explicit part is the
    consistent drag of u_prev: measured 1e-12 u* (newton predictor, 1 run) and 2e-7 u* (picard, OpenFOAM alone,
    ~17 runs)."""
    from demcouple.coupling.openfoam import OpenFOAMFluid
    from demcouple.fluid.mixing_length import MixingLengthColumn

    d = {k: (v.item() if v.ndim == 0 else v) for k, v in np.load(MOVING_BED).items()}
    faces = d["faces"]
    u_star = np.sqrt(d["tau"] / d["rho_f"])
    column = MixingLengthColumn(faces, d["rho_f"], d["nu"], d["tau"], d["kappa"], d["R_c"], tolerance=1e-13,
                                max_iterations=400)
    of = OpenFOAMFluid.from_parameters(d["rho_f"], d["nu"], d["tau"], faces, tmp_path, kappa=d["kappa"],
                                       R_c=d["R_c"], predictor=predictor, picard_max=40, picard_tolerance=1e-8)
    calls = range(len(d["call"])) if predictor == "newton" else [0]
    for i in calls:
        args = d["phi"][i], d["f"][i], d["B"][i]
        ref = column.solve(*args, u_prev=d["u_prev"][i], initial=d["u_prev"][i])
        assert np.abs(ref.u - d["u"][i]).max() < 1e-6 * u_star          # the run's own solve (tolerance 1e-10)
        assert np.abs(d["u"][i] - d["u_prev"][i]).max() > 0.1 * u_star   # a moving bed: u_prev is far from u
        of.load_state_dict({"u": d["u_prev"][i]})
        prof = of.solve(*args)
        err = np.abs(prof.u - ref.u).max() / u_star
        assert err < (1e-9 if predictor == "newton" else 1e-5), f"call {d['call'][i]}: {err:.2e} u*"
        if predictor == "newton":
            assert of.last_picard == 1                 # OpenFOAM confirms the prediction in one run
        assert np.abs(_consistent_residual(faces, d, i, prof.u, prof.l_m)).max() < 1e-7   # 1e-12, 1e-8


def test_smagorinsky_clear_water_log_law(faces, tmp_path):
    of, bi = _backends(faces, tmp_path, closure="smagorinsky", picard_max=3)
    n = faces.size - 1
    prof = of.solve(np.zeros(n), np.zeros(n), np.zeros(n))
    # van Driest (A+ = 26) gives B ~ 5.2 against Duran's ~ 5.0 at high z+; here only a loose check
    assert abs(_intercept(faces, prof.u) - 5.2) < 0.6


def test_missing_openfoam_gives_install_hint(tmp_path, monkeypatch):
    from demcouple.coupling.openfoam import OpenFOAMFluid, OpenFOAMNotFoundError

    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(OpenFOAMNotFoundError, match="apt-get install openfoam.*WM_PROJECT_DIR"):
        OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, np.linspace(0, 10, 11), tmp_path)


def test_solver_crash_reports_log_tail(faces, tmp_path):
    from demcouple.coupling.openfoam import OpenFOAMSolverError

    of, _ = _backends(faces, tmp_path)
    schemes = of.case_dir / "system" / "fvSchemes"
    schemes.write_text(schemes.read_text().replace("Gauss upwind faceDir corrected", "Gauss noSuchScheme corrected"))
    n = faces.size - 1
    with pytest.raises(OpenFOAMSolverError) as err:
        of.solve(np.zeros(n), np.zeros(n), np.zeros(n))
    assert "FOAM FATAL ERROR" in err.value.log_tail
    assert 1 < len(err.value.log_tail.splitlines()) <= 20
    assert of.last_u is None   # the backend's state is untouched


def test_template_allrun_runs_in_a_copy(tmp_path):
    from demcouple.coupling.openfoam import TEMPLATE_DIR, find_openfoam

    case = tmp_path / "case"
    shutil.copytree(TEMPLATE_DIR, case)
    env = find_openfoam()
    subprocess.run(["sh", str(case / "Allrun")], env=env, check=True, capture_output=True, timeout=60)
    assert "End" in (case / "log.simpleFoam").read_text()
    subprocess.run(["sh", str(case / "Allclean")], env=env, check=True, timeout=60)
    assert (case / "0.orig").is_dir() and not (case / "constant" / "polyMesh").exists()
    assert not os.path.exists(TEMPLATE_DIR / "log.simpleFoam")


# ------------------------------------------------------------------------------------------ coupled run
COUPLED_SCENE = {
    "physics": {"s": 2.65, "Ga": 50.0, "Theta": 0.2},
    "domain": {"dims": "quasi2d", "length": 20.0, "bed_layers": 5.0, "height": 30.0},
    "run": {"duration": 60.0, "snapshot_interval": 0.0, "vtk_interval": 0.0, "fluid_output_interval": 0.0,
            "checkpoint_interval": 0.0, "timeseries_interval": 0.1},
    # a coarser column than the default (dz = 0.1, fine layer to 8 d above the bed estimate, 1.1 stretch:
    # 169 cells) and a long coupling interval (500 steps = 0.56 time units), the same for both backends.
    # n_cells = the scene grid's own count, so OpenFOAM gets exactly the built-in grid (the first version had
    # 112: a resampled, coarser grid, i.e. a different discretisation; asserted in the test)
    "fluid": {"coupling_interval": 500, "grid_dz": 0.1, "grid_fine_height": 8.0, "grid_stretch": 1.1,
              "openfoam": {"n_cells": 169}},
}


STEADY_FROM = 25.0  # [sqrt(d/g~)] after the spin-up of this 5-layer slab (Q* flat from ~20, measured)


def _coupled(backend, run_dir, bed_cache, duration=None):
    import copy
    import time

    from demcouple import api
    from demcouple.scene import scene_from_dict

    d = copy.deepcopy(COUPLED_SCENE)
    d["fluid"]["backend"] = backend
    d["run"]["bed_cache"] = str(bed_cache)
    if duration is not None:
        d["run"]["duration"] = float(duration)
    scene = scene_from_dict(d)
    sim = api.prepare(scene, run_dir)
    calls = []
    solve = sim.fluid.solve

    def timed(*args):
        t0 = time.perf_counter()
        out = solve(*args)
        calls.append(time.perf_counter() - t0)
        return out

    sim.fluid.solve = timed
    sim.run()
    summary = sim.summary()
    sim.close()
    return sim, summary, np.array(calls)


def test_coupled_fluvial_run_follows_the_builtin_trajectory(tmp_path):
    """Same settled bed, seed, grid and coupling interval: the coupled run with OpenFOAM is the built-in run.

    The two backends solve the same discrete column (1e-12 u* apart per call), so Q*(t) of the two runs is
    identical until the grains' chaos has amplified that round-off: measured |dQ*| <= 3e-9 up to t = 1.5
    (2.7 coupling intervals) and 1.4e-4 (0.1 %) up to t = 3. Before the consistent drag (1e-3-3e-2 u* per call)
    they were 3.9e-3 apart by t = 1.5 and 1.1e-2 (9 %) by t = 3, at 1.7 s and ~8 OpenFOAM runs per call.
    A Q* comparison of the steady states (t >= 25 of a 60-unit run) is a comparison of two independent
    realisations: their spread is 8 % of Q* per run for either backend (benchmarks/openfoam_q_ensemble.py,
    docs/openfoam.md), larger than the block-averaging error of one run suggests; so it is not asserted here."""
    sb, _, _ = _coupled("builtin", tmp_path / "builtin", tmp_path / "beds", duration=3.0)
    so, _, calls = _coupled("openfoam", tmp_path / "openfoam", tmp_path / "beds", duration=3.0)
    assert np.array_equal(sb.fluid.z_faces, so.fluid.z_faces)   # the same discrete column
    qb, qo = np.asarray(sb.series["Q_star"]), np.asarray(so.series["Q_star"])
    t = np.asarray(sb.series["t"])
    assert qb.size == qo.size and np.array_equal(t, np.asarray(so.series["t"]))
    dq = np.abs(qb - qo)
    print(f"\n|dQ*| max {dq[t <= 1.5].max():.1e} (t <= 1.5), {dq[t <= 3.0].max():.1e} (t <= 3); Q* ~ {qb.mean():.3f}; "
          f"OpenFOAM per call: median {np.median(calls):.3f} s over {calls.size} calls, {so.fluid.runs} runs")
    assert qb[t >= 0.5].min() > 0.05                    # the bed moves (Q* ~ 0.12-0.14 here)
    assert dq[t <= 1.5].max() < 1e-6 * qb.max()
    assert dq[t <= 3.0].max() < 0.01 * qb.max()
    assert so.fluid.runs == calls.size                   # one OpenFOAM run per call (the prediction holds)


def test_column_resume_from_its_state_is_bit_identical(faces, tmp_path):
    """The 1D column resumed from ``state_dict`` after a call past the checkpoint (with a stiffer bed, which
    lowers the laminar ν_OF further) continues bit for bit: the state holds ν_OF (k = Γ − ν_OF) and the case's
    latest time directory. Before the fix the resumed backend derived ν_OF afresh from the next call and its
    profiles differed in the last bits."""
    from demcouple.coupling.openfoam import OpenFOAMFluid

    z = 0.5 * (faces[1:] + faces[:-1])
    phi = 0.6 * 0.5 * (1.0 - np.tanh((z - 5.0) / 0.5))
    B = 10.0 * 18.0 * NU * RHO_F * phi / (1.0 - phi) ** 3.1

    def call(of, scale=1.0):
        u = of.last_u if of.last_u is not None else np.zeros(faces.size)
        return of.solve(phi, scale * B * 0.5 * (u[1:] + u[:-1]), scale * B)

    ref = OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp_path / "ref")
    ref_u = [call(ref, s).u for s in (1.0, 0.5, 0.5)]
    run = OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp_path / "run")
    call(run)
    state = {k: np.array(v) for k, v in run.state_dict().items()}
    call(run, scale=3.0)                          # past the checkpoint, then killed
    again = OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp_path / "run")
    again.load_state_dict(state)
    for i in (1, 2):
        np.testing.assert_array_equal(call(again, 0.5).u, ref_u[i], err_msg=f"call {i + 1} after the resume")


def test_long_column_runs_keep_uz_at_round_off(tmp_path):
    """Two calls of 400 SIMPLE iterations each (residual stop off) on a weakly porous bed (B × 0.01, f = 0): the
    column's Uz and p have no physics (continuity: w = 0; dp/dx = 0 in the periodic column). With p relaxation
    1 their round-off seed (the cyclic x faces) grew ~1.7× per iteration, from 1e-30 at iteration ~75 of the
    second run to a SIGFPE at ~200 (before the fix this test failed with OpenFOAMSolverError). With p
    relaxation 0 p stays 0, Uz decays (measured ≤ 3e-44 after 400 and 3000 iterations) and Ux is the
    built-in's solution of the same equations."""
    from demcouple.coupling import exchange_format as xf
    from demcouple.coupling.backends import BuiltinFluid
    from demcouple.coupling.openfoam import OpenFOAMFluid, resample_faces
    from demcouple.fluid.grid import make_grid

    faces = resample_faces(make_grid(50.0, dz_fine=0.05, z_fine_top=5.0, stretch=1.1), 100)
    n = faces.size - 1
    z = 0.5 * (faces[1:] + faces[:-1])
    phi = 0.6 * 0.5 * (1.0 - np.tanh((z - 5.0) / 0.5))
    B = 0.01 * 10.0 * 18.0 * NU * RHO_F * phi / (1.0 - phi) ** 3.1
    of = OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp_path, max_iterations=400, residual=1e-30,
                                       timeout_s=600.0)
    bi = BuiltinFluid.from_parameters(RHO_F, NU, TAU, faces, tolerance=1e-12)
    for _ in range(2):
        prof = of.solve(phi, np.zeros(n), B)
        ref = bi.solve(phi, np.zeros(n), B)
        assert prof.iterations == 400
    _, tdir = of._latest()
    U = xf.read_internal_field(tdir / xf.FIELD_VELOCITY, n)
    assert np.abs(U[:, 2]).max() < 1e-20 * U_STAR
    assert np.abs(xf.read_internal_field(tdir / "p", n)).max() < 1e-20 * U_STAR ** 2
    assert np.abs(prof.u - ref.u).max() < 1e-9 * U_STAR


def test_growing_column_uz_is_a_clear_error(tmp_path):
    """The bound on the column's Uz: a case edited back to p relaxation 1 grows Uz to ~2e-3 in two 60-iteration
    calls (measured) and is refused with a message naming the setting, not carried into Ux silently."""
    from demcouple.coupling.openfoam import OpenFOAMFluid, OpenFOAMSolverError, resample_faces
    from demcouple.fluid.grid import make_grid

    faces = resample_faces(make_grid(50.0, dz_fine=0.05, z_fine_top=5.0, stretch=1.1), 100)
    n = faces.size - 1
    z = 0.5 * (faces[1:] + faces[:-1])
    phi = 0.6 * 0.5 * (1.0 - np.tanh((z - 5.0) / 0.5))
    B = 0.01 * 10.0 * 18.0 * NU * RHO_F * phi / (1.0 - phi) ** 3.1
    of = OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp_path, max_iterations=60, residual=1e-30)
    of._edit("system/fvSolution", {"relaxationFactors/fields/p": 1})
    with pytest.raises(OpenFOAMSolverError, match=r"vertical velocity grew .* relaxationFactors/fields/p"):
        for _ in range(3):
            of.solve(phi, np.zeros(n), B)
