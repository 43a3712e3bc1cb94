"""The one reader of a run folder: ``open_run(run_dir) -> RunFolder`` (re-exported as ``demcouple.open_run``).

A run folder (written by ``demcouple run`` / ``demcouple.run``) holds ``scene.resolved.toml``, ``summary.json`` and
``run.h5`` (layout in ARCHITECTURE.md). ``RunFolder`` reads each through its one reader:

- the scene with the scene loader (``demcouple.scene.load_scene`` of ``scene.resolved.toml``; a folder without it
  falls back to run.h5's ``scene_toml`` root attribute, then its ``scene_json``, both through
  ``demcouple.scene.scene_from_dict``): a validated ``Scene``, never a search of keys;
- ``summary.json`` with the strict reader of ``demcouple.io.summary`` (``read_summary``): a ``null`` with a reason
  in ``null_reasons`` reads as NaN;
- ``run.h5`` with ``demcouple.io.hdf5.RunFileReader`` (complete rows and snapshots only; works while a run
  writes the file and after a crash).

Lazy: opening a folder reads nothing but the file's format version; each attribute reads its part on first use
(and keeps it), snapshots are read one at a time. Use it as a context manager (or call ``close``) to close run.h5::

    with open_run("runs/fluvial") as run:
        print(run.scene.physics.Theta, run.summary["Q_star"], run.timeseries["t"][-1])
        for snap in run.snapshots(start=10):
            ...

Internal units d = rho_p = g~ = 1 throughout (ARCHITECTURE.md, Units).
"""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from demcouple.io.hdf5 import RunFileReader, Snapshot
from demcouple.io.summary import read_summary
from demcouple.scene import Scene, SceneError, load_scene, scene_from_dict
from demcouple.scene.compat import RESOLVED_SCENE_FILE, with_older_defaults

__all__ = ["RunFolder", "Snapshot", "open_run", "RUN_FILE", "SUMMARY_FILE", "SCENE_FILE"]

RUN_FILE = "run.h5"
SUMMARY_FILE = "summary.json"
SCENE_FILE = RESOLVED_SCENE_FILE

_UNSET = object()


