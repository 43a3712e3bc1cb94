"""z_r and M* (demcouple/diagnostics/bed_surface.py): closed forms, and the simulation's summary against `postprocess`."""
import json
import math

import numpy as np
import pytest

from demcouple.diagnostics.bed_surface import ZR_MIN_SAMPLES, load_above, reference_height, sample_window


def test_reference_height_finds_the_maximum_of_pzz_dvx_dz():
    """P_zz = exp(-z/2) (hydrostatic-like decay) and <v_x> = V ln(1 + exp((z - z0)/w)) w (a softplus, so
    d<v_x>/dz = V σ((z - z0)/w)): the product V exp(-z/2) σ(.) has its maximum where
    d/dz [ -z/2 + ln σ ] = 0, i.e. 1 - σ = w/2, z* = z0 + w ln((1 - w/2)/(w/2)); boxes of 0.05."""
    edges = np.arange(0.0, 12.0 + 1e-9, 0.05)
    z, dz = 0.5 * (edges[1:] + edges[:-1]), np.diff(edges)
    z0, w, V = 6.0, 0.8, 3.0
    vx = V * w * np.log1p(np.exp((z - z0) / w))
    pzz = np.exp(-z / 2.0)
    zstar = z0 + w * math.log((1 - w / 2) / (w / 2))
    got = reference_height(z, dz, np.full(z.size, 0.5), vx, pzz, np.ones(z.size, bool))
    assert got == pytest.approx(zstar, abs=0.01)
    # empty boxes are skipped, not read as zero velocity: same answer as the occupied boxes alone
    occ = np.ones(z.size, bool)
    occ[::7] = False
    phi = np.full(z.size, 0.5)
    holes = reference_height(z, dz, phi, np.where(occ, vx, 0.0), np.where(occ, pzz, 0.0), occ)
    alone = reference_height(z[occ], dz[occ], phi[occ], vx[occ], pzz[occ], np.ones(occ.sum(), bool))
    assert holes == alone
    # (this peak is broad: P_zz dv/dz is within 0.2 % over z* +- 0.1 d, so the holes' 1-2 % gradient errors
    # move z_r by up to 0.1 d; measured 6.225 against 6.324)
    assert abs(holes - zstar) < 0.15


def _dilute_softplus_profile():
    """The softplus profile of the test above over a bed that thins into the air: phi 0.5 below z = 5, then
    0.5 exp(-(z - 5)) (saltation-like), on 0.05 d boxes up to 20 d; z* as above."""
    edges = np.arange(0.0, 20.0 + 1e-9, 0.05)
    z, dz = 0.5 * (edges[1:] + edges[:-1]), np.diff(edges)
    z0, w, V = 6.0, 0.8, 3.0
    vx = V * w * np.log1p(np.exp((z - z0) / w))
    phi = np.where(z < 5.0, 0.5, 0.5 * np.exp(-(z - 5.0)))
    return z, dz, phi, vx, np.exp(-z / 2.0), z0 + w * math.log((1 - w / 2) / (w / 2))


def test_the_sample_adaptive_rule_converges_with_statistics_where_a_fixed_window_does_not():
    """Grain samples per box S phi (S: the statistics); <v_x> of each box with the noise of its sample mean,
    sigma = (0.7 <v_x> + 0.01)/sqrt(samples) (fluctuations scale with the mean flow: small in the bed, large in
    the dilute layer). Over 20 noise draws the fixed ±0.25 d window puts the maximum in the noisy air (errors of
    several d at every S below 1e5), while the adaptive rule (ZR_MIN_SAMPLES samples per fit window) lands near
    z* and its rms error falls as S grows (measured: 0.47, 0.27, 0.25, 0.18 d at S = 1e3, 3e3, 1e4, 1e5; its
    wide windows at small S bias it low: mean -0.45 d at 1e3)."""
    z, dz, phi, vx, pzz, zstar = _dilute_softplus_profile()
    occ = np.ones(z.size, bool)
    rms = {}
    for stats in (1e3, 1e4, 1e5):
        samples = stats * phi
        fixed, adaptive = [], []
        for seed in range(20):
            noisy = vx + np.random.default_rng(seed).normal(0.0, (0.7 * vx + 0.01) / np.sqrt(samples))
            fixed.append(reference_height(z, dz, phi, noisy, pzz, occ) - zstar)
            adaptive.append(reference_height(z, dz, phi, noisy, pzz, occ, 0.25, samples, ZR_MIN_SAMPLES) - zstar)
        rms[stats] = float(np.sqrt(np.mean(np.square(adaptive))))
        assert np.max(np.abs(adaptive)) < 1.0, stats
        if stats < 1e5:
            assert np.max(np.abs(fixed)) > 2.0, stats  # the scene does discriminate the two rules
    assert rms[1e5] < rms[1e4] < rms[1e3] and rms[1e5] < 0.25


