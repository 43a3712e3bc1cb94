"""Checkpoints: the whole run state in one .npz, written atomically; restore gives a bit-identical continuation.

Written only at coupling boundaries (the interval accumulators are then empty). Holds positions, velocities,
spins, forces and torques (the next half kick uses them), the tangential springs as (i, j, spring) triples
(independent of the neighbour list, which is rebuilt on restore: the force gather sums partners in index order,
so the rebuild time changes no bit), the wall springs, the fluid profile and the backend's warm-start state,
the clock, the schedules, the in-memory time series, the output counts of run.h5 and the partial interval of the
on-the-fly profile sums (diagnostics/box_profiles.py; they run across coupling boundaries). The previous checkpoint is
kept as ``checkpoint.prev.npz`` and used if the newest one is unreadable.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from pathlib import Path

import numpy as np

from demcouple.coupling.backends import FluidProfile
from demcouple.io.hdf5 import TIMESERIES
from demcouple.scene import without_later_defaults

log = logging.getLogger(__name__)

CHECKPOINT_FORMAT = "demcouple-checkpoint-1"
CHECKPOINT_NAME = "checkpoint.npz"
PREVIOUS_NAME = "checkpoint.prev.npz"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt, truncated or belongs to another scene."""


def scene_fingerprint(scene) -> str:
    """Hash of everything that defines the trajectory (all sections except [run], which may be extended)."""
    d = without_later_defaults(scene.to_dict())  # keys added since at their old value: old checkpoints match
    d.pop("run", None)
    d.pop("resolved", None)
    d["seed"] = scene.run.seed
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def save_checkpoint(sim, path=None) -> Path:
    """Write the run state of ``sim`` atomically (temporary file, fsync, rename)."""
    path = Path(path) if path is not None else sim.run_dir / CHECKPOINT_NAME
    s = sim.state
    pi, pj, spring = sim.dem.neighbors.contact_history()
    meta = {
        "format": CHECKPOINT_FORMAT, "fingerprint": scene_fingerprint(sim.scene), "step": sim.step,
        "time": sim.time, "last_boundary_step": sim.last_boundary_step, "t_steady": sim.t_steady,
        "warned": sorted(sim.warned), "wall_seconds": sim.wall_seconds(), "dem_seconds": sim.dem_seconds,
        "fluid_seconds": sim.fluid_seconds, "coupling_seconds": sim.coupling_seconds,
        "schedules": {name: getattr(sim, name).next_time for name in
                      ("timeseries_schedule", "snapshot_schedule", "fluid_schedule", "steady_schedule")},
        "counts": sim.writer.counts() if sim.writer is not None else None,
        "n_particles": s.n,
        "dissipation_sums": list(sim.dissipation_sums),
        "top_wall_contacts": int(sim.dem.top_wall_contacts), "z_max_reached": float(sim.z_max_reached),
    }
    arrays = {"position": s.position, "velocity": s.velocity, "omega": s.omega, "force": s.force,
              "torque": s.torque, "radius": s.radius, "fixed": s.fixed, "wall_spring": sim.dem.wall_spring,
              "history_i": pi, "history_j": pj, "history_spring": spring}
    for name in TIMESERIES:
        arrays["series_" + name] = np.asarray(sim.series[name], dtype=np.float64)
    if sim.fluid is not None:
        p = sim.fluid_profile
        arrays.update({"profile_z": p.z, "profile_u": p.u, "profile_l_m": p.l_m, "profile_tau_f": p.tau_f,
                       "profile_phi": p.phi, "last_drag_force_density": sim.last_drag_force_density})
        meta["profile_iterations"] = int(p.iterations)
        meta["profile_residual"] = float(p.residual)
        for key, value in sim.fluid.state_dict().items():
            arrays["fluid_state_" + key] = np.asarray(value)
        if sim.fluid_velocity_xz is not None:  # x-z channel: the u(x, z) the grains feel
            arrays["fluid_velocity_xz"] = sim.fluid_velocity_xz
        if getattr(sim, "feeds_added_mass", False):  # the smoothed added-mass reaction (a running mean)
            arrays["added_mass_source"] = sim.added_mass_source
    if getattr(sim, "profile_sums", None) is not None:
        arrays.update(sim.profile_sums.state_dict())
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    if path.exists():
        # keep the old one as the previous checkpoint without a moment where PATH is missing: hard link it
        # under a temporary name, rename that over PREVIOUS_NAME, then rename the new file over PATH
        prev_tmp = path.with_name(PREVIOUS_NAME + f".tmp{os.getpid()}")
        if prev_tmp.exists():
            prev_tmp.unlink()
        try:
            os.link(path, prev_tmp)
        except OSError:  # no hard links on this file system
            shutil.copyfile(path, prev_tmp)
        os.replace(prev_tmp, path.with_name(PREVIOUS_NAME))
    os.replace(tmp, path)
    _fsync_dir(path.parent)
    return path


