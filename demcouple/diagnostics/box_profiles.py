"""On-the-fly height profiles on boxes, summed every ``run.profile_every`` DEM steps (read-only on the state).

Why: the local momentum balance dP_zi/dz = rho_p phi <a_i> (issue 4) is carried, in and above the bed surface,
by collisions that last t_c ~ 0.02 sqrt(d/g~); snapshots every 0.1 time units sample them too sparsely to test
it to 3 % (docs/postprocess.md, "Known limits"). Here the box moments are summed at (almost) every step and
written as interval means to run.h5, group ``/profiles_onthefly`` (layout: ARCHITECTURE.md, io/hdf5.py).

Boxes [e_k, e_k+1), heights dz_k, cover the whole domain 0 <= z <= domain.height (no grain is ever outside):
``run.profile_dz`` (default 0.05 d, the paper's box height where phi >~ 0.1) from the bottom wall up to
``domain.bed_height_estimate + run.profile_fine_height``, then heights growing by ``run.profile_stretch`` per
box (the rule of the fluid grid, ``fluid.grid.make_grid``).

Equations (paper supplement Eqs. S5-S7; bed area Delta; one sample = the state at the end of a DEM step; the
written value is the mean over the n samples of an output interval, < . >):

  count          = < sum_{i in k} 1 >                                     grain centres in box k
  phi            = < sum_{i in k} V_i > / (Delta dz_k)                     centre delta (Eq. S6)
  phi_slice      = < sum_i V_i^(k) > / (Delta dz_k)                        exact volume of sphere i inside box k
  rho_phi_v<c>   = < sum_{i in k} m_i v_ic > / (Delta dz_k)                c = x, z
  rho_phi_v<cd>  = < sum_{i in k} m_i v_ic v_id > / (Delta dz_k)           cd = xx, zz, zx
  P_con_<ab>     = < sum_pairs b_a F_b w_k > / (Delta dz_k)                line kernel (Eq. S7), ab = xx, zz, zx, xz
        b = x^i - x^j (periodic image), F = force on i by j, w_k = |[z^j, z^i] in box k| / |b_z| (the fraction
        of the branch line inside box k; 1 in the box of a horizontal branch). A bottom-wall contact of a mobile
        grain counts as a pair with the wall: b = (0, 0, z^i), F = the wall force (contact force minus the pair
        forces on i), so the contact identity below holds down to z = 0.
  f_<c>          = < sum_{i in k} m_i a_ic > / (Delta dz_k)                non-contact force density rho_p phi <a_c>
        mobile grains: m_i a_i = m_i g + F^d_i - m_a,i (v_i - v_i^-)/dt, F^d the drag, m_a = C_a rho_f V_i (0 when
        added mass is off), v^- the velocity before the step: with the added-mass force as in diagnostics/dissipation.py the
        step is m_i (v_i - v_i^-)/dt = Fbar^c_i + m_i a_i exactly (Fbar^c: mean of the contact forces at the two
        ends of the step); glued grains: a_i = -F^c_i/m_i (they do not move: the glue holds them)
  f_am_<c>       = the added-mass part alone, -< sum_{i in k} m_a,i (v_ic - v_ic^-)/dt > / (Delta dz_k)
  load_<c>       = -(1/Delta) < sum_{i above box k} m_i a_ic + sum_{i in k} m_i a_ic (z^i - e_k)/dz_k >
        = the box average over z of -int_z^top rho_p phi <a_c> dz' (exact per grain centre); load_am_<c> the same
        for the added-mass part
  contact_power  = < sum_{i in k} F^c_(x v_z) > / (Delta dz_k),  F_(x v_z) = (F_x v_z + F_z v_x)/2 (Eq. 2)
  fluid_power    = the same with the fluid force F^d - m_a dv/dt (mobile grains)

  momentum_above_<c> = instantaneous (at the row's t, not a mean): box average over z of (1/Delta) sum_{z^i > z}
        m_i v_ic, the momentum Pi_c above the box (written with each row)

Steady momentum balance, box form (docs/postprocess.md): P_zc = load_c in every box, with
P_zc = P_con_zc + rho_phi_vzv<c> - rho_phi_vz rho_phi_v<c> / phi (time means; rho_p phi = phi since m = rho_p V).
Over a finite window [t0, t1] the exact balance is P_con_zc + rho_phi_vzv<c> - load_c = (Pi_c(t1) - Pi_c(t0)) /
(t1 - t0) (up to O(dt) terms of the time stepping and the sampling every k steps): the steady form misses the
change of the momentum above z and the mean vertical mass flux rho_phi_vz, both boundary terms ~ 1/(t1 - t0).
The contact part of it is an identity per sample: for a pair the grains above z carry F - F = 0 unless z lies
between z^j and z^i, where the box average of the sum is F_c times the fraction of the box the line crosses,
which is what b_z F_c w_k / dz_k gives. The kinetic part is the momentum that grains carry across z.
y components are not summed (zero on average by symmetry; quasi-2D slabs do not move in y).
"""
from __future__ import annotations

