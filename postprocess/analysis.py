"""``analyze(run_dirs, out_dir, **options)``: what ``demcouple analyze`` writes, callable from Python.

Per run (a subfolder named after the run folder): ``transport.json``, ``profiles.csv``, ``profiles_onthefly.csv``
(when run.h5 has on-the-fly profiles in the window), ``dissipation_split.csv``; with >= 3 runs that carry
transport: ``fit.json``, the figures (PNG + CSV) and ``report.md``. Reads run folders only.
"""
from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .profiles import BinningRule
from .reader import read_run
from .transport import analyze_run_split, dissipation_split, with_split

__all__ = ["analyze", "AnalysisInputError", "DEFAULTS"]

# the options of analyze and their defaults (the `demcouple analyze` flags of the same names)
DEFAULTS = {"start": None, "start_rule": "given", "stride": 1, "bins": "merge", "dz": 0.05, "phi_dense": 0.1,
            "min_count": 100, "growth": 1.2, "zc_offset": None, "zr_window": 0.25, "min_q_star": 1e-4,
            "figures": True}


class AnalysisInputError(ValueError):
    """A run folder that cannot be read (``run_dir``), or options that do not fit the runs."""

    def __init__(self, message: str, run_dir=None):
        super().__init__(message)
        self.run_dir = run_dir


