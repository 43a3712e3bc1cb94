"""Figures of the analysis (counterparts of Pähtz & Durán 2020 Figs. 1, 2, 3b, 4, S1, S2); PNG + CSV each.

Owns all plotting (matplotlib, Agg backend). Every ``fig_*`` writes ``<name>.png`` and ``<name>.csv`` (the
plotted data) into ``out_dir`` and returns the PNG path. Inputs are ``TransportResult``-like objects,
``Profiles`` and a ``ScalingFit``; nothing here reads run files.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from demcouple.constants import KAPPA  # noqa: E402

from . import laws, measurements  # noqa: E402
from .transport import dissipation_split, transport_layer_thickness  # noqa: E402

__all__ = ["load_creyssels", "tidy_log_labels", "fig1", "fig2", "fig2_lines", "fig2_labels", "fig3b", "fig4", "fig_s1", "fig_s2",
           "all_figures"]

# measurement data ship inside the package (pyproject package-data); each file's header names source and citation
CREYSSELS_CSV = measurements.data_file("creyssels2009")
CREYSSELS = measurements.CREYSSELS_SI  # d [m], rho_p, rho_f [kg/m^3]: one record of the experiment's material


def _write_csv(path: Path, header: Sequence[str], rows) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{v:.10g}" if isinstance(v, (float, np.floating)) else v for v in r])


LOG_LABEL_SUBS_SHORT = (1.0, 2.0, 5.0)  # labels of a log axis shorter than LOG_SHORT_DECADES: 1, 2, 5 x 10^k
LOG_SHORT_DECADES = 2.0


def tidy_log_labels(fig) -> None:
    """Log axes of ``fig`` labelled at 1, 2, 5 × 10^k where they span under ``LOG_SHORT_DECADES`` decades, at the
    decades otherwise, and never on the minor ticks: on a short axis matplotlib labels the minor ticks and the
    labels overlap. Limits are left as drawn (call after the data)."""
    from matplotlib import ticker

    for ax in fig.axes:
        for axis, get_lim, set_lim in ((ax.xaxis, ax.get_xlim, ax.set_xlim), (ax.yaxis, ax.get_ylim, ax.set_ylim)):
            lim = get_lim()
            lo, hi = sorted(lim)
            if axis.get_scale() != "log" or not lo > 0:
                continue
            short = math.log10(hi / lo) < LOG_SHORT_DECADES
            axis.set_major_locator(ticker.LogLocator(subs=LOG_LABEL_SUBS_SHORT if short else (1.0,)))
            # minor_thresholds inf: label every located tick (the default thins them by the axis' span)
            axis.set_major_formatter(ticker.LogFormatterSciNotation(labelOnlyBase=not short,
                                                                    minor_thresholds=(math.inf, math.inf)))
            axis.set_minor_formatter(ticker.NullFormatter())
            set_lim(*lim)  # a new locator must not move the limits drawn


def _save(fig, out_dir: Path, name: str) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    png = out_dir / f"{name}.png"
    tidy_log_labels(fig)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return png


def _group_of(r, fit):
    for g in fit.groups:
        if math.isclose(g.s, r.s, rel_tol=1e-9) and math.isclose(g.Ga, r.Ga, rel_tol=1e-9):
            return g
    return None


def load_creyssels(path=CREYSSELS_CSV) -> dict[str, np.ndarray]:
    """Creyssels et al. 2009 wind-tunnel data (PyDune digitisation): columns of the CSV as arrays.

    ``path``: a file path or an ``importlib.resources`` file (default: the copy shipped in ``postprocess/data``).
    """
    rows = measurements.read_rows(path)  # the one reader of the shipped data (postprocess/measurements.py)
    return {h: np.array([float(r[h]) for r in rows]) for h in rows[0]}


def creyssels_theta_t(data: dict[str, np.ndarray]) -> float:
    """Theta_t that fits Eq. (4) (kappa, mu_b, c_M of the paper) to the Creyssels data (least squares in Q*)."""
    from scipy.optimize import minimize_scalar

    th, q = data["Shields"], data["Q_star"]
    res = minimize_scalar(lambda t: np.sum((laws.paper_rate(th, t) - q) ** 2), bounds=(1e-4, th.min() * 0.999),
                          method="bounded")
    return float(res.x)


def fig1(results, fit, out_dir: Path) -> Path:
    """Q*/vx*_t versus M* with Eq. (1) (fitted c_M and the paper's 1.7)."""
    fig, ax = plt.subplots(figsize=(5, 4))
    rows = []
    for g in fit.groups:
        rr = [r for r in results if _group_of(r, fit) is g]
        m = np.array([r.M_star for r in rr])
        y = np.array([r.Q_star for r in rr]) / g.vx_t_eq1.value
        ax.plot(m, y, "o", label=f"s={g.s:g}, Ga={g.Ga:g}")
        rows += [(g.s, g.Ga, r.Theta, a, b) for r, a, b in zip(rr, m, y)]
    mmax = max([r.M_star for r in results] + [1e-3]) * 1.1
    mm = np.linspace(0, mmax, 100)
    ax.plot(mm, mm * (1 + fit.c_M.value * mm), "k-", label=f"Eq. (1), c_M={fit.c_M.value:.2f} (fit)")
    ax.plot(mm, mm * (1 + laws.PAPER_C_M * mm), "k--", label="Eq. (1), c_M=1.7 (paper)")
    ax.set_xlabel("M*")
    ax.set_ylabel("Q* / vx*_t")
    ax.legend(fontsize=7)
    _write_csv(out_dir / "fig1.csv", ["s", "Ga", "Theta", "M_star", "Q_star_over_vx_t"], rows)
    return _save(fig, out_dir, "fig1")


FIG2_BELOW_HC, FIG2_ABOVE_HC, FIG2_HALF_D = 1.0, 8.0, 3.0  # plotted ranges of Fig. 2: (z - z_c)/h_c, |z - z_c|/d


def fig2_lines(a_up, a_down, zeta_over_hc, z_minus_zc, up_over_M2, down_over_M, label: str, ls: str = "-"):
    """One run's two Fig. 2 lines (the plotting core of ``fig2`` and ``paper_report.fig2``): D^c-up*/M*^2
    against (z - z_c)/h_c on the paper's range [-FIG2_BELOW_HC, FIG2_ABOVE_HC] and D^c-down*/M* against z - z_c
    within +-FIG2_HALF_D d. Arrays at the box edges; NaN h_c draws no upper line."""
    zeta, zmz = np.asarray(zeta_over_hc, float), np.asarray(z_minus_zc, float)
    up, down = np.asarray(up_over_M2, float), np.asarray(down_over_M, float)
    s1 = (zeta >= -FIG2_BELOW_HC) & (zeta <= FIG2_ABOVE_HC)
    s2 = np.abs(zmz) <= FIG2_HALF_D
    a_up.plot(up[s1], zeta[s1], ls, label=label)
    a_down.plot(down[s2], zmz[s2], ls, label=label)


def fig2_labels(a_up, a_down) -> None:
    """Axis labels and the z = z_c line of Fig. 2's two panels."""
    a_up.set_xlabel("D^c↑* / M*²")
    a_up.set_ylabel("(z - z_c) / h_c")
    a_down.set_xlabel("D^c↓* / M*")
    a_down.set_ylabel("(z - z_c) / d")
    for a in (a_up, a_down):
        a.axhline(0, color="0.7", lw=0.8)


def fig2(results, profiles, fit, out_dir: Path) -> Path:
    """D^c-up*/M*^2 versus (z - z_c)/h_c and D^c-down*/M* versus z - z_c, per run (z_c from the collapse);
    one row of panels per (s, Ga), as the paper's (a) fluvial and (b) aeolian rows.

    ``profiles``: per run the profile that carries the split (``transport.analyze_run_split``: the on-the-fly
    profiles where run.h5 has them, else the snapshot profiles; ``r.dissipation_split_source`` names it and the
    CSV's ``source`` column repeats it; snapshot lines are dashed).
    """
    keys = []
    for r in results:
        k = (r.s, r.Ga)
        if not any(math.isclose(k[0], a, rel_tol=1e-9) and math.isclose(k[1], b, rel_tol=1e-9) for a, b in keys):
            keys.append(k)
    fig, axes = plt.subplots(len(keys), 2, figsize=(8, 4 * len(keys)), squeeze=False)
    rows = []
    for row, key in enumerate(keys):
        a1, a2 = axes[row]
        for r, p in zip(results, profiles):
            if not (math.isclose(r.s, key[0], rel_tol=1e-9) and math.isclose(r.Ga, key[1], rel_tol=1e-9)):
                continue
            g = _group_of(r, fit)
            off = g.zc_offset if g is not None and math.isfinite(g.zc_offset) else 0.0
            z_c = r.z_r + off
            e, d_up, d_down = dissipation_split(p)
            rs = math.sqrt(r.s)
            h_c = transport_layer_thickness(p, z_c)
            up, down = d_up / rs / r.M_star ** 2, d_down / rs / r.M_star
            sel = (e > z_c - 5) & (e < z_c + 20 * max(h_c, 0.1))  # written to the CSV
            src = getattr(r, "dissipation_split_source", "snapshots")
            ls = "--" if src == "snapshots" else "-"
            lab = f"Θ={r.Theta:g}" + (" (snapshots)" if src == "snapshots" else "")
            fig2_lines(a1, a2, (e - z_c) / h_c, e - z_c, up, down, lab, ls)
            rows += [(r.s, r.Ga, r.Theta, z, z - z_c, (z - z_c) / h_c, u, d, src) for z, u, d in
                     zip(e[sel], up[sel], down[sel])]
        fig2_labels(a1, a2)
        for a in (a1, a2):
            a.set_title(f"s={key[0]:g}, Ga={key[1]:g}", fontsize=9)
        a1.legend(fontsize=6)
    _write_csv(out_dir / "fig2.csv", ["s", "Ga", "Theta", "z", "z_minus_zc", "zeta_over_hc", "Dc_up_over_M2",
                                      "Dc_down_over_M", "source"], rows)
    return _save(fig, out_dir, "fig2")


def fig3b(out_dir: Path, theta_t: float | None = None) -> Path:
    """Eq. (4) against Creyssels et al. 2009 (Q* vs Theta), with the aeolian classic laws converted to Q*.

    Theta_t: given, or fitted to these data (one parameter, paper kappa, mu_b, c_M); the classic laws use
    u*t from the same Theta_t and g = 9.81 m/s^2 (STANDARD_GRAVITY).
    """
    from demcouple.constants import STANDARD_GRAVITY as G

    dat = load_creyssels()
    tt = creyssels_theta_t(dat) if theta_t is None else theta_t
    d, rp, rf = CREYSSELS["d"], CREYSSELS["rho_p"], CREYSSELS["rho_f"]
    th = np.linspace(0.5 * dat["Shields"].min(), 1.1 * dat["Shields"].max(), 200)
    u = laws.ustar_from_shields(th, rp, rf, G, d)
    ut = float(laws.ustar_from_shields(tt, rp, rf, G, d))
    to_star = lambda Q: laws.Qstar_from_mass(Q, rp, rf, G, d)  # noqa: E731
    curves = {"Eq. (4)": laws.paper_rate(th, tt), "Bagnold 1941": to_star(laws.bagnold(u, rf, G, d)),
              "Kawamura 1951": to_star(laws.kawamura(u, ut, rf, G)),
              "Lettau & Lettau 1978": to_star(laws.lettau_lettau(u, ut, rf, G, d)),
              "Durán 2011 / Kok 2012": to_star(laws.duran_kok(u, ut, rf, G))}
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.errorbar(dat["Shields"], dat["Q_star"],
                xerr=[dat["Shields"] - dat["Shields_lo"], dat["Shields_hi"] - dat["Shields"]],
                yerr=[dat["Q_star"] - dat["Q_star_lo"], dat["Q_star_hi"] - dat["Q_star"]], fmt="ko",
                label="Creyssels et al. 2009")
    for k, (lab, y) in enumerate(curves.items()):
        ax.plot(th, y, "-" if k == 0 else "--", lw=2 if k == 0 else 1, label=lab)
    ax.set_xlabel("Θ")
    ax.set_ylabel("Q*")
    ax.set_title(f"s={rp / rf:.0f}, Θ_t={tt:.4f}", fontsize=9)
    ax.legend(fontsize=7)
    _write_csv(out_dir / "fig3b.csv", ["Theta", "u_star", *curves], zip(th, u, *curves.values()))
    _write_csv(out_dir / "fig3b_data.csv", ["Shields", "Q_star", "Theta_t_used"],
               [(a, b, tt) for a, b in zip(dat["Shields"], dat["Q_star"])])
    return _save(fig, out_dir, "fig3b")


def fig4(results, fit, out_dir: Path) -> Path:
    """Collapse of simulations (and Creyssels data) on Eq. (4): Q*/sqrt(Theta_t) versus Theta - Theta_t."""
    fig, ax = plt.subplots(figsize=(5, 4))
    rows = []
    for g in fit.groups:
        rr = [r for r in results if _group_of(r, fit) is g]
        tt = g.Theta_t.value
        if not tt > 0:  # no usable threshold: nothing to rescale by
            continue
        x = np.array([r.Theta - tt for r in rr])
        y = np.array([r.Q_star for r in rr]) / math.sqrt(tt)
        ax.plot(x, y, "bs" if g.s < 10 else "bo", label=f"sim s={g.s:g}, Ga={g.Ga:g}")
        rows += [("sim", g.s, g.Ga, tt, a, b) for a, b in zip(x, y)]
    dat = load_creyssels()
    tt_c = creyssels_theta_t(dat)
    xc, yc = dat["Shields"] - tt_c, dat["Q_star"] / math.sqrt(tt_c)
    ax.plot(xc, yc, "ro", mfc="none", label="Creyssels 2009")
    rows += [("Creyssels2009", 2500 / 1.225, float("nan"), tt_c, a, b) for a, b in zip(xc, yc)]
    xm = max([r.Theta for r in results] + [0.1]) * 1.1
    xx = np.linspace(0, xm, 200)
    ax.plot(xx, 2 / (KAPPA * laws.PAPER_MU_B) * xx * (1 + laws.PAPER_C_M * xx / laws.PAPER_MU_B), "k-", label="Eq. (4) (paper κ, μ_b, c_M)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(1e-3, xm)
    ax.set_xlabel("Θ - Θ_t")
    ax.set_ylabel("Q* / sqrt(Θ_t)")
    ax.legend(fontsize=7)
    _write_csv(out_dir / "fig4.csv", ["source", "s", "Ga", "Theta_t", "Theta_minus_Theta_t", "Q_star_over_sqrt_Theta_t"],
               rows)
    return _save(fig, out_dir, "fig4")


def fig_s1(results, out_dir: Path) -> Path:
    """(a) a_d = D^d*/M* versus M*; (b) D^d/D^c versus M*."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.5))
    rows = []
    for key in sorted({(r.s, r.Ga) for r in results}):
        rr = [r for r in results if (r.s, r.Ga) == key]
        m = np.array([r.M_star for r in rr])
        ad = np.array([r.D_d_star for r in rr]) / m
        ratio = np.array([r.D_d_star / r.D_c_star if r.D_c_star else np.nan for r in rr])
        a.plot(m, ad, "o", label=f"s={key[0]:g}, Ga={key[1]:g}")
        b.plot(m, ratio, "o")
        rows += [(key[0], key[1], r.Theta, x, y, z) for r, x, y, z in zip(rr, m, ad, ratio)]
    a.set_xlabel("M*")
    a.set_ylabel("a_d = D^d*/M*")
    b.set_xlabel("M*")
    b.set_ylabel("D^d / D^c")
    a.legend(fontsize=7)
    _write_csv(out_dir / "figS1.csv", ["s", "Ga", "Theta", "M_star", "a_d", "Dd_over_Dc"], rows)
    return _save(fig, out_dir, "figS1")


def fig_s2(results, fit, out_dir: Path) -> Path:
    """(a) M* versus Theta - Theta_t with 1/mu_b = 1/0.63; (b) vx*_t/sqrt(Theta_t) versus s^(1/4) Ga, line 2/kappa."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.5))
    rows_a, rows_b = [], []
    for g in fit.groups:
        rr = [r for r in results if _group_of(r, fit) is g]
        x = np.array([r.Theta - g.Theta_t.value for r in rr])
        y = np.array([r.M_star for r in rr])
        a.plot(x, y, "o", label=f"s={g.s:g}, Ga={g.Ga:g}")
        rows_a += [("a", g.s, g.Ga, p, q) for p, q in zip(x, y)]
        sg = g.s ** 0.25 * g.Ga
        if not g.Theta_t.value > 0:
            continue
        v = g.vx_t.value / math.sqrt(g.Theta_t.value)
        err = [[v - g.vx_t.ci_low / math.sqrt(g.Theta_t.value)], [g.vx_t.ci_high / math.sqrt(g.Theta_t.value) - v]]
        b.errorbar([sg], [v], yerr=err, fmt="o")
        rows_b.append(("b", g.s, g.Ga, sg, v))
    xm = max([r.Theta - g.Theta_t.value for r in results for g in fit.groups] + [0.1])
    xx = np.linspace(0, xm, 50)
    a.plot(xx, xx / laws.PAPER_MU_B, "k-", label="μ_b = 0.63")
    a.set_xlabel("Θ - Θ_t")
    a.set_ylabel("M*")
    a.legend(fontsize=7)
    b.axhline(2 / KAPPA, color="k", label="2/κ")
    b.set_xscale("log")
    b.set_xlabel("s^(1/4) Ga")
    b.set_ylabel("vx*_t / sqrt(Θ_t)")
    b.legend(fontsize=7)
    _write_csv(out_dir / "figS2.csv", ["panel", "s", "Ga", "x", "y"], rows_a + rows_b)
    return _save(fig, out_dir, "figS2")


def all_figures(results, profiles, fit, out_dir: Path) -> list[Path]:
    """Every figure; returns the PNG paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [fig1(results, fit, out_dir), fig2(results, profiles, fit, out_dir), fig3b(out_dir),
            fig4(results, fit, out_dir), fig_s1(results, out_dir), fig_s2(results, fit, out_dir)]