import math

import numpy as np

from demcouple._jit import jit
from demcouple.coupling.averaging import find_cell
from demcouple.diagnostics.dissipation import added_mass_force, symmetric_power
from demcouple.dem.periodic import minimum_image
from demcouple.fluid.grid import make_grid
from demcouple.schedules import Callback, IterationInterval, TimeInterval

# columns of the raw sums (ProfileSums.sums[box, column])
(COUNT, VOL, SLICE, MVX, MVZ, MVXX, MVZZ, MVZX, CXX, CZZ, CZX, CXZ, FX, FZ, AMX, AMZ, FXF, FZF, AMXF, AMZF,
 PC, PD) = range(22)
N_SUMS = 22


# ---------------------------------------------------------------------------------------------- small laws
@jit
def segment_share(lo, hi, z_lo, z_hi):
    """Length of the segment [z_lo, z_hi] inside the box [lo, hi] [d]."""
    a = max(z_lo, lo)
    b = min(z_hi, hi)
    return b - a if b > a else 0.0


@jit
def cap_volume(plane, zc, r):
    """Volume of the sphere (centre height zc, radius r) below the plane z = plane: pi h^2 (3 r - h)/3 [d^3]."""
    h = plane - (zc - r)
    if h <= 0.0:
        return 0.0
    h = min(2.0 * r, h)
    return math.pi * h * h * (3.0 * r - h) / 3.0


@jit
def add_branch_line(edges, z_i, z_j, bx, bz, fx, fz, sums):
    """Line kernel of one contact: b_a F_b times the fraction of the branch line [z_j, z_i] in each box."""
    z_lo = min(z_j, z_i)
    z_hi = max(z_i, z_j)
    span = z_hi - z_lo
    if span <= 1e-12:  # horizontal branch: all of it in the box holding it
        k = find_cell(edges, z_i)
        sums[k, CXX] += bx * fx
        sums[k, CZZ] += bz * fz
        sums[k, CZX] += bz * fx
        sums[k, CXZ] += bx * fz
        return
    cxx = bx * fx / span
    czz = bz * fz / span
    czx = bz * fx / span
    cxz = bx * fz / span
    for k in range(find_cell(edges, z_lo), find_cell(edges, z_hi) + 1):
        w = segment_share(edges[k], edges[k + 1], z_lo, z_hi)  # times 1/span above
        sums[k, CXX] += w * cxx
        sums[k, CZZ] += w * czz
        sums[k, CZX] += w * czx
        sums[k, CXZ] += w * cxz


