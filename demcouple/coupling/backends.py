"""Fluid backends: the ``FluidBackend`` protocol, ``FluidProfile``, and the built-in mixing-length column.

The coupling hands a backend, per fluid cell and time-averaged over a coupling interval, the particle volume
fraction φ [-], the streamwise drag force density f_x [ρp g~] and the drag coefficient density B
[ρp sqrt(g~/d)] (ARCHITECTURE.md, "Fluid backend protocol"); the backend returns the steady profile.
``BuiltinFluid`` wraps ``demcouple.fluid.mixing_length.MixingLengthColumn`` (Eqs. S1–S3); ``OpenFOAMFluid``
lives in ``demcouple.coupling.openfoam`` and is imported only when asked for.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

logger = logging.getLogger(__name__)


class FluidSolverError(RuntimeError):
    """The fluid column did not converge even with the strongest under-relaxation."""


@dataclass
class FluidProfile:
    z: np.ndarray          # (n_cells + 1,) face heights [d], z[0] = 0
    u: np.ndarray          # (n_cells + 1,) streamwise velocity at faces [sqrt(g~ d)]
    l_m: np.ndarray        # (n_cells + 1,) mixing length at faces [d]
    tau_f: np.ndarray      # (n_cells,) fluid shear stress at cell centres [rho_p g~ d]
    phi: np.ndarray        # (n_cells,) the phi it was solved with
    iterations: int        # nonlinear iterations used
    residual: float        # final relative residual


@runtime_checkable
class FluidBackend(Protocol):
    z_faces: np.ndarray    # (n_cells + 1,)

    def solve(self, phi, drag_force_density, drag_coefficient_density) -> FluidProfile: ...

    def close(self) -> None: ...

    def state_dict(self) -> dict[str, np.ndarray]: ...   # for checkpoints

    def load_state_dict(self, d) -> None: ...


def _scene_grid(scene) -> np.ndarray:
    """Face heights of the scene's fluid grid [d].

    The fine uniform layer reaches ``domain.bed_height_estimate + fluid.grid_fine_height`` (plus the bump
    height of a ``bed_profile = "bump"`` scene); the column ends at
    ``fluid.grid_top`` (or ``domain.height`` when grid_top is None or not positive).
    """
    from demcouple.fluid.grid import make_grid

    fluid = scene.fluid
    domain = scene.domain
    z_top = getattr(fluid, "grid_top", None)
    if z_top is None or z_top <= 0:
        z_top = domain.height
    bed = getattr(domain, "bed_height_estimate", 0.0) or 0.0
    opts = getattr(fluid, "openfoam", None)
    if opts is not None and getattr(opts, "bed_profile", "") == "bump":
        bed += float(opts.bump_height)  # keep the crest inside the fine layer
    z_fine_top = min(float(z_top), float(bed) + float(fluid.grid_fine_height))
    return make_grid(float(z_top), dz_fine=float(fluid.grid_dz), z_fine_top=z_fine_top,
                     stretch=float(fluid.grid_stretch))


class BuiltinFluid:
    """The built-in steady RANS column (Eqs. S1–S3) as a ``FluidBackend``; warm-starts from its last solution.

    ``BuiltinFluid(scene)`` reads ρf, ν, τ from ``scene.physics`` and the grid and closure constants from
    ``scene.fluid``; ``BuiltinFluid.from_parameters(...)`` builds one without a Scene.
    """

    def __init__(self, scene=None, *, _column=None):
        from demcouple.fluid.mixing_length import MixingLengthColumn

        if _column is None:
            if scene is None:
                raise TypeError("BuiltinFluid needs a Scene (or use BuiltinFluid.from_parameters)")
            physics, fluid = scene.physics, scene.fluid
            _column = MixingLengthColumn(
                _scene_grid(scene), rho_f=float(physics.rho_f), nu=float(physics.nu), tau=float(physics.tau),
                kappa=float(fluid.kappa), R_c=float(fluid.R_c), tolerance=float(fluid.tolerance),
                max_iterations=int(fluid.max_iterations))
        self.column = _column
        self.z_faces = _column.faces
        self.last_profile: FluidProfile | None = None

    @classmethod
    def from_parameters(cls, rho_f: float, nu: float, tau: float, faces, **column_options) -> "BuiltinFluid":
        """Backend for given ρf [ρp], ν [sqrt(g~ d³)], τ [ρp g~ d] and faces (n_cells + 1,) [d].

        column_options: kappa, R_c, tolerance, max_iterations, relaxations, phi_floor of MixingLengthColumn.
        """
        from demcouple.fluid.mixing_length import MixingLengthColumn

        return cls(_column=MixingLengthColumn(faces, rho_f=rho_f, nu=nu, tau=tau, **column_options))

    @property
    def retries(self) -> int:
        """Under-relaxed retries so far (each was logged as a warning)."""
        return self.column.retries

    def solve(self, phi, drag_force_density, drag_coefficient_density) -> FluidProfile:
        """Steady profile for per-cell φ, f_x [ρp g~], B [ρp sqrt(g~/d)], each (n_cells,).

        The drag is linearised about the previous solution (the profile the grains felt); raises
        FluidSolverError when the column cannot be converged.
        """
        profile = self.column.solve(phi, drag_force_density, drag_coefficient_density)
        self.last_profile = profile
        return profile

    def close(self) -> None:
        """Nothing to release (in-process solver)."""

    def state_dict(self) -> dict[str, np.ndarray]:
        """{"z_faces", "u"}: the grid (checked on load) and the last velocity (empty before any solve)."""
        d = self.column.state_dict()
        d["z_faces"] = self.z_faces.copy()
        return d

    def load_state_dict(self, d) -> None:
        faces = d.get("z_faces")
        if faces is not None and (np.shape(faces) != self.z_faces.shape or
                                  not np.allclose(faces, self.z_faces, rtol=1e-12, atol=0.0)):
            raise ValueError("checkpointed fluid grid differs from this backend's grid")
        self.column.load_state_dict(d)


def make_fluid_backend(scene, run_dir=None) -> FluidBackend | None:
    """The backend named by ``scene.fluid.backend``: "builtin", "none" (returns None) or "openfoam"."""
    name = str(getattr(scene.fluid, "backend", "builtin")).lower()
    if name == "builtin":
        return BuiltinFluid(scene)
    if name == "none":
        return None
    if name == "openfoam":
        from demcouple.coupling.openfoam import OpenFOAMFluid  # lazy: the only PyFoam importer

        return OpenFOAMFluid(scene, run_dir)
    raise ValueError(f"fluid.backend must be 'builtin', 'none' or 'openfoam', got {name!r}")
