"""Command line: ``demcouple run | analyze | law | check``.

Exit status (README, "Exit status"): 0 done; 1 a failure inside the program (one line on stderr says what failed
and where the full traceback is: ``DIR/run.log``, or a file in the temporary directory before a run folder
exists); 2 bad input (scene, run folder, checkpoint); 3 the run left what the model covers or the fluid solver
failed (outputs so far intact and resumable); 130/143 interrupted by SIGINT/SIGTERM: after a checkpoint (resume
with ``--resume DIR``), or during bed settling (nothing cached, nothing to resume).
"""
from __future__ import annotations

import argparse
import logging
import signal
import sys
import tempfile
import traceback
from pathlib import Path

from demcouple.signals import EXIT_SIGNAL, Interrupted, raise_on_signals  # EXIT_SIGNAL: part of this module's API

EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 3


def _error(message: str, status: int = EXIT_BAD_INPUT) -> int:
    print(f"demcouple: error: {message}", file=sys.stderr)
    return status


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _internal_error(exc: BaseException, what: str) -> int:
    """One line on stderr (what failed, where the traceback is); the traceback into run.log (exit 1).

    Before a run folder's log exists the traceback goes to a file in the temporary directory.
    """
    run_logs = [h for h in logging.getLogger().handlers if isinstance(h, logging.FileHandler)]
    if run_logs:
        where = run_logs[0].baseFilename
        logging.getLogger("demcouple").error("%s failed", what, exc_info=exc,
                                             extra={"stderr": False})
    else:
        with tempfile.NamedTemporaryFile("w", prefix="demcouple-traceback-", suffix=".log", delete=False) as f:
            traceback.print_exception(exc, file=f)
            where = f.name
    print(f"demcouple: error: {what} failed ({_one_line(exc)}); full traceback in {where}", file=sys.stderr)
    return EXIT_FAILURE


class _StderrFilter(logging.Filter):
    """Records marked ``extra={"stderr": False}`` go to run.log only."""

    def filter(self, record: logging.LogRecord) -> bool:
        return getattr(record, "stderr", True)


class _StopRequest:
    """Signal handler: records the first SIGINT/SIGTERM in an ``api.StopRequest`` (forwarded to the simulation once
    there is one)."""

    def __init__(self):
        from demcouple.api import StopRequest

        self.request = StopRequest()

    def __call__(self, signum, frame) -> None:
        self.request.request(signal.Signals(signum).name)


def _setup_logging(run_dir: Path, quiet: bool) -> None:
    root = logging.getLogger()
    root.setLevel(logging.INFO)
    for h in list(root.handlers):
        root.removeHandler(h)
    fh = logging.FileHandler(run_dir / "run.log")
    fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: %(message)s"))
    root.addHandler(fh)
    sh = logging.StreamHandler(sys.stderr)
    sh.setLevel(logging.WARNING if quiet else logging.INFO)
    sh.setFormatter(logging.Formatter("%(message)s"))
    sh.addFilter(_StderrFilter())
    root.addHandler(sh)


def cmd_run(args) -> int:
    from demcouple.scene import SceneError, load_scene

    resume = args.resume is not None
    if resume:
        out = Path(args.resume)
        if args.scene is not None:
            return _error("give either SCENE or --resume DIR (a resumed run uses DIR/scene.resolved.toml)")
        scene_path = out / "scene.resolved.toml"
        if not scene_path.exists():
            return _error(f"{out} has no scene.resolved.toml: not a demcouple run folder")
        bad = [o for o in args.set if not o.startswith("run.")]
        if bad:
            return _error(f"--set {bad[0]}: a resumed run may only change [run] keys (e.g. run.duration)")
        if getattr(args, "from_run", None) is not None:
            return _error("give either --resume DIR or --from RUN_DIR (a resumed run continues its own checkpoint)")
    else:
        if args.scene is None or args.out is None:
            return _error("'demcouple run' needs SCENE and --out DIR (or --resume DIR)")
        out, scene_path = Path(args.out), Path(args.scene)
    try:
        scene = load_scene(scene_path, args.set)
        if args.fluid:
            scene = scene.replace(fluid={"backend": args.fluid})
    except SceneError as exc:
        return _error(str(exc))
    except FileNotFoundError:
        return _error(f"{scene_path}: no such scene file")
    return _run(scene, out, resume, args)


