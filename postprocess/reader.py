"""Read a run folder (``run.h5`` + ``summary.json`` + the resolved scene, layout of ARCHITECTURE.md) into plain arrays.

Owns: ``RunData``, ``read_run``. Reads through ``demcouple.io.run_folder.open_run``, the one reader of a run
folder (run.h5 through ``demcouple.io.hdf5.RunFileReader``, summary.json through the strict reader, the scene
with the scene loader); never imports the simulation, kernels or ``demcouple.io`` writers. ``Snapshot`` is
``demcouple.io.hdf5.Snapshot``. Internal units: d = rho_p = g~ = 1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from demcouple.constants import ADDED_MASS_AUTO_MAX_S, ADDED_MASS_COEFFICIENT
from demcouple.io.hdf5 import Snapshot
from demcouple.io.run_folder import open_run

__all__ = ["RunData", "Snapshot", "read_run", "scene_parameters", "find_key"]


@dataclass
class RunData:
    """A run folder, read lazily: scene numbers, static particle arrays, time series, snapshots.

    Attributes
    ----------
    path : Path
        The run folder.
    s, Ga, Theta, slope_deg : float
        Density ratio, Galileo number, Shields number and bed slope [deg] from the stored scene.
    area : float
        Bed area Delta = length * width [d^2] (width 1 d for a quasi-2D slab stored with width 0).
    radius, mass : ndarray, shape (n_particles,)
        [d], [rho_p d^3].
    fixed : ndarray, shape (n_particles,), bool
        Glued bottom-layer grains.
    timeseries : dict[str, ndarray]
        ``/timeseries/*`` datasets.
    summary : dict
        ``summary.json`` read strictly (``demcouple.io.summary.read_summary``: a null with a reason is NaN;
        empty when absent).
    scene : dict
        run.h5's stored scene dict (``RunFolder.scene_dict``) (the scene as written, with its ``resolved`` table).
    scene_object : Scene or None
        The resolved scene as the scene loader reads it (``RunFolder.scene``); None for a RunData built by hand.
    n_snapshots : int
    """

    path: Path
    s: float
    Ga: float
    Theta: float
    slope_deg: float
    area: float
    radius: np.ndarray
    mass: np.ndarray
    fixed: np.ndarray
    timeseries: dict[str, np.ndarray]
    summary: dict[str, Any]
    scene: dict[str, Any]
    snapshot_t: np.ndarray
    fluid: dict[str, np.ndarray] = field(default_factory=dict)
    fluid_force_description: str = ""
    scene_object: Any = None

    @property
    def n_snapshots(self) -> int:
        return int(self.snapshot_t.size)

    @property
    def gravity(self) -> np.ndarray:
        """Non-contact body acceleration other than the fluid force, shape (3,) [g~].

        Full gravity g = s/(s-1) along the slope (buoyancy has no streamwise part, supplement
        Eq. S17b), and buoyancy-reduced gravity g~ cos(alpha) = cos(alpha) normal to the bed.
        """
        alpha = math.radians(self.slope_deg)
        g_full = self.s / (self.s - 1.0)
        return np.array([g_full * math.sin(alpha), 0.0, -math.cos(alpha)])

    @property
    def added_mass_ratio(self) -> float:
        """epsilon = C_a rho_f/rho_p (C_a = ``constants.ADDED_MASS_COEFFICIENT`` = 0.5) when the run had added
        mass, else 0.

        From the loaded scene (``Scene.added_mass_ratio``, the simulation's rule); for a RunData built by hand
        without one, from its scene dict: ``resolved.added_mass_enabled`` when present, else
        ``physics.added_mass`` ("auto" = on for s < ``constants.ADDED_MASS_AUTO_MAX_S``)."""
        if self.scene_object is not None:
            return self.scene_object.added_mass_ratio
        res = self.scene.get("resolved", {}) if isinstance(self.scene, dict) else {}
        on = res.get("added_mass_enabled")
        if on is None:
            am = (self.scene.get("physics") or {}).get("added_mass", "auto")
            on = self.s < ADDED_MASS_AUTO_MAX_S if am == "auto" else bool(am)
        return ADDED_MASS_COEFFICIENT / self.s if on else 0.0

    @property
    def fluid_force_has_added_mass(self) -> bool:
        """True when ``fluid_force`` already holds the added-mass force (m dv/dt = F^c + m g + fluid_force;
        run.h5 written at commit 35e0606: "drag + added-mass force on each grain"), False where it is the drag
        only and the added mass sits in the inertial mass ("drag on each grain ... added mass is in the inertial
        mass" before, "drag on each grain ...; with added mass on, (1 + 0.5/s) m dv/dt = ..." after 35e0606 was
        reverted). Read from the dataset's ``description`` attribute."""
        d = self.fluid_force_description.lower()
        return "added-mass force" in d  # 35e0606: "drag + added-mass force on each grain ..."

    @property
    def added_mass_correction(self) -> float:
        """The epsilon the analysis must still fold into the non-contact acceleration: ``added_mass_ratio`` for
        drag-only ``fluid_force`` (old files), 0 when ``fluid_force`` includes the added-mass force."""
        return 0.0 if self.fluid_force_has_added_mass else self.added_mass_ratio

    @property
    def has_every_step_dissipation(self) -> bool:
        """True when ``/timeseries`` holds the every-step D^c*, D^d* of paper Eq. (2) (runs since commit
        266c9c1); older files have only the snapshots to estimate them from."""
        return "D_c_star" in self.timeseries and "D_d_star" in self.timeseries

    def onthefly_rows(self) -> dict[str, Any] | None:
        """The rows of ``/profiles_onthefly`` (every field, "t", "t_start", "n_samples", "edges" and the group
        attributes "every", "interval", "dt", "area"), or None for a run.h5 without it (``onthefly.py``)."""
        with open_run(self.path) as folder:
            return folder.profile_rows

    def snapshots(self, start: int = 0, stop: int | None = None, stride: int = 1) -> Iterator[Snapshot]:
        """Yield snapshots ``start:stop:stride`` one at a time (memory: one snapshot)."""
        with open_run(self.path) as folder:
            yield from folder.snapshots(start, stop, stride)

    def steady_start(self) -> int:
        """Index of the first snapshot to analyse: ``summary.json`` key ``steady_from`` (a time) or 0."""
        t0 = self.summary.get("steady_from", self.summary.get("steady_state_time"))
        if t0 is None or not math.isfinite(float(t0)) or self.snapshot_t.size == 0:
            return 0
        return int(np.searchsorted(self.snapshot_t, float(t0)))


def find_key(tree: Any, key: str) -> Any:
    """First value stored under ``key`` anywhere in a nested dict/list (depth first), else None."""
    if isinstance(tree, dict):
        if key in tree:
            return tree[key]
        for v in tree.values():
            found = find_key(v, key)
            if found is not None:
                return found
    elif isinstance(tree, list):
        for v in tree:
            found = find_key(v, key)
            if found is not None:
                return found
    return None


def scene_parameters(scene: dict[str, Any]) -> dict[str, float]:
    """(s, Ga, Theta, slope_deg, area) from a parsed scene dict (``[physics]``, ``[domain]`` tables), for scene
    dicts that are not a run folder's (``read_run`` takes these numbers from the scene loader's ``Scene``).

    ``area`` = domain length * width [d^2]; a quasi-2D slab stored with width 0 has the paper's
    1 d width. Raises KeyError when s, Ga, Theta or the domain length is missing.
    """
    physics = scene.get("physics", scene)
    domain = scene.get("domain", scene)
    out: dict[str, float] = {}
    for key in ("s", "Ga", "Theta"):
        v = physics.get(key) if isinstance(physics, dict) else None
        v = find_key(scene, key) if v is None else v
        if v is None:
            raise KeyError(f"scene has no '{key}'")
        out[key] = float(v)
    slope = physics.get("slope_deg") if isinstance(physics, dict) else None
    out["slope_deg"] = float(slope if slope is not None else (find_key(scene, "slope_deg") or 0.0))
    length = domain.get("length") if isinstance(domain, dict) else None
    length = find_key(scene, "length") if length is None else length
    if length is None:
        raise KeyError("scene has no domain 'length'")
    width = domain.get("width") if isinstance(domain, dict) else None
    width = float(width) if width is not None else 1.0
    out["area"] = float(length) * (width if width > 0 else 1.0)
    return out


def read_run(run_dir: str | Path) -> RunData:
    """Open the run folder ``run_dir`` (``demcouple.io.run_folder.open_run``); snapshots stay on disk.

    s, Ga, Theta, slope_deg and the bed area come from the resolved scene as the scene loader reads it
    (``RunFolder.scene``: physics.s, physics.Ga, physics.Theta, physics.slope_deg, domain.area).

    Parameters
    ----------
    run_dir : path
        A run folder written by ``demcouple run``.
    """
    run_dir = Path(run_dir)
    with open_run(run_dir) as folder:
        scene = folder.scene
        p = folder.particles
        radius = p["radius"][...].astype(float)
        mass = p["mass"][...].astype(float)
        fixed = p["fixed"][...].astype(bool) if "fixed" in p else np.zeros(radius.size, bool)
        run = RunData(path=run_dir, s=float(scene.physics.s), Ga=float(scene.physics.Ga),
                      Theta=float(scene.physics.Theta), slope_deg=float(scene.physics.slope_deg),
                      area=float(scene.domain.area), radius=radius, mass=mass, fixed=fixed,
                      timeseries=folder.timeseries, summary=folder.summary, scene=folder.scene_dict,
                      snapshot_t=folder.snapshot_t, fluid=folder.fluid,
                      fluid_force_description=folder.description("snapshots/fluid_force"),
                      scene_object=scene)
    return run
