"""Case handling of the OpenFOAM backend: the install, the case cloned from ``case_template/`` per run, the entries
demcouple edits (``EDITED_ENTRIES``), the solver processes, and the one write → run → read → prune cycle of a
simpleFoam run that the column and the x–z channel share.

The only module of demcouple that imports PyFoam (``ParsedParameterFile``, for the ``EDITED_ENTRIES``); per-cell
fields are written by ``exchange_format`` (a PyFoam round trip costs 20–80 ms per field, docs/openfoam.md).
"""
from __future__ import annotations

import io
import os
import shutil
import subprocess
import tarfile
import time
from pathlib import Path

import numpy as np

from demcouple.coupling import exchange_format as xf

TEMPLATE_DIR = Path(__file__).resolve().parents[3] / "case_template"
NOT_FOUND_MESSAGE = ("OpenFOAM not found: install Debian's package `openfoam` (apt-get install openfoam) and set "
                     "WM_PROJECT_DIR=/usr/share/openfoam")
KNOWN_SHARE_DIRS = ("/usr/share/openfoam", "/usr/lib/openfoam", "/opt/openfoam")
LOG_TAIL_LINES = 20
SOURCE_FREQUENCY = 1e-6     # [sqrt(g~/d)] coefficient c of the explicit-source option (set in fvOptions, below)
FACE_DIRECTION = "faceDir"   # surfaceScalarField +1: face viscosity from the owner cell (template 0.orig/)
U_RELAXATION = {"duran": 0.9999, "smagorinsky": 0.999}
# The column (nx = 1): p relaxation 0 keeps p = 0, so the z momentum equation has no source and Uz decays; with
# p relaxation 1 the round-off seed of Uz (the cyclic x faces) grows 1.7x per SIMPLE iteration and ends a run in
# SIGFPE after ~200 iterations. Ux is untouched (dp/dx = 0 in a one-cell-wide periodic column). Bound checked below.
P_RELAXATION_1D = 0
UZ_BOUND_1D = 1e-6           # [u*] the column's |Uz| above this is an error (measured: <= 1e-29 with P_RELAXATION_1D)
U_RELAXATION_2D = 0.7        # x-z channel: advection and a real Uz (0.9 diverges with 0.44 d cells in a real bed, 0.9999 over a bump;
                             # over the bump example 0.8 and 0.9 oscillate at residual ~1e-4, issue 12 item 7)
# x-z channel: p by GAMG to relTol P_REL_TOL_2D in every SIMPLE iteration (the outer iteration converges p; PCG/DIC to
# 1e-12 took 57-103 iterations per SIMPLE step). Bump example, 3 calls of 6000 iterations: u 2.6e-7 u* from PCG/DIC.
# The column keeps the template's PCG/DIC (p stays 0 there).
P_SOLVER_2D = {"solvers/p/solver": "GAMG", "solvers/p/smoother": "GaussSeidel", "solvers/p/relTol": 0.01}

# The one table of the case entries demcouple edits (file, key path, why). Everything else is the template's.
EDITED_ENTRIES = (
    ("system/blockMeshDict", "lx", "streamwise length [d] (1 for the column)"),
    ("system/blockMeshDict", "lz", "column height z_top [d]"),
    ("system/blockMeshDict", "nx", "streamwise cells (1 for the column)"),
    ("system/blockMeshDict", "nz", "control volumes = velocity nodes (then the points are replaced)"),
    ("system/blockMeshDict", "grading", "1 (the z coordinates are replaced after blockMesh)"),
    ("system/controlDict", "endTime", "latest time + max_iterations, before every run"),
    ("system/controlDict", "writeInterval", "max_iterations (one write per run); x-z channel: RRE_INTERVAL"),
    ("system/controlDict", "functions/converged/conditions/c1/value", "residual: Ux residual to stop at"),
    ("constant/transportProperties", "nu", "nu (smagorinsky) or the laminar part nu_OF of the frozen closure"),
    ("constant/turbulenceProperties", "simulationType", "RAS (frozen duran closure) or LES (smagorinsky)"),
    ("system/fvSchemes", "laplacianSchemes/default", "owner-cell face viscosity (duran) or linear (LES)"),
    ("system/fvSolution", "relaxationFactors/equations/U", "SIMPLEC U relaxation of the closure"),
    ("system/fvSolution", "relaxationFactors/fields/p", "0 in the column (p stays 0, Uz has no source), 1 in 2D"),
    ("system/fvSolution", "solvers/p/solver", "P_SOLVER_2D: GAMG in the x-z channel (the column: PCG)"),
    ("system/fvSolution", "solvers/p/smoother", "P_SOLVER_2D: GAMG's smoother"),
    ("system/fvSolution", "solvers/p/relTol", "P_SOLVER_2D: relative tolerance per SIMPLE iteration (the column: 0)"),
    ("system/fvOptions", "explicitSource/acousticDampingSourceCoeffs/frequency",
     "SOURCE_FREQUENCY: the coefficient c of the explicit source c (dragURef - U), divided out of dragURef"),
)


