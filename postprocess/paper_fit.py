"""The paper's fit over many (s, Ga, slope) Theta series: the per-run table ``runs.csv`` and ``fit.json``.

Owns: ``fit_paper`` (the content of fit.json), ``fit_from_csv``, ``write_fit_json``,
``compare_fits`` (fit.json recomputed from runs.csv alone) and ``eq1_residuals`` (Fig. 1's collapse per run).
Pähtz & Durán 2020, Eqs. (1), (4), (5) and supplement Eqs. (Load), (Loadfinal). Reads and writes plain files only.

runs.csv: one row per finished run, ``RUN_COLUMNS`` (the driver's ``postprocess.run_numbers`` row: summary numbers
with block errors, the averaging window, drift_X = (mean of 2nd half - mean of 1st half)/mean with its error
drift_X_sigma, drift_ok) and then, sorted, the other columns: ``M_star@<est>`` (M* with z_r from estimator <est>),
optionally ``Q_star@<est>``, ``M_star_err@<est>``, ``Q_star_err@<est>``, and ``z_r@<est>`` (not fitted).

The fit of one group (s, Ga, alpha_deg), >= ``min_runs`` runs, least squares (``scaling``), unweighted by
default (``weights="errors"``: 1/sigma^2, effective variance for Eq. (1)):

* Theta_t, mu_b: M* against Theta, ``scaling.fit_threshold_slope`` (alpha = 0: ``fit_threshold``; alpha > 0:
  mu_b from the slope 1/(mu_b cos(alpha) - s/(s-1) sin(alpha)) of Eq. (Load), Theta_t as the x-intercept of M*
  against Theta^alpha of Eq. (5) with the group's own mu_b, Theta_t_alpha the threshold on the slope);
* vx_t, c_M: Eq. (1) Q*^alpha = vx_t M* (1 + c_M M*), ``scaling.fit_eq1``, with Q*^alpha = Q*/sqrt(f) and
  f = cos(alpha) - sin(alpha) s/((s - 1) mu_b) (Eq. (5); f = 1 for alpha = 0). c_M does not depend on f.

Global: mu_b pooled (one mu_b, one threshold per group, ``scaling.fit_pooled_mu_b``), c_M pooled (one c_M, one
vx_t per group, ``scaling.fit_pooled_c_M``: the groups' vx_t fitted jointly with c_M, reported as
``vx_t_pooled``), and ``collapse_rms_log`` = rms of ln[Q*^alpha/(vx_t_pooled M* (1 + c_M M*))] with the global
c_M (Fig. 1).

Systematic error of the z_r estimator: rows may carry ``M_star@<est>`` (and ``Q_star@<est>``) columns, M* with
z_r from another estimator; everything is refitted per estimator and every fitted number gets ``sys_low``,
``sys_high`` (min and max of its value over the estimators, the main one, the rows' own M*, included) and
``sys_by_estimator``. An estimator refits a group only where all of the group's runs carry it, and enters the
global numbers' range only where it refitted every group (an estimator added after some runs' run.h5 were gone
would otherwise be a fit over other runs).
"""
from __future__ import annotations

import collections
import json
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from demcouple.diagnostics.run_summary import transport_velocity

from .laws import PAPER_C_M, PAPER_MU_B, slope_factor
from .run_numbers import ZR_ADAPTIVE, adaptive_name
from .runs_table import RUN_COLUMNS, group_label, model_variant, read_runs_csv, write_runs_csv
from .scaling import FitValue, PooledEq1Fit, fit_eq1, fit_pooled_c_M, fit_pooled_mu_b, fit_threshold_slope

__all__ = ["RUN_COLUMNS", "MAIN_ESTIMATOR", "MAIN_RULE", "MIN_RUNS", "WEIGHTS", "with_main_rule", "group_label",
           "write_runs_csv", "read_runs_csv", "fit_paper", "fit_paper_models", "fit_from_csv", "write_fit_json",
           "read_fit_json", "compare_fits", "eq1_residuals"]