def _fsync_dir(folder: Path) -> None:
    """Make the renames durable (best effort: not every platform can open a folder)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


REQUIRED_META = ("fingerprint", "step", "time", "last_boundary_step", "t_steady", "warned", "wall_seconds",
                 "dem_seconds", "fluid_seconds", "coupling_seconds", "schedules", "counts", "n_particles")
REQUIRED_ARRAYS = ("position", "velocity", "omega", "force", "torque", "radius", "fixed", "wall_spring",
                   "history_i", "history_j", "history_spring") + tuple("series_" + name for name in TIMESERIES)


def _read(path: Path) -> tuple[dict, dict]:
    """(meta, arrays) of one checkpoint file, every array read (so a damaged member is found now)."""
    try:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"]))
            arrays = {k: f[k] for k in f.files if k != "meta"}
    except Exception as exc:  # any damage: BadZipFile, EOFError, ValueError (not an .npz), KeyError, CRC, ...
        raise CheckpointError(f"{path}: corrupt or truncated checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        fmt = meta.get("format") if isinstance(meta, dict) else None
        raise CheckpointError(f"{path}: not a demcouple checkpoint (format {fmt!r})")
    missing = [k for k in REQUIRED_META if k not in meta] + [k for k in REQUIRED_ARRAYS if k not in arrays]
    if missing:
        raise CheckpointError(f"{path}: incomplete checkpoint (missing {', '.join(missing[:5])})")
    n = meta["n_particles"]
    if any(arrays[k].shape != (n, 3) for k in ("position", "velocity", "omega", "force", "torque")):
        raise CheckpointError(f"{path}: inconsistent checkpoint (grain arrays are not ({n}, 3))")
    return meta, arrays


def load_checkpoint(run_dir) -> tuple[dict, dict, Path]:
    """(meta, arrays, path) of the newest readable checkpoint in run_dir (falls back to the previous one)."""
    run_dir = Path(run_dir)
    path = run_dir / CHECKPOINT_NAME
    prev = run_dir / PREVIOUS_NAME
    if not path.exists() and not prev.exists():
        raise CheckpointError(f"{run_dir}: no {CHECKPOINT_NAME}; nothing to resume (start the run without --resume)")
    try:
        if not path.exists():
            raise CheckpointError(f"{path}: missing")
        meta, arrays = _read(path)
    except CheckpointError as exc:
        if not prev.exists():
            raise
        try:
            meta, arrays = _read(prev)
        except CheckpointError as exc_prev:
            raise CheckpointError(f"{exc}; the previous checkpoint is unusable too ({exc_prev})") from None
        log.warning("%s; resuming from the previous checkpoint %s (t = %.4g)", exc, prev.name, meta["time"])
        path = prev
    return meta, arrays, path


def restore(sim, meta: dict, arrays: dict) -> None:
    """Put a checkpoint's state into a freshly constructed Simulation of the same scene."""
    try:
        _restore(sim, meta, arrays)
    except (KeyError, ValueError, TypeError) as exc:
        raise CheckpointError(f"the checkpoint does not fit this run ({type(exc).__name__}: {exc})") from None


def _restore(sim, meta: dict, arrays: dict) -> None:
    if meta["fingerprint"] != scene_fingerprint(sim.scene):
        raise CheckpointError("the checkpoint belongs to another scene (physics, domain, numerics, fluid or seed "
                              "differ); resume with the run folder's own scene.resolved.toml")
    s = sim.state
    if meta["n_particles"] != s.n or not np.array_equal(arrays["radius"], s.radius):
        raise CheckpointError("the checkpoint's grains differ from this scene's bed")
    for name in ("position", "velocity", "omega", "force", "torque"):
        getattr(s, name)[:] = arrays[name]
    sim.dem.wall_spring[:] = arrays["wall_spring"]
    sim.dem.neighbors.build(s)
    sim.dem.neighbors.spring[:] = 0.0
    sim.dem.neighbors.load_contact_history(arrays["history_i"], arrays["history_j"], arrays["history_spring"])
    sim.step = int(meta["step"])
    sim.time = float(meta["time"])
    sim.last_boundary_step = int(meta["last_boundary_step"])
    sim.t_steady = meta["t_steady"]
    sim.warned = set(meta["warned"])
    sim.wall_elapsed_before = float(meta["wall_seconds"])
    sim.dem_seconds = float(meta["dem_seconds"])
    sim.fluid_seconds = float(meta["fluid_seconds"])
    sim.coupling_seconds = float(meta["coupling_seconds"])
    for name, next_time in meta["schedules"].items():
        getattr(sim, name).next_time = float("inf") if next_time is None else float(next_time)
    sim.series = {name: list(arrays["series_" + name]) for name in TIMESERIES}
    sim.dissipation_sums = [float(meta["dissipation_sums"][0]), float(meta["dissipation_sums"][1]),
                            int(meta["dissipation_sums"][2])]
    sim.dem.top_wall_contacts = int(meta.get("top_wall_contacts", 0))  # absent in checkpoints before issue 10
    sim.z_max_reached = float(meta.get("z_max_reached", sim.z_max_reached))
    if getattr(sim, "profile_sums", None) is not None:
        sim.profile_sums.load_state_dict(arrays, sim.time)
    if sim.fluid is not None:
        sim.fluid_profile = FluidProfile(z=arrays["profile_z"], u=arrays["profile_u"], l_m=arrays["profile_l_m"],
                                         tau_f=arrays["profile_tau_f"], phi=arrays["profile_phi"],
                                         iterations=int(meta["profile_iterations"]),
                                         residual=float(meta["profile_residual"]))
        sim.last_drag_force_density = arrays["last_drag_force_density"]
        if "fluid_velocity_xz" in arrays:
            sim.fluid_velocity_xz = np.ascontiguousarray(arrays["fluid_velocity_xz"])
        if "added_mass_source" in arrays and getattr(sim, "feeds_added_mass", False):
            sim.added_mass_source[:] = arrays["added_mass_source"]
            sim.last_added_mass_force_density = sim.added_mass_source.mean(axis=0)
        sim.fluid.load_state_dict({k[len("fluid_state_"):]: v for k, v in arrays.items()
                                   if k.startswith("fluid_state_")})
