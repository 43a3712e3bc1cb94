"""postprocess.run_numbers (the per-run row of docs/results/paper/runs.csv) and postprocess.zr_convergence on one
tiny real run, plus the halves-drift arithmetic on synthetic series."""
import math

import numpy as np
import pytest

from demcouple import api, open_run
from demcouple.diagnostics.bed_surface import ZR_MIN_SAMPLES, ZR_WINDOW, bed_surface_from_rows
from postprocess import run_numbers as rn
from postprocess import zr_convergence as zc


@pytest.fixture(scope="module")
def tiny_run(make_scene, tmp_path_factory):
    scene = make_scene(run={"duration": 8.0, "profile_interval": 0.25})
    out = tmp_path_factory.mktemp("run_numbers") / "Theta=0.2"
    api.run(scene, out, progress=False)
    return out


def test_the_row_is_the_summary_and_the_main_estimator_is_its_m_star(tiny_run):
    row = rn.run_numbers(tiny_run, group="g")
    s = open_run(tiny_run).summary
    assert row["group"] == "g" and row["point"] == "Theta=0.2" and (row["s"], row["Ga"], row["Theta"]) == (2.65, 50.0, 0.2)
    for key in ("Q_star", "Q_star_err", "M_star", "M_star_err", "vx_star", "z_r"):
        assert row[key] == s[key]
    assert row["t_window"] == pytest.approx(s["t_end"] - s["steady_from"])
    main = rn.estimator_name(ZR_WINDOW)
    assert row[f"M_star@{main}"] == s["M_star"] and row[f"z_r@{main}"] == s["z_r"]
    for w in rn.ZR_ESTIMATORS:  # every estimator evaluated, each a height inside the box
        assert math.isfinite(row[f"z_r@{rn.estimator_name(w)}"]) and 0 < row[f"z_r@{rn.estimator_name(w)}"] < 30
    assert math.isfinite(row["drift_Q"]) and row["drift_Q_sigma"] > 0
    assert row["drift_ok"] == all(abs(row[k]) <= rn.DRIFT_SIGMAS * row[k + "_sigma"]
                                  for k in ("drift_Q", "drift_M") if math.isfinite(row[k]))


def test_the_row_carries_the_sample_adaptive_rule_as_an_estimator(tiny_run):
    run = open_run(tiny_run)
    s, rows = run.summary, run.profile_rows
    row = rn.run_numbers(tiny_run, adaptive=(ZR_MIN_SAMPLES, 100.0))
    for n in (ZR_MIN_SAMPLES, 100.0):  # this tiny run holds too few samples for the first: NaN, like summary.json
        name = rn.adaptive_name(n)
        surface = bed_surface_from_rows(rows, s["steady_from"], min_samples=n)
        if surface is None:
            assert math.isnan(row[f"M_star@{name}"]) and math.isnan(row[f"z_r@{name}"])
        else:
            assert (row[f"M_star@{name}"], row[f"z_r@{name}"]) == (surface.M_star, surface.z_r)
    assert math.isfinite(row["z_r@zr_n100"])
    default = rn.adaptive_name(ZR_MIN_SAMPLES)  # the same rule and rows as summary.json's adaptive numbers
    z_summary = rn._number(s["z_r_adaptive"])  # null (NaN as read) where no window gathers the samples
    assert math.isnan(z_summary) == math.isnan(row[f"z_r@{default}"])
    if math.isfinite(z_summary):
        assert row[f"z_r@{default}"] == z_summary and row[f"M_star@{default}"] == s["M_star_adaptive"]


def test_half_drift_of_a_step_series_is_the_step_over_the_mean():
    t = np.linspace(0.0, 10.0, 1001)[:-1]
    x = np.where(t < 5.0, 1.0, 1.5)
    m1, e1, m2, e2 = rn._half_means(t, x, 0.0, 10.0)
    assert (m1, m2) == (1.0, 1.5) and e1 == e2 == 0.0
    drift, sigma = rn._drift(m1, e1, m2, e2, 1.25)
    assert drift == pytest.approx(0.4) and sigma == 0.0
    assert all(math.isnan(v) for v in rn._drift(1.0, 0.1, 1.0, 0.1, 0.0))  # no transport: undefined, not inf


