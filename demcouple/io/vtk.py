"""ParaView output: grains as ``.vtu`` vertex clouds, the fluid column as a ``.vtp`` polyline, ``.pvd`` series.

Owns the VTK file layout, its readers and the ``VTKWriter`` plug-in. Data files are written through pyvista
(VTK's XML writers); only the ``.pvd`` index is XML written here (xml.etree). Imports numpy and pyvista only,
never kernels or ``Simulation``; pyvista is imported lazily so the ``.pvd`` helpers stay light.

Size of a frame (``byte_format="appended"``, the default: raw appended binary, zlib-compressed blocks).
Per grain, uncompressed: position 24 B, radius 8, velocity 24, angular_velocity 24, drag 24 (float64),
contact_count 4 (int32), glued 1 (uint8), and the vertex cell 17 (int64 connectivity + offset, uint8 type):
``BYTES_PER_GRAIN = 150`` B, plus at most 4 kB of XML header per file (``HEADER_BYTES``). zlib shrinks the
int and cell arrays; measured on random float64 state the files hold about 105 B per grain, so
``estimate_bytes_per_frame`` is an upper bound (~1.4x). Example: 2000 grains are at most 0.3 MB per frame
(0.21 MB measured), so a 200 MB budget holds at least 650 frames; pick the interval with ``interval_for_budget``.
"""
from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from demcouple.schedules import Callback

__all__ = [
    "BYTES_PER_GRAIN",
    "PARTICLE_ARRAYS",
    "PVDCollection",
    "VTKWriter",
    "estimate_bytes_per_frame",
    "interval_for_budget",
    "read_particles",
    "read_profile",
    "read_pvd",
    "write_particles",
    "write_profile",
]

#: write_particles argument -> (array name in the file, dtype in the file)
PARTICLE_ARRAYS: dict[str, tuple[str, type]] = {
    "radius": ("radius", np.float64),
    "velocity": ("velocity", np.float64),
    "omega": ("angular_velocity", np.float64),
    "n_contacts": ("contact_count", np.int32),
    "fixed": ("glued", np.uint8),
    "fluid_force": ("drag", np.float64),
}

BYTES_PER_GRAIN = 24 + 8 + 24 + 24 + 24 + 4 + 1 + 17  # see the module docstring
BYTES_PER_FLUID_NODE = 24 + 8 * 2 + 8 * 2 + 8 * 2  # point + 2 point arrays + 2 cell arrays + line cell
HEADER_BYTES = 4096  # XML header of one data file, generous
BYTE_FORMATS = ("appended", "binary", "ascii")


# ----------------------------------------------------------------------------------------------------------
# Data files
# ----------------------------------------------------------------------------------------------------------

def _as_array(a: Any, shape: tuple[int, ...], dtype: type, name: str) -> np.ndarray:
    """Copy ``a`` into a new contiguous array of ``dtype`` (never a view of simulation state)."""
    out = np.array(a, dtype=dtype, copy=True, order="C")
    if out.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {out.shape}")
    return out