def test_with_ample_samples_the_adaptive_rule_is_the_fixed_window():
    """Where every ±window already holds min_samples, the adaptive windows are the fixed ones: the same z_r."""
    z, dz, phi, vx, pzz, _ = _dilute_softplus_profile()
    occ = np.ones(z.size, bool)
    for window in (0.125, 0.25, 0.5):
        fixed = reference_height(z, dz, phi, vx, pzz, occ, window)
        assert reference_height(z, dz, phi, vx, pzz, occ, window, np.full(z.size, 1e9), 1e4) == fixed


def test_the_sample_window_grows_until_it_holds_the_samples_and_never_past_an_end():
    z = np.arange(10) * 0.05 + 0.025
    samples = np.array([100, 100, 100, 1, 1, 1, 1, 1, 100, 100], float)
    assert sample_window(z, samples, 5, 0.05, 3) == (4, 6)  # the half-width floor: one box each side
    assert sample_window(z, samples, 5, 0.0, 1) == (5, 5)
    assert sample_window(z, samples, 5, 0.05, 100) == (2, 8)  # grown to hold the 100 samples
    assert sample_window(z, samples, 1, 0.05, 500) is None  # would need a box below the profile
    assert sample_window(z, samples, 8, 0.05, 1000) is None


def test_load_above_integrates_phi_above_z_r():
    edges = np.array([0.0, 0.5, 1.0, 2.0, 4.0])
    phi = np.array([[0.6, 0.5, 0.2, 0.05], [0.6, 0.4, 0.1, 0.0]])
    # z_r = 0.75: half of box 1, all of boxes 2 and 3
    expect = 0.25 * phi[:, 1] + 1.0 * phi[:, 2] + 2.0 * phi[:, 3]
    np.testing.assert_allclose(load_above(edges, phi, 0.75), expect, rtol=1e-14)
    assert load_above(edges, phi[0], 5.0) == 0.0
    assert load_above(edges, phi[0], -1.0) == pytest.approx(np.sum(phi[0] * np.diff(edges)))


def test_summary_M_star_and_z_r_are_those_of_analyze(tmp_path):
    """summary.json's z_r and M* (with its error) and ``demcouple analyze``'s (transport.json) are one number
    each: both are ``bed_surface_from_rows`` of the same /profiles_onthefly rows (the analysis window starts at
    summary.json's ``steady_from``, the snapshot interval divides the row interval), so they agree exactly,
    on any CPU. (Before, analyze took z_r from the snapshots: summary M* 0.149 against analyze 0.104 on one
    machine, issue 10 item 25.) A short run suffices: nothing here needs a steady state. The snapshot rule's
    own z_r and M* stay in transport.json (``z_r_snapshots``, ``M_star_snapshots``); how close the two rules
    are is a physics check with an ensemble margin (tests/postprocess/test_real_run.py)."""
    import subprocess
    import sys

    from postprocess.cli import analyze_main

    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "demcouple", "run", "examples/fluvial.toml", "--out", str(run), "--quiet",
           "--set", "domain.length=20", "--set", "run.duration=24", "--set", f"run.bed_cache={tmp_path / 'beds'}",
           "--set", "run.vtk_interval=0", "--set", "run.snapshot_interval=0.5"]
    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    done = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert analyze_main([str(run), "--out", str(tmp_path / "ana"), "--no-figures"]) == 0
    tj = json.loads((tmp_path / "ana" / "run" / "transport.json").read_text())
    assert math.isfinite(summary["z_r"]) and tj["z_r"] == summary["z_r"]
    assert tj["M_star"] == summary["M_star"] and tj["M_star_err"] == summary["M_star_err"]
    assert (tj["z_r_err"], tj["M_star_err_zr"]) == (summary["z_r_err"], summary["M_star_err_zr"])  # one jackknife
    assert tj["bed_surface_source"] == "profiles_onthefly"
    assert tj["z_r_onthefly"] == tj["z_r"] and math.isfinite(tj["z_r_snapshots"])
    assert "M_star_provisional" in summary
    # the sample-adaptive rule's z_r and M* beside the main one: the same function of the same rows
    from demcouple import open_run
    from demcouple.diagnostics.bed_surface import bed_surface_from_rows

    adaptive = bed_surface_from_rows(open_run(run).profile_rows, summary["steady_from"], min_samples=ZR_MIN_SAMPLES)
    if adaptive is None:  # a 20 d slab over 24 time units may hold too few samples: null with its reason
        assert summary["z_r_adaptive"] is None and "z_r_adaptive" in summary["null_reasons"]
    else:
        assert (summary["z_r_adaptive"], summary["M_star_adaptive"]) == (adaptive.z_r, adaptive.M_star)