MAIN_ESTIMATOR = "main"  # the rows' own M* column (the driver's: MAIN_RULE's where a run has it, with_main_rule)
MIN_RUNS = 3  # fewest runs of a group that fit_paper fits (a line M*(Theta) and Eq. (1) need 3 for an interval)
# The z_r rule of the paper fit's M* (issue 14 item 2; ``with_main_rule``): the sample-adaptive rule, whose z_r
# converges with statistics in dilute saltation on the paper's slab where summary.json's +-0.25 d rule wanders by
# 1-3 d between part-windows and neighbouring Theta (docs/results/paper/README.md, "z_r on the paper's slab",
# "The main z_r rule, decided"); it is summary.json's rule wherever each fit window holds its samples (dense beds).
MAIN_RULE = adaptive_name(ZR_ADAPTIVE[0])
# the columns of a row that follow the z_r rule: runs.csv's own (summary.json's rule) <- the rule's column
RULE_COLUMNS = ("M_star", "M_star_err", "z_r", "z_r_err", "M_star_err_zr", "mu_zr", "mu_zr_err")
# the columns measured at summary.json's z_r only: unknown (NaN) under a rule that moved z_r
SUMMARY_RULE_ONLY = ("P_zz_zr", "shear_zr", "Theta_f_zr", "drift_z_r")
Z_R_SAME_D = 1e-9  # [d] two rules that agree this closely found the same z_r
# the fitted numbers of a group; vx_t_pooled: its vx_t at the global c_M (the collapse's)
FIT_NUMBERS = ("Theta_t", "Theta_t_alpha", "mu_b", "vx_t", "c_M", "vx_t_pooled")
_REQUIRED = ("s", "Ga", "alpha_deg", "Theta", "M_star", "Q_star")


# --- the rows the fit takes ------------------------------------------------------------------------------------

def with_main_rule(rows: Sequence[dict], rule: str = MAIN_RULE) -> list[dict]:
    """Copies of ``rows`` whose z_r-dependent numbers are those of the z_r rule ``rule`` (``MAIN_RULE``): where a
    row has a finite ``M_star@<rule>``, each of ``RULE_COLUMNS`` takes its ``<col>@<rule>`` (where the row lacks
    that column: its own value if the rule found summary.json's z_r, else NaN), v̄x* = Q*/M* is recomputed with its
    error (``run_summary.transport_velocity``), ``SUMMARY_RULE_ONLY`` become NaN where z_r moved, and
    ``z_r_rule`` says which rule a row's M* is from: ``rule``, or "summary" (a row without the rule's M*, e.g. a
    run whose run.h5 went before the rule existed, keeps summary.json's). summary.json's own M* stays in the
    row as ``M_star@zr_w0.25`` (``run_numbers``), one estimator of the systematic range."""
    out = []
    for r in rows:
        r = dict(r)
        if not _finite(r.get(f"M_star@{rule}")):
            r["z_r_rule"] = "summary"
            out.append(r)
            continue
        moved = not (_finite(r.get("z_r"), r.get(f"z_r@{rule}"))
                     and abs(float(r["z_r"]) - float(r[f"z_r@{rule}"])) <= Z_R_SAME_D)
        for col in RULE_COLUMNS:
            own = r.get(f"{col}@{rule}")
            r[col] = own if _finite(own) else (float("nan") if moved else r.get(col, float("nan")))
        if moved:
            r.update({col: float("nan") for col in SUMMARY_RULE_ONLY if col in r})
            r["vx_star"], r["vx_star_err"] = transport_velocity(*(_as_float(r.get(k)) for k in
                                                                  ("Q_star", "Q_star_err", "M_star", "M_star_err")))
        r["z_r_rule"] = rule
        out.append(r)
    return out


# --- fit.json ----------------------------------------------------------------------------------------------

def _as_float(value) -> float:
    """A row's number as a float (missing or None: NaN)."""
    return float("nan") if value is None else float(value)


def _finite(*values) -> bool:
    return all(isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) for v in values)


def _estimators(rows: Sequence[dict]) -> list[str]:
    names = {k.split("@", 1)[1] for r in rows for k in r if k.startswith(("M_star@", "Q_star@"))}
    return [MAIN_ESTIMATOR] + sorted(names)


