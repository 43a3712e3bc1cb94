"""The contact dissipation split D^c-up(z), D^c-down(z) (paper, text before Eq. 3, Fig. 2), h_c and z_c, from the
box sums of run.h5 /profiles_onthefly when present (snapshots otherwise), on synthetic data with known answers.

Physics convention (Eq. 3): above z_c binary collisions, D^c-up*(z_c) = b_c M*^2; below z_c bed contacts,
D^c-down*(z_c) = a_c M* (the paper's defining sentence swaps the letters)."""
import json
import math
from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from demcouple.diagnostics.bed_surface import bed_surface_from_rows
from postprocess.cli import analyze_main
from postprocess.onthefly import onthefly_profiles
from postprocess.reader import read_run
from postprocess.scaling import fit_zc_collapse
from postprocess.transport import (analyze_run, analyze_run_split, dissipation_split, split_at,
                                   transport_layer_thickness)
from test_onthefly import synthetic_rows, write_onthefly_rows
from test_reader import synthetic_samples, write_run

S = 2.65
A_C, B_C = 0.40, 0.75  # bed-contact (x M*) and binary-collision (x M*^2) coefficients, deliberately unequal
ZC_OFFSET = 0.45  # z_c - z_r [d], on the collapse's default grid (0.05 d steps from -3 d)
# boxes: 0.05 d with edges at 0.025 + 0.05 k, so that z_c = 3.525 + 0.45 = 3.975 is an edge
EDGES = np.concatenate([[0.0], 0.025 + 0.05 * np.arange(1, 240)])


def test_split_integrates_to_Dc_and_counts_grains_above_z():
    """D^c-up(e_k) = (1/Delta) sum over grains with z^i >= e_k of F^ci_(x v_z), D^c-up + D^c-down = D^c at every
    height, D^c-up(0) = D^c, D^c-down(0) = 0 and D^c-up(top) = 0, with the box densities built as
    diagnostics/box_profiles.py builds them (grain centres in the box, per unit volume)."""
    rng = np.random.default_rng(20)
    area, n = 30.0, 400
    z = rng.uniform(0.0, EDGES[-1], n)
    power = rng.normal(0.3, 1.0, n)  # F^c_(x v_z) per grain, of both signs
    k = np.searchsorted(EDGES, z, side="right") - 1
    density = np.bincount(k, weights=power, minlength=EDGES.size - 1) / (area * np.diff(EDGES))
    rows = synthetic_rows(rng, n_rows=3, n_box=EDGES.size - 1)
    rows["edges"] = EDGES
    rows["contact_power"] = np.tile(density, (3, 1))
    fly = onthefly_profiles(rows)
    e, up, down = dissipation_split(fly)
    total = power.sum() / area
    assert up[0] == pytest.approx(total, rel=1e-12) and down[0] == 0.0 and up[-1] == 0.0
    np.testing.assert_allclose(up + down, total, rtol=1e-12, atol=1e-12)
    for j in (0, 17, 80, 150, EDGES.size - 2):
        assert up[j] == pytest.approx(power[z >= e[j]].sum() / area, rel=1e-10, abs=1e-12)
    # between edges: linear (grain centres uniform in the box); starred by 1/sqrt(s)
    zm = 0.5 * (e[80] + e[81])
    u, d = split_at(fly, zm, S)
    assert u == pytest.approx(0.5 * (up[80] + up[81]) / math.sqrt(S), rel=1e-12)
    assert u + d == pytest.approx(total / math.sqrt(S), rel=1e-12)


def split_rows(rng, m_star, z_c, h_above=2.0, n_rows=4, phi_transport=0.1):
    """On-the-fly rows whose contact power gives D^c-down*(z_c) = A_C M* (uniform over [z_c - 1, z_c)) and
    D^c-up*(z_c) = B_C M*^2 (uniform over [z_c, z_c + h_above)), and whose phi is a dense bed below z_c and a
    uniform layer of phi_transport on [z_c, z_c + h_above) (so h_c = h_above / 2)."""
    rows = synthetic_rows(rng, n_rows=n_rows, n_box=EDGES.size - 1)
    rows["edges"] = EDGES
    zlo, zhi = EDGES[:-1], EDGES[1:]
    below = (zhi <= z_c + 1e-9) & (zlo >= z_c - 1.0 - 1e-9)
    above = (zlo >= z_c - 1e-9) & (zhi <= z_c + h_above + 1e-9)
    rs = math.sqrt(S)
    cp = np.zeros(EDGES.size - 1)
    cp[below] = A_C * m_star * rs / 1.0
    cp[above] = B_C * m_star ** 2 * rs / h_above
    phi = np.where(zhi <= z_c + 1e-9, 0.6, np.where(above, phi_transport, 0.0))
    rows["contact_power"] = np.tile(cp, (n_rows, 1))
    rows["phi"] = np.tile(phi, (n_rows, 1))
    return rows


def test_collapse_finds_the_constructed_zc_and_does_not_swap_a_c_b_c():
    rng = np.random.default_rng(21)
    z_r = np.array([3.525, 3.525, 3.525, 3.525])
    m = np.array([0.05, 0.12, 0.25, 0.45])
    fly = [onthefly_profiles(split_rows(rng, mk, zr + ZC_OFFSET)) for mk, zr in zip(m, z_r)]
    res = [SimpleNamespace(s=S, z_r=zr, M_star=mk) for zr, mk in zip(z_r, m)]
    col = fit_zc_collapse(fly, res)
    assert col.zc_offset == pytest.approx(ZC_OFFSET, abs=1e-9)
    assert col.a_c.value == pytest.approx(A_C, rel=1e-9) and col.b_c.value == pytest.approx(B_C, rel=1e-9)
    assert col.cost == pytest.approx(0.0, abs=1e-12)
    # h_c of a uniform layer of thickness 2 above z_c is 1
    assert transport_layer_thickness(fly[0], z_r[0] + ZC_OFFSET) == pytest.approx(1.0, rel=1e-9)


