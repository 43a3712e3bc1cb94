"""run.h5 writer and reader (layout in ARCHITECTURE.md, ``format_version`` 1).

All datasets are created when the file is created and the file is then switched to SWMR mode
(single writer, multiple readers): every append is followed by a flush, so the file is readable at any
moment, also after the writer was killed with SIGKILL (HDF5's SWMR guarantees a consistent file on disk
between flushes). On resume, datasets are truncated to the sample counts of the checkpoint, so a resumed
run has no gap and no duplicated samples.

A SWMR writer killed with SIGKILL leaves the file-consistency flags of the superblock set: readers open the
file, but HDF5 refuses to reopen it for writing ("file is already open for write/SWMR write", the case of the
``h5clear`` tool). The writer then rebuilds the file on resume: everything up to the checkpoint's counts is
copied from a SWMR reader into a temporary file, which replaces run.h5 atomically (``os.replace``).
HDF5 says the same for a writer that is still alive, so each writer holds an exclusive ``flock`` on
``run.h5.lock`` (released by the kernel when the process dies, SIGKILL included): a second writer on the same
file, e.g. a resume while the run still goes on, is refused instead of rebuilding a file in use.
"""
from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: no writer lock
    fcntl = None

import h5py
import numpy as np

FORMAT_VERSION = 1