def _errors_ok(r: dict, estimator: str) -> bool:
    """Finite positive errors of M* (``M_star_err@<est>`` where given, else ``M_star_err``) and Q*."""
    m_err = r.get(f"M_star_err@{estimator}") if _finite(r.get(f"M_star_err@{estimator}")) else r.get("M_star_err")
    q_err = r.get(f"Q_star_err@{estimator}") if _finite(r.get(f"Q_star_err@{estimator}")) else r.get("Q_star_err")
    return _finite(m_err, q_err) and m_err > 0.0 and q_err > 0.0


def _group_key(r: dict) -> tuple[float, float, float]:
    """The (s, Ga, alpha_deg) series a row belongs to (rounded, so that a CSV round trip keeps it)."""
    return round(float(r["s"]), 9), round(float(r["Ga"]), 9), round(float(r["alpha_deg"]), 9)


def _series_of(rows: Sequence[dict], estimator: str, weighted: bool) -> tuple[dict, dict]:
    """Group key -> runs (Theta, M*, Q*, point, sigma_M*, sigma_Q*) with finite numbers under ``estimator`` (and
    finite positive errors when ``weighted``); key -> labels. ``<col>@<est>`` where given, else the main column."""
    pick = lambda r, col: r.get(f"{col}@{estimator}") if _finite(r.get(f"{col}@{estimator}")) else r.get(col)  # noqa
    series, labels = {}, {}
    for r in rows:
        m = r.get("M_star") if estimator == MAIN_ESTIMATOR else r.get(f"M_star@{estimator}", float("nan"))
        q = pick(r, "Q_star")
        if not _finite(r.get("s"), r.get("Ga"), r.get("alpha_deg"), r.get("Theta"), m, q):
            continue
        if weighted and not _errors_ok(r, estimator):
            continue
        errs = (float(pick(r, "M_star_err")), float(pick(r, "Q_star_err"))) if weighted else (1.0, 1.0)
        key = _group_key(r)
        series.setdefault(key, []).append((float(r["Theta"]), float(m), float(q), str(r.get("point", ""))) + errs)
        labels.setdefault(key, set()).add(str(r.get("group") or "") or group_label(*key))
    return series, labels


def _fit_once(rows: Sequence[dict], estimator: str, level: float, min_runs: int, weighted: bool) -> dict:
    """Every fitted number under one estimator: {"groups": {key: {...}}, "c_M", "mu_b", "collapse"}.

    ``weighted``: weights 1/sigma_M*^2 for the M*(Theta) fits and ``_eq1_weights`` for Eq. (1); else
    unweighted (None)."""
    series, labels = _series_of(rows, estimator, weighted)
    groups, skipped = {}, {}
    for key in sorted(series):
        runs = sorted(series[key])
        if len(runs) < min_runs:
            skipped[key] = f"{len(runs)} runs"
            continue
        s, _, alpha = key
        th, m, q, _, m_err, q_err = (np.array([r[i] for r in runs]) for i in range(6))
        if np.unique(th).size < 2 or np.unique(m).size < 2:
            skipped[key] = f"{len(runs)} runs, fewer than 2 distinct Theta or M*: no line through them"
            continue
        w_m = m_err ** -2.0 if weighted else None
        thr = fit_threshold_slope(th, m, alpha, s, level, w_m)
        f = float(slope_factor(alpha, s, thr.mu_b.value)) if alpha != 0.0 else 1.0
        q_alpha = q / math.sqrt(f) if f > 0.0 else np.full_like(q, np.nan)
        w_q = _eq1_weights(m, q_alpha, m_err, q_err / math.sqrt(f), level) if weighted and f > 0.0 else None
        vx_t, c_M = fit_eq1(m, q_alpha, level, w_q)
        groups[key] = {"label": "+".join(sorted(labels[key])), "n_runs": len(runs), "Theta": th, "M_star": m,
                       "Q_star_alpha": q_alpha, "points": [r[3] for r in runs], "w_M": w_m, "w_Q": w_q,
                       "fits": {"Theta_t": thr.Theta_t, "Theta_t_alpha": thr.Theta_t_alpha, "mu_b": thr.mu_b,
                                "vx_t": vx_t, "c_M": c_M}}
    out = {"groups": groups, "skipped": skipped, "failed": []}
    nan = FitValue(float("nan"), float("nan"), float("nan"), level, "none")
    if not groups:
        return out | {"c_M": nan, "mu_b": nan, "collapse": (float("nan"), 0)}
    keys = sorted(groups)
    each = lambda name: None if not weighted else [groups[k][name] for k in keys]  # noqa: E731
    try:
        pooled = fit_pooled_c_M([(groups[k]["M_star"], groups[k]["Q_star_alpha"]) for k in keys], level,
                                each("w_Q"))
    except (ValueError, ZeroDivisionError, np.linalg.LinAlgError) as err:  # degenerate data: no number, a note
        out["failed"].append(f"global c_M: {err}")
        pooled = PooledEq1Fit(nan, tuple(nan for _ in keys), float("nan"), 0)
    if not math.isfinite(pooled.c_M.value) and not out["failed"]:
        out["failed"].append(f"global c_M: no finite minimum of RSS(c) ({pooled.dof} dof)")
    for k, vx in zip(keys, pooled.vx_t):
        groups[k]["fits"]["vx_t_pooled"] = vx
    try:
        mu_b = fit_pooled_mu_b([(groups[k]["Theta"], groups[k]["M_star"], k[2], k[0]) for k in keys], level,
                               each("w_M"))
    except (ValueError, ZeroDivisionError, np.linalg.LinAlgError) as err:
        out["failed"].append(f"global mu_b: {err}")
        mu_b = nan
    logs = np.concatenate([_log_ratio(groups[k]["Q_star_alpha"], groups[k]["M_star"], vx.value, pooled.c_M.value)
                           for k, vx in zip(keys, pooled.vx_t)])
    logs = logs[np.isfinite(logs)]
    rms = float(np.sqrt(np.mean(logs ** 2))) if logs.size else float("nan")
    return out | {"c_M": pooled.c_M, "mu_b": mu_b, "collapse": (rms, int(logs.size))}


