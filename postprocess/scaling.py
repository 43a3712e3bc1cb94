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
from typing import Sequence

import numpy as np
from scipy import stats

__all__ = ["FitValue", "GroupFit", "ScalingFit", "ols", "fit_threshold", "fit_vx_t", "fit_eq1",
           "fit_proportional", "fit_zc_collapse", "fit_scaling", "write_fit_json"]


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


def fit_threshold(Theta: Sequence[float], M_star: Sequence[float], level: float = 0.95) -> ThresholdFit:
    """Theta_t (extrapolation to M* -> 0, Fieller interval) and mu_b (inverse slope) from a Theta series.

    References
    ----------
    Pähtz, T. & Durán, O. 2020, PRL 124, 168001, supplement Eq. (Load); Fieller, E. C. 1954, J. R. Stat.
    Soc. B 16, 175.
    """
    th, m = np.asarray(Theta, float), np.asarray(M_star, float)
    X = np.column_stack([np.ones_like(th), th])
    (a, b), cov, dof = ols(X, m)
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


def fit_eq1(M_star: Sequence[float], Q_star: Sequence[float], level: float = 0.95) -> tuple[FitValue, FitValue]:
    """Fit Eq. (1) Q* = M* vx*_t (1 + c_M M*) as Q* = alpha M* + beta M*^2: (vx*_t = alpha, c_M = beta/alpha).

    t interval for alpha, Fieller interval for the ratio c_M.

    References
    ----------
    Pähtz, T. & Durán, O. 2020, PRL 124, 168001, Eq. (1).
    """
    m, q = np.asarray(M_star, float), np.asarray(Q_star, float)
    (al, be), cov, dof = ols(np.column_stack([m, m * m]), q)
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
