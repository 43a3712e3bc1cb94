"""Command-line entry points ``analyze_main`` (``demcouple analyze``) and ``law_main`` (``demcouple law``).

Thin: parse arguments, read, compute, write. Both return an exit status (0 ok, 2 usage error).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from demcouple.constants import KAPPA, STANDARD_GRAVITY

from . import laws
from .profiles import BinningRule
from .reader import read_run
from .transport import analyze_run_split, dissipation_split, with_split

__all__ = ["analyze_main", "law_main"]


def _analyze_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="demcouple analyze",
                                description="Profiles, transport numbers and (>= 3 runs) the scaling fit.")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--start", type=float, nargs="+", default=None,
                   help="first time to analyse [sqrt(d/g~)]: one value for all runs or one per run, in the order "
                        "of RUN_DIR (default: summary.json steady_from, else 0)")
    p.add_argument("--start-rule", choices=("given", "max"), default="given",
                   help="given: start at --start; max: at max(--start, summary.json steady_from)")
    p.add_argument("--stride", type=int, default=1, help="use every n-th snapshot")
    p.add_argument("--bins", choices=("merge", "geometric", "uniform"), default="merge",
                   help="box rule in rarefied regions (see BinningRule)")
    p.add_argument("--dz", type=float, default=0.05, help="box height where phi >= --phi-dense [d]")
    p.add_argument("--phi-dense", type=float, default=0.1)
    p.add_argument("--min-count", type=int, default=100, help="merge: particle samples per rarefied box")
    p.add_argument("--growth", type=float, default=1.2, help="geometric: box height ratio")
    p.add_argument("--zc-offset", type=float, default=None,
                   help="z_c - z_r [d] (default: from the collapse across runs, else 0)")
    p.add_argument("--zr-window", type=float, default=0.25,
                   help="half-width of the local line fit for d<v_x>/dz in the z_r rule [d] (0: centred differences)")
    p.add_argument("--min-q-star", type=float, default=1e-4,
                   help="runs with Q* below this are analysed but left out of the scaling fits and figures "
                        "(no transport: z_r and M* are not defined by a moving layer)")
    p.add_argument("--no-figures", action="store_true")
    return p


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


def analyze_main(argv: list[str] | None = None) -> int:
    """``demcouple analyze RUN_DIR... --out DIR``: per-run transport.json + profiles.csv; with >= 3 runs of
    one (s, Ga) also fit.json, figures (PNG + CSV) and report.md."""
    args = _analyze_parser().parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.start is not None and len(args.start) not in (1, len(args.runs)):
        print(f"demcouple analyze: --start takes 1 or {len(args.runs)} values, got {len(args.start)}",
              file=sys.stderr)
        return 2
    rule = BinningRule(mode=args.bins, dz=args.dz, phi_dense=args.phi_dense, min_count=args.min_count,
                       growth=args.growth)
    results, profiles, splits, names = [], [], [], []
    for k, rd in enumerate(args.runs):
        try:
            run = read_run(rd)
        except (FileNotFoundError, KeyError, ValueError) as e:
            print(f"demcouple analyze: {rd}: {e}", file=sys.stderr)
            return 2
        t0 = None if args.start is None else args.start[k if len(args.start) > 1 else 0]
        if t0 is not None and args.start_rule == "max":
            sf = run.summary.get("steady_from") if run.summary.get("steady", True) else None
            t0 = max(t0, float(sf)) if sf is not None else t0
        start = None if t0 is None else int(np.searchsorted(run.snapshot_t, t0))
        prof, res, split = analyze_run_split(run, start=start, stride=args.stride, rule=rule,
                                             zc_offset=args.zc_offset or 0.0, zr_window=args.zr_window)
        name = Path(rd).resolve().name
        if name in names:
            name = f"{k:03d}_{name}"
        names.append(name)
        d = out / name
        d.mkdir(parents=True, exist_ok=True)
        (d / "transport.json").write_text(json.dumps(res.to_dict(), indent=2))
        _write_profiles_csv(prof, d / "profiles.csv")
        _write_onthefly_csv(run, start, d / "profiles_onthefly.csv")
        _write_split_csv(split, res, d / "dissipation_split.csv")
        results.append(res)
        profiles.append(prof)
        splits.append(split)
        print(f"{name}: Q*={res.Q_star:.4g} M*={res.M_star:.4g} vx*={res.vx_star:.4g} z_r={res.z_r:.3f} "
              f"balance residual={res.balance_residual:.3g} split from {res.dissipation_split_source}")
    keep = [k for k, r in enumerate(results) if r.Q_star >= args.min_q_star]
    left_out = [(names[k], results[k]) for k in range(len(results)) if k not in keep]
    for name, r in left_out:
        print(f"{name}: Q* = {r.Q_star:.3g} < --min-q-star {args.min_q_star:g}: left out of the fits")
    results, profiles, splits, names = ([x[k] for k in keep] for x in (results, profiles, splits, names))
    if len(results) < 3:
        return 0
    from .scaling import fit_scaling, write_fit_json

    try:
        fit = fit_scaling(results, splits)
    except ValueError as e:
        print(f"demcouple analyze: no scaling fit: {e}", file=sys.stderr)
        return 0
    if args.zc_offset is None:  # recompute the per-run z_c numbers with the collapse offset
        new = []
        for r, sp, name in zip(results, splits, names):
            g = next((g for g in fit.groups if math.isclose(g.s, r.s) and math.isclose(g.Ga, r.Ga)), None)
            if g is None or not math.isfinite(g.zc_offset):
                new.append(r)
                continue
            r = with_split(r, sp, r.z_r + g.zc_offset)
            (out / name / "transport.json").write_text(json.dumps(r.to_dict(), indent=2))
            _write_split_csv(sp, r, out / name / "dissipation_split.csv")
            new.append(r)
        results = new
    write_fit_json(fit, out / "fit.json")
    figures = []
    if not args.no_figures:
        from .plots import all_figures
        figures = all_figures(results, splits, fit, out)
    from .report import write_report
    write_report(fit, results, out, figures, left_out=left_out, min_q_star=args.min_q_star)
    print(f"fit: c_M={fit.c_M.value:.3g} mu_b={fit.mu_b.value:.3g} Theta_t={fit.Theta_t.value:.4g} "
          f"vx_t={fit.vx_t.value:.3g} -> {out / 'fit.json'}")
    return 0


def _law_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="demcouple law", description=(
        "Planetary calculator: Q(u*) [kg/m/s] by Pähtz & Durán 2020 Eq. (4) with the slope correction Eq. (5), "
        "beside the classic laws. SI inputs."))
    p.add_argument("--d", type=float, required=True, help="grain diameter [m]")
    p.add_argument("--rho-p", type=float, required=True, help="grain density [kg/m^3]")
    p.add_argument("--rho-f", type=float, required=True, help="fluid density [kg/m^3]")
    p.add_argument("--nu", type=float, required=True, help="kinematic viscosity [m^2/s]")
    p.add_argument("--g", type=float, default=STANDARD_GRAVITY, help="gravity [m/s^2] (default Earth)")
    p.add_argument("--ustar", type=float, nargs=3, metavar=("MIN", "MAX", "N"), required=True,
                   help="shear velocity range [m/s] and number of values")
    thr = p.add_mutually_exclusive_group(required=True)
    thr.add_argument("--theta-t", type=float, help="threshold Shields number Theta_t")
    thr.add_argument("--ustar-t", type=float, help="threshold shear velocity [m/s]")
    thr.add_argument("--fit", type=Path, help="fit.json of an analysis (Theta_t, and mu_b, c_M with --use-fit-constants)")
    p.add_argument("--use-fit-constants", action="store_true", help="take mu_b and c_M from --fit as well")
    p.add_argument("--slope-deg", type=float, default=0.0, help="bed slope alpha [deg], downhill positive")
    p.add_argument("--mu-b", type=float, default=laws.PAPER_MU_B)
    p.add_argument("--c-m", type=float, default=laws.PAPER_C_M)
    p.add_argument("--kappa", type=float, default=KAPPA)
    p.add_argument("--plot", type=Path, help="write Q(u*) to this PNG (and its CSV beside it)")
    return p


def law_main(argv: list[str] | None = None) -> int:
    """``demcouple law``: print a table of Q(u*) by Eq. (4) (slope-corrected) and the classic laws."""
    a = _law_parser().parse_args(argv)
    if a.rho_p <= a.rho_f or min(a.d, a.nu, a.g) <= 0 or a.ustar[2] < 1:
        print("demcouple law: need rho_p > rho_f, d, nu, g > 0 and N >= 1", file=sys.stderr)
        return 2
    s = a.rho_p / a.rho_f
    ga = laws.galileo_number(a.d, a.rho_p, a.rho_f, a.nu, a.g)
    mu_b, c_m = a.mu_b, a.c_m
    if a.fit is not None:
        fj = json.loads(a.fit.read_text())
        theta_t = float(fj["Theta_t"]["value"])
        if a.use_fit_constants:
            mu_b, c_m = float(fj["mu_b"]["value"]), float(fj["c_M"]["value"])
    elif a.ustar_t is not None:
        theta_t = float(laws.shields_from_ustar(a.ustar_t, a.rho_p, a.rho_f, a.g, a.d))
    else:
        theta_t = a.theta_t
    u = np.linspace(a.ustar[0], a.ustar[1], int(a.ustar[2]))
    theta = laws.shields_from_ustar(u, a.rho_p, a.rho_f, a.g, a.d)
    ut = float(laws.ustar_from_shields(theta_t, a.rho_p, a.rho_f, a.g, a.d))
    to_mass = lambda q: laws.mass_from_Qstar(q, a.rho_p, a.rho_f, a.g, a.d)  # noqa: E731
    cols = {
        "Eq4": to_mass(laws.paper_rate_slope(theta, theta_t, a.slope_deg, s, a.kappa, mu_b, c_m)),
        "MPM": to_mass(laws.meyer_peter_mueller(theta)), "WongParker": to_mass(laws.wong_parker(theta)),
        "FLvB": to_mass(laws.fernandez_luque_van_beek(theta, theta_t)),
        "Bagnold": laws.bagnold(u, a.rho_f, a.g, a.d), "Kawamura": laws.kawamura(u, ut, a.rho_f, a.g),
        "Lettau": laws.lettau_lettau(u, ut, a.rho_f, a.g, a.d), "DuranKok": laws.duran_kok(u, ut, a.rho_f, a.g),
    }
    print(f"# s = {s:.4g}, Ga = {ga:.4g}, s^(1/2) Ga = {math.sqrt(s) * ga:.4g}, s^(1/4) Ga = {s ** 0.25 * ga:.4g}, "
          f"Theta_t = {theta_t:.4g} (u*t = {ut:.4g} m/s), slope {a.slope_deg:g} deg, mu_b = {mu_b:g}, "
          f"c_M = {c_m:g}, kappa = {a.kappa:g}")
    if (s < 10 and math.sqrt(s) * ga < 80) or (s >= 10 and math.sqrt(s) * ga < 200) or s ** 0.25 * ga < 40:
        print("# warning: outside the stated validity of Eq. (4) (s^(1/2) Ga >~ 80 fluvial / 200 aeolian, "
              "s^(1/4) Ga >~ 40)")
    print("# Q [kg/m/s]; MPM, Wong-Parker, FLvB are fluvial laws, Bagnold..Duran-Kok aeolian")
    head = ["u*[m/s]", "Theta", *cols]
    print("  ".join(f"{h:>11s}" for h in head))
    for k in range(u.size):
        print("  ".join(f"{v:11.4e}" for v in [u[k], theta[k], *(c[k] for c in cols.values())]))
    if a.plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 4))
        for k, (name, q) in enumerate(cols.items()):
            ax.plot(u, q, "-" if k == 0 else "--", lw=2 if k == 0 else 1, label=name)
        ax.set_xlabel("u* [m/s]")
        ax.set_ylabel("Q [kg/m/s]")
        ax.set_title(f"s={s:.3g}, Ga={ga:.3g}, Θ_t={theta_t:.3g}", fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(a.plot, dpi=120)
        plt.close(fig)
        with open(a.plot.with_suffix(".csv"), "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(head)
            for k in range(u.size):
                w.writerow([u[k], theta[k], *(c[k] for c in cols.values())])
    return 0
