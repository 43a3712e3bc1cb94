"""The paper's fit over (s, Ga, slope) groups (postprocess.paper_fit): synthetic data of known c_M, mu_b, Theta_t
recovered within their intervals and wrong values rejected, the collapse rms, the z_r-estimator systematic range,
the runs.csv round trip and fit.json recomputed from runs.csv."""
import math

import numpy as np
import pytest

from postprocess.laws import slope_factor
from postprocess.paper_fit import (RUN_COLUMNS, compare_fits, eq1_residuals, fit_from_csv, fit_paper, fit_paper_models,
                                   read_fit_json, read_runs_csv, write_fit_json, write_runs_csv)
from postprocess.scaling import _pooled_mu_b, fit_eq1, fit_pooled_c_M, fit_pooled_mu_b, fit_threshold_slope

C_M, MU_B = 1.7, 0.63
# (label, s, Ga, alpha_deg, Theta_t (zero slope), vx_t (zero slope)); the slope group is generated through Eq. (5)
GROUPS = (("fluvial_s2.65_Ga50_a0", 2.65, 50.0, 0.0, 0.05, 1.1),
          ("aeolian_s2000_Ga5_a0", 2000.0, 5.0, 0.0, 0.01, 0.9),
          ("fluvial_s2.65_Ga50_a5", 2.65, 50.0, 5.0, 0.05, 1.1))
SIGMA_M = 0.004  # [-] absolute Gaussian noise on M*
SIGMA_Q = 0.01  # [-] absolute Gaussian noise on Q* (the fits are unweighted: homoscedastic errors)
N_REP = 200


@pytest.fixture
def rng():
    return np.random.default_rng(1682020)


def make_rows(rng=None, n=8, groups=GROUPS, sigma_m=SIGMA_M, sigma_q=SIGMA_Q):
    """Theta^alpha from 2 Theta_t to Theta_t + 0.4: M* = (Theta^alpha - Theta_t)/mu_b, Theta = f Theta^alpha,
    Q* = sqrt(f) vx_t M* (1 + c_M M*) (Eqs. (1), (5), (Loadfinal)); noise only when ``rng`` is given."""
    rows = []
    for label, s, ga, alpha, theta_t, vx_t in groups:
        f = float(slope_factor(alpha, s, MU_B))
        for k, th_a in enumerate(np.linspace(2 * theta_t, theta_t + 0.4, n)):
            m = (th_a - theta_t) / MU_B
            q = math.sqrt(f) * vx_t * m * (1 + C_M * m)
            if rng is not None:
                m += sigma_m * rng.standard_normal()
                q += sigma_q * rng.standard_normal()
            rows.append({"group": label, "point": f"{label}_{k}", "s": s, "Ga": ga, "alpha_deg": alpha,
                         "Theta": f * th_a, "M_star": m, "Q_star": q, "steady": True, "n_particles": 10000})
    return rows


def group(fit, alpha, s=2.65):
    return next(g for g in fit["groups"] if g["alpha_deg"] == alpha and g["s"] == s)


def covers(number, x):
    return number["ci_low"] <= x <= number["ci_high"]


def test_exact_data_recovered_to_1e8():
    fit = fit_paper(make_rows())
    assert len(fit["groups"]) == 3 and fit["n_runs_fitted"] == 24
    for label, s, _, alpha, theta_t, vx_t in GROUPS:
        g = group(fit, alpha, s)
        assert g["group"] == label
        assert g["Theta_t"]["value"] == pytest.approx(theta_t, rel=1e-8)
        assert g["Theta_t_alpha"]["value"] == pytest.approx(theta_t * slope_factor(alpha, s, MU_B), rel=1e-8)
        assert g["mu_b"]["value"] == pytest.approx(MU_B, rel=1e-8)
        assert g["vx_t"]["value"] == pytest.approx(vx_t, rel=1e-8)
        assert g["c_M"]["value"] == pytest.approx(C_M, rel=1e-8)
    assert fit["c_M"]["value"] == pytest.approx(C_M, rel=1e-8)
    assert fit["mu_b"]["value"] == pytest.approx(MU_B, rel=1e-8)
    assert fit["collapse_rms_log"] < 1e-12 and fit["collapse_n_runs"] == 24


