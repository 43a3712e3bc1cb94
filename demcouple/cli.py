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
import math
import shutil
import signal
import sys
import tempfile
import traceback
from pathlib import Path

EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 3
EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}  # 128 + signal number, the shell's convention
RUN_OUTPUTS = ("run.h5", "summary.json", "checkpoint.npz", "checkpoint.prev.npz", "scene.resolved.toml",
               "run.log", "vtk", "CFD")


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
    """Signal handler: records the first SIGINT/SIGTERM and forwards it to the simulation once there is one."""

    def __init__(self):
        self.reason: str | None = None
        self.sim = None

    def __call__(self, signum, frame) -> None:
        self.reason = signal.Signals(signum).name
        if self.sim is not None:
            self.sim.stop_requested = self.reason

    def attach(self, sim) -> None:
        self.sim = sim
        if self.reason:
            sim.stop_requested = self.reason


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


def _describe(scene, log) -> None:
    ph, dm, nm = scene.physics, scene.domain, scene.numerics
    from demcouple.dem.timestep import contact_time, smallest_pair_mass

    log.info("scene: s = %g, Ga = %g, Theta = %g, slope = %g deg; %s domain %g x %g d, height %g d, %d grains",
             ph.s, ph.Ga, ph.Theta, ph.slope_deg, dm.dims, dm.length, dm.width, dm.height, dm.n_particles_resolved)
    if scene.height_auto:
        from demcouple.constants import AUTO_HEIGHT_MIN_HEADROOM

        log.info("domain.height = %g d (auto: the ballistic bound %.0f d of u* = %.3g, at least the bed estimate "
                 "+ %g d; docs/scene_reference.md)", dm.height, scene.top_wall_bound, ph.u_star,
                 AUTO_HEIGHT_MIN_HEADROOM)
    elif scene.height_warning():
        log.warning("%s", scene.height_warning())
    if scene.material is not None:
        for line in scene.material_summary().splitlines():
            log.info("material: %s", line)
    t_c = contact_time(scene.stiffness, ph.restitution, smallest_pair_mass(ph.polydispersity))
    why = (f"auto: {nm.dt_fraction:g} x the binary contact time {t_c:.4g} of the smallest pair"
           if nm.dt == "auto" else "numerics.dt")
    log.info("dt = %.4g sqrt(d/g~) (%s; stability limit %.4g)", scene.dt, why, scene.stability_limit)
    from demcouple.constants import DEFAULT_STIFFNESS

    if nm.stiffness == "auto" and scene.stiffness > DEFAULT_STIFFNESS:
        log.info("stiffness k_n = %.4g rho_p g~ d^2 (auto: raised from the model_notes value %.4g so that impacts "
                 "at 2 u* overlap < 4 %% d)", scene.stiffness, DEFAULT_STIFFNESS)
    else:
        log.info("stiffness k_n = %.4g rho_p g~ d^2", scene.stiffness)
    log.info("units: d, rho_p, g~ = (1 - 1/s) g; rho_f = %.4g, nu = %.4g, u* = %.4g sqrt(g~ d)",
             ph.rho_f, ph.nu, ph.u_star)


def _prepare_run_dir(out: Path, force: bool) -> str | None:
    if out.exists() and any((out / name).exists() for name in RUN_OUTPUTS):
        if not force:
            return (f"{out} already holds a run; continue it with 'demcouple run --resume {out}' or overwrite it "
                    f"with --force")
        for name in RUN_OUTPUTS:
            p = out / name
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
    out.mkdir(parents=True, exist_ok=True)
    return None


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
    try:
        if not resume:
            problem = _prepare_run_dir(out, args.force)
            if problem:
                return _error(problem)
            (out / "scene.resolved.toml").write_text(scene.to_toml())
        _setup_logging(out, args.quiet)
    except OSError as exc:  # not a folder, not writable, disk full
        return _error(f"--out {out}: cannot write the run folder ({exc.strerror or exc}); choose another folder")
    log = logging.getLogger("demcouple")
    return _run(scene, out, resume, args, log)