# ---------------------------------------------------------------------------------------------- the loop
@jit
def accumulate_profile_sums(edges, position, velocity, velocity_before, contact_force, fluid_force,
                            mass, radius, added_mass, fixed, gravity, dt, row_start, pair_j, pair_force, pair_overlap,
                            length, wall_overlap, pair_sum, sums):
    """Add one sample to ``sums`` (n_boxes, N_SUMS) (module docstring; serial scatter).

    edges (n_boxes + 1,) (box lookup: ``averaging.find_cell``, O(1) in the uniform fine layer);
    position, velocity, velocity_before, contact_force (walls included), fluid_force (drag) (N, 3); mass, radius,
    added_mass (C_a rho_f V, 0 for glued grains), wall_overlap (N,); fixed (N,) uint8; gravity (3,) [g~];
    the Verlet list in CSR form (row_start, pair_j) with pair_force (P, 3) on the row grain and pair_overlap (P,)
    (> 0: touching); length: the x period. pair_sum (N, 3) is scratch (the pair forces on each grain).
    """
    n = position.shape[0]
    for i in range(n):
        pair_sum[i, 0] = 0.0
        pair_sum[i, 1] = 0.0
        pair_sum[i, 2] = 0.0
    for i in range(n):
        for p in range(row_start[i], row_start[i + 1]):
            if pair_overlap[p] <= 0.0:
                continue
            j = pair_j[p]
            fx = pair_force[p, 0]
            fz = pair_force[p, 2]
            for c in range(3):
                pair_sum[i, c] += pair_force[p, c]
                pair_sum[j, c] -= pair_force[p, c]
            bx = minimum_image(position[i, 0] - position[j, 0], length)
            bz = position[i, 2] - position[j, 2]
            add_branch_line(edges, position[i, 2], position[j, 2], bx, bz, fx, fz, sums)
    for i in range(n):
        z = position[i, 2]
        if fixed[i] == 0 and wall_overlap[i] > 0.0:  # the bottom wall as a contact partner at z = 0
            add_branch_line(edges, z, 0.0, 0.0, z, contact_force[i, 0] - pair_sum[i, 0],
                            contact_force[i, 2] - pair_sum[i, 2], sums)
        k = find_cell(edges, z)
        frac = (z - edges[k]) / (edges[k + 1] - edges[k])
        frac = 0.0 if frac < 0.0 else (min(frac, 1.0))
        m = mass[i]
        r = radius[i]
        vx = velocity[i, 0]
        vz = velocity[i, 2]
        sums[k, COUNT] += 1.0
        sums[k, VOL] += 4.0 / 3.0 * math.pi * r * r * r
        sums[k, MVX] += m * vx
        sums[k, MVZ] += m * vz
        sums[k, MVXX] += m * vx * vx
        sums[k, MVZZ] += m * vz * vz
        sums[k, MVZX] += m * vz * vx
        if fixed[i] != 0:
            fax = -contact_force[i, 0]
            faz = -contact_force[i, 2]
            amx = 0.0
            amz = 0.0
        else:
            amx = added_mass_force(added_mass[i], vx, velocity_before[i, 0], dt)
            amz = added_mass_force(added_mass[i], vz, velocity_before[i, 2], dt)
            fdx = fluid_force[i, 0] + amx
            fdz = fluid_force[i, 2] + amz
            fax = m * gravity[0] + fdx
            faz = m * gravity[2] + fdz
            sums[k, PC] += symmetric_power(contact_force[i, 0], contact_force[i, 2], vx, vz)
            sums[k, PD] += symmetric_power(fdx, fdz, vx, vz)
        sums[k, FX] += fax
        sums[k, FZ] += faz
        sums[k, FXF] += fax * frac
        sums[k, FZF] += faz * frac
        sums[k, AMX] += amx
        sums[k, AMZ] += amz
        sums[k, AMXF] += amx * frac
        sums[k, AMZF] += amz * frac
        k0 = find_cell(edges, z - r)
        below = cap_volume(edges[k0], z, r)  # 0 unless the sphere reaches below the bottom edge (wall overlap)
        for kk in range(k0, find_cell(edges, z + r) + 1):
            above = cap_volume(edges[kk + 1], z, r)
            sums[kk, SLICE] += above - below
            below = above


# ---------------------------------------------------------------------------------------------- the plug-in
def profile_edges(scene) -> np.ndarray:
    """Box edges [d] of a scene: ``run.profile_dz`` up to the bed estimate + ``run.profile_fine_height``, then
    heights growing by ``run.profile_stretch``, up to ``domain.height`` (module docstring)."""
    rc, dm = scene.run, scene.domain
    top = float(dm.height)
    return make_grid(top, rc.profile_dz, min(top, float(dm.bed_height_estimate) + rc.profile_fine_height),
                     rc.profile_stretch)