def test_noisy_data_recovered_within_intervals_and_wrong_values_rejected(rng):
    rows = make_rows(rng)
    fit = fit_paper(rows)
    assert covers(fit["c_M"], C_M) and not covers(fit["c_M"], 3.0)
    assert covers(fit["mu_b"], MU_B) and not covers(fit["mu_b"], 0.9)
    for _, s, _, alpha, theta_t, vx_t in GROUPS:
        g = group(fit, alpha, s)
        assert covers(g["Theta_t"], theta_t) and not covers(g["Theta_t"], 2 * theta_t), (s, alpha)
        assert covers(g["mu_b"], MU_B) and not covers(g["mu_b"], 0.9), (s, alpha)
        assert covers(g["vx_t"], vx_t) and not covers(g["vx_t"], 1.5 * vx_t), (s, alpha)
        assert covers(g["c_M"], C_M), (s, alpha)
    slope = group(fit, 5.0)
    assert covers(slope["Theta_t_alpha"], 0.05 * slope_factor(5.0, 2.65, MU_B))
    # the slope group read without Eq. (5) (alpha taken as 0) gives a mu_b its interval rejects
    on_slope = [r for r in rows if r["alpha_deg"] == 5.0]
    plain = fit_threshold_slope([r["Theta"] for r in on_slope], [r["M_star"] for r in on_slope], 0.0, 2.65)
    assert not plain.mu_b.covers(MU_B)


def test_slope_intervals_cover_at_the_stated_rate(rng):
    """Coverage of the slope fits' 95 % intervals over N_REP synthetic series (M* noise 0.01)."""
    f5, f10 = float(slope_factor(5.0, 2.65, MU_B)), float(slope_factor(10.0, 100.0, MU_B))
    hits = {"mu_b": 0, "Theta_t": 0, "Theta_t_alpha": 0, "pooled_mu_b": 0}
    for _ in range(N_REP):
        th_a = np.linspace(0.1, 0.45, 8)
        m5 = (th_a - 0.05) / MU_B + 0.01 * rng.standard_normal(8)
        m10 = (th_a - 0.05) / MU_B + 0.01 * rng.standard_normal(8)
        m0 = (th_a - 0.05) / MU_B + 0.01 * rng.standard_normal(8)
        one = fit_threshold_slope(f5 * th_a, m5, 5.0, 2.65)
        hits["mu_b"] += one.mu_b.covers(MU_B)
        hits["Theta_t"] += one.Theta_t.covers(0.05)
        hits["Theta_t_alpha"] += one.Theta_t_alpha.covers(0.05 * f5)
        pooled = fit_pooled_mu_b([(f5 * th_a, m5, 5.0, 2.65), (f10 * th_a, m10, 10.0, 100.0), (th_a, m0, 0.0, 2.65)])
        hits["pooled_mu_b"] += pooled.covers(MU_B)
    for key, h in hits.items():
        # binomial(200, 0.95): 2.5 %-97.5 % quantiles 0.92-0.98; the stated band is wider
        assert 0.88 <= h / N_REP <= 0.99, (key, h / N_REP)


def test_pooled_c_M_and_mu_b_cover_at_the_stated_rate(rng):
    hits = {"c_M": 0, "mu_b": 0}
    for _ in range(N_REP):
        fit = fit_paper(make_rows(rng))
        hits["c_M"] += covers(fit["c_M"], C_M)
        hits["mu_b"] += covers(fit["mu_b"], MU_B)
    for key, h in hits.items():
        assert 0.88 <= h / N_REP <= 0.99, (key, h / N_REP)


def test_pooled_c_M_of_one_group_is_the_fieller_interval_of_eq1(rng):
    rows = [r for r in make_rows(rng) if r["s"] == 2000.0]
    m, q = [r["M_star"] for r in rows], [r["Q_star"] for r in rows]
    one, pooled = fit_eq1(m, q), fit_pooled_c_M([(m, q)])
    for a, b in ((pooled.c_M.value, one[1].value), (pooled.c_M.ci_low, one[1].ci_low),
                 (pooled.c_M.ci_high, one[1].ci_high), (pooled.vx_t[0].value, one[0].value)):
        assert a == pytest.approx(b, rel=1e-9)


