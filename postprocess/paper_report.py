"""The report and figures of docs/results/paper/ (issue 14 item 3) from runs.csv, fit.json, the measurements
table and the run profiles (``paper_profiles``): ``report.md`` (paper vs ours, number by number), ``fig1.png``
(Eq. 1 collapse, every group with its own v̄x*_t and one c_M), ``fig2.png`` (contact dissipation profiles, the
fluvial and the aeolian example, z_c from the collapse), ``fig3.png`` (measured Q* with Eq. 4 and the DEM at the
same conditions), ``fig4.png`` (Eq. 4 against simulations and measurements), ``figS1.png`` (M* against
Θ^α − Θ_t with 1/μ_b: supplement Fig. S1a / Eq. Loadfinal), ``figS2.png`` (a_d, D^d/D^c against M*),
``figS3.png`` (slope test of Eq. 5). ``FIGURES`` says what each shows. Reads plain rows, dicts and
``paper_profiles.RunProfile`` only; the shared Fig. 2 drawing is ``plots.fig2_lines``.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .laws import PAPER_C_M, PAPER_MU_B, slope_factor
from .measurements import dem_variant_labels
from .paper_fit import eq1_residuals
from .runs_table import model_variant


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(plt, fig, path: Path) -> Path:
    from .plots import tidy_log_labels

    tidy_log_labels(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def _fmt(number: Mapping | None, digits: int = 3) -> str:
    """``value [ci_low, ci_high]`` (+ ``sys a–b`` where the z_r estimators spread it) of a fit.json number."""
    if not number or number.get("value") is None:
        return "–"
    v, lo, hi = number.get("value"), number.get("ci_low"), number.get("ci_high")
    g = lambda x: _num(x, digits)  # noqa: E731
    text = f"{g(v)} [{g(lo)}, {g(hi)}]"
    a, b = number.get("sys_low"), number.get("sys_high")
    if a is not None and b is not None and a != b:
        text += f", z_r sys {g(a)}–{g(b)}"
    return text


def _num(x, digits: int = 3) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}g}"


def _inside(number: Mapping | None, value: float) -> str:
    if not number or number.get("ci_low") is None or number.get("ci_high") is None:
        return "not determined"
    return "agrees (inside the interval)" if number["ci_low"] <= value <= number["ci_high"] else "**differs**"


def groups_disagree(groups: Sequence[Mapping], key: str) -> tuple[Mapping, Mapping] | None:
    """The two fitted groups whose ``key`` intervals are farthest apart when not all of them share a value (the
    largest lower bound above the smallest upper bound), else None: then one pooled value cannot stand for them
    all, whatever its interval."""
    known = [g for g in groups if (g.get(key) or {}).get("ci_low") is not None
             and (g.get(key) or {}).get("ci_high") is not None]
    if len(known) < 2:
        return None
    high = max(known, key=lambda g: g[key]["ci_low"])
    low = min(known, key=lambda g: g[key]["ci_high"])
    return (low, high) if high[key]["ci_low"] > low[key]["ci_high"] else None


def _verdict(fit: Mapping, key: str, paper_value: float) -> str:
    """Inside or outside the pooled interval, and whether the groups agree with one another (a pooled interval
    over groups that disagree holds the paper's value without showing one law)."""
    text = _inside(fit.get(key), paper_value)
    apart = groups_disagree(fit.get("groups", []), key)
    if apart is None:
        return text
    (lo, hi), g = apart, _num
    return (f"{'inside the pooled interval' if text.startswith('agrees') else text}, but **the groups disagree**: "
            f"{lo['group']} [{g(lo[key]['ci_low'])}, {g(lo[key]['ci_high'])}] against {hi['group']} "
            f"[{g(hi[key]['ci_low'])}, {g(hi[key]['ci_high'])}]")


def fig1(rows: Sequence[dict], fit: dict, path: Path) -> Path:
    """Q*^α/v̄x*_t against M*, one marker per group (its own pooled v̄x*_t), the law M*(1 + c_M M*) with the
    global c_M and with the paper's 1.7."""
    plt = _plt()
    res = eq1_residuals(rows, fit)
    fig, ax = plt.subplots(figsize=(5.2, 4.2))
    for group in dict.fromkeys(r["group"] for r in res):
        rr = [r for r in res if r["group"] == group]
        ax.plot([r["M_star"] for r in rr], [r["Q_star_alpha"] / r["vx_t_pooled"] for r in rr], "o", ms=4,
                label=group)
    m = np.array([r["M_star"] for r in res if r["M_star"] > 0])
    if m.size:
        x = np.geomspace(m.min() / 1.5, m.max() * 1.5, 100)
        c = fit["c_M"]["value"]
        if c is not None:
            ax.plot(x, x * (1 + c * x), "k-", label=f"Eq. (1), c_M = {c:.2f} (ours)")
        ax.plot(x, x * (1 + PAPER_C_M * x), "k--", label=f"Eq. (1), c_M = {PAPER_C_M} (paper)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("M*")
    ax.set_ylabel("Q*^α / v̄x*_t")
    ax.legend(fontsize=6)
    rms = fit.get("collapse_rms_log")
    ax.set_title(f"Fig. 1: collapse, rms ln = {rms:.3g}" if rms is not None else "Fig. 1", fontsize=9)
    return _save(plt, fig, path)


def _key(s, Ga, alpha_deg) -> tuple[float, float, float]:
    """A group's (s, Ga, alpha_deg) key, rounded as ``paper_fit`` rounds it."""
    return round(float(s), 9), round(float(Ga), 9), round(float(alpha_deg), 9)


def _group_rows(rows: Sequence[dict], s, Ga, alpha_deg) -> list[dict]:
    """The rows of one (s, Ga, alpha) group with a finite M*, sorted by Θ (Figs. S1, S3)."""
    key = _key(s, Ga, alpha_deg)
    return sorted((r for r in rows if _key(r["s"], r["Ga"], r["alpha_deg"]) == key
                   and _finite(r.get("M_star"), r.get("Theta"))), key=lambda r: r["Theta"])


def _finite(*xs) -> bool:
    return all(isinstance(x, (int, float, np.floating)) and not isinstance(x, bool) and math.isfinite(x)
               for x in xs)


def _f(alpha_deg: float, s: float, mu_b: float) -> float:
    """Eq. (5)'s cos α − sin α s/((s − 1) μ_b) (1 on a flat bed): Θ^α = Θ/f."""
    return float(slope_factor(alpha_deg, s, mu_b)) if alpha_deg else 1.0


def figS1(rows: Sequence[dict], fit: dict, path: Path) -> Path:
    """M* against Θ^α − Θ_t per group (its own Θ_t), with M* = (Θ^α − Θ_t)/μ_b for the global μ_b and 0.63."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.2, 4.2))
    xmax = 0.0
    for g in fit["groups"]:
        th_t, mu = g["Theta_t"]["value"], g["mu_b"]["value"]
        if th_t is None or mu is None:
            continue
        rr = _group_rows(rows, g["s"], g["Ga"], g["alpha_deg"])
        f = _f(g["alpha_deg"], g["s"], mu)
        x = [r["Theta"] / f - th_t for r in rr]
        ax.plot(x, [r["M_star"] for r in rr], "o", ms=4, label=g["group"])
        xmax = max([xmax] + x)
    x = np.linspace(0, xmax * 1.05 or 1.0, 50)
    mu = fit["mu_b"]["value"]
    if mu is not None:
        ax.plot(x, x / mu, "k-", label=f"μ_b = {mu:.2f} (ours)")
    ax.plot(x, x / PAPER_MU_B, "k--", label=f"μ_b = {PAPER_MU_B} (paper)")
    ax.set_xlabel("Θ^α − Θ_t")
    ax.set_ylabel("M*")
    ax.legend(fontsize=6)
    ax.set_title("Fig. S1a: load against excess Shields number", fontsize=9)
    return _save(plt, fig, path)


def fig3(table: Sequence[dict], path: Path) -> Path:
    """Per dataset: measured Q* (with its bounds where the source gives them), Eq. (4) and the DEM, against Θ."""
    plt = _plt()
    datasets = list(dict.fromkeys(r["dataset"] for r in table))
    fig, axes = plt.subplots(1, max(1, len(datasets)), figsize=(4.2 * max(1, len(datasets)), 3.8), squeeze=False)
    for ax, name in zip(axes[0], datasets):
        rr = sorted((r for r in table if r["dataset"] == name), key=lambda r: r["Theta"])
        th = np.array([r["Theta"] for r in rr])
        meas = np.array([r["Q_star_measured"] for r in rr])
        lo = np.array([r.get("Q_star_measured_lo", math.nan) for r in rr], float)
        hi = np.array([r.get("Q_star_measured_hi", math.nan) for r in rr], float)
        if np.isfinite(lo).all() and np.isfinite(hi).all():
            ax.errorbar(th, meas, yerr=[meas - lo, hi - meas], fmt="ks", ms=4, label="measured")
        else:
            ax.plot(th, meas, "ks", ms=4, label="measured")
        eq4 = np.array([r["Q_star_eq4"] for r in rr], float)
        ax.plot(th, np.where(eq4 > 0, eq4, np.nan), "b^", ms=4, label="Eq. (4)")
        dem = np.array([r["Q_star_dem"] for r in rr], float)
        if np.isfinite(dem).any():
            err = np.array([r["Q_star_dem_err"] for r in rr], float)
            ax.errorbar(th, dem, yerr=err, fmt="ro", ms=4, label="DEM")
        for label, fmt in zip(dem_variant_labels(rr), ("gD", "mv", "c<")):  # DEM runs with other model choices
            dem = np.array([r.get(f"Q_star_dem@{label}", math.nan) for r in rr], float)
            if np.isfinite(dem).any():
                err = np.array([r.get(f"Q_star_dem_err@{label}", math.nan) for r in rr], float)
                ax.errorbar(th, dem, yerr=err, fmt=fmt, ms=4, mfc="none", label=f"DEM, {label}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("Θ")
        ax.set_ylabel("Q*")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=6)
    fig.suptitle("Fig. 3: measured transport rates, Eq. (4) and the DEM (no fitted constant)", fontsize=9)
    return _save(plt, fig, path)


# --- Figs. 2, S2, 4, S3 ---------------------------------------------------------------------------------------

# Fig. 2's two examples (caption): the fluvial (s, Ga, alpha) and the aeolian one, one column of panels each
FIG2_GROUPS = (("fluvial", (2.65, 50.0, 0.0)), ("aeolian", (2000.0, 5.0, 0.0)))
# validity ranges of the supplement (Figs. S1, S2 captions): fluvial s <= 10 needs s^(1/2) Ga >~ 80, aeolian
# s > 10 needs s^(1/2) Ga >~ 200 (outside: an asterisk in the legend)
FLUVIAL_S_MAX, FLUVIAL_SQRT_S_GA, AEOLIAN_SQRT_S_GA = 10.0, 80.0, 200.0
FIG4_SQRT_S_GA_MIN = 40.0  # Fig. 4 caption: simulations shown only where s^(1/2) Ga >~ 40 (Eq. 4's validity)
FIG4_LEFT_OUT = ("mpm1948",)  # Fig. 4 caption: MPM's measurements left out "for visibility" (prefix match)
# Fig. S3's slope cases (supplement caption): (s, Ga) with the alpha > 0 of its series beside the alpha = 0 one
SLOPE_CASES = ((2.65, 50.0, 5.0), (100.0, 10.0, 10.0))
_MARKERS = "osD^v<>pPX*h"


def outside_validity(s: float, Ga: float) -> bool:
    """True for fluvial (s <= 10) conditions with s^(1/2) Ga < 80 and aeolian ones with s^(1/2) Ga < 200 (the
    asterisked groups of the supplement's Figs. S1, S2)."""
    x = math.sqrt(s) * Ga
    return x < (FLUVIAL_SQRT_S_GA if s <= FLUVIAL_S_MAX else AEOLIAN_SQRT_S_GA)


def _star(s: float, Ga: float) -> str:
    return "*" if outside_validity(s, Ga) else ""


def group_collapses(profiles: Sequence, level: float = 0.95) -> dict[tuple, dict]:
    """Per (s, Ga, alpha) group of Fig. 2 profiles (``paper_profiles.RunProfile``): the z_c collapse
    (``paper_profiles.collapse``, the ``scaling.fit_zc_collapse`` rule) as {"fit": CollapseFit, "used": the runs
    with M* > 0 it used, "all": every profile of the group}."""
    from .paper_profiles import collapse, group_key

    groups: dict[tuple, list] = {}
    for p in profiles:
        groups.setdefault(group_key(p), []).append(p)
    out = {}
    for key, pp in sorted(groups.items()):
        pp = sorted(pp, key=lambda p: p.Theta)
        col, used = collapse(pp, level)
        out[key] = {"fit": col, "used": used, "all": pp}
    return out


def fig2(collapses: Mapping[tuple, dict], path: Path, groups=FIG2_GROUPS, rows: Sequence[dict] = ()) -> Path:
    """Fig. 2: M*^-2 D^c↑*(z) against (z − z_c)/h_c (top row) and M*^-1 D^c↓*(z) against z − z_c (bottom row),
    one line per Θ; one column per example of ``groups`` (the paper's fluvial s 2.65 Ga 50 and aeolian s 2000
    Ga 5). z_c = z_r + the group's collapse offset (``group_collapses``); h_c the caption's. A group without
    profiles (no run, or runs without on-the-fly rows) or without two transporting runs says so in its panel;
    with ``rows`` (runs.csv) the panel also counts the group's runs that have no profile."""
    from .paper_profiles import fig2_axes
    from .plots import fig2_labels, fig2_lines

    plt = _plt()
    fig, axes = plt.subplots(2, len(groups), figsize=(4.4 * len(groups), 7.6), squeeze=False)
    for col, (name, key) in enumerate(groups):
        a_up, a_down = axes[0][col], axes[1][col]
        fig2_labels(a_up, a_down)
        entry = collapses.get(_key(*key))
        have = {(p.sweep, p.point) for p in entry["all"]} if entry else set()
        missing = sum(1 for r in rows if _key(r["s"], r["Ga"], r["alpha_deg"]) == _key(*key)
                      and (r.get("sweep"), r.get("point")) not in have)
        title = f"({'ab'[col] if col < 2 else col}) {name}: s = {key[0]:g}, Ga = {key[1]:g}" + (
            f" ({missing} run(s) without on-the-fly profile)" if missing else "")
        if not entry or not entry["used"]:
            n = len(entry["all"]) if entry else 0
            why = (f"{n} profiles, none with M* > 0" if n else
                   "no profiles (no run, or no on-the-fly rows:\nprofiles/<sweep>/<point>.csv missing)")
            for a in (a_up, a_down):
                a.text(0.5, 0.5, why, ha="center", va="center", transform=a.transAxes, fontsize=7)
            a_up.set_title(title, fontsize=8)
            continue
        off = entry["fit"].zc_offset
        off_used = off if math.isfinite(off) else 0.0
        for p in entry["used"]:
            ax = fig2_axes(p, p.z_r + off_used)
            fig2_lines(a_up, a_down, ax["zeta_over_hc"], ax["z_minus_zc"], ax["up_over_M2"], ax["down_over_M"],
                       f"Θ = {p.Theta:g}")
        left = len(entry["all"]) - len(entry["used"])
        note = (f"z_c − z_r = {off:.2f} d (collapse)" if math.isfinite(off) else
                "z_c = z_r (fewer than 2 runs: no collapse)") + (f"; {left} run(s) with M* ≤ 0 left out"
                                                                  if left else "")
        a_up.set_title(f"{title}\n{note}", fontsize=8)
        a_up.legend(fontsize=6)
    fig.suptitle("Fig. 2: contact dissipation above (top) and below (bottom) z", fontsize=9)
    return _save(plt, fig, path)


def figS2(rows: Sequence[dict], path: Path) -> Path:
    """Supplement Fig. S2: (a) a_d = D^d*/M* against M*, (b) D^d/D^c against M*, one marker per group; an
    asterisk marks the groups outside the validity range (``outside_validity``). Runs without a finite positive
    M* or a finite D^d* (D^c* for b) are left out."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.0, 3.8))
    keys = list(dict.fromkeys(_key(r["s"], r["Ga"], r["alpha_deg"]) for r in rows))
    for k, key in enumerate(keys):
        rr = [r for r in rows if _key(r["s"], r["Ga"], r["alpha_deg"]) == key
              and _finite(r.get("M_star"), r.get("D_d_star")) and r["M_star"] > 0]
        if not rr:
            continue
        label = (str(rr[0].get("group") or f"s={key[0]:g}, Ga={key[1]:g}, α={key[2]:g}")
                 + _star(key[0], key[1]))
        m = np.array([r["M_star"] for r in rr])
        dd = np.array([r["D_d_star"] for r in rr])
        dc = np.array([r.get("D_c_star", math.nan) if _finite(r.get("D_c_star")) else math.nan for r in rr])
        mk = _MARKERS[k % len(_MARKERS)]
        a.plot(m, dd / m, mk, ms=4, label=label)
        with np.errstate(invalid="ignore", divide="ignore"):
            b.plot(m, np.where(dc != 0, dd / dc, np.nan), mk, ms=4, label=label)
    for ax, ylab, name in ((a, "a_d = D^d* / M*", "(a)"), (b, "D^d / D^c", "(b)")):
        ax.set_xscale("log")
        ax.set_xlabel("M*")
        ax.set_ylabel(ylab)
        ax.set_title(name, fontsize=9)
    b.set_yscale("log")
    if a.get_legend_handles_labels()[0]:
        a.legend(fontsize=6, title=f"* s^½Ga < {FLUVIAL_SQRT_S_GA:g} (s ≤ {FLUVIAL_S_MAX:g}) or < "
                                   f"{AEOLIAN_SQRT_S_GA:g}", title_fontsize=6)
    else:
        a.text(0.5, 0.5, "no run with M* > 0 and D^d*", ha="center", va="center", transform=a.transAxes,
               fontsize=8)
    fig.suptitle("Fig. S2: drag dissipation", fontsize=9)
    return _save(plt, fig, path)


def dissipation_numbers(rows: Sequence[dict], fit: dict, collapses: Mapping[tuple, dict],
                        level: float = 0.95) -> list[dict]:
    """Per group: a_d (D^d* = a_d M*, through the origin, ``scaling.fit_proportional``, from runs.csv), a_c, b_c
    and z_c − z_r of the collapse (profiles), and the paper's two relations, 2(a_c + a_d) = v̄x*_t and
    c_M = b_c/(a_c + a_d), beside the group's fitted v̄x*_t and c_M (fit.json)."""
    from .scaling import fit_proportional

    by_key = {_key(g["s"], g["Ga"], g["alpha_deg"]): g for g in fit["groups"]}
    keys = sorted(set(by_key) | set(collapses) | {_key(r["s"], r["Ga"], r["alpha_deg"]) for r in rows})
    out = []
    for key in keys:
        rr = [r for r in rows if _key(r["s"], r["Ga"], r["alpha_deg"]) == key
              and _finite(r.get("M_star"), r.get("D_d_star")) and r["M_star"] > 0]
        a_d = fit_proportional([r["M_star"] for r in rr], [r["D_d_star"] for r in rr], level)
        entry = collapses.get(key)
        col = entry["fit"] if entry else None
        a_c = col.a_c.value if col else math.nan
        b_c = col.b_c.value if col else math.nan
        g = by_key.get(key, {})
        labels = [str(r.get("group") or "") for r in rows if _key(r["s"], r["Ga"], r["alpha_deg"]) == key]
        group = g.get("group") or next((x for x in labels if x), f"s={key[0]:g}, Ga={key[1]:g}, α={key[2]:g}")
        out.append({"key": key, "group": group,
                    "n_dd": len(rr), "a_d": a_d, "a_c": col.a_c if col else None, "b_c": col.b_c if col else None,
                    "zc_offset": col.zc_offset if col else math.nan,
                    "n_profiles": len(entry["used"]) if entry else 0,
                    "vx_t_from_a": 2.0 * (a_c + a_d.value), "c_M_from_b": b_c / (a_c + a_d.value)
                    if (a_c + a_d.value) else math.nan,
                    "vx_t": (g.get("vx_t") or {}).get("value"), "c_M": (g.get("c_M") or {}).get("value"),
                    "outside_validity": outside_validity(key[0], key[1])})
    return out


def fig4_points(rows: Sequence[dict], fit: dict, mu_b: float = PAPER_MU_B, c_M: float = PAPER_C_M) -> list[dict]:
    """Fig. 4's simulation points: every run of a fitted group with s^(1/2) Ga >= FIG4_SQRT_S_GA_MIN and a Θ_t,
    with ``Q_star_eq4`` = Eq. (4) (``laws.paper_rate``) at the run's Θ and its group's own Θ_t (fit.json), with
    κ = 0.4 and the given μ_b, c_M; on a slope Eq. (4) through Eq. (5) (``laws.paper_rate_slope``) with Θ_t =
    Θ_t,α/f(μ_b), Θ_t,α the group's threshold on the slope (fit.json ``Theta_t_alpha``, which does not depend on
    μ_b), so the μ_b of f is the μ_b of Eq. (4)."""
    from .laws import paper_rate, paper_rate_slope

    out = []
    for g in fit["groups"]:
        s, Ga, alpha = g["s"], g["Ga"], g["alpha_deg"]
        th_t = (g.get("Theta_t_alpha") if alpha else g.get("Theta_t")) or {}
        th_t = th_t.get("value")
        if th_t is None or not th_t > 0 or math.sqrt(s) * Ga < FIG4_SQRT_S_GA_MIN:
            continue
        f = _f(alpha, s, mu_b)
        if not f > 0:
            continue
        for r in _group_rows(rows, s, Ga, alpha):
            if not _finite(r.get("Q_star")):
                continue
            eq4 = (float(paper_rate_slope(r["Theta"], th_t / f, alpha, s, mu_b=mu_b, c_M=c_M)) if alpha else
                   float(paper_rate(r["Theta"], th_t, mu_b=mu_b, c_M=c_M)))
            out.append({"group": g["group"], "s": s, "Ga": Ga, "alpha_deg": alpha, "Theta": r["Theta"],
                        "Theta_t": th_t / f, "Q_star": r["Q_star"], "Q_star_err": r.get("Q_star_err", math.nan),
                        "Q_star_eq4": eq4, "aeolian": s > FLUVIAL_S_MAX})
    return out


def fig4_measurements(table: Sequence[dict], mu_b: float = PAPER_MU_B, c_M: float = PAPER_C_M) -> list[dict]:
    """Fig. 4's measured points (measurements.csv rows, MPM left out as the caption does): Eq. (4) at the
    measured Θ^α with the dataset's Θ_t (``Theta_t_used``) and the given μ_b, c_M (on a slope through Eq. (5)),
    the measured Q*, and the DEM at the same conditions where it ran."""
    from .laws import paper_rate, paper_rate_slope

    out = []
    for r in table:
        if str(r["dataset"]).startswith(FIG4_LEFT_OUT):
            continue
        th_t, alpha = float(r.get("Theta_t_used", math.nan)), float(r.get("slope_deg", 0.0) or 0.0)
        if not _finite(th_t, r.get("Theta"), r.get("Q_star_measured")):
            continue
        eq4 = (float(paper_rate_slope(r["Theta"], th_t, alpha, r["s"], mu_b=mu_b, c_M=c_M)) if alpha else
               float(paper_rate(r["Theta"], th_t, mu_b=mu_b, c_M=c_M)))
        out.append({"dataset": r["dataset"], "s": r["s"], "Theta": r["Theta"], "Q_star_measured":
                    r["Q_star_measured"], "Q_star_dem": r.get("Q_star_dem", math.nan),
                    "Q_star_dem_err": r.get("Q_star_dem_err", math.nan), "Q_star_eq4": eq4,
                    "aeolian": r["s"] > FLUVIAL_S_MAX})
    return out


def fig4(rows: Sequence[dict], fit: dict, table: Sequence[dict], path: Path) -> Path:
    """Fig. 4: simulated (blue) and measured (red) Q* against Eq. (4)'s Q* at the same Θ (not the paper's
    rescaled form), aeolian circles, fluvial squares, with the 1:1 line; (a) the paper's μ_b = 0.63, c_M = 1.7,
    (b) our global fitted μ_b, c_M (fit.json; panel says so when not fitted). Simulations: ``fig4_points``
    (s^(1/2) Ga >= 40, each group's own Θ_t); measurements: ``fig4_measurements`` (MPM left out, as the
    caption); the DEM at measured conditions as open blue markers. Points where Eq. (4) gives Q* <= 0 (Θ^α <=
    Θ_t) cannot be drawn on log axes and are counted in the title."""
    plt = _plt()
    ours = (fit["mu_b"]["value"], fit["c_M"]["value"])
    variants = [("(a) paper: μ_b = %g, c_M = %g" % (PAPER_MU_B, PAPER_C_M), (PAPER_MU_B, PAPER_C_M))]
    variants.append(("(b) ours: μ_b = %.3g, c_M = %.3g" % ours, ours) if None not in ours and ours[0] > 0 else
                    ("(b) ours: global μ_b, c_M not fitted", None))
    fig, axes = plt.subplots(1, 2, figsize=(9.4, 4.4), squeeze=False)
    for ax, (title, consts) in zip(axes[0], variants):
        ax.set_title(title, fontsize=8)
        if consts is None:
            ax.text(0.5, 0.5, "no global fit", ha="center", va="center", transform=ax.transAxes, fontsize=8)
            continue
        sims, meas = fig4_points(rows, fit, *consts), fig4_measurements(table, *consts)
        vals, dropped = [], 0
        for aeolian, mk in ((True, "o"), (False, "s")):
            kind = "aeolian" if aeolian else "fluvial"
            ss = [p for p in sims if p["aeolian"] == aeolian and p["Q_star_eq4"] > 0 and p["Q_star"] > 0]
            mm = [p for p in meas if p["aeolian"] == aeolian and p["Q_star_eq4"] > 0]
            dropped += sum(p["aeolian"] == aeolian for p in sims + meas) - len(ss) - len(mm)
            if ss:
                ax.plot([p["Q_star_eq4"] for p in ss], [p["Q_star"] for p in ss], "b" + mk, ms=4,
                        label=f"simulations, {kind} ({len(ss)})")
            if mm:
                ax.plot([p["Q_star_eq4"] for p in mm], [p["Q_star_measured"] for p in mm], "r" + mk, ms=4,
                        label=f"measured, {kind} ({', '.join(dict.fromkeys(p['dataset'] for p in mm))})")
                dem = [p for p in mm if _finite(p["Q_star_dem"]) and p["Q_star_dem"] > 0]
                if dem:
                    ax.plot([p["Q_star_eq4"] for p in dem], [p["Q_star_dem"] for p in dem], "b" + mk, mfc="none",
                            ms=5, label=f"DEM at the measured conditions ({len(dem)})")
                    vals += [p["Q_star_dem"] for p in dem]
            vals += [p["Q_star_eq4"] for p in ss + mm] + [p["Q_star"] for p in ss] + \
                [p["Q_star_measured"] for p in mm]
        vals = [v for v in vals if v > 0]
        if vals:
            x = np.array([min(vals) / 2, max(vals) * 2])
            ax.plot(x, x, "k-", lw=1, label="1:1 (Eq. 4)")
            ax.set_xscale("log")
            ax.set_yscale("log")
        ax.set_xlabel("Q* of Eq. (4)")
        ax.set_ylabel("Q* simulated / measured")
        ax.set_title(title + (f"\n{dropped} points with Eq. (4) Q* ≤ 0 not drawn" if dropped else ""), fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6, title="MPM 1948 left out (caption)", title_fontsize=6)
    fig.suptitle(f"Fig. 4: Eq. (4) against simulations (s^½Ga ≥ {FIG4_SQRT_S_GA_MIN:g}) and measurements",
                 fontsize=9)
    return _save(plt, fig, path)


def slope_tests(rows: Sequence[dict], fit: dict, cases=SLOPE_CASES, level: float = 0.95) -> list[dict]:
    """Per slope case (s, Ga, alpha > 0) with its alpha = 0 series (fit.json groups): does Eq. (5) hold?

    ``mu_b_0``, ``Theta_t_0``: the alpha = 0 group's fit; ``mu_b_alpha``, ``Theta_t_alpha0``: the alpha > 0
    group's mu_b (slope of M* vs Θ through Eq. (Load)) and zero-slope threshold (x-intercept against Θ^α, Eq.
    (5)); Eq. (5) holds within the error bars when the alpha = 0 values lie inside the alpha > 0 intervals
    (``holds``). ``rms_eq5``: rms of μ_b M* − (Θ^α − Θ_t) over the alpha > 0 runs with the alpha = 0 μ_b and
    Θ_t (Eq. Loadfinal, Θ^α with that μ_b), ``rms_theta``: the same with Θ in place of Θ^α (the approximation
    Θ^α ≈ Θ), ``rms_flat``: the alpha = 0 runs' own rms about that line (the scatter to compare with);
    ``naive``: ``scaling.fit_threshold`` of the alpha > 0 runs against Θ (what Θ^α ≈ Θ would read as Θ_t, μ_b)."""
    from .scaling import fit_threshold

    by_key = {_key(g["s"], g["Ga"], g["alpha_deg"]): g for g in fit["groups"]}
    out = []
    for s, Ga, alpha in cases:
        g0, ga = by_key.get(_key(s, Ga, 0.0)), by_key.get(_key(s, Ga, alpha))
        r0, ra = _group_rows(rows, s, Ga, 0.0), _group_rows(rows, s, Ga, alpha)
        entry = {"s": s, "Ga": Ga, "alpha_deg": alpha, "n_flat": len(r0), "n_slope": len(ra),
                 "group_flat": g0["group"] if g0 else None, "group_slope": ga["group"] if ga else None,
                 "mu_b_0": g0["mu_b"] if g0 else None, "Theta_t_0": g0["Theta_t"] if g0 else None,
                 "mu_b_alpha": ga["mu_b"] if ga else None, "Theta_t_alpha0": ga["Theta_t"] if ga else None,
                 "rms_eq5": math.nan, "rms_theta": math.nan, "rms_flat": math.nan, "naive": None, "holds": None}
        mu0 = g0["mu_b"]["value"] if g0 else None
        th0 = g0["Theta_t"]["value"] if g0 else None
        if mu0 is not None and th0 is not None and mu0 > 0:
            f = _f(alpha, s, mu0)
            res = lambda rr, ff: np.array([mu0 * r["M_star"] - (r["Theta"] / ff - th0) for r in rr])  # noqa
            rms = lambda x: float(np.sqrt(np.mean(x ** 2))) if x.size else math.nan  # noqa: E731
            entry["rms_flat"] = rms(res(r0, 1.0))
            if f > 0:
                entry["rms_eq5"] = rms(res(ra, f))
            entry["rms_theta"] = rms(res(ra, 1.0))
            if ga:
                inside = [_covers(ga["mu_b"], mu0), _covers(ga["Theta_t"], th0)]
                entry["holds"] = None if None in inside else all(inside)
        if len(ra) >= 3 and len({r["Theta"] for r in ra}) >= 2:
            thr = fit_threshold([r["Theta"] for r in ra], [r["M_star"] for r in ra], level)
            entry["naive"] = {"Theta_t": thr.Theta_t.to_dict(), "mu_b": thr.mu_b.to_dict()}
        out.append(entry)
    return out


def _covers(number: Mapping | None, value: float) -> bool | None:
    if not number or number.get("ci_low") is None or number.get("ci_high") is None:
        return None
    return number["ci_low"] <= value <= number["ci_high"]


def figS3(rows: Sequence[dict], fit: dict, path: Path, cases=SLOPE_CASES) -> Path:
    """Supplement Fig. S3 (slope test of Eq. 5): μ_b M* against Θ^α, one panel per slope case: the α = 0
    series, the α > 0 series against Θ^α (Eq. 5) and, open, against Θ (the approximation Θ^α ≈ Θ, which the
    supplement says fails), with Eq. (Loadfinal) μ_b M* = Θ^α − Θ_t. μ_b and Θ_t are the α = 0 group's fit
    (fit.json; the paper's 0.63 where not fitted), so the α > 0 points on the line mean Eq. (5) holds with one
    μ_b; ``slope_tests`` gives the numbers. figS1 plots every group against its own Θ^α − Θ_t; this figure
    tests one μ_b across α."""
    plt = _plt()
    tests = {(t["s"], t["Ga"], t["alpha_deg"]): t for t in slope_tests(rows, fit, cases)}
    fig, axes = plt.subplots(1, len(cases), figsize=(4.6 * len(cases), 4.2), squeeze=False)
    for k, (ax, (s, Ga, alpha)) in enumerate(zip(axes[0], cases)):
        t = tests[(s, Ga, alpha)]
        mu = (t["mu_b_0"] or {}).get("value")
        th0 = (t["Theta_t_0"] or {}).get("value")
        if mu is not None and mu > 0 and th0 is not None:
            mu_note = f"α = 0 fit: μ_b = {mu:.3g}, Θ_t = {th0:.3g}"
        else:
            mu_note = (f"α = 0 fit: μ_b = {_num(mu)}, Θ_t = {_num(th0)}: μ_b = {PAPER_MU_B} (paper) used")
            mu = PAPER_MU_B
        f = _f(alpha, s, mu)
        r0, ra = _group_rows(rows, s, Ga, 0.0), _group_rows(rows, s, Ga, alpha)
        xs = []
        if r0:
            x = [r["Theta"] for r in r0]
            ax.plot(x, [mu * r["M_star"] for r in r0], "ko", ms=4, label="α = 0")
            xs += x
        if ra and f > 0:
            x = [r["Theta"] / f for r in ra]
            ax.plot(x, [mu * r["M_star"] for r in ra], "rs", ms=4, label=f"α = {alpha:g}°, against Θ^α (Eq. 5)")
            xs += x
        if ra:
            x = [r["Theta"] for r in ra]
            ax.plot(x, [mu * r["M_star"] for r in ra], "bs", mfc="none", ms=4,
                    label=f"α = {alpha:g}°, against Θ (Θ^α ≈ Θ)")
            xs += x
        if th0 is not None and xs:
            x = np.linspace(min(min(xs), th0), max(xs) * 1.05, 50)
            ax.plot(x, x - th0, "k-", lw=1, label="Eq. (Loadfinal): μ_b M* = Θ^α − Θ_t")
        if not xs:
            ax.text(0.5, 0.5, "no runs", ha="center", va="center", transform=ax.transAxes, fontsize=8)
        ax.set_xlabel("Θ^α (Θ for α = 0 and open symbols)")
        ax.set_ylabel("μ_b M*")
        verdict = {True: "Eq. 5 holds", False: "Eq. 5 differs", None: "not decided"}[t["holds"]]
        ax.set_title(f"({'ab'[k] if k < 2 else k}) s = {s:g}, Ga = {Ga:g}, α = 0/{alpha:g}°: {verdict}\n{mu_note}",
                     fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    fig.suptitle("Fig. S3: slope correction (Eq. 5) against the α > 0 runs", fontsize=9)
    return _save(plt, fig, path)


# --- report sections of the new figures ----------------------------------------------------------------------

FIGURES = {  # file -> what it shows (report.md, README)
    "fig1.png": "Eq. (1) collapse: Q*^α/v̄x*_t against M*, every group with its own v̄x*_t, the global c_M and 1.7",
    "fig2.png": "contact dissipation profiles M*^-2 D^c↑* against (z − z_c)/h_c and M*^-1 D^c↓* against z − z_c, "
                "fluvial (s 2.65, Ga 50) and aeolian (s 2000, Ga 5), z_c from the collapse (profiles/)",
    "fig3.png": "measured Q*, Eq. (4) and the DEM at the measured conditions, per dataset",
    "fig4.png": "Eq. (4) against simulations (blue, s^½Ga ≥ 40) and measurements (red, MPM left out): Q* against "
                "Eq. (4)'s Q*, (a) paper's μ_b, c_M, (b) ours",
    "figS1.png": "M* against Θ^α − Θ_t per group with 1/μ_b (ours and 0.63)",
    "figS2.png": "a_d = D^d*/M* and D^d/D^c against M*, every group (asterisk: outside the validity range)",
    "figS3.png": "slope test of Eq. (5): μ_b M* against Θ^α (α > 0 also against Θ) with the α = 0 fit's line",
    "model_variants.png": "each model variant's series (open markers) beside the default model's of the same "
                          "(s, Ga, α): M* against Θ and Q*/M* against M*, with each fit's lines",
}


def figures_section(written: Sequence[str]) -> list[str]:
    """report.md lines: one per figure written (``FIGURES``)."""
    lines = ["## Figures", ""]
    for name in written:
        lines.append(f"- `{name}`: {FIGURES.get(name, '')}")
    return lines + [""]


def dissipation_section(numbers: Sequence[dict], n_profiles: int) -> list[str]:
    """report.md lines of ``dissipation_numbers``: a_d, a_c, b_c per group, the paper's relations."""
    lines = ["## Dissipation scaling (Eq. 3, Figs. 2, S2): a_d, a_c, b_c", "",
             "The paper gives no values of a_d, a_c, b_c; it states D^d* = a_d M* with a_d roughly constant inside "
             "the validity range (Fig. S2), D^c↑*(z_c) = b_c M*² and D^c↓*(z_c) = a_c M* at one z_c per condition "
             "(Fig. 2; the convention of Eq. (3): a_c linear below z_c, b_c quadratic above; the paper's sentence "
             "swaps the letters), and the relations 2(a_c + a_d) = v̄x*_t and c_M = b_c/(a_c + a_d), checked here "
             "against the group's Eq. (1) fit. a_d from runs.csv (D_d_star, M_star), through the origin; a_c, b_c "
             "and z_c − z_r from the run profiles (`profiles/`, `scaling.fit_zc_collapse`: the offset that "
             f"collapses both ratios across the group's runs). {n_profiles} run profiles found.", "",
             "| group | a_d (runs) | a_c | b_c | z_c − z_r [d] (profiles) | 2(a_c + a_d) | v̄x*_t (Eq. 1 fit) | "
             "b_c/(a_c + a_d) | c_M (Eq. 1 fit) |", "|---|---|---|---|---|---|---|---|---|"]
    for n in numbers:
        star = " *" if n["outside_validity"] else ""
        lines.append(f"| {n['group']}{star} | {_fmt(n['a_d'].to_dict())} ({n['n_dd']}) | "
                     f"{_fmt(n['a_c'].to_dict()) if n['a_c'] else '–'} | "
                     f"{_fmt(n['b_c'].to_dict()) if n['b_c'] else '–'} | {_num(n['zc_offset'])} "
                     f"({n['n_profiles']}) | {_num(n['vx_t_from_a'])} | {_num(n['vx_t'])} | "
                     f"{_num(n['c_M_from_b'])} | {_num(n['c_M'])} |")
    return lines + ["", "\\* outside the validity range of the supplement (fluvial s ≤ 10 with s^½Ga < 80, aeolian "
                        "with s^½Ga < 200).", ""]


def slope_section(tests: Sequence[dict]) -> list[str]:
    """report.md lines of ``slope_tests``: per slope case whether Eq. (5) holds within the error bars."""
    lines = ["## Slope correction (Eq. 5, Fig. S3)", "",
             "Per slope case: the α > 0 series' μ_b (slope of M* against Θ through Eq. (Load)) and zero-slope Θ_t "
             "(x-intercept against Θ^α, Eq. 5) against the α = 0 series' fit; *holds* when the α = 0 values lie in "
             "the α > 0 intervals. rms: of μ_b M* − (Θ^α − Θ_t) over the α > 0 runs with the α = 0 μ_b, Θ_t, "
             "with Θ^α (Eq. 5) and with Θ (the approximation Θ^α ≈ Θ), beside the α = 0 runs' own rms about "
             "that line. *naive*: the α > 0 runs fitted against Θ as if flat.", "",
             "| case | runs α=0 / α>0 | μ_b (α = 0) | μ_b (α > 0, Eq. Load) | Θ_t (α = 0) | Θ_t (α > 0, Eq. 5) | "
             "rms α=0 | rms Eq. 5 | rms Θ^α≈Θ | naive Θ_t, μ_b | Eq. 5 |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for t in tests:
        naive = (f"{_fmt(t['naive']['Theta_t'])}; {_fmt(t['naive']['mu_b'])}" if t["naive"] else "–")
        verdict = {True: "holds", False: "**differs**", None: "not determined"}[t["holds"]]
        lines.append(f"| s {t['s']:g}, Ga {t['Ga']:g}, α 0/{t['alpha_deg']:g}° | {t['n_flat']} / {t['n_slope']} | "
                     f"{_fmt(t['mu_b_0'])} | {_fmt(t['mu_b_alpha'])} | {_fmt(t['Theta_t_0'])} | "
                     f"{_fmt(t['Theta_t_alpha0'])} | {_num(t['rms_flat'])} | {_num(t['rms_eq5'])} | "
                     f"{_num(t['rms_theta'])} | {naive} | {verdict} |")
    return lines + [""]


ESTIMATOR_NUMBERS = (("Theta_t", "Θ_t"), ("mu_b", "μ_b"), ("vx_t", "v̄x*_t"), ("c_M", "c_M"))


def _rule_counts(fit: dict) -> str:
    """" The runs' main M* by z_r rule: 40 zr_n10000, 10 summary.json's." (fit.json's main_z_r_rules; "" without)"""
    counts = fit.get("main_z_r_rules") or {}
    if not counts:
        return ""
    said = [f"{n} {'summary.json' if rule == 'summary' else rule}" for rule, n in counts.items()]
    return " The runs' main M* by z_r rule: " + ", ".join(said) + "."


def estimator_section(fit: dict) -> list[str]:
    """report.md lines: every fitted number once per z_r estimator (its ``sys_by_estimator``), group by group and
    for the globals, so the systematic range of the tables above reads as which rule gives which value; – where
    an estimator did not refit the group (not every run carries it, ``paper_fit._complete_groups``)."""
    names = list(fit.get("estimators", []))
    if not names:
        return []
    g = lambda number, name: _num((number or {}).get("sys_by_estimator", {}).get(name))  # noqa
    lines = ["## The z_r estimators, number by number", "",
             "Each fitted number refitted with each z_r estimator's M* (the spread the tables above give as "
             "*z_r sys*); main is the rows' own M*, that of the fit's main rule, the sample-adaptive one "
             "(postprocess.paper_fit.MAIN_RULE, equal to zr_n10000) where a run carries it, else summary.json's "
             "(d<v_x>/dz from a local line fit over ±0.25 d, equal to zr_w0.25); zr_w<W> a line fit over ±W d "
             "(zr_w0: the raw centred difference of the 0.05 d boxes), "
             "zr_n10000 the sample-adaptive rule (each box's fit window grown until it holds 10⁴ grain samples; "
             "postprocess/run_numbers.py)." + _rule_counts(fit), "",
             "| group | number | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for grp in fit["groups"]:
        for key, label in ESTIMATOR_NUMBERS:
            lines.append(f"| {grp['group']} | {label} | " + " | ".join(g(grp.get(key), n) for n in names) + " |")
    for key, label in (("c_M", "c_M"), ("mu_b", "μ_b")):
        lines.append(f"| global | {label} | " + " | ".join(g(fit.get(key), n) for n in names) + " |")
    rms = fit.get("collapse_rms_log_by_estimator") or {}
    lines.append("| global | collapse rms | " + " | ".join(_num(rms.get(n)) for n in names) + " |")
    return lines + [""]


def _variant_pairs(fit: dict) -> list[tuple[str, dict, dict | None]]:
    """(variant, its group, the default model's group of the same (s, Ga, α) or None) for every variant group."""
    by_key = {_key(g["s"], g["Ga"], g["alpha_deg"]): g for g in fit["groups"]}
    return [(label, g, by_key.get(_key(g["s"], g["Ga"], g["alpha_deg"])))
            for label, vfit in fit.get("model_variants", {}).items() for g in vfit["groups"]]


def _eq4_log_ratios(rows: Sequence[dict], group: dict) -> list[float]:
    """ln(Q*/Q*_Eq.4) of a group's runs, Eq. (4) with the paper's μ_b, c_M and the group's own Θ_t (``fig4_points``)."""
    return [math.log(p["Q_star"] / p["Q_star_eq4"]) for p in fig4_points(rows, {"groups": [group]})
            if p["Q_star"] > 0 and p["Q_star_eq4"] > 0]


def model_variants_section(fit: dict, rows: Sequence[dict] = (), variant_rows: Sequence[dict] = ()) -> list[str]:
    """report.md lines: each model variant's fitted groups beside the default model's group of the same (s, Ga,
    α) (fit.json ``model_variants``), with the mean and rms of ln(Q*/Eq. 4) over each group's runs (``rows``: the
    default model's, ``variant_rows``: the variants'); nothing when there is no variant."""
    if not fit.get("model_variants"):
        return []
    lines = ["## Model variants (fit.json `model_variants`)", "",
             "Series run with a model choice other than the default (runs.csv's `tangential_law`, "
             "`mixing_length_bed`), each fitted on its own and never pooled with the default model; beside each, "
             "the default model's group of the same (s, Ga, α). The global numbers above are the default model's. "
             "ln(Q*/Eq. 4): mean and rms over the group's runs of the measured Q* against Eq. (4) with the paper's "
             f"μ_b = {PAPER_MU_B}, c_M = {PAPER_C_M} and the group's own Θ_t (as Fig. 4a).", "",
             "| group | model | runs | Θ_t | μ_b | v̄x*_t | c_M | ln(Q*/Eq. 4) mean, rms |",
             "|---|---|---|---|---|---|---|---|"]
    for label, g, base in _variant_pairs(fit):
        for name, entry, rr in ((label, g, [r for r in variant_rows if model_variant(r) == label]),
                                ("default", base, rows)):
            if entry is None:
                continue
            logs = _eq4_log_ratios(rr, entry)
            eq4 = (f"{sum(logs) / len(logs):+.2f}, {math.sqrt(sum(x * x for x in logs) / len(logs)):.2f}"
                   if logs else "–")
            lines.append(f"| {g['group']} | {name} | {entry['n_runs']} | {_fmt(entry['Theta_t'])} | "
                         f"{_fmt(entry['mu_b'])} | {_fmt(entry['vx_t'])} | {_fmt(entry['c_M'])} | {eq4} |")
    for label, vfit in fit["model_variants"].items():
        if vfit.get("skipped_groups"):
            lines.append(f"\n{label}: groups not fitted: " + "; ".join(vfit["skipped_groups"]) + ".")
    return lines + [""]


def model_variants_figure(rows: Sequence[dict], variant_rows: Sequence[dict], fit: dict, path: Path) -> Path:
    """Per variant group: (a) M* against Θ, (b) Q*/M* against M*, the variant's runs (open) and the default
    model's of the same (s, Ga, α) (filled), each with its fitted lines M* = (Θ − Θ_t)/μ_b and
    Q*/M* = v̄x*_t (1 + c_M M*) (α = 0 forms; on a slope the points are as measured)."""
    plt = _plt()
    pairs = _variant_pairs(fit)
    fig, axes = plt.subplots(max(1, len(pairs)), 2, figsize=(8.4, 3.6 * max(1, len(pairs))), squeeze=False)
    for (label, g, base), (ax_m, ax_v) in zip(pairs, axes):
        for name, entry, rr, mfc in ((label, g, [r for r in variant_rows if model_variant(r) == label], "none"),
                                     ("default", base, rows, None)):
            if entry is None:
                continue
            rr = _group_rows(rr, g["s"], g["Ga"], g["alpha_deg"])
            th = np.array([r["Theta"] for r in rr], float)
            m = np.array([r["M_star"] for r in rr], float)
            v = np.array([r["Q_star"] for r in rr], float) / m
            line = ax_m.plot(th, m, "o", mfc=mfc, label=name)[0]
            ax_v.plot(m, v, "o", mfc=mfc, color=line.get_color(), label=name)
            tt, mu, vx, cm = (entry[k]["value"] for k in ("Theta_t", "mu_b", "vx_t", "c_M"))
            if _finite(tt, mu) and mu > 0 and th.size:
                x = np.linspace(tt, th.max(), 50)
                ax_m.plot(x, (x - tt) / mu, "-", color=line.get_color(), lw=1)
            if _finite(vx, cm) and m.size:
                x = np.linspace(0.0, np.nanmax(m), 50)
                ax_v.plot(x, vx * (1 + cm * x), "-", color=line.get_color(), lw=1)
        ax_m.set_xlabel("Θ")
        ax_m.set_ylabel("M*")
        ax_v.set_xlabel("M*")
        ax_v.set_ylabel("Q*/M* = v̄x*")
        ax_m.set_title(g["group"], fontsize=8)
        ax_m.legend(fontsize=7)
    return _save(plt, fig, path)


def _drift_at_fixed_z_r(row: Mapping) -> bool:
    """Whether a runs.csv row's drift_M holds z_r fixed (``run_numbers.DRIFT_M_RULE``); a row without a finite
    drift_M has nothing to mark."""
    from .run_numbers import DRIFT_M_RULE

    return row.get("drift_M_rule") == DRIFT_M_RULE or not math.isfinite(row.get("drift_M") or math.nan)


def report(fit: dict, rows: Sequence[dict], table: Sequence[dict], summary: Mapping[str, Mapping],
           thresholds: Mapping[str, tuple], source: str, status: str = "", sections: Sequence[str] = ()) -> str:
    """report.md: the global and per-group numbers against the paper, the per-run table (with the drift between
    the window halves), the measurements' rms log errors, then ``sections`` (lines: the figures, the dissipation
    scaling, the slope test) before the notes of the fit."""
    lines = ["# The paper's result reproduced (generated by benchmarks/paper.py; do not edit)", "",
             f"Analysis: `{source}`.", ""]
    if status:
        lines += [status, ""]
    lines += ["## Global numbers: paper vs ours", "",
              f"{fit['level']:.0%} intervals (statistical); *z_r sys*: the range over the z_r estimators "
              f"({', '.join(fit.get('estimators', []))}), carried beside the interval.", "",
              "| number | paper | ours | verdict |", "|---|---|---|---|",
              f"| c_M | {PAPER_C_M} | {_fmt(fit['c_M'])} | {_verdict(fit, 'c_M', PAPER_C_M)} |",
              f"| μ_b | {PAPER_MU_B} | {_fmt(fit['mu_b'])} | {_verdict(fit, 'mu_b', PAPER_MU_B)} |",
              f"| collapse rms ln[Q*/law] (Fig. 1) | small (one curve) | "
              f"{_num(fit['collapse_rms_log'])} (z_r sys {_num(fit.get('collapse_rms_log_sys_low'))}–"
              f"{_num(fit.get('collapse_rms_log_sys_high'))}) over "
              f"{fit['collapse_n_runs']} runs | |", ""]
    lines += ["## Per group", "", "| group | runs | Θ range | Θ_t | μ_b | v̄x*_t | v̄x*_t / (2√Θ_t/κ) | c_M |",
              "|---|---|---|---|---|---|---|---|"]
    for g in fit["groups"]:
        th_t, vx = g["Theta_t"]["value"], g["vx_t"]["value"]
        ratio = (vx / (2 * math.sqrt(th_t) / 0.4)) if th_t and vx and th_t > 0 else float("nan")
        lines.append(f"| {g['group']} | {g['n_runs']} | {g['Theta_min']:g}–{g['Theta_max']:g} | "
                     f"{_fmt(g['Theta_t'])} | {_fmt(g['mu_b'])} | {_fmt(g['vx_t'])} | {ratio:.3g} | "
                     f"{_fmt(g['c_M'])} |")
    if fit.get("skipped_groups"):
        lines += ["", "Groups not fitted (fewer than 3 runs): " + "; ".join(fit["skipped_groups"]) + "."]
    lines += ["", "## Per run", "",
              "Window: t ≥ steady_from (summary.json). Drift: (second half − first half)/mean of the window, "
              "± its error; drift M*: the load above the window's z_r (summary.json's rule), held fixed in both "
              "halves; ok = within 2σ for both Q* and M*. Δz_r: z_r of the second half − z_r of the first, each "
              "half with its own z_r (the estimator's scatter, not a drift of the load; – where the fit's z_r rule "
              "moved z_r). M*, v̄x*, z_r and μ(z_r) are the fit's main z_r rule's (fit.json main_z_r_rules). "
              "z_r ± its jackknife error (10 blocks); M* ± its "
              "block error (z_r fixed), in brackets its jackknife error with z_r re-estimated, which carries z_r's "
              "scatter (postprocess/run_numbers.py). †: a row written before z_r was held fixed "
              "(its run folder is not on the machine that wrote this table): its drift M* is at each half's own "
              "z_r, so it includes that scatter (postprocess/run_numbers.py). μ(z_r) = −P_zx/P_zz at z_r, the bed "
              "friction the fitted μ_b stands for (postprocess.bed_friction; – where the run has no on-the-fly "
              "stress rows).", "",
              "| group | Θ | steady | window | Q* | M* | v̄x* | z_r [d] | drift Q* | drift M* | Δz_r [d] | ok | μ(z_r) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    pm = lambda r, k: f"{r[k]:.4g} ± {r[k + '_err']:.2g}" if math.isfinite(r.get(k, math.nan)) else "–"  # noqa
    dr = lambda r, k: (f"{r[k]:+.1%} ± {r[k + '_sigma']:.1%}" if math.isfinite(r.get(k, math.nan)) else "–")  # noqa
    dz = lambda r: f"{r['drift_z_r']:+.3f}" if math.isfinite(r.get("drift_z_r") or math.nan) else "–"  # noqa
    ok = lambda r, k: math.isfinite(r.get(k) if r.get(k) is not None else math.nan)  # noqa
    jk = lambda r: f" ({r['M_star_err_zr']:.2g})" if ok(r, "M_star_err_zr") else ""  # noqa
    zr = lambda r: f"{r['z_r']:.3g} ± {r['z_r_err']:.2g}" if ok(r, "z_r_err") else f"{r['z_r']:.3g}"  # noqa
    for r in sorted(rows, key=lambda r: (r["group"], r["Theta"])):
        lines.append(f"| {r['group']} | {r['Theta']:g} | {r['steady']} | {r['t_window']:.0f} | {pm(r, 'Q_star')} | "
                     f"{pm(r, 'M_star')}{jk(r)} | {pm(r, 'vx_star')} | {zr(r)} | {dr(r, 'drift_Q')} | "
                     f"{dr(r, 'drift_M')}{'' if _drift_at_fixed_z_r(r) else ' †'} | {dz(r)} | {r['drift_ok']} | "
                     f"{pm(r, 'mu_zr') if 'mu_zr_err' in r else '–'} |")
    lines += ["", "## Against measurements (no fitted constant)", "",
              "rms of ln(Q*_predicted / Q*_measured) over the points where both are finite and positive "
              "(measurements.csv); *continuous*: Θ^α ≥ 2 Θ_t, where Eq. (4) is meant to hold.", "",
              "| dataset | points | Θ_t used (source) | DEM rms (n) | Eq. (4) rms (n) | Eq. (4) rms, continuous (n) |",
              "|---|---|---|---|---|---|"]
    for name, sm in summary.items():
        th, src = thresholds.get(name, (math.nan, ""))
        g = _num
        lines.append(f"| {name} | {sm['n']} | {th:g} ({src.split(';')[0][:80]}) | {g(sm['rms_log_dem'])} "
                     f"({sm['n_dem']}) | {g(sm['rms_log_eq4'])} ({sm['n_eq4']}) | "
                     f"{g(sm['rms_log_eq4_continuous'])} ({sm['n_continuous']}) |")
    labels = dem_variant_labels(table)
    if labels:
        lines += ["", "The DEM with other model choices at the same measured conditions (`Q_star_dem@<variant>` of "
                  "measurements.csv; the fit and Figs. 1, 2, 4, S1–S3 take the default model only):", "",
                  "| dataset | " + " | ".join(f"DEM {v} rms (n)" for v in labels) + " |",
                  "|---|" + "---|" * len(labels)]
        for name, sm in summary.items():
            lines.append(f"| {name} | " + " | ".join(f"{_num(sm[f'rms_log_dem@{v}'])} ({sm[f'n_dem@{v}']})"
                                                     for v in labels) + " |")
    lines += [""] + list(sections)
    lines += ["## Notes of the fit", ""] + [f"- {n}" for n in fit.get("notes", [])]
    return "\n".join(lines) + "\n"