def test_merge_rarefied_matches_the_postprocess_binning_rule():
    """Binned counts merged by ``merge_rarefied`` give the edges postprocess's "merge" rule builds from the
    particle heights themselves (postprocess.profiles.make_edges), for a bed + exponential saltation layer."""
    from demcouple.diagnostics.bed_surface import merge_rarefied, merged_means
    from postprocess.profiles import BinningRule, make_edges

    rng = np.random.default_rng(5)
    n_samples, area = 40, 20.0
    z = np.concatenate([rng.uniform(0.5, 6.0, 4000), 6.0 + rng.exponential(2.0, 600)])
    volume = np.full(z.size, np.pi / 6.0)
    rule = BinningRule()
    expect = make_edges(z, volume, area, n_samples, rule)
    lo = np.floor(z.min() / rule.dz) * rule.dz
    n_fine = int(np.ceil((z.max() + 1e-9 - lo) / rule.dz))
    fine = lo + rule.dz * np.arange(n_fine + 1)
    idx = np.clip(np.searchsorted(fine, z, side="right") - 1, 0, n_fine - 1)
    counts = np.bincount(idx, minlength=n_fine).astype(float)
    phi = np.bincount(idx, weights=volume, minlength=n_fine) / (area * rule.dz * n_samples)
    merged, group = merge_rarefied(fine, phi, counts, rule.phi_dense, rule.min_count)
    np.testing.assert_allclose(merged, expect, rtol=0, atol=1e-9)
    assert np.all(np.diff(group) >= 0) and group[-1] == merged.size - 2
    # dz-weighted means conserve the integral of a field
    dz = np.diff(fine)
    np.testing.assert_allclose(np.sum(merged_means(group, dz, phi) * np.diff(merged)), np.sum(phi * dz))


def test_merge_rarefied_caps_merged_boxes_at_max_height():
    """``max_height`` (postprocess's ``BinningRule.dz_max``) closes a rarefied box once it is that high even with
    too few samples, and a short remainder joins the box below only if the two stay within it; the default (no
    cap) is the z_r rule's merge."""
    from demcouple.diagnostics.bed_surface import merge_rarefied

    edges = np.arange(21) * 0.1  # 20 boxes of 0.1 d
    phi = np.where(np.arange(20) < 5, 0.5, 0.01)  # dense bed of 5 boxes, then rarefied
    samples = np.ones(20)  # 1 sample per box: min_count 100 is never reached
    merged, _ = merge_rarefied(edges, phi, samples, 0.1, 100)
    np.testing.assert_allclose(merged, [0, 0.1, 0.2, 0.3, 0.4, 2.0])  # the rarefied remainder joins the top dense box
    merged, group = merge_rarefied(edges, phi, samples, 0.1, 100, max_height=0.4)
    np.testing.assert_allclose(merged, [0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.9, 1.3, 1.7, 2.0])
    assert np.diff(merged).max() <= 0.4 + 1e-12 and group[-1] == merged.size - 2
    merged, _ = merge_rarefied(edges, phi, samples, 0.1, 100, max_height=0.7)
    np.testing.assert_allclose(merged, [0, 0.1, 0.2, 0.3, 0.4, 0.5, 1.2, 1.9, 2.0])  # 1.2-2.0 would be 0.8 d: no join


def _synthetic_rows(grains_per_box: float, n_rows: int = 20):
    """Profile rows of the dilute softplus profile (``_dilute_softplus_profile``), noise-free, on 0.05 d boxes
    (0.5 time units each): ``count`` grains per box ∝ phi; P_zz all contact (no kinetic part)."""
    z, dz, phi, vx, pzz, _ = _dilute_softplus_profile()
    edges = np.append(z - dz / 2, z[-1] + dz[-1] / 2)
    one = {"count": grains_per_box * phi / 0.5, "phi": phi, "rho_phi_vx": phi * vx, "rho_phi_vz": 0 * phi,
           "rho_phi_vzvz": 0 * phi, "P_con_zz": pzz}
    rows = {k: np.tile(v, (n_rows, 1)) for k, v in one.items()}
    rows.update(t=0.5 * np.arange(1, n_rows + 1), t_start=0.5 * np.arange(n_rows), n_samples=np.full(n_rows, 10),
                edges=edges)
    return rows


def test_summary_carries_the_adaptive_rule_beside_the_main_one():
    """summary.json's z_r_adaptive / M_star_adaptive: the sample-adaptive rule on the same rows; where every
    window is rich in samples it is the main rule's z_r, where none can gather ZR_MIN_SAMPLES it is NaN (null
    with a reason in summary.json)."""
    from demcouple.diagnostics.run_summary import bed_surface_from_profiles

    for grains, same in ((1e5, True), (1e-3, False)):
        out = {"M_star": 0.0, "M_star_err": 0.0}
        bed_surface_from_profiles(out, _synthetic_rows(grains), 0.0)
        assert math.isfinite(out["z_r"])
        if same:
            assert (out["z_r_adaptive"], out["M_star_adaptive"]) == (out["z_r"], out["M_star"])
        else:
            assert math.isnan(out["z_r_adaptive"]) and math.isnan(out["M_star_adaptive"])