TIMESERIES = {  # name -> (units, description)
    "t": ("sqrt(d/g~)", "simulated time"),
    "kinetic_energy": ("rho_p g~ d^4", "total kinetic energy of the mobile grains (translation + rotation)"),
    "momentum_x_per_area": ("rho_p d sqrt(g~ d)", "sum of m v_x over all grains / bed area = Q"),
    "n_contacts": ("-", "number of touching pairs (walls included)"),
    "Q": ("rho_p d sqrt(g~ d)", "transport rate per unit width, sum m v_x / area"),
    "M": ("rho_p d", "mass per unit area above the provisional bed surface z_bed"),
    "Q_star": ("-", "Q / (rho_p d sqrt(s g~ d))"),
    "M_star": ("-", "M / (rho_p d)"),
    "max_overlap": ("d", "largest overlap"),
    "z_bed": ("d", "provisional bed surface: highest height with phi >= phi_max/2"),
    "n_top_grains": ("-", "grains within 2 d of the top wall"),
    "D_c_star": ("-", "contact dissipation rate (1/area) sum F^c_(x v_z) / (rho_p g~ d sqrt(s g~ d)), paper Eq. (2), "
                      "mean over every DEM step since the previous sample"),
    "D_d_star": ("-", "fluid-force (drag + added mass) dissipation rate, as D_c_star"),
}
SNAPSHOT_VECTORS = {
    "position": ("d", "grain centres"),
    "velocity": ("sqrt(g~ d)", "grain velocities"),
    "omega": ("sqrt(g~/d)", "angular velocities"),
    "contact_force": ("rho_p g~ d^3", "total contact force on each grain (walls included)"),
    "fluid_force": ("rho_p g~ d^3", "drag on each grain (buoyancy and gravity excluded); with added mass "
                                    "on, (1 + 0.5/s) m dv/dt = contact_force + m g + fluid_force"),
}
PROFILE_GROUP = "profiles_onthefly"
PROFILE_FIELDS = {  # name -> (units, description); demcouple/diagnostics/box_profiles.py has the equations
    "count": ("-", "grain centres in the box (mean per sample)"),
    "phi": ("-", "volume fraction, centre delta: sum V / (area dz) (supplement Eq. S6)"),
    "phi_slice": ("-", "volume fraction from the exact sphere-slice volumes inside the box"),
    "rho_phi_vx": ("rho_p sqrt(g~ d)", "momentum density sum m v_x / (area dz) = rho_p phi <v_x>"),
    "rho_phi_vz": ("rho_p sqrt(g~ d)", "sum m v_z / (area dz) = rho_p phi <v_z>"),
    "rho_phi_vxvx": ("rho_p g~ d", ("sum m v_x v_x / (area dz); kinetic stress P_kin_xx = this - "
                                    "rho_phi_vx^2/phi (time means)")),
    "rho_phi_vzvz": ("rho_p g~ d", "sum m v_z v_z / (area dz)"),
    "rho_phi_vzvx": ("rho_p g~ d", "sum m v_z v_x / (area dz); P_kin_zx = this - rho_phi_vz rho_phi_vx/phi"),
    "P_con_xx": ("rho_p g~ d", "contact stress (1/(area dz)) sum_pairs b_x F_x w (line kernel, Eq. S7)"),
    "P_con_zz": ("rho_p g~ d", "contact stress b_z F_z, line kernel; bottom-wall contacts included"),
    "P_con_zx": ("rho_p g~ d", "contact stress P_zx = b_z F_x (paper index order), line kernel"),
    "P_con_xz": ("rho_p g~ d", "contact stress P_xz = b_x F_z, line kernel"),
    "f_x": ("rho_p g~", ("non-contact force density rho_p phi <a_x>: gravity + drag + added-mass force "
                         "-m_a dv/dt (mobile grains), -contact force (glued grains)")),
    "f_z": ("rho_p g~", "rho_p phi <a_z>, as f_x (gravity net of buoyancy)"),
    "f_am_x": ("rho_p g~", "the added-mass part of f_x, -sum m_a dv_x/dt / (area dz)"),
    "f_am_z": ("rho_p g~", "the added-mass part of f_z"),
    "load_x": ("rho_p g~ d", "box average of -int_z^top rho_p phi <a_x> dz' (= P_zx in steady state)"),
    "load_z": ("rho_p g~ d", "box average of -int_z^top rho_p phi <a_z> dz' (= P_zz in steady state)"),
    "load_am_x": ("rho_p g~ d", "the added-mass part of load_x"),
    "load_am_z": ("rho_p g~ d", "the added-mass part of load_z"),
    "contact_power": ("rho_p g~ sqrt(g~ d)", "sum F^c_(x v_z) / (area dz) (paper Eq. 2 per box)"),
    "fluid_power": ("rho_p g~ sqrt(g~ d)", "sum F^d_(x v_z) / (area dz), fluid force incl. added mass"),
    "momentum_above_x": ("rho_p d sqrt(g~ d)", "instantaneous at t (not a mean): box average over z of "
                                               "(1/area) sum_{z_i > z} m v_x"),
    "momentum_above_z": ("rho_p d sqrt(g~ d)", "instantaneous at t: as momentum_above_x for m v_z"),
}
PROFILE_ROWS = {
    "t": ("sqrt(d/g~)", "end of the interval"),
    "t_start": ("sqrt(d/g~)", "start of the interval"),
    "n_samples": ("-", "DEM steps summed in the interval (one every 'every' steps)"),
}
log = logging.getLogger(__name__)


class RunFileError(OSError):
    """run.h5 cannot be reopened for a resume (missing, unreadable, or shorter than the checkpoint says)."""


UNITS = {"length": "d (mean grain diameter)", "density": "rho_p", "acceleration": "g~ = (1 - 1/s) g",
         "time": "sqrt(d/g~)", "velocity": "sqrt(g~ d)", "stress": "rho_p g~ d", "force": "rho_p g~ d^3"}


def _ds(group, name, shape, maxshape, dtype, chunks, units, description):
    ds = group.create_dataset(name, shape=shape, maxshape=maxshape, dtype=dtype, chunks=chunks)
    ds.attrs["units"] = units
    ds.attrs["description"] = description
    return ds


