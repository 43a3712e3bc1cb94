"""Particle → column averaging with exact sphere slices, and column → particle interpolation.

Each sphere is shared among the horizontal fluid cells by the exact volume of the slice of the sphere in each
cell (model_notes, "Fluid (supplement Eqs. S1–S3)", momentum feedback [T]). Per cell k of width Δz_k and
horizontal area A (the domain's x–y area [d²]), one DEM step adds

    φ_k += V_ik / (A Δz_k),   f_k += F_i V_ik/V_i / (A Δz_k),   B_k += β_i V_ik/V_i / (A Δz_k),

with V_ik the volume of sphere i in cell k, F_i its streamwise fluid force [ρp g~ d³] and β_i its drag
coefficient [ρp d³ sqrt(g~/d)] (the drag is β_i (u − v_i)). The part of a sphere below the wall is counted in
the first cell and the part above the top in the last one, so that Σ_k A Δz_k f_k = Σ_i F_i exactly (momentum
conservation) and Σ_k A Δz_k φ_k = Σ_i V_i for any placement.

x–z channel (``fluid.openfoam.dims = 2``, nx columns of width L/nx): the same with the horizontal area of a
column, A/nx, and each grain in the column of its centre.

Layers: laws ``sphere_slab_volume``, ``slice_share``, ``deposit_sphere``, ``column_index``; kernels ``deposit_to_cells``,
``deposit_to_columns`` (serial scatters: many grains write the same cell, so no prange here),
``interpolate_velocity`` and ``interpolate_velocity_xz``.
"""
from __future__ import annotations

import math

import numpy as np

from demcouple._jit import jit, jit_inline


@jit
def sphere_cap_primitive(x, radius):
    """W(x) = π (r² x − x³/3) [d³]; the sphere volume between heights a <= b (relative to the centre, both
    in [−r, r]) is W(b) − W(a). Summing slices as differences of W telescopes, so shares add up exactly."""
    return math.pi * (radius * radius * x - x * x * x / 3.0)


@jit_inline
def slice_share(w_hi, w_lo):
    """The slice volume W(x_hi) − W(x_lo) [d³], at least 0. W is flat at the poles (W'(±r) = 0), so where a
    face lies within ~1e-8 d of a pole the difference of two rounded W values can come out −1e-17 instead of
    +1e-18; in a cell no other grain touched during the coupling interval that made B < 0 and stopped the run
    (aeolian, grid 0.025 d: tests/coupling/test_averaging.py::test_shares_near_a_pole_are_not_negative)."""
    return max(w_hi - w_lo, 0.0)


@jit
def sphere_slab_volume(z_center, radius, z_lo, z_hi):
    """Exact volume [d³] of the sphere (centre height z_center [d], radius [d]) between z_lo <= z_hi [d].

    V = π [r² (b − a) − (b³ − a³)/3], a = clamp(z_lo − z_c, −r, r), b = clamp(z_hi − z_c, −r, r).
    """
    a = min(max(z_lo - z_center, -radius), radius)
    b = min(max(z_hi - z_center, -radius), radius)
    if b <= a:
        return 0.0
    return math.pi * (radius * radius * (b - a) - (b * b * b - a * a * a) / 3.0)


@jit_inline
def find_cell(faces, z):
    """Index k of the cell faces[k] <= z < faces[k+1]; clamped to [0, n_cells − 1].

    O(1) where the grid is uniform with the first cell's width (the fine layer the bed and saltation live in:
    the guess floor((z − faces[0])/Δz_0) is checked), binary search elsewhere (O(log n)). The guess matters:
    a binary search over random heights mispredicts its branches, which made the deposit 3-7x slower.
    """
    n = faces.shape[0] - 1
    if z < faces[1]:
        return 0
    if z >= faces[n - 1]:
        return n - 1
    g = int((z - faces[0]) / (faces[1] - faces[0]))
    if g < n and faces[g] <= z and z < faces[g + 1]:
        return g
    lo = 1
    hi = n - 1  # invariant: faces[lo] <= z < faces[hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if faces[mid] <= z:
            lo = mid
        else:
            hi = mid
    return lo


