"""Scaling analysis over a set of runs: Theta_t, mu_b, vx*_t, c_M, a_c, b_c, a_d with confidence intervals.

Owns: ``FitValue``, ``GroupFit``, ``ScalingFit``, ``ols``, ``fit_threshold``, ``fit_vx_t``, ``fit_eq1``,
``fit_proportional``, ``fit_zc_collapse``, ``fit_scaling``, ``write_fit_json``. Pähtz & Durán 2020, Eqs. (1)-(3)
and supplement Eq. (Load). Intervals are t-based from the least-squares covariance (residual variance, n - p
degrees of freedom); ratios (Theta_t = -intercept/slope, c_M = beta/alpha) use Fieller's theorem, mu_b = 1/slope
the inverted slope interval. Errors are taken to be in the dependent variable only (M*, Q*, vx*).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from scipy import stats

__all__ = ["FitValue", "GroupFit", "ScalingFit", "ols", "fit_threshold", "fit_vx_t", "fit_eq1",
           "fit_proportional", "fit_zc_collapse", "fit_scaling", "write_fit_json", "SlopeThresholdFit",
           "fit_threshold_slope", "fit_pooled_mu_b", "PooledEq1Fit", "fit_pooled_c_M"]


@dataclass(frozen=True)
class FitValue:
    """A fitted number with its two-sided confidence interval at ``level``."""

    value: float
    ci_low: float
    ci_high: float
    level: float = 0.95
    method: str = "t"

    def covers(self, x: float) -> bool:
        return bool(self.ci_low <= x <= self.ci_high)

    def to_dict(self) -> dict:
        clean = lambda v: v if (isinstance(v, str) or math.isfinite(v)) else None  # noqa: E731
        return {k: clean(v) for k, v in asdict(self).items()}


NAN_FIT = FitValue(float("nan"), float("nan"), float("nan"), 0.95, "none")


def ols(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Ordinary least squares y = X b: coefficients, their covariance (residual variance), dof = n - p."""
    X = np.asarray(X, float)
    y = np.asarray(y, float)
    n, p = X.shape
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    dof = n - p
    r = y - X @ coef
    s2 = float(r @ r / dof) if dof > 0 else float("nan")
    cov = s2 * np.linalg.inv(X.T @ X)
    return coef, cov, dof


def _tq(level: float, dof: int) -> float:
    return float(stats.t.ppf(0.5 + level / 2, dof)) if dof > 0 else float("inf")


def _quadratic_interval(A: float, B: float, C: float, value: float, level: float) -> FitValue:
    """{x : A x^2 + 2 B x + C <= 0}, bounded when A > 0 (Fieller); else an unbounded interval (nan)."""
    disc = B * B - A * C
    if A <= 0 or disc < 0:
        return FitValue(value, float("-inf"), float("inf"), level, "fieller-unbounded")
    root = math.sqrt(disc)
    return FitValue(value, (-B - root) / A, (-B + root) / A, level, "fieller")


def _ratio_fieller(num: float, den: float, v_nn: float, v_dd: float, v_nd: float, t: float,
                   level: float) -> FitValue:
    """CI of num/den: {r : (num - r den)^2 <= t^2 (v_nn - 2 r v_nd + r^2 v_dd)}."""
    t2 = t * t
    return _quadratic_interval(den * den - t2 * v_dd, -(num * den - t2 * v_nd), num * num - t2 * v_nn,
                               num / den, level)


@dataclass(frozen=True)
class ThresholdFit:
    """M* = (Theta - Theta_t)/mu_b by least squares of M* on Theta."""

    Theta_t: FitValue
    mu_b: FitValue
    n: int


def _weighted(X: np.ndarray, y: np.ndarray, weights: Sequence[float] | None) -> tuple[np.ndarray, np.ndarray]:
    """Rows scaled by sqrt(w): ordinary least squares of them is weighted least squares (w = 1/sigma^2), its
    covariance scaled by the residual variance of the weighted residuals (errors known up to a common factor)."""
    if weights is None:
        return X, y
    r = np.sqrt(np.asarray(weights, float))
    return X * r[:, None], y * r