class RunFileWriter:
    """Appends time series, snapshots and fluid profiles to run.h5; never touches the simulation."""

    def __init__(self, path, *, scene_toml: str, scene_json: str, code_version: str, radius, mass, fixed,
                 z_faces=None, counts: dict | None = None, profiles: dict | None = None):
        """``profiles``: {"edges": (n_boxes + 1,), "attrs": {...}} creates ``/profiles_onthefly`` (or checks it
        on resume: other boxes or another cadence are a RunFileError)."""
        self.path = Path(path)
        self._profiles = profiles
        n = radius.shape[0]
        self._n = n
        self._lock = _lock_writer(self.path)
        try:
            self._open(counts, scene_toml, scene_json, code_version, radius, mass, fixed, z_faces)
        except BaseException:
            self._unlock()
            raise

    def _open(self, counts, scene_toml, scene_json, code_version, radius, mass, fixed, z_faces) -> None:
        n = self._n
        if counts is None:
            self.file = h5py.File(self.path, "w", libver="latest")
            f = self.file
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["code_version"] = code_version
            f.attrs["scene_toml"] = scene_toml
            f.attrs["scene_json"] = scene_json
            f.attrs["units"] = json.dumps(UNITS)
            p = f.create_group("particles")
            for name, arr, desc in (("radius", radius, "grain radius [d]"), ("mass", mass, "grain mass [rho_p d^3]"),
                                    ("fixed", fixed.astype(np.uint8), "1 = glued bottom grain")):
                ds = p.create_dataset(name, data=arr)
                ds.attrs["description"] = desc
            ts = f.create_group("timeseries")
            for name, (units, desc) in TIMESERIES.items():
                _ds(ts, name, (0,), (None,), "f8", (4096,), units, desc)
            sn = f.create_group("snapshots")
            _ds(sn, "t", (0,), (None,), "f8", (256,), "sqrt(d/g~)", "snapshot times")
            for name, (units, desc) in SNAPSHOT_VECTORS.items():
                _ds(sn, name, (0, n, 3), (None, n, 3), "f8", (1, n, 3), units, desc)
            _ds(sn, "contact_start", (0,), (None,), "i8", (256,), "-", "first row of this snapshot in /contacts")
            _ds(sn, "contact_count", (0,), (None,), "i8", (256,), "-", "number of contacts in this snapshot")
            c = f.create_group("contacts")
            _ds(c, "pair_i", (0,), (None,), "i4", (65536,), "-", "first grain")
            _ds(c, "pair_j", (0,), (None,), "i4", (65536,), "-", "second grain")
            _ds(c, "force", (0, 3), (None, 3), "f8", (16384, 3), "rho_p g~ d^3", "force on i by j")
            _ds(c, "branch", (0, 3), (None, 3), "f8", (16384, 3), "d", "x_i - x_j (periodic image)")
            fl = f.create_group("fluid")
            nf = 0 if z_faces is None else len(z_faces)
            zs = fl.create_dataset("z", data=np.zeros(0) if z_faces is None else np.asarray(z_faces))
            zs.attrs["units"] = "d"
            zs.attrs["description"] = "fluid grid faces (u and l_m live here; cell fields between them)"
            _ds(fl, "t", (0,), (None,), "f8", (256,), "sqrt(d/g~)", "profile times")
            for name, size, units, desc in (
                    ("u", nf, "sqrt(g~ d)", "streamwise fluid velocity at faces"),
                    ("l_m", nf, "d", "mixing length at faces"),
                    ("phi", max(nf - 1, 0), "-", "particle volume fraction per cell"),
                    ("tau_f", max(nf - 1, 0), "rho_p g~ d", "fluid shear stress per cell"),
                    ("drag_force_density", max(nf - 1, 0), "rho_p g~", "f_x: drag on grains per volume")):
                # no fluid (backend none): zero-width rows; h5py wants every chunk dimension <= maxshape
                _ds(fl, name, (0, size), (None, max(size, 1)), "f8", (16, max(size, 1)), units, desc)
            if self._profiles is not None:
                _create_profiles(f, self._profiles)
            self.file.swmr_mode = True
        else:
            self.file = _open_for_resume(self.path, counts)
            try:
                _truncate(self.file, counts)
                if self._profiles is not None:
                    _check_or_create_profiles(self.file, self._profiles)
            except RunFileError:
                self.file.close()
                raise
            self.file.swmr_mode = True
        self.file.flush()

    def record_source(self, source: dict) -> None:
        """A continued run (demcouple/continuation.py): the source run's ``path``, scene ``fingerprint``, final
        ``time`` and ``step`` as root attributes ``continued_from`` (JSON) and ``continued_from_<key>``."""
        f = self.file
        f.attrs["continued_from"] = json.dumps(source)
        for key in ("path", "fingerprint", "time", "step"):
            f.attrs["continued_from_" + key] = source[key]
        f.flush()

    def counts(self) -> dict:
        """Sample counts (for checkpoints)."""
        f = self.file
        out = {"timeseries": int(f["timeseries/t"].shape[0]), "snapshots": int(f["snapshots/t"].shape[0]),
               "contacts": int(f["contacts/pair_i"].shape[0]), "fluid": int(f["fluid/t"].shape[0])}
        if PROFILE_GROUP in f:
            out["profiles"] = int(f[PROFILE_GROUP + "/t"].shape[0])
        return out

    @staticmethod
    def _append(ds, values) -> None:
        values = np.asarray(values)
        k = ds.shape[0]
        ds.resize(k + values.shape[0], axis=0)
        ds[k:] = values

    def append_timeseries(self, rows: dict[str, list]) -> None:
        """Append buffered rows {name: [values...]} (all names of TIMESERIES) and flush."""
        ts = self.file["timeseries"]
        for name in TIMESERIES:
            self._append(ts[name], np.asarray(rows[name], dtype=np.float64))
        self.file.flush()

    def append_snapshot(self, t: float, vectors: dict[str, np.ndarray], pair_i, pair_j, force, branch) -> None:
        sn, c = self.file["snapshots"], self.file["contacts"]
        start = c["pair_i"].shape[0]
        self._append(c["pair_i"], pair_i.astype(np.int32))
        self._append(c["pair_j"], pair_j.astype(np.int32))
        self._append(c["force"], force)
        self._append(c["branch"], branch)
        for name in SNAPSHOT_VECTORS:
            self._append(sn[name], vectors[name][None])
        self._append(sn["contact_start"], [start])
        self._append(sn["contact_count"], [pair_i.shape[0]])
        self._append(sn["t"], [t])  # last: a snapshot counts once its time is written
        self.file.flush()

    def append_fluid(self, t: float, profile, drag_force_density) -> None:
        fl = self.file["fluid"]
        self._append(fl["u"], profile.u[None])
        self._append(fl["l_m"], profile.l_m[None])
        self._append(fl["phi"], profile.phi[None])
        self._append(fl["tau_f"], profile.tau_f[None])
        self._append(fl["drag_force_density"], np.asarray(drag_force_density)[None])
        self._append(fl["t"], [t])
        self.file.flush()

    def append_profiles(self, row: dict) -> None:
        """Append one interval row {PROFILE_FIELDS name: (n_boxes,), "t", "t_start", "n_samples"} and flush."""
        g = self.file[PROFILE_GROUP]
        for name in PROFILE_FIELDS:
            self._append(g[name], np.asarray(row[name], dtype=np.float64)[None])
        self._append(g["t_start"], [row["t_start"]])
        self._append(g["n_samples"], [row["n_samples"]])
        self._append(g["t"], [row["t"]])  # last: a row counts once its time is written
        self.file.flush()

    def profile_rows(self, names) -> dict[str, np.ndarray] | None:
        """The ``/profiles_onthefly`` rows written so far: {"edges", "t", "t_start", "n_samples", *names}, or None
        when the run has no such group (read back from the open file, so resumed runs see their earlier rows)."""
        if PROFILE_GROUP not in self.file:
            return None
        g = self.file[PROFILE_GROUP]
        n = g["t"].shape[0]
        out = {name: g[name][:n] for name in ("t", "t_start", "n_samples", *names)}
        out["edges"] = g["edges"][:]
        return out

    def close(self) -> None:
        if self.file.id.valid:
            self.file.flush()
            self.file.close()
        self._unlock()

    def _unlock(self) -> None:
        if self._lock is not None:
            self._lock.close()  # closing the descriptor releases the flock
            self._lock = None