def _eq1_weights(m: np.ndarray, q: np.ndarray, m_err: np.ndarray, q_err: np.ndarray, level: float) -> np.ndarray:
    """Effective-variance weights of Eq. (1) Q* = alpha M* + beta M*^2 with errors in both: 1/(sigma_Q*^2 +
    (alpha + 2 beta M*)^2 sigma_M*^2), the local slope from the unweighted fit (Orear 1982, Am. J. Phys. 50, 912;
    the covariance of Q* and M* of a run is not in runs.csv and is taken as 0). Weighting by sigma_Q* alone
    lets the near-threshold runs, whose M* error is large relative to M*, bias c_M (synthetic draws: 65 %
    coverage of the 95 % interval)."""
    vx_t, c_M = fit_eq1(m, q, level)
    slope = vx_t.value * (1.0 + 2.0 * c_M.value * m)
    return 1.0 / (q_err ** 2 + slope ** 2 * m_err ** 2)


def _log_ratio(q_alpha: np.ndarray, m: np.ndarray, vx_t: float, c_M: float) -> np.ndarray:
    """ln[Q*^alpha/(vx_t M* (1 + c_M M*))]; NaN where either side is not positive (no logarithm)."""
    law = vx_t * m * (1.0 + c_M * m)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((q_alpha > 0.0) & (law > 0.0), np.log(np.abs(q_alpha) / np.abs(law)), np.nan)


def _number(main: FitValue, by_estimator: dict[str, float]) -> dict:
    finite = [v for v in by_estimator.values() if math.isfinite(v)]
    d = main.to_dict()
    d["sys_low"] = min(finite) if finite else None
    d["sys_high"] = max(finite) if finite else None
    d["sys_by_estimator"] = {k: (v if math.isfinite(v) else None) for k, v in by_estimator.items()}
    return d


WEIGHTS = ("none", "errors")  # fit_paper's choices: unweighted (the scaling module's fits), or 1/sigma^2