class OpenFOAMNotFoundError(RuntimeError):
    """OpenFOAM's applications or its share folder (WM_PROJECT_DIR) are missing."""


class OpenFOAMSolverError(RuntimeError):
    """An OpenFOAM application failed, diverged or timed out; ``log_tail`` holds the last lines of its log."""

    def __init__(self, message: str, log_tail: str = "", log_path: Path | None = None):
        super().__init__(message + ("\n--- last lines of the log ---\n" + log_tail if log_tail else ""))
        self.log_tail = log_tail
        self.log_path = log_path


class OpenFOAMTimeoutError(OpenFOAMSolverError):
    """A solver call exceeded ``fluid.openfoam.timeout_s``."""


# ----------------------------------------------------------------------------------------- environment
def _share_dir_candidates():
    try:
        out = subprocess.run(["dpkg", "-L", "openfoam"], capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            if line.endswith("/etc/controlDict"):
                yield str(Path(line).parent.parent)
    except (OSError, subprocess.SubprocessError):
        pass
    for base in KNOWN_SHARE_DIRS:
        p = Path(base)
        yield str(p)
        if p.is_dir():
            yield from (str(q) for q in sorted(p.glob("openfoam*")))


def find_openfoam(env: dict | None = None) -> dict:
    """Environment for OpenFOAM's applications: ``env`` (default os.environ) with WM_PROJECT_DIR set.

    WM_PROJECT_DIR is kept when it holds ``etc/controlDict``; otherwise it is found with ``dpkg -L openfoam``
    or in the known install folders. Raises OpenFOAMNotFoundError when simpleFoam/blockMesh are not on PATH or
    no share folder exists.
    """
    env = dict(os.environ if env is None else env)
    path = env.get("PATH", "")
    for app in ("simpleFoam", "blockMesh"):
        if shutil.which(app, path=path) is None:
            raise OpenFOAMNotFoundError(NOT_FOUND_MESSAGE + f" ({app} is not on PATH)")
    current = env.get("WM_PROJECT_DIR")
    if current and (Path(current) / "etc" / "controlDict").is_file():
        return env
    for cand in _share_dir_candidates():
        if (Path(cand) / "etc" / "controlDict").is_file():
            env["WM_PROJECT_DIR"] = cand
            return env
    raise OpenFOAMNotFoundError(NOT_FOUND_MESSAGE + " (no folder with etc/controlDict found)")


# ------------------------------------------------------------------------------------------ geometry
def control_volume_faces(faces: np.ndarray) -> np.ndarray:
    """Faces (n + 1,) [d] of the OpenFOAM control volumes of the velocity nodes z_1 … z_n of ``faces``.

    Node j (1 <= j < n) owns [c_{j−1}, c_j] (c = cell centres), node 1 is extended down to the wall and node n
    owns [c_{n−1}, z_n]: so the list is (0, c_1, …, c_{n−1}, z_n).
    """
    faces = np.asarray(faces, dtype=np.float64)
    c = 0.5 * (faces[1:] + faces[:-1])
    return np.concatenate([[0.0], c[1:], [faces[-1]]])


def resample_faces(faces: np.ndarray, n_cells: int) -> np.ndarray:
    """The same grid shape with exactly ``n_cells`` cells: z as a piecewise-linear function of the index."""
    faces = np.asarray(faces, dtype=np.float64)
    n_old = faces.shape[0] - 1
    if n_cells == n_old:
        return faces.copy()
    s = np.linspace(0.0, n_old, int(n_cells) + 1)
    out = np.interp(s, np.arange(n_old + 1), faces)
    out[0], out[-1] = 0.0, faces[-1]
    return out


# ---------------------------------------------------------------------------------------------- case
class OpenFOAMCase:
    """One OpenFOAM case folder (``RUN_DIR/CFD``): edits of ``EDITED_ENTRIES``, the solver processes, the latest
    time directory, and ``timings`` [s] of what they cost ("write", "solver", "read", "edit")."""

    def __init__(self, case_dir: Path, env: dict, timeout_s: float):
        self.case_dir = Path(case_dir)
        self.env = env
        self.timeout_s = float(timeout_s)
        self.timings: dict[str, float] = {"write": 0.0, "solver": 0.0, "read": 0.0, "edit": 0.0}
        self._control = None

    def has_mesh(self) -> bool:
        return (self.case_dir / "constant" / "polyMesh" / "points").is_file()

    def parsed(self, rel: str):
        from PyFoam.RunDictionary.ParsedParameterFile import ParsedParameterFile

        return ParsedParameterFile(str(self.case_dir / rel))

    def edit(self, rel: str, assignments: dict) -> None:
        """Set the entries ``assignments`` ("a/b/c" key paths, each one of ``EDITED_ENTRIES``) of file ``rel``."""
        t0 = time.perf_counter()
        unknown = [k for k in assignments if (rel, k) not in _EDITED]
        if unknown:
            raise ValueError(f"{rel}: {unknown} not in EDITED_ENTRIES (the one table of what demcouple edits)")
        f = self.parsed(rel)
        set_entries(f, assignments)
        f.writeFile()
        self.timings["edit"] += time.perf_counter() - t0

    def create(self, template: Path, *, lx: float, z_top: float, nx: int, nz: int, edits: dict) -> None:
        """Copy ``template`` (without what a stand-alone run left there) to the case folder, ``0.orig`` to ``0``,
        set the mesh entries and ``edits`` ({file: {key: value}}), and run blockMesh."""
        if not (template / "system" / "controlDict").is_file():
            raise FileNotFoundError(f"OpenFOAM case template not found at {template}")
        if self.case_dir.exists():
            shutil.rmtree(self.case_dir)
        self.case_dir.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(template, self.case_dir, ignore=_generated)
        shutil.copytree(self.case_dir / "0.orig", self.case_dir / "0")
        (self.case_dir / "case.foam").touch()  # for ParaView / pyvista.OpenFOAMReader
        self.edit("system/blockMeshDict", {"lx": lx, "lz": z_top, "nx": nx, "nz": nz, "grading": 1})
        for rel, assignments in edits.items():
            self.edit(rel, assignments)
        self.run("blockMesh")

    def replace_points(self, cv_faces: np.ndarray, n_levels: int) -> None:
        """Move blockMesh's uniform z levels onto the control-volume faces (exact, ``repr`` digits)."""
        z_top = cv_faces[-1]
        path = self.case_dir / "constant" / "polyMesh" / "points"
        text = path.read_text()
        start = text.index("(", text.index("\n", text.index("}")) + 1)
        head, body = text[:start], text[start:]
        stop = body.rindex(")")
        pts = np.array(body[1:stop].replace("(", " ").replace(")", " ").split(), dtype=np.float64).reshape(-1, 3)
        level = np.rint(pts[:, 2] / z_top * n_levels).astype(int)
        if np.abs(level * z_top / n_levels - pts[:, 2]).max() > 1e-6 * z_top:
            raise OpenFOAMSolverError("blockMesh points are not on uniform z levels")
        pts[:, 2] = cv_faces[level]
        rows = "\n".join(f"({a!r} {b!r} {c!r})" for a, b, c in pts.tolist())
        xf.atomic_write_text(path, head + "(\n" + rows + "\n)" + body[stop + 1:])

    def run(self, app: str, deadline: float | None = None) -> Path:
        """Run OpenFOAM application ``app`` in the case (log in ``log.<app>``) before ``deadline`` (monotonic).

        The application runs in a session of its own: a SIGINT or SIGTERM to the run's process group (Ctrl-C, a
        sweep stopped with ``kill -- -PGID``) reaches this process, which stops at a checkpoint after the solve,
        instead of also killing the solver mid-solve, which failed the run (exit status -15)."""
        log = self.case_dir / f"log.{app}"
        timeout = None if deadline is None else max(deadline - time.monotonic(), 1.0)
        env = dict(self.env, PWD=str(self.case_dir))
        t0 = time.perf_counter()
        try:
            with open(log, "w") as fh:
                proc = subprocess.run([app], cwd=self.case_dir, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                      timeout=timeout, start_new_session=True)
        except subprocess.TimeoutExpired:
            raise OpenFOAMTimeoutError(f"{app} exceeded the time-out of {self.timeout_s:g} s per call "
                                       f"(fluid.openfoam.timeout_s) in {self.case_dir}", _tail(log), log) from None
        except FileNotFoundError:
            raise OpenFOAMNotFoundError(NOT_FOUND_MESSAGE + f" ({app} is not on PATH)") from None
        finally:
            if app == "simpleFoam":
                self.timings["solver"] += time.perf_counter() - t0
        text = log.read_text(errors="replace")
        if proc.returncode != 0 or "FOAM FATAL" in text or "FOAM exiting" in text:
            raise OpenFOAMSolverError(f"{app} failed (exit status {proc.returncode}) in {self.case_dir}",
                                      _tail(log), log)
        return log

    def latest(self) -> tuple[float, Path]:
        times = xf.time_directories(self.case_dir)
        if not times:
            raise OpenFOAMSolverError(f"no time directory in {self.case_dir}")
        return times[-1]

    def set_end_time(self, end_time: float, write_interval: int | None = None) -> None:
        """endTime (and writeInterval) of system/controlDict (PyFoam; the parsed file is kept and rewritten, ~5 ms)."""
        t0 = time.perf_counter()
        if self._control is None:
            self._control = self.parsed("system/controlDict")
        self._control["endTime"] = int(round(end_time))
        if write_interval is not None:
            self._control["writeInterval"] = int(write_interval)
        self._control.writeFile()
        self.timings["edit"] += time.perf_counter() - t0

    def prune(self, t_keep: float) -> None:
        """Remove the time directories older than ``t_keep``."""
        for t, p in xf.time_directories(self.case_dir):
            if t < t_keep:
                shutil.rmtree(p, ignore_errors=True)


def set_entries(parsed, assignments: dict) -> None:
    """Set entries of a PyFoam ParsedParameterFile by "a/b/c" key paths (the caller writes the file)."""
    for key, value in assignments.items():
        node = parsed
        *parents, last = key.split("/")
        for p in parents:
            node = node[p]
        node[last] = value


def _pack_directory(folder: Path) -> np.ndarray:
    """The files under ``folder`` (named from its own name down) as an uncompressed tar, a uint8 array."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        tar.add(folder, arcname=folder.name)
    return np.frombuffer(buf.getvalue(), dtype=np.uint8).copy()


def _unpack_directory(packed: np.ndarray, parent: Path) -> None:
    """Write the folders and regular files of a ``_pack_directory`` tar under ``parent`` (nothing outside it)."""
    root = Path(parent).resolve()
    with tarfile.open(fileobj=io.BytesIO(packed.tobytes()), mode="r") as tar:
        for member in tar.getmembers():
            target = (root / member.name).resolve()
            if root not in target.parents:
                raise ValueError(f"checkpointed case file {member.name!r} lies outside {root}")
            if member.isdir():
                target.mkdir(parents=True, exist_ok=True)
            elif member.isfile():
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(tar.extractfile(member).read())


def _generated(folder, names):
    """copytree filter: what a stand-alone run of the template left behind (logs, times, mesh)."""
    out = set()
    for name in names:
        try:
            float(name)
            out.add(name)
        except ValueError:
            if name.startswith("log.") or name in ("polyMesh", "postProcessing", "exchange"):
                out.add(name)
    return out


def _tail(log: Path, n: int = LOG_TAIL_LINES) -> str:
    try:
        return "\n".join(Path(log).read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


_EDITED = {(rel, key) for rel, key, _ in EDITED_ENTRIES}