def _lock_writer(path: Path):
    """Exclusive, non-blocking flock on PATH.lock for the writer's lifetime (None where there is no fcntl)."""
    if fcntl is None:
        return None
    lock_path = path.with_name(path.name + ".lock")
    fh = open(lock_path, "a")
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise RunFileError(f"{path}: another process is writing it ({lock_path.name} is locked); wait for that "
                           f"run to end or stop it first") from None
    return fh


def _create_profiles(f, profiles: dict) -> None:
    """The ``/profiles_onthefly`` group: static edges, attributes, empty resizable rows (before SWMR mode)."""
    edges = np.asarray(profiles["edges"], dtype=np.float64)
    nb = edges.size - 1
    g = f.create_group(PROFILE_GROUP)
    g.attrs["description"] = ("interval means of box profiles summed every 'every' DEM steps "
                              "(demcouple/diagnostics/box_profiles.py: equations; docs/postprocess.md: the momentum balance)")
    for key, value in profiles.get("attrs", {}).items():
        g.attrs[key] = value
    e = g.create_dataset("edges", data=edges)
    e.attrs["units"] = "d"
    e.attrs["description"] = "box edges (n_boxes + 1,)"
    for name, (units, desc) in PROFILE_ROWS.items():
        _ds(g, name, (0,), (None,), "i8" if name == "n_samples" else "f8", (256,), units, desc)
    for name, (units, desc) in PROFILE_FIELDS.items():
        _ds(g, name, (0, nb), (None, nb), "f8", (16, nb), units, desc)


