"""postprocess on the every-step data of a run: /timeseries D_c_star, D_d_star for Eq. (2) and /profiles_onthefly
for the momentum balance when run.h5 has them, the snapshots otherwise (the source is named in transport.json)."""
import math

import h5py
import numpy as np
import pytest

from postprocess.onthefly import momentum_balance_forms, onthefly_blocks, onthefly_profiles, select_rows
from postprocess.reader import read_run
from postprocess.transport import analyze_run, every_step_energy_balance, momentum_balance_residual
from test_reader import synthetic_samples, write_run

FIELDS = ("count", "phi", "phi_slice", "rho_phi_vx", "rho_phi_vz", "rho_phi_vxvx", "rho_phi_vzvz", "rho_phi_vzvx",
          "P_con_xx", "P_con_zz", "P_con_zx", "P_con_xz", "f_x", "f_z", "f_am_x", "f_am_z", "load_x", "load_z",
          "load_am_x", "load_am_z", "contact_power", "fluid_power", "momentum_above_x", "momentum_above_z")


def synthetic_rows(rng, n_rows=6, n_box=8):
    rows = {name: rng.uniform(0.1, 1.0, (n_rows, n_box)) for name in FIELDS}
    rows["t"] = np.arange(1.0, n_rows + 1.0)
    rows["t_start"] = rows["t"] - 1.0
    rows["n_samples"] = rng.integers(50, 150, n_rows)
    rows["edges"] = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 0.6, n_box))])
    rows["every"] = 5
    return rows


def write_onthefly_rows(h5, rows):
    """Add ``rows`` (synthetic_rows) as /profiles_onthefly to an open run.h5 (``every`` as an attribute)."""
    g = h5.create_group("profiles_onthefly")
    for k, v in rows.items():
        if k == "every":
            g.attrs[k] = v
        else:
            g[k] = v


def test_rows_are_weighted_by_their_samples_and_stresses_formed_from_the_means():
    rng = np.random.default_rng(1)
    rows = synthetic_rows(rng)
    fly = onthefly_profiles(rows, t_from=2.0, t_to=5.0)  # rows 2, 3, 4 (t_start 2, 3, 4)
    np.testing.assert_array_equal(select_rows(rows, 2.0, 5.0), [2, 3, 4])
    w = rows["n_samples"][2:5] / rows["n_samples"][2:5].sum()
    mean = {k: w @ rows[k][2:5] for k in FIELDS}
    np.testing.assert_allclose(fly.phi, mean["phi"])
    np.testing.assert_allclose(fly.vel[:, 0], mean["rho_phi_vx"] / mean["phi"])
    np.testing.assert_allclose(fly.P_kin[:, 2, 0], mean["rho_phi_vzvx"] - mean["rho_phi_vz"] * mean["rho_phi_vx"]
                               / mean["phi"])
    np.testing.assert_allclose(fly.P[:, 2, 2], mean["P_con_zz"] + mean["rho_phi_vzvz"]
                               - mean["rho_phi_vz"] ** 2 / mean["phi"])
    np.testing.assert_allclose(fly.load[:, 0], mean["load_x"])
    assert fly.n_samples == rows["n_samples"][2:5].sum() and (fly.t_start, fly.t_end) == (2.0, 5.0)
    # the window's momentum change: Pi at the end of row 4 minus Pi at the end of row 1 (t = 2), over 3 units
    np.testing.assert_allclose(fly.momentum_rate[:, 0],
                               (rows["momentum_above_x"][4] - rows["momentum_above_x"][1]) / 3.0)
    forms = momentum_balance_forms(fly, 0.2)
    np.testing.assert_allclose(forms["added_mass_inertia"][0][:, 2], mean["P_con_zz"] + 1.2 * fly.P_kin[:, 2, 2])
    np.testing.assert_allclose(forms["no_added_mass"][1][:, 0], mean["load_x"] - mean["load_am_x"])
    np.testing.assert_allclose(forms["unsteady"][0][:, 0], mean["P_con_zx"] + mean["rho_phi_vzvx"])
    # no row ends at t = 0: no momentum change for a window from the start
    assert onthefly_profiles(rows).momentum_rate is None
    assert [b.n_rows for b in onthefly_blocks(rows, n_blocks=3)] == [2, 2, 2]
    with pytest.raises(ValueError):
        onthefly_profiles(rows, t_from=10.0)


