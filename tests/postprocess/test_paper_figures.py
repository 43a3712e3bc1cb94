"""Figs. 2, 4, S2, S3 of docs/results/paper (postprocess.paper_report): each writes a PNG from synthetic rows
(groups with NaNs, a group of one run, no profiles), Fig. 4's Eq. (4) values are laws.paper_rate's, the slope
test accepts Eq. (5) on data made with it and rejects a series made with another mu_b, and the report carries
the new sections."""
import math

import numpy as np
import pytest

from postprocess import measurements, paper_report
from postprocess.laws import paper_rate, slope_factor
from postprocess.paper_fit import fit_paper

from test_paper_profiles import synthetic  # noqa: E402  (the tests folder is on sys.path)

C_M, MU_B = 1.7, 0.63
# (label, s, Ga, alpha_deg, Theta_t, vx_t): the paper's example conditions and the slope cases of Fig. S3
GROUPS = (("fluvial_s2.65_Ga50_a0", 2.65, 50.0, 0.0, 0.05, 1.1),
          ("fluvial_s2.65_Ga50_a5", 2.65, 50.0, 5.0, 0.05, 1.1),
          ("aeolian_s2000_Ga5_a0", 2000.0, 5.0, 0.0, 0.01, 0.9),
          ("aeolian_s100_Ga10_a0", 100.0, 10.0, 0.0, 0.02, 0.5),
          ("aeolian_s100_Ga10_a10", 100.0, 10.0, 10.0, 0.02, 0.5))


def make_rows(rng=None, n=7, groups=GROUPS, mu_b_in_f=MU_B, sigma=0.003):
    """M* = (Theta^alpha - Theta_t)/mu_b, Theta = f Theta^alpha with f(``mu_b_in_f``), Q* by Eq. (1) and (5),
    D^d* = 0.05 M*, D^c* = Q*/2 - D^d*; noise on M* when ``rng`` is given."""
    rows = []
    for label, s, ga, alpha, theta_t, vx_t in groups:
        f = float(slope_factor(alpha, s, mu_b_in_f))
        for k, th_a in enumerate(np.linspace(2 * theta_t, theta_t + 0.3, n)):
            m = (th_a - theta_t) / MU_B + (sigma * rng.standard_normal() if rng is not None else 0.0)
            q = math.sqrt(f) * vx_t * m * (1 + C_M * m)
            rows.append({"group": label, "sweep": "sw", "point": f"{label}_{k}", "s": s, "Ga": ga,
                         "alpha_deg": alpha, "Theta": f * th_a, "M_star": m, "Q_star": q, "Q_star_err": 0.01 * q,
                         "D_d_star": 0.05 * m, "D_c_star": q / 2 - 0.05 * m, "steady": True})
    return rows


def awkward_rows():
    """make_rows plus NaN rows in a fitted group and a group of a single run."""
    rows = make_rows(np.random.default_rng(7))
    nan = float("nan")
    rows.append(dict(rows[0], point="nan_M", M_star=nan, D_d_star=nan))
    rows.append(dict(rows[1], point="nan_D", D_d_star=nan, D_c_star=nan))
    rows.append({"group": "lone", "sweep": "sw", "point": "lone", "s": 2.65, "Ga": 100.0, "alpha_deg": 0.0,
                 "Theta": 0.2, "M_star": 0.3, "Q_star": 0.4, "Q_star_err": 0.01, "D_d_star": 0.02,
                 "D_c_star": 0.1, "steady": True})
    return rows


def table():
    ms = [m for name in measurements.DATASETS for m in measurements.load_dataset(name)]
    return measurements.measurements_table(ms, {})


def collapses():
    fluvial = [synthetic(m, 2.0 + m, point=f"f{k}") for k, m in enumerate((0.1, 0.4, 0.9))]
    aeolian_one = [synthetic(0.05, 1.5, s=2000.0, point="a0")]  # one run: no collapse, z_c = z_r
    for p in aeolian_one:
        object.__setattr__(p, "Ga", 5.0)
    return paper_report.group_collapses(fluvial + aeolian_one)


def png(path):
    assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return path


def test_each_new_figure_writes_a_png_from_awkward_rows(tmp_path):
    rows = awkward_rows()
    fit = fit_paper(rows)
    png(paper_report.fig2(collapses(), tmp_path / "fig2.png"))
    png(paper_report.fig2(collapses(), tmp_path / "fig2_missing.png", rows=rows))  # runs without a profile
    png(paper_report.fig2({}, tmp_path / "fig2_none.png"))  # no profiles at all: the panels say so
    png(paper_report.figS2(rows, tmp_path / "figS2.png"))
    png(paper_report.figS2([], tmp_path / "figS2_none.png"))
    png(paper_report.fig4(rows, fit, table(), tmp_path / "fig4.png"))
    png(paper_report.fig4(rows, fit, [], tmp_path / "fig4_no_measurements.png"))
    png(paper_report.figS3(rows, fit, tmp_path / "figS3.png"))
    empty = fit_paper(rows[:2])  # nothing fitted
    png(paper_report.figS3(rows[:2], empty, tmp_path / "figS3_unfitted.png"))


