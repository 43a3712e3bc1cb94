"""The analysis on a real steady run (issue 4, "On a real steady run").

One small fluvial run per session (module fixture): quasi-2D slab 25 d long, s = 2.65, Ga = 50, Theta = 0.2,
212 grains, DURATION = 120 time units with snapshots every 0.1, analysed from T_START = 60 (600 snapshots; 60
rows of /profiles_onthefly, i.e. ~10^4 sampled DEM steps at the default run.profile_every = 5).

Checks:
- the local momentum balance dP_zi/dz = rho_p phi <a_i> (integrated from the top: P_zi(z) = -int_z rho_p phi
  <a_i>, both as box averages) within 3 % of max|P_zi| in every box above the glued layer, for i = z and x, from
  the profiles summed during the run (demcouple/diagnostics/box_profiles.py); the same balance closed with the change of the
  momentum above each box over the window (the exact finite-window form) to 1 %; the added-mass force in a is
  the inertia term -eps dP_kin/dz;
- the paper's Eq. (2), 1/2 Q* = D^c* + D^d*, within 5 %, from the every-step sums of the time series;
- the supplement relations at z_r: P_zz(z_r) ~ M g~ and -P_zx(z_r) = tau - tau_f(z_r) (Eq. S19a, S19b), the
  latter within 10 % of tau (the fluid's source is deposited over grain volumes, the stress uses centres);
- numbers of one realisation that physics fixes only in distribution (the size of the added-mass term, how far
  the snapshot and on-the-fly z_r rules fall apart) against a stored seed ensemble of this very scene
  (data/real_run_ensemble.json, regenerated deliberately by data/make_real_run_ensemble.py, which records the
  commit, command and CPU): a Student-t prediction interval for one new realisation at 99.8 %, so a correct
  code fails by chance about once in 500 runs per check, on any machine. The same commit and seed give
  another realisation on another CPU (ARCHITECTURE.md, "Reproducibility across machines"), so no check here
  may put one realisation's number near a bound.

Snapshot statistics (why the balances no longer use the snapshots): the contact terms (P^con, D^c) sampled at
snapshot instants are dominated by collisions (contact time 0.022), so their error falls only as 1/sqrt(number of
snapshots): at 600 snapshots the x balance was off by 5.7-8 % and Eq. (2) by 2-22 %, both within their large
block errors. Summed every 5 DEM steps (4 samples per collision) the sampling error is 0.07 % of max|P_zx|
(measured against every step on the same trajectory); the block error left is that of the finite window (the
momentum above z changes over each block), which the exact finite-window form removes.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from postprocess.onthefly import momentum_balance_forms, onthefly_blocks, onthefly_profiles
from postprocess.reader import read_run
from postprocess.transport import analyze_run, glued_layer_top

ROOT = Path(__file__).resolve().parents[2]
LENGTH = 25.0  # [d]
THETA = 0.2
DURATION = 120.0  # [sqrt(d/g~)]
SNAPSHOT_EVERY = 0.1  # [sqrt(d/g~)]
T_START = 60.0  # [sqrt(d/g~)] analysis start (the 25 d slab is steady from ~40-65 at Theta = 0.2)
N_BLOCKS = 10
ENSEMBLE = Path(__file__).with_name("data") / "real_run_ensemble.json"
PREDICTION_LEVEL = 0.998  # two-sided coverage of the ensemble's prediction interval for one new realisation


def run_command(out: Path, bed_cache: Path, seed: int | None = None) -> list[str]:
    """The ``demcouple run`` arguments of this module's scene (also data/make_real_run_ensemble.py's)."""
    cmd = ["run", "examples/fluvial.toml", "--out", str(out), "--quiet",
           "--set", f"domain.length={LENGTH:g}", "--set", f"physics.Theta={THETA:g}",
           "--set", f"run.duration={DURATION:g}", "--set", f"run.snapshot_interval={SNAPSHOT_EVERY:g}",
           "--set", "run.vtk_interval=0", "--set", f"run.bed_cache={bed_cache}"]
    return cmd + (["--set", f"run.seed={seed}"] if seed is not None else [])


def realisation_metrics(run, start: int, res) -> dict:
    """The numbers of one realisation that the ensemble stores (window from snapshot ``start``): the added-mass
    term eps max|P_kin_zx| and the identity max|load_am_x + eps P_kin_zx| (both / max|P_zx| above the glued
    layer), the worst residual of the balance in its inertia form, and the two z_r rules with their M*."""
    fly = onthefly_profiles(run.onthefly_rows(), float(run.snapshot_t[start]))
    eps = run.added_mass_ratio
    keep = fly.z >= glued_layer_top(run.radius, run.fixed)
    scale = np.abs(fly.P[keep, 2, 0]).max()
    missing = eps * fly.P_kin[keep, 2, 0]
    _, r_am, _, _ = _balance(run, start, "added_mass_inertia", glued_layer_top(run.radius, run.fixed))
    return {"added_mass_term": float(np.abs(missing).max() / scale),
            "added_mass_identity": float(np.abs(fly.load_am[keep, 0] + missing).max() / scale),
            "inertia_form_residual": float(np.nanmax(np.abs(r_am[:, 0]))),
            "z_r": res.z_r, "z_r_snapshots": res.z_r_snapshots, "M_star": res.M_star,
            "M_star_snapshots": res.M_star_snapshots, "Q_star": res.Q_star,
            "z_r_rule_difference": res.z_r - res.z_r_snapshots,
            "M_star_rule_ratio": res.M_star_snapshots / res.M_star}


def ensemble_band(name: str) -> tuple[float, float, dict]:
    """(low, high, ensemble) of the stored seed ensemble's prediction interval for one new realisation of
    ``name``: mean +- t_(n-1) sigma sqrt(1 + 1/n) at ``PREDICTION_LEVEL`` (sigma: the spread over seeds)."""
    from scipy.stats import t as student_t

    ens = json.loads(ENSEMBLE.read_text())
    x = np.array([seed[name] for seed in ens["seeds"]], float)
    n = x.size
    half = student_t.ppf(0.5 + PREDICTION_LEVEL / 2, n - 1) * x.std(ddof=1) * math.sqrt(1.0 + 1.0 / n)
    return float(x.mean() - half), float(x.mean() + half), ens


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("real") / "run"
    beds = tmp_path_factory.getbasetemp().parent / "beds"  # shared by sessions of this user
    exe = Path(sys.executable).with_name("demcouple")
    subprocess.run([str(exe), *run_command(out, beds)], check=True, cwd=ROOT)
    run = read_run(out)
    start = int(np.searchsorted(run.snapshot_t, T_START))
    prof, res = analyze_run(run, start=start)
    return run, start, prof, res


def _balance(run, start, form, z_min, n_blocks=N_BLOCKS):
    """(z, residual (n, 3), block standard error (n, 3), scale (3,)) of one form of the box balance
    (``onthefly.momentum_balance_forms``) over the analysis window, boxes above z_min; residual / max|stress|."""
    rows = run.onthefly_rows()
    t0 = float(run.snapshot_t[start])
    eps = run.added_mass_ratio
    fly = onthefly_profiles(rows, t0)
    stress, load = momentum_balance_forms(fly, eps)[form]
    keep = fly.z >= z_min
    scale = np.abs(stress[keep]).max(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):  # y: 0/0 in quasi-2D
        r = (stress - load)[keep] / scale
        blocks = np.array([(lambda sl: sl[0] - sl[1])(momentum_balance_forms(b, eps)[form])[keep] / scale
                           for b in onthefly_blocks(rows, t0, n_blocks=n_blocks)])
    sem = blocks.std(axis=0, ddof=1) / math.sqrt(blocks.shape[0])
    return fly.z[keep], r, sem, scale


def test_run_is_steady_and_transporting(real_run):
    run, start, prof, res = real_run
    assert run.n_snapshots - start >= 300
    # loose on purpose: the transport at this scene has moved with the simulation (Q* = 0.17 at bcdbb6a, 0.02-0.05
    # at 35e0606 and 2760270, since reverted; the current code gives Q* ~ 0.18); these tests check the analysis,
    # docs/results/README.md the physics
    assert res.M_star > 0.01 and res.Q_star > 0.005
    assert 0.1 < res.vx_star < 3.0
    # z_r lies at the top of the dense bed (phi drops below 0.1 within ~1 d above it)
    assert prof.phi[prof.z < res.z_r - 1].max() > 0.5


@pytest.mark.parametrize("comp", [2, 0], ids=["zz", "zx"])
def test_momentum_balance(real_run, comp):
    """The steady box balance P_zi = -int_z rho_p phi <a_i> within 3 % of max|P_zi| in every box above the glued
    layer (issue 4), a including the added-mass force -m_a dv/dt. Measured on this run: zz 0.05 %, zx 0.95 % at the
    bed surface with a block error of 1.8 % (the finite-window term of the next test)."""
    run, start, prof, res = real_run
    assert res.momentum_balance_source == "profiles_onthefly"
    z_min = glued_layer_top(run.radius, run.fixed)
    z, r, sem, scale = _balance(run, start, "added_mass_force", z_min)
    worst = int(np.nanargmax(np.abs(r[:, comp])))
    msg = (f"P_z{'xyz'[comp]}: worst |residual| {abs(r[worst, comp]):.3%} of scale {scale[comp]:.4g} at z = "
           f"{z[worst]:.2f} (block s.e. there {sem[worst, comp]:.2%}; max s.e. {sem[:, comp].max():.2%})")
    print(msg)
    assert np.all(np.abs(r[:, comp]) <= 0.03), msg
    assert np.all(np.abs(r[:, comp]) <= 4 * sem[:, comp] + 0.002), msg  # and consistent with its statistics
    # transport.json's numbers are the same check
    assert getattr(res, f"momentum_residual_z{'xyz'[comp]}") == pytest.approx(np.nanmax(np.abs(r[:, comp])),
                                                                            rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("comp", [2, 0], ids=["zz", "zx"])
def test_momentum_balance_closes_with_the_window_momentum_change(real_run, comp):
    """The exact balance of the finite window, P_con_zi + rho_p phi <v_z v_i> - load_i = dPi_i/dt (Pi_i: the
    momentum above each box, at the window's ends), within 1 % of max|P_zi| at every height including the glued
    layer: nothing systematic (added mass, wall, glue, kernel or box edges) is missing from the balance; what
    the steady form leaves is this boundary term. Measured: zz 0.005 %, zx 0.17 % (block s.e. 0.11 %: the
    sampling every 5 steps)."""
    run, start, prof, res = real_run
    z, r, sem, scale = _balance(run, start, "unsteady", -np.inf)
    worst = int(np.nanargmax(np.abs(r[:, comp])))
    msg = (f"P_z{'xyz'[comp]} with dPi/dt: worst |residual| {abs(r[worst, comp]):.3%} of {scale[comp]:.4g} at "
           f"z = {z[worst]:.2f} (block s.e. {sem[worst, comp]:.2%})")
    print(msg)
    assert np.all(np.abs(r[:, comp]) <= 0.01), msg


def test_added_mass_force_is_the_inertia_term(real_run):
    """-<sum m_a dv/dt> above z (load_am) equals eps P_kin (eps = C_a/s): a with the added-mass force and the plain
    P, or a without it and P_con + (1 + eps) P_kin, are one balance (the identity: |load_am_x + eps P_kin_zx|
    <= 1 % of max|P_zx|, measured <= 0.2 %). How large the term is, eps max|P_kin_zx| / max|P_zx|, is a
    property of the realisation: 3.9 % here once, 3.00 % on an AMD EPYC at the same commit and seed (issue 10
    item 25), so it is checked against the seed ensemble's prediction interval, and against the balance's own
    resolution: the term is larger than the inertia form's worst residual, i.e. leaving the added mass out is
    a visible error of the balance."""
    run, start, prof, res = real_run
    assert run.added_mass_ratio == pytest.approx(0.5 / 2.65)
    got = realisation_metrics(run, start, res)
    lo, hi, ens = ensemble_band("added_mass_term")
    print(f"eps max|P_kin_zx| = {got['added_mass_term']:.2%} of max|P_zx| (ensemble of {len(ens['seeds'])} seeds: "
          f"{lo:.2%} .. {hi:.2%}); max|load_am_x + eps P_kin_zx| = {got['added_mass_identity']:.2%}; inertia "
          f"form residual {got['inertia_form_residual']:.2%}")
    assert got["added_mass_identity"] <= 0.01
    assert lo <= got["added_mass_term"] <= hi
    assert got["inertia_form_residual"] <= 0.03
    assert got["added_mass_term"] > got["inertia_form_residual"]


def test_z_r_rules_agree_within_the_ensemble_spread(real_run):
    """The z_r rule on the on-the-fly rows (summary.json's and analyze's z_r, M* = int phi above it) and on the
    snapshot profiles (``z_r_snapshots``, M from the grains centred above it) estimate one bed surface from two
    samplings of one trajectory; their difference is a sampling error whose spread the seed ensemble gives
    (one realisation on one machine had them 3.7 combined sigma apart: issue 10 item 25). Checked: z_r
    difference and M* ratio inside the ensemble's prediction intervals, z_r inside the dense bed's top."""
    run, start, prof, res = real_run
    assert res.bed_surface_source == "profiles_onthefly" and res.z_r_onthefly == res.z_r
    got = realisation_metrics(run, start, res)
    for name in ("z_r_rule_difference", "M_star_rule_ratio"):
        lo, hi, ens = ensemble_band(name)
        print(f"{name} = {got[name]:.4g} (ensemble of {len(ens['seeds'])} seeds: {lo:.4g} .. {hi:.4g}); "
              f"z_r = {res.z_r:.3f}, z_r_snapshots = {res.z_r_snapshots:.3f}, M* = {res.M_star:.4g}, "
              f"M*_snapshots = {res.M_star_snapshots:.4g}")
        assert lo <= got[name] <= hi, name


def test_eq2_energy_balance(real_run):
    """Paper Eq. (2), 1/2 Q* = D^c* + D^d*, within 5 % of 1/2 Q*, D^c*, D^d* from the every-step sums of the time
    series over the analysis window (measured on this run: 0.05 +- 1.3 %)."""
    run, start, prof, res = real_run
    msg = (f"Eq. (2): 1/2 Q* = {0.5 * res.balance_Q_star:.4g}, D^c* = {res.D_c_star:.4g} +- {res.D_c_star_err:.2g}, "
           f"D^d* = {res.D_d_star:.4g} +- {res.D_d_star_err:.2g}; residual {res.balance_residual:.2%} "
           f"+- {res.balance_residual_err:.2%} ({res.energy_balance_source})")
    print(msg)
    assert res.energy_balance_source == "timeseries"
    assert abs(res.balance_residual) <= 0.05, msg
    assert abs(res.balance_residual) <= 3 * res.balance_residual_err + 0.01, msg
    # the same window's snapshots: the supplement integral forms agree with the snapshot particle sums
    assert res.D_c_star_S == pytest.approx(res.D_c_star_snapshots, rel=1e-6)
    assert res.D_d_star_S == pytest.approx(res.D_d_star_snapshots, rel=0.05, abs=0.002)


def test_surface_stresses_match_integral_balances(real_run):
    """P_zz(z_r) = weight of the grains above z_r (M g~) and -P_zx(z_r) = tau - tau_f(z_r) (supplement S19)."""
    run, start, prof, res = real_run
    P_zz = float(np.interp(res.z_r, prof.z, prof.P[:, 2, 2]))
    P_zx = float(np.interp(res.z_r, prof.z, prof.P[:, 2, 0]))
    fl = run.fluid
    sel = fl["t"] >= run.snapshot_t[start]
    zc = 0.5 * (fl["z"][1:] + fl["z"][:-1])
    tau_f = float(np.interp(res.z_r, zc, fl["tau_f"][sel].mean(axis=0)))
    print(f"P_zz(z_r) = {P_zz:.4g}, M = {res.M:.4g}; -P_zx(z_r) = {-P_zx:.4g}, tau - tau_f(z_r) = {THETA - tau_f:.4g}")
    assert P_zz == pytest.approx(res.M, rel=0.15)
    # the fluid deposits each grain's force over its volume (sphere slices), the stress counts centres: above z_r
    # the two differ by the grains straddling z_r (0.0005-0.016 here, up to 8 % of tau)
    assert -P_zx == pytest.approx(THETA - tau_f, abs=0.1 * THETA)


def test_transport_json_round_trip(real_run, tmp_path):
    from postprocess.cli import analyze_main

    run, start, prof, res = real_run
    assert analyze_main([str(run.path), "--out", str(tmp_path), "--start", f"{T_START:g}", "--no-figures"]) == 0
    tj = json.loads((tmp_path / run.path.name / "transport.json").read_text())
    assert tj["Q_star"] == pytest.approx(res.Q_star, rel=1e-12)
    assert tj["z_r"] == pytest.approx(res.z_r)
    assert tj["energy_balance_source"] == "timeseries"
    assert tj["momentum_balance_source"] == "profiles_onthefly"
    assert tj["balance_residual"] == pytest.approx(res.balance_residual, rel=1e-9)
    table = np.genfromtxt(tmp_path / run.path.name / "profiles_onthefly.csv", delimiter=",", names=True)
    np.testing.assert_allclose(table["P_zx"], onthefly_profiles(run.onthefly_rows(), T_START).P[:, 2, 0],
                               rtol=1e-7, atol=1e-12)