def interval_means(sums: np.ndarray, n_samples: int, edges: np.ndarray, area: float) -> dict[str, np.ndarray]:
    """The written fields (names and units: io/hdf5.py ``PROFILE_FIELDS``) from raw sums over n samples."""
    dz = np.diff(edges)
    n = max(int(n_samples), 1)
    dens = 1.0 / (n * area * dz)

    def load(col, frac_col):  # -(1/Delta) [sum above the box + the fraction-weighted sum in it]
        above = np.concatenate([np.cumsum(sums[::-1, col])[::-1][1:], [0.0]])
        return -(above + sums[:, frac_col]) / (n * area)

    return {
        "count": sums[:, COUNT] / n, "phi": sums[:, VOL] * dens, "phi_slice": sums[:, SLICE] * dens,
        "rho_phi_vx": sums[:, MVX] * dens, "rho_phi_vz": sums[:, MVZ] * dens, "rho_phi_vxvx": sums[:, MVXX] * dens,
        "rho_phi_vzvz": sums[:, MVZZ] * dens, "rho_phi_vzvx": sums[:, MVZX] * dens,
        "P_con_xx": sums[:, CXX] * dens, "P_con_zz": sums[:, CZZ] * dens, "P_con_zx": sums[:, CZX] * dens,
        "P_con_xz": sums[:, CXZ] * dens, "f_x": sums[:, FX] * dens, "f_z": sums[:, FZ] * dens,
        "f_am_x": sums[:, AMX] * dens, "f_am_z": sums[:, AMZ] * dens,
        "load_x": load(FX, FXF), "load_z": load(FZ, FZF), "load_am_x": load(AMX, AMXF), "load_am_z": load(AMZ, AMZF),
        "contact_power": sums[:, PC] * dens, "fluid_power": sums[:, PD] * dens,
    }


def momentum_above(edges: np.ndarray, z: np.ndarray, momentum: np.ndarray, area: float) -> dict[str, np.ndarray]:
    """Instantaneous Pi_c = box average over z of (1/Delta) sum_{z^i > z} m_i v_ic, c = x, z (the momentum whose
    change closes the balance of a finite window: <P_zc + ...> - load_c = (Pi_c(t1) - Pi_c(t0))/(t1 - t0),
    module docstring). z (N,), momentum (N, 3) = m v."""
    nb = edges.size - 1
    k = np.clip(np.searchsorted(edges, z, side="right") - 1, 0, nb - 1)
    frac = np.clip((z - edges[k]) / (edges[k + 1] - edges[k]), 0.0, 1.0)
    out = {}
    for c, name in ((0, "momentum_above_x"), (2, "momentum_above_z")):
        per_box = np.bincount(k, weights=momentum[:, c], minlength=nb)
        above = np.concatenate([np.cumsum(per_box[::-1])[::-1][1:], [0.0]])
        out[name] = (above + np.bincount(k, weights=momentum[:, c] * frac, minlength=nb)) / area
    return out