@jit_inline
def deposit_sphere(zc, r, fx, fb, faces, inv_volume, phi_out, f_out, b_out):
    """Add one sphere's slice shares to the column phi_out, f_out, b_out (n_cells,) (module docstring).

    zc, r [d]: centre height and radius; fx, fb: the grain's force and drag coefficient per unit sphere
    volume; inv_volume (n_cells,) [1/d³]: 1/(cell volume), from ``inverse_cell_volumes``. The part below
    faces[0] goes to cell 0, the part above faces[-1] to the last cell. Cost O(log n_cells + cells spanned).
    """
    n_cells = faces.shape[0] - 1
    k = find_cell(faces, zc - r)
    w_lo = sphere_cap_primitive(-r, r)  # W at the lower edge of the current slice
    while True:
        if k == n_cells - 1:
            x_hi = r  # the rest of the sphere (above the top, too) goes to the last cell
        else:
            x_hi = min(max(faces[k + 1] - zc, -r), r)
        w_hi = sphere_cap_primitive(x_hi, r)
        v = slice_share(w_hi, w_lo)
        w_lo = w_hi
        inv = inv_volume[k]
        phi_out[k] += v * inv
        f_out[k] += fx * v * inv
        b_out[k] += fb * v * inv
        if x_hi >= r:
            break
        k += 1


@jit
def inverse_cell_volumes(faces, inv_area):
    """1/(A Δz_k) = inv_area/(faces[k+1] − faces[k]) per cell (n_cells,), once per deposit call instead of
    once per slice (the same bits)."""
    out = np.empty(faces.shape[0] - 1)
    for k in range(out.shape[0]):
        out[k] = inv_area / (faces[k + 1] - faces[k])
    return out


@jit
def deposit_to_cells(z, radius, weight_x, weight_b, faces, area, phi_out, f_out, b_out):
    """Add one DEM step's sphere-slice shares to phi_out, f_out, b_out (n_cells,) (module docstring).

    z, radius (n,) [d]: centre heights and radii; weight_x (n,) [ρp g~ d³] streamwise fluid force on each
    grain; weight_b (n,) [ρp d³ sqrt(g~/d)] drag coefficient β_i; faces (n_cells + 1,) [d]; area [d²].
    Accumulates (the caller zeroes the arrays and divides by the number of steps): φ [-], f [ρp g~],
    B [ρp sqrt(g~/d)]. Parts below faces[0] go to cell 0, parts above faces[-1] to the last cell.
    Cost O(log n_cells + cells spanned) per grain. Returns 0.
    """
    inv_volume = inverse_cell_volumes(faces, 1.0 / area)
    for i in range(z.shape[0]):
        r = radius[i]
        v_sphere = (4.0 / 3.0) * math.pi * r * r * r
        deposit_sphere(z[i], r, weight_x[i] / v_sphere, weight_b[i] / v_sphere, faces, inv_volume,
                       phi_out, f_out, b_out)
    return 0


# [d] above this centre height ``deposit_to_cells_prefix`` slices exactly: its rounding grows as z² (the
# default grid's fine layer ends at 20 d; higher, cells are coarse and few grains are there)
PREFIX_MAX_HEIGHT = 20.0


@jit_inline
def last_cell(faces, zc, r, k0):
    """The last cell ``deposit_sphere`` writes for a sphere starting in cell k0: the first k >= k0 with
    k == n_cells − 1 or faces[k+1] − zc >= r (the same float test), found from a guess by ``find_cell``."""
    n_cells = faces.shape[0] - 1
    k1 = find_cell(faces, zc + r)
    if k1 < k0:
        k1 = k0
    while k1 > k0 and faces[k1] - zc >= r:
        k1 -= 1
    while k1 < n_cells - 1 and faces[k1 + 1] - zc < r:
        k1 += 1
    return k1