def surface_split_rows(rng, z_r, phi_transport):
    """``split_rows`` at z_c = z_r + ZC_OFFSET whose own bed surface (``bed_surface_from_rows``, the z_r and M*
    that analyze takes from rows) is z_r: P_zz = 1 and <v_x> = tanh((z - z_r)/0.3), so P_zz d<v_x>/dz is
    symmetric about z_r (a box edge: the z_r rule's parabola then has its vertex there); the contact power is
    built with the rows' M* (0.6 ZC_OFFSET + 2 ``phi_transport``)."""
    rows = split_rows(rng, 1.0, z_r + ZC_OFFSET, phi_transport=phi_transport)
    zc = 0.5 * (EDGES[1:] + EDGES[:-1])
    rows["P_con_zz"] = np.ones_like(rows["phi"])
    rows["rho_phi_vz"] = np.zeros_like(rows["phi"])
    rows["rho_phi_vzvz"] = np.zeros_like(rows["phi"])
    rows["rho_phi_vx"] = rows["phi"] * np.tanh((zc - z_r) / 0.3)
    surface = bed_surface_from_rows(rows)
    assert surface.z_r == pytest.approx(z_r, abs=1e-9)
    rows["contact_power"] = split_rows(rng, surface.M_star, z_r + ZC_OFFSET,
                                       phi_transport=phi_transport)["contact_power"]
    return rows


def _add_onthefly(run_dir, rows):
    with h5py.File(run_dir / "run.h5", "a") as f:
        write_onthefly_rows(f, rows)


def test_analyze_takes_split_and_h_c_from_onthefly_rows_and_names_the_source(tmp_path):
    """Per run: with /profiles_onthefly the split, h_c and the numbers at z_c come from its rows
    (dissipation_split_source = "profiles_onthefly"), without them from the snapshots; over runs the CLI's
    collapse finds the constructed z_c - z_r and a_c, b_c, and writes the source to transport.json and
    report.md."""
    rng = np.random.default_rng(22)
    dirs = []
    for theta in (0.1, 0.2, 0.35, 0.5):
        samples, area, fixed = synthetic_samples(rng, theta, n_samples=5)
        d = write_run(tmp_path / f"theta_{theta}", samples, fixed, Theta=theta, length=area)
        _, res0 = analyze_run(read_run(d))
        assert res0.dissipation_split_source == "snapshots" and res0.z_r == pytest.approx(3.525)
        _add_onthefly(d, surface_split_rows(rng, res0.z_r, phi_transport=0.1 + theta / 2))
        dirs.append(str(d))
    prof, res, split = analyze_run_split(read_run(dirs[1]), zc_offset=ZC_OFFSET)
    assert res.dissipation_split_source == "profiles_onthefly" and split is not prof
    assert res.bed_surface_source == "profiles_onthefly" and res.z_r == pytest.approx(3.525, abs=1e-9)
    assert res.D_c_up_star_zc == pytest.approx(B_C * res.M_star ** 2, rel=1e-9)
    assert res.D_c_down_star_zc == pytest.approx(A_C * res.M_star, rel=1e-9)
    assert res.h_c == pytest.approx(1.0, rel=1e-9)
    assert res.D_c_star_split == pytest.approx((A_C * res.M_star + B_C * res.M_star ** 2), rel=1e-9)
    # the snapshot profiles would not give these numbers (their contact power is that of the synthetic bed)
    assert split_at(prof, res.z_c, S)[0] != pytest.approx(res.D_c_up_star_zc, rel=0.01)

    out = tmp_path / "ana"
    assert analyze_main(dirs + ["--out", str(out)]) == 0
    fit = json.loads((out / "fit.json").read_text())
    g = fit["groups"][0]
    assert g["zc_offset"] == pytest.approx(ZC_OFFSET, abs=1e-9)
    assert g["a_c"]["value"] == pytest.approx(A_C, rel=1e-9) and g["b_c"]["value"] == pytest.approx(B_C, rel=1e-9)
    tj = json.loads((out / "theta_0.35" / "transport.json").read_text())
    assert tj["dissipation_split_source"] == "profiles_onthefly"
    assert tj["z_c"] == pytest.approx(3.525 + ZC_OFFSET) and tj["h_c"] == pytest.approx(1.0, rel=1e-9)
    assert tj["D_c_up_star_zc"] == pytest.approx(B_C * tj["M_star"] ** 2, rel=1e-9)
    csv = (out / "theta_0.35" / "dissipation_split.csv").read_text().splitlines()
    assert csv[0].startswith("z,z_minus_zc,Dc_up_star") and csv[1].endswith("profiles_onthefly")
    rep = (out / "report.md").read_text()
    assert "Contact dissipation split" in rep and "on the fly |" in rep
    fig2 = (out / "fig2.csv").read_text().splitlines()
    assert fig2[0].endswith("source") and all(ln.endswith("profiles_onthefly") for ln in fig2[1:])