def _run(scene, out: Path, resume: bool, args) -> int:
    """``api.run`` with the signals caught; every exit path says why on stderr (module docstring: exit status)."""
    from demcouple.api import RunFolderError, RunInterrupted
    from demcouple.api import run as api_run

    stop = _StopRequest()
    old = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    stage = ["preparing the run folder"]  # what is being done, for the one-line message of an unexpected failure
    log = logging.getLogger("demcouple")
    try:
        summary = api_run(scene, out, resume=resume, progress=not args.quiet, force=args.force, stop=stop.request,
                          on_folder=lambda folder: _setup_logging(folder, args.quiet), stage=stage,
                          from_run=getattr(args, "from_run", None))
    except RunFolderError as exc:
        return _error(str(exc) if exc.exists else f"--out {exc}")
    except RunInterrupted as exc:
        if exc.settling:
            log.warning("%s; nothing was cached and the run has not started (nothing to resume): start it again "
                        "with --force", exc)
        else:
            log.warning("interrupted by %s at t = %.3f; checkpoint written: resume with 'demcouple run --resume %s'",
                        exc.reason, exc.time, out)
        return EXIT_SIGNAL[exc.reason]
    except Exception as exc:
        return _run_failure(exc, stage[0], log)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    _print_summary(summary, out)
    return 0


def _run_failure(exc: Exception, stage: str, log) -> int:
    """Exit status and one line for an exception out of ``api.run`` (module docstring)."""
    from demcouple.scene import SceneError

    name = type(exc).__name__
    if isinstance(exc, SceneError) or name in ("CheckpointError", "RunFileError"):
        return _error(str(exc))
    if name == "SimulationError":
        logging.getLogger("demcouple").error("%s", exc)
        return EXIT_RUN_FAILED
    if _fluid_error(exc, log) == EXIT_RUN_FAILED:
        return EXIT_RUN_FAILED
    return _internal_error(exc, stage)


def _fluid_error(exc, log) -> int:
    """Map fluid-backend failures to a clear message and exit status 3 (1 = not a fluid error)."""
    name = type(exc).__name__
    if name in ("OpenFOAMNotFoundError", "OpenFOAMSolverError", "OpenFOAMTimeoutError", "FluidSolverError"):
        log.error("fluid solver: %s", exc)
        tail = getattr(exc, "log_tail", None)
        if tail:
            log.error("last lines of the solver log:\n%s", tail if isinstance(tail, str) else "\n".join(tail))
        log.error("the grain state and outputs up to the last checkpoint are intact; fix the cause and resume "
                  "with --resume")
        return EXIT_RUN_FAILED
    return EXIT_FAILURE


def _print_summary(summary: dict, out: Path) -> None:
    def pm(key):
        return f"{summary[key]:.4g} +- {summary.get(key + '_err', float('nan')):.2g}"

    steady = f"steady since t = {summary['t_steady']:.1f}" if summary["steady"] else "NOT steady (averages of the last half)"
    print(f"Q* = {pm('Q_star')}   M* = {pm('M_star')}   vx* = {pm('vx_star')}   ({steady}, t_end = "
          f"{summary['t_end']:.1f})")
    if summary.get("clean") is False:  # the top wall was touched: steady or not, the numbers are suspect
        print(f"NOT clean: {summary['clean_reason']}")
    print(f"outputs: {out}/run.h5, {out}/summary.json, {out}/vtk/grains.pvd, {out}/run.log")


def cmd_check(args) -> int:
    from demcouple.scene import SceneError, load_scene

    try:
        scene = load_scene(args.scene, args.set)
    except SceneError as exc:
        return _error(str(exc))
    except FileNotFoundError:
        return _error(f"{args.scene}: no such scene file")
    if scene.material is not None:
        print(scene.material_summary())
    if scene.height_warning():
        print(f"demcouple: warning: {scene.height_warning()}", file=sys.stderr)
    measured = None
    if args.measure is not None:
        if not args.measure > 0:
            return _error(f"--measure {args.measure:g}: give the simulated time units to time (> 0), e.g. --measure 1")
        measured = _measure_cost(scene, args.measure)
    for line in _numerics_report(scene, measured):  # TOML comments: the output stays a loadable scene
        print(f"# {line}")
    print(scene.to_toml(), end="")
    return 0


def _numerics_report(scene, measured: dict | None = None) -> list[str]:
    """check's lines on the numerics preset, its knobs, its expected error, the switches of the scene and the
    projected wall time (issue 13 items 4 and 5)."""
    from demcouple.scene import presets
    from demcouple.scene.requirements import requirements

    name = scene.numerics.preset
    lines = [f"numerics.preset = {name}" + (" (the defaults)" if name == "balanced" else "")]
    for row in presets.knob_report(scene):
        if row["preset_value"] is None:
            lines.append(f"  {row['key']} = {row['value']} (not set by the preset)")
        elif row["overridden"]:
            lines.append(f"  {row['key']} = {row['value']} (overridden: the preset sets {row['preset_value']})")
        else:
            lines.append(f"  {row['key']} = {row['value']} (set by the preset)")
    lines.append(f"expected error: {presets.expected_error(name, scene.physics.s)}")
    lines.append("requirements:")
    lines += [f"  {s}" for s in requirements(scene)]
    threads, why = scene.numerics.resolved_threads(scene.domain.n_particles_resolved)
    lines.append(f"threads: {threads} ({why})")
    steps = presets.particle_steps(scene)
    if measured is not None:
        cost, source = measured["cpu_s_per_particle_step"], measured["source"]
        what = "wall s per particle-step, measured now"
    else:
        stored = presets.STORED_COST[presets.regime(scene.physics.s)]
        cost, source = stored["cpu_s_per_particle_step"], stored["source"]
        what = f"s per coupled particle-step, stored for {presets.regime(scene.physics.s)} scenes"
    lines.append(f"projected wall time: {steps * cost / 60:.3g} min on one core = {steps:.3g} particle-steps "
                 f"({scene.domain.n_particles_resolved} grains x {scene.run.duration:g} / dt {scene.dt:.4g}) x "
                 f"{cost:.3g} {what}: {source}" + ("" if measured else "; 'check --measure T' times this scene"))
    return lines