def test_every_step_energy_balance_window():
    t = np.arange(0.0, 10.01, 0.5)
    q = np.full(t.size, 0.2)
    dc, dd = np.full(t.size, 0.07), np.full(t.size, 0.02)
    dc[0] = dd[0] = np.nan  # the t = 0 row has no steps
    dc[t <= 4.0] = 1.0  # outside the window (4, 10]: must not count
    out = every_step_energy_balance({"t": t, "Q_star": q, "D_c_star": dc, "D_d_star": dd}, 4.0, math.inf, 2.65)
    assert out["D_c_star"] == pytest.approx(0.07) and out["D_d_star"] == pytest.approx(0.02)
    assert out["balance_residual"] == pytest.approx((0.1 - 0.09) / 0.1)
    assert out["energy_balance_source"] == "timeseries"
    assert every_step_energy_balance({"t": t, "Q_star": q}, 4.0, math.inf, 2.65) is None  # an older run.h5


def test_analyze_run_uses_every_step_data_when_present(tmp_path):
    rng = np.random.default_rng(3)
    samples, area, fixed = synthetic_samples(rng, 0.2, n_samples=6)
    old = write_run(tmp_path / "old", samples, fixed, Theta=0.2, length=area)
    _, res_old = analyze_run(read_run(old))
    assert res_old.energy_balance_source == "snapshots" and res_old.momentum_balance_source == "snapshots"
    assert res_old.D_c_star == res_old.D_c_star_snapshots

    new = write_run(tmp_path / "new", samples, fixed, Theta=0.2, length=area)
    t_ts = np.arange(0.0, 5.01, 0.25)
    ts = {"Q_star": rng.uniform(0.1, 0.2, t_ts.size), "D_c_star": rng.uniform(0.03, 0.06, t_ts.size),
          "D_d_star": rng.uniform(0.01, 0.02, t_ts.size)}
    rows = synthetic_rows(rng, n_rows=5)
    with h5py.File(new / "run.h5", "a") as f:
        del f["timeseries/t"]
        f["timeseries/t"] = t_ts
        for k, v in ts.items():
            f["timeseries/" + k] = v
        write_onthefly_rows(f, rows)
    run = read_run(new)
    _, res = analyze_run(run)
    assert res.energy_balance_source == "timeseries" and res.momentum_balance_source == "profiles_onthefly"
    sel = t_ts > 0.0
    half = 0.5 * ts["Q_star"][sel]
    assert res.D_c_star == pytest.approx(ts["D_c_star"][sel].mean())
    assert res.balance_residual == pytest.approx((half - ts["D_c_star"][sel] - ts["D_d_star"][sel]).mean()
                                                 / half.mean())
    assert res.D_c_star_snapshots == pytest.approx(res_old.D_c_star_snapshots)  # the snapshot estimate is kept
    fly = onthefly_profiles(rows, 0.0)
    _, r, _ = momentum_balance_residual(fly, 2.0 * 0.5 + 0.1)
    assert res.momentum_residual_zx == pytest.approx(np.nanmax(np.abs(r[:, 0])))
    assert res.to_dict()["energy_balance_source"] == "timeseries"


def test_merged_for_zr_joins_dilute_boxes_and_forms_velocity_from_merged_moments():
    """Dense boxes (phi >= 0.1) stay; dilute ones are joined until they hold 100 grain samples (count x window /
    0.5); the merged <v_x> is the mass-weighted mean, not the mean of the box velocities."""
    from postprocess.onthefly import merged_for_zr

    rng = np.random.default_rng(9)
    n_box = 20
    rows = synthetic_rows(rng, n_rows=2, n_box=n_box)  # window t = 0-2: 4 decorrelation times
    rows["edges"] = np.arange(n_box + 1) * 0.05
    phi = np.where(np.arange(n_box) < 8, 0.5, np.where(np.arange(n_box) % 2, 0.03, 0.01))
    rows["phi"] = np.tile(phi, (2, 1))
    vx = np.linspace(0.0, 5.0, n_box)
    rows["rho_phi_vx"] = np.tile(phi * vx, (2, 1))
    rows["count"] = np.tile(np.where(phi > 0.1, 10.0, 6.25), (2, 1))  # 25 samples per dilute box: groups of 4
    z, dz, mphi, mvx, pzz, occ = merged_for_zr(onthefly_profiles(rows))
    assert np.allclose(dz, [0.05] * 8 + [0.2] * 3) and np.allclose(z[:8], 0.025 + 0.05 * np.arange(8))
    k = np.arange(8, 12)
    assert mphi[8] == pytest.approx(phi[k].mean())
    assert mvx[8] == pytest.approx(np.sum(phi[k] * vx[k]) / np.sum(phi[k]))
    assert mvx[8] != pytest.approx(vx[k].mean(), rel=1e-3)
    rows["count"] = np.tile(np.where(phi > 0.1, 10.0, 12.5), (2, 1))  # 50 samples per box: pairs
    z, dz, *_ = merged_for_zr(onthefly_profiles(rows))
    assert dz.size == 8 + 6 and np.allclose(dz[8:], 0.1)
