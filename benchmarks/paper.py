"""The paper's result reproduced (issue 14): the sweeps of docs/results/paper/sweeps/, their per-run numbers, the
fits, the comparison with measurements and the report, in docs/results/paper/.

    .venv/bin/python benchmarks/paper.py --out runs/paper                         # every sweep, then the analysis
    .venv/bin/python benchmarks/paper.py --out runs/paper --sweeps fluvial_s2.65  # one sweep
    .venv/bin/python benchmarks/paper.py --out runs/paper --dry-run               # the points and their cost
    .venv/bin/python benchmarks/paper.py --out runs/paper --analyze-only          # runs.csv -> fit.json, report, figures
    .venv/bin/python benchmarks/paper.py --pilot                                  # tiny slabs: docs/results/paper/pilot
    .venv/bin/python benchmarks/paper.py --out runs/paper --sweeps A B --side-by-side   # A and B at once

Each sweep file ``docs/results/paper/sweeps/<name>.toml`` runs as an ordinary sweep (``demcouple/sweep/``,
docs/sweeps.md) into OUT/<name>/ with ``--archive docs/results/paper/archive/<name>``: every finished point leaves
its summary.json and scene.resolved.toml there (a continuation series also the checkpoint its successor needs),
so the campaign spans sessions and machines (commit that folder; the same command on a fresh clone restores the
archived points and runs only the rest). Stop it with Ctrl-C (or SIGTERM to its process group) and start the
same command again: finished points are skipped, interrupted ones resume from their checkpoints.

The sweeps run one after another on all the workers, or with ``--side-by-side`` at the same time, each in a child
process (``--run-only``) with one worker per independent series (``independent_series``, ``plan_launch``), so that
sweeps that are one continuation series each do not leave cores idle.

After the sweeps (and with ``--collect-only``) every point finished in OUT gets its row in
``docs/results/paper/runs.csv`` (``postprocess.run_numbers``: summary numbers, the drift between the halves of
the averaging window, M* per z_r estimator) and its Fig. 2 profile ``docs/results/paper/profiles/<sweep>/<point>.csv``
(``postprocess.paper_profiles``: phi, D^c-up*, D^c-down* of the on-the-fly profiles over the window); rows and
profiles of points that are only archived here (run elsewhere) are kept as they are. ``--analyze-only`` reads
nothing but runs.csv, those profiles (Fig. 2, a_c, b_c) and the shipped measurements, so the committed fit.json
is reproducible from the committed runs.csv (tests/test_paper_results.py).
"""
from __future__ import annotations

import argparse
import collections
import csv
import json
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results" / "paper"
SWEEPS = RESULTS / "sweeps"
ARCHIVE = RESULTS / "archive"
RUNS_CSV = "runs.csv"
PROFILES = "profiles"  # <results>/profiles/<sweep>/<point>.csv: Fig. 2's run profiles, written at collect time
# issue 14 item 2: z_r against averaging time and samples for one fluvial and one aeolian run (sweep -> point)
ZR_CONVERGENCE_POINTS = {"fluvial_s2.65": "Theta=0.2_Ga=50.0_slope_deg=0.0", "aeolian_s2000": "Theta=0.05_Ga=5.0"}
# --pilot: the same sweeps on tiny slabs for a few time units (minutes on 2 cores): proves the pipeline end to end
# and gives tests/test_paper_results.py a committed runs.csv -> fit.json to recompute; its numbers describe 20 d
# slabs far from steady transport, NOT the paper's result
PILOT_SET = ["domain.length=20.0", "domain.bed_layers=4.0", "run.profile_interval=0.25", "run.snapshot_interval=0.0",
             "run.vtk_interval=0.0"]
PILOT_DURATION = {"fluvial_s2.65": 8.0, "aeolian_s2000": 3.0, "intermediate_s100_Ga10": 3.0}
PILOT_STATUS = ("**Pilot**: 20 d slabs run for a few time units, far from steady transport: these numbers prove the "
                "pipeline (and give tests/test_paper_results.py a committed runs.csv -> fit.json), they are NOT "
                "the paper's result.")
COST_RATE = 5e-7  # [s per particle-step] one core, the fluvial trade baseline (docs/results/trade/): --dry-run


def measured_rate(folder: Path | None) -> tuple[float, str]:
    """Wall seconds per particle-step on one core: the median over the finished points archived in ``folder``
    (their summary.json: wall_seconds / (steps x n_particles)), else ``COST_RATE``; and where it comes from."""
    rates = []
    for path in sorted(folder.glob("*/summary.json")) if folder is not None and folder.is_dir() else []:
        try:
            s = json.loads(path.read_text())
            rates.append(float(s["wall_seconds"]) / (float(s["steps"]) * float(s["n_particles"])))
        except (OSError, ValueError, KeyError, TypeError, ZeroDivisionError):
            continue
    if not rates:
        return COST_RATE, "the default rate"
    import statistics

    return float(statistics.median(rates)), f"the median of {len(rates)} archived points of this sweep"


