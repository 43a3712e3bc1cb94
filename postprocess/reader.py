"""Read a run folder (``run.h5`` + ``summary.json``, layout of ARCHITECTURE.md) into plain arrays.

Owns: ``RunData``, ``Snapshot``, ``read_run``, ``scene_parameters``. Reads files only (h5py, json);
never imports the simulation, kernels or ``demcouple.io`` writers. Internal units: d = rho_p = g~ = 1.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from demcouple.io.hdf5 import complete_snapshot_count

__all__ = ["RunData", "Snapshot", "read_run", "scene_parameters", "find_key"]


@dataclass(frozen=True)
class Snapshot:
    """One sampled particle state with its contacts (internal units d = rho_p = g~ = 1).

    Attributes
    ----------
    t : float
        Time [sqrt(d/g~)].
    position, velocity : ndarray, shape (n_particles, 3)
        Centres [d] and velocities [sqrt(g~ d)].
    contact_force : ndarray, shape (n_particles, 3)
        Total contact force on each grain (walls included) [rho_p g~ d^3].
    fluid_force : ndarray, shape (n_particles, 3)
        Drag, plus the added-mass force in files written after commit 35e0606 (older files: drag only, the
        added mass sits in the inertial mass m (1 + C_a/s)); see ``RunData.added_mass_correction``.
        No gravity or buoyancy [rho_p g~ d^3].
    pair_i, pair_j : ndarray, shape (n_contacts,), int
        Contact pairs (each pair once).
    pair_force : ndarray, shape (n_contacts, 3)
        Force on i by j [rho_p g~ d^3].
    pair_branch : ndarray, shape (n_contacts, 3)
        x_i - x_j with the periodic image [d].
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    contact_force: np.ndarray
    fluid_force: np.ndarray
    pair_i: np.ndarray
    pair_j: np.ndarray
    pair_force: np.ndarray
    pair_branch: np.ndarray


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
        ``summary.json`` (empty when absent).
    scene : dict
        ``scene_json`` root attribute, parsed.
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
        """epsilon = C_a rho_f/rho_p (C_a = 0.5) when the run had added mass, else 0.

        From the stored scene: ``resolved.added_mass_enabled`` when present, else ``physics.added_mass``
        ("auto" = on for s < 100, the simulation's rule)."""
        res = self.scene.get("resolved", {}) if isinstance(self.scene, dict) else {}
        on = res.get("added_mass_enabled")
        if on is None:
            am = (self.scene.get("physics") or {}).get("added_mass", "auto")
            on = self.s < 100.0 if am == "auto" else bool(am)
        return 0.5 / self.s if on else 0.0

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
        with h5py.File(self.path / "run.h5", "r") as f:
            if "profiles_onthefly" not in f:
                return None
            g = f["profiles_onthefly"]
            n = g["t"].shape[0]
            out: dict[str, Any] = {k: g[k][:n] for k in g if k != "edges"}
            out["edges"] = g["edges"][...]
            out.update({k: v for k, v in g.attrs.items() if k != "description"})
        return out

    def snapshots(self, start: int = 0, stop: int | None = None, stride: int = 1) -> Iterator[Snapshot]:
        """Yield snapshots ``start:stop:stride`` one at a time (memory: one snapshot)."""
        yield from _iter_snapshots(self.path / "run.h5", start, stop, stride)

    def steady_start(self) -> int:
        """Index of the first snapshot to analyse: ``summary.json`` key ``steady_from`` (a time) or 0."""
        t0 = self.summary.get("steady_from", self.summary.get("steady_state_time"))
        if t0 is None or self.snapshot_t.size == 0:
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
    """(s, Ga, Theta, slope_deg, area) from a parsed scene (``[physics]``, ``[domain]`` tables).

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
    """Open ``run_dir/run.h5`` (format_version 1) and ``summary.json``; snapshots stay on disk.

    Parameters
    ----------
    run_dir : path
        A run folder written by ``demcouple run``.
    """
    run_dir = Path(run_dir)
    h5 = run_dir / "run.h5"
    if not h5.exists():
        raise FileNotFoundError(f"{h5} not found")
    summary: dict[str, Any] = {}
    if (run_dir / "summary.json").exists():
        summary = json.loads((run_dir / "summary.json").read_text())
    with h5py.File(h5, "r") as f:
        version = int(f.attrs.get("format_version", 1))
        if version != 1:
            raise ValueError(f"{h5}: format_version {version} not supported (expected 1)")
        scene = json.loads(_as_str(f.attrs["scene_json"]))
        par = scene_parameters(scene)
        res_area = (scene.get("resolved") or {}).get("area")
        if res_area:
            par["area"] = float(res_area)
        p = f["particles"]
        radius = p["radius"][...].astype(float)
        mass = p["mass"][...].astype(float)
        fixed = p["fixed"][...].astype(bool) if "fixed" in p else np.zeros(radius.size, bool)
        ts = {k: f["timeseries"][k][...] for k in f["timeseries"]} if "timeseries" in f else {}
        snap_t = f["snapshots/t"][:complete_snapshot_count(f)] if "snapshots/t" in f else np.zeros(0)
        ff_desc = _as_str(f["snapshots/fluid_force"].attrs.get("description", "")) if "snapshots/fluid_force" in f else ""
        fluid = {k: f["fluid"][k][...] for k in f["fluid"]} if "fluid" in f else {}
    return RunData(path=run_dir, radius=radius, mass=mass, fixed=fixed, timeseries=ts, summary=summary,
                   scene=scene, snapshot_t=snap_t, fluid=fluid, fluid_force_description=ff_desc, **par)


def _as_str(v: Any) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def _iter_snapshots(h5: Path, start: int, stop: int | None, stride: int) -> Iterator[Snapshot]:
    with h5py.File(h5, "r") as f:
        s = f["snapshots"]
        n = complete_snapshot_count(f)
        has_contacts = "contacts" in f and "contact_start" in s
        for k in range(start, n if stop is None else min(stop, n), stride):
            n_particles = s["position"].shape[1]
            zeros = np.zeros((n_particles, 3))
            if has_contacts:
                c0, nc = int(s["contact_start"][k]), int(s["contact_count"][k])
                c = f["contacts"]
                pi, pj = c["pair_i"][c0:c0 + nc], c["pair_j"][c0:c0 + nc]
                pf, pb = c["force"][c0:c0 + nc], c["branch"][c0:c0 + nc]
            else:
                pi = pj = np.zeros(0, np.int32)
                pf = pb = np.zeros((0, 3))
            yield Snapshot(
                t=float(s["t"][k]), position=s["position"][k], velocity=s["velocity"][k],
                contact_force=s["contact_force"][k] if "contact_force" in s else zeros,
                fluid_force=s["fluid_force"][k] if "fluid_force" in s else zeros,
                pair_i=pi.astype(np.int64), pair_j=pj.astype(np.int64),
                pair_force=np.asarray(pf, float), pair_branch=np.asarray(pb, float))