@jit
def deposit_to_cells_prefix(z, radius, weight_x, weight_b, faces, area, phi_out, f_out, b_out, work):
    """``deposit_to_cells`` at O(1) per grain: the same shares to rounding (not the same bits); the column's default (``fluid.deposit``).

    A cell k strictly inside sphere i (both faces within [z_i − r_i, z_i + r_i]) gets
    V_ik = π [(r_i² − z_i²) D1_k + z_i D2_k − D3_k / 3], D_p,k = faces[k+1]^p − faces[k]^p, i.e. per-grain
    coefficients times per-cell constants. So each grain adds its three coefficients (× 1, F_i/V_i, β_i/V_i)
    at its first interior cell and subtracts them after its last one (a difference array, ``work`` (9,
    n_cells + 1), zeros, left zeroed); one prefix pass over the cells the step touched sums them, and the two
    end slices of each sphere are added exactly as in ``deposit_sphere``. Cost O(1) per grain + O(cells) per
    call, against ~2r/Δz slices per grain. Rounding: the coefficients (~z²) are ~z²/(r Δz) times the share,
    and the running sums add and subtract those of all grains, so shares agree with ``deposit_to_cells`` to
    ~1e-12 of the column's largest value (tests/coupling/test_deposit_prefix.py), not bit for bit; a cell no
    sphere spans gets exactly nothing. Centres above PREFIX_MAX_HEIGHT are sliced exactly.
    """
    n_cells = faces.shape[0] - 1
    inv_volume = inverse_cell_volumes(faces, 1.0 / area)
    k_first = n_cells
    k_end = 0
    for i in range(z.shape[0]):
        zc = z[i]
        r = radius[i]
        v_sphere = (4.0 / 3.0) * math.pi * r * r * r
        fx = weight_x[i] / v_sphere
        fb = weight_b[i] / v_sphere
        k0 = find_cell(faces, zc - r)
        k1 = last_cell(faces, zc, r, k0)
        if k1 - k0 < 2 or zc > PREFIX_MAX_HEIGHT:  # no interior cell, or high up (rounding grows as z²)
            deposit_sphere(zc, r, fx, fb, faces, inv_volume, phi_out, f_out, b_out)
            continue
        # the two end slices, exact
        v = slice_share(sphere_cap_primitive(min(max(faces[k0 + 1] - zc, -r), r), r), sphere_cap_primitive(-r, r))
        inv = inv_volume[k0]
        phi_out[k0] += v * inv
        f_out[k0] += fx * v * inv
        b_out[k0] += fb * v * inv
        v = slice_share(sphere_cap_primitive(r, r), sphere_cap_primitive(min(max(faces[k1] - zc, -r), r), r))
        inv = inv_volume[k1]
        phi_out[k1] += v * inv
        f_out[k1] += fx * v * inv
        b_out[k1] += fb * v * inv
        # interior cells k0 + 1 .. k1 − 1
        c0 = r * r - zc * zc
        a = k0 + 1
        work[0, a] += c0
        work[0, k1] -= c0
        work[1, a] += zc
        work[1, k1] -= zc
        work[2, a] += 1.0
        work[2, k1] -= 1.0
        work[3, a] += fx * c0
        work[3, k1] -= fx * c0
        work[4, a] += fx * zc
        work[4, k1] -= fx * zc
        work[5, a] += fx
        work[5, k1] -= fx
        work[6, a] += fb * c0
        work[6, k1] -= fb * c0
        work[7, a] += fb * zc
        work[7, k1] -= fb * zc
        work[8, a] += fb
        work[8, k1] -= fb
        if a < k_first:
            k_first = a
        if k1 > k_end:
            k_end = k1
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = 0.0
    for k in range(k_first, k_end):
        s0 += work[0, k]
        s1 += work[1, k]
        s2 += work[2, k]
        s3 += work[3, k]
        s4 += work[4, k]
        s5 += work[5, k]
        s6 += work[6, k]
        s7 += work[7, k]
        s8 += work[8, k]
        for q in range(9):
            work[q, k] = 0.0
        if s2 == 0.0:  # no sphere spans cell k (s2 counts them exactly): no rounding residue left over
            s0 = s1 = s3 = s4 = s5 = s6 = s7 = s8 = 0.0
            continue
        lo = faces[k]
        hi = faces[k + 1]
        d1 = hi - lo
        d2 = hi * hi - lo * lo
        d3 = (hi * hi * hi - lo * lo * lo) / 3.0
        inv = math.pi * inv_volume[k]
        # φ and B shares are volumes (times β >= 0): never below 0, whatever the running sums' residue
        phi_out[k] += max(s0 * d1 + s1 * d2 - s2 * d3, 0.0) * inv
        f_out[k] += (s3 * d1 + s4 * d2 - s5 * d3) * inv
        b_out[k] += max(s6 * d1 + s7 * d2 - s8 * d3, 0.0) * inv
    if k_end > 0:
        for q in range(9):
            work[q, k_end] = 0.0
    return 0


