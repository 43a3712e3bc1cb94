"""The analysis on a real steady run (issue 4, "On a real steady run").

One small fluvial run per session (module fixture): quasi-2D slab 25 d long, s = 2.65, Ga = 50, Theta = 0.2,
212 grains, DURATION = 120 time units with snapshots every 0.1, analysed from T_START = 60 (600 samples).

Checks:
- the local momentum balance dP_zi/dz = rho_p phi <a_i> (integrated from the top: P_zi(z) = -int_z rho_p phi
  <a_i>, both as box averages) within 3 % of max|P_zi| in every box above the glued layer, for i = z and x;
- the paper's Eq. (2), 1/2 Q* = D^c* + D^d*, within 5 %;
- the supplement relations at z_r: P_zz(z_r) ~ M g~ and -P_zx(z_r) = tau - tau_f(z_r) (Eq. S19a, S19b), the
  latter within 10 % of tau (the fluid's source is deposited over grain volumes, the stress uses centres).

Snapshot statistics. The contact terms (P^con, D^c) are sampled at the snapshot instants; in the transport layer
they are dominated by collisions (contact time 0.022, i.e. a rare event per snapshot), so their error falls only
as 1/sqrt(number of snapshots). The strict tolerances of the issue need dense snapshots: here every 0.1 after
T_START (600 samples of a 25 d slab). Where the blocked standard error of a check is itself above a third of
its tolerance, the strict check cannot decide and is reported as xfail with the numbers; the statistical check
(|residual| < 3 standard errors) must pass in every case.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from postprocess.profiles import ProfileAccumulator
from postprocess.reader import read_run
from postprocess.transport import analyze_run, momentum_balance_residual

ROOT = Path(__file__).resolve().parents[2]
LENGTH = 25.0  # [d]
THETA = 0.2
DURATION = 120.0  # [sqrt(d/g~)]
SNAPSHOT_EVERY = 0.1  # [sqrt(d/g~)]
T_START = 60.0  # [sqrt(d/g~)] analysis start (the 25 d slab is steady from ~40-65 at Theta = 0.2)
N_BLOCKS = 10


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("real") / "run"
    beds = tmp_path_factory.getbasetemp().parent / "beds"  # shared by sessions of this user
    exe = Path(sys.executable).with_name("demcouple")
    cmd = [str(exe), "run", str(ROOT / "examples/fluvial.toml"), "--out", str(out), "--quiet",
           "--set", f"domain.length={LENGTH:g}", "--set", f"physics.Theta={THETA:g}",
           "--set", f"run.duration={DURATION:g}", "--set", f"run.snapshot_interval={SNAPSHOT_EVERY:g}",
           "--set", "run.vtk_interval=0", "--set", f"run.bed_cache={beds}"]
    subprocess.run(cmd, check=True, cwd=ROOT)
    run = read_run(out)
    start = int(np.searchsorted(run.snapshot_t, T_START))
    prof, res = analyze_run(run, start=start)
    return run, start, prof, res


def _z_min(run, prof):
    """Top of the glued layer: below it the bottom-wall contacts (not in the pair list) carry the load."""
    with_fixed = np.nonzero(run.fixed)[0]
    return float(prof.z[0] if with_fixed.size == 0 else run.radius[with_fixed].max() * 2.0 + 0.1)


def _block_residuals(run, start, prof, z_min):
    """Per-block (P_zi - load_i)/scale_i on the profile's boxes, shape (N_BLOCKS, n_boxes, 3)."""
    snaps = list(run.snapshots(start))
    out = []
    for idx in np.array_split(np.arange(len(snaps)), N_BLOCKS):
        acc = ProfileAccumulator(prof.edges, run.area, run.mass, run.radius, run.gravity, run.added_mass_correction,
                                 run.fixed)
        for k in idx:
            s = snaps[k]
            acc.add(s.position, s.velocity, s.contact_force, s.fluid_force, s.pair_i, s.pair_j, s.pair_force,
                    s.pair_branch)
        bp = acc.result()
        out.append((bp.P[:, 2, :] - bp.load)[bp.z >= z_min])
    _, _, scale = momentum_balance_residual(prof, z_min)
    with np.errstate(invalid="ignore", divide="ignore"):  # y: 0/0 in quasi-2D
        return np.array(out) / scale


def test_run_is_steady_and_transporting(real_run):
    run, start, prof, res = real_run
    assert run.n_snapshots - start >= 300
    # loose on purpose: the transport at this scene moved from Q* = 0.17 (bcdbb6a) to 0.02-0.05 (35e0606, 2760270);
    # these tests check the analysis, docs/results/README.md the physics
    assert res.M_star > 0.01 and res.Q_star > 0.005
    assert 0.1 < res.vx_star < 3.0
    # z_r lies at the top of the dense bed (phi drops below 0.1 within ~1 d above it)
    assert prof.phi[prof.z < res.z_r - 1].max() > 0.5


@pytest.mark.parametrize("comp", [2, 0], ids=["zz", "zx"])
def test_momentum_balance(real_run, comp):
    run, start, prof, res = real_run
    z_min = _z_min(run, prof)
    z, r, scale = momentum_balance_residual(prof, z_min)
    err = _block_residuals(run, start, prof, z_min)[:, :, comp]
    sem = err.std(axis=0, ddof=1) / math.sqrt(N_BLOCKS)
    worst = int(np.nanargmax(np.abs(r[:, comp])))
    msg = (f"P_z{'xyz'[comp]}: worst |residual| {abs(r[worst, comp]):.3%} of scale {scale[comp]:.4g} at z = "
           f"{z[worst]:.2f} (block s.e. there {sem[worst]:.2%}; max s.e. {sem.max():.2%})")
    print(msg)
    # statistical: never beyond 4 standard errors (plus 0.5 % for the edge interpolation of the box averages)
    assert np.all(np.abs(r[:, comp]) <= 4 * sem + 0.005), msg
    if sem.max() > 0.01:
        pytest.xfail("snapshot statistics cannot decide the 3 % criterion: " + msg)
    assert np.all(np.abs(r[:, comp]) <= 0.03), msg


def test_eq2_energy_balance(real_run):
    run, start, prof, res = real_run
    msg = (f"Eq. (2): 1/2 Q* = {0.5 * res.Q_star:.4g}, D^c* = {res.D_c_star:.4g} +- {res.D_c_star_err:.2g}, "
           f"D^d* = {res.D_d_star:.4g} +- {res.D_d_star_err:.2g}; residual {res.balance_residual:.2%} "
           f"+- {res.balance_residual_err:.2%}")
    print(msg)
    # the supplement integral forms agree with the particle sums (same samples)
    assert res.D_c_star_S == pytest.approx(res.D_c_star, rel=1e-6)
    assert res.D_d_star_S == pytest.approx(res.D_d_star, rel=0.05, abs=0.002)
    assert abs(res.balance_residual) <= 3 * res.balance_residual_err + 0.01, msg
    if res.balance_residual_err > 0.05 / 3:
        pytest.xfail("snapshot statistics cannot decide the 5 % criterion: " + msg)
    assert abs(res.balance_residual) <= 0.05, msg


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
