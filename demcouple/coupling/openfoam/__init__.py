"""OpenFOAM (Debian's v1912) as the fluid: ``OpenFOAMFluid``, a ``FluidBackend`` driven through files.

This module is the facade (import from here); the package's rooms: ``case`` (the install, the case cloned from
``case_template/``, ``EDITED_ENTRIES``, the processes; the only PyFoam importer), ``column`` (``solve``, nx = 1),
``channel`` (``solve_2d``, the x–z channel), ``backend`` (``OpenFOAMFluid``: set-up, the shared physics, the one
write → run → read → prune cycle of a simpleFoam run, the checkpoint state).
Design (docs/openfoam.md; ../shared/reference/openfoam_notes.md §9):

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
from demcouple.coupling.openfoam.backend import NU_OF_FRACTION, OpenFOAMFluid
from demcouple.coupling.openfoam.case import (EDITED_ENTRIES, FACE_DIRECTION, KNOWN_SHARE_DIRS, LOG_TAIL_LINES,
                                              NOT_FOUND_MESSAGE, P_RELAXATION_1D, SOURCE_FREQUENCY, TEMPLATE_DIR,
                                              U_RELAXATION, U_RELAXATION_2D, OpenFOAMCase, OpenFOAMNotFoundError,
                                              OpenFOAMSolverError, OpenFOAMTimeoutError, control_volume_faces,
                                              find_openfoam, resample_faces, set_entries)
from demcouple.coupling.openfoam.channel import DEFAULT_CLOSURE_FILTER, _x_filter
from demcouple.coupling.openfoam.column import PICARD_STALL_BELOW, UZ_BOUND_1D
from demcouple.fluid.profile import ChannelProfile

__all__ = ["DEFAULT_CLOSURE_FILTER", "EDITED_ENTRIES", "FACE_DIRECTION", "KNOWN_SHARE_DIRS", "LOG_TAIL_LINES",
           "NOT_FOUND_MESSAGE", "NU_OF_FRACTION", "PICARD_STALL_BELOW", "P_RELAXATION_1D", "SOURCE_FREQUENCY",
           "TEMPLATE_DIR", "UZ_BOUND_1D", "U_RELAXATION", "U_RELAXATION_2D", "ChannelProfile", "OpenFOAMCase",
           "OpenFOAMFluid", "OpenFOAMNotFoundError", "OpenFOAMSolverError", "OpenFOAMTimeoutError",
           "_x_filter", "control_volume_faces", "find_openfoam", "resample_faces", "set_entries"]