def fit_paper(rows: Sequence[dict], level: float = 0.95, drop_unsteady: bool = False, min_runs: int = MIN_RUNS,
              weights: str = "none") -> dict:
    """The content of fit.json from the rows of runs.csv (see the module docstring for every fit).

    Parameters
    ----------
    rows : sequence of dict
        ``read_runs_csv`` rows (or the driver's): s, Ga, alpha_deg, Theta, M_star, Q_star at least.
    level : float
        Two-sided confidence level of every interval [-].
    drop_unsteady : bool
        Leave out rows with ``steady`` false (default: keep them; either way they are counted in
        ``n_unsteady`` and named in ``unsteady_points``).
    min_runs : int
        Runs a group needs to be fitted; smaller groups are named in ``notes`` and ``skipped_groups``.
    weights : {"none", "errors"}
        "none" (default): unweighted least squares, as every fit of ``scaling``. "errors": weighted least squares
        with 1/M_star_err^2 (M*(Theta) fits) and the effective variance of Q* and M* (Eq. (1) fits,
        ``_eq1_weights``; ``M_star_err@<est>``, ``Q_star_err@<est>`` where given), the intervals still from the
        scatter (errors known up to a common factor); rows without finite positive errors are then left out
        (``n_no_error``).

    Rows without finite s, Ga, alpha_deg, Theta, M*, Q* cannot enter a least-squares fit: they are left out of
    every fit and counted in ``n_nonfinite``. Per estimator: a group refits with ``M_star@<est>`` only when every
    one of its runs fitted under the main estimator carries a finite one (``_complete_groups``), and the global
    numbers take an estimator into their sys range only when it fitted every group the main one did (``_global``).
    """
    if weights not in WEIGHTS:
        raise ValueError(f"fit_paper: weights = {weights!r}; use one of {', '.join(WEIGHTS)}")
    weighted = weights == "errors"
    rows = [dict(r) for r in rows]
    unsteady = sorted(str(r.get("point", "")) for r in rows if r.get("steady") is False)
    used = [r for r in rows if not (drop_unsteady and r.get("steady") is False)]
    nonfinite = sorted(str(r.get("point", "")) for r in used
                       if not _finite(*(r.get(k, float("nan")) for k in _REQUIRED)))
    estimators = _estimators(used)
    fits = {MAIN_ESTIMATOR: _fit_once(used, MAIN_ESTIMATOR, level, min_runs, weighted)}
    partial = {}  # estimator -> {group key: (runs with its M*, runs fitted under the main one)}
    for e in estimators[1:]:
        rows_e, partial[e] = _complete_groups(used, e, weighted)
        fits[e] = _fit_once(rows_e, e, level, min_runs, weighted)
    no_error = sorted(str(r.get("point", "")) for r in used if weighted and str(r.get("point", "")) not in nonfinite
                      and not _errors_ok(r, MAIN_ESTIMATOR))
    main = fits[MAIN_ESTIMATOR]
    groups = []
    for key, g in sorted(main["groups"].items()):
        s, Ga, alpha = key
        entry = {"group": g["label"], "s": s, "Ga": Ga, "alpha_deg": alpha, "n_runs": g["n_runs"],
                 "Theta_min": float(g["Theta"].min()), "Theta_max": float(g["Theta"].max()), "points": g["points"]}
        for name in FIT_NUMBERS:
            by_est = {e: (fits[e]["groups"][key]["fits"][name].value if key in fits[e]["groups"] else float("nan"))
                      for e in estimators}
            entry[name] = _number(g["fits"][name], by_est)
        groups.append(entry)
    rms_by_est = {e: _global(fits, e, "collapse") for e in estimators}
    finite_rms = [v for v in rms_by_est.values() if math.isfinite(v)]
    skipped = [f"{group_label(*k)} ({why})" for k, why in sorted(main["skipped"].items())]
    drift_bad = sorted(str(r.get("point", "")) for r in used if r.get("drift_ok") is False)
    return {
        "level": level,
        "options": {"level": level, "drop_unsteady": drop_unsteady, "min_runs": min_runs, "weights": weights},
        "weights": weights,
        "estimators": estimators,
        "groups": groups,
        "c_M": _number(main["c_M"], {e: _global(fits, e, "c_M") for e in estimators}),
        "mu_b": _number(main["mu_b"], {e: _global(fits, e, "mu_b") for e in estimators}),
        "collapse_rms_log": main["collapse"][0],
        "collapse_n_runs": main["collapse"][1],
        "collapse_rms_log_sys_low": min(finite_rms) if finite_rms else None,
        "collapse_rms_log_sys_high": max(finite_rms) if finite_rms else None,
        "collapse_rms_log_by_estimator": rms_by_est,
        "paper": {"c_M": PAPER_C_M, "mu_b": PAPER_MU_B,
                  "source": "Pähtz & Durán 2020, PRL 124, 168001: c_M Eq. (1), mu_b text before Eq. (4)"},
        "n_runs": len(rows),
        "n_runs_fitted": int(sum(g["n_runs"] for g in main["groups"].values())),
        # which z_r rule each run's own M* (the main estimator) is from (with_main_rule's z_r_rule)
        "main_z_r_rules": dict(sorted(collections.Counter(str(r.get("z_r_rule") or "summary")
                                                          for r in used).items())),
        "n_unsteady": len(unsteady),
        "unsteady_points": unsteady,
        "n_nonfinite": len(nonfinite),
        "nonfinite_points": nonfinite,
        "n_no_error": len(no_error),
        "no_error_points": no_error,
        "drift_not_ok_points": drift_bad,
        "skipped_groups": skipped,
        "notes": _notes(skipped, drop_unsteady, unsteady, nonfinite, estimators, fits, weighted, no_error, partial),
    }