def test_fig4_values_are_eq4_of_laws_paper_rate():
    rows = make_rows()
    fit = fit_paper(rows)
    pts = paper_report.fig4_points(rows, fit)
    by_key = {(g["s"], g["Ga"], g["alpha_deg"]): g for g in fit["groups"]}
    flat = [p for p in pts if p["alpha_deg"] == 0.0]
    assert flat and {p["group"] for p in flat} >= {"fluvial_s2.65_Ga50_a0", "aeolian_s2000_Ga5_a0"}
    for p in flat:
        th_t = by_key[(p["s"], p["Ga"], 0.0)]["Theta_t"]["value"]
        assert p["Q_star_eq4"] == float(paper_rate(p["Theta"], th_t))
    # exact synthetic data with the paper's mu_b, c_M and vx_t = 2 sqrt(Theta_t)/kappa would sit on 1:1; here
    # each group's own vx_t: Eq. (4)/Q* is the same ratio (2 sqrt(Theta_t)/0.4)/vx_t within every group
    for g in ("fluvial_s2.65_Ga50_a0", "aeolian_s2000_Ga5_a0"):
        r = [p["Q_star_eq4"] / p["Q_star"] for p in flat if p["group"] == g]
        assert np.ptp(r) == pytest.approx(0.0, abs=1e-9 * max(r))
    ours = paper_report.fig4_points(rows, fit, mu_b=0.8, c_M=1.2)
    for p in (p for p in ours if p["alpha_deg"] == 0.0):
        assert p["Q_star_eq4"] == float(paper_rate(p["Theta"], p["Theta_t"], mu_b=0.8, c_M=1.2))
    # the slope group: Eq. (4) through Eq. (5), Theta_t = Theta_t_alpha/f, equal to Eq. (4) at Theta^alpha
    slope = [p for p in pts if p["alpha_deg"] == 5.0]
    assert slope
    f = float(slope_factor(5.0, 2.65, MU_B))
    for p in slope:
        assert p["Q_star_eq4"] == pytest.approx(math.sqrt(f) * float(paper_rate(p["Theta"] / f, p["Theta_t"])),
                                                rel=1e-12)
    # s^(1/2) Ga >= 40 only: s 100, Ga 10 gives 100, all shown; a condition below is left out
    low = [("low", 2.65, 10.0, 0.0, 0.05, 1.0)]
    low_rows = make_rows(groups=low)
    assert paper_report.fig4_points(low_rows, fit_paper(low_rows)) == []


def test_fig4_measurements_are_eq4_at_the_datasets_threshold_without_mpm():
    tab = table()
    meas = paper_report.fig4_measurements(tab)
    assert meas and not any(m["dataset"].startswith("mpm") for m in meas)
    for m, r in zip(meas, [r for r in tab if not r["dataset"].startswith("mpm")]):
        assert m["Q_star_eq4"] == float(paper_rate(r["Theta"], r["Theta_t_used"]))
        assert m["Q_star_eq4"] == pytest.approx(r["Q_star_eq4"], rel=1e-12)


def test_slope_test_accepts_eq5_data_and_rejects_another_mu_b():
    rng = np.random.default_rng(2020)
    good = paper_report.slope_tests(make_rows(rng), fit_paper(make_rows(rng)))
    case = good[0]
    assert (case["s"], case["alpha_deg"]) == (2.65, 5.0) and case["n_flat"] == case["n_slope"] == 7
    assert case["holds"] is True
    assert case["rms_eq5"] < case["rms_theta"]  # Theta^alpha ~ Theta does not work
    wrong_rows = make_rows(rng, mu_b_in_f=1.5)  # the slope series follows Eq. (5) with mu_b = 1.5 in f
    wrong = paper_report.slope_tests(wrong_rows, fit_paper(wrong_rows))
    assert wrong[0]["holds"] is False


def test_outside_validity_is_the_captions_rule():
    assert not paper_report.outside_validity(2.65, 50.0)  # 81 > 80
    assert paper_report.outside_validity(2.65, 40.0)
    assert paper_report.outside_validity(100.0, 10.0)  # aeolian, 100 < 200
    assert not paper_report.outside_validity(2000.0, 5.0)  # 224 > 200


def test_report_sections_name_every_new_figure_and_number():
    rows = make_rows(np.random.default_rng(3))
    fit = fit_paper(rows)
    col = collapses()
    sections = (paper_report.figures_section(["fig2.png", "fig4.png", "figS2.png", "figS3.png"])
                + paper_report.dissipation_section(paper_report.dissipation_numbers(rows, fit, col), 4)
                + paper_report.slope_section(paper_report.slope_tests(rows, fit)))
    text = paper_report.report(fit, [], [], {}, {}, "test", sections=sections)
    for word in ("`fig2.png`", "`fig4.png`", "`figS2.png`", "`figS3.png`", "a_d", "a_c", "b_c",
                 "2(a_c + a_d)", "Slope correction", "s 2.65, Ga 50, α 0/5°"):
        assert word in text, word
    numbers = {n["group"]: n for n in paper_report.dissipation_numbers(rows, fit, col)}
    assert numbers["fluvial_s2.65_Ga50_a0"]["a_d"].value == pytest.approx(0.05, rel=1e-9)


