"""What a fluid solve returns: ``FluidProfile`` (a column), ``ChannelProfile`` (an x–z channel), their error, the
x-mean of a channel, and τ_f(z) from the steady momentum balance.

Below every fluid solver (``fluid/mixing_length.py``, ``coupling/backends.py``, ``coupling/openfoam/``) and
imports only NumPy, so none of them imports another to name its result. Postprocessing reads run folders and
uses ``shear_stress_from_momentum_balance`` for τ_f of time-averaged force profiles.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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


@dataclass
class ChannelProfile:
    """Steady x–z flow of a backend's ``solve_2d``: columns i at x[i] (cell centres), nodes z_j."""
    x: np.ndarray              # (nx,) column centres [d]
    z: np.ndarray              # (n + 1,) node heights [d] (demcouple's faces)
    u: np.ndarray              # (nx, n + 1) streamwise velocity at the nodes [sqrt(g~ d)], u[:, 0] = 0
    w: np.ndarray              # (nx, n + 1) vertical velocity at the nodes [sqrt(g~ d)]
    u_equilibrium: np.ndarray  # (nx, n + 1) the local-equilibrium column profiles (closure's predictor)
    l_m: np.ndarray            # (nx, n + 1) Durán mixing length of each column of u [d]
    phi: np.ndarray            # (nx, n) the φ it was solved with
    iterations: int            # SIMPLE iterations of the run
    change: float              # max|u − u_prev| / u* of this call


def shear_stress_from_momentum_balance(z_faces, force_density, tau: float) -> np.ndarray:
    """τ_f at the cell centres [ρp g~ d] from the steady momentum balance: τ_f(z) = τ − ∫_z^top f dz.

    z_faces (n + 1,) [d]; force_density (..., n) [ρp g~] per cell (rows of a time series allowed), taken constant
    within a cell, so the integral from a cell's centre is the force of the cells above plus half its own;
    τ [ρp g~ d] is the stress at the top. Returns (..., n). This is the balance of the mean flow (no B term, no
    dispersive stress); the solvers' own node balance with the implicit drag is
    ``fluid.mixing_length.stress_from_balance``.
    """
    drag = np.asarray(force_density) * np.diff(z_faces)
    above = np.concatenate([np.cumsum(drag[..., ::-1], axis=-1)[..., ::-1][..., 1:],
                            np.zeros(drag.shape[:-1] + (1,))], axis=-1)  # force above each cell's top
    return tau - above - 0.5 * drag


def channel_mean_profile(channel: ChannelProfile, drag_force_density, tau: float) -> FluidProfile:
    """The x-average of an x–z ``ChannelProfile`` as a ``FluidProfile`` (for z_bed, run.h5 and VTK).

    u, l_m and φ are column means; τ_f(z) = τ − ∫_z^top f dz from the x-averaged steady momentum balance
    (drag_force_density (nx, n_cells) [ρp g~]; the dispersive stress of the mean flow is left out).
    """
    faces = channel.z
    tau_f = shear_stress_from_momentum_balance(faces, np.asarray(drag_force_density).mean(axis=0), tau)
    return FluidProfile(z=faces.copy(), u=channel.u.mean(axis=0), l_m=channel.l_m.mean(axis=0), tau_f=tau_f,
                        phi=channel.phi.mean(axis=0), iterations=int(channel.iterations),
                        residual=float(channel.change))
