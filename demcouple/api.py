"""The public Python API: one run pipeline, used by ``demcouple run``, the benchmarks, the tests and sweeps.

    scene = demcouple.load_scene("examples/fluvial.toml", {"run.duration": 20})
    summary = demcouple.run(scene, "runs/fluvial")          # what summary.json holds
    data = demcouple.open_run("runs/fluvial")               # run.h5, summary.json, the resolved scene
    postprocess.analyze(["runs/fluvial"], "analysis")       # what `demcouple analyze` writes

The pipeline of ``run``: run folder (``scene.resolved.toml``, ``run.log``) → settled bed (cached) or the
checkpoint → ``Simulation`` → outputs opened → ``Simulation.run`` → ``summary.json`` → outputs closed. It raises
instead of exiting; ``demcouple.cli`` maps each exception to its exit status (cli module docstring):

- ``SceneError`` (bad input: scene, the bed too high for the domain), ``RunFolderError`` (the run folder exists
  or cannot be written), ``CheckpointError``, ``RunFileError``: nothing ran (exit 2);
- ``SimulationError`` and the fluid solver errors: the run left what the model covers; summary.json is written
  and the outputs up to the last checkpoint are intact (exit 3);
- ``RunInterrupted`` (``.reason``, ``.settling``): a ``StopRequest`` asked for a stop (the CLI's signal handler
  does); during settling nothing was cached, during the run a checkpoint and summary.json were written.

A lower-level entry for code that needs the live ``Simulation`` (benchmarks timing its parts):
``settle(scene)`` (the cached settled bed) and ``prepare(scene, out_dir, bed=...)`` → ``Simulation``, which
``run`` itself uses.

This module imports no Numba kernel at import time (``import demcouple`` stays light). ``numerics.threads`` is
resolved per run from the grain count and applied to the thread that runs it (``_set_threads``, in ``settle`` and
``prepare``).
"""
from __future__ import annotations

import logging
import math
import shutil
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["load_scene", "run", "open_run", "prepare", "settle", "SettledBed", "StopRequest", "RunInterrupted",
           "RunFolderError", "RUN_OUTPUTS"]

log = logging.getLogger("demcouple")

# what a run writes into its folder (a folder holding one of them "already holds a run")
RUN_OUTPUTS = ("run.h5", "summary.json", "checkpoint.npz", "checkpoint.prev.npz", "scene.resolved.toml",
               "run.log", "vtk", "CFD")


class RunFolderError(OSError):
    """The run folder already holds a run (``exists``) or cannot be written (``exists`` False)."""

    def __init__(self, message: str, *, exists: bool):
        super().__init__(message)
        self.exists = exists

    def __str__(self) -> str:
        return self.args[0]


class RunInterrupted(Exception):
    """A ``StopRequest`` stopped the run: ``reason`` (e.g. "SIGTERM"); ``settling`` True when it came while the bed
    settled (nothing cached, nothing to resume); else a checkpoint and ``summary`` (summary.json) were written at
    ``time``."""

    def __init__(self, reason: str, message: str, *, settling: bool, time: float = math.nan,
                 summary: dict | None = None):
        super().__init__(message)
        self.reason, self.settling, self.time, self.summary = reason, settling, time, summary


class StopRequest:
    """Ask a ``run`` to stop: ``request(reason)`` from a signal handler or another thread. Before the Simulation
    exists the request stops the bed settling; once it exists the Simulation stops at its next step with a
    checkpoint (``Simulation.stop_requested``)."""

    def __init__(self):
        self.reason: str | None = None
        self.sim = None

    def request(self, reason: str = "stop") -> None:
        self.reason = reason
        if self.sim is not None:
            self.sim.stop_requested = reason

    def attach(self, sim) -> None:
        self.sim = sim
        if self.reason:
            sim.stop_requested = self.reason


# ---------------------------------------------------------------------------------------------- the scene
def _override_strings(overrides) -> list[str]:
    from demcouple.scene.overrides import override_text

    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, Mapping):
        return [f"{key}={override_text(value)}" for key, value in overrides.items()]
    return list(overrides)