def _save(mesh: Any, path: Path, byte_format: str) -> None:
    """Write ``mesh`` with VTK's XML writer to a temporary file, then rename it onto ``path``."""
    import pyvista as pv

    if byte_format not in BYTE_FORMATS:
        raise ValueError(f"byte_format must be one of {BYTE_FORMATS}, got {byte_format!r}")
    path = Path(path)
    cls = {".vtu": pv.XMLUnstructuredGridWriter, ".vtp": pv.XMLPolyDataWriter,
           ".vtr": pv.XMLRectilinearGridWriter}.get(path.suffix)
    if cls is None:
        raise ValueError(f"{path}: extension must be .vtu, .vtp or .vtr")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent or ".")
    os.close(fd)
    try:
        writer = cls(tmp, mesh)
        vtk_writer = writer.writer
        if byte_format == "ascii":
            vtk_writer.SetDataModeToAscii()
        elif byte_format == "binary":
            vtk_writer.SetDataModeToBinary()
        else:
            vtk_writer.SetDataModeToAppended()
            vtk_writer.EncodeAppendedDataOff()  # raw bytes, not base64
        writer.compression = None if byte_format == "ascii" else "zlib"
        writer.write()
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_particles(
    path: str | os.PathLike,
    position: np.ndarray,
    radius: np.ndarray,
    velocity: np.ndarray,
    omega: np.ndarray,
    n_contacts: np.ndarray,
    fixed: np.ndarray,
    fluid_force: np.ndarray,
    byte_format: str = "appended",
    field_data: dict[str, float] | None = None,
    **extra_point_data: np.ndarray,
) -> None:
    """Write one grain frame as a ``.vtu`` of vertex cells (atomically: temporary file, then rename).

    Parameters
    ----------
    path : path ending in ``.vtu``
    position : (n_particles, 3) float [d]
    radius : (n_particles,) float [d], written as ``radius``
    velocity : (n_particles, 3) float [sqrt(g~ d)], written as ``velocity``
    omega : (n_particles, 3) float [sqrt(g~/d)], written as ``angular_velocity``
    n_contacts : (n_particles,) int, written as ``contact_count`` (int32)
    fixed : (n_particles,) bool or uint8, written as ``glued`` (uint8)
    fluid_force : (n_particles, 3) float [rho_p g~ d^3], written as ``drag``
    byte_format : ``"appended"`` (raw, zlib), ``"binary"`` (inline base64, zlib) or ``"ascii"``
    field_data : name -> scalar stored once per file (``VTKWriter`` stores ``time`` and ``step``)
    **extra_point_data : (n_particles, ...) arrays written under their keyword name (dtype kept)
    """
    import pyvista as pv

    position = _as_array(position, np.shape(position), np.float64, "position")
    if position.ndim != 2 or position.shape[1] != 3:
        raise ValueError(f"position: expected shape (N, 3), got {position.shape}")
    n = position.shape[0]
    given = dict(radius=radius, velocity=velocity, omega=omega, n_contacts=n_contacts, fixed=fixed,
                 fluid_force=fluid_force)
    cells = {pv.CellType.VERTEX: np.arange(n, dtype=np.int64).reshape(n, 1)}
    mesh = pv.UnstructuredGrid(cells, position)
    for key, (name, dtype) in PARTICLE_ARRAYS.items():
        shape = (n, 3) if key in ("velocity", "omega", "fluid_force") else (n,)
        mesh.point_data[name] = _as_array(given[key], shape, dtype, key)
    for name, values in extra_point_data.items():
        values = np.array(values, copy=True, order="C")
        if values.shape[:1] != (n,):
            raise ValueError(f"{name}: expected leading dimension {n}, got shape {values.shape}")
        mesh.point_data[name] = values
    for name, value in (field_data or {}).items():
        mesh.field_data[name] = np.atleast_1d(np.array(value))
    _save(mesh, Path(path), byte_format)