def test_a_pooled_value_over_groups_that_disagree_is_not_called_agreement():
    def group(name, lo, hi):
        return {"group": name, "mu_b": {"value": (lo + hi) / 2, "ci_low": lo, "ci_high": hi}}

    apart = [group("flat", 0.73, 0.87), group("steep", 0.39, 0.64), group("deep", 0.61, 0.84)]
    fit = {"groups": apart, "mu_b": {"value": 0.57, "ci_low": 0.49, "ci_high": 0.68}}
    low, high = paper_report.groups_disagree(apart, "mu_b")
    assert (low["group"], high["group"]) == ("steep", "flat")  # the two farthest apart
    verdict = paper_report._verdict(fit, "mu_b", 0.63)
    assert "the groups disagree" in verdict and not verdict.startswith("agrees")
    overlapping = [group("flat", 0.60, 0.87), group("steep", 0.39, 0.64)]  # 0.60-0.64 is common to both
    assert paper_report.groups_disagree(overlapping, "mu_b") is None
    assert paper_report._verdict({**fit, "groups": overlapping}, "mu_b", 0.63) == "agrees (inside the interval)"
    assert paper_report.groups_disagree([group("one", 0.1, 0.2)], "mu_b") is None


def test_model_variants_figure_and_section(tmp_path):
    """A phi-damped twin of the fluvial Ga 50 series (another mu_b): fitted on its own, drawn beside the default
    series, and tabled with the default group of the same (s, Ga, alpha); no variant, no section."""
    from postprocess.paper_fit import fit_paper_models
    from postprocess.runs_table import model_variant

    default = make_rows()
    twin = [dict(r, point=r["point"] + "_phi", mixing_length_bed="phi_damped", M_star=r["M_star"] * 1.2,
                 Q_star=r["Q_star"] * 2.0) for r in default if r["group"] == "fluvial_s2.65_Ga50_a0"]
    fit = fit_paper_models(default + twin)
    png(paper_report.model_variants_figure(default, twin, fit, tmp_path / "model_variants.png"))
    lines = paper_report.model_variants_section(fit, default, twin)
    rows = [ln for ln in lines if ln.startswith("| fluvial_s2.65_Ga50_a0 |")]
    assert [ln.split(" | ")[1] for ln in rows] == ["phi_damped", "default"]
    # the default series is made with Eq. (1) at the paper's c_M and mu_b but vx_t = 1.1: against Eq. (4), whose
    # vx_t is 2 sqrt(Theta_t)/kappa, every run's log ratio is ln(1.1 kappa / (2 sqrt(0.05)))
    ratio = math.log(1.1 * 0.4 / (2.0 * math.sqrt(0.05)))
    assert rows[1].endswith(f"| {ratio:+.2f}, {abs(ratio):.2f} |") and rows[0] != rows[1]
    mu_twin = fit["model_variants"]["phi_damped"]["groups"][0]["mu_b"]["value"]
    assert mu_twin == pytest.approx(MU_B / 1.2, rel=1e-6) and all(model_variant(r) == "phi_damped" for r in twin)
    assert paper_report.model_variants_section(fit_paper_models(default)) == []


def test_estimator_section_gives_each_estimators_own_refit_and_a_dash_where_it_did_not_refit():
    rows = make_rows(np.random.default_rng(5))
    first = rows[0]["group"]
    for r in rows:  # zr_w0: a load 20 % larger in every group (a different mu_b); zr_n10000: one group lacks it
        r["M_star@zr_w0"] = 1.2 * r["M_star"]
        if r["group"] != first:
            r["M_star@zr_n10000"] = r["M_star"]
    fit = fit_paper(rows)
    text = "\n".join(paper_report.estimator_section(fit))
    header = next(line for line in text.splitlines() if line.startswith("| group | number |"))
    names = [c.strip() for c in header.strip("|").split("|")][2:]
    assert names[0] == "main" and {"zr_w0", "zr_n10000"} <= set(names)

    def cells(group, label):
        line = next(x for x in text.splitlines() if x.startswith(f"| {group} | {label} |"))
        return dict(zip(names, (c.strip() for c in line.strip("|").split("|")[2:])))

    alone = fit_paper([dict(r, M_star=r["M_star@zr_w0"]) for r in rows if r["group"] == first])
    assert cells(first, "μ_b")["zr_w0"] == f"{alone['groups'][0]['mu_b']['value']:.3g}"
    assert float(cells(first, "μ_b")["zr_w0"]) == pytest.approx(float(cells(first, "μ_b")["main"]) / 1.2, rel=0.01)
    assert cells(first, "c_M")["zr_n10000"] == "–"  # not every run of the group carries it
    assert cells(rows[-1]["group"], "c_M")["zr_n10000"] == cells(rows[-1]["group"], "c_M")["main"]
    assert cells("global", "c_M")["zr_n10000"] == "–"  # it did not refit every group
    assert paper_report.estimator_section({"groups": []}) == []
