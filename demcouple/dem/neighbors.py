"""Verlet half list built from a sorted cell list (Numba kernels + the NeighborList owner).

Cells are identified by an integer key (iz * ny + iy) * nx + ix and the grains are sorted by key; neighbouring
cells are found by binary search in the sorted keys, once per occupied cell and stencil row (the three
x-neighbours of a row have consecutive keys), and candidates are read from cell-sorted copies of the
positions (contiguous memory). Nothing is allocated per cell, so the cost is
O(N log N) and does not grow with the domain height (saltating grains hundreds of d above the bed cost
nothing extra), unlike a dense cell grid.

The list is a CSR half list: pairs (i, j > i) within r_i + r_j + skin, each row sorted by j. A transposed
index (pairs where a grain is the second member, sorted by the first) lets the force gather visit each grain's
partners in increasing index order, so the summation order, and therefore every bit of the trajectory, does not
depend on when the list was rebuilt (needed for bit-identical restarts).
"""
from __future__ import annotations

import math

import numpy as np

from demcouple._jit import jit, jit_inline, jit_parallel, prange
from demcouple.dem.periodic import minimum_image


@jit
def _wrap_index(i, n):
    if i < 0:
        return i + n
    if i >= n:
        return i - n
    return i


@jit
def compute_cell_keys(position, cell_size, nx, ny, length, width, keys):
    """keys[i] = (iz * ny + iy) * nx + ix of grain i; x (and y when width > 0) wrapped into the box."""
    for i in range(position.shape[0]):
        x = position[i, 0] - length * math.floor(position[i, 0] / length)
        ix = min(int(x / (length / nx)), nx - 1) if nx > 1 else 0
        iy = 0
        if width > 0.0 and ny > 1:
            y = position[i, 1] - width * math.floor(position[i, 1] / width)
            iy = min(int(y / (width / ny)), ny - 1)
        z = position[i, 2]
        iz = int(z / cell_size) if z > 0.0 else 0
        keys[i] = (iz * ny + iy) * nx + ix


MAX_RANGES = 18  # (dz, dy) rows of the stencil (9 in 3D, 3 in quasi-2D) x at most 2 key ranges each (x wraps)