class RunFolder:
    """A run folder opened for reading (``open_run``). Attributes are read on first use and cached.

    Attributes
    ----------
    path : Path
        The run folder.
    scene : Scene
        The resolved scene, loaded and validated by the scene loader (module docstring: which file).
    scene_source : str
        Where ``scene`` came from: "scene.resolved.toml", "run.h5 scene_toml" or "run.h5 scene_json".
    scene_dict : dict
        run.h5's ``scene_json`` attribute parsed: the scene as the run wrote it, with its informational
        ``resolved`` table (dt, area, added_mass_enabled, ...).
    summary : dict
        ``summary.json`` (strict JSON; null numbers with a reason read as NaN); {} when the file is absent
        (a run still going, or killed before its end).
    null_reasons : dict[str, str]
        Why each NaN of ``summary`` is not determined (dotted keys for nested values).
    timeseries : dict[str, ndarray]
        ``/timeseries/*``, the complete rows.
    particles : dict[str, ndarray]
        ``/particles/*``: ``radius`` [d], ``mass`` [rho_p d^3], ``fixed`` (uint8, 1 = glued).
    snapshot_t : ndarray
        Times of the complete snapshots [sqrt(d/g~)]; ``n_snapshots`` their number.
    fluid : dict[str, ndarray]
        ``/fluid``: faces ``z`` and the rows ``t``, ``u``, ``l_m``, ``phi``, ``tau_f``, ``drag_force_density``
        ({} without fluid output).
    profile_rows : dict or None
        ``/profiles_onthefly`` rows (every field, "t", "t_start", "n_samples", "edges", and the group attributes
        "every", "interval", "dt", "area"), None when the run did not sum them.
    code_version : str
        The code version that wrote run.h5.
    """

    def __init__(self, run_dir: str | Path):
        self.path = Path(run_dir)
        self._reader = RunFileReader(self.path / RUN_FILE)  # FileNotFoundError / RunFileFormatError
        self._cache: dict[str, Any] = {}

    # ---------------------------------------------------------------------------------------- lifetime
    def __enter__(self) -> "RunFolder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Close run.h5 (what was already read stays available)."""
        self._reader.close()

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    def _cached(self, key: str, read):
        value = self._cache.get(key, _UNSET)
        if value is _UNSET:
            value = self._cache[key] = read()
        return value

    # ---------------------------------------------------------------------------------------- scene
    @property
    def scene(self) -> Scene:
        return self._cached("scene", self._load_scene)[0]

    @property
    def scene_source(self) -> str:
        return self._cached("scene", self._load_scene)[1]

    def _load_scene(self) -> tuple[Scene, str]:
        scene_file = self.path / SCENE_FILE
        if scene_file.exists():
            return load_scene(scene_file), SCENE_FILE
        text = self._reader.attribute("scene_toml")
        if text.strip():
            try:
                data = tomllib.loads(text)
            except tomllib.TOMLDecodeError as exc:
                raise SceneError(f"{self.path / RUN_FILE}: scene_toml attribute: invalid TOML: {exc}") from None
            return scene_from_dict(with_older_defaults(data)), "run.h5 scene_toml"
        data = self.scene_dict
        if not data:
            raise SceneError(f"{self.path}: no {SCENE_FILE} and run.h5 stores no scene")
        return scene_from_dict(with_older_defaults(data)), "run.h5 scene_json"

    @property
    def scene_dict(self) -> dict[str, Any]:
        return self._cached("scene_dict", lambda: self._reader.scene)

    # ---------------------------------------------------------------------------------------- summary.json
    def _read_summary(self) -> tuple[dict, dict]:
        path = self.path / SUMMARY_FILE
        return read_summary(path) if path.exists() else ({}, {})

    @property
    def summary(self) -> dict[str, Any]:
        return self._cached("summary", self._read_summary)[0]

    @property
    def null_reasons(self) -> dict[str, str]:
        return self._cached("summary", self._read_summary)[1]

    # ---------------------------------------------------------------------------------------- run.h5
    @property
    def code_version(self) -> str:
        return self._reader.attribute("code_version")

    @property
    def timeseries(self) -> dict[str, np.ndarray]:
        return self._cached("timeseries", self._reader.timeseries)

    @property
    def particles(self) -> dict[str, np.ndarray]:
        return self._cached("particles", self._reader.particles)

    @property
    def snapshot_t(self) -> np.ndarray:
        return self._cached("snapshot_t", self._reader.snapshot_times)

    @property
    def n_snapshots(self) -> int:
        return int(self.snapshot_t.size)

    @property
    def fluid(self) -> dict[str, np.ndarray]:
        return self._cached("fluid", self._reader.fluid)

    @property
    def profile_rows(self) -> dict[str, Any] | None:
        return self._cached("profile_rows", self._reader.profiles)

    def description(self, dataset: str) -> str:
        """The ``description`` attribute of a run.h5 dataset (e.g. "snapshots/fluid_force"); "" when absent."""
        return self._reader.dataset_description(dataset)

    def snapshot(self, k: int) -> Snapshot:
        """Snapshot ``k`` (negative counts from the end of the complete ones)."""
        n = self.n_snapshots
        k = k + n if k < 0 else k
        if not 0 <= k < n:
            raise IndexError(f"{self.path}: snapshot {k} of {n}")
        return next(self._reader.snapshots(k, k + 1))

    def snapshots(self, start: int = 0, stop: int | None = None, stride: int = 1) -> Iterator[Snapshot]:
        """Yield the snapshots ``start:stop:stride`` one at a time (memory: one snapshot)."""
        yield from self._reader.snapshots(start, stop, stride)


def open_run(run_dir: str | Path) -> RunFolder:
    """Open the run folder ``run_dir`` for reading (``RunFolder``; use it as a context manager).

    Raises FileNotFoundError when ``run_dir/run.h5`` is missing and ``demcouple.io.hdf5.RunFileFormatError``
    (an OSError and a ValueError) when it is not a run.h5 of format_version 1. The scene and summary.json are
    read (and checked) when first used: ``SceneError`` / ``ValueError`` then.
    """
    return RunFolder(run_dir)

