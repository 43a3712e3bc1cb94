"""Checkpoints: the whole run state in one .npz, written atomically; restore gives a bit-identical continuation.

The state is ``Simulation.state_dict()`` (restored by ``Simulation.load_state_dict``); this module owns the
file: the ``meta`` JSON member (format, scene fingerprint, the state's plain values) beside one member per
array, atomic writes, the previous checkpoint, and the checks on reading.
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
    # the thread count changes no bit (tests/dem/test_parallel_kernels.py); hashed as the 1 of every checkpoint
    # written before numerics.threads = "auto" became the default, so those still match
    d["numerics"]["threads"] = 1
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def split_state(state: dict) -> tuple[dict, dict]:
    """(meta, arrays) of a ``Simulation.state_dict()``: ndarrays go to the .npz members, the rest to the JSON
    ``meta`` member (in the order of the state dict: the file keys and their order are those of format 1)."""
    meta = {k: v for k, v in state.items() if not isinstance(v, np.ndarray)}
    arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
    return meta, arrays


def save_checkpoint(sim, path=None) -> Path:
    """Write ``sim.state_dict()`` atomically (temporary file, fsync, rename)."""
    path = Path(path) if path is not None else sim.run_dir / CHECKPOINT_NAME
    state, arrays = split_state(sim.state_dict())
    meta = {"format": CHECKPOINT_FORMAT, "fingerprint": scene_fingerprint(sim.scene), **state}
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
    state = {k: v for k, v in meta.items() if k not in ("format", "fingerprint")}
    state.update(arrays)
    sim.load_state_dict(state)
