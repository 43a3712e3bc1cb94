"""Transport laws against their closed forms and the converters against each other."""
import numpy as np
import pytest

from postprocess import laws


def test_mpm_zero_at_threshold_and_value():
    assert laws.meyer_peter_mueller(0.047) == 0.0
    assert laws.meyer_peter_mueller(0.01) == 0.0
    assert laws.meyer_peter_mueller(0.147) == pytest.approx(8 * 0.1 ** 1.5)


def test_eq4_zero_at_threshold_and_closed_form():
    assert laws.paper_rate(0.05, 0.05) == 0.0
    th, tt = 0.3, 0.05
    ex = th - tt
    expect = 2 * np.sqrt(tt) / (0.4 * 0.63) * ex * (1 + 1.7 * ex / 0.63)
    assert laws.paper_rate(th, tt) == pytest.approx(expect, rel=1e-14)
    # Eq. (1) with Eq. (S-Load) and vx_t = 2 sqrt(Theta_t)/kappa gives the same number
    m = ex / 0.63
    assert laws.paper_rate(th, tt) == pytest.approx(m * laws.paper_vx_t(tt) * (1 + 1.7 * m), rel=1e-14)


def test_slope_correction_reduces_to_flat_and_matches_supplement():
    th, tt, s = 0.3, 0.05, 2.65
    assert laws.paper_rate_slope(th, tt, 0.0, s) == pytest.approx(laws.paper_rate(th, tt), rel=1e-14)
    a = 5.0
    f = laws.slope_factor(a, s)
    assert f == pytest.approx(np.cos(np.radians(a)) - np.sin(np.radians(a)) / 0.63 * s / (s - 1))
    # supplement: M* = (Theta - Theta_ta)/(mu_b cos a - s/(s-1) sin a) = (Theta^a - Theta_t)/mu_b
    m1 = laws.load_slope(th, laws.theta_t_alpha(tt, a, s), a, s)
    assert m1 == pytest.approx((laws.theta_alpha(th, a, s) - tt) / 0.63, rel=1e-12)
    # Eq. (5): Q*^2 / f = Eq4(Theta^a)^2
    q = laws.paper_rate_slope(th, tt, a, s)
    assert q ** 2 / f == pytest.approx(laws.paper_rate(th / f, tt) ** 2, rel=1e-12)


def test_converters_invert_each_other():
    rho_p, rho_f, g, d = 2650.0, 1000.0, 9.81, 1e-3
    s = rho_p / rho_f
    Q = np.array([1e-3, 0.05])
    qs = laws.Qstar_from_mass(Q, rho_p, rho_f, g, d)
    assert np.allclose(laws.mass_from_Qstar(qs, rho_p, rho_f, g, d), Q, rtol=1e-14)
    q = Q / rho_p  # volumetric
    assert np.allclose(laws.volumetric_from_qstar(laws.einstein_number(q, s, g, d), s, g, d), q, rtol=1e-14)
    # the two nondimensionalisations give the same number
    assert np.allclose(laws.einstein_number(q, s, g, d), qs, rtol=1e-12)
    assert np.allclose(laws.Qstar_from_qstar(laws.qstar_from_Qstar(qs)), qs)
    u = np.array([0.1, 0.4])
    th = laws.shields_from_ustar(u, rho_p, rho_f, g, d)
    assert np.allclose(laws.ustar_from_shields(th, rho_p, rho_f, g, d), u, rtol=1e-14)
    assert laws.galileo_number(d, rho_p, rho_f, 1e-6, g) == pytest.approx(np.sqrt((s - 1) * g * d ** 3) / 1e-6)


def test_aeolian_laws_vanish_below_threshold_and_scale():
    ut, rf, g, d = 0.2, 1.225, 9.81, 242e-6
    for f in (lambda u: laws.kawamura(u, ut, rf, g), lambda u: laws.lettau_lettau(u, ut, rf, g, d),
              lambda u: laws.duran_kok(u, ut, rf, g)):
        assert f(0.15) == 0.0 and f(ut) == 0.0 and f(0.4) > 0
    assert laws.bagnold(0.4, rf, g, 250e-6) == pytest.approx(1.5 * rf / g * 0.4 ** 3)
    assert laws.smart_jaeggi(0.05, 0.01, 10.0) == 0.0