def _complete_groups(rows: Sequence[dict], estimator: str, weighted: bool) -> tuple[list[dict], dict]:
    """The rows of the groups in which every run fitted under the main estimator has a finite M_star@<estimator>,
    and {group key: (runs with it, runs fitted)} of the others. A refit on part of a group's runs would mix the
    estimator's effect with that of the runs left out (e.g. an estimator added after some runs' run.h5 were gone),
    so such a group keeps the main estimator's numbers only and leaves this estimator out of its sys range."""
    main, _ = _series_of(rows, MAIN_ESTIMATOR, weighted)
    mine, _ = _series_of(rows, estimator, weighted)
    partial = {k: (len(mine.get(k, [])), len(runs)) for k, runs in main.items() if len(mine.get(k, [])) < len(runs)}
    kept = [r for r in rows if not (_finite(r.get("s"), r.get("Ga"), r.get("alpha_deg")) and _group_key(r) in partial)]
    return kept, partial


def _global(fits: dict, estimator: str, name: str) -> float:
    """A global number (c_M, mu_b, or the collapse's rms) under ``estimator``; NaN, so outside the sys range, when
    that estimator's fit holds fewer groups than the main one's (a global fit over other groups is not the same
    number under another z_r rule)."""
    fit = fits[estimator]
    if set(fit["groups"]) != set(fits[MAIN_ESTIMATOR]["groups"]):
        return float("nan")
    return fit["collapse"][0] if name == "collapse" else fit[name].value