def test_pooled_c_M_finds_the_global_minimum_where_the_groups_own_values_do_not_bracket_it(rng):
    """A dense group (c_M 0.2, M* to 1.4) beside a dilute one whose own c_M is negative (-4.7): the joint RSS(c)
    has its global minimum inside the groups' range but a pole-like maximum between (where 1 + c M* ~ 0 for the
    dense group's largest M*), so a root of dRSS/dc bracketed by the groups' own values is not there; the fit
    must still return the minimum a brute-force scan of RSS finds (the z_r estimator zr_w0 of runs.csv, which
    gave NaN and so left the global sys range)."""
    m_dense, m_dilute = np.linspace(0.1, 1.4, 6), np.array([0.06, 0.11, 0.16])
    q_dense = 1.2 * m_dense * (1 + 0.2 * m_dense) * (1 + 0.01 * rng.standard_normal(6))
    q_dilute = 0.3 * m_dilute * (1 - 4.7 * m_dilute) * (1 + 0.01 * rng.standard_normal(3))
    series = [(m_dense, q_dense), (m_dilute, q_dilute)]
    assert fit_eq1(m_dilute, q_dilute)[1].value < -4.0

    def rss(c):  # per group: vx_t by least squares at this c
        total = 0.0
        for m, q in series:
            x = m * (1 + c * m)
            total += float(np.sum((q - (q @ x) / (x @ x) * x) ** 2))
        return total

    grid = np.linspace(-10.0, 10.0, 200001)
    brute = grid[int(np.argmin([rss(c) for c in grid]))]
    pooled = fit_pooled_c_M(series)
    assert pooled.c_M.value == pytest.approx(brute, abs=2e-4)
    assert rss(pooled.c_M.value) <= rss(brute) + 1e-15
    assert pooled.c_M.ci_low <= pooled.c_M.value <= pooled.c_M.ci_high


def test_pooled_mu_b_profile_equals_the_linear_pooled_fit_at_zero_slope(rng):
    rows = make_rows(rng, groups=GROUPS[:2])
    data = [([r["Theta"] for r in rows if r["s"] == s], [r["M_star"] for r in rows if r["s"] == s]) for s in
            (2.65, 2000.0)]
    linear = _pooled_mu_b(data, 0.95)
    profile = fit_pooled_mu_b([(th, m, 0.0, s) for (th, m), s in zip(data, (2.65, 2000.0))])
    for a, b in ((profile.value, linear.value), (profile.ci_low, linear.ci_low), (profile.ci_high, linear.ci_high)):
        assert a == pytest.approx(b, rel=1e-9)


def test_pooled_mu_b_of_one_slope_group_equals_the_group_fit(rng):
    rows = [r for r in make_rows(rng) if r["alpha_deg"] == 5.0]
    th, m = [r["Theta"] for r in rows], [r["M_star"] for r in rows]
    one, pooled = fit_threshold_slope(th, m, 5.0, 2.65).mu_b, fit_pooled_mu_b([(th, m, 5.0, 2.65)])
    for a, b in ((pooled.value, one.value), (pooled.ci_low, one.ci_low), (pooled.ci_high, one.ci_high)):
        assert a == pytest.approx(b, rel=1e-9)


def test_collapse_rms_log_equals_the_hand_computed_rms(rng):
    rows = make_rows()
    for r, factor in zip(rows, np.exp(0.1 * rng.standard_normal(len(rows)))):
        r["Q_star"] *= factor
    fit = fit_paper(rows)
    logs = []
    for r in rows:
        g = group(fit, r["alpha_deg"], r["s"])
        f = float(slope_factor(r["alpha_deg"], r["s"], g["mu_b"]["value"]))
        law = g["vx_t_pooled"]["value"] * r["M_star"] * (1 + fit["c_M"]["value"] * r["M_star"])
        logs.append(math.log(r["Q_star"] / math.sqrt(f) / law))
    assert fit["collapse_rms_log"] == pytest.approx(math.sqrt(np.mean(np.square(logs))), rel=1e-12)
    assert fit["collapse_rms_log"] > 0.03
    residuals = eq1_residuals(rows, fit)
    assert len(residuals) == fit["collapse_n_runs"] == len(rows)
    assert math.sqrt(np.mean([x["ln_ratio"] ** 2 for x in residuals])) == pytest.approx(fit["collapse_rms_log"],
                                                                                         rel=1e-12)


