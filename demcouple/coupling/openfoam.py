"""OpenFOAM (Debian's v1912) as the fluid of the column: ``OpenFOAMFluid``, a ``FluidBackend`` driven through files.

The only module that imports PyFoam. Design (docs/openfoam.md; ../shared/reference/openfoam_notes.md §9):

- ``simpleFoam`` with SIMPLEC solves the steady streamwise momentum balance once per Picard iteration,
  restarting from the latest time directory and stopping itself on the Ux residual (``runTimeControl``).
- Closure ``"duran"`` (default): the Durán mixing length (Eq. S3, R_c, κ) and the (1 − φ) factor are folded
  into a frozen eddy viscosity computed here from the current profile (kOmega with ``turbulence off`` and
  ω = 1, so nut = k). The face viscosity is taken from the owner cell (``Gauss upwind faceDir``), so every
  face viscosity is set exactly.
- Mesh: one control volume per velocity node of demcouple's grid (the dual of its cells: faces 0, the cell
  centres c_1 … c_{n−1} and z_top), so OpenFOAM's unknowns are exactly the face velocities u_1 … u_n of
  ``FluidProfile`` and, with the viscosities and drag written accordingly, OpenFOAM solves the same
  discrete equations as ``demcouple.fluid.mixing_length`` (the built-in solver).
- Drag and sources are per-cell *fields* (no per-cell fvOptions entries, no cellZones): the implicit part
  through the porosity model ``solidification`` (D(T) = T with T = ``dragCoeff``), the explicit part through
  one ``acousticDampingSource`` with a reference-velocity field ``dragURef`` (loaded by ``readFields``).
  The built-in drag is consistent (each cell gives each of its two nodes ½Δz B (ū − ū_prev)), the porosity
  term is diagonal: so the diagonal gets the lumped W_j = Σ ½Δz B, the rest (a divergence of the "drag flux"
  ¼Δz_k B_k (u_k+1 − u_k)) goes into the face viscosities (Γ_k − ¼Δz_k² B_k/ρf, which may be negative deep
  in a stiff bed; ν_OF then is too), and the explicit source is the consistent Σ ½Δz (f − B ū_prev) plus the
  top stress τ/Δz in the top control volume. OpenFOAM's matrix is then exactly the built-in one (moving bed:
  1e-12 u*; the lumped B_j (u_j − u_prev,j) of the first version was 1e-3–3e-2 u* off, docs/openfoam.md).
- Closure ``"smagorinsky"``: OpenFOAM's own LES Smagorinsky + van Driest delta (clear-water comparisons only;
  it has no (1 − φ) factor and its wall distance is taken from z = 0).

Only the entries in ``EDITED_ENTRIES`` are edited (PyFoam ``ParsedParameterFile``); per-cell fields are
written by ``exchange_format`` (a PyFoam round trip costs 20–80 ms per field, measured in docs/openfoam.md).
"""
from __future__ import annotations

import io
import logging
import os
import shutil
import subprocess
import tarfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demcouple.constants import KAPPA, MIXING_LENGTH_RC
from demcouple.coupling import exchange_format as xf
from demcouple.coupling.backends import FluidProfile

logger = logging.getLogger(__name__)

TEMPLATE_DIR = Path(__file__).resolve().parents[2] / "case_template"
NOT_FOUND_MESSAGE = ("OpenFOAM not found: install Debian's package `openfoam` (apt-get install openfoam) and set "
                     "WM_PROJECT_DIR=/usr/share/openfoam")
KNOWN_SHARE_DIRS = ("/usr/share/openfoam", "/usr/lib/openfoam", "/opt/openfoam")
LOG_TAIL_LINES = 20
NU_OF_FRACTION = 0.05       # [-] laminar nu of the frozen closure, as a fraction of nu (keeps k >= 0)
SOURCE_FREQUENCY = 1e-6     # [sqrt(g~/d)] coefficient c of the explicit-source option (template's fvOptions)
FACE_DIRECTION = "faceDir"   # surfaceScalarField +1: face viscosity from the owner cell (template 0.orig/)
PICARD_STALL_BELOW = 1e-5  # [u*] a Picard change above this is never taken for a stall at a run's accuracy
U_RELAXATION = {"duran": 0.9999, "smagorinsky": 0.999}
DEFAULT_CLOSURE_FILTER = 0  # x-z channel: closure filter width in columns (0 or >= nx: the x-mean; 1: per column)
# The column (nx = 1): p relaxation 0 keeps p = 0, so the z momentum equation has no source and Uz decays; with
# p relaxation 1 the round-off seed of Uz (the cyclic x faces) grows 1.7x per SIMPLE iteration and ends a run in
# SIGFPE after ~200 iterations. Ux is untouched (dp/dx = 0 in a one-cell-wide periodic column). Bound checked below.
P_RELAXATION_1D = 0
UZ_BOUND_1D = 1e-6           # [u*] the column's |Uz| above this is an error (measured: <= 1e-29 with P_RELAXATION_1D)
U_RELAXATION_2D = 0.7        # x-z channel: advection and a real Uz (0.9 diverges with 0.44 d cells in a real bed, 0.9999 over a bump)