def load_scene(path_or_mapping, overrides: Iterable[str] | Mapping[str, Any] | None = None):
    """A validated ``Scene`` from a TOML file (path) or a nested mapping like ``scene_from_dict`` takes.

    ``overrides``: the ``--set`` strings (``["physics.Theta=0.1"]``) or a mapping ``{"physics.Theta": 0.1}``.
    Raises ``SceneError`` naming the key on any problem (a missing file included).
    """
    from demcouple.scene import Scene, apply_overrides, scene_from_dict
    from demcouple.scene import load_scene as _load_toml

    sets = _override_strings(overrides)
    if isinstance(path_or_mapping, Scene):
        return path_or_mapping if not sets else scene_from_dict(apply_overrides(path_or_mapping.to_dict(), sets))
    if isinstance(path_or_mapping, Mapping):
        return scene_from_dict(apply_overrides(path_or_mapping, sets))
    return _load_toml(path_or_mapping, sets)


def open_run(run_dir):
    """The one reader of a run folder (``demcouple.io.run_folder.open_run``)."""
    from demcouple.io.run_folder import open_run as _open_run

    return _open_run(run_dir)


# ---------------------------------------------------------------------------------------------- the run
def _set_threads(scene) -> tuple[int, str]:
    """``numerics.threads`` resolved from the grain count (``Numerics.resolved_threads``) and applied to the
    kernels this thread runs (``demcouple._jit.use_threads``): (thread count, why), which ``prepare`` logs."""
    from demcouple._jit import use_threads

    threads, why = scene.numerics.resolved_threads(scene.domain.n_particles_resolved)
    return use_threads(threads), why


def describe(scene) -> None:
    """Log what the scene resolved to (sizes, dt and why, stiffness, units): the head of run.log."""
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


@dataclass(frozen=True)
class SettledBed:
    """The bed a run starts from: ``bed`` (demcouple.bed.Bed), its ``cache`` file (None: not cached), ``reused``
    (taken from the cache, not settled now)."""

    bed: Any
    cache: Path | None
    reused: bool


def settle(scene, *, progress: bool = False, stop: StopRequest | None = None) -> SettledBed:
    """The settled bed of ``scene`` from the cache (``run.bed_cache``), else settled now and cached; with
    ``run.settle = false`` the poured grains. Raises ``RunInterrupted`` (settling) when ``stop`` is requested,
    ``SceneError`` when the bed reaches within 5 d of the top wall."""
    _set_threads(scene)
    from demcouple.bed import SETTLE_MAX_TIME, SettlingInterrupted, prepare_bed
    from demcouple.progress import ProgressBar
    from demcouple.scene import SceneError

    settle_bar = ProgressBar(SETTLE_MAX_TIME) if progress else None

    def report(t, ke):
        if settle_bar is not None:
            settle_bar.update(t, extra=f"settling bed, mean KE {ke:.1e} m g d")

    log.info("preparing the bed (cache %s)", scene.run.bed_cache_path if scene.run.settle else "off")
    try:
        bed, cache, reused = prepare_bed(scene, progress=report,
                                         stop=None if stop is None else (lambda: stop.reason))
    except SettlingInterrupted as exc:
        raise RunInterrupted(exc.reason, str(exc), settling=True, time=exc.t) from None
    finally:
        if settle_bar is not None:
            settle_bar.close()
    if scene.run.settle:
        log.info("settled bed %s %s (mean KE per grain %.1e m g~ d, top at %.2f d)",
                 "reused from" if reused else "prepared and cached in", cache, bed.kinetic_energy_per_grain, bed.top)
    else:
        log.warning("run.settle = false: the run starts from the poured, unsettled grains (top at %.2f d)", bed.top)
    if bed.top > scene.domain.height - 5:
        raise SceneError(f"domain.height = {scene.domain.height:g}: the {'settled' if scene.run.settle else 'poured'}"
                         f" bed reaches {bed.top:.1f} d; raise domain.height to at least {math.ceil(bed.top + 5)}")
    return SettledBed(bed, cache, reused)


