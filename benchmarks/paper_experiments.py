"""Issue 14 item 4: why our fluvial μ_b differs from the paper's 0.63, settled by experiments at one condition.

    .venv/bin/python benchmarks/paper_experiments.py                  # run the sweeps, collect, tables, figures
    .venv/bin/python benchmarks/paper_experiments.py --sweeps series_fluvial_1181   # one of them
    .venv/bin/python benchmarks/paper_experiments.py --collect-only   # rows from the run folders on this machine
    .venv/bin/python benchmarks/paper_experiments.py --analyze-only   # experiments.csv -> experiments.md, .png

Condition: the paper's fluvial example, s 2.65, Ga 50, Θ 0.2 (about 4 Θ_t). Observable: the terms of the load law
at the bed surface (``postprocess.bed_friction``): the local bed friction μ(z_r) = −P_zx/P_zz (what the paper's
μ_b stands for), P_zz(z_r)/M* and the fluid shear left at the bed Θ_f(z_r), with M*, Q* and z_r.

Two sources of runs, one row per run in ``docs/results/paper/experiments/experiments.csv``:

* the **model sweep** ``docs/results/paper/experiments/model_fluvial.toml`` (run here into OUT/model_fluvial/):
  one model choice changed at a time on the 100 d example slab, 2 seeds: polydispersity, restitution (its
  convention and the insensitivity claim), contact friction, tangential law;
* the **Θ series** ``docs/results/paper/experiments/series_fluvial.toml`` (OUT/series_fluvial/): Θ 0.1 … 0.4 with
  each tangential law on the same 100 d slab, 2 seeds, and ``series_fluvial_1181.toml`` (OUT/series_fluvial_1181/):
  the viscous law at the paper campaign's 1181 d points, compared with the campaign's spring fit (fit.json): the fitted μ_b and Θ_t of M* = (Θ − Θ_t)/μ_b
  (``postprocess.scaling.fit_threshold``) per law, the test of whether the law's shift of μ(z_r) carries into the
  load law's slope;
* the **numerics and domain knobs** of the fluvial trade (``benchmarks/trade.py``, run folders under
  ``runs/trade/fluvial``, read through its manifest, not rerun): slab length 50 … 1181 d, contact stiffness,
  dt, coupling interval, fluid grid, added mass, quasi-2D vs 3D, and the reference (400 d, the most accurate
  numerics).

Rows of runs whose folders are not on this machine are kept from the existing experiments.csv (the campaign
spans machines); ``--analyze-only`` reads nothing but that CSV. Each sweep archives its finished points in
``docs/results/paper/experiments/archive/<sweep>/`` (``--archive``; commit it), so a sweep stopped on one machine
continues on the next with the same command (the archived points are restored, not rerun).

Each setting's effect is its seed mean minus the baseline's (the same slab, length and duration), with the
standard error of the difference from the seeds' block errors; the table says which settings move μ(z_r) beyond
2σ and how far towards 0.63.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from postprocess.runs_table import read_table, write_table

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "docs" / "results" / "paper" / "experiments"
MODEL_SWEEP = EXPERIMENTS / "model_fluvial.toml"
SERIES_SWEEPS = {  # Θ series per tangential law: the fitted μ_b, Θ_t (source name -> sweep file)
    "series_fluvial": EXPERIMENTS / "series_fluvial.toml",            # both laws, 100 d, 2 seeds
    "series_fluvial_1181": EXPERIMENTS / "series_fluvial_1181.toml",  # viscous, the paper campaign's 1181 d points
}
SERIES_SWEEP = SERIES_SWEEPS["series_fluvial"]
SWEEPS = {"model_fluvial": MODEL_SWEEP, **SERIES_SWEEPS}  # what main() runs, in this order
CAMPAIGN_FIT = ROOT / "docs" / "results" / "paper" / "fit.json"  # the spring series at 1181 d (benchmarks/paper.py)
CAMPAIGN_GROUP = "fluvial_s2.65_Ga50_a0"
CSV_NAME = "experiments.csv"
TRADE_FOLDER = ROOT / "runs" / "trade" / "fluvial"  # benchmarks/trade.py --out runs/trade (its manifest)
TRADE_KNOBS = ("reference", "baseline", "length", "stiffness", "dt_fraction", "coupling_interval", "grid_dz",
               "switch", "dims")
PAPER_MU_B = 0.63
SIGMAS = 2.0  # an effect beyond this many standard errors is called a shift
COLUMNS = ("source", "experiment", "setting", "seed", "point", "length_d", "t_window", "Theta", "M_star",
           "M_star_err", "Q_star", "Q_star_err", "z_r", "mu_zr", "mu_zr_err", "P_zz_zr", "shear_zr", "Theta_f_zr",
           "mu_zr@zr_w0", "mu_zr@zr_w0.125", "mu_zr@zr_w0.5", "drift_ok", "dz_mu_paper")
ALTERNATIVE_RULES = ("mu_zr@zr_w0", "mu_zr@zr_w0.125", "mu_zr@zr_w0.5")  # postprocess.run_numbers.ZR_ESTIMATORS


def _finished(run_dir: Path) -> bool:
    """Finished in this folder (paper.py's rule: not interrupted, not only restored from the archive)."""
    from paper import finished_here

    return finished_here(run_dir)


def _row(run_dir: Path, source: str, experiment: str, setting: str, seed: int) -> dict:
    from demcouple.io.run_folder import open_run
    from postprocess.bed_friction import height_of_friction
    from postprocess.run_numbers import run_numbers

    numbers = run_numbers(run_dir)
    row = {k: numbers.get(k) for k in COLUMNS}
    run = open_run(run_dir)
    z_r = float(numbers["z_r"]) if numbers.get("z_r") is not None else math.nan
    row["dz_mu_paper"] = z_r - height_of_friction(run.profile_rows, PAPER_MU_B, z_r, float(run.summary["steady_from"]))
    row.update(source=source, experiment=experiment, setting=setting, seed=seed, point=run_dir.name)
    return row


def model_points(out: Path) -> list[tuple[Path, str, str, int]]:
    """(run folder, experiment, setting, seed) of the model sweep's points (experiment "baseline" when only the
    seed varies)."""
    from demcouple.sweep import load_sweep

    found = []
    for p in load_sweep(MODEL_SWEEP, []).points:
        changed = {k: v for k, v in p.values.items() if k != "run.seed"}
        experiment = ", ".join(k.split(".", 1)[1] for k in changed) or "baseline"
        setting = ", ".join(f"{v}" for v in changed.values()) or "default"
        found.append((out / "model_fluvial" / "points" / p.name, experiment, setting, int(p.values["run.seed"])))
    return found


def series_points(out: Path, name: str = "series_fluvial") -> list[tuple[Path, str, str, int]]:
    """(run folder, "tangential_law", law, seed) of the points of Θ series ``name`` (Θ is in each row)."""
    from demcouple.sweep import load_sweep

    return [(out / name / "points" / p.name, "tangential_law", p.scene.physics.tangential_law, p.scene.run.seed)
            for p in load_sweep(SERIES_SWEEPS[name], []).points]


def trade_points(folder: Path = TRADE_FOLDER) -> list[tuple[Path, str, str, int]]:
    """(run folder, knob, setting, seed) of the fluvial trade's points for the knobs in ``TRADE_KNOBS``."""
    manifest = folder / "trade_points.json"
    if not manifest.exists():
        return []
    points = json.loads(manifest.read_text())["points"]
    return [(folder / "points" / p["name"], p["knob"], str(p["setting"]), int(p["seed"])) for p in points
            if p["knob"] in TRADE_KNOBS and (p["knob"] != "switch" or "added_mass" in str(p["setting"]))]


def collect(out: Path, results: Path, say=print) -> list[dict]:
    """Rows of experiments.csv: the finished runs here (recomputed), the others kept from the existing file."""
    path = results / CSV_NAME
    rows = {(r["source"], r["point"]): r for r in read_rows(path)} if path.exists() else {}
    sources = [("model_fluvial", model_points(out))] + [(name, series_points(out, name)) for name in SERIES_SWEEPS]
    for source, points in sources + [("trade_fluvial", trade_points())]:
        for run_dir, experiment, setting, seed in points:
            if run_dir.exists() and _finished(run_dir):
                rows[(source, run_dir.name)] = _row(run_dir, source, experiment, setting, seed)
    write_rows(rows.values(), path)
    say(f"paper_experiments: {path}: {len(rows)} runs")
    return list(rows.values())


_KINDS = {"source": "str", "experiment": "str", "setting": "str", "point": "str", "seed": "int",
          "drift_ok": "bool"}


def write_rows(rows, path: Path) -> None:
    """experiments.csv: ``COLUMNS``, rows sorted by (source, experiment, setting, seed); runs_table's cells."""
    rows = sorted(rows, key=lambda r: (r["source"], r["experiment"], r["setting"], int(r["seed"])))
    write_table(rows, path, COLUMNS)


def read_rows(path: Path) -> list[dict]:
    return read_table(path, _KINDS)


def _mean(rows: list[dict], key: str) -> tuple[float, float]:
    """Seed mean of ``key`` and its standard error: the seeds' block errors combined (sqrt(sum err²)/n), or the
    seed scatter where that is larger (a bias between seeds beyond the block errors)."""
    nan = float("nan")
    kept = [r for r in rows if math.isfinite(r.get(key, nan))]
    vals = [r[key] for r in kept]
    if not vals:
        return nan, nan
    errs = [r.get(key + "_err", nan) for r in kept]
    n = len(vals)
    m = sum(vals) / n
    block = math.sqrt(sum(e * e for e in errs if math.isfinite(e))) / n if any(math.isfinite(e) for e in errs) \
        else float("nan")
    scatter = math.sqrt(sum((v - m) ** 2 for v in vals) / (n - 1) / n) if n >= 2 else float("nan")
    err = max((e for e in (block, scatter) if math.isfinite(e)), default=float("nan"))
    return m, err


def settings(rows: list[dict]) -> list[dict]:
    """One entry per (source, experiment, setting): the seed means, and the effect on μ(z_r) and M* against that
    source's baseline (model sweep: "baseline"; trade: its "baseline" knob, except the reference and the length
    rows, compared with the 100 d baseline all the same: the length row shows what the slab does)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if r["source"] in SERIES_SWEEPS:  # Θ series: fitted in ``series_fits``, not averaged over Θ here
            continue
        groups.setdefault((r["source"], r["experiment"], r["setting"]), []).append(r)
    out = []
    for (source, experiment, setting), rs in groups.items():
        e = {"source": source, "experiment": experiment, "setting": setting, "n_seeds": len(rs),
             "length_d": rs[0]["length_d"], "t_window": min(r["t_window"] for r in rs)}
        for key in ("mu_zr", "M_star", "Q_star", "z_r", "Theta_f_zr", "P_zz_zr", "dz_mu_paper"):
            e[key], e[key + "_err"] = _mean(rs, key)
        e["Pzz_over_M"] = e["P_zz_zr"] / e["M_star"] if e["M_star"] else float("nan")
        others = [r[k] for r in rs for k in ALTERNATIVE_RULES if math.isfinite(r[k])]
        e["mu_zr_rules"] = (min(others), max(others)) if others else (float("nan"), float("nan"))
        out.append(e)
    for e in out:
        base = next((b for b in out if b["source"] == e["source"] and b["experiment"] == "baseline"), None)
        for key in ("mu_zr", "M_star"):
            if base is None:
                e[f"d_{key}"] = e[f"d_{key}_err"] = float("nan")
            else:
                e[f"d_{key}"] = e[key] - base[key]
                e[f"d_{key}_err"] = math.hypot(e[key + "_err"], base[key + "_err"]) if e is not base else 0.0
    order = {"baseline": 0}
    return sorted(out, key=lambda e: (e["source"] != "model_fluvial", order.get(e["experiment"], 1), e["experiment"],
                                      _sort_value(e["setting"])))


def _sort_value(text: str):
    try:
        return (0, float(text), "")
    except ValueError:
        return (1, 0.0, text)


def _num(x: float, digits: int = 3) -> str:
    return "–" if not math.isfinite(x) else f"{x:.{digits}g}"


def _pm(x: float, err: float, digits: int = 3) -> str:
    if not math.isfinite(x):
        return "–"
    return f"{x:.{digits}f} ± {err:.{digits}f}" if math.isfinite(err) else f"{x:.{digits}f}"


def _verdict(e: dict) -> str:
    d, err = e["d_mu_zr"], e["d_mu_zr_err"]
    if e["experiment"] == "baseline" or not math.isfinite(d):
        return ""
    if not (math.isfinite(err) and err > 0) or abs(d) <= SIGMAS * err:
        return "no shift (within 2σ)"
    base = e["mu_zr"] - d
    towards = (base - e["mu_zr"]) / (base - PAPER_MU_B) if base != PAPER_MU_B else float("nan")
    where = f"{towards:.0%} of the way to 0.63" if towards > 0 else "away from 0.63"
    return f"shift {d / err:+.1f}σ ({where})"


def table(entries: list[dict]) -> str:
    head = ("| source | experiment | setting | seeds | slab [d] | window [t.u.] | μ(z_r) | Δμ vs baseline | "
            "μ(z_r) at the other z_r rules (range over rules, seeds) | M* | ΔM* vs baseline | P_zz(z_r)/M* | Θ_f(z_r) | z_r [d] "
            "| z_r − z(μ = 0.63) [d] | verdict |\n|" + "---|" * 16)
    lines = [head]
    for e in entries:
        est = "–".join(_num(v) for v in e["mu_zr_rules"])
        lines.append(f"| {e['source']} | {e['experiment']} | {e['setting']} | {e['n_seeds']} | {_num(e['length_d'], 4)} "
                     f"| {_num(e['t_window'], 3)} | {_pm(e['mu_zr'], e['mu_zr_err'])} | "
                     f"{_pm(e['d_mu_zr'], e['d_mu_zr_err'])} | {est} | {_pm(e['M_star'], e['M_star_err'])} | "
                     f"{_pm(e['d_M_star'], e['d_M_star_err'])} | {_num(e['Pzz_over_M'])} | "
                     f"{_pm(e['Theta_f_zr'], e['Theta_f_zr_err'])} | {_num(e['z_r'], 4)} | "
                     f"{_pm(e['dz_mu_paper'], e['dz_mu_paper_err'], 2)} | {_verdict(e)} |")
    return "\n".join(lines)


def series_fits(rows: list[dict], level: float = 0.95) -> list[dict]:
    """Per tangential law of the Θ series: μ_b and Θ_t of M* = (Θ − Θ_t)/μ_b (unweighted least squares,
    ``scaling.fit_threshold``: t-inverted μ_b interval, Fieller Θ_t interval), and μ(z_r) at each Θ."""
    from postprocess.scaling import fit_threshold

    laws: dict[tuple, list[dict]] = {}
    for r in rows:
        if r["source"] in SERIES_SWEEPS and math.isfinite(r["M_star"]):
            laws.setdefault((r["length_d"], r["setting"]), []).append(r)
    out = []
    for (length, law), rs in sorted(laws.items()):
        rs = sorted(rs, key=lambda r: r["Theta"])
        fit = fit_threshold([r["Theta"] for r in rs], [r["M_star"] for r in rs], level) if len(rs) >= 3 else None
        out.append({"law": law, "length_d": length, "n": len(rs), "fit": fit, "rows": rs})
    return out


def campaign_fit(path: Path = CAMPAIGN_FIT, group: str = CAMPAIGN_GROUP) -> dict | None:
    """The paper campaign's fit of the spring series at 1181 d (fit.json ``groups``), or None before it has one."""
    if not path.exists():
        return None
    return next((g for g in json.loads(path.read_text()).get("groups", []) if g.get("group") == group), None)


def series_table(fits: list[dict], campaign: dict | None = None) -> str:
    """The series fits, and the campaign's spring fit at 1181 d (``campaign_fit``) where it has one."""
    if not fits and campaign is None:
        return "(no Θ series run yet: `series_fluvial.toml`)"
    lines = ["| tangential law | slab [d] | runs | μ_b (95 % CI) | Θ_t (95 % CI) | μ(z_r) at Θ = … (seed mean) | "
             "Θ_f(z_r) at Θ = … |", "|---|---|---|---|---|---|---|"]
    for f in fits:
        fit = f["fit"]
        ci = lambda v: f"{v.value:.3f} [{v.ci_low:.3f}, {v.ci_high:.3f}]" if v is not None else "–"  # noqa: E731
        by_theta: dict[float, list[dict]] = {}
        for r in f["rows"]:
            by_theta.setdefault(r["Theta"], []).append(r)
        mu = ", ".join(f"{t:g}: {_pm(*_mean(rs, 'mu_zr'))}" for t, rs in by_theta.items())
        thf = ", ".join(f"{t:g}: {_num(_mean(rs, 'Theta_f_zr')[0])}" for t, rs in by_theta.items())
        lines.append(f"| {f['law']} | {_num(f['length_d'], 4)} | {f['n']} | {ci(fit.mu_b) if fit else '–'} | "
                     f"{ci(fit.Theta_t) if fit else '–'} | {mu} | {thf} |")
    if campaign is not None:
        num = lambda d: f"{d['value']:.3f} [{d['ci_low']:.3f}, {d['ci_high']:.3f}]" if d and d.get("value") is not None \
            else "–"  # noqa: E731
        lines.append(f"| spring (paper campaign, fit.json `{CAMPAIGN_GROUP}`) | 1181 | {campaign.get('n_runs', '–')} | "
                     f"{num(campaign.get('mu_b'))} | {num(campaign.get('Theta_t'))} | (runs.csv) | (runs.csv) |")
    return "\n".join(lines)


def series_figure(fits: list[dict], path: Path) -> Path:
    """M* against Θ per tangential law with its fitted load law, and the paper's slope 1/0.63 through each fit's Θ_t."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(5.0, 3.8))
    for k, f in enumerate(fits):
        c = f"C{k}"
        th = np.array([r["Theta"] for r in f["rows"]])
        m = np.array([r["M_star"] for r in f["rows"]])
        err = np.array([r["M_star_err"] for r in f["rows"]])
        ax.errorbar(th, m, yerr=np.where(np.isfinite(err), err, 0.0), fmt="o", color=c, ms=4, capsize=2,
                    label=f"{f['law']}, {_num(f['length_d'], 4)} d")
        if f["fit"] is not None:
            t_t, mu = f["fit"].Theta_t.value, f["fit"].mu_b.value
            x = np.linspace(t_t, th.max() * 1.05, 50)
            ax.plot(x, (x - t_t) / mu, color=c, lw=1.2,
                    label=f"{f['law']}, {_num(f['length_d'], 4)} d: μ_b = {mu:.2f}, Θ_t = {t_t:.3f}")
            ax.plot(x, (x - t_t) / PAPER_MU_B, color=c, lw=0.8, ls=":")
    ax.plot([], [], color="k", ls=":", lw=0.8, label="slope 1/0.63 (paper) through each Θ_t")
    ax.set_xlabel("Θ")
    ax.set_ylabel("M*")
    ax.set_title("s 2.65, Ga 50: M* = (Θ − Θ_t)/μ_b per tangential law", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def figure(entries: list[dict], path: Path) -> Path:
    """μ(z_r) per setting with its error bar, the paper's 0.63 and each source's baseline band."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 0.28 * len(entries) + 1.4))
    labels = []
    for k, e in enumerate(entries):
        color = "C0" if e["source"] == "model_fluvial" else "C1"
        ax.errorbar(e["mu_zr"], k, xerr=e["mu_zr_err"] if math.isfinite(e["mu_zr_err"]) else None, fmt="o",
                    color=color, ms=4, capsize=2)
        labels.append(f"{e['experiment']} = {e['setting']}" if e["experiment"] != "baseline"
                      else f"baseline ({e['source']}, {_num(e['length_d'], 4)} d)")
    for e in entries:
        if e["experiment"] == "baseline" and math.isfinite(e["mu_zr"]):
            ax.axvspan(e["mu_zr"] - SIGMAS * e["mu_zr_err"], e["mu_zr"] + SIGMAS * e["mu_zr_err"],
                       color="C0" if e["source"] == "model_fluvial" else "C1", alpha=0.12)
    ax.axvline(PAPER_MU_B, color="k", ls="--", lw=1, label="paper μ_b = 0.63")
    ax.set_yticks(range(len(entries)), labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("μ(z_r) = −P_zx/P_zz at the bed surface")
    ax.set_title("s 2.65, Ga 50, Θ 0.2: model sweep (blue), numerics and slab (orange)", fontsize=8)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def analyze(results: Path, say=print) -> None:
    path = results / CSV_NAME
    rows = read_rows(path) if path.exists() else []
    if not rows:
        say(f"paper_experiments: {path}: no finished run yet")
        return
    entries = settings(rows)
    (results / "experiments.md").write_text(
        "# Why μ_b differs: the decisive experiments (issue 14 item 4)\n\n"
        "Written by `benchmarks/paper_experiments.py --analyze-only` from `experiments.csv`; read "
        "`README.md` here for what each column means and what the table decides.\n\n" + table(entries) + "\n\n"
        "![mu_zr](mu_zr.png)\n\n## Θ series per tangential law (s 2.65, Ga 50; every run of a series in its fit)\n\n"
        + series_table(series_fits(rows), campaign_fit()) + "\n\n![series](series.png)\n")
    figure(entries, results / "mu_zr.png")
    series_figure(series_fits(rows), results / "series.png")
    say(f"paper_experiments: wrote {results / 'experiments.md'}, {results / 'mu_zr.png'}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "paper_experiments",
                    help="folder of the model sweep, OUT/model_fluvial/ (default runs/paper_experiments)")
    ap.add_argument("--results", type=Path, default=EXPERIMENTS, help="where experiments.csv/.md go")
    ap.add_argument("--workers", type=int, help="local cluster: worker processes (default: one per core)")
    ap.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:port)")
    ap.add_argument("--sweeps", nargs="+", choices=list(SWEEPS), default=list(SWEEPS),
                    help="which experiment sweeps to run (default: all; finished points are skipped)")
    ap.add_argument("--archive", type=Path, default=EXPERIMENTS / "archive",
                    help="sweep archive, one folder per sweep under it (default docs/results/paper/experiments/"
                         "archive; commit it): a finished point leaves its summary.json and scene there, and the same "
                         "command on a fresh clone restores it instead of running it (docs/sweeps.md)")
    ap.add_argument("--collect-only", action="store_true", help="only rebuild experiments.csv from run folders")
    ap.add_argument("--analyze-only", action="store_true", help="only the table and figure of experiments.csv")
    args = ap.parse_args(argv)
    from demcouple.sweep import SweepError, load_sweep, run_sweep

    status = 0
    if not (args.collect_only or args.analyze_only):
        for name in args.sweeps:
            try:
                sweep = load_sweep(SWEEPS[name], [])
            except SweepError as exc:
                print(f"paper_experiments: {exc}", file=sys.stderr)
                return 2
            result = run_sweep(sweep, args.out / name, scheduler=args.scheduler, workers=args.workers,
                               analysis=False, archive=args.archive.resolve() / name)
            status = 3 if result.failed else status
    if not args.analyze_only:
        collect(args.out.resolve(), args.results)
    analyze(args.results)
    return status


if __name__ == "__main__":
    from demcouple.signals import main_stopping_points

    sys.exit(main_stopping_points(main, name="paper_experiments"))
