"""``demcouple sweep SWEEP.toml --out DIR [--archive ARCHIVE [--restore-only]] [--scheduler ADDRESS] [--workers N]
[--set k=v ...]``.

Exit status: 0 every point finished (and the analysis ran, unless --no-analysis); 2 bad input (the sweep file,
an override, the options, a scheduler that cannot be reached: one line naming the key, nothing run); 3 some
points failed or the analysis failed (the others finished; reasons in sweep.csv and on stderr); 130/143
interrupted by SIGINT/SIGTERM (the running points were asked to stop at a checkpoint: run the same command again
to resume).
"""
from __future__ import annotations

import sys

EXIT_BAD_INPUT = 2
EXIT_SOME_FAILED = 3

__all__ = ["add_parser", "cmd_sweep"]


def add_parser(subparsers):
    """Add the ``sweep`` command to the ``demcouple`` sub-command parsers; returns its parser."""
    s = subparsers.add_parser(
        "sweep", help="run a sweep of scenes on Dask (a local cluster or a scheduler); see docs/sweeps.md",
        description="Run every point of SWEEP.toml (a base scene and a grid or list over scene keys) as a run "
                    "folder DIR/points/<name>, write DIR/sweep.csv as points finish and DIR/analysis at the end. "
                    "Finished points are skipped and interrupted ones resume: start the same command again.")
    s.add_argument("sweep", metavar="SWEEP.toml", help="sweep file (docs/sweeps.md)")
    s.add_argument("--out", required=True, metavar="DIR", help="sweep folder (created; reused to resume)")
    s.add_argument("--archive", metavar="ARCHIVE",
                   help="keep each finished point's summary.json and scene.resolved.toml (and a checkpoint a "
                        "series still needs) in ARCHIVE/<name>/ (small: commit it); points found there are "
                        "restored, not run (a fresh clone continues the campaign)")
    s.add_argument("--restore-only", action="store_true",
                   help="with --archive: restore the archived points, run none (the table and the analysis of "
                        "what the archive holds)")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://host:8786 (default: a local cluster)")
    s.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the local cluster, one thread each (default: one per core)")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key for every point, e.g. --set run.duration=50 (repeatable)")
    s.add_argument("--no-analysis", action="store_true", help="do not run the analysis at the end")
    s.add_argument("--quiet", action="store_true", help="no progress lines")
    s.set_defaults(func=cmd_sweep)
    return s


def _error(message: str) -> int:
    print(f"demcouple: error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def cmd_sweep(args) -> int:
    """Load and validate the sweep file, run it, say what happened; returns the exit status (module docstring)."""
    from pathlib import Path

    from demcouple.sweep.engine import run_sweep
    from demcouple.sweep.spec import SweepError, load_sweep

    if args.workers is not None and args.workers < 1:
        return _error(f"--workers {args.workers}: give at least 1 worker process")
    if args.workers is not None and args.scheduler:
        return _error("--workers applies to the local cluster only; with --scheduler the cluster has its workers")
    if args.restore_only and args.archive is None:
        return _error("--restore-only restores from an archive: give --archive ARCHIVE")
    try:
        sweep = load_sweep(args.sweep, args.set)
    except SweepError as exc:
        return _error(f"{args.sweep}: {exc}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return _error(f"--out {out}: not a folder")
    try:
        import distributed  # noqa: F401
    except ImportError:
        return _error("demcouple sweep needs dask.distributed: pip install 'dask[distributed]'")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return _error(f"--out {out}: cannot create the sweep folder ({exc.strerror or exc})")
    if args.archive is not None and Path(args.archive).exists() and not Path(args.archive).is_dir():
        return _error(f"--archive {args.archive}: not a folder")
    try:
        result = run_sweep(sweep, out, scheduler=args.scheduler, workers=args.workers,
                           analysis=not args.no_analysis, progress=None if args.quiet else sys.stderr,
                           archive=args.archive, restore_only=args.restore_only)
    except SweepError as exc:  # the scheduler cannot be reached
        return _error(str(exc))
    failed = result.failed + result.interrupted
    n = len(sweep.points)
    print(f"{result.n_finished} of {n} points finished ({len(result.skipped)} skipped as finished before), {len(failed)} failed"
          + (f", {len(result.restored)} restored from the archive" if result.restored else "")
          + (f", {len(result.not_run)} not run (--restore-only)" if result.not_run else "")
          + f"; table {out / 'sweep.csv'}"
          + (f", analysis {out / 'analysis'}" if result.analysis is True else ""))
    for name in failed:
        print(f"  {name}: {result.rows[name].get('reason', '')}", file=sys.stderr)
    if failed or (result.analysis not in (None, True) and result.analysis != "no finished point"):
        return EXIT_SOME_FAILED
    return 0
