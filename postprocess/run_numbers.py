"""The per-run numbers of the paper's table (issue 14, ``docs/results/paper/runs.csv``) from one finished run folder.

One row per run: the scene's (s, Ga, Θ, slope), summary.json's Q*, M*, v̄x*, z_r with their block errors and the
averaging window (t >= ``steady_from``, the summary's own), plus what the issue asks to report per run:

* **drift between the halves of the window** (issue item 1): Q* from the time series and M* from the on-the-fly
  profile rows, each averaged over the first and the second half of the window. ``drift_Q`` = (x̄₂ − x̄₁)/x̄,
  ``drift_Q_sigma`` = its error √(σ₁² + σ₂²)/x̄ (blocked errors of each half, ``steady_averages.mean_with_error``);
  ``drift_M`` the same for the load above the window's z_r, held fixed in both halves
  (``diagnostics.bed_surface.window_load``; ``drift_M_rule`` = "fixed_z_r"); ``drift_ok``: both |drift| <= 2
  sigma (the window is long enough). ``drift_z_r`` = z_r of the second half − z_r of the first [d], each half
  with its own z_r (summary.json's rule, ``bed_surface_from_rows``): the z_r estimator's own scatter. Rows of
  runs.csv written before 2026-12-24 (``drift_M_rule`` empty) took M* at each half's own z_r, which adds that
  scatter to the drift: at high Θ a z_r that moves by 0.03–0.08 d between the halves moved M* by 2–8 % while
  the load above a fixed height stayed within 1 % (docs/results/paper/README.md);
* **the statistical error of z_r** (``diagnostics.bed_surface.z_r_jackknife``, a delete-one-block jackknife over
  10 blocks of the window's rows): ``z_r_err`` [d], and ``M_star_err_zr``, the error of M* with z_r re-estimated
  in each delete, which carries z_r's scatter that ``M_star_err`` (z_r held fixed) leaves out;
* **M* under other reasonable z_r estimators** (issue item 2, carried as a systematic error in the fits):
  ``M_star@zr_w<W>`` = M* with z_r from the same rows and window but the local line fit of d<v_x>/dz over ±W d
  (``ZR_ESTIMATORS``; W = 0 is the raw centred difference), ``M_star_err@zr_w<W>`` its block error (z_r held
  fixed), and ``z_r@zr_w<W>`` its z_r. summary.json's
  rule (W = ``ZR_WINDOW``, 0.25 d) gives summary.json's M* itself. Beside them the sample-adaptive rule
  (``ZR_ADAPTIVE``, ``M_star@zr_n<N>``: each box's fit window grown from ±``ZR_WINDOW`` until it holds N
  independent grain samples, ``reference_height``'s ``min_samples``; summary.json's ``M_star_adaptive``), the one
  that converges in dilute saltation on the paper's slab (docs/results/paper/README.md, "z_r on the paper's slab")
  and the fit's main rule (``paper_fit.MAIN_RULE``), with its jackknife errors ``z_r_err@zr_n<N>``,
  ``M_star_err_zr@zr_n<N>`` as summary.json's rule has them;
* **the terms of the load law at z_r** (issue item 4, ``bed_friction``): ``mu_zr`` ± ``mu_zr_err`` = −P_zx/P_zz at
  summary.json's z_r, ``P_zz_zr`` (≈ M*: the weight above z_r), ``shear_zr`` = −P_zx(z_r), ``Theta_f_zr`` = Θ −
  shear_zr (the fluid shear left at the bed; α = 0 only), and ``mu_zr@<estimator>`` ± ``mu_zr_err@<estimator>``
  at each estimator's z_r.

Reads files only (``demcouple.io.run_folder.open_run``), so a row can be rebuilt from any run folder.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from demcouple.diagnostics.bed_surface import (ZR_MIN_SAMPLES, ZR_WINDOW, bed_surface_from_rows, window_load,
                                               z_r_jackknife)
from demcouple.diagnostics.steady_averages import mean_with_error
from demcouple.io.run_folder import open_run

from .bed_friction import bed_friction, fluid_shear_at_bed

# half-widths [d] of the d<v_x>/dz line fit of the alternative z_r estimators (0: raw centred differences)
ZR_ESTIMATORS = (0.0, 0.125, 0.25, 0.5)
# grain samples per fit window of the sample-adaptive estimators (least half-width ZR_WINDOW)
ZR_ADAPTIVE = (ZR_MIN_SAMPLES,)
DRIFT_SIGMAS = 2.0  # |drift| within this many sigma: the window is long enough
DRIFT_M_RULE = "fixed_z_r"  # drift_M_rule of a row whose drift_M holds z_r fixed (module docstring)


def estimator_name(window: float) -> str:
    """Column suffix of a z_r estimator: ``zr_w0.25`` for a ±0.25 d line fit."""
    return f"zr_w{window:g}"


def adaptive_name(min_samples: float) -> str:
    """Column suffix of the sample-adaptive rule with ``min_samples`` grain samples per fit window: ``zr_n10000``."""
    return f"zr_n{min_samples:.0f}"


def _half_means(t: np.ndarray, x: np.ndarray, t_from: float, t_to: float) -> tuple[float, float, float, float]:
    mid = 0.5 * (t_from + t_to)
    first = mean_with_error(x[(t >= t_from) & (t < mid)])
    second = mean_with_error(x[t >= mid])
    return float(first.mean), float(first.std_error), float(second.mean), float(second.std_error)


def _number(value) -> float:
    """A summary.json number (null: NaN)."""
    return float("nan") if value is None else float(value)


def _drift(m1: float, e1: float, m2: float, e2: float, mean: float) -> tuple[float, float]:
    if not (math.isfinite(mean) and mean != 0.0):
        return float("nan"), float("nan")
    return (m2 - m1) / mean, math.hypot(e1, e2) / abs(mean)


def run_numbers(run_dir: str | Path, group: str = "", estimators: tuple[float, ...] = ZR_ESTIMATORS,
                adaptive: tuple[float, ...] = ZR_ADAPTIVE) -> dict:
    """The row of ``run_dir`` (a finished run folder; ``group`` labels its (s, Ga, slope) series): the fixed-window
    estimators ``estimators`` (half-widths [d]) and the sample-adaptive ones ``adaptive`` (grain samples)."""
    run = open_run(run_dir)
    s = run.summary
    ph = run.scene.physics
    t_from, t_end = float(s["steady_from"]), float(s["t_end"])
    row = {"group": group, "point": Path(run_dir).name, "s": ph.s, "Ga": ph.Ga, "alpha_deg": ph.slope_deg,
           "Theta": ph.Theta, "length_d": run.scene.domain.length, "n_particles": s["n_particles"],
           "steady": bool(s["steady"]), "t_from": t_from, "t_end": t_end, "t_window": t_end - t_from,
           "tangential_law": ph.tangential_law, "mixing_length_bed": run.scene.fluid.mixing_length_bed}
    for key in ("Q_star", "M_star", "vx_star", "D_c_star", "D_d_star"):
        row[key], row[key + "_err"] = s.get(key), s.get(key + "_err")
    row["z_r"] = s.get("z_r")
    row["clean"] = s.get("clean")
    row["wall_seconds"] = s.get("wall_seconds")

    series = run.timeseries
    t, q = np.asarray(series["t"], float), np.asarray(series["Q_star"], float)
    row["drift_Q"], row["drift_Q_sigma"] = _drift(*_half_means(t, q, t_from, t_end), float(row["Q_star"] or np.nan))
    rows = run.profile_rows
    mid = 0.5 * (t_from + t_end)
    if rows is not None:
        full = bed_surface_from_rows(rows, t_from)
        if full is not None:
            (m1, e1, _), (m2, e2, _) = (window_load(rows, full.z_r, a, b) for a, b in ((t_from, mid), (mid, math.inf)))
            row["drift_M"], row["drift_M_sigma"] = _drift(m1, e1, m2, e2, float(row["M_star"] or np.nan))
            row["drift_M_rule"] = DRIFT_M_RULE
        halves = [bed_surface_from_rows(rows, a, b) for a, b in ((t_from, mid), (mid, math.inf))]
        if all(h is not None for h in halves):
            row["drift_z_r"] = halves[1].z_r - halves[0].z_r
        if "z_r_err" in s:  # summary.json has them since 2026-12-24 (run_summary: the same function, rows, window)
            row["z_r_err"], row["M_star_err_zr"] = (_number(s.get(k)) for k in ("z_r_err", "M_star_err_zr"))
        else:
            row["z_r_err"], row["M_star_err_zr"] = z_r_jackknife(rows, t_from)
        for name, w, n in ([(estimator_name(w), w, 0.0) for w in estimators]
                           + [(adaptive_name(n), ZR_WINDOW, n) for n in adaptive]):
            surface = bed_surface_from_rows(rows, t_from, window=w, min_samples=n)
            row[f"M_star@{name}"] = surface.M_star if surface else float("nan")
            row[f"M_star_err@{name}"] = surface.M_star_err if surface else float("nan")
            row[f"z_r@{name}"] = surface.z_r if surface else float("nan")
            at = bed_friction(rows, row[f"z_r@{name}"], t_from)
            row[f"mu_zr@{name}"] = at.mu if at else float("nan")
            row[f"mu_zr_err@{name}"] = at.mu_err if at else float("nan")
        for n in adaptive:  # the fit's main rule (paper_fit.MAIN_RULE) with the errors summary.json's rule has
            name = adaptive_name(n)
            row[f"z_r_err@{name}"], row[f"M_star_err_zr@{name}"] = z_r_jackknife(rows, t_from, min_samples=n)
    friction = bed_friction(rows, float(row["z_r"]) if row["z_r"] is not None else math.nan, t_from)
    nan = float("nan")
    row["mu_zr"], row["mu_zr_err"] = (friction.mu, friction.mu_err) if friction else (nan, nan)
    row["P_zz_zr"], row["shear_zr"] = (friction.P_zz, friction.shear) if friction else (nan, nan)
    row["Theta_f_zr"] = fluid_shear_at_bed(ph.Theta, friction, ph.slope_deg)
    row.setdefault("drift_M", float("nan"))
    row.setdefault("drift_M_sigma", float("nan"))
    row.setdefault("drift_z_r", float("nan"))
    row.setdefault("drift_M_rule", "")
    row.setdefault("z_r_err", float("nan"))
    row.setdefault("M_star_err_zr", float("nan"))
    row["drift_ok"] = all(abs(row[k]) <= DRIFT_SIGMAS * row[k + "_sigma"]
                          for k in ("drift_Q", "drift_M") if math.isfinite(row[k]))
    return row


__all__ = ["DRIFT_SIGMAS", "ZR_ADAPTIVE", "ZR_ESTIMATORS", "ZR_WINDOW", "adaptive_name", "estimator_name",
           "run_numbers"]