def _with_estimator(rows, column):
    return [dict(r, M_star=r[column]) for r in rows]


def test_systematic_range_holds_every_estimator_and_is_a_point_for_one(rng):
    rows = make_rows(rng)
    for r in rows:  # two other z_r estimators: M* 12 % higher, and 6 % lower plus scatter
        r["M_star@high"] = 1.12 * r["M_star"]
        r["M_star@low"] = 0.94 * r["M_star"] + 0.003 * rng.standard_normal()
    fit = fit_paper(rows)
    assert fit["estimators"] == ["main", "high", "low"]
    refits = {"main": fit_paper(make_rows(np.random.default_rng(1682020))),
              "high": fit_paper(_with_estimator(rows, "M_star@high")),
              "low": fit_paper(_with_estimator(rows, "M_star@low"))}
    for key in ("c_M", "mu_b"):
        values = [refits[e][key]["value"] for e in ("high", "low")] + [fit[key]["value"]]
        assert fit[key]["sys_low"] == pytest.approx(min(values), rel=1e-12)
        assert fit[key]["sys_high"] == pytest.approx(max(values), rel=1e-12)
        assert fit[key]["sys_high"] > fit[key]["sys_low"]
        for e in ("high", "low"):
            assert fit[key]["sys_by_estimator"][e] == pytest.approx(refits[e][key]["value"], rel=1e-12)
    for k, g in enumerate(fit["groups"]):
        for name in ("Theta_t", "mu_b", "vx_t", "c_M"):
            for e in ("high", "low"):
                assert g[name]["sys_low"] <= refits[e]["groups"][k][name]["value"] <= g[name]["sys_high"]
    assert fit["collapse_rms_log_sys_low"] <= fit["collapse_rms_log"] <= fit["collapse_rms_log_sys_high"]

    single = fit_paper([dict(r, **{"M_star@same": r["M_star"]}) for r in make_rows(rng)])
    for number in [single["c_M"], single["mu_b"]] + [g[n] for g in single["groups"] for n in ("Theta_t", "c_M")]:
        assert number["sys_low"] == number["sys_high"] == number["value"]


def test_an_estimator_some_runs_of_a_group_lack_is_left_out_of_that_group_and_of_the_globals(rng):
    # an estimator added after half of one group's run.h5 were gone: a refit on those 4 of 8 runs would move the
    # group's numbers by the runs left out, not by the z_r rule, so only the complete groups refit with it
    rows = make_rows(rng)
    fluvial = [r for r in rows if r["alpha_deg"] == 0.0 and r["s"] == 2.65]
    for r in rows:
        if r not in fluvial[::2]:
            r["M_star@late"] = 1.1 * r["M_star"]
    fit = fit_paper(rows)
    assert fit["estimators"] == ["main", "late"]
    a0 = group(fit, 0.0)
    for name in ("Theta_t", "mu_b", "vx_t", "c_M"):
        assert a0[name]["sys_by_estimator"]["late"] is None
        assert a0[name]["sys_low"] == a0[name]["sys_high"] == a0[name]["value"]
    for alpha, s in ((0.0, 2000.0), (5.0, 2.65)):  # complete groups: refitted as on their own
        alone = fit_paper(_with_estimator([r for r in rows if r["alpha_deg"] == alpha and r["s"] == s],
                                          "M_star@late"))
        for name in ("Theta_t", "mu_b", "vx_t", "c_M"):
            assert group(fit, alpha, s)[name]["sys_by_estimator"]["late"] == pytest.approx(
                group(alone, alpha, s)[name]["value"], rel=1e-12)
    for key in ("c_M", "mu_b"):  # the global fits under "late" would hold two groups of three: not in the range
        assert fit[key]["sys_by_estimator"]["late"] is None
        assert fit[key]["sys_low"] == fit[key]["sys_high"] == fit[key]["value"]
    assert math.isnan(fit["collapse_rms_log_by_estimator"]["late"])
    assert any("fluvial_s2.65_Ga50_a0 (4 of 8)" in n for n in fit["notes"])
    assert any("late refitted 2 of the 3 groups" in n for n in fit["notes"])


