"""Nonuniform vertical grid of the fluid column (faces z_0 = 0 < z_1 < ... < z_n = z_top) [d].

The bed and the transport layer need a fine, uniform spacing (the paper coarse-grains with Δz = 0.05 d where
φ ≳ 0.1, supplement S5–S6); above them the flow is a log layer whose gradients decay like 1/z, so the cells
grow geometrically. The velocity and the mixing length live on the faces, φ, f_x and τ_f in the cells
(ARCHITECTURE.md, "Fluid backend protocol").
"""
from __future__ import annotations

import math

import numpy as np

DEFAULT_FINE_HEIGHT = 20.0  # [d] top of the uniform layer when none is given (bed + transport layer)


def make_grid(z_top: float, dz_fine: float = 0.05, z_fine_top: float | None = None,
              stretch: float = 1.03) -> np.ndarray:
    """Face heights (n_cells + 1,) [d] of the fluid grid.

    Uniform cells of width ``dz_fine`` [d] from the wall z = 0 up to ``z_fine_top`` [d] (rounded up to a whole
    number of fine cells; default ``min(z_top, 20)``), then cells growing geometrically by ``stretch`` [-]
    per cell up to ``z_top`` [d]. The stretched widths are rescaled by one common factor close to 1 (the
    nearest whole number of cells) so that the last face is exactly ``z_top``; the width ratio stays
    ``stretch`` everywhere in the stretched part.
    If ``z_fine_top >= z_top`` the whole column is uniform with the width closest to ``dz_fine`` that
    divides ``z_top``. ``stretch == 1`` gives uniform cells throughout.
    """
    z_top = float(z_top)
    dz_fine = float(dz_fine)
    stretch = float(stretch)
    if not z_top > 0.0:
        raise ValueError(f"z_top must be > 0 [d], got {z_top}")
    if not dz_fine > 0.0:
        raise ValueError(f"dz_fine must be > 0 [d], got {dz_fine}")
    if not stretch >= 1.0:
        raise ValueError(f"stretch must be >= 1 [-], got {stretch}")
    if z_fine_top is None:
        z_fine_top = min(z_top, DEFAULT_FINE_HEIGHT)
    z_fine_top = float(z_fine_top)
    if z_fine_top < 0.0:
        raise ValueError(f"z_fine_top must be >= 0 [d], got {z_fine_top}")

    n_fine = int(math.ceil(z_fine_top / dz_fine - 1e-9))
    if n_fine * dz_fine >= z_top * (1.0 - 1e-12):
        n = max(1, int(round(z_top / dz_fine)))
        return np.linspace(0.0, z_top, n + 1)
    fine = dz_fine * np.arange(n_fine + 1, dtype=np.float64)
    remaining = z_top - fine[-1]
    widths = []
    width = dz_fine
    total = 0.0
    while total < remaining:
        width = width * stretch if widths else dz_fine * stretch
        widths.append(width)
        total += width
    widths = np.asarray(widths)
    # Rescale by a common factor close to 1 so that the widths add up to `remaining` exactly.
    if len(widths) > 1 and total - remaining > 0.5 * widths[-1]:
        widths = widths[:-1]
    widths *= remaining / widths.sum()
    faces = np.empty(n_fine + 1 + len(widths))
    faces[: n_fine + 1] = fine
    faces[n_fine + 1:] = fine[-1] + np.cumsum(widths)
    faces[-1] = z_top
    return faces


def cell_centers(faces: np.ndarray) -> np.ndarray:
    """Cell mid-heights (n_cells,) [d] of the faces (n_cells + 1,) [d]."""
    faces = np.asarray(faces, dtype=np.float64)
    return 0.5 * (faces[1:] + faces[:-1])


def cell_widths(faces: np.ndarray) -> np.ndarray:
    """Cell widths Δz_k (n_cells,) [d] of the faces (n_cells + 1,) [d]."""
    return np.diff(np.asarray(faces, dtype=np.float64))


def refine(faces: np.ndarray, factor: int) -> np.ndarray:
    """Split every cell into ``factor`` equal sub-cells (nested refinement, for convergence studies)."""
    faces = np.asarray(faces, dtype=np.float64)
    factor = int(factor)
    if factor < 1:
        raise ValueError(f"factor must be >= 1, got {factor}")
    t = np.arange(factor) / factor
    out = (faces[:-1, None] + np.diff(faces)[:, None] * t[None, :]).ravel()
    return np.append(out, faces[-1])


def scene_grid(scene) -> np.ndarray:
    """Face heights of a scene's fluid grid [d] (the built-in column's; OpenFOAM resamples it to its n_cells).

    The fine uniform layer reaches ``domain.bed_height_estimate + fluid.grid_fine_height`` (plus the bump
    height of a ``bed_profile = "bump"`` scene); the column ends at
    ``fluid.grid_top`` (or ``domain.height`` when grid_top is None or not positive).
    """
    fluid = scene.fluid
    domain = scene.domain
    z_top = fluid.grid_top
    if z_top is None or z_top <= 0:
        z_top = domain.height
    bed = domain.bed_height_estimate
    opts = fluid.openfoam
    if opts.bed_profile == "bump":
        bed += float(opts.bump_height)  # keep the crest inside the fine layer
    z_fine_top = min(float(z_top), float(bed) + float(fluid.grid_fine_height))
    return make_grid(float(z_top), dz_fine=float(fluid.grid_dz), z_fine_top=z_fine_top,
                     stretch=float(fluid.grid_stretch))