@jit
def cell_neighbor_ranges(sorted_keys, nx, ny):
    """For each occupied cell (run of equal keys in sorted_keys), the index ranges of the sorted grains in
    its 3 x 3 (x 3) neighbour cells, found once per cell instead of once per grain and cell.

    The three x-neighbours (jx - 1, jx, jx + 1) of a stencil row have consecutive keys unless the row wraps
    around x, so each row is one range [lo, hi) (two where it wraps): 2 binary searches per row, 6 per cell
    in quasi-2D. Returns (cell_of_sorted (n,), ranges (n_cells_occupied, MAX_RANGES or a third of it when
    ny = 1, 2), n_ranges (n_occ,)).
    """
    n = sorted_keys.shape[0]
    cell_of_sorted = np.empty(n, dtype=np.int64)
    n_occ = 0
    for s in range(n):
        if s == 0 or sorted_keys[s] != sorted_keys[s - 1]:
            n_occ += 1
        cell_of_sorted[s] = n_occ - 1
    ranges = np.empty((n_occ, MAX_RANGES if ny > 1 else MAX_RANGES // 3, 2), dtype=np.int64)
    n_ranges = np.zeros(n_occ, dtype=np.int64)
    dy_lo = -1 if ny > 1 else 0
    dy_hi = 1 if ny > 1 else 0
    c = -1
    for s in range(n):
        if s > 0 and sorted_keys[s] == sorted_keys[s - 1]:
            continue
        c += 1
        key = sorted_keys[s]
        ix = key % nx
        iy = (key // nx) % ny
        iz = key // (nx * ny)
        m = 0
        for dz in range(-1, 2):
            jz = iz + dz
            if jz < 0:
                continue
            for dy in range(dy_lo, dy_hi + 1):
                jy = _wrap_index(iy + dy, ny)
                base = (jz * ny + jy) * nx
                if nx == 1:
                    spans = ((0, 0), (0, -1))
                elif ix == 0:
                    spans = ((0, 1), (nx - 1, nx - 1))
                elif ix == nx - 1:
                    spans = ((nx - 2, nx - 1), (0, 0))
                else:
                    spans = ((ix - 1, ix + 1), (0, -1))
                for a, b in spans:
                    if b < a:
                        continue
                    lo = np.searchsorted(sorted_keys, base + a, side="left")
                    hi = np.searchsorted(sorted_keys, base + b, side="right")
                    if hi > lo:
                        ranges[c, m, 0] = lo
                        ranges[c, m, 1] = hi
                        m += 1
        n_ranges[c] = m
    return cell_of_sorted, ranges, n_ranges


@jit
def _visit_candidates(s, order, sorted_position, sorted_radius, sorted_fixed, cell_of_sorted, ranges, n_ranges,
                      length, width, skin, out_j, fill):
    """Count (fill = False) or write (fill = True) the partners j > i of grain i = order[s]; returns the count.

    Candidates are read from the cell-sorted copies of position, radius and fixed (contiguous per range)."""
    i = order[s]
    c = cell_of_sorted[s]
    xi = sorted_position[s, 0]
    yi = sorted_position[s, 1]
    zi = sorted_position[s, 2]
    ri = sorted_radius[s]
    fi = sorted_fixed[s]
    count = 0
    for m in range(n_ranges[c]):
        for t in range(ranges[c, m, 0], ranges[c, m, 1]):
            j = order[t]
            if j <= i or (fi != 0 and sorted_fixed[t] != 0):
                continue
            ddx = minimum_image(sorted_position[t, 0] - xi, length)
            ddy = minimum_image(sorted_position[t, 1] - yi, width)
            ddz = sorted_position[t, 2] - zi
            cut = ri + sorted_radius[t] + skin
            if ddx * ddx + ddy * ddy + ddz * ddz < cut * cut:
                if fill:
                    out_j[count] = j
                count += 1
    return count


@jit_parallel
def count_pairs(order, sorted_position, sorted_radius, sorted_fixed, cell_of_sorted, ranges, n_ranges, length,
                width, skin, row_count):
    """row_count[i] = number of partners j > i within r_i + r_j + skin (each iteration writes its own slot)."""
    dummy = np.empty(0, dtype=np.int64)
    for s in prange(order.shape[0]):
        row_count[order[s]] = _visit_candidates(s, order, sorted_position, sorted_radius, sorted_fixed,
                                                cell_of_sorted, ranges, n_ranges, length, width, skin, dummy,
                                                False)


@jit_parallel
def fill_pairs(order, sorted_position, sorted_radius, sorted_fixed, cell_of_sorted, ranges, n_ranges, length,
               width, skin, row_start, pair_j):
    """Write each row's partners into pair_j[row_start[i]:row_start[i+1]], sorted by j."""
    for s in prange(order.shape[0]):
        i = order[s]
        row = pair_j[row_start[i]:row_start[i + 1]]
        _visit_candidates(s, order, sorted_position, sorted_radius, sorted_fixed, cell_of_sorted, ranges,
                          n_ranges, length, width, skin, row, True)
        # insertion sort: rows are short (a few to a few tens of partners)
        for a in range(1, row.shape[0]):
            v = row[a]
            b = a - 1
            while b >= 0 and row[b] > v:
                row[b + 1] = row[b]
                b -= 1
            row[b + 1] = v


@jit_parallel
def transfer_history(old_start, old_j, old_spring, new_start, new_j, new_spring):
    """Carry the tangential springs of pairs present in both lists (rows sorted by j: a merge per row)."""
    for i in prange(new_start.shape[0] - 1):
        a = old_start[i]
        a_end = old_start[i + 1]
        for p in range(new_start[i], new_start[i + 1]):
            j = new_j[p]
            while a < a_end and old_j[a] < j:
                a += 1
            if a < a_end and old_j[a] == j:
                new_spring[p, 0] = old_spring[a, 0]
                new_spring[p, 1] = old_spring[a, 1]
                new_spring[p, 2] = old_spring[a, 2]
            else:
                new_spring[p, 0] = 0.0
                new_spring[p, 1] = 0.0
                new_spring[p, 2] = 0.0


@jit
def build_transpose(n, row_start, pair_j, col_start, col_pair):
    """col_pair[col_start[j]:col_start[j+1]] = pairs whose second member is j, in increasing first member."""
    col_count = np.zeros(n + 1, dtype=np.int64)
    for p in range(pair_j.shape[0]):
        col_count[pair_j[p] + 1] += 1
    for j in range(n):
        col_count[j + 1] += col_count[j]
    for j in range(n + 1):
        col_start[j] = col_count[j]
    cursor = col_count[:n].copy()
    for i in range(n):
        for p in range(row_start[i], row_start[i + 1]):
            j = pair_j[p]
            col_pair[cursor[j]] = p
            cursor[j] += 1


@jit_inline
def displacement_squared(position, reference, i, length, width):
    """Grain i's squared displacement since the list was built (minimum image in periodic directions)."""
    dx = minimum_image(position[i, 0] - reference[i, 0], length)
    dy = minimum_image(position[i, 1] - reference[i, 1], width)
    dz = position[i, 2] - reference[i, 2]
    return dx * dx + dy * dy + dz * dz


@jit
def max_displacement_squared(position, reference, length, width):
    """Largest squared displacement since the list was built (minimum image in periodic directions)."""
    best = 0.0
    for i in range(position.shape[0]):
        d2 = displacement_squared(position, reference, i, length, width)
        if d2 > best:
            best = d2
    return best


@jit
def two_largest_displacements(position, reference, length, width):
    """(d_1, d_2): the largest and the second-largest displacement of a grain since the list was built
    (minimum image in periodic directions).

    A pair's separation changes by at most d_i + d_j <= d_1 + d_2 (triangle inequality), so a pair that was
    farther apart than r_i + r_j + skin at the build cannot touch while d_1 + d_2 <= skin. One fast grain
    (a saltating grain in free flight) then uses up the skin alone instead of half of it."""
    first = 0.0
    second = 0.0
    for i in range(position.shape[0]):
        d2 = displacement_squared(position, reference, i, length, width)
        if d2 > first:
            second = first
            first = d2
        elif d2 > second:
            second = d2
    return math.sqrt(first), math.sqrt(second)


class NeighborList:
    """Owns the Verlet half list, its transpose and the per-pair tangential springs.

    Rebuilt when a grain has moved more than skin/2 since the last build, or with ``two_largest_trigger`` when
    the two largest displacements add up to more than the skin (either way no pair can have come into contact
    unseen; ``needs_rebuild``). Per-pair arrays (force, torque lever, overlap)
    are allocated with the list so the contact kernel writes each pair's slot and the post-processing can read
    contact forces without extra cost.
    """

    def __init__(self, state, skin: float):
        self.skin = float(skin)
        self.cell_size = float(2.0 * state.radius.max() + self.skin)
        box = state.box
        self.length = float(box.length)
        self.width = float(box.width)
        self.nx = self._n_cells(self.length)
        self.ny = self._n_cells(self.width) if self.width > 0.0 else 1
        n = state.n
        self.keys = np.zeros(n, dtype=np.int64)
        self.row_start = np.zeros(n + 1, dtype=np.int64)
        self.pair_j = np.zeros(0, dtype=np.int64)
        self.spring = np.zeros((0, 3))
        self.col_start = np.zeros(n + 1, dtype=np.int64)
        self.col_pair = np.zeros(0, dtype=np.int64)
        self.reference = state.position.copy()
        self.n_builds = 0
        # opt-in (issue 12 item 4): rebuild when d_1 + d_2 > skin instead of when any grain moved > skin/2
        self.two_largest_trigger = False
        self.build(state)

    def _n_cells(self, extent: float) -> int:
        n = int(math.floor(extent / self.cell_size))
        # fewer than 3 cells would make the -1/0/+1 stencil visit a cell twice: use one cell instead
        return n if n >= 3 else 1

    @property
    def n_pairs(self) -> int:
        return int(self.pair_j.shape[0])

    def pair_i(self) -> np.ndarray:
        """First member of each pair, (n_pairs,)."""
        return np.repeat(np.arange(self.row_start.shape[0] - 1), np.diff(self.row_start))

    def build(self, state) -> None:
        n = state.n
        pos = state.position
        compute_cell_keys(pos, self.cell_size, self.nx, self.ny, self.length, self.width, self.keys)
        order = np.argsort(self.keys, kind="stable")
        sorted_keys = self.keys[order]
        cell_of_sorted, ranges, n_ranges = cell_neighbor_ranges(sorted_keys, self.nx, self.ny)
        sorted_position = pos[order]
        sorted_radius = state.radius[order]
        sorted_fixed = state.fixed[order]
        row_count = np.zeros(n, dtype=np.int64)
        count_pairs(order, sorted_position, sorted_radius, sorted_fixed, cell_of_sorted, ranges, n_ranges,
                    self.length, self.width, self.skin, row_count)
        row_start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(row_count, out=row_start[1:])
        pair_j = np.zeros(int(row_start[-1]), dtype=np.int64)
        fill_pairs(order, sorted_position, sorted_radius, sorted_fixed, cell_of_sorted, ranges, n_ranges,
                   self.length, self.width, self.skin, row_start, pair_j)
        # temporaries of this build (benchmarks/dem_throughput.py reports them per grain)
        self.build_scratch_bytes = sum(a.nbytes for a in (order, sorted_keys, cell_of_sorted, ranges, n_ranges,
                                                          sorted_position, sorted_radius, sorted_fixed, row_count))
        spring = np.zeros((pair_j.shape[0], 3))
        transfer_history(self.row_start, self.pair_j, self.spring, row_start, pair_j, spring)
        self.row_start, self.pair_j, self.spring = row_start, pair_j, spring
        self.col_start = np.zeros(n + 1, dtype=np.int64)
        self.col_pair = np.zeros(pair_j.shape[0], dtype=np.int64)
        build_transpose(n, row_start, pair_j, self.col_start, self.col_pair)
        self.pair_force = np.zeros((pair_j.shape[0], 3))
        self.pair_lever = np.zeros((pair_j.shape[0], 3))
        self.pair_overlap = np.zeros(pair_j.shape[0])
        self.reference[:] = pos
        self.n_builds += 1

    def needs_rebuild(self, state) -> bool:
        """True when a grain moved more than skin/2 since the build; with ``two_largest_trigger`` when the two
        largest displacements add up to more than the skin (two_largest_displacements: the same contacts, fewer
        builds when few grains move fast). Either way a pair not in the list may touch only after it."""
        if self.two_largest_trigger:
            first, second = two_largest_displacements(state.position, self.reference, self.length, self.width)
            return first + second > self.skin
        d2 = max_displacement_squared(state.position, self.reference, self.length, self.width)
        return d2 > (0.5 * self.skin) ** 2

    # --- history in a list-independent form (for checkpoints) ---
    def contact_history(self):
        """(pair_i, pair_j, spring) of pairs with a nonzero spring: independent of the list's build time."""
        nz = np.any(self.spring != 0.0, axis=1)
        return self.pair_i()[nz], self.pair_j[nz], self.spring[nz]

    def load_contact_history(self, pair_i, pair_j, spring) -> None:
        """Put stored springs back into the current list (pairs absent from it are not in contact)."""
        n = self.row_start.shape[0] - 1
        start = np.zeros(n + 1, dtype=np.int64)
        order = np.lexsort((pair_j, pair_i))
        pair_i, pair_j, spring = pair_i[order], pair_j[order], spring[order]
        np.add.at(start, pair_i + 1, 1)
        np.cumsum(start, out=start)
        transfer_history(start, pair_j.astype(np.int64), spring.astype(np.float64), self.row_start, self.pair_j,
                         self.spring)