def fit_threshold(Theta: Sequence[float], M_star: Sequence[float], level: float = 0.95,
                  weights: Sequence[float] | None = None) -> ThresholdFit:
    """Theta_t (extrapolation to M* -> 0, Fieller interval) and mu_b (inverse slope) from a Theta series.

    ``weights`` (optional, 1/sigma_M*^2 per run): weighted least squares (``_weighted``); None: unweighted.

    References
    ----------
    Pähtz, T. & Durán, O. 2020, PRL 124, 168001, supplement Eq. (Load); Fieller, E. C. 1954, J. R. Stat.
    Soc. B 16, 175.
    """
    th, m = np.asarray(Theta, float), np.asarray(M_star, float)
    X = np.column_stack([np.ones_like(th), th])
    (a, b), cov, dof = ols(*_weighted(X, m, weights))
    t = _tq(level, dof)
    # x-intercept -a/b: ratio with num = -a, den = b
    theta_t = _ratio_fieller(-a, b, cov[0, 0], cov[1, 1], -cov[0, 1], t, level)
    b_lo, b_hi = b - t * math.sqrt(cov[1, 1]), b + t * math.sqrt(cov[1, 1])
    if b_lo > 0:
        mu_b = FitValue(1.0 / b, 1.0 / b_hi, 1.0 / b_lo, level, "t-inverted")
    else:
        mu_b = FitValue(1.0 / b, float("nan"), float("inf"), level, "t-inverted-unbounded")
    return ThresholdFit(theta_t, mu_b, th.size)


def fit_vx_t(M_star: Sequence[float], vx_star: Sequence[float], level: float = 0.95) -> FitValue:
    """vx*_t: intercept of the straight line vx* = vx*_t + B M* (extrapolation to M* -> 0, i.e. Theta_t).

    Eq. (1) makes vx* = Q*/M* = vx*_t (1 + c_M M*) linear in M*, so the intercept is unbiased when Eq. (1)
    holds. t-based interval.
    """
    m, v = np.asarray(M_star, float), np.asarray(vx_star, float)
    (a, _), cov, dof = ols(np.column_stack([np.ones_like(m), m]), v)
    h = _tq(level, dof) * math.sqrt(cov[0, 0])
    return FitValue(float(a), float(a - h), float(a + h), level, "t")


def fit_eq1(M_star: Sequence[float], Q_star: Sequence[float], level: float = 0.95,
            weights: Sequence[float] | None = None) -> tuple[FitValue, FitValue]:
    """Fit Eq. (1) Q* = M* vx*_t (1 + c_M M*) as Q* = alpha M* + beta M*^2: (vx*_t = alpha, c_M = beta/alpha).

    t interval for alpha, Fieller interval for the ratio c_M. ``weights`` (optional, 1/sigma_Q*^2 per run):
    weighted least squares (``_weighted``); None: unweighted.

    References
    ----------
    Pähtz, T. & Durán, O. 2020, PRL 124, 168001, Eq. (1).
    """
    m, q = np.asarray(M_star, float), np.asarray(Q_star, float)
    (al, be), cov, dof = ols(*_weighted(np.column_stack([m, m * m]), q, weights))
    t = _tq(level, dof)
    h = t * math.sqrt(cov[0, 0])
    vx_t = FitValue(float(al), float(al - h), float(al + h), level, "t")
    c_M = _ratio_fieller(be, al, cov[1, 1], cov[0, 0], cov[0, 1], t, level)
    return vx_t, c_M