def test_convergence_table_ends_at_the_full_window_estimate(tiny_run):
    run = open_run(tiny_run)
    s, rows = run.summary, run.profile_rows
    table = zc.convergence_table(rows, s["steady_from"], s["t_end"], adaptive=(ZR_MIN_SAMPLES, 100.0))
    assert set(table[0]) == set(zc.COLUMNS)
    for w in rn.ZR_ESTIMATORS:
        full = bed_surface_from_rows(rows, s["steady_from"], window=w)
        mine = [r for r in table if r["estimator"] == rn.estimator_name(w)]
        last_time = [r for r in mine if r["kind"] == "time"][-1]
        all_rows = [r for r in mine if r["kind"] == "samples" and r["stride"] == 1][0]
        for r in (last_time, all_rows):
            assert r["z_r"] == full.z_r and r["M_star"] == full.M_star
        n_time = [r["n_rows"] for r in mine if r["kind"] == "time"]
        assert n_time == sorted(n_time)  # growing windows hold more rows
        n_all = all_rows["n_rows"]
        for r in mine:
            if r["kind"] == "samples":  # every k-th row of the window (thinned before the window is cut)
                assert r["n_rows"] <= -(-len(rows["t"]) // r["stride"]) and r["n_rows"] <= n_all
    for n in (ZR_MIN_SAMPLES, 100.0):  # this tiny run holds too few samples for the first: no z_r, NaN
        adaptive = [r for r in table if r["estimator"] == rn.adaptive_name(n)]
        full = bed_surface_from_rows(rows, s["steady_from"], min_samples=n)
        assert len(adaptive) == len(zc.FRACTIONS) + len(zc.STRIDES)
        if full is None:
            assert math.isnan(adaptive[-1]["z_r"]) and math.isnan(adaptive[-1]["M_star"])
        else:
            assert adaptive[-1]["z_r"] == full.z_r and adaptive[-1]["M_star"] == full.M_star
    assert math.isfinite([r for r in table if r["estimator"] == "zr_n100"][-1]["z_r"])
    sp = zc.spread(table)
    assert sp["z_r_min"] <= s["z_r"] <= sp["z_r_max"] and sp["M_star_min"] <= s["M_star"] <= sp["M_star_max"]


def test_the_row_carries_the_load_law_terms_at_z_r(tiny_run):
    from postprocess.bed_friction import bed_friction

    row = rn.run_numbers(tiny_run)
    run = open_run(tiny_run)
    direct = bed_friction(run.profile_rows, run.summary["z_r"], run.summary["steady_from"])
    assert row["mu_zr"] == direct.mu and row["P_zz_zr"] == direct.P_zz and row["shear_zr"] == direct.shear
    assert row["Theta_f_zr"] == pytest.approx(row["Theta"] - row["shear_zr"])
    for w in rn.ZR_ESTIMATORS:
        name = rn.estimator_name(w)
        assert row[f"mu_zr@{name}"] == bed_friction(run.profile_rows, row[f"z_r@{name}"], run.summary["steady_from"]).mu


def test_convergence_plot_keeps_a_stray_short_window_maximum_off_the_scale(tmp_path):
    # a 5 % window of dilute saltation can put the maximum in the air (z_r = 180 d); NaN where no row was left
    rows = [{"kind": kind, "estimator": "zr_w0.25", "window_d": 0.25, "t_span": t, "stride": stride,
             "n_rows": 10, "n_samples": n, "z_r": z, "M_star": 0.2, "M_star_err": 0.01}
            for kind, t, stride, n, z in (("time", 2.5, 1, 100, 180.0), ("time", 25.0, 1, 1000, 9.5),
                                          ("time", 50.0, 1, 2000, 9.2), ("samples", 50.0, 2, 1000, float("nan")),
                                          ("samples", 50.0, 1, 2000, 9.2))]
    zc.plot(rows, tmp_path / "zr.png", title="synthetic")
    assert (tmp_path / "zr.png").stat().st_size > 5_000


def test_the_load_drift_holds_z_r_fixed_and_the_z_r_scatter_is_its_own_column(tiny_run):
    """drift_M is the change of the load above the window's z_r between the halves (window_load at that z_r);
    drift_z_r the difference of the halves' own z_r, which moves M* without any change of the load."""
    from demcouple.diagnostics.bed_surface import window_load

    row = rn.run_numbers(tiny_run)
    run = open_run(tiny_run)
    rows, s = run.profile_rows, run.summary
    t0, t1 = s["steady_from"], s["t_end"]
    mid = 0.5 * (t0 + t1)
    (m1, e1, _), (m2, e2, _) = (window_load(rows, s["z_r"], a, b) for a, b in ((t0, mid), (mid, math.inf)))
    assert row["drift_M_rule"] == rn.DRIFT_M_RULE
    assert row["drift_M"] == pytest.approx((m2 - m1) / s["M_star"], rel=1e-12)
    assert row["drift_M_sigma"] == pytest.approx(math.hypot(e1, e2) / s["M_star"], rel=1e-12)
    halves = [bed_surface_from_rows(rows, a, b) for a, b in ((t0, mid), (mid, math.inf))]
    assert row["drift_z_r"] == halves[1].z_r - halves[0].z_r


def test_window_load_at_the_windows_own_z_r_is_its_m_star(tiny_run):
    from demcouple.diagnostics.bed_surface import window_load

    run = open_run(tiny_run)
    full = bed_surface_from_rows(run.profile_rows, run.summary["steady_from"])
    m, err, load = window_load(run.profile_rows, full.z_r, run.summary["steady_from"])
    assert (m, err) == (full.M_star, full.M_star_err) and np.array_equal(load, full.load)
    lower, _, _ = window_load(run.profile_rows, full.z_r - 0.5, run.summary["steady_from"])
    assert lower > m  # the load above a lower height is larger
    assert all(math.isnan(v) for v in window_load(run.profile_rows, full.z_r, 1e9)[:2])  # no row in the window


def test_z_r_of_identical_rows_has_no_scatter_and_of_a_real_run_a_finite_one(tiny_run):
    """Rows that are copies of one row: every delete gives the same z_r and M* (to rounding), so both jackknife
    errors are 0.
    The tiny run's rows: finite errors, and the row carries them."""
    from demcouple.diagnostics.bed_surface import z_r_jackknife

    run = open_run(tiny_run)
    rows, s = run.profile_rows, run.summary
    n = len(rows["t"])
    per_row = lambda k, v: k not in ("t", "t_start") and np.ndim(v) >= 1 and np.shape(v)[0] == n  # noqa: E731
    copies = {k: (np.repeat(np.asarray(v)[n // 2:n // 2 + 1], n, axis=0) if per_row(k, v) else v)
              for k, v in rows.items()}
    assert z_r_jackknife(copies, s["steady_from"]) == pytest.approx((0.0, 0.0), abs=1e-12)  # rounding only
    z_err, m_err = z_r_jackknife(rows, s["steady_from"])
    assert math.isfinite(z_err) and z_err >= 0 and math.isfinite(m_err) and m_err >= 0
    row = rn.run_numbers(tiny_run)
    assert (row["z_r_err"], row["M_star_err_zr"]) == (z_err, m_err) == (s["z_r_err"], s["M_star_err_zr"])


def test_every_rule_carries_its_own_errors_and_the_adaptive_rule_its_jackknife(tiny_run):
    """M_star_err@<est>: the block error at that estimator's z_r (summary.json's for its own rule); the adaptive
    rule's jackknife is z_r_jackknife with its min_samples, which with min_samples = 0 is summary.json's rule."""
    from demcouple.diagnostics.bed_surface import z_r_jackknife

    run = open_run(tiny_run)
    rows, s = run.profile_rows, run.summary
    row = rn.run_numbers(tiny_run, adaptive=(100.0,))
    assert row[f"M_star_err@{rn.estimator_name(ZR_WINDOW)}"] == s["M_star_err"]
    surface = bed_surface_from_rows(rows, s["steady_from"], min_samples=100.0)
    assert row["M_star_err@zr_n100"] == surface.M_star_err and math.isfinite(surface.M_star_err)
    assert (row["z_r_err@zr_n100"], row["M_star_err_zr@zr_n100"]) == z_r_jackknife(rows, s["steady_from"],
                                                                                   min_samples=100.0)
    assert z_r_jackknife(rows, s["steady_from"], min_samples=0.0) == (s["z_r_err"], s["M_star_err_zr"])
    assert all(math.isfinite(row[k]) and row[k] >= 0 for k in ("z_r_err@zr_n100", "M_star_err_zr@zr_n100"))
    assert row["mu_zr_err@zr_n100"] >= 0


def test_convergence_plot_of_a_window_without_rows_is_a_figure_that_says_so(tmp_path):
    rows = [{"kind": kind, "estimator": "zr_w0.25", "window_d": 0.25, "t_span": 0.0, "stride": 1, "n_rows": 0,
             "n_samples": 0, "z_r": float("nan"), "M_star": float("nan"), "M_star_err": float("nan")}
            for kind in ("time", "samples")]
    zc.plot(rows, tmp_path / "zr.png", title="no rows")  # a short run (a pilot): no z_r, no log axis to draw
    assert (tmp_path / "zr.png").stat().st_size > 5_000