def analyze(run_dirs: Sequence, out_dir, *, echo: Callable[[str], None] | None = None, **options) -> dict:
    """Analyse ``run_dirs`` into ``out_dir`` (created); returns what was written.

    ``options`` (defaults in ``DEFAULTS``, meanings as the ``demcouple analyze`` flags): ``start`` (None, one
    time or one per run: first time analysed; default summary.json steady_from, else 0), ``start_rule``
    ("given" or "max": max(start, steady_from)), ``stride``, ``bins``, ``dz``, ``phi_dense``, ``min_count``,
    ``growth`` (the BinningRule), ``zc_offset`` (None: from the collapse across runs), ``zr_window``,
    ``min_q_star`` (runs below are left out of the fits), ``figures``. ``echo``: called with one line per run
    and for the fit (the CLI prints them). Raises ``AnalysisInputError`` for a run folder that cannot be read
    or a ``start`` list of the wrong length.

    Returns ``{"out": Path, "runs": {name: {"run_dir", "dir", "result" (the TransportResult, NaN where
    transport.json has null), "transport" (transport.json's dict), "files"}},
    "left_out": [names below min_q_star], "fit": path of fit.json or None, "fit_error": why there is no fit
    (None when there is one or fewer than 3 runs), "figures": [paths], "report": path of report.md or None}``.
    """
    unknown = set(options) - set(DEFAULTS)
    if unknown:
        raise TypeError(f"analyze: unknown option(s) {', '.join(sorted(unknown))}; valid: {', '.join(DEFAULTS)}")
    o = {**DEFAULTS, **options}
    say = echo if echo is not None else (lambda line: None)
    run_dirs = [run_dirs] if isinstance(run_dirs, (str, Path)) else list(run_dirs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    starts = o["start"]
    if starts is not None and not isinstance(starts, (list, tuple)):
        starts = [starts]
    if starts is not None and len(starts) not in (1, len(run_dirs)):
        raise AnalysisInputError(f"--start takes 1 or {len(run_dirs)} values, got {len(starts)}")
    rule = BinningRule(mode=o["bins"], dz=o["dz"], phi_dense=o["phi_dense"], min_count=o["min_count"],
                       growth=o["growth"])
    written = {"out": out, "runs": {}, "left_out": [], "fit": None, "fit_error": None, "figures": [],
               "report": None}
    results, profiles, splits, names = [], [], [], []
    for k, rd in enumerate(run_dirs):
        try:
            run = read_run(rd)
        except (FileNotFoundError, KeyError, ValueError) as e:
            raise AnalysisInputError(f"{rd}: {e}", run_dir=rd) from e
        t0 = None if starts is None else starts[k if len(starts) > 1 else 0]
        if t0 is not None and o["start_rule"] == "max":
            sf = run.summary.get("steady_from") if run.summary.get("steady", True) else None
            t0 = max(t0, float(sf)) if sf is not None else t0
        start = None if t0 is None else int(np.searchsorted(run.snapshot_t, t0))
        prof, res, split = analyze_run_split(run, start=start, stride=o["stride"], rule=rule,
                                             zc_offset=o["zc_offset"] or 0.0, zr_window=o["zr_window"])
        name = Path(rd).resolve().name
        if name in names:
            name = f"{k:03d}_{name}"
        names.append(name)
        d = out / name
        d.mkdir(parents=True, exist_ok=True)
        (d / "transport.json").write_text(json.dumps(res.to_dict(), indent=2))
        _write_profiles_csv(prof, d / "profiles.csv")
        files = [d / "transport.json", d / "profiles.csv"]
        if _write_onthefly_csv(run, start, d / "profiles_onthefly.csv"):
            files.append(d / "profiles_onthefly.csv")
        _write_split_csv(split, res, d / "dissipation_split.csv")
        files.append(d / "dissipation_split.csv")
        written["runs"][name] = {"run_dir": Path(rd), "dir": d, "result": res, "transport": res.to_dict(),
                                 "files": files}
        results.append(res)
        profiles.append(prof)
        splits.append(split)
        say(f"{name}: Q*={res.Q_star:.4g} M*={res.M_star:.4g} vx*={res.vx_star:.4g} z_r={res.z_r:.3f} "
            f"balance residual={res.balance_residual:.3g} split from {res.dissipation_split_source}")
    keep = [k for k, r in enumerate(results) if r.Q_star >= o["min_q_star"]]
    left_out = [(names[k], results[k]) for k in range(len(results)) if k not in keep]
    for name, r in left_out:
        say(f"{name}: Q* = {r.Q_star:.3g} < --min-q-star {o['min_q_star']:g}: left out of the fits")
    written["left_out"] = [name for name, _ in left_out]
    results, profiles, splits, names = ([x[k] for k in keep] for x in (results, profiles, splits, names))
    if len(results) < 3:
        return written
    from .scaling import fit_scaling, write_fit_json

    try:
        fit = fit_scaling(results, splits)
    except ValueError as e:
        written["fit_error"] = str(e)
        return written
    if o["zc_offset"] is None:  # recompute the per-run z_c numbers with the collapse offset
        new = []
        for r, sp, name in zip(results, splits, names):
            g = next((g for g in fit.groups if math.isclose(g.s, r.s) and math.isclose(g.Ga, r.Ga)), None)
            if g is None or not math.isfinite(g.zc_offset):
                new.append(r)
                continue
            r = with_split(r, sp, r.z_r + g.zc_offset)
            (out / name / "transport.json").write_text(json.dumps(r.to_dict(), indent=2))
            _write_split_csv(sp, r, out / name / "dissipation_split.csv")
            written["runs"][name].update(result=r, transport=r.to_dict())
            new.append(r)
        results = new
    write_fit_json(fit, out / "fit.json")
    written["fit"] = out / "fit.json"
    figures = []
    if o["figures"]:
        from .plots import all_figures
        figures = all_figures(results, splits, fit, out)
    written["figures"] = list(figures)
    from .report import write_report
    written["report"] = write_report(fit, results, out, figures, left_out=left_out, min_q_star=o["min_q_star"])
    say(f"fit: c_M={fit.c_M.value:.3g} mu_b={fit.mu_b.value:.3g} Theta_t={fit.Theta_t.value:.4g} "
        f"vx_t={fit.vx_t.value:.3g} -> {out / 'fit.json'}")
    return written


def _write_profiles_csv(prof, path: Path) -> None:
    names, table = prof.table()
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for row in table:
            w.writerow([f"{v:.8g}" for v in row])


def _write_onthefly_csv(run, start, path: Path) -> bool:
    """``profiles_onthefly.csv``: the window mean of run.h5 ``/profiles_onthefly`` (False when there is none)."""
    from .onthefly import onthefly_profiles, select_rows
    from .transport import analysis_window

    rows = run.onthefly_rows()
    if rows is None:
        return False
    t0, t1 = analysis_window(run, run.steady_start() if start is None else start)
    if not select_rows(rows, t0, t1).size:
        return False
    f = onthefly_profiles(rows, t0, t1)
    cols = {"z": f.z, "dz": f.dz, "phi": f.phi, "phi_slice": f.phi_slice, "vx": f.vel[:, 0], "vz": f.vel[:, 2],
            "P_zz": f.P[:, 2, 2], "P_zx": f.P[:, 2, 0], "P_xx": f.P[:, 0, 0], "Pkin_zz": f.P_kin[:, 2, 2],
            "Pkin_zx": f.P_kin[:, 2, 0], "Pcon_zz": f.P_con[:, 2, 2], "Pcon_zx": f.P_con[:, 2, 0],
            "load_z": f.load[:, 2], "load_x": f.load[:, 0], "load_am_x": f.load_am[:, 0], "f_x": f.f[:, 0],
            "f_z": f.f[:, 2], "contact_power": f.contact_power, "fluid_power": f.fluid_power, "count": f.count}
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(cols))
        for row in np.column_stack(list(cols.values())):
            w.writerow([f"{v:.8g}" for v in row])
    return True


def _write_split_csv(split, res, path: Path) -> None:
    """``dissipation_split.csv``: D^c-up*(z), D^c-down*(z) at the box edges of the profile that carries the split
    (``res.dissipation_split_source``), starred, with the per-edge rescalings of Fig. 2."""
    e, up, down = dissipation_split(split)
    rs, m = math.sqrt(res.s), res.M_star
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["z", "z_minus_zc", "Dc_up_star", "Dc_down_star", "Dc_up_over_M2", "Dc_down_over_M", "source"])
        for z, u, d in zip(e, up / rs, down / rs):
            w.writerow([f"{z:.8g}", f"{z - res.z_c:.8g}", f"{u:.8g}", f"{d:.8g}", f"{u / m ** 2:.8g}" if m > 0 else "",
                        f"{d / m:.8g}" if m > 0 else "", res.dissipation_split_source])