def prepare(scene, out_dir, *, bed=None, resume: bool = False, outputs: bool = False, progress: bool = False,
            stop: StopRequest | None = None, fluid=None, stage: list | None = None, from_run=None):
    """The live ``Simulation`` of ``scene`` in ``out_dir``, ready to ``run()``: what ``run`` builds.

    ``bed``: a ``SettledBed`` or ``Bed`` to start from (default: ``settle(scene)``); ``resume``: start from the
    checkpoint in ``out_dir`` instead (restored); ``outputs``: open run.h5 / VTK (a resumed run appends after the
    checkpoint's samples); ``fluid``: a fluid backend object instead of the scene's. Does not touch the folder
    otherwise (``run`` writes scene.resolved.toml). The caller closes the Simulation (``sim.close()``).
    ``from_run``: a run folder (or a ``continuation.Source``) whose final state the Simulation starts from
    (demcouple/continuation.py: grains, springs and the fluid profile; the clock at t = 0).
    ``stage`` (internal, the CLI's): a one-element list naming what is being done, for failure messages.
    """
    stage = stage if stage is not None else [""]
    out = Path(out_dir)
    stage[0] = "loading the kernels"
    threads, threads_why = _set_threads(scene)
    from demcouple.scene.requirements import requirements_line  # issue 13 item 5: the switches, with reasons
    from demcouple.simulation import Simulation, make_state

    stage[0] = "describing the scene"
    describe(scene)
    meta = arrays = source = None
    if from_run is not None:
        stage[0] = "reading the source run"
        from demcouple.continuation import Source, bed_of, load_source

        source = from_run if isinstance(from_run, Source) else load_source(from_run, scene)
        bed = bed_of(source)
    elif resume:
        stage[0] = "reading the checkpoint"
        from demcouple.bed import Bed
        from demcouple.io.checkpoint import load_checkpoint

        meta, arrays, ck_path = load_checkpoint(out)
        bed = Bed(arrays["position"], arrays["radius"], arrays["fixed"], float("nan"))
        log.info("resuming from %s at t = %.3f (step %d)", ck_path.name, meta["time"], meta["step"])
    elif bed is None:
        stage[0] = "preparing the bed"
        bed = settle(scene, progress=progress, stop=stop).bed
    elif isinstance(bed, SettledBed):
        bed = bed.bed
    stage[0] = "building the simulation"
    sim = Simulation(scene, make_state(scene, bed), out) if fluid is None else \
        Simulation(scene, make_state(scene, bed), out, fluid=fluid)
    if stop is not None:
        stop.attach(sim)
    log.info("active forces: %s", sim.active_forces())
    log.info("numerics.preset: %s; requirements: %s", scene.numerics.preset, requirements_line(scene))
    log.info("threads: %d (%s)", threads, threads_why)
    if resume:
        stage[0] = "restoring the checkpoint"
        from demcouple.io.checkpoint import restore

        restore(sim, meta, arrays)
    fluid_start = None
    if source is not None:
        stage[0] = "taking the source run's state"
        from demcouple.continuation import transfer

        fluid_start = transfer(sim, source)
    if outputs:
        stage[0] = "opening the outputs"
        sim.open_outputs(counts=meta["counts"] if resume else None)
    if source is not None:
        from demcouple.continuation import after_outputs

        after_outputs(sim, source, fluid_start)
    return sim


def prepare_run_folder(out_dir, scene, *, force: bool = False) -> Path:
    """Make ``out_dir`` a fresh run folder holding ``scene.resolved.toml``. A folder that already holds a run
    (any of ``RUN_OUTPUTS``) is refused unless ``force`` (then only those entries are removed; other files
    stay). Raises ``RunFolderError``."""
    out = Path(out_dir)
    try:
        if out.exists() and any((out / name).exists() for name in RUN_OUTPUTS):
            if not force:
                raise RunFolderError(f"{out} already holds a run; continue it with 'demcouple run --resume {out}' "
                                     f"or overwrite it with --force", exists=True)
            for name in RUN_OUTPUTS:
                p = out / name
                if p.is_dir():
                    shutil.rmtree(p)
                elif p.exists():
                    p.unlink()
        out.mkdir(parents=True, exist_ok=True)
        (out / "scene.resolved.toml").write_text(scene.to_toml())
    except RunFolderError:
        raise
    except OSError as exc:  # not a folder, not writable, disk full
        raise RunFolderError(f"{out}: cannot write the run folder ({exc.strerror or exc}); choose another folder",
                             exists=False) from exc
    return out