# The one table of the case entries demcouple edits (file, key path, why). Everything else is the template's.
EDITED_ENTRIES = (
    ("system/blockMeshDict", "lx", "streamwise length [d] (1 for the column)"),
    ("system/blockMeshDict", "lz", "column height z_top [d]"),
    ("system/blockMeshDict", "nx", "streamwise cells (1 for the column)"),
    ("system/blockMeshDict", "nz", "control volumes = velocity nodes (then the points are replaced)"),
    ("system/blockMeshDict", "grading", "1 (the z coordinates are replaced after blockMesh)"),
    ("system/controlDict", "endTime", "latest time + max_iterations, before every run"),
    ("system/controlDict", "writeInterval", "max_iterations (one write per run)"),
    ("system/controlDict", "functions/converged/conditions/c1/value", "residual: Ux residual to stop at"),
    ("constant/transportProperties", "nu", "nu (smagorinsky) or the laminar part nu_OF of the frozen closure"),
    ("constant/turbulenceProperties", "simulationType", "RAS (frozen duran closure) or LES (smagorinsky)"),
    ("system/fvSchemes", "laplacianSchemes/default", "owner-cell face viscosity (duran) or linear (LES)"),
    ("system/fvSolution", "relaxationFactors/equations/U", "SIMPLEC U relaxation of the closure"),
    ("system/fvSolution", "relaxationFactors/fields/p", "0 in the column (p stays 0, Uz has no source), 1 in 2D"),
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


# ------------------------------------------------------------------------------------------- backend
class OpenFOAMFluid:
    """The fluid column solved by OpenFOAM (a ``FluidBackend``); the case lives in ``RUN_DIR/CFD/``.

    ``OpenFOAMFluid(scene, run_dir)`` reads ρf, ν, τ from ``scene.physics``, the grid from ``scene.fluid``
    (resampled to ``fluid.openfoam.n_cells`` cells) and the options from ``scene.fluid.openfoam``;
    ``OpenFOAMFluid.from_parameters`` builds one without a Scene. An existing ``RUN_DIR/CFD`` with a mesh is
    reused (resume); otherwise ``case_template/`` is copied there and meshed.
    """

    def __init__(self, scene, run_dir):
        from demcouple.coupling.backends import _scene_grid

        opts = scene.fluid.openfoam
        dims = int(getattr(opts, "dims", 1))
        nx, lx = (int(opts.nx), float(scene.domain.length)) if dims == 2 else (1, 1.0)
        faces = resample_faces(_scene_grid(scene), int(opts.n_cells))
        self._init(float(scene.physics.rho_f), float(scene.physics.nu), float(scene.physics.tau), faces,
                   Path(run_dir), closure=str(opts.closure), max_iterations=int(opts.max_iterations),
                   residual=float(opts.residual), timeout_s=float(opts.timeout_s),
                   keep_time_dirs=bool(opts.keep_time_dirs),
                   picard_max=int(getattr(opts, "picard_max", 30)),
                   picard_tolerance=float(getattr(opts, "picard_tolerance", 1e-7)),
                   kappa=float(scene.fluid.kappa), R_c=float(scene.fluid.R_c),
                   predictor=str(getattr(opts, "predictor", "newton")), nx=nx, lx=lx,
                   closure_filter=int(opts.closure_filter))

    @classmethod
    def from_parameters(cls, rho_f: float, nu: float, tau: float, faces, run_dir, *, closure: str = "duran",
                        max_iterations: int = 2000, residual: float = 1e-9, timeout_s: float = 120.0,
                        keep_time_dirs: bool = False, picard_max: int = 30, picard_tolerance: float = 1e-7,
                        kappa: float = KAPPA, R_c: float = MIXING_LENGTH_RC,
                        template: Path | None = None, predictor: str = "newton", nx: int = 1,
                        lx: float = 1.0, closure_filter: int = DEFAULT_CLOSURE_FILTER) -> "OpenFOAMFluid":
        """Backend for ρf [ρp], ν [sqrt(g~ d³)], τ [ρp g~ d] on ``faces`` (n + 1,) [d]; case in run_dir/CFD.

        max_iterations: SIMPLE iterations per OpenFOAM run; residual: Ux residual that ends a run;
        picard_max, picard_tolerance: Picard iterations (OpenFOAM runs) per ``solve`` and their stopping
        criterion max|Δu| < picard_tolerance u*; timeout_s [s wall clock] per ``solve``.
        predictor: "newton" (default) starts the Picard loop from the built-in Newton solution of the same
        discrete equations (the viscosity is then already consistent, and one OpenFOAM run per call checks
        it); "picard" starts from the previous profile and lets the OpenFOAM runs do all the converging.
        """
        self = cls.__new__(cls)
        self._init(float(rho_f), float(nu), float(tau), np.asarray(faces, dtype=np.float64), Path(run_dir),
                   closure=closure, max_iterations=max_iterations, residual=residual, timeout_s=timeout_s,
                   keep_time_dirs=keep_time_dirs, picard_max=picard_max, picard_tolerance=picard_tolerance,
                   kappa=kappa, R_c=R_c, template=template, predictor=predictor, nx=nx, lx=lx,
                   closure_filter=closure_filter)
        return self

    # ------------------------------------------------------------------------------------ set-up
    def _init(self, rho_f, nu, tau, faces, run_dir, *, closure, max_iterations, residual, timeout_s,
              keep_time_dirs, picard_max, picard_tolerance, kappa, R_c, template=None, predictor="newton",
              nx=1, lx=1.0, closure_filter=DEFAULT_CLOSURE_FILTER):
        if closure not in ("duran", "smagorinsky"):
            raise ValueError(f"closure must be 'duran' or 'smagorinsky', got {closure!r}")
        if predictor not in ("newton", "picard"):
            raise ValueError(f"predictor must be 'newton' or 'picard', got {predictor!r}")
        self.predictor = predictor
        self.nx, self.lx = int(nx), float(lx)
        # 0 = all columns (the x-mean): measured on a flat coupled bed, 25 columns of 4 d: Q* 0.142 against 0.094
        # with per-column closures and 0.166 for the built-in column on the same grid (docs/openfoam.md)
        self.closure_filter = self.nx if int(closure_filter) <= 0 else int(closure_filter)
        if faces.ndim != 1 or faces.shape[0] < 3 or faces[0] != 0.0 or np.any(np.diff(faces) <= 0.0):
            raise ValueError("faces must increase strictly from faces[0] = 0 and hold at least 2 cells")
        self.env = find_openfoam()
        self.z_faces = faces
        self.n_cells = faces.shape[0] - 1
        self.rho_f, self.nu, self.tau = rho_f, nu, tau
        self.u_star = float(np.sqrt(abs(tau) / rho_f)) or 1.0
        self.closure = closure
        self.max_iterations, self.residual, self.timeout_s = int(max_iterations), float(residual), float(timeout_s)
        self.keep_time_dirs = bool(keep_time_dirs)
        self.picard_max, self.picard_tolerance = int(picard_max), float(picard_tolerance)
        self.kappa, self.R_c = float(kappa), float(R_c)
        self.case_dir = Path(run_dir) / "CFD"
        self.cv_faces = control_volume_faces(faces)
        self.cv_centres = 0.5 * (self.cv_faces[1:] + self.cv_faces[:-1])
        self.cv_volumes = np.diff(self.cv_faces)
        self.nu_of = nu if closure == "smagorinsky" else NU_OF_FRACTION * nu
        self.calls = 0
        self.runs = 0
        self.timings: dict[str, float] = {"write": 0.0, "solver": 0.0, "read": 0.0, "edit": 0.0}
        self.last_u: np.ndarray | None = None      # (n + 1,) node velocities of the last solve
        self._u_case_stale = True                   # the case's U must be (re)written from last_u
        self._column = None
        self._control = None
        if (self.case_dir / "constant" / "polyMesh" / "points").is_file():
            logger.info("reusing the OpenFOAM case %s", self.case_dir)
        else:
            self._create_case(Path(template) if template else TEMPLATE_DIR)

    def _parsed(self, rel: str):
        from PyFoam.RunDictionary.ParsedParameterFile import ParsedParameterFile

        return ParsedParameterFile(str(self.case_dir / rel))

    def _edit(self, rel: str, assignments: dict) -> None:
        t0 = time.perf_counter()
        f = self._parsed(rel)
        set_entries(f, assignments)
        f.writeFile()
        self.timings["edit"] += time.perf_counter() - t0

    def _create_case(self, template: Path) -> None:
        if not (template / "system" / "controlDict").is_file():
            raise FileNotFoundError(f"OpenFOAM case template not found at {template}")
        if self.case_dir.exists():
            shutil.rmtree(self.case_dir)
        self.case_dir.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(template, self.case_dir, ignore=_generated)
        shutil.copytree(self.case_dir / "0.orig", self.case_dir / "0")
        (self.case_dir / "case.foam").touch()  # for ParaView / pyvista.OpenFOAMReader
        n = self.n_cells
        self._edit("system/blockMeshDict", {"lx": self.lx, "lz": float(self.z_faces[-1]), "nx": self.nx, "nz": n,
                                            "grading": 1})
        duran = self.closure == "duran"
        self._edit("constant/transportProperties", {"nu": self.nu_of})
        self._edit("constant/turbulenceProperties", {"simulationType": "RAS" if duran else "LES"})
        self._edit("system/fvSchemes", {"laplacianSchemes/default":
                                        "Gauss upwind faceDir corrected" if duran else "Gauss linear corrected"})
        self._edit("system/fvSolution", {"relaxationFactors/equations/U":
                                         U_RELAXATION[self.closure] if self.nx == 1 else U_RELAXATION_2D,
                                         "relaxationFactors/fields/p": P_RELAXATION_1D if self.nx == 1 else 1})
        self._edit("system/controlDict", {"writeInterval": self.max_iterations,
                                          "functions/converged/conditions/c1/value": self.residual})
        self._run("blockMesh")
        self._replace_points()
        wall = "{ type calculated; value uniform 0; }" if duran else \
            "{ type nutLowReWallFunction; value uniform 0; }"
        xf.write_field(self.case_dir / "0", xf.FIELD_VISCOSITY, np.zeros(n * self.nx),
                       {"bottom": wall, "top": "{ type zeroGradient; }"})
        for name in (xf.FIELD_DRAG_COEFFICIENT, xf.FIELD_DRAG_SOURCE):  # written per call
            (self.case_dir / "0" / name).unlink(missing_ok=True)

    def _replace_points(self) -> None:
        """Move blockMesh's uniform z levels onto the control-volume faces (exact, ``repr`` digits)."""
        path = self.case_dir / "constant" / "polyMesh" / "points"
        text = path.read_text()
        start = text.index("(", text.index("\n", text.index("}")) + 1)
        head, body = text[:start], text[start:]
        stop = body.rindex(")")
        pts = np.array(body[1:stop].replace("(", " ").replace(")", " ").split(), dtype=np.float64).reshape(-1, 3)
        level = np.rint(pts[:, 2] / self.z_faces[-1] * self.n_cells).astype(int)
        if np.abs(level * self.z_faces[-1] / self.n_cells - pts[:, 2]).max() > 1e-6 * self.z_faces[-1]:
            raise OpenFOAMSolverError("blockMesh points are not on uniform z levels")
        pts[:, 2] = self.cv_faces[level]
        rows = "\n".join(f"({a!r} {b!r} {c!r})" for a, b, c in pts.tolist())
        xf.atomic_write_text(path, head + "(\n" + rows + "\n)" + body[stop + 1:])

    # -------------------------------------------------------------------------------- running
    def _run(self, app: str, deadline: float | None = None) -> Path:
        log = self.case_dir / f"log.{app}"
        timeout = None if deadline is None else max(deadline - time.monotonic(), 1.0)
        env = dict(self.env, PWD=str(self.case_dir))
        t0 = time.perf_counter()
        try:
            with open(log, "w") as fh:
                proc = subprocess.run([app], cwd=self.case_dir, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                      timeout=timeout)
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

    def _latest(self) -> tuple[float, Path]:
        times = xf.time_directories(self.case_dir)
        if not times:
            raise OpenFOAMSolverError(f"no time directory in {self.case_dir}")
        return times[-1]

    # -------------------------------------------------------------------------------- physics
    def _lumped(self, f, B, u_prev=None):
        """Per node j = 1..n: the diagonal W_j = Σ ½Δz B and the explicit force F_j of the cells beside it.

        The built-in solver's drag on node j is consistent, not lumped: each cell k gives each of its two
        nodes ½Δz_k [f_k + B_k (ū_k − ū_k^prev)], ū_k = (u_k + u_k+1)/2. Written as
        W_j u_j + (d_j − d_j−1) with the "drag flux" d_k = ¼Δz_k B_k (u_k+1 − u_k), the difference to the
        lumped form is a divergence, which ``_column_viscosity`` folds into the face viscosity of cell k
        (Γ_k − ¼Δz_k² B_k/ρf). With ``u_prev`` the explicit part is the consistent Σ ½Δz (f − B ū^prev), i.e.
        (W, F − C(u_prev)) with C(u)_j = Σ ¼Δz_k B_k (u_k + u_k+1) over the cells k beside node j, and OpenFOAM's
        source is −(F − C(u_prev))/(ρf V). Without it: (W, F), the lumped form (closure "smagorinsky", whose
        viscosity is OpenFOAM's own and cannot carry the face flux; source (W u_prev − F)/(ρf V)).
        """
        h = np.diff(self.z_faces)
        W = 0.5 * h * B
        F = 0.5 * h * f
        if u_prev is not None:
            F = F - 0.25 * h * B * (u_prev[1:] + u_prev[:-1])
        W_n = W.copy()
        F_n = F.copy()
        W_n[:-1] += W[1:]
        F_n[:-1] += F[1:]
        return W_n, F_n

    def _column_viscosity(self, u, one_minus_phi, f, B, u_prev):
        """Kinematic face viscosities of one column folded into cell values (n,), and the wall value."""
        from demcouple.fluid.mixing_length import (integrate_mixing_length, stress_from_balance,
                                                   velocity_gradient)

        faces = self.z_faces
        n = self.n_cells
        l_m = np.empty(n + 1)
        integrate_mixing_length(faces, u, self.nu, self.kappa, self.R_c, l_m)
        tau_c = np.empty(n)
        stress_from_balance(faces, f, B, u, u_prev, self.tau, tau_c)
        lc = 0.5 * (l_m[1:] + l_m[:-1])
        m = self.rho_f * one_minus_phi
        g = np.array([velocity_gradient(t, a, b) for t, a, b in zip(tau_c, m * lc * lc, m * self.nu)])
        dz = np.diff(faces)
        gamma = one_minus_phi * (self.nu + lc * lc * np.abs(g))     # Γ_k of demcouple cell k (kinematic)
        gamma -= 0.25 * dz * dz * B / self.rho_f                    # the consistent drag's face flux (_lumped)
        dc = np.diff(self.cv_centres)                               # OpenFOAM centre distances, faces 1..n-1
        cell = np.empty(n)
        cell[:-1] = gamma[1:] * dc / dz[1:]                         # owner of OF face J is cell J - 1
        cell[-1] = cell[-2]
        wall = gamma[0] * self.cv_centres[0] / dz[0]
        return cell, float(wall)

    def _frozen_viscosity(self, u, one_minus_phi, f, B, u_prev):
        """Cell values k = nut_OF (n,) and the wall value for the frozen closure, from the nodes u (n + 1,)."""
        cell, wall = self._column_viscosity(u, one_minus_phi, f, B, u_prev)
        low = min(cell.min(), wall)
        self._keep_k_positive(low)
        return cell - self.nu_of, float(wall - self.nu_of)

    def _keep_k_positive(self, low: float) -> None:
        """Lower the laminar ν_OF below the smallest face viscosity ``low`` (kOmega bounds k = nut at kMin > 0).

        ``low`` is negative where the consistent drag's face flux exceeds the viscous one (B Δz² > 4 ρf Γ,
        deep in a stiff bed): ν_OF is then negative too, and OpenFOAM's matrix is still the built-in one
        (diagonally dominant through the drag W on its diagonal).
        """
        if low < 1.5 * self.nu_of:
            self.nu_of = float(0.5 * low if low > 0.0 else 1.5 * low - 1e-6 * self.nu)
            self._edit("constant/transportProperties", {"nu": self.nu_of})

    def solve(self, phi, drag_force_density, drag_coefficient_density) -> FluidProfile:
        """Steady profile for per-cell φ [-], f_x [ρp g~] and B [ρp sqrt(g~/d)], each (n_cells,).

        Runs simpleFoam once per Picard iteration (restarting from the latest time) until the node velocities
        change by less than picard_tolerance u*. Raises OpenFOAMSolverError (or OpenFOAMTimeoutError) with the
        last lines of the log; the backend's own state (``last_u``) is then unchanged.
        """
        from demcouple.fluid.mixing_length import (PHI_FLOOR, MixingLengthColumn, integrate_mixing_length,
                                                   stress_from_balance)

        if self.nx != 1:
            raise ValueError("this backend is an x-z channel (nx > 1): use solve_2d")
        n = self.n_cells
        phi = _cell(phi, n, "phi")
        f = _cell(drag_force_density, n, "drag_force_density")
        B = _cell(drag_coefficient_density, n, "drag_coefficient_density")
        if np.any(B < 0.0):
            raise ValueError("drag_coefficient_density must be >= 0")
        deadline = time.monotonic() + self.timeout_s
        one_minus_phi = np.maximum(1.0 - phi, PHI_FLOOR)
        u_prev = self.last_u.copy() if self.last_u is not None else np.zeros(n + 1)
        if self.last_u is not None:
            u = self.last_u.copy()
        else:
            if self._column is None:
                self._column = MixingLengthColumn(self.z_faces, self.rho_f, self.nu, self.tau, self.kappa,
                                                  self.R_c)
            u = self._column.cold_start(phi, f) if self.closure == "duran" else np.zeros(n + 1)
        if self.closure == "duran" and self.predictor == "newton":
            u = self._predict(phi, f, B, u_prev, u)
            self._u_case_stale = True   # OpenFOAM starts from the prediction, not from its last U
        V = self.cv_volumes
        if self.closure == "duran":
            W, F = self._lumped(f, B, u_prev)
            S = -F / (self.rho_f * V)
        else:   # OpenFOAM's own viscosity: no face flux for the consistent drag, so the lumped form
            W, F = self._lumped(f, B)
            S = (W * u_prev[1:] - F) / (self.rho_f * V)
        S[-1] += self.tau / (self.rho_f * V[-1])
        drag = W / (self.rho_f * V)
        change = last_change = np.inf
        changes = []
        picard = 0
        iterations = 0
        for picard in range(1, self.picard_max + 1):
            t0 = time.perf_counter()
            t_latest, tdir = self._latest()
            u_cells = u[1:] if self.closure == "duran" else self._case_u(tdir)
            if self._u_case_stale:
                self._write_u(tdir, u[1:] if self.closure == "duran" or self.last_u is not None
                              else np.zeros(n))
                u_cells = self._case_u(tdir)
            if not (tdir / FACE_DIRECTION).exists():  # readFields loads it from the start time
                shutil.copy2(self.case_dir / "0.orig" / FACE_DIRECTION, tdir / FACE_DIRECTION)
            side = {"bottom": "{ type zeroGradient; }", "top": "{ type zeroGradient; }"}
            xf.write_field(tdir, xf.FIELD_DRAG_COEFFICIENT, drag, side)
            src = np.zeros((n, 3))
            src[:, 0] = S / SOURCE_FREQUENCY + u_cells
            xf.write_field(tdir, xf.FIELD_DRAG_SOURCE, src, side)
            xf.write_field(tdir, xf.FIELD_PHI, self._node_phi(phi), side)
            if self.closure == "duran":
                k_cells, k_wall = self._frozen_viscosity(u, one_minus_phi, f, B, u_prev)
                xf.write_field(tdir, xf.FIELD_FROZEN_VISCOSITY, k_cells,
                               {"bottom": f"{{ type fixedValue; value uniform {k_wall!r}; }}",
                                "top": "{ type zeroGradient; }"})
            self.timings["write"] += time.perf_counter() - t0
            self._set_end_time(t_latest + self.max_iterations)
            xf.write_step_marker(self.case_dir, self.calls, tdir.name, "inputs", picard=picard)
            log = self._run("simpleFoam", deadline)
            self.runs += 1
            t0 = time.perf_counter()
            t_new, new_dir = self._latest()
            if t_new <= t_latest:
                raise OpenFOAMSolverError("simpleFoam wrote no new time directory", _tail(log), log)
            try:
                U_of = xf.read_internal_field(new_dir / xf.FIELD_VELOCITY, n)
            except ValueError as exc:
                raise OpenFOAMSolverError(f"simpleFoam diverged: {exc}", _tail(log), log) from None
            uz = float(np.abs(U_of[:, 2]).max()) / self.u_star
            if not uz <= UZ_BOUND_1D:
                raise OpenFOAMSolverError(
                    f"simpleFoam: the column's vertical velocity grew to {uz:.2e} u* (bound {UZ_BOUND_1D:g}) in "
                    f"{self.case_dir}; the case's p relaxation must be {P_RELAXATION_1D} (system/fvSolution, "
                    f"relaxationFactors/fields/p): delete the CFD folder to rebuild it from case_template",
                    _tail(log), log)
            u_of = U_of[:, 0]
            self.timings["read"] += time.perf_counter() - t0
            iterations += int(round(t_new - t_latest))
            if not self.keep_time_dirs:
                for t, p in xf.time_directories(self.case_dir):
                    if t < t_new:
                        shutil.rmtree(p, ignore_errors=True)
            self._u_case_stale = False
            u_new = np.concatenate([[0.0], u_of]) if self.closure == "duran" else self._nodes_from_cells(u_of)
            change = float(np.abs(u_new - u).max()) / self.u_star
            changes.append(change)
            u = u_new
            xf.write_step_marker(self.case_dir, self.calls, new_dir.name, "solved", picard=picard,
                                 change=change)
            if change < self.picard_tolerance:
                break
            # stalled at the accuracy of one OpenFOAM run (not merely a slow linear rate far from it)
            if picard >= 3 and change > 0.5 * last_change and change < PICARD_STALL_BELOW:
                logger.debug("OpenFOAM column: Picard stalled at %.2e u* after %d runs", change, picard)
                break
            last_change = change
            if time.monotonic() > deadline:
                raise OpenFOAMTimeoutError(f"OpenFOAM column not converged within timeout_s = {self.timeout_s:g} s"
                                           f" (Picard change {change:.2e} u*)", _tail(log), log)
        else:
            logger.warning("OpenFOAM column: %d Picard iterations, last change %.2e u* > %.1e", picard, change,
                           self.picard_tolerance)
        _, tdir = self._latest()
        xf.write_field(tdir, xf.FIELD_PHI, self._node_phi(phi),
                       {"bottom": "{ type zeroGradient; }", "top": "{ type zeroGradient; }"})
        l_m = np.empty(n + 1)
        integrate_mixing_length(self.z_faces, u, self.nu, self.kappa, self.R_c, l_m)
        tau_f = np.empty(n)
        stress_from_balance(self.z_faces, f, B, u, u_prev, self.tau, tau_f)
        self.last_u = u.copy()
        self.calls += 1
        self.last_picard = picard
        self.last_changes = changes
        return FluidProfile(z=self.z_faces.copy(), u=u, l_m=l_m, tau_f=tau_f, phi=phi.copy(),
                            iterations=iterations, residual=change)

    # ------------------------------------------------------------------------------ x-z channel
    def solve_2d(self, phi_xz, f_xz, B_xz) -> "ChannelProfile":
        """Steady x–z flow for per-cell φ, f_x [ρp g~], B [ρp sqrt(g~/d)], each (nx, n_cells) (column i, cell k).

        Closure (docs/openfoam.md, "2D"): each column's frozen eddy viscosity is that of its local-equilibrium
        Durán column (the built-in Newton solution with the column's own φ, f, B and previous velocity);
        OpenFOAM then solves the 2D momentum and continuity equations (advection, pressure, x-diffusion) with
        these viscosities and the per-cell drag fields in one run per call, started (predictor "newton") from
        the new equilibrium columns plus the last call's 2D departure from its own, u_eq + (u_prev − u_eq,prev).
        A uniform bed reproduces the 1D result (8e-14 u*, 1 SIMPLE iteration). f must follow each column's own
        u_prev (as grains' drag does): an f that does not feeds x round-off back through B u_prev (docs/openfoam.md).
        Returns a ChannelProfile with node velocities u, w (nx, n + 1).
        """
        from demcouple.fluid.mixing_length import PHI_FLOOR, integrate_mixing_length

        nx, n = self.nx, self.n_cells
        phi = _xz(phi_xz, nx, n, "phi_xz")
        f = _xz(f_xz, nx, n, "f_xz")
        B = _xz(B_xz, nx, n, "B_xz")
        if np.any(B < 0.0):
            raise ValueError("B_xz must be >= 0")
        deadline = time.monotonic() + self.timeout_s
        first = self.last_u is None
        u_prev = np.zeros((nx, n + 1)) if first else self.last_u.copy()
        t0 = time.perf_counter()
        u_eq = np.empty((nx, n + 1))
        cells = np.empty((nx, n))
        walls = np.empty(nx)
        # The closure columns see x-filtered inputs (``closure_filter`` columns, periodic box): grain-scale bed
        # noise between narrow columns is sub-grid roughness, not resolved topography (docs/openfoam.md, "2D").
        width = self.closure_filter
        phi_c, f_c, B_c, up_c = (_x_filter(a, width) for a in (phi, f, B, u_prev))
        omp_c = np.maximum(1.0 - phi_c, PHI_FLOOR)
        for i in range(nx):
            col = self._predictor_column()
            start = col.cold_start(phi_c[i], f_c[i]) if first else up_c[i]
            u_eq[i] = self._predict(phi_c[i], f_c[i], B_c[i], up_c[i], start)
            cells[i], walls[i] = self._column_viscosity(u_eq[i], omp_c[i], f_c[i], B_c[i], up_c[i])
        low = min(cells.min(), walls.min())
        self._keep_k_positive(low)
        k_cells, k_walls = cells - self.nu_of, walls - self.nu_of
        W = np.empty((nx, n))
        F = np.empty((nx, n))
        for i in range(nx):
            W[i], F[i] = self._lumped(f[i], B[i], u_prev[i])
        V = self.cv_volumes[None, :]
        S = -F / (self.rho_f * V)
        S[:, -1] += self.tau / (self.rho_f * V[0, -1])
        t_latest, tdir = self._latest()
        # Start: the new local-equilibrium columns plus the last call's 2D departure from its own (exact for a
        # uniform bed; after a change of the bed the relaxed SIMPLE iteration only has to move the 2D part)
        last_eq = getattr(self, "_last_u_eq", None)
        if first:
            u_start = u_eq
        elif self.predictor == "newton" and last_eq is not None and last_eq.shape == u_eq.shape:
            u_start = u_eq + (u_prev - last_eq)
        else:
            u_start = u_prev
        if self._u_case_stale or self.predictor == "newton":
            vals = np.zeros((n * nx, 3))
            vals[:, 0] = _of_order(u_start[:, 1:])
            if not self._u_case_stale:   # keep the case's w
                vals[:, 2] = xf.read_internal_field(tdir / xf.FIELD_VELOCITY, n * nx)[:, 2]
            xf.write_field(tdir, xf.FIELD_VELOCITY, vals,
                           {"bottom": "{ type noSlip; }", "top": "{ type zeroGradient; }"})
        u_case = xf.read_internal_field(tdir / xf.FIELD_VELOCITY, n * nx)[:, 0]
        if not (tdir / FACE_DIRECTION).exists():
            shutil.copy2(self.case_dir / "0.orig" / FACE_DIRECTION, tdir / FACE_DIRECTION)
        side = {"bottom": "{ type zeroGradient; }", "top": "{ type zeroGradient; }"}
        xf.write_field(tdir, xf.FIELD_DRAG_COEFFICIENT, _of_order(W / (self.rho_f * V)), side)
        src = np.zeros((n * nx, 3))
        src[:, 0] = _of_order(S) / SOURCE_FREQUENCY + u_case
        xf.write_field(tdir, xf.FIELD_DRAG_SOURCE, src, side)
        xf.write_field(tdir, xf.FIELD_PHI, _of_order(np.array([self._node_phi(p) for p in phi])), side)
        wall_list = f"nonuniform List<scalar> {nx}(" + " ".join(map(repr, k_walls.tolist())) + ")"
        xf.write_field(tdir, xf.FIELD_FROZEN_VISCOSITY, _of_order(k_cells),
                       {"bottom": f"{{ type fixedValue; value {wall_list}; }}", "top": "{ type zeroGradient; }"})
        self.timings["write"] += time.perf_counter() - t0
        self._set_end_time(t_latest + self.max_iterations)
        xf.write_step_marker(self.case_dir, self.calls, tdir.name, "inputs", picard=1)
        log = self._run("simpleFoam", deadline)
        self.runs += 1
        t_new, new_dir = self._latest()
        if t_new <= t_latest:
            raise OpenFOAMSolverError("simpleFoam wrote no new time directory", _tail(log), log)
        try:
            U = xf.read_internal_field(new_dir / xf.FIELD_VELOCITY, n * nx)
        except ValueError as exc:
            raise OpenFOAMSolverError(f"simpleFoam diverged: {exc}", _tail(log), log) from None
        iterations = int(round(t_new - t_latest))
        if iterations >= self.max_iterations:
            logger.warning("OpenFOAM channel: %d SIMPLE iterations without reaching the residual %.1e",
                           iterations, self.residual)
        if not self.keep_time_dirs:
            for t, p in xf.time_directories(self.case_dir):
                if t < t_new:
                    shutil.rmtree(p, ignore_errors=True)
        self._u_case_stale = False
        u = np.zeros((nx, n + 1))
        w = np.zeros((nx, n + 1))
        u[:, 1:] = _from_of_order(U[:, 0], nx, n)
        w[:, 1:] = _from_of_order(U[:, 2], nx, n)
        change = float(np.abs(u - (u_prev if not first else u_eq)).max()) / self.u_star
        xf.write_step_marker(self.case_dir, self.calls, new_dir.name, "solved", picard=1, change=change)
        l_m = np.empty((nx, n + 1))
        for i in range(nx):
            integrate_mixing_length(self.z_faces, u[i], self.nu, self.kappa, self.R_c, l_m[i])
        self.last_u = u.copy()
        self._last_u_eq = u_eq.copy()
        self.calls += 1
        self.last_picard = 1
        return ChannelProfile(x=(np.arange(nx) + 0.5) * self.lx / nx, z=self.z_faces.copy(), u=u, w=w,
                              u_equilibrium=u_eq, l_m=l_m, phi=phi.copy(), iterations=iterations,
                              change=change)

    def _predictor_column(self):
        from demcouple.fluid.mixing_length import MixingLengthColumn

        if getattr(self, "_newton", None) is None:
            self._newton = MixingLengthColumn(self.z_faces, self.rho_f, self.nu, self.tau, self.kappa, self.R_c,
                                              tolerance=1e-12, max_iterations=400)
        return self._newton

    def _predict(self, phi, f, B, u_prev, u_start):
        """Built-in Newton solution of the same discrete column (the Picard loop's starting point)."""
        from demcouple.coupling.backends import FluidSolverError

        t0 = time.perf_counter()
        try:
            u = self._predictor_column().solve(phi, f, B, u_prev=u_prev, initial=u_start).u
        except FluidSolverError as exc:   # OpenFOAM's Picard loop then starts from u_start
            logger.warning("OpenFOAM column: Newton predictor failed (%s); Picard from the last profile", exc)
            u = u_start
        self.timings["predict"] = self.timings.get("predict", 0.0) + time.perf_counter() - t0
        return u

    def _node_phi(self, phi):
        """φ of each control volume (node): the volume-weighted mean of the cell halves it covers."""
        h = np.diff(self.z_faces)
        vol = 0.5 * h * phi
        out = vol.copy()
        out[:-1] += vol[1:]
        out[0] += 0.5 * h[0] * phi[0]   # node 1's volume reaches down to the wall
        return out / self.cv_volumes

    def _nodes_from_cells(self, u_cells):
        """LES: node velocities by linear interpolation of the control-volume centre values (u = 0 at z = 0)."""
        z = np.concatenate([[0.0], self.cv_centres])
        uu = np.concatenate([[0.0], u_cells])
        out = np.interp(self.z_faces, z, uu)
        slope = (uu[-1] - uu[-2]) / (z[-1] - z[-2])
        out[-1] = uu[-1] + slope * (self.z_faces[-1] - z[-1])
        return out

    def _case_u(self, tdir):
        p = tdir / xf.FIELD_VELOCITY
        return xf.read_internal_field(p, self.n_cells)[:, 0]

    def _write_u(self, tdir, u_cells):
        vals = np.zeros((self.n_cells, 3))
        vals[:, 0] = u_cells
        xf.write_field(tdir, xf.FIELD_VELOCITY, vals, {"bottom": "{ type noSlip; }", "top": "{ type zeroGradient; }"})

    def _set_end_time(self, end_time: float) -> None:
        """endTime of system/controlDict (PyFoam; the parsed file is kept and rewritten, ~5 ms)."""
        t0 = time.perf_counter()
        if self._control is None:
            self._control = self._parsed("system/controlDict")
        self._control["endTime"] = int(round(end_time))
        self._control.writeFile()
        self.timings["edit"] += time.perf_counter() - t0

    # ------------------------------------------------------------------------- protocol rest
    def close(self) -> None:
        """Nothing runs between calls; the case stays in RUN_DIR/CFD for inspection and resume."""

    def state_dict(self) -> dict[str, np.ndarray]:
        """Everything the next call depends on, for a bit-identical resume.

        "z_faces" (the grid, checked on load) and "u" (the last node velocities, empty before any solve); after
        a solve also "case_time" and "case_files" (the case's latest time directory as an uncompressed tar,
        uint8: U with w, p, the face flux phi and what simpleFoam restarts from), "nu_of" (the laminar ν_OF,
        lowered in stiff beds), "calls", and for the x–z channel "u_equilibrium" (the last local-equilibrium
        columns, the start of the next call).
        """
        d = {"z_faces": self.z_faces.copy(),
             "u": np.empty(0) if self.last_u is None else self.last_u.copy()}
        if self.last_u is not None:
            t, tdir = self._latest()
            d.update(case_time=np.array(t), case_files=_pack_directory(tdir), nu_of=np.array(self.nu_of),
                     calls=np.array(self.calls))
            if getattr(self, "_last_u_eq", None) is not None:
                d["u_equilibrium"] = self._last_u_eq.copy()
        return d

    def load_state_dict(self, d) -> None:
        faces = d.get("z_faces")
        if faces is not None and (np.shape(faces) != self.z_faces.shape or
                                  not np.allclose(faces, self.z_faces, rtol=1e-12, atol=0.0)):
            raise ValueError("checkpointed fluid grid differs from this backend's grid")
        u = np.asarray(d["u"], dtype=np.float64)
        self.last_u = None if u.size == 0 else u.copy()
        self._last_u_eq = np.array(d["u_equilibrium"], dtype=np.float64) if "u_equilibrium" in d else None
        if self.last_u is None or "case_files" not in d:
            # no case in the state (none solved yet, or an old checkpoint): restart OpenFOAM from the
            # checkpointed profile, not the case's latest U (the resume is then not bit-identical in 2D)
            self._u_case_stale = True
            return
        # the case as it was at the checkpoint: time directories written after it (the run went on and was
        # stopped) are dropped, the checkpoint's one is put back byte for byte
        t_ckpt = float(d["case_time"])
        for t, path in xf.time_directories(self.case_dir):
            if t >= t_ckpt:
                shutil.rmtree(path)
        _unpack_directory(np.asarray(d["case_files"], dtype=np.uint8), self.case_dir)
        self.calls = int(d["calls"])
        nu_of = float(d["nu_of"])
        if nu_of != self.nu_of or self._parsed("constant/transportProperties")["nu"] != nu_of:
            self.nu_of = nu_of
            self._edit("constant/transportProperties", {"nu": self.nu_of})
        self._u_case_stale = False


@dataclass
class ChannelProfile:
    """Steady x–z flow of ``OpenFOAMFluid.solve_2d``: columns i at x[i] (cell centres), nodes z_j."""
    x: np.ndarray              # (nx,) column centres [d]
    z: np.ndarray              # (n + 1,) node heights [d] (demcouple's faces)
    u: np.ndarray              # (nx, n + 1) streamwise velocity at the nodes [sqrt(g~ d)], u[:, 0] = 0
    w: np.ndarray              # (nx, n + 1) vertical velocity at the nodes [sqrt(g~ d)]
    u_equilibrium: np.ndarray  # (nx, n + 1) the local-equilibrium column profiles (closure's predictor)
    l_m: np.ndarray            # (nx, n + 1) Durán mixing length of each column of u [d]
    phi: np.ndarray            # (nx, n) the φ it was solved with
    iterations: int            # SIMPLE iterations of the run
    change: float              # max|u − u_prev| / u* of this call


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


def _x_filter(a, width):
    """Periodic moving average of a (nx, m) over ``width`` columns along x (even widths are rounded up to the
    next odd one; width >= nx: the x-mean)."""
    nx = a.shape[0]
    half = int(width) // 2
    if half == 0:
        return a
    if 2 * half + 1 >= nx:
        return np.repeat(a.mean(0)[None], nx, 0)
    return sum(np.roll(a, s, axis=0) for s in range(-half, half + 1)) / (2 * half + 1)


def _of_order(a):
    """(nx, n) column-major demcouple array → OpenFOAM cell order (blockMesh: x fastest, then z)."""
    return np.ascontiguousarray(np.asarray(a).T).reshape(-1)


def _from_of_order(v, nx, n):
    return np.asarray(v).reshape(n, nx).T.copy()


def _xz(values, nx, n, name):
    a = np.asarray(values, dtype=np.float64)
    if a.shape == ():
        a = np.full((nx, n), float(a))
    if a.shape != (nx, n):
        raise ValueError(f"{name} must have shape ({nx}, {n}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains non-finite values")
    return a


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


def _cell(values, n, name):
    a = np.asarray(values, dtype=np.float64)
    if a.shape == ():
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains non-finite values")
    return a


def _tail(log: Path, n: int = LOG_TAIL_LINES) -> str:
    try:
        return "\n".join(Path(log).read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""