def _check_or_create_profiles(f, profiles: dict) -> None:
    """On resume: create the group (a run.h5 written without it) or check that boxes and cadence are the same."""
    if PROFILE_GROUP not in f:
        _create_profiles(f, profiles)
        return
    g = f[PROFILE_GROUP]
    edges = np.asarray(profiles["edges"], dtype=np.float64)
    same = g["edges"].shape == edges.shape and np.array_equal(g["edges"][...], edges)
    same &= int(g.attrs.get("every", -1)) == int(profiles.get("attrs", {}).get("every", -1))
    if not same:
        raise RunFileError(f"{f.filename}: /{PROFILE_GROUP} was written with other boxes or another cadence; "
                           f"resume with the run's own run.profile_* keys")


def _resizable(f):
    """(dataset, count key) of every dataset that grows with the run."""
    for group, key in (("timeseries", "timeseries"), ("snapshots", "snapshots"), ("contacts", "contacts"),
                       ("fluid", "fluid"), (PROFILE_GROUP, "profiles")):
        if group not in f:
            continue
        for name, ds in f[group].items():
            if not (group == "fluid" and name == "z") and not (group == PROFILE_GROUP and name == "edges"):
                yield ds, key


def _truncate(f, counts: dict) -> None:
    """Cut every growing dataset to the checkpoint's count (never grow one: that would be a gap of zeros).
    A group the checkpoint has no count for (``/profiles_onthefly`` created after it) is cut to 0 rows."""
    counts = {"profiles": 0, **counts}
    for ds, key in _resizable(f):
        if ds.shape[0] < counts[key]:
            raise RunFileError(f"{f.filename}: {ds.name} holds {ds.shape[0]} rows but the checkpoint counts "
                               f"{counts[key]}: run.h5 lost data after the checkpoint was written; cannot resume")
    for ds, key in _resizable(f):
        ds.resize(counts[key], axis=0)


def _open_for_resume(path: Path, counts: dict):
    """run.h5 opened "r+"; rebuilt first if a killed SWMR writer left it locked (see the module docstring)."""
    if not path.exists():
        raise RunFileError(f"{path}: missing; the run folder's time series is gone, cannot resume")
    try:
        return h5py.File(path, "r+", libver="latest")
    except OSError as exc:
        log.warning("%s cannot be reopened for writing (%s): the writer was killed; rebuilding it from its "
                    "content up to the checkpoint", path.name, str(exc).split("(")[0].strip())
    rebuild(path, counts)
    try:
        return h5py.File(path, "r+", libver="latest")
    except OSError as exc:
        raise RunFileError(f"{path}: cannot be reopened for writing after the rebuild ({exc})") from None