class _RunLog:
    """run.log for a run started from Python: a FileHandler on the "demcouple" logger for the length of the run
    (the CLI sets up its own logging instead, through ``run``'s ``on_folder``). Runs in threads of one process
    share that logger, so each run.log then also holds the others' lines: run them in processes (as the sweep's
    workers do)."""

    def __init__(self, path: Path):
        self.handler = logging.FileHandler(path)
        self.handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: %(message)s"))
        self.level = log.level

    def __enter__(self):
        log.addHandler(self.handler)
        if log.getEffectiveLevel() > logging.INFO:
            log.setLevel(logging.INFO)
        return self

    def __exit__(self, *exc):
        log.removeHandler(self.handler)
        self.handler.close()
        log.setLevel(self.level)


def run(scene, out_dir, *, resume: bool = False, progress: bool = True, force: bool = False,
        stop: StopRequest | None = None, on_folder: Callable[[Path], None] | None = None,
        stage: list | None = None, from_run=None) -> dict:
    """Run ``scene`` into the run folder ``out_dir`` (or, ``resume=True``, continue the run there from its last
    checkpoint); returns the summary (what summary.json holds; NaN where the file has null).

    A fresh run refuses a folder that already holds a run unless ``force``. ``scene`` may be None when resuming:
    the folder's scene.resolved.toml (give a scene loaded from it, with [run] overrides, to change e.g. the
    duration). ``progress``: progress bars on stderr. ``stop``: a ``StopRequest`` (the CLI's signal handler).
    ``on_folder(out)``: called once the folder is ready, before anything is logged (the CLI sets up its logging
    there); without it the run writes ``run.log`` through the "demcouple" logger. ``stage`` (internal): a
    one-element list naming what is being done, for the CLI's failure messages. Raises the exceptions of the
    module docstring.

    ``from_run``: a run folder whose final state (its checkpoint.npz) the new run starts from, with ``scene``'s
    physics (demcouple/continuation.py); refused before the folder is touched when the domain, the grains or the
    contact model differ (``ContinuationError``, a ``SceneError``) or it has no checkpoint (``CheckpointError``).
    """
    stage = stage if stage is not None else [""]
    out = Path(out_dir)
    source = None
    if from_run is not None:
        from demcouple.scene import SceneError

        if resume or scene is None:
            raise SceneError("from_run (--from): give a scene and a new run folder; a resumed run continues its own "
                             "checkpoint")
        from demcouple.continuation import load_source

        stage[0] = "reading the source run"
        source = load_source(from_run, scene)
    if resume:
        if scene is None:
            from demcouple.scene import SceneError

            if not (out / "scene.resolved.toml").exists():
                raise SceneError(f"{out} has no scene.resolved.toml: not a demcouple run folder")
            scene = load_scene(out / "scene.resolved.toml")
    else:
        prepare_run_folder(out, scene, force=force)
    if on_folder is not None:
        try:
            on_folder(out)
        except OSError as exc:
            raise RunFolderError(f"{out}: cannot write the run folder ({exc.strerror or exc}); choose another "
                                 f"folder", exists=False) from exc
        return _run(scene, out, resume, progress, stop, stage, source)
    with _RunLog(out / "run.log"):
        return _run(scene, out, resume, progress, stop, stage, source)


def _run(scene, out: Path, resume: bool, progress: bool, stop: StopRequest | None, stage: list,
         source=None) -> dict:
    sim = prepare(scene, out, resume=resume, outputs=True, progress=progress, stop=stop, stage=stage,
                  from_run=source)
    from demcouple.io.checkpoint import save_checkpoint
    from demcouple.progress import ProgressBar

    sim.progress = ProgressBar(scene.run.duration) if progress else None
    stage[0] = "the run"
    reason = failure = None
    try:
        reason = sim.run(checkpoint=save_checkpoint)
    except Exception as exc:  # raised after the summary, so that the reason is the last line on stderr
        failure = exc
    finally:
        if sim.progress is not None:
            sim.progress.close()
        stage[0] = "writing summary.json"
        summary = sim.write_summary(reason)
        if source is not None or resume:  # a continued run (or its resumption) names its source
            from demcouple.continuation import record_in_summary

            record_in_summary(sim, summary)
        stage[0] = "closing the outputs"
        sim.close()
    if failure is not None:
        stage[0] = "the run"
        raise failure
    if stop is not None and stop.reason and reason == stop.reason:
        raise RunInterrupted(reason, f"interrupted by {reason} at t = {sim.time:.3f}", settling=False,
                             time=sim.time, summary=summary)
    return summary