def git_commit() -> str:
    from trade import git_commit as commit  # the one "commit + dirty(demcouple/)" rule of the benchmarks

    return commit()


def sweep_files(names: list[str] | None) -> dict[str, Path]:
    files = {p.stem: p for p in sorted(SWEEPS.glob("*.toml"))}
    if names:
        unknown = [n for n in names if n not in files]
        if unknown:
            raise ValueError(f"paper: --sweeps {' '.join(unknown)}: no such sweep file in {SWEEPS} "
                             f"(choose from: {', '.join(files)})")
        files = {n: files[n] for n in names}
    return files


def finished_here(run_dir: Path) -> bool:
    """A run that finished in this folder (the sweep engine's rule; an interrupted run is not, nor a point only
    restored from the archive: its run.h5 is on another machine)."""
    from demcouple import load_scene
    from demcouple.sweep import archive as archive_files
    from demcouple.sweep.tasks import _read_summary, finished

    if not (run_dir / "run.h5").exists() or archive_files.is_restored(run_dir):
        return False
    return finished(_read_summary(run_dir), load_scene(run_dir / "scene.resolved.toml"))


def collect(out: Path, names: dict[str, Path], results: Path, say=print) -> list[dict]:
    """Rows of runs.csv: the points finished in OUT (recomputed), the others kept from the existing runs.csv."""
    from postprocess import paper_fit
    from postprocess.run_numbers import run_numbers

    path = results / RUNS_CSV
    rows = {(r["sweep"], r["point"]): r for r in (paper_fit.read_runs_csv(path) if path.exists() else [])}
    for name in names:
        points = out / name / "points"
        for run_dir in sorted(points.glob("*")) if points.exists() else []:
            if not finished_here(run_dir):
                continue
            row = run_numbers(run_dir)
            row["group"] = paper_fit.group_label(row["s"], row["Ga"], row["alpha_deg"])
            row["sweep"] = name
            rows[(name, row["point"])] = row
            run_profile(run_dir, name, results / PROFILES, say)
            if ZR_CONVERGENCE_POINTS.get(name) == run_dir.name:
                zr_convergence(run_dir, results / "zr_convergence", f"{name}_{run_dir.name}", say)
    paper_fit.write_runs_csv(rows.values(), path)
    say(f"paper: {path}: {len(rows)} runs")
    return list(rows.values())


def run_profile(run_dir: Path, sweep: str, folder: Path, say=print) -> None:
    """Fig. 2's profile of one finished run, ``folder/<sweep>/<point>.csv`` (``postprocess.paper_profiles``); a
    run without on-the-fly rows in its window gets none (an old file of that point is removed)."""
    from postprocess import paper_profiles

    target = paper_profiles.profile_path(folder, sweep, run_dir.name)
    profile = paper_profiles.profile_from_run(run_dir, sweep)
    if profile is None:
        target.unlink(missing_ok=True)
        say(f"paper: {run_dir}: no on-the-fly profiles in the window, no Fig. 2 profile")
        return
    paper_profiles.write_profile(profile, target)


def zr_convergence(run_dir: Path, folder: Path, label: str, say=print) -> None:
    """Issue 14 item 2: zr_convergence/<label>.csv and .png of one run."""
    from demcouple import open_run
    from postprocess import zr_convergence as zc

    run = open_run(run_dir)
    s, rows = run.summary, run.profile_rows
    if rows is None:
        say(f"paper: {run_dir}: no on-the-fly profiles, no z_r convergence table")
        return
    table = zc.convergence_table(rows, s["steady_from"], s["t_end"])
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"{label}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=zc.COLUMNS)
        w.writeheader()
        w.writerows(table)
    zc.plot(table, folder / f"{label}.png", title=f"z_r convergence: {label}")
    (folder / f"{label}.json").write_text(json.dumps(zc.spread(table), indent=1))
    say(f"paper: wrote {folder / label}.csv/.png/.json")


