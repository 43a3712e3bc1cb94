"""Command-line entry points ``analyze_main`` (``demcouple analyze``) and ``law_main`` (``demcouple law``).

Thin: parse arguments, call ``postprocess.analyze`` or compute the law table, print. Both return an exit status (0 ok, 2 usage error).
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
from .analysis import DEFAULTS, AnalysisInputError, analyze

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


def analyze_main(argv: list[str] | None = None) -> int:
    """``demcouple analyze RUN_DIR... --out DIR``: ``postprocess.analyze`` (per-run transport.json + profiles.csv;
    with >= 3 runs of one (s, Ga) also fit.json, figures (PNG + CSV) and report.md)."""
    args = _analyze_parser().parse_args(argv)
    options = {key: getattr(args, key) for key in DEFAULTS if key != "figures"}
    try:
        written = analyze(args.runs, args.out, echo=print, figures=not args.no_figures, **options)
    except AnalysisInputError as e:
        print(f"demcouple analyze: {e}", file=sys.stderr)
        return 2
    if written["fit_error"] is not None:
        print(f"demcouple analyze: no scaling fit: {written['fit_error']}", file=sys.stderr)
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