def test_small_groups_unsteady_and_nonfinite_rows_are_counted_not_fatal(rng):
    rows = make_rows(rng)
    rows += [{"group": "tiny", "point": f"tiny_{k}", "s": 100.0, "Ga": 10.0, "alpha_deg": 0.0, "Theta": 0.1 + k,
              "M_star": 0.1, "Q_star": 0.1, "steady": True} for k in range(2)]
    rows[0]["steady"] = False
    rows[1]["M_star"] = float("nan")
    fit = fit_paper(rows)
    assert fit["n_runs"] == 26 and fit["n_unsteady"] == 1 and fit["n_nonfinite"] == 1
    assert fit["n_runs_fitted"] == 23 and len(fit["groups"]) == 3
    assert fit["skipped_groups"] == ["aeolian_s100_Ga10_a0 (2 runs)"]
    assert any("aeolian_s100_Ga10_a0" in n for n in fit["notes"])
    dropped = fit_paper(rows, drop_unsteady=True)
    assert dropped["n_runs_fitted"] == 22 and dropped["options"]["drop_unsteady"] is True
    empty = fit_paper(rows[-2:])
    assert empty["groups"] == [] and empty["c_M"]["value"] is None and empty["collapse_n_runs"] == 0
    replicates = [dict(r, Theta=0.2, point=f"rep{k}") for k, r in enumerate(rows[-2:] * 2)]  # one Theta: no line
    assert fit_paper(replicates)["skipped_groups"][0].startswith("aeolian_s100_Ga10_a0 (4 runs, fewer than 2")


def test_runs_csv_round_trip(tmp_path, rng):
    rows = make_rows(rng)
    rows[3].update({"M_star_err": float("nan"), "steady": False, "drift_ok": None, "M_star@zr_w0": 0.1 / 3,
                    "z_r@zr_w0": 4.25})
    rows[5]["Q_star_err"] = None
    header = write_runs_csv(reversed(rows), tmp_path / "runs.csv")
    assert header[:len(RUN_COLUMNS)] == list(RUN_COLUMNS) and header[len(RUN_COLUMNS):] == ["M_star@zr_w0",
                                                                                            "z_r@zr_w0"]
    back = read_runs_csv(tmp_path / "runs.csv")
    assert [r["point"] for r in back] == sorted(r["point"] for r in rows)
    by_point = {r["point"]: r for r in back}
    for r in rows:
        b = by_point[r["point"]]
        assert set(b) == set(header)
        for k in header:
            if k in ("steady", "drift_ok", "clean"):
                assert b[k] == r.get(k)
            elif k in ("group", "sweep", "point", "drift_M_rule"):  # text columns
                assert b[k] == r.get(k, "")
            elif r.get(k) is None or (isinstance(r[k], float) and math.isnan(r[k])):
                assert isinstance(b[k], float) and math.isnan(b[k]), k
            else:
                assert b[k] == r[k], k  # floats bit for bit
    assert all(type(r["n_particles"]) is int for r in back)
    write_runs_csv(back, tmp_path / "again.csv")
    assert (tmp_path / "again.csv").read_text() == (tmp_path / "runs.csv").read_text()


def test_fit_json_is_recomputed_from_runs_csv(tmp_path, rng):
    rows = make_rows(rng)
    for r in rows:
        r["M_star@zr_w0"] = 1.05 * r["M_star"]
    write_runs_csv(rows, tmp_path / "runs.csv")
    fit = fit_paper_models(rows)
    assert fit["model_variants"] == {}
    assert compare_fits(fit_from_csv(tmp_path / "runs.csv"), fit, rtol=0.0, atol=0.0) == []
    write_fit_json(fit, tmp_path / "fit.json")
    stored = read_fit_json(tmp_path / "fit.json")
    assert list(stored) == sorted(stored)
    assert compare_fits(fit_from_csv(tmp_path / "runs.csv", **stored["options"]), stored) == []
    changed = [dict(r, Q_star=r["Q_star"] * (1.001 if k == 0 else 1.0)) for k, r in enumerate(rows)]
    diffs = compare_fits(fit_paper_models(changed), stored)
    assert any(d.startswith("/c_M/value") for d in diffs) and any("/groups[0]/vx_t" in d for d in diffs)
    assert compare_fits({"a": [1.0, None]}, {"a": [1.0, float("nan")], "b": 1}) == ["/b: only in second"]