def rebuild(path, counts: dict) -> None:
    """Rewrite run.h5 from a SWMR reader, cut to ``counts``, via a temporary file and an atomic rename.

    Like ``h5clear`` it leaves a file that can be opened for writing, and in addition it drops anything written
    after the checkpoint. The original is left untouched if anything fails.
    """
    path = Path(path)
    tmp = path.with_name(path.name + f".rebuild{os.getpid()}")
    try:
        try:
            src = h5py.File(path, "r", libver="latest", swmr=True)
        except OSError as exc:
            raise RunFileError(f"{path}: not readable, cannot resume ({exc})") from None
        with src, h5py.File(tmp, "w", libver="latest") as dst:
            for key, value in src.attrs.items():
                dst.attrs[key] = value
            for name in src:
                src.copy(src[name], dst, name=name)
            _truncate(dst, counts)
            dst.flush()
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def complete_snapshot_count(file) -> int:
    """Snapshots that every dataset of ``/snapshots`` and ``/contacts`` holds whole.

    A process killed between the appends of one snapshot (SIGKILL, power loss) can leave the datasets with
    different lengths on disk: HDF5 writes the new extents of the datasets back in its own order, not in the
    order of the appends (measured: ``/snapshots/t`` one longer than ``position`` after a SIGKILL). Readers count
    only the complete ones; a resume truncates to the checkpoint's counts anyway."""
    if "snapshots" not in file:
        return 0
    sn = file["snapshots"]
    n = min(sn[name].shape[0] for name in ("t", "contact_start", "contact_count", *SNAPSHOT_VECTORS) if name in sn)
    if "contacts" in file and "contact_start" in sn and n > 0:
        c = file["contacts"]
        n_contacts = min(c[name].shape[0] for name in ("pair_i", "pair_j", "force", "branch"))
        while n > 0 and int(sn["contact_start"][n - 1]) + int(sn["contact_count"][n - 1]) > n_contacts:
            n -= 1
    return int(n)


class RunFileFormatError(OSError, ValueError):
    """A file that is not a readable run.h5 of this ``FORMAT_VERSION`` (an OSError for the file, a ValueError for
    its content: ``except OSError`` and ``except ValueError`` both catch it)."""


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
        Total contact force on each grain (walls included) [rho_p g~ d^3] (zeros in a file without it).
    fluid_force : ndarray, shape (n_particles, 3)
        Drag, plus the added-mass force in files written after commit 35e0606 (older files: drag only, the
        added mass sits in the inertial mass m (1 + C_a/s)); see ``postprocess.reader.RunData.added_mass_correction``.
        No gravity or buoyancy [rho_p g~ d^3] (zeros in a file without it).
    pair_i, pair_j : ndarray, shape (n_contacts,), int64
        Contact pairs (each pair once).
    pair_force : ndarray, shape (n_contacts, 3)
        Force on i by j [rho_p g~ d^3].
    pair_branch : ndarray, shape (n_contacts, 3)
        x_i - x_j with the periodic image [d].
    omega : ndarray, shape (n_particles, 3), or None
        Angular velocities [sqrt(g~/d)] (None in a file without them).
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
    omega: np.ndarray | None = None