def _notes(skipped, drop_unsteady, unsteady, nonfinite, estimators, fits, weighted, no_error,
           partial) -> list[str]:
    notes = [
        ("weights: errors. Weighted least squares, 1/M_star_err^2 for Theta_t and mu_b, for vx_t and c_M the "
         "effective variance 1/(sigma_Q*^2 + (dQ*/dM*)^2 sigma_M*^2) (slope from the unweighted Eq. (1) fit, the "
         "Q*-M* covariance of a run taken as 0); the intervals from the weighted residual scatter (t-based, "
         "n - p dof), i.e. the errors taken as known up to a common factor." if weighted else
         "weights: none. Every fit is unweighted ordinary least squares with errors in the dependent variable "
         "only (M* for Theta_t and mu_b, Q* for vx_t and c_M), as the scaling module's fits; the runs' Q_star_err "
         "and M_star_err are not used, the intervals come from the residual scatter (t-based, n - p dof), which "
         "assumes equal errors: with Q* errors of 2 % of Q* the 95 % interval of c_M held the truth in 89-90 % "
         "of 300 synthetic draws, with weights='errors' in 92-94 % and c_M scattered 25-60 % less."),
        "per group: Theta_t and Theta_t_alpha by Fieller's theorem, mu_b by inverting the slope interval, vx_t = "
        "alpha and c_M = beta/alpha (Fieller) of Q*^alpha = alpha M* + beta M*^2 (Eq. (1)).",
        "slopes (alpha > 0): Theta^alpha = Theta/f and Q*^alpha = Q*/sqrt(f), f = cos(alpha) - sin(alpha) "
        "s/((s - 1) mu_b) (Eq. (5), laws.theta_alpha, laws.slope_factor) with the group's own fitted mu_b; "
        "mu_b from the slope of M* vs Theta (supplement Eq. (Load)); Theta_t is the zero-slope threshold implied by "
        "Eq. (ThresholdSlope) (x-intercept of M* vs Theta^alpha), Theta_t_alpha the threshold on the slope; "
        "vx_t is the zero-slope value (Q*^alpha); c_M and the collapse do not depend on f.",
        "global mu_b: one mu_b and one threshold per group, the slope groups through Eq. (Load), interval "
        "{RSS <= RSS_min (1 + t^2/dof)} (equal to the inverted t interval when every alpha = 0).",
        "global c_M: joint least squares of Q*^alpha = vx_t,group M* (1 + c_M M*) over all groups, one c_M and "
        "one vx_t per group (the group's vx_t_pooled), interval {RSS <= RSS_min (1 + t^2/dof)} (for one group "
        "Fieller's). Not fit_scaling's pooling with each group's vx_t taken as exact: its interval ignores the "
        "covariance of vx_t and c_M and held the true c_M in 45 % of synthetic draws.",
        "collapse_rms_log: rms over the runs of the fitted groups of ln[Q*^alpha/(vx_t_pooled M* (1 + c_M M*))] "
        "with the global c_M; runs where either side is not positive are left out (collapse_n_runs counts the "
        "rest).",
        "systematic error of the z_r estimator: estimators " + ", ".join(estimators) + "; every fit repeated with "
        "each estimator's M_star@<est> (Q_star@<est> where given, else Q_star); sys_low/sys_high = min/max of the "
        "value over the estimators, the main one (the rows' own M*; main_z_r_rules counts the runs by the z_r "
        "rule it is from, 'summary' being summary.json's) included.",
    ]
    if skipped:
        notes.append("groups skipped (fewer runs than min_runs, or degenerate): " + "; ".join(skipped))
    for e in estimators:
        notes += [f"estimator {e}: {why}: NaN" for why in fits[e].get("failed", [])]
    if unsteady:
        notes.append(f"{len(unsteady)} runs not steady, " + ("left out" if drop_unsteady else "kept in the fits")
                     + ": " + ", ".join(unsteady))
    if no_error:
        notes.append(f"{len(no_error)} runs without finite positive M_star_err, Q_star_err left out of the weighted "
                     "fits: " + ", ".join(no_error))
    if nonfinite:
        notes.append(f"{len(nonfinite)} runs without finite Theta, M*, Q* (or s, Ga, alpha_deg) left out: "
                     + ", ".join(nonfinite))
    for e in estimators[1:]:
        gaps = partial[e]
        if gaps:
            notes.append(f"estimator {e}: not every run of groups " + ", ".join(
                f"{group_label(*k)} ({n} of {m})" for k, (n, m) in sorted(gaps.items()))
                + f" carries M_star@{e}; those groups are not refitted with it (their sys range leaves {e} out)")
        lost = sorted(set(fits[MAIN_ESTIMATOR]["groups"]) - set(fits[e]["groups"]))
        if [k for k in lost if k not in gaps]:
            notes.append(f"estimator {e}: groups " + ", ".join(group_label(*k) for k in lost if k not in gaps)
                         + f" have fewer than the needed runs with M_star@{e}; their sys range leaves {e} out")
        if lost:
            notes.append(f"estimator {e} refitted {len(fits[e]['groups'])} of the "
                         f"{len(fits[MAIN_ESTIMATOR]['groups'])} groups: the global c_M, mu_b and "
                         f"collapse_rms_log leave it out of their sys range")
    return notes


def fit_paper_models(rows: Sequence[dict], **options) -> dict:
    """``fit_paper`` of the rows run with the default model choices (``runs_table.model_variant`` ""), with
    ``model_variants``: {variant: ``fit_paper`` of that variant's rows} for the runs with other choices (e.g. the
    φ-damped mixing length): each variant's groups and global numbers fitted on their own, never pooled with the
    default model's (fit.json keeps the paper's model at its top level)."""
    by_model: dict[str, list[dict]] = {}
    for r in rows:
        by_model.setdefault(model_variant(r), []).append(r)
    fit = fit_paper(by_model.pop("", []), **options)
    fit["model_variants"] = {label: fit_paper(rr, **options) for label, rr in sorted(by_model.items())}
    return fit


