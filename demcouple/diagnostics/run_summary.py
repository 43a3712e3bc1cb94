"""What summary.json says about a run: steady-state averages with blocked errors, z_r and M*, the top wall.

A function of the time series (``series``: name -> samples), the on-the-fly profile rows (run.h5
``/profiles_onthefly``, ``ROW_FIELDS``), the scene and the run's own facts (clock, counts, timings); the estimators
are those of ``steady_averages.py`` (``mean_with_error``, the steady-state detector and its hold rule) and
``bed_surface.py`` (z_r, M*), the ones ``demcouple analyze`` applies to the same data. ``SteadyStateTracker`` is
the steady-state check the run makes every ``STEADY_CHECK_INTERVAL`` (a plug-in of ``Simulation``) and again
before the summary. Reads, never changes, the run.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from demcouple.diagnostics.bed_surface import (ROW_FIELDS, ZR_MIN_SAMPLES,  # noqa: F401 (ROW_FIELDS: callers)
                                              bed_surface_from_rows, z_r_jackknife)
from demcouple.diagnostics.energy_balance import energy_balance_residual
from demcouple.diagnostics.steady_averages import detect_steady_state, hold_steady_state, mean_with_error

log = logging.getLogger(__name__)

STEADY_CHECK_INTERVAL = 5.0  # [sqrt(d/g~)] how often the steady-state detector looks at Q(t), M(t)
SUMMARY_UNITS = {"Q_star": "Q/(rho_p d sqrt(s g~ d))", "M_star": "M/(rho_p d)", "vx_star": "v/sqrt(s g~ d)",
                 "t": "sqrt(d/g~)"}


class SteadyStateTracker:
    """The steady-state detector on the record so far; steady from the second passing check in a row, then
    steady for good (``steady_averages.hold_steady_state``: later checks may move t_s, a failed one is logged,
    not reported).

    ``steady``: the latest ``SteadyState`` (None before the first check), ``t_steady`` [sqrt(d/g~)] or None,
    ``check_passed``: the latest detector check itself (before the hold rule; None before the first),
    ``checked_samples``: the record length at that check.
    """

    def __init__(self):
        self.steady = None
        self.t_steady: float | None = None
        self.check_passed: bool | None = None
        self.checked_samples = 0

    def update(self, series: dict, time: float) -> None:
        """Look at ``series`` ("t", "Q", "M") if it grew since the last check (64 samples at least); ``time``
        only dates the log lines."""
        t = np.asarray(series["t"])
        if t.size < 64 or t.size == self.checked_samples:  # nothing new since the last check
            return
        self.checked_samples = t.size
        current = detect_steady_state(t, [np.asarray(series["Q"]), np.asarray(series["M"])])
        before = self.t_steady
        self.steady = hold_steady_state(before, current, t, bool(self.check_passed))
        self.t_steady = self.steady.t_steady if self.steady.steady else None
        if before is None and self.t_steady is not None:
            log.info("t = %.1f: steady state reached (from t_s = %.1f)", time, self.t_steady)
        elif before is not None and current.steady and current.t_steady != before:
            log.info("t = %.1f: steady-state start moved from t_s = %.1f to %.1f", time, before, self.t_steady)
        elif before is not None and not current.steady and self.check_passed:
            log.info("t = %.1f: the steady-state test does not pass on the record so far; still reported steady "
                     "from t_s = %.1f (once steady, a run stays steady: docs/scene_reference.md)", time, before)
        self.check_passed = current.steady


def transport_velocity(q: float, q_err: float, m: float, m_err: float) -> tuple[float, float]:
    """(v̄x*, its error) = Q*/M* with the relative errors of Q* and M* added in quadrature (independent); NaN
    where M* <= 0 (no load: no velocity), the error NaN where Q* = 0 (no relative error)."""
    vx = q / m if m > 0 else float("nan")
    err = abs(vx) * math.hypot(q_err / q, m_err / m) if m > 0 and q != 0 else float("nan")
    return vx, err


def top_wall_summary(height: float, hits: int, z_max_reached: float, top_wall_bound: float) -> dict:
    """Did grains reach the reflective top? ``z_max_reached``: the highest grain top at the time-series
    samples [d] (near a hop's apex z moves g~ dt_s^2/8 between samples), or domain.height once a grain was
    reflected; ``n_top_wall_contacts``: reflections (integrators.kick_drift); ``clean``: false when the top was
    touched (the paper's top is never reached), with the reason in ``clean_reason``."""
    height = float(height)
    hits = int(hits)
    z_max = height if hits else min(z_max_reached, height)
    reason = None
    if hits:
        reason = (f"grains touched the reflective top wall {hits} times (domain.height = {height:g} d, ballistic "
                  f"bound {top_wall_bound:.0f} d): raise domain.height or omit it for the automatic "
                  f"height")
    return {"domain_height": height, "z_max_reached": z_max, "n_top_wall_contacts": hits,
            "clean": hits == 0, "clean_reason": reason}


def bed_surface_from_profiles(out: dict, rows: dict | None, t_from: float) -> None:
    """Replace the provisional M* of ``out`` by the paper's: M* = ∫_{z_r}^top φ dz with z_r the maximum of
    P_zz d<v_x>/dz (bed_surface.py) of the on-the-fly profile ``rows`` (box_profiles.py) averaged over the rows
    from ``t_from``; M*(t) per row gives the block error. Keeps ``M_star_provisional``. No-op without rows."""
    if rows is None:
        return
    surface = bed_surface_from_rows(rows, t_from)  # the rule `demcouple analyze` applies to the same rows
    if surface is None:
        return
    z_r = surface.z_r
    out["M_star_provisional"], out["M_star_provisional_err"] = out["M_star"], out["M_star_err"]
    out["M_star"], out["M_star_err"] = surface.M_star, surface.M_star_err
    out["z_r"] = z_r
    # z_r's own statistical error, and M*'s with it (the block error above holds z_r fixed): bed_surface.py
    out["z_r_err"], out["M_star_err_zr"] = z_r_jackknife(rows, t_from)
    # the sample-adaptive rule beside the main one (issue 14 item 2): kept with the run, since archives keep
    # summaries and not run.h5 (docs/results/paper/README.md, "z_r on the paper's slab")
    adaptive = bed_surface_from_rows(rows, t_from, min_samples=ZR_MIN_SAMPLES)
    out["z_r_adaptive"], out["M_star_adaptive"] = (adaptive.z_r, adaptive.M_star) if adaptive else \
        (float("nan"), float("nan"))
    out["bed_surface_criterion"] = ("z_r = height of the maximum of P_zz d<v_x>/dz (paper, supplement) of the "
                                    f"on-the-fly profiles over t >= {t_from:.4g}; M* = integral of phi above "
                                    "z_r; M_star_provisional: grains above the provisional z_bed (time series)")


def run_summary(scene, series: dict, rows: dict | None, steady: SteadyStateTracker, facts: dict,
                top_wall: dict, stop_reason: str | None = None) -> tuple[dict, dict[str, str]]:
    """(summary, null reasons) of a run: ``series`` the time series (name -> samples), ``rows`` the on-the-fly
    profile rows (``ROW_FIELDS``, or None), ``steady`` the run's tracker (already updated), ``facts`` the run's
    own numbers (``t_end``, ``steps``, ``dt``, ``n_particles``, ``n_mobile``, ``wall_seconds``, ``dem_seconds``,
    ``fluid_seconds``, ``coupling_seconds``, ``code_version``), ``top_wall`` from ``top_wall_summary``.

    The reasons name why a number is not determined, for the keys whose value is not finite (summary.json
    writes those null, io/summary.py)."""
    ph = scene.physics
    t_end = facts["t_end"]
    t = np.asarray(series["t"])
    is_steady = steady.t_steady is not None
    t_from = steady.t_steady if is_steady else (t[-1] / 2 if t.size else 0.0)
    sel = t >= t_from
    out = {"s": ph.s, "Ga": ph.Ga, "Theta": ph.Theta,
           "slope_deg": ph.slope_deg, "steady": bool(is_steady),
           "t_steady": float(steady.t_steady) if is_steady else None, "steady_from": float(t_from),
           "steady_final_check": steady.check_passed,
           "t_end": float(t_end), "steps": int(facts["steps"]), "dt": facts["dt"],
           "n_particles": int(facts["n_particles"]), "n_mobile": int(facts["n_mobile"]),
           "fluid_backend": scene.fluid.backend, "stop_reason": stop_reason,
           "bed_surface_criterion": "provisional: z_bed = highest fluid-cell top with phi >= 0.5 max(phi); "
                                    "M counts mobile grains whose centre is above z_bed",
           "z_r": float("nan"), "z_r_err": float("nan"), "M_star_err_zr": float("nan"),
           "z_r_adaptive": float("nan"), "M_star_adaptive": float("nan"),
           "wall_seconds": facts["wall_seconds"], "dem_seconds": facts["dem_seconds"],
           "fluid_seconds": facts["fluid_seconds"], "coupling_seconds": facts["coupling_seconds"],
           "code_version": facts["code_version"],
           **top_wall,
           "units": dict(SUMMARY_UNITS)}
    reasons: dict[str, str] = {}  # why a number is not determined (summary.json: null + null_reasons)
    if steady.check_passed is None:
        reasons["steady_final_check"] = ("fewer than 64 time-series samples: the steady-state detector has "
                                         "not looked at this run (run longer)")
    if not is_steady:
        reasons["t_steady"] = (f"not steady by t = {t_end:.4g}: the averages are over t >= steady_from "
                               "(the last half of the run)")
    for key, name in (("Q_star", "Q_star"), ("M_star", "M_star"), ("D_c_star", "D_c_star"),
                      ("D_d_star", "D_d_star")):
        x = np.asarray(series[name])[sel]
        ba = mean_with_error(x)  # steady_averages.py: the one estimator of the summary and postprocess
        n = int(np.count_nonzero(np.isfinite(x)))
        out[key], out[key + "_err"] = float(ba.mean), float(ba.std_error)
        # item 23: whether the blocking found a plateau, and the window's effective number of samples
        out[key + "_err_converged"] = bool(ba.converged)
        out[key + "_n_effective"] = float(n / ba.correlation_time) if n >= 2 else float("nan")
        if n >= 2 and not ba.converged and key in ("Q_star", "M_star"):
            log.warning("%s: the blocked error over t >= %.4g found no plateau (window too short to tell, "
                        "~%.0f independent samples): %s_err = %.2g is likely low (run longer)", name, t_from,
                        out[key + "_n_effective"], key, out[key + "_err"])
        if n == 1:
            reasons[key + "_err"] = f"one sample of {name} at t >= {t_from:.4g}: no error estimate (run longer)"
        elif n == 0:
            reasons[key] = reasons[key + "_err"] = (f"no sample of {name} at t >= {t_from:.4g} "
                                                    f"(t_end = {t_end:.4g}): run longer")
        if n < 2:
            reasons[key + "_n_effective"] = reasons[key + "_err"]
    bed_surface_from_profiles(out, rows, t_from)
    if not math.isfinite(out["z_r"]):
        reasons["z_r"] = (f"z_r not determined: the on-the-fly profile rows from t = {t_from:.4g} to "
                          f"{t_end:.4g} are too few, or absent (run.profile_every / run.profile_interval "
                          "= 0), or show no maximum of P_zz d<v_x>/dz; M_star is the provisional "
                          "time-series rule (run longer)")
        reasons["z_r_err"] = reasons["M_star_err_zr"] = "z_r not determined"
    elif not (math.isfinite(out["z_r_err"]) and math.isfinite(out["M_star_err_zr"])):
        reasons["z_r_err"] = reasons["M_star_err_zr"] = (
            "the delete-one-block jackknife of z_r found no z_r in a window with one block of the profile rows "
            "left out, or the window holds too few rows (run longer)")
    if not math.isfinite(out["z_r_adaptive"]):
        reasons["z_r_adaptive"] = reasons["M_star_adaptive"] = (
            "z_r not determined" if not math.isfinite(out["z_r"]) else
            f"the sample-adaptive z_r rule found no fit window holding {ZR_MIN_SAMPLES:.0f} grain samples near the "
            "maximum (too few profile rows or grains: run longer or on a longer slab)")
    # paper Eq. (2): Q* cos(alpha)/2 = D^c* + D^d*, from every-step sums; the formula postprocess uses too
    out["energy_balance_residual"] = energy_balance_residual(out["Q_star"], out["D_c_star"], out["D_d_star"],
                                                             ph.slope_deg)
    if not math.isfinite(out["energy_balance_residual"]):
        reasons["energy_balance_residual"] = (
            "Q* cos(alpha)/2 = 0 (no transport): the relative residual of Eq. (2) is undefined"
            if out["Q_star"] == 0 else "Q_star, D_c_star or D_d_star not determined")
    q, m = out["Q_star"], out["M_star"]
    out["vx_star"], out["vx_star_err"] = transport_velocity(q, out["Q_star_err"], m, out["M_star_err"])
    if not m > 0:
        reasons["vx_star"] = reasons["vx_star_err"] = "M_star = 0 or not determined: vx = Q/M is undefined"
    elif q == 0:
        reasons["vx_star_err"] = "Q_star = 0: no relative error of vx = Q/M"
    return out, {k: v for k, v in reasons.items() if not _finite(out.get(k))}


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)