def relative_error_rows(rng, sigma_m=SIGMA_M, sigma_q_rel=0.02):
    """Heteroscedastic data: Q* with a 2 % error, M* with SIGMA_M, both stated in the rows' error columns."""
    rows = make_rows()
    for r in rows:
        r["M_star_err"], r["Q_star_err"] = sigma_m, sigma_q_rel * r["Q_star"]
        r["M_star"] += sigma_m * rng.standard_normal()
        r["Q_star"] *= 1 + sigma_q_rel * rng.standard_normal()
    return rows


def test_weighted_fit_recovers_exact_data_and_equals_unweighted_for_equal_errors(rng):
    exact = [dict(r, M_star_err=0.01, Q_star_err=0.01 * (1 + r["Q_star"])) for r in make_rows()]
    fit = fit_paper(exact, weights="errors")
    assert fit["weights"] == "errors" and fit["options"]["weights"] == "errors"
    assert fit["c_M"]["value"] == pytest.approx(C_M, rel=1e-8) and fit["mu_b"]["value"] == pytest.approx(MU_B,
                                                                                                         rel=1e-8)
    for _, s, _, alpha, theta_t, vx_t in GROUPS:
        assert group(fit, alpha, s)["Theta_t"]["value"] == pytest.approx(theta_t, rel=1e-8)
        assert group(fit, alpha, s)["vx_t"]["value"] == pytest.approx(vx_t, rel=1e-8)
    # equal Q* errors, M* exact, no slope group (there the error of Q*^alpha is sigma_Q*/sqrt(f)): same weights
    noisy = [dict(r, M_star_err=1e-12, Q_star_err=0.01) for r in make_rows(rng, groups=GROUPS[:2])]
    weighted, plain = fit_paper(noisy, weights="errors"), fit_paper(noisy)
    assert compare_fits(weighted["groups"], plain["groups"], rtol=1e-9) == []
    assert weighted["c_M"]["value"] == pytest.approx(plain["c_M"]["value"], rel=1e-9)
    skewed = relative_error_rows(rng)
    assert fit_paper(skewed, weights="errors")["c_M"]["value"] != pytest.approx(fit_paper(skewed)["c_M"]["value"],
                                                                              rel=1e-3)


def test_weighted_c_M_covers_at_the_stated_rate_with_relative_errors(rng):
    """Weights from sigma_Q* alone (no effective variance) gave 65 % here; unweighted 89-90 %."""
    hits = 0
    for _ in range(N_REP):
        hits += covers(fit_paper(relative_error_rows(rng), weights="errors")["c_M"], C_M)
    assert 0.88 <= hits / N_REP <= 0.99, hits / N_REP


def test_weighted_fit_leaves_out_rows_without_errors(rng):
    rows = relative_error_rows(rng)
    rows[0]["Q_star_err"], rows[1]["M_star_err"] = float("nan"), 0.0
    fit = fit_paper(rows, weights="errors")
    assert fit["n_no_error"] == 2 and fit["n_runs_fitted"] == 22 and fit["no_error_points"] == sorted(
        [rows[0]["point"], rows[1]["point"]])
    assert fit_paper(rows)["n_runs_fitted"] == 24
    with pytest.raises(ValueError, match="weights"):
        fit_paper(rows, weights="Q_star_err")