@jit
def column_index(x, length, n_columns):
    """Streamwise column of a grain centre x [d] in a periodic channel of ``length`` [d]: floor(x n / L) mod n."""
    c = int(math.floor(x * n_columns / length)) % n_columns
    return c + n_columns if c < 0 else c


@jit
def deposit_to_columns(x, z, radius, weight_x, weight_b, faces, length, area, phi_out, f_out, b_out):
    """x–z version of ``deposit_to_cells`` for a channel of nx columns: phi_out, f_out, b_out (nx, n_cells).

    A grain goes whole to the column of its centre (``column_index``; columns are ≥ several d wide, so the
    x-split of a sphere is a small effect, unlike the z-split across thin cells) and is sliced exactly in z.
    Cell volume = (L/nx) · (area/L) · Δz_k, i.e. column area area/nx [d²]. With nx = 1 this is
    ``deposit_to_cells``. Returns 0.
    """
    n_columns = phi_out.shape[0]
    inv_volume = inverse_cell_volumes(faces, n_columns / area)
    for i in range(z.shape[0]):
        c = column_index(x[i], length, n_columns)
        r = radius[i]
        v_sphere = (4.0 / 3.0) * math.pi * r * r * r
        deposit_sphere(z[i], r, weight_x[i] / v_sphere, weight_b[i] / v_sphere, faces, inv_volume,
                       phi_out[c], f_out[c], b_out[c])
    return 0


@jit_inline
def column_velocity(faces, u, z):
    """u(z) of a column at one height: linear between faces (u on the faces), z clamped to [faces[0], faces[-1]]."""
    top = faces[faces.shape[0] - 1]
    zi = min(max(z, faces[0]), top)
    k = find_cell(faces, zi)
    t = (zi - faces[k]) / (faces[k + 1] - faces[k])
    return u[k] + t * (u[k + 1] - u[k])


@jit_inline
def channel_velocity(faces, u, length, x, z):
    """u(x, z) of an x–z channel at one point: u (nx, n_cells + 1) on column centres x_c = (c + ½) L/nx and
    faces; bilinear, periodic in x, z clamped to [faces[0], faces[-1]]."""
    n_columns = u.shape[0]
    top = faces[faces.shape[0] - 1]
    zi = min(max(z, faces[0]), top)
    k = find_cell(faces, zi)
    t = (zi - faces[k]) / (faces[k + 1] - faces[k])
    s = x * n_columns / length - 0.5  # position in column-centre units
    c0f = math.floor(s)
    w = s - c0f
    c0 = int(c0f) % n_columns
    if c0 < 0:
        c0 += n_columns
    c1 = (c0 + 1) % n_columns
    u0 = u[c0, k] + t * (u[c0, k + 1] - u[c0, k])
    u1 = u[c1, k] + t * (u[c1, k + 1] - u[c1, k])
    return u0 + w * (u1 - u0)


@jit
def interpolate_velocity(z, faces, u, out):
    """Fluid velocity at the grain centres: linear in z between faces (u lives on the faces).

    z (n,) [d]; faces, u (n_cells + 1,) [d], [sqrt(g~ d)]; writes out (n,) [sqrt(g~ d)]; heights are clamped
    to [faces[0], faces[-1]]. O(log n_cells) per grain. Returns 0.
    """
    for i in range(z.shape[0]):
        out[i] = column_velocity(faces, u, z[i])
    return 0


@jit
def interpolate_velocity_xz(x, z, faces, u, length, out):
    """Fluid velocity at the grain centres of an x–z channel (``channel_velocity`` per grain).

    x, z (n,) [d]; length L [d]; writes out (n,) [sqrt(g~ d)]. With nx = 1 this is ``interpolate_velocity``.
    Returns 0.
    """
    for i in range(z.shape[0]):
        out[i] = channel_velocity(faces, u, length, x[i], z[i])
    return 0