def read_particles(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a ``write_particles`` file back.

    Returns
    -------
    dict with the ``write_particles`` argument names (``position``, ``radius``, ``velocity``, ``omega``,
    ``n_contacts``, ``fixed``, ``fluid_force``), any extra point arrays under their file name, and
    ``field_data`` (name -> array).
    """
    import pyvista as pv

    mesh = pv.read(os.fspath(path))
    out: dict[str, np.ndarray] = {"position": np.array(mesh.points, dtype=np.float64).reshape(-1, 3)}
    file_to_arg = {name: key for key, (name, _) in PARTICLE_ARRAYS.items()}
    for name in mesh.point_data.keys():
        out[file_to_arg.get(name, name)] = np.array(mesh.point_data[name])
    out["field_data"] = {k: np.array(mesh.field_data[k]) for k in mesh.field_data.keys()}
    return out


def write_profile(
    path: str | os.PathLike,
    z: np.ndarray,
    point_data: dict[str, np.ndarray] | None = None,
    cell_data: dict[str, np.ndarray] | None = None,
    x: float = 0.0,
    byte_format: str = "appended",
) -> None:
    """Write the 1D fluid column as a ``.vtp`` polyline of ``n - 1`` segments along z at (x, 0).

    Parameters
    ----------
    path : path ending in ``.vtp``
    z : (n,) float [d], node (face) heights
    point_data : name -> (n,) arrays on the nodes, e.g. ``u`` [sqrt(g~ d)], ``l_m`` [d]
    cell_data : name -> (n - 1,) arrays on the segments, e.g. ``phi`` [-], ``tau_f`` [rho_p g~ d]
    x : float [d], streamwise position of the line (put it beside the bed)
    byte_format : as in ``write_particles``
    """
    import pyvista as pv

    z = _as_array(z, np.shape(z), np.float64, "z")
    if z.ndim != 1 or z.size < 2:
        raise ValueError(f"z: expected shape (n,) with n >= 2, got {z.shape}")
    n = z.size
    points = np.column_stack([np.full(n, float(x)), np.zeros(n), z])
    seg = np.arange(n - 1, dtype=np.int64)
    lines = np.column_stack([np.full(n - 1, 2, dtype=np.int64), seg, seg + 1]).ravel()
    mesh = pv.PolyData(points, lines=lines)
    for name, values in (point_data or {}).items():
        mesh.point_data[name] = _as_array(values, (n,), np.float64, name)
    for name, values in (cell_data or {}).items():
        mesh.cell_data[name] = _as_array(values, (n - 1,), np.float64, name)
    _save(mesh, Path(path), byte_format)


def write_channel(
    path: str | os.PathLike,
    x_edges: np.ndarray,
    z: np.ndarray,
    cell_data: dict[str, np.ndarray],
    byte_format: str = "appended",
) -> None:
    """Write an x–z fluid channel as a ``.vtr`` rectilinear grid of nx × n cells in the plane y = 0.

    Parameters
    ----------
    path : path ending in ``.vtr``
    x_edges : (nx + 1,) float [d], column edges
    z : (n + 1,) float [d], face heights
    cell_data : name -> (nx, n) arrays per column and cell, e.g. ``u``, ``w`` [sqrt(g~ d)], ``phi`` [-]
    byte_format : as in ``write_particles``
    """
    import pyvista as pv

    x_edges = _as_array(x_edges, np.shape(x_edges), np.float64, "x_edges")
    z = _as_array(z, np.shape(z), np.float64, "z")
    nx, n = x_edges.size - 1, z.size - 1
    if nx < 1 or n < 1:
        raise ValueError(f"x_edges, z: need at least 2 values each, got {x_edges.size}, {z.size}")
    mesh = pv.RectilinearGrid(x_edges, np.zeros(1), z)
    for name, values in cell_data.items():
        a = _as_array(values, (nx, n), np.float64, name)
        mesh.cell_data[name] = np.ascontiguousarray(a.T).ravel()  # VTK order: x fastest, then z
    _save(mesh, Path(path), byte_format)


def read_profile(path: str | os.PathLike) -> dict[str, Any]:
    """Read a ``write_profile`` file: ``{"z", "x", "point_data": {...}, "cell_data": {...}}``."""
    import pyvista as pv

    mesh = pv.read(os.fspath(path))
    pts = np.array(mesh.points, dtype=np.float64)
    return {
        "z": pts[:, 2].copy(),
        "x": float(pts[0, 0]) if len(pts) else 0.0,
        "point_data": {k: np.array(mesh.point_data[k]) for k in mesh.point_data.keys()},
        "cell_data": {k: np.array(mesh.cell_data[k]) for k in mesh.cell_data.keys()},
    }


# ----------------------------------------------------------------------------------------------------------
# .pvd collection
# ----------------------------------------------------------------------------------------------------------

class PVDCollection:
    """A ParaView ``.pvd`` time series, rewritten atomically after every ``add``.

    The index is written to a temporary file in the same folder, fsynced and renamed over ``path``
    (``os.replace``), so a reader or a killed process only ever sees the old or the new complete file.
    File paths are stored relative to the ``.pvd``'s folder. With ``append=True`` an existing index is
    loaded (for resumed runs); otherwise a new, empty one is written at once.
    """

    def __init__(self, path: str | os.PathLike, append: bool = False) -> None:
        self.path = Path(path)
        self.entries: list[tuple[float, str, int]] = []
        if append and self.path.exists():
            self.entries = [(t, f, p) for t, f, p in _parse_pvd(self.path)]
        self._flush()

    def add(self, time: float, relative_file_path: str, part: int = 0) -> None:
        """Append one dataset at simulated ``time`` [sqrt(d/g~)] and rewrite the index."""
        self.entries.append((float(time), str(relative_file_path), int(part)))
        self._flush()

    def truncate_after(self, time: float) -> None:
        """Drop entries later than ``time`` (a resumed run rewrites those frames) and rewrite the index."""
        self.entries = [e for e in self.entries if e[0] <= time]
        self._flush()

    def _flush(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
        coll = ET.SubElement(root, "Collection")
        for t, f, p in self.entries:
            ET.SubElement(coll, "DataSet", timestep=repr(t), group="", part=str(p), file=f)
        ET.indent(root)
        data = ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise


def _parse_pvd(path: Path) -> list[tuple[float, str, int]]:
    root = ET.parse(path).getroot()
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        raise ValueError(f"{path}: not a VTK Collection (.pvd) file")
    return [(float(d.get("timestep")), d.get("file"), int(d.get("part", "0"))) for d in root.iter("DataSet")]


def read_pvd(path: str | os.PathLike) -> list[tuple[float, str]]:
    """Return ``[(time, file), ...]`` of a ``.pvd``, files relative to its folder as stored."""
    return [(t, f) for t, f, _ in _parse_pvd(Path(path))]


# ----------------------------------------------------------------------------------------------------------
# Sizes and the writer plug-in
# ----------------------------------------------------------------------------------------------------------

def estimate_bytes_per_frame(n_particles: int, n_fluid_cells: int = 0) -> int:
    """Upper bound of the bytes one ``VTKWriter`` frame takes (grain file + fluid file, default format).

    Parameters
    ----------
    n_particles : number of grains
    n_fluid_cells : number of fluid cells (0: no fluid file)
    """
    size = HEADER_BYTES + BYTES_PER_GRAIN * int(n_particles)
    if n_fluid_cells > 0:
        size += HEADER_BYTES + BYTES_PER_FLUID_NODE * (int(n_fluid_cells) + 1)
    return size


def interval_for_budget(n_particles: int, t_end: float, budget_bytes: float = 200e6,
                        n_fluid_cells: int = 0) -> float:
    """Smallest output interval [sqrt(d/g~)] that keeps frames at ``0, dt, ..., t_end`` under the budget."""
    frames = int(budget_bytes // estimate_bytes_per_frame(n_particles, n_fluid_cells))
    if frames < 2:
        raise ValueError(f"budget of {budget_bytes:g} B holds fewer than two frames")
    return float(t_end) / (frames - 1)


class VTKWriter:
    """Writer plug-in: ``vtk/grains_NNNNNN.vtu`` + ``vtk/grains.pvd`` and ``vtk/fluid_NNNNNN.vtp`` + ``fluid.pvd``
    (and ``fluid_xz_NNNNNN.vtr`` + ``fluid_xz.pvd`` when ``sim.channel_profile`` is an x–z channel).

    Follows the writer protocol (``is_due``, ``write``, ``close``) and never modifies the simulation: it
    reads ``sim.time``, ``sim.step``, ``sim.state.{position, velocity, omega, radius, fixed}``,
    ``sim.contact_count()``, ``sim.fluid_force`` and ``sim.fluid_profile`` (None or an object with
    ``z, u, l_m`` on faces and ``tau_f, phi`` on cells) and copies every array before writing.

    Parameters
    ----------
    out_dir : run folder; files go to ``out_dir/vtk/``
    interval : float [sqrt(d/g~)], simulated time between frames; due at t = 0 and at multiples of it
    profile_x : float [d], x of the fluid line (default -2, just upstream of the grains)
    byte_format : see ``write_particles``
    resume_time : float [sqrt(d/g~)] or None. When resuming a run at this time, the existing series is
        kept up to (not including) it; later frames are dropped and rewritten, so there is no gap and
        no duplicate. None starts a new series.
    """

    def __init__(self, out_dir: str | os.PathLike, interval: float, profile_x: float = -2.0,
                 byte_format: str = "appended", resume_time: float | None = None) -> None:
        if not interval > 0:
            raise ValueError(f"interval must be > 0, got {interval}")
        if byte_format not in BYTE_FORMATS:
            raise ValueError(f"byte_format must be one of {BYTE_FORMATS}, got {byte_format!r}")
        self.interval = float(interval)
        self.profile_x = float(profile_x)
        self.byte_format = byte_format
        self.dir = Path(out_dir) / "vtk"
        self.dir.mkdir(parents=True, exist_ok=True)
        resume = resume_time is not None
        self.grains = PVDCollection(self.dir / "grains.pvd", append=resume)
        self.fluid = PVDCollection(self.dir / "fluid.pvd", append=resume)
        self.channel: PVDCollection | None = None  # fluid_xz.pvd, opened at the first x-z channel frame
        if resume and (self.dir / "fluid_xz.pvd").exists():
            self.channel = PVDCollection(self.dir / "fluid_xz.pvd", append=True)
        self._next_k = 0  # index of the next multiple of interval that is due
        if resume:
            # frames at or after the resume time come from the killed run: drop them, they are rewritten
            cut = float(resume_time) - 1e-9 * self.interval
            self.grains.truncate_after(cut)
            self.fluid.truncate_after(cut)
            if self.channel is not None:
                self.channel.truncate_after(cut)
            self._next_k = int(np.ceil(float(resume_time) / self.interval - 1e-9))
        self.count = len(self.grains.entries)

    def _k_after(self, t: float) -> int:
        """Index of the first multiple of the interval strictly after ``t`` (with round-off slack)."""
        return int(np.floor(t / self.interval + 1e-9)) + 1

    def is_due(self, t: float) -> bool:
        """True at t = 0 and once per multiple of ``interval`` (the first step at or after it)."""
        return t >= (self._next_k - 1e-9) * self.interval

    def due(self, sim: Any) -> bool:
        """The frame schedule as a schedule of demcouple/schedules.py: ``is_due(sim.time)`` (the next frame
        moves on in ``write``; on resume it starts from ``resume_time``, so checkpoints need not hold it)."""
        return self.is_due(float(sim.time))

    def callback(self) -> Callback:
        """This writer as a plug-in of ``Simulation``: ``write`` on the frame schedule ``due``."""
        return Callback(self.write, self.due, name="vtk")

    def write(self, sim: Any) -> None:
        """Write one frame of ``sim`` (grains always, the fluid profile when ``sim.fluid_profile``)."""
        t = float(sim.time)
        st = sim.state
        name = f"grains_{self.count:06d}.vtu"
        write_particles(self.dir / name, st.position, st.radius, st.velocity, st.omega, sim.contact_count(),
                        st.fixed, sim.fluid_force, byte_format=self.byte_format,
                        field_data={"time": t, "step": int(sim.step)})
        prof = sim.fluid_profile
        if prof is not None:
            fname = f"fluid_{self.count:06d}.vtp"
            write_profile(self.dir / fname, prof.z, {"u": prof.u, "l_m": prof.l_m},
                          {"phi": prof.phi, "tau_f": prof.tau_f}, x=self.profile_x,
                          byte_format=self.byte_format)
            self.fluid.add(t, fname)
        channel = getattr(sim, "channel_profile", None)
        if channel is not None:  # x-z channel (fluid.openfoam.dims = 2): u, w, phi per column and cell
            if self.channel is None:
                self.channel = PVDCollection(self.dir / "fluid_xz.pvd")
            cname = f"fluid_xz_{self.count:06d}.vtr"
            nx = channel.u.shape[0]
            width = float(sim.state.box.length) / nx
            write_channel(self.dir / cname, np.arange(nx + 1) * width, channel.z,
                          {"u": 0.5 * (channel.u[:, 1:] + channel.u[:, :-1]),
                           "w": 0.5 * (channel.w[:, 1:] + channel.w[:, :-1]), "phi": channel.phi},
                          byte_format=self.byte_format)
            self.channel.add(t, cname)
        self.grains.add(t, name)  # last: the grain index only names complete frames
        self.count += 1
        self._next_k = self._k_after(t)

    def close(self) -> None:
        """Nothing is held open; every file and index is complete after each ``write``."""
