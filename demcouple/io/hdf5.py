"""run.h5 writer and reader (layout in ARCHITECTURE.md, ``format_version`` 1).

All datasets are created when the file is created and the file is then switched to SWMR mode
(single writer, multiple readers): every append is followed by a flush, so the file is readable at any
moment, also after the writer was killed with SIGKILL (HDF5's SWMR guarantees a consistent file on disk
between flushes). On resume, datasets are truncated to the sample counts of the checkpoint, so a resumed
run has no gap and no duplicated samples.
"""
from __future__ import annotations

import json
from pathlib import Path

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
}
SNAPSHOT_VECTORS = {
    "position": ("d", "grain centres"),
    "velocity": ("sqrt(g~ d)", "grain velocities"),
    "omega": ("sqrt(g~/d)", "angular velocities"),
    "contact_force": ("rho_p g~ d^3", "total contact force on each grain (walls included)"),
    "fluid_force": ("rho_p g~ d^3", "drag on each grain (buoyancy and gravity excluded; added mass is in "
                                    "the inertial mass)"),
}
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
                 z_faces=None, counts: dict | None = None):
        self.path = Path(path)
        n = radius.shape[0]
        self._n = n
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
                _ds(fl, name, (0, size), (None, size), "f8", (16, max(size, 1)), units, desc)
            self.file.swmr_mode = True
        else:
            self.file = h5py.File(self.path, "r+", libver="latest")
            self._truncate(counts)
            self.file.swmr_mode = True
        self.file.flush()

    def counts(self) -> dict:
        """Sample counts (for checkpoints)."""
        f = self.file
        return {"timeseries": int(f["timeseries/t"].shape[0]), "snapshots": int(f["snapshots/t"].shape[0]),
                "contacts": int(f["contacts/pair_i"].shape[0]), "fluid": int(f["fluid/t"].shape[0])}

    def _truncate(self, counts: dict) -> None:
        f = self.file
        for name in TIMESERIES:
            f["timeseries"][name].resize(counts["timeseries"], axis=0)
        for name in f["snapshots"]:
            f["snapshots"][name].resize(counts["snapshots"], axis=0)
        for name in f["contacts"]:
            f["contacts"][name].resize(counts["contacts"], axis=0)
        for name in f["fluid"]:
            if name != "z":
                f["fluid"][name].resize(counts["fluid"], axis=0)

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

    def close(self) -> None:
        if self.file.id.valid:
            self.file.flush()
            self.file.close()


class RunFileReader:
    """Read-only access to run.h5 (works while a run is writing it, and after a crash)."""

    def __init__(self, path):
        self.path = Path(path)
        try:
            self.file = h5py.File(self.path, "r", libver="latest", swmr=True)
        except OSError as exc:
            raise OSError(f"{self.path}: not a readable run.h5 ({exc})") from None
        if self.file.attrs.get("format_version") != FORMAT_VERSION:
            raise OSError(f"{self.path}: format_version {self.file.attrs.get('format_version')} is not "
                          f"{FORMAT_VERSION}")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        self.file.close()

    @property
    def scene(self) -> dict:
        return json.loads(self.file.attrs["scene_json"])

    def timeseries(self) -> dict[str, np.ndarray]:
        n = self.file["timeseries/t"].shape[0]
        return {name: self.file["timeseries"][name][:n] for name in TIMESERIES}

    @property
    def n_snapshots(self) -> int:
        return int(self.file["snapshots/t"].shape[0])

    def snapshot(self, k: int) -> dict[str, np.ndarray]:
        sn, c = self.file["snapshots"], self.file["contacts"]
        out = {"t": float(sn["t"][k])}
        for name in SNAPSHOT_VECTORS:
            out[name] = sn[name][k]
        start, count = int(sn["contact_start"][k]), int(sn["contact_count"][k])
        for name in ("pair_i", "pair_j", "force", "branch"):
            out["contact_" + name] = c[name][start:start + count]
        return out

    def fluid(self) -> dict[str, np.ndarray]:
        fl = self.file["fluid"]
        n = fl["t"].shape[0]
        out = {"z": fl["z"][:]}
        for name in ("t", "u", "l_m", "phi", "tau_f", "drag_force_density"):
            out[name] = fl[name][:n]
        return out

    def particles(self) -> dict[str, np.ndarray]:
        p = self.file["particles"]
        return {name: p[name][:] for name in p}