class ProfileSums:
    """Accumulates the box sums every ``every`` DEM steps and writes interval means at ``interval``.

    A plug-in of ``Simulation`` with two schedules (demcouple/schedules.py): ``sample_schedule``
    (``IterationInterval(every, offset=1)``: ``add_sample(sim)`` inside each DEM step, before the step counter
    moves on) and ``schedule`` (``TimeInterval(interval)``: ``write_row(sim)`` with the other outputs);
    ``callbacks()`` gives both as ``Callback``s. ``accumulate(sim)`` / ``write_due(sim)`` are the same with the
    schedule looked at first. ``state_dict`` / ``load_state_dict`` for checkpoints (the partial interval and
    the row schedule's next time are kept there, so a resumed run writes the same rows as an uninterrupted
    one). A tail shorter than an interval at the end of a run is not written (it stays in the final checkpoint
    and continues on resume).
    """

    def __init__(self, edges, area: float, every: int, interval: float, n_particles: int, dt: float):
        self.edges = np.ascontiguousarray(edges, dtype=np.float64)
        self.area = float(area)
        self.every = int(every)
        self.interval = float(interval)
        self.dt = float(dt)
        self.sums = np.zeros((self.edges.size - 1, N_SUMS))
        self.n_samples = 0
        self.t_start = 0.0
        self.schedule = TimeInterval(self.interval)  # rows
        self.sample_schedule = IterationInterval(self.every, offset=1)  # samples, called before step += 1
        self.pair_sum = np.zeros((n_particles, 3))

    @classmethod
    def from_scene(cls, scene, state) -> ProfileSums | None:
        """The plug-in of a scene, or None when ``run.profile_every`` or ``run.profile_interval`` is 0."""
        rc = scene.run
        if rc.profile_every <= 0 or rc.profile_interval <= 0:
            return None
        return cls(profile_edges(scene), scene.domain.area, rc.profile_every, rc.profile_interval, state.n,
                   scene.dt)

    @property
    def n_boxes(self) -> int:
        return self.edges.size - 1

    def attributes(self) -> dict:
        """Group attributes of ``/profiles_onthefly`` (also checked on resume)."""
        return {"every": self.every, "interval": self.interval, "dt": self.dt, "area": self.area}

    def callbacks(self) -> tuple[Callback, Callback]:
        """(sampling inside the step, row writing with the outputs; the latter only while ``sim.writer``)."""
        # the methods are looked up at each call (a benchmark may wrap them with a timer)
        return (Callback(lambda sim: self.add_sample(sim), self.sample_schedule, name="profile_samples"),
                Callback(lambda sim: self.write_row(sim), self.schedule, name="profile_rows",
                         active=lambda sim: sim.writer is not None))

    def accumulate(self, sim) -> None:
        """Add the end-of-step state of ``sim`` (step ``sim.step + 1``) when that step is a multiple of every."""
        if self.sample_schedule(sim):
            self.add_sample(sim)

    def add_sample(self, sim) -> None:
        """Add the end-of-step state of ``sim`` to the box sums (reads ``sim``, changes only the sums)."""
        s, nl = sim.state, sim.dem.neighbors
        accumulate_profile_sums(self.edges, s.position, s.velocity, sim.velocity_before, s.force,
                                sim.fluid_force, s.mass, s.radius, sim.added_mass, s.fixed, sim.dem.gravity, sim.dt,
                                nl.row_start, nl.pair_j, nl.pair_force, nl.pair_overlap, s.box.length,
                                sim.dem.wall_overlap, self.pair_sum, self.sums)
        self.n_samples += 1

    def pop_means(self, time: float, state=None) -> dict:
        """The row for the interval ending at ``time`` (means, t_start, t, n_samples, and with ``state`` the
        instantaneous momentum_above_x, _z at ``time``); resets the sums."""
        row = interval_means(self.sums, self.n_samples, self.edges, self.area)
        row.update(t=float(time), t_start=self.t_start, n_samples=self.n_samples)
        if state is not None:
            row.update(momentum_above(self.edges, state.position[:, 2], state.mass[:, None] * state.velocity,
                                      self.area))
        self.sums[:] = 0.0
        self.n_samples = 0
        self.t_start = float(time)
        return row

    def write_due(self, sim) -> None:
        """Write a row to ``sim.writer`` at each multiple of ``interval`` (skipped while no sample was taken)."""
        if self.schedule(sim) and sim.writer is not None:
            self.write_row(sim)

    def write_row(self, sim) -> None:
        """Append the interval's row to ``sim.writer`` (none while no sample was taken: the interval restarts)."""
        if self.n_samples:
            sim.writer.append_profiles(self.pop_means(sim.time, sim.state))
        else:
            self.t_start = float(sim.time)

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"profile_sums": self.sums.copy(), "profile_edges": self.edges.copy(),
                "profile_counters": np.array([self.n_samples, self.t_start, self.schedule.next_time, self.every])}

    def load_state_dict(self, d: dict, time: float) -> None:
        """Restore the partial interval; a checkpoint without one (or with other boxes or cadence) restarts the
        interval at ``time`` (the next row then covers less than an interval: its n_samples and t_start say so)."""
        counters = d.get("profile_counters")
        edges = d.get("profile_edges")
        if (counters is None or edges is None or edges.shape != self.edges.shape
                or not np.array_equal(edges, self.edges) or int(counters[3]) != self.every):
            self.sums[:] = 0.0
            self.n_samples = 0
            self.t_start = float(time)
            # in place: the row Callback holds this schedule object
            self.schedule.next_time = TimeInterval(self.interval, start=time).next_time
            return
        self.sums[:] = d["profile_sums"]
        self.n_samples = int(counters[0])
        self.t_start = float(counters[1])
        self.schedule.next_time = float(counters[2])
