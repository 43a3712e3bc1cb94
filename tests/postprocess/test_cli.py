"""demcouple analyze / law entry points on synthetic run folders."""
import json

import numpy as np
import pytest

from postprocess.cli import analyze_main, law_main
from postprocess.scaling import fit_eq1, fit_threshold
from test_reader import synthetic_samples, write_run


def test_analyze_three_runs_writes_everything(tmp_path):
    rng = np.random.default_rng(4)
    dirs = []
    for theta in (0.1, 0.2, 0.35, 0.5):
        samples, area, fixed = synthetic_samples(rng, theta, n_samples=4)
        dirs.append(str(write_run(tmp_path / f"theta_{theta}", samples, fixed, Theta=theta, length=area)))
    out = tmp_path / "ana"
    assert analyze_main(dirs + ["--out", str(out)]) == 0
    tj = json.loads((out / "theta_0.2" / "transport.json").read_text())
    for key in ("Q_star", "M_star", "vx_star", "z_r", "D_c_star", "D_d_star", "balance_residual", "Q_star_err"):
        assert key in tj
    assert (out / "theta_0.2" / "profiles.csv").stat().st_size > 0
    fit = json.loads((out / "fit.json").read_text())
    # fit.json holds the fit of the per-run numbers in transport.json
    runs = [json.loads((out / f"theta_{t}" / "transport.json").read_text()) for t in (0.1, 0.2, 0.35, 0.5)]
    thr = fit_threshold([r["Theta"] for r in runs], [r["M_star"] for r in runs])
    assert fit["Theta_t"]["value"] == pytest.approx(thr.Theta_t.value, rel=1e-12)
    assert fit["mu_b"]["value"] == pytest.approx(thr.mu_b.value, rel=1e-12)
    vx_t, c_m = fit_eq1([r["M_star"] for r in runs], [r["Q_star"] for r in runs])
    assert fit["c_M"]["value"] == pytest.approx(c_m.value, rel=1e-12)
    # and the synthetic runs were built with Theta_t = 0.04, mu_b = 0.63 (up to whole grains), c_M = 1.7
    assert fit["Theta_t"]["ci_low"] < 0.045 and fit["Theta_t"]["ci_high"] > 0.035
    assert fit["mu_b"]["value"] == pytest.approx(0.63, rel=0.05)
    for name in ("fig1", "fig2", "fig3b", "fig4", "figS1", "figS2"):
        assert (out / f"{name}.png").stat().st_size > 1000 and (out / f"{name}.csv").exists()
    assert "c_M" in (out / "report.md").read_text()


def test_runs_without_transport_are_left_out_of_the_fit(tmp_path):
    """A run with Q* < --min-q-star (here: nothing moves) gets its transport.json but does not enter fit.json,
    and report.md names it; the fit equals that of the transporting runs alone."""
    rng = np.random.default_rng(5)
    dirs = []
    for theta in (0.1, 0.2, 0.35, 0.5):
        samples, area, fixed = synthetic_samples(rng, theta, n_samples=4)
        dirs.append(str(write_run(tmp_path / f"theta_{theta}", samples, fixed, Theta=theta, length=area)))
    samples, area, fixed = synthetic_samples(rng, 0.02, n_samples=4)
    for smp in samples:
        smp["velocity"][:] = 0.0
    rest = str(write_run(tmp_path / "theta_0.02", samples, fixed, Theta=0.02, length=area))
    assert analyze_main(dirs + ["--out", str(tmp_path / "a"), "--no-figures"]) == 0
    assert analyze_main([rest] + dirs + ["--out", str(tmp_path / "b"), "--no-figures"]) == 0
    fa = json.loads((tmp_path / "a" / "fit.json").read_text())
    fb = json.loads((tmp_path / "b" / "fit.json").read_text())
    assert fb["Theta_t"]["value"] == pytest.approx(fa["Theta_t"]["value"], rel=1e-12)
    assert fb["groups"][0]["n_runs"] == 4
    assert (tmp_path / "b" / "theta_0.02" / "transport.json").exists()
    assert "Left out of the fits" in (tmp_path / "b" / "report.md").read_text()
    # with the rule off, the resting run enters the fit and moves Theta_t
    assert analyze_main([rest] + dirs + ["--out", str(tmp_path / "c"), "--no-figures", "--min-q-star", "-1"]) == 0
    fc = json.loads((tmp_path / "c" / "fit.json").read_text())
    assert fc["groups"][0]["n_runs"] == 5


def test_analyze_missing_run_is_usage_error(tmp_path, capsys):
    assert analyze_main([str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2


def test_start_per_run(tmp_path):
    """--start with one value per run: each run is averaged from its own start (n_samples counts it)."""
    rng = np.random.default_rng(6)
    dirs = []
    for theta in (0.1, 0.2):
        samples, area, fixed = synthetic_samples(rng, theta, n_samples=6)
        dirs.append(str(write_run(tmp_path / f"theta_{theta}", samples, fixed, Theta=theta, length=area)))
    assert analyze_main(dirs + ["--out", str(tmp_path / "o"), "--start", "1", "3"]) == 0
    n = [json.loads((tmp_path / "o" / f"theta_{t}" / "transport.json").read_text())["n_samples"] for t in (0.1, 0.2)]
    assert n == [5, 3]
    assert analyze_main(dirs + ["--out", str(tmp_path / "p"), "--start", "1", "2", "3"]) == 2


def test_law_table_and_plot(tmp_path, capsys):
    png = tmp_path / "q.png"
    rc = law_main(["--d", "242e-6", "--rho-p", "2500", "--rho-f", "1.225", "--nu", "1.5e-5", "--ustar", "0.2", "0.7",
                   "6", "--theta-t", "0.008", "--plot", str(png)])
    assert rc == 0 and png.exists() and png.with_suffix(".csv").exists()
    out = capsys.readouterr().out
    rows = [ln.split() for ln in out.splitlines() if not ln.startswith("#") and ln.strip()][1:]
    assert len(rows) == 6
    q_eq4 = np.array([float(r[2]) for r in rows])
    assert np.all(np.diff(q_eq4) > 0) and q_eq4[0] > 0
    fitj = tmp_path / "fit.json"
    fitj.write_text(json.dumps({k: {"value": v} for k, v in
                                {"Theta_t": 0.008, "mu_b": 0.63, "c_M": 1.7, "vx_t": 0.4}.items()}))
    assert law_main(["--d", "242e-6", "--rho-p", "2500", "--rho-f", "1.225", "--nu", "1.5e-5", "--ustar", "0.2",
                     "0.7", "6", "--fit", str(fitj)]) == 0
    rows2 = [ln.split() for ln in capsys.readouterr().out.splitlines() if not ln.startswith("#")][1:]
    assert np.allclose([float(r[2]) for r in rows2], q_eq4, rtol=1e-3)