def dem_at_measurements(rows: list[dict]) -> tuple[dict, dict[str, dict]]:
    """({(s, Ga, Theta, slope_deg): (Q*, err)} of the runs at measured conditions (the measurements_* sweeps) with
    the default model, {model variant: the same} of those with other model choices (``runs_table.model_variant``)."""
    from postprocess.runs_table import model_variant

    default: dict = {}
    variants: dict[str, dict] = {}
    for r in rows:
        if str(r.get("sweep", "")).startswith("measurements_"):
            label = model_variant(r)
            (variants.setdefault(label, {}) if label else default)[(r["s"], r["Ga"], r["Theta"], r["alpha_deg"])] = \
                (r["Q_star"], r["Q_star_err"])
    return default, variants


def _at_measured_conditions(row: dict) -> bool:
    return str(row.get("sweep", "")).startswith("measurements_")


def fit_rows(rows: list[dict], min_runs: int | None = None) -> list[dict]:
    """The rows the fit takes (``paper_fit.fit_paper_models``: the default model at fit.json's top level, each
    model variant on its own): those not at measured conditions (the measurements_* sweeps), and of those at
    measured conditions the Theta series: the runs of one sweep, one (s, Ga, slope) and one model that number at
    least ``min_runs`` (default ``paper_fit.MIN_RUNS``), a group of the law like any other. The Creyssels et al.
    (2009) series (s = 2041, Ga = 35.5, six Theta) is the paper's aeolian Ga ~ 35 group of issue 14 item 1; the
    flume points (one run per measured condition) are tests of the law, never fitted. Their z_r-dependent numbers
    are those of the fit's z_r rule (``paper_fit.with_main_rule``)."""
    from postprocess.paper_fit import MIN_RUNS, group_label, with_main_rule
    from postprocess.runs_table import model_variant

    least = MIN_RUNS if min_runs is None else min_runs
    series = lambda r: (r.get("sweep"), group_label(r["s"], r["Ga"], r["alpha_deg"]), model_variant(r))  # noqa
    sizes = collections.Counter(series(r) for r in rows if _at_measured_conditions(r))
    return with_main_rule([r for r in rows if not _at_measured_conditions(r) or sizes[series(r)] >= least])


def measurement_table(rows: list[dict]) -> list[dict]:
    """measurements.csv's rows: every shipped measurement with the DEM runs at its conditions (``Q_star_dem``: the
    default model; ``Q_star_dem@<variant>``: the others)."""
    from postprocess import measurements

    ms = [m for name in measurements.DATASETS for m in measurements.load_dataset(name)]
    default, variants = dem_at_measurements(rows)
    return measurements.measurements_table(ms, default, dem_variants=variants)