def _measure_cost(scene, duration: float) -> dict:
    """Wall seconds per particle-step of a short run of ``scene`` itself (``check --measure T``): its settled bed
    (cached), T time units with the outputs off, in a temporary folder."""
    import tempfile
    import time

    from demcouple import api

    short = scene.replace(run={"duration": float(duration), "snapshot_interval": 0.0, "vtk_interval": 0.0,
                               "fluid_output_interval": 0.0, "checkpoint_interval": 0.0,
                               "target_rel_error": None, "max_wall_time": 0.0})
    bed = api.settle(short)
    with tempfile.TemporaryDirectory() as tmp:
        sim = api.prepare(short, tmp, bed=bed)
        try:
            sim.run(0.1 * duration)  # the kernels compiled and the first neighbour lists built, not timed
            step0, t0 = sim.step, time.perf_counter()
            sim.run()
            wall, steps = time.perf_counter() - t0, sim.step - step0
        finally:
            sim.close()
    n = short.domain.n_particles_resolved
    return {"cpu_s_per_particle_step": wall / max(1, steps * n),
            "source": f"this scene, {steps} steps of {n} grains in {wall:.3g} s wall (check --measure {duration:g}, "
                      f"after {0.1 * duration:g} untimed time units)"}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="demcouple", description="Coupled fluid-DEM simulation of sediment "
                                "transport by wind and water (Pähtz & Durán 2020 model).")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scene (or resume a run folder)",
                       description="Run SCENE into the run folder DIR: run.h5, summary.json, vtk/, run.log.")
    r.add_argument("scene", nargs="?", help="scene TOML file (see docs/scene_reference.md)")
    r.add_argument("--out", help="run folder to create")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set physics.Theta=0.1 (repeatable)")
    r.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    r.add_argument("--force", action="store_true", help="overwrite a run folder that already holds a run")
    r.add_argument("--from", dest="from_run", metavar="RUN_DIR",
                   help="start from the final state of the run in RUN_DIR (its checkpoint.npz) with this scene's "
                        "physics; same domain, grains and contact model (docs/sweeps.md, 'Continuing from "
                        "another run')")
    r.add_argument("--fluid", choices=("builtin", "openfoam", "none"), help="override fluid.backend")
    r.add_argument("--quiet", action="store_true", help="no progress bar, warnings and errors only")
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("check", help="validate a scene and print it fully resolved")
    c.add_argument("scene")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    c.add_argument("--measure", type=float, metavar="T", help="time T time units of this scene (settled bed "
                   "cached) for the projected wall time, instead of the stored cost per particle-step")
    c.set_defaults(func=cmd_check)
    a = sub.add_parser("analyze", help="post-process run folders (profiles, Q*, M*, z_r, dissipation, fits)",
                       add_help=False)
    a.set_defaults(func=None, forward="analyze")
    lw = sub.add_parser("law", help="planetary calculator: Eq. (4) and the classic transport laws", add_help=False)
    lw.set_defaults(func=None, forward="law")
    from demcouple.sweep.cli import add_parser as add_sweep_parser  # issue 13: demcouple sweep (docs/sweeps.md)

    add_sweep_parser(sub)
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = argv[0] if argv else "demcouple"
    try:
        with raise_on_signals():
            return _dispatch(command, argv)
    except Interrupted as exc:
        what = "before the simulation started (no checkpoint, nothing to resume)" if command == "run" else ""
        print(f"demcouple: 'demcouple {command}' interrupted by {exc.reason} {what}".rstrip(), file=sys.stderr)
        return EXIT_SIGNAL[exc.reason]
    except Exception as exc:
        return _internal_error(exc, f"'demcouple {command}'")


def _dispatch(command: str, argv: list[str]) -> int:
    if command in ("analyze", "law"):
        from postprocess.cli import analyze_main, law_main

        return (analyze_main if command == "analyze" else law_main)(argv[1:])
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