def _run(scene, out: Path, resume: bool, args, log) -> int:
    """Settle (or restore), build, run; every exit path says why on stderr (module docstring: exit status)."""
    stop = _StopRequest()
    old = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    stage = ["loading the kernels"]  # what is being done, for the one-line message of an unexpected failure
    try:
        return _run_stages(scene, out, resume, args, log, stop, stage)
    except Exception as exc:
        return _internal_error(exc, stage[0])
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _run_stages(scene, out: Path, resume: bool, args, log, stop: _StopRequest, stage: list) -> int:
    if scene.numerics.threads != 1:  # must happen before the kernels are imported (demcouple._jit)
        import os

        import numba

        threads = scene.numerics.threads or numba.config.NUMBA_NUM_THREADS
        os.environ.setdefault("DEMCOUPLE_THREADS", str(threads))
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))

    from demcouple.bed import SETTLE_MAX_TIME, SettlingInterrupted, prepare_bed
    from demcouple.io.checkpoint import CheckpointError, load_checkpoint, restore, save_checkpoint
    from demcouple.progress import ProgressBar
    from demcouple.simulation import Simulation, SimulationError, make_state

    stage[0] = "describing the scene"
    _describe(scene, log)
    meta = arrays = None
    if resume:
        stage[0] = "reading the checkpoint"
        try:
            meta, arrays, ck_path = load_checkpoint(out)
        except CheckpointError as exc:
            return _error(str(exc))
        from demcouple.bed import Bed

        bed = Bed(arrays["position"], arrays["radius"], arrays["fixed"], float("nan"))
        log.info("resuming from %s at t = %.3f (step %d)", ck_path.name, meta["time"], meta["step"])
    else:
        stage[0] = "preparing the bed"
        settle_bar = None if args.quiet else ProgressBar(SETTLE_MAX_TIME)

        def report(t, ke):
            if settle_bar is not None:
                settle_bar.update(t, extra=f"settling bed, mean KE {ke:.1e} m g d")

        log.info("preparing the bed (cache %s)", scene.run.bed_cache_path if scene.run.settle else "off")
        try:
            bed, cache, reused = prepare_bed(scene, progress=report, stop=lambda: stop.reason)
        except SettlingInterrupted as exc:
            if settle_bar is not None:
                settle_bar.close()
            log.warning("%s; nothing was cached and the run has not started (nothing to resume): start it again "
                        "with --force", exc)
            return EXIT_SIGNAL[exc.reason]
        if settle_bar is not None:
            settle_bar.close()
        if scene.run.settle:
            log.info("settled bed %s %s (mean KE per grain %.1e m g~ d, top at %.2f d)",
                     "reused from" if reused else "prepared and cached in", cache, bed.kinetic_energy_per_grain,
                     bed.top)
        else:
            log.warning("run.settle = false: the run starts from the poured, unsettled grains (top at %.2f d)",
                        bed.top)
        if bed.top > scene.domain.height - 5:
            return _error(f"domain.height = {scene.domain.height:g}: the {'settled' if scene.run.settle else 'poured'}"
                          f" bed reaches {bed.top:.1f} d; raise domain.height to at least {math.ceil(bed.top + 5)}")
    stage[0] = "building the simulation"
    try:
        sim = Simulation(scene, make_state(scene, bed), out)
    except Exception as exc:  # fluid backend construction (OpenFOAM missing, ...)
        if _fluid_error(exc, log) == EXIT_RUN_FAILED:
            return EXIT_RUN_FAILED
        raise
    stop.attach(sim)
    log.info("active forces: %s", sim.active_forces())
    if resume:
        stage[0] = "restoring the checkpoint"
        try:
            restore(sim, meta, arrays)
        except CheckpointError as exc:
            return _error(str(exc))
    from demcouple.io.hdf5 import RunFileError

    stage[0] = "opening the outputs"
    try:
        sim.open_outputs(counts=meta["counts"] if resume else None)
    except RunFileError as exc:  # run.h5 missing, unreadable, short, or still being written by another run
        return _error(str(exc))
    sim.progress = None if args.quiet else ProgressBar(scene.run.duration)
    stage[0] = "the run"
    reason = failure = None
    try:
        reason = sim.run(checkpoint=save_checkpoint)
    except Exception as exc:  # reported after the summary, so that the reason is the last line on stderr
        failure = exc
    finally:
        if sim.progress is not None:
            sim.progress.close()
        stage[0] = "writing summary.json"
        summary = sim.write_summary(reason)
        stage[0] = "closing the outputs"
        sim.close()
    if isinstance(failure, SimulationError):
        log.error("%s", failure)
        return EXIT_RUN_FAILED
    if failure is not None:
        if _fluid_error(failure, log) == EXIT_RUN_FAILED:
            return EXIT_RUN_FAILED
        return _internal_error(failure, "the run")
    if reason in EXIT_SIGNAL:
        log.warning("interrupted by %s at t = %.3f; checkpoint written: resume with 'demcouple run --resume %s'",
                    reason, sim.time, out)
        return EXIT_SIGNAL[reason]
    _print_summary(summary, out)
    return 0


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
    print(scene.to_toml(), end="")
    return 0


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
    r.add_argument("--fluid", choices=("builtin", "openfoam", "none"), help="override fluid.backend")
    r.add_argument("--quiet", action="store_true", help="no progress bar, warnings and errors only")
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("check", help="validate a scene and print it fully resolved")
    c.add_argument("scene")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    c.set_defaults(func=cmd_check)
    a = sub.add_parser("analyze", help="post-process run folders (profiles, Q*, M*, z_r, dissipation, fits)",
                       add_help=False)
    a.set_defaults(func=None, forward="analyze")
    lw = sub.add_parser("law", help="planetary calculator: Eq. (4) and the classic transport laws", add_help=False)
    lw.set_defaults(func=None, forward="law")
    return p


class _Interrupted(BaseException):
    """SIGINT/SIGTERM outside a simulation (start-up, analysis): ends the command with its exit status."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def _raise_interrupted(signum, frame) -> None:
    raise _Interrupted(signal.Signals(signum).name)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    old = {sig: signal.signal(sig, _raise_interrupted) for sig in (signal.SIGINT, signal.SIGTERM)}
    command = argv[0] if argv else "demcouple"
    try:
        if command in ("analyze", "law"):
            from postprocess.cli import analyze_main, law_main

            return (analyze_main if command == "analyze" else law_main)(argv[1:])
        args = build_parser().parse_args(argv)
        return args.func(args)
    except _Interrupted as exc:
        what = "before the simulation started (no checkpoint, nothing to resume)" if command == "run" else ""
        print(f"demcouple: 'demcouple {command}' interrupted by {exc.reason} {what}".rstrip(), file=sys.stderr)
        return EXIT_SIGNAL[exc.reason]
    except Exception as exc:
        return _internal_error(exc, f"'demcouple {command}'")
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