def fit_from_csv(runs_csv: str | Path, **options) -> dict:
    """``fit_paper_models`` of the rows of ``runs_csv`` (options as fit.json's ``options``)."""
    return fit_paper_models(read_runs_csv(runs_csv), **options)


def _jsonable(x):
    """Plain JSON types: NaN and inf as None, numpy scalars as Python numbers, tuples as lists."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)) or x is None or isinstance(x, str):
        return bool(x) if isinstance(x, np.bool_) else x
    if isinstance(x, (int, np.integer)):
        return int(x)
    x = float(x)
    return x if math.isfinite(x) else None


def write_fit_json(fit: dict, path: str | Path) -> None:
    """fit.json: sorted keys, floats as JSON numbers, NaN and inf as null (the ``method`` says unbounded)."""
    Path(path).write_text(json.dumps(_jsonable(fit), indent=2, sort_keys=True, allow_nan=False) + "\n")


def read_fit_json(path: str | Path) -> dict:
    """fit.json as written (null stays None)."""
    return json.loads(Path(path).read_text())


def compare_fits(a: dict, b: dict, rtol: float = 1e-9, atol: float = 1e-12) -> list[str]:
    """Differences between two fits (dicts or fit.json contents), one line each: 'path: a != b'.

    Numbers agree within ``rtol`` relative or ``atol`` absolute; NaN, inf and None are all "no number" and
    agree with each other; strings, bools and the key sets must be equal; lists are compared element by element.
    """
    diffs: list[str] = []
    _compare(_jsonable(a), _jsonable(b), "", rtol, atol, diffs)
    return diffs


def _compare(a, b, path: str, rtol: float, atol: float, diffs: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                diffs.append(f"{path}/{k}: only in {'second' if k not in a else 'first'}")
            else:
                _compare(a[k], b[k], f"{path}/{k}", rtol, atol, diffs)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            diffs.append(f"{path}: {len(a)} != {len(b)} entries")
        for k, (x, y) in enumerate(zip(a, b)):
            _compare(x, y, f"{path}[{k}]", rtol, atol, diffs)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool) \
            and not isinstance(b, bool):
        if not math.isclose(a, b, rel_tol=rtol, abs_tol=atol):
            diffs.append(f"{path}: {a!r} != {b!r}")
    elif a != b:
        diffs.append(f"{path}: {a!r} != {b!r}")


def eq1_residuals(rows: Sequence[dict], fit: dict) -> list[dict]:
    """Fig. 1 per run of a fitted group: M*, Q*^alpha, the law vx_t_pooled M* (1 + c_M M*) with the global c_M,
    and ``ln_ratio`` = ln(Q*^alpha/law) (NaN where not both positive); main estimator. ``fit`` is ``fit_paper``'s
    result or fit.json read back."""
    c_M = fit["c_M"]["value"]
    by_key = {_group_key(g): g for g in fit["groups"]}
    out = []
    for r in rows:
        if fit.get("options", {}).get("drop_unsteady") and r.get("steady") is False:
            continue
        if not _finite(*(r.get(k, float("nan")) for k in _REQUIRED)):
            continue
        key = _group_key(r)
        g = by_key.get(key)
        vx_t = None if g is None else g["vx_t_pooled"]["value"]
        if vx_t is None or c_M is None:
            continue
        mu_b = g["mu_b"]["value"]
        if key[2] != 0.0 and mu_b is None:  # no mu_b, no Q*^alpha
            continue
        f = float(slope_factor(key[2], key[0], mu_b)) if key[2] != 0.0 else 1.0
        m, q = float(r["M_star"]), float(r["Q_star"])
        q_alpha = q / math.sqrt(f) if f > 0.0 else float("nan")
        law = vx_t * m * (1.0 + c_M * m)
        ratio = float(_log_ratio(np.array([q_alpha]), np.array([m]), vx_t, c_M)[0])
        out.append({"point": r.get("point", ""), "group": g["group"], "s": key[0], "Ga": key[1],
                    "alpha_deg": key[2], "Theta": float(r["Theta"]), "Theta_alpha": float(r["Theta"]) / f,
                    "M_star": m, "Q_star": q, "Q_star_alpha": q_alpha, "vx_t_pooled": vx_t, "law": law,
                    "ln_ratio": ratio})
    return out
