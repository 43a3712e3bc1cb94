"""Scaling fits recover known parameters, and their 95 % intervals cover the truth at the stated rate."""
from types import SimpleNamespace

import numpy as np
import pytest

from postprocess.scaling import fit_eq1, fit_proportional, fit_scaling, fit_threshold, fit_vx_t

THETA_T, MU_B, VX_T, C_M, A_D = 0.04, 0.63, 2.0, 1.7, 0.4
N_REP = 200


@pytest.fixture
def rng():
    return np.random.default_rng(1682020)


def synthetic_series(rng, sigma_m=0.01, sigma_q=0.01, n=8):
    theta = np.linspace(THETA_T + 0.02, THETA_T + 0.5, n)
    m_true = (theta - THETA_T) / MU_B
    m = m_true + sigma_m * rng.standard_normal(n)
    q = m_true * VX_T * (1 + C_M * m_true) + sigma_q * rng.standard_normal(n)
    vx = VX_T * (1 + C_M * m_true) + 0.05 * rng.standard_normal(n)
    return theta, m_true, m, q, vx


def test_fits_recover_parameters_without_noise(rng):
    theta, m_true, _, _, _ = synthetic_series(rng)
    q = m_true * VX_T * (1 + C_M * m_true)
    thr = fit_threshold(theta, m_true)
    assert thr.Theta_t.value == pytest.approx(THETA_T, rel=1e-10)
    assert thr.mu_b.value == pytest.approx(MU_B, rel=1e-10)
    vx_t, c_m = fit_eq1(m_true, q)
    assert vx_t.value == pytest.approx(VX_T, rel=1e-10) and c_m.value == pytest.approx(C_M, rel=1e-10)
    assert fit_vx_t(m_true, q / m_true).value == pytest.approx(VX_T, rel=1e-10)
    assert fit_proportional(m_true, A_D * m_true).value == pytest.approx(A_D, rel=1e-10)


def test_confidence_intervals_cover_at_stated_rate(rng):
    hits = {"Theta_t": 0, "mu_b": 0, "vx_t_eq1": 0, "c_M": 0, "vx_t": 0, "a_d": 0}
    for _ in range(N_REP):
        theta, m_true, m, q, vx = synthetic_series(rng)
        thr = fit_threshold(theta, m)
        hits["Theta_t"] += thr.Theta_t.covers(THETA_T)
        hits["mu_b"] += thr.mu_b.covers(MU_B)
        vx_t, c_m = fit_eq1(m_true, q)
        hits["vx_t_eq1"] += vx_t.covers(VX_T)
        hits["c_M"] += c_m.covers(C_M)
        hits["vx_t"] += fit_vx_t(m_true, vx).covers(VX_T)
        hits["a_d"] += fit_proportional(m_true, A_D * m_true + 0.01 * rng.standard_normal(m.size)).covers(A_D)
    for key, h in hits.items():
        # binomial(200, 0.95): 2.5 %-97.5 % quantiles 0.92-0.98; the stated band is wider
        assert 0.88 <= h / N_REP <= 0.99, (key, h / N_REP)


def test_intervals_shrink_with_less_noise_and_are_nested(rng):
    theta, m_true, _, _, _ = synthetic_series(rng)
    wide = fit_threshold(theta, m_true + 0.02 * rng.standard_normal(m_true.size))
    narrow = fit_threshold(theta, m_true + 0.002 * rng.standard_normal(m_true.size))
    w = lambda f: f.ci_high - f.ci_low  # noqa: E731
    assert w(narrow.Theta_t) < w(wide.Theta_t) and w(narrow.mu_b) < w(wide.mu_b)
    assert wide.Theta_t.ci_low < wide.Theta_t.value < wide.Theta_t.ci_high


def test_fit_scaling_groups_and_fit_json(rng, tmp_path):
    import json

    from postprocess.scaling import write_fit_json
    runs = []
    for s, ga, tt in ((2.65, 50.0, 0.04), (2000.0, 5.0, 0.01)):
        theta = np.linspace(tt + 0.02, tt + 0.4, 6)
        m = (theta - tt) / MU_B
        q = m * VX_T * (1 + C_M * m) * (1 + 0.001 * rng.standard_normal(m.size))
        for a, b, c in zip(theta, m, q):
            runs.append(SimpleNamespace(s=s, Ga=ga, Theta=a, M_star=b, Q_star=c, vx_star=c / b, D_d_star=A_D * b))
    fit = fit_scaling(runs)
    assert len(fit.groups) == 2
    assert fit.groups[1].Theta_t.value == pytest.approx(0.01, rel=1e-6)
    assert fit.mu_b.covers(MU_B) and fit.c_M.value == pytest.approx(C_M, rel=0.02)
    write_fit_json(fit, tmp_path / "fit.json")
    d = json.loads((tmp_path / "fit.json").read_text())
    for key in ("c_M", "mu_b", "Theta_t", "vx_t"):
        assert set(d[key]) >= {"value", "ci_low", "ci_high", "level"} and d[key]["level"] == 0.95