def test_model_variants_are_fitted_on_their_own(tmp_path):
    """A series run with another model choice (here mixing_length_bed = phi_damped, with mu_b 0.5 and c_M 0.8) is
    fitted as its own group and never pooled: the top level is the default model's fit alone, rows without the
    model columns (older runs.csv rows) count as the default, and the variant recovers its own numbers."""
    default = make_rows()
    for r in default[::2]:
        r.update(tangential_law="spring", mixing_length_bed="wall")
    mu_v, c_v, tt, vx = 0.5, 0.8, 0.05, 1.6
    variant = [{"group": "fluvial_s2.65_Ga50_a0", "point": f"phi_{k}", "s": 2.65, "Ga": 50.0, "alpha_deg": 0.0,
                "Theta": th, "M_star": (th - tt) / mu_v, "Q_star": vx * (th - tt) / mu_v * (1 + c_v * (th - tt) / mu_v),
                "steady": True, "n_particles": 10000, "tangential_law": "spring", "mixing_length_bed": "phi_damped"}
               for k, th in enumerate(np.linspace(0.1, 0.5, 6))]
    fit = fit_paper_models(default + variant)
    assert compare_fits({k: v for k, v in fit.items() if k != "model_variants"}, fit_paper(default)) == []
    assert list(fit["model_variants"]) == ["phi_damped"]
    (g,) = fit["model_variants"]["phi_damped"]["groups"]
    assert g["mu_b"]["value"] == pytest.approx(mu_v, rel=1e-8) and g["c_M"]["value"] == pytest.approx(c_v, rel=1e-8)
    assert g["Theta_t"]["value"] == pytest.approx(tt, rel=1e-8) and g["vx_t"]["value"] == pytest.approx(vx, rel=1e-8)
    write_runs_csv(default + variant, tmp_path / "runs.csv")
    assert compare_fits(fit_from_csv(tmp_path / "runs.csv"), fit) == []


def test_the_main_rule_replaces_every_z_r_number_where_it_moved_z_r_and_nothing_where_it_did_not():
    """with_main_rule: a row whose adaptive z_r moved takes the rule's M*, its errors, z_r, mu(z_r), v̄x* = Q*/M*
    with the error in quadrature, and forgets what was measured at summary.json's z_r only; a row where the rule
    found the same z_r keeps its own errors where the rule's are missing; a row without the rule keeps summary.json's
    numbers and says so."""
    from postprocess.paper_fit import MAIN_RULE, SUMMARY_RULE_ONLY, with_main_rule

    base = {"s": 2000.0, "Ga": 5.0, "alpha_deg": 0.0, "Theta": 0.1, "Q_star": 0.07, "Q_star_err": 0.0007,
            "M_star": 0.135, "M_star_err": 0.005, "vx_star": 0.07 / 0.135, "vx_star_err": 0.02, "z_r": 10.43,
            "z_r_err": 0.7, "M_star_err_zr": 0.03, "mu_zr": 0.69, "mu_zr_err": 0.01, "P_zz_zr": 0.13,
            "shear_zr": 0.09, "Theta_f_zr": 0.01, "drift_z_r": 4.4, "M_star@zr_w0.25": 0.135}
    moved = dict(base, **{f"M_star@{MAIN_RULE}": 0.164, f"M_star_err@{MAIN_RULE}": 0.004, f"z_r@{MAIN_RULE}": 9.54,
                          f"z_r_err@{MAIN_RULE}": 0.05, f"M_star_err_zr@{MAIN_RULE}": 0.006,
                          f"mu_zr@{MAIN_RULE}": 0.6, f"mu_zr_err@{MAIN_RULE}": 0.02})
    same = dict(base, **{f"M_star@{MAIN_RULE}": 0.135, f"z_r@{MAIN_RULE}": 10.43})  # older row: no rule errors
    unmoved_lacking = dict(same, **{f"z_r@{MAIN_RULE}": 10.0})  # the rule moved z_r but gave no errors
    a, b, c, d = with_main_rule([moved, same, unmoved_lacking, base])
    assert (a["M_star"], a["M_star_err"], a["z_r"], a["z_r_err"], a["M_star_err_zr"], a["mu_zr"], a["mu_zr_err"]) \
        == (0.164, 0.004, 9.54, 0.05, 0.006, 0.6, 0.02)
    assert a["vx_star"] == pytest.approx(0.07 / 0.164)
    assert a["vx_star_err"] == pytest.approx(0.07 / 0.164 * math.hypot(0.0007 / 0.07, 0.004 / 0.164))
    assert all(math.isnan(a[k]) for k in SUMMARY_RULE_ONLY) and a["z_r_rule"] == MAIN_RULE
    assert a["M_star@zr_w0.25"] == 0.135 and moved["M_star"] == 0.135  # summary's M* kept; the input untouched
    assert {k: b[k] for k in base} == base and b["z_r_rule"] == MAIN_RULE
    assert c["M_star"] == 0.135 and math.isnan(c["M_star_err"]) and math.isnan(c["z_r_err"])
    assert {k: d[k] for k in base} == base and d["z_r_rule"] == "summary"
