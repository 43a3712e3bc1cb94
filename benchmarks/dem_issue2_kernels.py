"""The DEM kernels as they were at issue 2 (commit fbdd330), kept as the in-run baseline of dem_throughput.py.

Not used by demcouple: `baseline_build` and `baseline_forces` reproduce NeighborList.build and the two-pass
contact force evaluation of DEMSystem.compute_forces at that commit (18 binary searches per grain per build,
all listed pairs written every step, a separate per-grain gather), so that every speed-up is measured against
them on the same bed in the same run.
"""
import math

import numpy as np

from demcouple._jit import jit, jit_parallel, prange
from demcouple.dem.contact_laws import normal_force, tangential_force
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


@jit
def _visit_candidates(i, position, radius, fixed, order, sorted_keys, cell_size, nx, ny, length, width,
                      skin, keys, out_j, fill):
    """Count (fill = False) or write (fill = True) the partners j > i of grain i; returns the count."""
    key = keys[i]
    ix = key % nx
    iy = (key // nx) % ny
    iz = key // (nx * ny)
    dx_lo = -1 if nx > 1 else 0
    dx_hi = 1 if nx > 1 else 0
    dy_lo = -1 if ny > 1 else 0
    dy_hi = 1 if ny > 1 else 0
    count = 0
    xi = position[i, 0]
    yi = position[i, 1]
    zi = position[i, 2]
    for dz in range(-1, 2):
        jz = iz + dz
        if jz < 0:
            continue
        for dy in range(dy_lo, dy_hi + 1):
            jy = _wrap_index(iy + dy, ny)
            for dx in range(dx_lo, dx_hi + 1):
                jx = _wrap_index(ix + dx, nx)
                nkey = (jz * ny + jy) * nx + jx
                lo = np.searchsorted(sorted_keys, nkey, side="left")
                hi = np.searchsorted(sorted_keys, nkey, side="right")
                for s in range(lo, hi):
                    j = order[s]
                    if j <= i or (fixed[i] != 0 and fixed[j] != 0):
                        continue
                    ddx = minimum_image(position[j, 0] - xi, length)
                    ddy = minimum_image(position[j, 1] - yi, width)
                    ddz = position[j, 2] - zi
                    cut = radius[i] + radius[j] + skin
                    if ddx * ddx + ddy * ddy + ddz * ddz < cut * cut:
                        if fill:
                            out_j[count] = j
                        count += 1
    return count


@jit_parallel
def count_pairs(position, radius, fixed, order, sorted_keys, cell_size, nx, ny, length, width, skin, keys,
                row_count):
    """row_count[i] = number of partners j > i within r_i + r_j + skin (each iteration writes its own slot)."""
    dummy = np.empty(0, dtype=np.int32)
    for i in prange(position.shape[0]):
        row_count[i] = _visit_candidates(i, position, radius, fixed, order, sorted_keys, cell_size, nx, ny,
                                         length, width, skin, keys, dummy, False)


@jit_parallel
def fill_pairs(position, radius, fixed, order, sorted_keys, cell_size, nx, ny, length, width, skin, keys,
               row_start, pair_j):
    """Write each row's partners into pair_j[row_start[i]:row_start[i+1]], sorted by j."""
    for i in prange(position.shape[0]):
        start = row_start[i]
        row = pair_j[start:row_start[i + 1]]
        _visit_candidates(i, position, radius, fixed, order, sorted_keys, cell_size, nx, ny, length, width,
                          skin, keys, row, True)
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



@jit_parallel
def compute_pair_forces(position, velocity, omega, radius, inv_mass, row_start, pair_j, spring,
                        length, width, dt, k_n, k_t, zeta, friction, pair_force, pair_lever, pair_overlap):
    """Contact force of every listed pair (linear spring-dashpot + Cundall-Strack, see contact_laws).

    position, velocity, omega (N, 3); radius, inv_mass (N,) (inv_mass 0 for glued grains);
    spring (P, 3) updated in place; pair_force, pair_lever (P, 3) and pair_overlap (P,) written.
    n points from i to j; the relative velocity of the contact point is
    v_ij = v_i - v_j + (r_i omega_i + r_j omega_j) x n, closing speed = v_ij . n.
    Returns the number of pairs in contact.
    """
    n_rows = row_start.shape[0] - 1
    for i in prange(n_rows):
        for p in range(row_start[i], row_start[i + 1]):
            j = pair_j[p]
            dx = minimum_image(position[j, 0] - position[i, 0], length)
            dy = minimum_image(position[j, 1] - position[i, 1], width)
            dz = position[j, 2] - position[i, 2]
            r_sum = radius[i] + radius[j]
            dist2 = dx * dx + dy * dy + dz * dz
            if dist2 >= r_sum * r_sum:
                spring[p, 0] = 0.0
                spring[p, 1] = 0.0
                spring[p, 2] = 0.0
                pair_force[p, 0] = 0.0
                pair_force[p, 1] = 0.0
                pair_force[p, 2] = 0.0
                pair_lever[p, 0] = 0.0
                pair_lever[p, 1] = 0.0
                pair_lever[p, 2] = 0.0
                pair_overlap[p] = 0.0
                continue
            dist = math.sqrt(dist2)
            nx = dx / dist
            ny = dy / dist
            nz = dz / dist
            overlap = r_sum - dist
            reduced_mass = 1.0 / (inv_mass[i] + inv_mass[j])
            # relative velocity of the contact point
            wx = radius[i] * omega[i, 0] + radius[j] * omega[j, 0]
            wy = radius[i] * omega[i, 1] + radius[j] * omega[j, 1]
            wz = radius[i] * omega[i, 2] + radius[j] * omega[j, 2]
            vx = velocity[i, 0] - velocity[j, 0] + (wy * nz - wz * ny)
            vy = velocity[i, 1] - velocity[j, 1] + (wz * nx - wx * nz)
            vz = velocity[i, 2] - velocity[j, 2] + (wx * ny - wy * nx)
            closing = vx * nx + vy * ny + vz * nz
            fn = normal_force(overlap, closing, k_n, zeta, reduced_mass)
            gamma_t = 2.0 * zeta * math.sqrt(k_t * reduced_mass)
            cap = friction * fn if fn > 0.0 else 0.0
            ftx, fty, ftz, sx, sy, sz = tangential_force(
                spring[p, 0], spring[p, 1], spring[p, 2], vx - closing * nx, vy - closing * ny,
                vz - closing * nz, nx, ny, nz, dt, k_t, gamma_t, cap)
            spring[p, 0] = sx
            spring[p, 1] = sy
            spring[p, 2] = sz
            pair_force[p, 0] = -fn * nx + ftx
            pair_force[p, 1] = -fn * ny + fty
            pair_force[p, 2] = -fn * nz + ftz
            pair_lever[p, 0] = ny * ftz - nz * fty
            pair_lever[p, 1] = nz * ftx - nx * ftz
            pair_lever[p, 2] = nx * fty - ny * ftx
            pair_overlap[p] = overlap


@jit_parallel
def gather_pair_forces(radius, row_start, col_start, col_pair, pair_force, pair_lever, force, torque):
    """force[i] = sum of pair forces on i, torque[i] likewise (partners < i first, then partners > i).

    Overwrites force and torque (N, 3); each iteration writes only grain i's slot.
    """
    n = radius.shape[0]
    for i in prange(n):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        tx = 0.0
        ty = 0.0
        tz = 0.0
        for q in range(col_start[i], col_start[i + 1]):
            p = col_pair[q]
            fx -= pair_force[p, 0]
            fy -= pair_force[p, 1]
            fz -= pair_force[p, 2]
            tx += pair_lever[p, 0]
            ty += pair_lever[p, 1]
            tz += pair_lever[p, 2]
        for p in range(row_start[i], row_start[i + 1]):
            fx += pair_force[p, 0]
            fy += pair_force[p, 1]
            fz += pair_force[p, 2]
            tx += pair_lever[p, 0]
            ty += pair_lever[p, 1]
            tz += pair_lever[p, 2]
        r = radius[i]
        force[i, 0] = fx
        force[i, 1] = fy
        force[i, 2] = fz
        torque[i, 0] = r * tx
        torque[i, 1] = r * ty
        torque[i, 2] = r * tz


def baseline_build(nl, state):
    """NeighborList.build of issue 2 with the cell geometry and old list of ``nl``; returns the new
    (row_start, pair_j, spring, col_start, col_pair)."""
    n = state.n
    pos = state.position
    compute_cell_keys(pos, nl.cell_size, nl.nx, nl.ny, nl.length, nl.width, nl.keys)
    order = np.argsort(nl.keys, kind="stable")
    sorted_keys = nl.keys[order]
    row_count = np.zeros(n, dtype=np.int64)
    count_pairs(pos, state.radius, state.fixed, order, sorted_keys, nl.cell_size, nl.nx, nl.ny,
                nl.length, nl.width, nl.skin, nl.keys, row_count)
    row_start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(row_count, out=row_start[1:])
    pair_j = np.zeros(int(row_start[-1]), dtype=np.int64)
    fill_pairs(pos, state.radius, state.fixed, order, sorted_keys, nl.cell_size, nl.nx, nl.ny,
               nl.length, nl.width, nl.skin, nl.keys, row_start, pair_j)
    spring = np.zeros((pair_j.shape[0], 3))
    transfer_history(nl.row_start, nl.pair_j, nl.spring, row_start, pair_j, spring)
    col_start = np.zeros(n + 1, dtype=np.int64)
    col_pair = np.zeros(pair_j.shape[0], dtype=np.int64)
    build_transpose(n, row_start, pair_j, col_start, col_pair)
    return row_start, pair_j, spring, col_start, col_pair


class BaselineStepper:
    """Advances a dem_throughput ``Agitated`` bed with the issue-2 neighbour build and contact passes (the
    integrator, wall and drag kernels are today's, which that commit shared)."""

    def __init__(self, agitated):
        from demcouple.dem import integrators, walls
        self.ag, self.integrators, self.walls = agitated, integrators, walls
        self.rebuild()

    def rebuild(self):
        sy = self.ag.system
        nl = sy.neighbors
        self.row_start, self.pair_j, self.spring, self.col_start, self.col_pair = baseline_build(self, sy.state)
        self.pair_force = np.zeros((self.pair_j.shape[0], 3))
        self.pair_lever = np.zeros((self.pair_j.shape[0], 3))
        self.pair_overlap = np.zeros(self.pair_j.shape[0])
        nl.reference[:] = sy.state.position
        nl.n_builds += 1

    # NeighborList attributes read by baseline_build
    def __getattr__(self, name):
        return getattr(self.ag.system.neighbors, name)

    def step(self, n):
        ag = self.ag
        sy = ag.system
        s, c = sy.state, sy.contacts
        box = s.box
        for _ in range(n):
            self.integrators.kick_drift(s.position, s.velocity, s.omega, s.force, s.torque, s.mass, s.inv_mass,
                                        s.inv_inertia, s.fixed, sy.gravity, sy.dt, box.length, box.width,
                                        box.height, s.radius, sy.velocity_predicted, sy.omega_predicted)
            if sy.neighbors.needs_rebuild(s):
                self.rebuild()
            compute_pair_forces(s.position, sy.velocity_predicted, sy.omega_predicted, s.radius, s.inv_mass,
                                self.row_start, self.pair_j, self.spring, box.length, box.width, sy.dt,
                                c.stiffness, c.tangential_stiffness, c.zeta, c.friction, self.pair_force,
                                self.pair_lever, self.pair_overlap)
            gather_pair_forces(s.radius, self.row_start, self.col_start, self.col_pair, self.pair_force,
                               self.pair_lever, s.force, s.torque)
            self.walls.add_bottom_wall_forces(s.position, sy.velocity_predicted, sy.omega_predicted, s.radius,
                                              s.inv_mass, s.fixed, sy.wall_spring, sy.dt, c.stiffness,
                                              c.tangential_stiffness, c.zeta, c.friction, s.force, s.torque,
                                              sy.wall_overlap)
            ag.drag(s)
            self.integrators.kick(s.velocity, s.omega, s.force, s.torque, s.mass, s.inv_mass, s.inv_inertia,
                                  s.fixed, sy.gravity, sy.dt)