def _as_str(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


class RunFileReader:
    """Read-only access to run.h5 (works while a run is writing it, and after a crash): the one reader of the
    file (``demcouple.io.run_folder.RunFolder`` and ``postprocess`` read through it).

    Every method reads what the file holds (a file written by an older version or by hand may lack datasets) and
    counts only complete rows and snapshots (``complete_snapshot_count``). A missing file is a FileNotFoundError,
    one that is not a run.h5 of ``FORMAT_VERSION`` (a missing ``format_version`` counts as 1) a
    ``RunFileFormatError``."""

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path} not found")
        try:
            self.file = h5py.File(self.path, "r", libver="latest", swmr=True)
        except OSError as exc:
            raise RunFileFormatError(f"{self.path}: not a readable run.h5 ({exc})") from None
        version = self.file.attrs.get("format_version", FORMAT_VERSION)
        if version != FORMAT_VERSION:
            self.file.close()
            raise RunFileFormatError(f"{self.path}: format_version {version} is not {FORMAT_VERSION} "
                                     f"(not supported)")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self.file.id.valid:
            self.file.close()

    def attribute(self, name: str, default: str = "") -> str:
        """A root attribute as text (``code_version``, ``scene_toml``, ``scene_json``, ``units``)."""
        return _as_str(self.file.attrs[name]) if name in self.file.attrs else default

    @property
    def continued_from(self) -> dict | None:
        """The source run of a continued run (``RunFileWriter.record_source``), None for a run from a bed."""
        text = self.attribute("continued_from")
        return json.loads(text) if text else None

    @property
    def scene(self) -> dict:
        """The ``scene_json`` root attribute, parsed (the scene as written, with its ``resolved`` table)."""
        return json.loads(self.attribute("scene_json", "{}"))

    def timeseries(self) -> dict[str, np.ndarray]:
        """``/timeseries/*`` (the names of TIMESERIES first), cut to the rows every dataset holds."""
        if "timeseries" not in self.file:
            return {}
        g = self.file["timeseries"]
        names = [name for name in TIMESERIES if name in g] + [name for name in g if name not in TIMESERIES]
        if not names:
            return {}
        n = min(g[name].shape[0] for name in names)  # the complete rows (see complete_snapshot_count)
        return {name: g[name][:n] for name in names}

    @property
    def n_snapshots(self) -> int:
        return complete_snapshot_count(self.file)

    def snapshot_times(self) -> np.ndarray:
        """``/snapshots/t`` of the complete snapshots (empty when the file has none)."""
        if "snapshots" not in self.file or "t" not in self.file["snapshots"]:
            return np.zeros(0)
        return self.file["snapshots/t"][:complete_snapshot_count(self.file)]

    def snapshot(self, k: int) -> dict[str, np.ndarray]:
        sn, c = self.file["snapshots"], self.file["contacts"]
        out = {"t": float(sn["t"][k])}
        for name in SNAPSHOT_VECTORS:
            out[name] = sn[name][k]
        start, count = int(sn["contact_start"][k]), int(sn["contact_count"][k])
        for name in ("pair_i", "pair_j", "force", "branch"):
            out["contact_" + name] = c[name][start:start + count]
        return out

    def snapshots(self, start: int = 0, stop: int | None = None, stride: int = 1):
        """Yield the complete snapshots ``start:stop:stride`` as ``Snapshot`` one at a time (memory: one)."""
        if "snapshots" not in self.file:
            return
        f = self.file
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
                pair_force=np.asarray(pf, float), pair_branch=np.asarray(pb, float),
                omega=s["omega"][k] if "omega" in s else None)

    def dataset_description(self, name: str) -> str:
        """The ``description`` attribute of dataset ``name`` (e.g. "snapshots/fluid_force"), "" when absent."""
        if name not in self.file:
            return ""
        return _as_str(self.file[name].attrs.get("description", ""))

    def profiles(self) -> dict[str, np.ndarray] | None:
        """``/profiles_onthefly`` rows (every dataset of the group cut to the rows of "t", plus "edges" and the
        group attributes but its description), or None for a run.h5 without the group."""
        if PROFILE_GROUP not in self.file:
            return None
        g = self.file[PROFILE_GROUP]
        n = g["t"].shape[0]
        out = {name: g[name][:n] for name in g if name != "edges"}
        out["edges"] = g["edges"][...]
        out.update({k: v for k, v in g.attrs.items() if k != "description"})
        return out

    def fluid(self) -> dict[str, np.ndarray]:
        """``/fluid``: the faces "z" and every row dataset cut to the rows of "t" ({} without the group)."""
        if "fluid" not in self.file:
            return {}
        fl = self.file["fluid"]
        n = fl["t"].shape[0] if "t" in fl else None
        return {name: fl[name][...] if name == "z" or n is None else fl[name][:n] for name in fl}

    def particles(self) -> dict[str, np.ndarray]:
        p = self.file["particles"]
        return {name: p[name][:] for name in p}