def fit_proportional(x: Sequence[float], y: Sequence[float], level: float = 0.95) -> FitValue:
    """y = c x through the origin (a_d: D^d* vs M*; a_c: D^c-down*(z_c) vs M*; b_c: D^c-up*(z_c) vs M*^2)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.size < 2:
        return NAN_FIT
    (c,), cov, dof = ols(x[:, None], y)
    h = _tq(level, dof) * math.sqrt(cov[0, 0])
    return FitValue(float(c), float(c - h), float(c + h), level, "t")


@dataclass(frozen=True)
class CollapseFit:
    """z_c - z_r from the collapse of D^c-up*/M*^2 and D^c-down*/M* across runs, and a_c, b_c there."""

    zc_offset: float
    a_c: FitValue
    b_c: FitValue
    cost: float


def fit_zc_collapse(profiles: Sequence, results: Sequence, offsets: np.ndarray | None = None,
                    level: float = 0.95) -> CollapseFit:
    """Find the height z_c = z_r + zeta where D^c-down*(z_c) = a_c M* and D^c-up*(z_c) = b_c M*^2 hold jointly.

    Rule: over a grid of zeta (default -3 d to 3 d, step 0.05 d) minimise the summed squared coefficients of
    variation across runs of D^c-down*(z_r + zeta)/M* and D^c-up*(z_r + zeta)/M*^2; a_c and b_c are then
    the through-origin fits at that zeta. Convention of Eq. (3): a_c (linear in M*) is the bed-contact part
    below z_c and b_c (quadratic) the binary-collision part above z_c; the paper's sentence defining them
    swaps the two.
    """
    from .transport import dissipation_split  # local import keeps scaling independent of profiles at import

    if len(results) < 2:
        return CollapseFit(0.0, NAN_FIT, NAN_FIT, float("nan"))
    offsets = np.arange(-3.0, 3.0001, 0.05) if offsets is None else np.asarray(offsets, float)
    M = np.array([r.M_star for r in results])
    up = np.zeros((len(results), offsets.size))
    down = np.zeros_like(up)
    for k, (p, r) in enumerate(zip(profiles, results)):
        e, d_up, d_down = dissipation_split(p)
        rs = math.sqrt(r.s)
        up[k] = np.interp(r.z_r + offsets, e, d_up) / rs
        down[k] = np.interp(r.z_r + offsets, e, d_down) / rs
    u, d = up / M[:, None] ** 2, down / M[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        cost = (u.std(0) / np.abs(u.mean(0))) ** 2 + (d.std(0) / np.abs(d.mean(0))) ** 2
    if not np.any(np.isfinite(cost)):
        return CollapseFit(float("nan"), NAN_FIT, NAN_FIT, float("nan"))
    j = int(np.nanargmin(cost))
    return CollapseFit(float(offsets[j]), fit_proportional(M, down[:, j], level),
                       fit_proportional(M ** 2, up[:, j], level), float(cost[j]))


@dataclass(frozen=True)
class GroupFit:
    """Fits of one (s, Ga) Theta series."""

    s: float
    Ga: float
    n_runs: int
    Theta_t: FitValue
    mu_b: FitValue
    vx_t: FitValue  # extrapolation of vx* to M* -> 0
    vx_t_eq1: FitValue  # alpha of the Eq. (1) fit
    c_M: FitValue  # beta/alpha of the Eq. (1) fit
    a_d: FitValue
    a_c: FitValue = NAN_FIT
    b_c: FitValue = NAN_FIT
    zc_offset: float = float("nan")


@dataclass(frozen=True)
class ScalingFit:
    """All fits; the top-level numbers are those of fit.json (see ``write_fit_json``)."""

    groups: tuple[GroupFit, ...]
    c_M: FitValue  # pooled over groups: Q*/vx*_t - M* = c_M M*^2
    mu_b: FitValue  # pooled: common slope, one intercept per group
    level: float = 0.95
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def Theta_t(self) -> FitValue:
        return self.groups[0].Theta_t

    @property
    def vx_t(self) -> FitValue:
        return self.groups[0].vx_t

    def to_dict(self) -> dict:
        g = lambda gr: {k: (v.to_dict() if isinstance(v, FitValue) else v) for k, v in gr.__dict__.items()}  # noqa
        return {"c_M": self.c_M.to_dict(), "mu_b": self.mu_b.to_dict(), "Theta_t": self.Theta_t.to_dict(),
                "vx_t": self.vx_t.to_dict(), "groups": [g(gr) for gr in self.groups],
                "notes": list(self.notes)}


def _pooled_mu_b(groups_data, level):
    rows, ys = [], []
    n_g = len(groups_data)
    for k, (th, m) in enumerate(groups_data):
        for a, b in zip(th, m):
            row = np.zeros(n_g + 1)
            row[0], row[1 + k] = a, 1.0
            rows.append(row)
            ys.append(b)
    coef, cov, dof = ols(np.array(rows), np.array(ys))
    b, h = coef[0], _tq(level, dof) * math.sqrt(cov[0, 0])
    if b - h > 0:
        return FitValue(1.0 / b, 1.0 / (b + h), 1.0 / (b - h), level, "t-inverted")
    return FitValue(1.0 / b, float("nan"), float("inf"), level, "t-inverted-unbounded")


def fit_scaling(results: Sequence, profiles: Sequence | None = None, level: float = 0.95) -> ScalingFit:
    """Fit every number of the paper's scaling over runs (``TransportResult``-like: Theta, M_star, Q_star,
    vx_star, D_d_star, s, Ga); runs are grouped by (s, Ga); each group needs >= 3 runs.

    Pooled c_M uses y = Q*/vx*_t(group) with the groups' Eq. (1) vx*_t taken as exact (their error is not
    propagated; stated in ``notes``).
    """
    keyed: dict[tuple[float, float], list[int]] = {}
    for k, r in enumerate(results):
        keyed.setdefault((round(r.s, 9), round(r.Ga, 9)), []).append(k)
    groups, pooled_x, pooled_y, mu_data = [], [], [], []
    for (s, Ga), idx in keyed.items():
        if len(idx) < 3:
            continue
        rr = [results[i] for i in idx]
        th = np.array([r.Theta for r in rr])
        M = np.array([r.M_star for r in rr])
        Q = np.array([r.Q_star for r in rr])
        vx = np.array([r.vx_star for r in rr])
        Dd = np.array([r.D_d_star for r in rr])
        thr = fit_threshold(th, M, level)
        vx_t_eq1, c_M = fit_eq1(M, Q, level)
        col = CollapseFit(float("nan"), NAN_FIT, NAN_FIT, float("nan"))
        if profiles is not None:
            col = fit_zc_collapse([profiles[i] for i in idx], rr, level=level)
        groups.append(GroupFit(s=s, Ga=Ga, n_runs=len(idx), Theta_t=thr.Theta_t, mu_b=thr.mu_b,
                               vx_t=fit_vx_t(M, vx, level), vx_t_eq1=vx_t_eq1, c_M=c_M,
                               a_d=fit_proportional(M, Dd, level), a_c=col.a_c, b_c=col.b_c,
                               zc_offset=col.zc_offset))
        pooled_x.append(M)
        pooled_y.append(Q / vx_t_eq1.value - M)
        mu_data.append((th, M))
    if not groups:
        raise ValueError("fit_scaling needs at least 3 runs of one (s, Ga)")
    notes = ["intervals: t-based from the least-squares covariance; Theta_t and c_M by Fieller's theorem; "
             "mu_b by inverting the slope interval"]
    if len(groups) == 1:
        c_M, mu_b = groups[0].c_M, groups[0].mu_b
    else:
        x = np.concatenate(pooled_x)
        c_M = fit_proportional(x ** 2, np.concatenate(pooled_y), level)
        mu_b = _pooled_mu_b(mu_data, level)
        notes.append("top-level c_M and mu_b pooled over groups (vx*_t of each group taken as exact); "
                     "Theta_t and vx_t are those of the first group")
    return ScalingFit(groups=tuple(groups), c_M=c_M, mu_b=mu_b, level=level, notes=tuple(notes))


def write_fit_json(fit: ScalingFit, path: str | Path) -> None:
    """fit.json: keys c_M, mu_b, Theta_t, vx_t, each {value, ci_low, ci_high, level, method}, plus groups."""
    Path(path).write_text(json.dumps(fit.to_dict(), indent=2))


# --- bed slopes: supplement Eqs. (Load), (ThresholdSlope), (Loadfinal) ------------------------------------------

@dataclass(frozen=True)
class SlopeThresholdFit:
    """M* = (Theta - Theta_t,alpha)/(mu_b cos(alpha) - s/(s - 1) sin(alpha)) of one (s, Ga, alpha) series.

    ``Theta_t`` is the zero-slope threshold Theta_t,alpha/(cos(alpha) - sin(alpha) s/((s - 1) mu_b)) of
    Eq. (ThresholdSlope), i.e. the x-intercept of M* against Theta^alpha (Eq. (Loadfinal)); ``Theta_t_alpha`` the
    threshold on the slope itself (x-intercept of M* against Theta). For alpha = 0 both are ``fit_threshold``'s.
    """

    Theta_t: FitValue
    mu_b: FitValue
    Theta_t_alpha: FitValue
    n: int


def _slope_terms(alpha_deg: float, s: float) -> tuple[float, float]:
    """(cos(alpha), s/(s - 1) sin(alpha)): mu_b cos(alpha) - s/(s - 1) sin(alpha) is the inverse slope of M*(Theta)."""
    a = math.radians(alpha_deg)
    return math.cos(a), s / (s - 1.0) * math.sin(a)


def fit_threshold_slope(Theta: Sequence[float], M_star: Sequence[float], alpha_deg: float, s: float,
                        level: float = 0.95, weights: Sequence[float] | None = None) -> SlopeThresholdFit:
    """Theta_t, mu_b (and Theta_t,alpha) of a Theta series on a bed inclined by ``alpha_deg`` [deg] (> 0 downhill).

    Least squares of M* on Theta (errors in M* only, unweighted): the slope b = 1/(mu_b cos(alpha) - s/(s-1)
    sin(alpha)) (Eq. (Load)) gives mu_b = (1/b + s/(s - 1) sin(alpha))/cos(alpha), its t interval mapped through
    that monotone function; the x-intercept is Theta_t,alpha (Fieller). Theta_t is the Fieller x-intercept of
    M* against Theta^alpha = Theta/(cos(alpha) - sin(alpha) s/((s - 1) mu_b)) (``laws.theta_alpha``) with mu_b
    at its fitted value, the self-consistent form of Eq. (Loadfinal): its value is exact, its interval carries
    the slope's uncertainty as 1/(mu_b f) with f fixed instead of through f(mu_b), to first order wider
    (f < cos(alpha)); measured coverage of the 95 % interval 0.94 over 400 synthetic series (method
    ``fieller-theta-alpha``, tests/postprocess/test_paper_fit.py). ``weights``: as ``fit_threshold``.

    References
    ----------
    Pähtz, T. & Durán, O. 2020, PRL 124, 168001, Eq. (5) and supplement Eqs. (Load), (ThresholdSlope),
    (Loadfinal).
    """
    from .laws import theta_alpha  # local: laws is a leaf of pure formulas

    raw = fit_threshold(Theta, M_star, level, weights)
    if alpha_deg == 0.0:
        return SlopeThresholdFit(raw.Theta_t, raw.mu_b, raw.Theta_t, raw.n)
    cos_a, k_sin = _slope_terms(alpha_deg, s)
    to_mu = lambda inv_slope: (inv_slope + k_sin) / cos_a  # noqa: E731  monotone increasing
    inv = raw.mu_b  # 1/b with its inverted t interval
    mu_b = FitValue(to_mu(inv.value), to_mu(inv.ci_low), to_mu(inv.ci_high), level, inv.method + "-slope")
    if not (math.isfinite(mu_b.value) and mu_b.value * cos_a > k_sin):
        return SlopeThresholdFit(NAN_FIT, mu_b, raw.Theta_t, raw.n)
    th_a = fit_threshold(theta_alpha(np.asarray(Theta, float), alpha_deg, s, mu_b.value), M_star, level,
                         weights).Theta_t
    th_a = FitValue(th_a.value, th_a.ci_low, th_a.ci_high, level, th_a.method + "-theta-alpha")
    return SlopeThresholdFit(th_a, mu_b, raw.Theta_t, raw.n)


def fit_pooled_mu_b(series: Sequence[tuple[Sequence[float], Sequence[float], float, float]],
                    level: float = 0.95, weights: Sequence[Sequence[float]] | None = None) -> FitValue:
    """One mu_b over several (s, Ga, alpha) Theta series, each with its own threshold.

    ``series``: (Theta, M_star, alpha_deg, s) per group. Model (Eq. (Load)): M*_i = w_g(b) Theta_i + c_g with
    w_g(b) = b/(cos(alpha_g) - s_g/(s_g - 1) sin(alpha_g) b) and b = 1/mu_b; unweighted least squares, errors
    in M* only. The interval is the profile set {b : RSS(b) <= RSS_min (1 + t^2/dof)}, dof = n - (groups + 1),
    mapped to mu_b = 1/b (method ``profile-rss``). For alpha = 0 everywhere the model is linear in b and this set
    is exactly the inverted t interval of the common slope (``fit_scaling``'s pooled mu_b); a set reaching
    b = 0 has ci_high = inf (``profile-rss-unbounded``). ``weights`` (optional, per group 1/sigma_M*^2 per run):
    weighted least squares, RSS the weighted one.
    """
    from scipy.optimize import brentq

    data, b_max = [], math.inf
    for g, (th, m, alpha_deg, s) in enumerate(series):
        th, m = np.asarray(th, float), np.asarray(m, float)
        w = np.ones_like(th) if weights is None else np.asarray(weights[g], float)
        cos_a, k_sin = _slope_terms(alpha_deg, s)
        if k_sin > 0.0:
            b_max = min(b_max, cos_a / k_sin)  # the slope factor vanishes there: w -> inf
        tc, mc = th - np.sum(w * th) / np.sum(w), m - np.sum(w * m) / np.sum(w)  # weighted centring
        data.append((tc, mc, cos_a, k_sin, w, float(np.sum(w * tc * tc)), float(np.sum(w * tc * mc))))
    n = sum(d[0].size for d in data)
    dof = n - len(data) - 1
    if dof <= 0:
        return FitValue(float("nan"), float("nan"), float("nan"), level, "none")

    def rss(b: float) -> float:
        return sum(float(np.sum(w * (mc - b / (c - k * b) * tc) ** 2)) for tc, mc, c, k, w, _, _ in data)

    def grad(b: float) -> float:  # d RSS/db / 2
        return sum((b / (c - k * b) * stt - stm) * c / (c - k * b) ** 2 for _, _, c, k, _, stt, stm in data)

    sxy = sum(stm / c for _, _, c, _, _, _, stm in data)
    if not sxy > 0.0:
        return FitValue(float("nan"), float("nan"), float("nan"), level, "none")
    tol = dict(xtol=1e-300, rtol=1e-15)
    if all(d[3] == 0.0 for d in data):
        b_hat = sum(d[6] for d in data) / sum(d[5] for d in data)
    else:
        hi = _expand(grad, 0.0, b_max, lambda g: g > 0.0)
        b_hat = brentq(grad, 0.0, hi, **tol)
    target = rss(b_hat) * (1.0 + _tq(level, dof) ** 2 / dof)
    excess = lambda b: rss(b) - target  # noqa: E731
    if excess(b_hat) >= 0.0:  # exact data: the set is the point
        return FitValue(1.0 / b_hat, 1.0 / b_hat, 1.0 / b_hat, level, "profile-rss")
    b_hi = brentq(excess, b_hat, _expand(excess, b_hat, b_max, lambda e: e > 0.0), **tol)
    if excess(0.0) <= 0.0:
        return FitValue(1.0 / b_hat, 1.0 / b_hi, float("inf"), level, "profile-rss-unbounded")
    b_lo = brentq(excess, 0.0, b_hat, **tol)
    return FitValue(1.0 / b_hat, 1.0 / b_hi, 1.0 / b_lo, level, "profile-rss")


def _expand(f, start: float, limit: float, done, tries: int = 200) -> float:
    """A point above ``start`` (below ``limit``) where ``done(f(x))``: doubling steps, or halving toward a limit."""
    step = max(abs(start), 1.0)
    for _ in range(tries):
        x = start + step if math.isinf(limit) else start + (limit - start) * (1.0 - 0.5 ** (_ + 1))
        if done(f(x)):
            return x
        step *= 2.0
    raise ValueError("fit_pooled_mu_b: no bracket found (degenerate data)")


@dataclass(frozen=True)
class PooledEq1Fit:
    """Eq. (1) over several groups with one c_M: Q*_i = vx_t,g M*_i (1 + c_M M*_i)."""

    c_M: FitValue
    vx_t: tuple[FitValue, ...]  # per group, at the common c_M (interval given c_M: t, s^2 / sum x^2)
    rss: float
    dof: int


def _global_minimum(rss: Callable[[float], float], grad: Callable[[float], float],
                    per_group: Sequence[float]) -> float:
    """The c of the smallest RSS(c) of the pooled Eq. (1) fit; NaN when RSS is not finite anywhere.

    Each group's RSS_g(c) has one minimum (its own c_M) and one maximum on the real line closed at infinity, but
    their sum can have several minima, and its global one need not lie between the groups' own c_M (a group with
    a negative c_M puts its maximum, where M* (1 + c M*) ~ 0 for its largest M*, inside that range). So: RSS on a
    grid (dense around the groups' values, sinh-spaced out to |c| = 10^6), then the root of its derivative in
    the two cells beside the grid's minimum (Brent), kept only where it lowers RSS."""
    from scipy.optimize import brentq

    lo, hi = (min(per_group), max(per_group)) if per_group else (0.0, 0.0)
    span = hi - lo + 1.0
    grid = np.unique(np.concatenate([np.linspace(lo - span, hi + span, 4001), np.sinh(np.linspace(-14.5, 14.5, 2001)),
                                     np.asarray(per_group, float)]))
    values = np.array([rss(float(c)) for c in grid])
    if not np.isfinite(values).any():
        return float("nan")
    i = int(np.nanargmin(values))
    best, best_rss = float(grid[i]), float(values[i])
    for a, b in ((grid[max(i - 1, 0)], grid[i]), (grid[i], grid[min(i + 1, grid.size - 1)])):
        a, b = float(a), float(b)
        if a < b and grad(a) < 0.0 < grad(b):
            c = brentq(grad, a, b, xtol=1e-300, rtol=1e-15)
            if rss(c) <= best_rss:
                best, best_rss = c, rss(c)
    return best


def fit_pooled_c_M(series: Sequence[tuple[Sequence[float], Sequence[float]]],  # noqa: N802
                   level: float = 0.95, weights: Sequence[Sequence[float]] | None = None) -> PooledEq1Fit:
    """One c_M and one vx*_t per group from (M*, Q*) series: joint least squares of Eq. (1).

    For a given c the model is linear in each group's vx_t (x = M* (1 + c M*), vx_t = sum Q* x / sum x^2), so
    RSS(c) = sum_g [sum Q*^2 - (sum Q* x)^2 / sum x^2] is minimised in c alone; unweighted, errors in Q* only.
    Interval: the profile set {c : RSS(c) <= RSS_min (1 + t^2/dof)}, dof = n - (groups + 1) (method
    ``profile-rss``); for one group it is exactly ``fit_eq1``'s Fieller interval of beta/alpha. RSS(c) tends
    to a finite limit as |c| -> inf (Q* ~ M*^2), so the set can be unbounded (``profile-rss-unbounded``).
    Unlike ``fit_scaling``'s pooled c_M (each group's vx_t taken as exact), the groups' vx_t are fitted with
    c_M, so their covariance with c_M is in the interval: on synthetic data with 2 % noise on Q* the former's
    95 % interval held the true c_M in 45 % of the draws (tests/postprocess/test_paper_fit.py). ``weights``
    (optional, per group 1/sigma_Q*^2 per run): weighted least squares, every sum below weighted.
    """
    from scipy.optimize import brentq

    sums = []
    for g, (m, q) in enumerate(series):
        m, q = np.asarray(m, float), np.asarray(q, float)
        w = np.ones_like(m) if weights is None else np.asarray(weights[g], float)
        sums.append(tuple(float(np.sum(w * x)) for x in (q * q, q * m, q * m * m, m * m, m * m * m, m ** 4)))
    n = sum(np.asarray(m).size for m, _ in series)
    dof = n - len(series) - 1
    nan = FitValue(float("nan"), float("nan"), float("nan"), level, "none")
    if dof <= 0 or not series:
        return PooledEq1Fit(nan, tuple(nan for _ in series), float("nan"), dof)

    def rss(c: float) -> float:
        return sum(qq - (a0 + c * a1) ** 2 / (b0 + 2 * c * b1 + c * c * b2) for qq, a0, a1, b0, b1, b2 in sums)

    def grad(c: float) -> float:  # -(d RSS/dc) B^2 / 2A summed: sign of d RSS/dc
        total = 0.0
        for _, a0, a1, b0, b1, b2 in sums:
            A, B = a0 + c * a1, b0 + 2 * c * b1 + c * c * b2
            total -= 2.0 * A * (a1 * B - A * (b1 + c * b2)) / (B * B)
        return total

    per_group = [fit_eq1(m, q, level, None if weights is None else weights[g])[1].value
                 for g, (m, q) in enumerate(series)]
    c_hat = _global_minimum(rss, grad, [c for c in per_group if math.isfinite(c)])
    if not math.isfinite(c_hat):
        return PooledEq1Fit(nan, tuple(nan for _ in series), float("nan"), dof)
    tol = dict(xtol=1e-300, rtol=1e-15)
    rss_min = max(rss(c_hat), 0.0)  # sum Q*^2 - A^2/B cancels to a rounding error for exact data
    t = _tq(level, dof)
    target = rss_min * (1.0 + t * t / dof)
    excess = lambda c: rss(c) - target  # noqa: E731
    ends, method = [], "profile-rss"
    for sign in (-1.0, 1.0):
        step = 1e-3 * (1.0 + abs(c_hat))
        while excess(c_hat + sign * step) <= 0.0 and step < 1e8:
            step *= 2.0
        if excess(c_hat + sign * step) <= 0.0:
            ends.append(sign * float("inf"))
            method = "profile-rss-unbounded"
        elif excess(c_hat) >= 0.0:  # exact data: the set is the point
            ends.append(c_hat)
        else:
            a, b = sorted((c_hat, c_hat + sign * step))
            ends.append(brentq(excess, a, b, **tol))
    s2 = rss_min / dof
    vx = []
    for _, a0, a1, b0, b1, b2 in sums:
        B = b0 + 2 * c_hat * b1 + c_hat * c_hat * b2
        v, h = (a0 + c_hat * a1) / B, t * math.sqrt(s2 / B)
        vx.append(FitValue(v, v - h, v + h, level, "t-given-c_M"))
    return PooledEq1Fit(FitValue(c_hat, ends[0], ends[1], level, method), tuple(vx), rss_min, dof)