def analyze(results: Path, source: str = "", status: str = "", say=print) -> None:
    """fit.json, measurements.csv, report.md and the figures from runs.csv and the run profiles of
    ``results/profiles`` (those of points in runs.csv; nothing else)."""
    from postprocess import measurements, paper_fit, paper_profiles, paper_report
    from postprocess.runs_table import model_variant

    path = results / RUNS_CSV
    rows = paper_fit.read_runs_csv(path) if path.exists() else []
    if not rows:
        say(f"paper: {path}: no finished run yet: nothing to fit (run the sweeps first)")
    fitted = fit_rows(rows)
    fit = paper_fit.fit_paper_models(fitted)
    law_rows = [r for r in fitted if not model_variant(r)]  # Figs. 1-4, S1-S3: the default model's runs
    variant_rows = [r for r in fitted if model_variant(r)]
    paper_fit.write_fit_json(fit, results / "fit.json")
    table = measurement_table(rows)
    measurements.write_measurements_csv(table, results / "measurements.csv")
    summary = measurements.dataset_summary(table)
    known = {(r.get("sweep"), r.get("point")) for r in law_rows}
    profiles = [p for p in paper_profiles.read_profiles(results / PROFILES) if (p.sweep, p.point) in known]
    collapses = paper_report.group_collapses(profiles)
    figures = [paper_report.fig3(table, results / "fig3.png"),
               paper_report.fig2(collapses, results / "fig2.png", rows=law_rows),
               paper_report.figS2(law_rows, results / "figS2.png")]
    if fit["groups"]:
        figures += [paper_report.fig1(law_rows, fit, results / "fig1.png"),
                    paper_report.figS1(law_rows, fit, results / "figS1.png"),
                    paper_report.fig4(law_rows, fit, table, results / "fig4.png"),
                    paper_report.figS3(law_rows, fit, results / "figS3.png")]
    if fit["model_variants"]:
        figures.append(paper_report.model_variants_figure(law_rows, variant_rows, fit, results / "model_variants.png"))
    sections = (paper_report.figures_section(sorted(p.name for p in figures))
                + paper_report.dissipation_section(paper_report.dissipation_numbers(law_rows, fit, collapses),
                                                   len(profiles))
                + paper_report.slope_section(paper_report.slope_tests(law_rows, fit))
                + paper_report.estimator_section(fit)
                + paper_report.model_variants_section(fit, law_rows, variant_rows))
    written = [results / "fit.json", results / "measurements.csv"] + figures
    text = paper_report.report(fit, law_rows, table, summary, measurements.THRESHOLDS, source, status, sections)
    (results / "report.md").write_text(text)
    written.append(results / "report.md")
    for p in written:
        say(f"paper: wrote {p}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="folder of the sweeps, OUT/<sweep>/ (default runs/paper, pilot: "
                                             "runs/paper_pilot)")
    ap.add_argument("--pilot", action="store_true", help="tiny slabs, a few time units (PILOT_SET): results to "
                                                          "docs/results/paper/pilot, no archive")
    ap.add_argument("--sweeps", nargs="+", help="only these sweep files (names without .toml; default: all)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="scene key for every point (as demcouple sweep --set; a changed scene is a new point)")
    ap.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:port)")
    ap.add_argument("--workers", type=int, help="local cluster: worker processes (default: one per core)")
    ap.add_argument("--results", type=Path, help="where runs.csv, fit.json, report.md go (default "
                                                 "docs/results/paper, pilot: docs/results/paper/pilot)")
    ap.add_argument("--archive", type=Path, help="sweep archive, one folder per sweep under it (default "
                                                 "docs/results/paper/archive; the pilot archives nothing)")
    ap.add_argument("--side-by-side", action="store_true",
                    help="run the named sweeps at the same time, each in a process of its own with one local worker "
                         "per independent series, as long as free cores (--workers, default: one per core) last; "
                         "then collect and analyze once (a sweep that is one continuation series keeps one core busy)")
    ap.add_argument("--run-only", action="store_true", help=argparse.SUPPRESS)  # --side-by-side's child processes
    ap.add_argument("--dry-run", action="store_true", help="list the points and their cost, run nothing")
    ap.add_argument("--collect-only", action="store_true", help="only rebuild runs.csv from OUT, then analyze")
    ap.add_argument("--analyze-only", action="store_true", help="only the analysis of runs.csv")
    ap.add_argument("--zr-convergence", nargs=2, metavar=("RUN_DIR", "LABEL"),
                    help="only the z_r convergence table of one finished run folder (any run, e.g. a trade point "
                         "while its sweep's own point has not run): RESULTS/zr_convergence/LABEL.csv/.png/.json")
    args = ap.parse_args(argv)
    if args.zr_convergence:
        run_dir, label = Path(args.zr_convergence[0]), args.zr_convergence[1]
        if not (run_dir / "summary.json").exists():
            print(f"paper: --zr-convergence {run_dir}: no finished run there (no summary.json); give a run folder",
                  file=sys.stderr)
            return 2
        zr_convergence(run_dir, (args.results or RESULTS).resolve() / "zr_convergence", label)
        return 0
    try:
        names = sweep_files(args.sweeps)
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    out = (args.out or ROOT / "runs" / ("paper_pilot" if args.pilot else "paper")).resolve()
    results = (args.results or (RESULTS / "pilot" if args.pilot else RESULTS)).resolve()
    archive = args.archive or (None if args.pilot else ARCHIVE)
    results.mkdir(parents=True, exist_ok=True)
    from demcouple.sweep import SweepError, load_sweep, run_sweep

    status = 0
    if args.side_by_side and not (args.analyze_only or args.collect_only or args.dry_run):
        try:
            sweeps = {name: load_sweep(path, (PILOT_SET + [f"run.duration={PILOT_DURATION.get(name, 3.0)}"]
                                              if args.pilot else []) + args.overrides) for name, path in names.items()}
        except SweepError as exc:
            print(f"paper: {exc}", file=sys.stderr)
            return 2
        status = run_side_by_side({n: independent_series(sw) for n, sw in sweeps.items()}, args, out, results)
    elif not (args.analyze_only or args.collect_only):
        for name, path in names.items():
            try:
                pilot = PILOT_SET + [f"run.duration={PILOT_DURATION.get(name, 3.0)}"] if args.pilot else []
                sweep = load_sweep(path, pilot + args.overrides)
            except SweepError as exc:
                print(f"paper: {exc}", file=sys.stderr)
                return 2
            if args.dry_run:
                total = 0.0
                for p in sweep.points:
                    steps = p.scene.domain.n_particles_resolved * p.scene.run.duration / p.scene.dt
                    total += steps
                    print(f"  {name:>24} {p.name:<40} {steps:.3g} particle-steps")
                rate, source = measured_rate(None if archive is None else archive.resolve() / name)
                left = sum(p.scene.domain.n_particles_resolved * p.scene.run.duration / p.scene.dt
                           for p in sweep.points
                           if archive is None or not (archive.resolve() / name / p.name / "summary.json").exists())
                print(f"paper: {name}: {len(sweep.points)} points, {total:.3g} particle-steps, "
                      f"~{total * rate / 3600:.3g} core-hours at {rate:.2g} s per particle-step ({source}); "
                      f"not archived yet: {left:.3g}, ~{left * rate / 3600:.3g} core-hours")
                continue
            result = run_sweep(sweep, out / name, scheduler=args.scheduler, workers=args.workers, analysis=False,
                               archive=None if archive is None else archive.resolve() / name)
            print(f"paper: {name}: {len(result.done) + len(result.skipped)} points finished, "
                  f"{len(result.failed)} failed, {len(result.interrupted)} interrupted", flush=True)
            if result.failed:
                status = 3
        if args.dry_run:
            return status
    if args.run_only:
        return status
    if not args.analyze_only:
        collect(out, names, results)
    command = "python benchmarks/paper.py " + " ".join(shlex.quote(a) for a in (argv if argv is not None
                                                                                 else sys.argv[1:]))
    status_line = PILOT_STATUS if args.pilot else ""
    analyze(results, source=f"{git_commit()}, {command}", status=status_line)
    return status


def independent_series(sweep) -> int:
    """How many of a sweep's points could run at once: its continuation series (``[sweep] continue_along``), or
    every point where there is none."""
    return sum(1 for p in sweep.points if p.previous is None)


def plan_launch(pending: list[tuple[str, int]], free: int) -> tuple[str, int] | None:
    """The next sweep to start and its workers, or None while no core is ``free``: the first of ``pending``
    ((name, independent series), in order), on as many workers as it has series or as there are free cores
    (greedy: a core never idles while a sweep waits)."""
    if not pending or free < 1:
        return None
    name, series = pending[0]
    return name, max(1, min(series, free))


def run_side_by_side(series: dict[str, int], args, out: Path, results: Path, poll: float = 2.0) -> int:
    """``--side-by-side``: each sweep in a child ``paper.py --run-only`` process with ``plan_launch``'s workers
    (with ``--scheduler`` all at once, on that cluster's workers); returns the largest child exit status. A signal
    (``demcouple.signals.Interrupted``) is passed on to the children, which stop their points at a checkpoint,
    and raised again once they have ended."""
    import os
    import signal
    import subprocess
    import time

    from demcouple.signals import Interrupted
    from demcouple.sweep import default_workers
    from demcouple.sweep.engine import STOP_GRACE

    cores = args.workers or default_workers()
    pending = list(series.items())
    running: dict[str, tuple[subprocess.Popen, int]] = {}
    status = 0

    def command(name: str, workers: int) -> list[str]:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--out", str(out), "--sweeps", name, "--run-only",
               "--results", str(results)]
        cmd += ["--scheduler", args.scheduler] if args.scheduler else ["--workers", str(workers)]
        cmd += ["--pilot"] if args.pilot else []
        cmd += ["--archive", str(args.archive)] if args.archive else []
        for o in args.overrides:
            cmd += ["--set", o]
        return cmd

    try:
        while pending or running:
            for name, (proc, _) in list(running.items()):
                if proc.poll() is not None:
                    status = max(status, proc.returncode)
                    del running[name]
            while pending:
                free = cores - sum(k for _, k in running.values())
                pick = (pending[0][0], 1) if args.scheduler else plan_launch(pending, free)
                if pick is None:
                    break
                pending = [p for p in pending if p[0] != pick[0]]
                print(f"paper: {pick[0]}: started side by side on {pick[1]} worker(s) "
                      f"({len(pending)} sweep(s) waiting)", flush=True)
                # a session of its own: a signal reaches a child once, from here (a Ctrl-C in the terminal would
                # reach it too, and a second signal makes a sweep leave without waiting for its checkpoints)
                running[pick[0]] = (subprocess.Popen(command(*pick), start_new_session=True), pick[1])
            time.sleep(poll)
    except Interrupted as exc:
        sig = getattr(signal, exc.reason, signal.SIGTERM)
        for proc, _ in running.values():
            if proc.poll() is None:
                try:
                    os.kill(proc.pid, sig)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + STOP_GRACE + 30.0
        for proc, _ in running.values():
            try:
                proc.wait(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
        raise
    return status


if __name__ == "__main__":
    from demcouple.signals import main_stopping_points

    sys.exit(main_stopping_points(main, name="paper"))
