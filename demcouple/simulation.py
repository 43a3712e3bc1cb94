"""Simulation: owns the state, the clock, the fluid coupling and the order of operations (see ``run``)."""
from __future__ import annotations

import logging
import math
import time as _time
from pathlib import Path

import numpy as np

from demcouple import __version__
from demcouple.coupling.averaging import (deposit_to_cells, deposit_to_columns, interpolate_velocity,
                                          interpolate_velocity_xz)
from demcouple.diagnostics.bed_surface import DECORRELATION_TIME, ROW_FIELDS, bed_surface_from_rows  # noqa: F401
from demcouple.coupling.backends import FluidProfile, make_fluid_backend
from demcouple.coupling.fluid_forces import apply_drag
from demcouple.constants import ADDED_MASS_SOURCE_TIME
from demcouple.diagnostics.dissipation import added_mass_force, symmetric_power_sums
from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.io.hdf5 import TIMESERIES, RunFileWriter
from demcouple.io.summary import NULL_REASONS, write_summary_json
from demcouple.diagnostics.dissipation import energy_balance_residual
from demcouple.diagnostics.box_profiles import ProfileSums
from demcouple.schedules import TimeInterval, WallTimeInterval
from demcouple.state import Box, ParticleState
from demcouple.diagnostics.steady_averages import detect_steady_state, hold_steady_state, mean_with_error, relative_error_reached

log = logging.getLogger(__name__)

OVERLAP_WARNING = 0.05  # [d] overlaps above this are logged (issue 3: the maximum overlap must stay below 5 % d)
OVERLAP_ERROR = 0.2  # [d] overlaps above this mean the contacts are far too soft: stop with a clear error
STEADY_CHECK_INTERVAL = 5.0  # [sqrt(d/g~)] how often the steady-state detector looks at Q(t), M(t)
BED_SURFACE_FRACTION = 0.5  # provisional bed surface: highest height where phi >= this * max(phi)


class SimulationError(RuntimeError):
    """The run left the range the model covers (NaN, huge overlaps, grains escaping); outputs stay intact."""


def provisional_bed_surface(z_faces: np.ndarray, phi: np.ndarray) -> float:
    """Highest cell top where phi >= BED_SURFACE_FRACTION * max(phi) [d] (until z_r of issue 4 is used)."""
    if phi.size == 0 or not np.any(phi > 0.0):
        return 0.0
    dense = np.nonzero(phi >= BED_SURFACE_FRACTION * phi.max())[0]
    return float(z_faces[dense[-1] + 1])


def channel_mean_profile(channel, drag_force_density, tau: float) -> FluidProfile:
    """The x-average of an x–z ``ChannelProfile`` as a ``FluidProfile`` (for z_bed, run.h5 and VTK).

    u, l_m and φ are column means; τ_f(z) = τ − ∫_z^top f dz from the x-averaged steady momentum balance
    (drag_force_density (nx, n_cells) [ρp g~]; the dispersive stress of the mean flow is left out).
    """
    faces = channel.z
    drag = np.asarray(drag_force_density).mean(axis=0) * np.diff(faces)
    above = np.concatenate([np.cumsum(drag[::-1])[::-1][1:], [0.0]])  # drag above each cell's top
    tau_f = tau - above - 0.5 * drag
    return FluidProfile(z=faces.copy(), u=channel.u.mean(axis=0), l_m=channel.l_m.mean(axis=0), tau_f=tau_f,
                        phi=channel.phi.mean(axis=0), iterations=int(channel.iterations),
                        residual=float(channel.change))


def phi_histogram(z, radius, area, dz=0.25, top=None):
    """Centre-based volume fraction on a uniform grid (used when there is no fluid grid)."""
    top = float(np.max(z + radius)) + dz if top is None else top
    faces = np.arange(0.0, top + dz, dz)
    vol = (4.0 / 3.0) * math.pi * (radius * radius * radius)  # not radius**3 (state.py)
    hist, _ = np.histogram(z, bins=faces, weights=vol)
    return faces, hist / (area * dz)


class Simulation:
    """A coupled DEM-fluid run in a run folder.

    Attributes read by writers (which never modify them): ``time``, ``step``, ``state``, ``fluid_force``,
    ``fluid_profile``, ``contact_count()``.
    """

    def __init__(self, scene, state: ParticleState, run_dir, *, fluid="auto", progress=None):
        self.scene = scene
        self.state = state
        self.run_dir = Path(run_dir)
        self.dt = float(scene.dt)
        self.step = 0
        self.time = 0.0
        ph, nm = scene.physics, scene.numerics
        self.area = float(scene.domain.area)
        self.contacts = ContactParameters(scene.stiffness, scene.stiffness * nm.tangential_stiffness_ratio,
                                          ph.restitution, ph.friction)
        self.dem = DEMSystem(state, self.contacts, self.dt, np.array(ph.gravity_vector), nm.skin)
        self.fluid = make_fluid_backend(scene, self.run_dir) if fluid == "auto" else fluid
        self.coupling_interval = int(scene.fluid.coupling_interval)
        n = state.n
        self.fluid_force = np.zeros((n, 3))
        # for the every-step dissipation sums of Eq. (2) (diagnostics/dissipation.py): added mass C_a rho_f V per grain
        self.added_mass = np.where(state.fixed == 0, state.mass * scene.added_mass_ratio, 0.0)
        self.velocity_before = np.zeros((n, 3))
        self.dissipation_sums = [0.0, 0.0, 0]  # sum D^c Delta, sum D^d Delta, steps since the last sample
        self.profile_sums = ProfileSums.from_scene(scene, state)  # on-the-fly box profiles, None when off
        self.beta = np.zeros(n)
        self.u_at_grain = np.zeros(n)
        self.fluid_profile: FluidProfile | None = None  # the column (x-averaged for an x-z channel)
        # x-z channel (fluid.openfoam.dims = 2): nx columns; the flow the grains feel is fluid_velocity_xz
        self.n_columns = int(getattr(self.fluid, "nx", 1)) if self.fluid is not None else 1
        self.channel_profile = None  # last ChannelProfile of an x-z channel (outputs)
        self.fluid_velocity_xz: np.ndarray | None = None  # (nx, n_cells + 1) [sqrt(g~ d)]
        if self.fluid is not None:
            self.z_faces = np.ascontiguousarray(self.fluid.z_faces, dtype=np.float64)
            n_cells = self.z_faces.shape[0] - 1
            self.phi_sum = np.zeros((self.n_columns, n_cells))
            self.f_sum = np.zeros((self.n_columns, n_cells))
            self.b_sum = np.zeros((self.n_columns, n_cells))
            self.last_drag_force_density = np.zeros(n_cells)
            # added-mass reaction in the fluid's source (paper Eq. S1: f_x = drag + added mass): the grains'
            # x-velocity change summed over the coupling interval, deposited once per interval and smoothed
            # over ADDED_MASS_SOURCE_TIME (per-step collision spikes cut Q* 2-15x, ARCHITECTURE.md)
            self.feeds_added_mass = bool(np.any(self.added_mass > 0.0))
            self.velocity_change_x = np.zeros(n)
            self.added_mass_source = np.zeros((self.n_columns, n_cells))  # smoothed f_am [rho_p g~]
            self.added_mass_source_time = ADDED_MASS_SOURCE_TIME
            self.last_added_mass_force_density = np.zeros(n_cells)
        else:
            self.z_faces = None
        self.n_accumulated = 0
        self.last_boundary_step = -1
        self.stop_requested: str | None = None
        self.progress = progress
        self.series = {name: [] for name in TIMESERIES}  # all samples of this run (for steady-state tests)
        self._pending = {name: [] for name in TIMESERIES}  # not yet in run.h5
        self.steady = None
        self.t_steady: float | None = None
        self.steady_check_passed: bool | None = None  # the latest detector check itself (before the hold rule)
        self.steady_checked_samples = 0  # record length at that check
        self.writer: RunFileWriter | None = None
        self.vtk = None
        self.timeseries_schedule = TimeInterval(scene.run.timeseries_interval)
        self.snapshot_schedule = TimeInterval(scene.run.snapshot_interval)
        self.fluid_schedule = TimeInterval(scene.run.fluid_output_interval)
        self.steady_schedule = TimeInterval(STEADY_CHECK_INTERVAL, start=0.0)
        self.checkpoint_schedule = WallTimeInterval(scene.run.checkpoint_interval)
        self.wall_start = _time.monotonic()
        self.wall_elapsed_before = 0.0  # wall time of earlier segments of a resumed run
        self.fluid_seconds = 0.0
        self.coupling_seconds = 0.0
        self.dem_seconds = 0.0
        self.warned = set()
        # highest grain top z + r seen at the time-series samples [d] (summary.json z_max_reached)
        self.z_max_reached = float(np.max(state.position[:, 2] + state.radius)) if n else 0.0

    # ------------------------------------------------------------------ outputs
    def open_outputs(self, counts: dict | None = None) -> None:
        """Create (or, on resume, reopen and truncate) run.h5 and the VTK series."""
        from demcouple.io.vtk import VTKWriter

        s = self.state
        self.writer = RunFileWriter(self.run_dir / "run.h5", scene_toml=self.scene.to_toml(),
                                    scene_json=self.scene.to_json(), code_version=__version__, radius=s.radius,
                                    mass=s.mass, fixed=s.fixed, z_faces=self.z_faces, counts=counts,
                                    profiles=None if self.profile_sums is None else
                                    {"edges": self.profile_sums.edges, "attrs": self.profile_sums.attributes()})
        if self.scene.run.vtk_interval > 0:
            # on resume keep the frames written up to the checkpoint time (the time itself included)
            self.vtk = VTKWriter(self.run_dir, self.scene.run.vtk_interval,
                                 resume_time=self.time + 0.5 * self.dt if counts is not None else None)

    def contact_count(self) -> np.ndarray:
        return self.dem.contact_count()

    # ------------------------------------------------------------------ fluid coupling
    def _deposit(self) -> None:
        s = self.state
        if self.n_columns == 1:
            deposit_to_cells(s.position[:, 2], s.radius, self.fluid_force[:, 0], self.beta, self.z_faces,
                             self.area, self.phi_sum[0], self.f_sum[0], self.b_sum[0])
        else:
            deposit_to_columns(s.position[:, 0], s.position[:, 2], s.radius, self.fluid_force[:, 0], self.beta,
                               self.z_faces, s.box.length, self.area, self.phi_sum, self.f_sum, self.b_sum)
        self.n_accumulated += 1

    def _update_added_mass_source(self, n_steps: int) -> None:
        """Smoothed added-mass reaction f_am (n_columns, n_cells) [rho_p g~] of the fluid's source.

        Per grain the interval mean of the added-mass force, -m_a (v_x(end) - v_x(start))/(n_steps dt), is
        deposited once by sphere-slice shares like the drag (averaging.py), and f_am relaxes toward it with the
        weight min(1, n_steps dt / added_mass_source_time) (0 = no smoothing). In steady transport its time
        mean is -eps dP^kin_zx/dz (eps = C_a/s), which removes the (1 + C_a/s) factor of the kinetic stress
        from the steady stress balance; the smoothing keeps one collision's momentum change (an O(Theta)
        jump of tau_f across the grain within one interval) out of the instantaneous profile.
        """
        s = self.state
        force = np.zeros(s.n)
        force[:] = added_mass_force(self.added_mass, self.velocity_change_x, 0.0, n_steps * self.dt)
        interval = np.zeros_like(self.added_mass_source)
        scratch_phi, scratch_b = np.zeros_like(interval), np.zeros_like(interval)
        no_beta = np.zeros(s.n)
        if self.n_columns == 1:
            deposit_to_cells(s.position[:, 2], s.radius, force, no_beta, self.z_faces, self.area, scratch_phi[0],
                             interval[0], scratch_b[0])
        else:
            deposit_to_columns(s.position[:, 0], s.position[:, 2], s.radius, force, no_beta, self.z_faces,
                               s.box.length, self.area, scratch_phi, interval, scratch_b)
        span = self.added_mass_source_time
        weight = 1.0 if span <= 0.0 else min(1.0, n_steps * self.dt / span)
        self.added_mass_source += weight * (interval - self.added_mass_source)
        self.velocity_change_x[:] = 0.0

    def solve_fluid(self) -> None:
        """Average the accumulated phi, f, B over the interval and recompute the fluid profile."""
        t0 = _time.perf_counter()
        if self.n_accumulated == 0:  # first solve: the bed at rest, Stokes drag coefficients
            s = self.state
            self.beta[:] = 0.0
            vel = np.zeros_like(s.velocity)
            apply_drag(vel, s.radius, s.inv_mass, np.ones_like(s.fixed), np.zeros(s.n), self.scene.physics.rho_f,
                       self.scene.physics.nu, self.scene.physics.drag_c_inf, self.scene.physics.drag_re_c,
                       self.dt, np.zeros_like(s.velocity), self.beta)
            self.fluid_force[:] = 0.0
            self._deposit()
        elif self.feeds_added_mass:
            self._update_added_mass_source(self.n_accumulated)
        k = 1.0 / self.n_accumulated
        phi, f, b = self.phi_sum * k, self.f_sum * k, self.b_sum * k
        source = f + self.added_mass_source if self.feeds_added_mass else f  # f_x of Eq. S1 [rho_p g~]
        t1 = _time.perf_counter()
        if self.n_columns == 1:
            self.fluid_profile = self.fluid.solve(phi[0], source[0], b[0])
        else:
            self.channel_profile = self.fluid.solve_2d(phi, source, b)
            self.fluid_velocity_xz = np.ascontiguousarray(self.channel_profile.u)
            self.fluid_profile = channel_mean_profile(self.channel_profile, source, self.scene.physics.tau)
        self.fluid_seconds += _time.perf_counter() - t1
        self.last_drag_force_density = f.mean(axis=0)
        if self.feeds_added_mass:
            self.last_added_mass_force_density = self.added_mass_source.mean(axis=0)
        self.phi_sum[:] = 0.0
        self.f_sum[:] = 0.0
        self.b_sum[:] = 0.0
        self.n_accumulated = 0
        self.coupling_seconds += t1 - t0
        u = self.fluid_profile.u
        if not np.all(np.isfinite(u)):
            raise SimulationError("fluid solver returned a non-finite velocity profile")

    def _apply_fluid_forces(self) -> None:
        s, ph = self.state, self.scene.physics
        if self.n_columns == 1:
            interpolate_velocity(s.position[:, 2], self.z_faces, self.fluid_profile.u, self.u_at_grain)
        else:  # x-z channel: u(x, z); the vertical velocity w is left out of the drag (|w| << u, docs)
            interpolate_velocity_xz(s.position[:, 0], s.position[:, 2], self.z_faces, self.fluid_velocity_xz,
                                    s.box.length, self.u_at_grain)
        apply_drag(s.velocity, s.radius, s.inv_mass, s.fixed, self.u_at_grain, ph.rho_f, ph.nu, ph.drag_c_inf,
                   ph.drag_re_c, self.dt, self.fluid_force, self.beta)
        self._deposit()
        if self.feeds_added_mass:  # for the added-mass reaction (_update_added_mass_source)
            self.velocity_change_x += s.velocity[:, 0] - self.velocity_before[:, 0]

    # ------------------------------------------------------------------ diagnostics
    def bed_surface(self) -> float:
        if self.fluid_profile is not None:
            return provisional_bed_surface(self.z_faces, self.fluid_profile.phi)
        s = self.state
        faces, phi = phi_histogram(s.position[:, 2], s.radius, self.area)
        return provisional_bed_surface(faces, phi)

    def sample(self) -> dict[str, float]:
        """One row of the time series (read-only on the state)."""
        s = self.state
        mobile = s.fixed == 0
        momentum = float(np.sum(s.mass * s.velocity[:, 0])) / self.area
        z_bed = self.bed_surface()
        above = mobile & (s.position[:, 2] > z_bed)
        load = float(np.sum(s.mass[above])) / self.area
        sqrt_s = math.sqrt(self.scene.physics.s)
        dc, dd, n_steps = self.dissipation_sums
        scale = 1.0 / (max(n_steps, 1) * self.area * sqrt_s)
        d_c, d_d = (dc * scale, dd * scale) if n_steps else (float("nan"), float("nan"))
        return {"t": self.time, "D_c_star": d_c, "D_d_star": d_d, "kinetic_energy": s.kinetic_energy(), "momentum_x_per_area": momentum,
                "n_contacts": float(self.dem.n_contacts()), "Q": momentum, "M": load, "Q_star": momentum / sqrt_s,
                "M_star": load, "max_overlap": self.dem.max_overlap(), "z_bed": z_bed,
                "n_top_grains": float(np.count_nonzero(s.position[:, 2] > s.box.height - 2.0))}

    def record_sample(self) -> None:
        row = self.sample()
        self.dissipation_sums = [0.0, 0.0, 0]
        for name, value in row.items():
            self.series[name].append(value)
            self._pending[name].append(value)
        if len(self._pending["t"]) >= 20:
            self.flush_samples()
        if row["max_overlap"] > OVERLAP_WARNING and "overlap" not in self.warned:
            self.warned.add("overlap")
            log.warning("t = %.2f: maximum overlap %.3f d exceeds %.2f d (contacts too soft for this flow; "
                        "raise numerics.stiffness)", self.time, row["max_overlap"], OVERLAP_WARNING)
        if row["n_top_grains"] > 0 and "top" not in self.warned:
            self.warned.add("top")
            log.warning("t = %.2f: grains within 2 d of the top wall (domain.height = %g): raise domain.height",
                        self.time, self.state.box.height)
        s = self.state
        self.z_max_reached = max(self.z_max_reached, float(np.max(s.position[:, 2] + s.radius)))
        if self.dem.top_wall_contacts > 0 and "top_contact" not in self.warned:
            self.warned.add("top_contact")
            log.warning("t = %.2f: a grain touched the top wall (domain.height = %g): this run is not clean "
                        "(summary.json clean = false); raise domain.height or omit it for the automatic height",
                        self.time, s.box.height)

    def flush_samples(self) -> None:
        if self.writer is not None and self._pending["t"]:
            self.writer.append_timeseries(self._pending)
        self._pending = {name: [] for name in TIMESERIES}

    def write_snapshot(self) -> None:
        s, nl = self.state, self.dem.neighbors
        touching = np.nonzero(nl.pair_overlap > 0.0)[0]
        pi = nl.pair_i()[touching]
        pj = nl.pair_j[touching]
        branch = s.position[pi] - s.position[pj]
        branch[:, 0] -= s.box.length * np.round(branch[:, 0] / s.box.length)
        if s.box.width > 0:
            branch[:, 1] -= s.box.width * np.round(branch[:, 1] / s.box.width)
        vectors = {"position": s.position, "velocity": s.velocity, "omega": s.omega, "contact_force": s.force,
                   "fluid_force": self.fluid_force}
        self.writer.append_snapshot(self.time, vectors, pi, pj, nl.pair_force[touching], branch)

    def update_steady_state(self) -> None:
        """Run the steady-state detector on the record so far; steady from the second passing check in a row,
        then steady for good (``statistics.hold_steady_state``: later checks may move t_s, a failed one is
        logged, not reported)."""
        t = np.asarray(self.series["t"])
        if t.size < 64 or t.size == self.steady_checked_samples:  # nothing new since the last check
            return
        self.steady_checked_samples = t.size
        current = detect_steady_state(t, [np.asarray(self.series["Q"]), np.asarray(self.series["M"])])
        before = self.t_steady
        self.steady = hold_steady_state(before, current, t, bool(self.steady_check_passed))
        self.t_steady = self.steady.t_steady if self.steady.steady else None
        if before is None and self.t_steady is not None:
            log.info("t = %.1f: steady state reached (from t_s = %.1f)", self.time, self.t_steady)
        elif before is not None and current.steady and current.t_steady != before:
            log.info("t = %.1f: steady-state start moved from t_s = %.1f to %.1f", self.time, before, self.t_steady)
        elif before is not None and not current.steady and self.steady_check_passed:
            log.info("t = %.1f: the steady-state test does not pass on the record so far; still reported steady "
                     "from t_s = %.1f (once steady, a run stays steady: docs/scene_reference.md)", self.time, before)
        self.steady_check_passed = current.steady

    def _outputs_due(self) -> None:
        if self.timeseries_schedule.is_due(self.time):
            self.record_sample()
        if self.writer is not None:
            if self.snapshot_schedule.is_due(self.time):
                self.write_snapshot()
            if self.fluid_profile is not None and self.fluid_schedule.is_due(self.time):
                self.writer.append_fluid(self.time, self.fluid_profile, self.last_drag_force_density)
            if self.profile_sums is not None:
                self.profile_sums.write_due(self)
        if self.vtk is not None and self.vtk.is_due(self.time):
            self.vtk.write(self)
        if self.steady_schedule.is_due(self.time):
            self.update_steady_state()

    # ------------------------------------------------------------------ checks
    def check_state(self) -> None:
        s = self.state
        if not (np.all(np.isfinite(s.velocity)) and np.all(np.isfinite(s.position))):
            raise SimulationError(
                f"t = {self.time:.4g}: non-finite grain velocities or positions (the time step is too large for "
                f"this scene or the flow is outside what the model covers); the outputs up to the last "
                f"checkpoint are intact")
        overlap = self.dem.max_overlap()
        if overlap > OVERLAP_ERROR:
            raise SimulationError(
                f"t = {self.time:.4g}: overlap {overlap:.3f} d exceeds {OVERLAP_ERROR} d: the contacts are far too "
                f"soft for this flow; raise numerics.stiffness (and let dt = \"auto\" follow)")
        below = np.count_nonzero(s.position[:, 2] < -1.0)
        if below:
            raise SimulationError(f"t = {self.time:.4g}: {below} grains fell through the bottom wall")

    # ------------------------------------------------------------------ main loop
    def should_stop(self, duration: float) -> str | None:
        if self.stop_requested:
            return self.stop_requested
        if self.time >= duration - 1e-9 * duration:
            return "duration"
        run = self.scene.run
        if run.max_wall_time > 0 and self.wall_seconds() >= run.max_wall_time:
            return "max_wall_time"
        if run.target_rel_error and self.t_steady is not None:
            t = np.asarray(self.series["t"])
            q = np.asarray(self.series["Q"])[t >= self.t_steady]
            if relative_error_reached(q, run.target_rel_error):
                return "target_rel_error"
        return None

    def wall_seconds(self) -> float:
        return self.wall_elapsed_before + (_time.monotonic() - self.wall_start)

    def run(self, duration: float | None = None, checkpoint=None) -> str:
        """Advance until ``duration`` (default scene.run.duration) or another stop rule; returns the reason.

        Order of operations::

            if step == 0: solve the fluid for the bed at rest; write the t = 0 outputs
            loop:
                at a coupling boundary (step % coupling_interval == 0):
                    average phi, f_x, B over the interval -> fluid backend -> new u(z)  (not at step 0)
                    (f_x = drag + the added-mass reaction -m_a dv_x/dt of the interval, the latter as a running
                     mean over ADDED_MASS_SOURCE_TIME: _update_added_mass_source)
                    (x-z channel: per column, -> solve_2d -> u(x, z); u(z) = its x-average for outputs)
                    check the state (NaN, overlaps); checkpoint if due (wall clock) or stopping
                    stop if t >= duration, wall time, target error reached, or a signal arrived
                DEM step:
                    1. v += dt/2 a; omega += dt/2 T/I; x += dt v  (wrap x, y; reflect at the top)
                    2. rebuild the Verlet list if a grain moved > skin/2
                    3. contact forces at the new positions (predicted end-of-step velocities)
                    4. v += dt/2 a; omega += dt/2 T/I
                    5. drag: implicit relaxation toward u(z_i); deposit phi, f_x, B shares on the fluid cells
                    6. every-step sums of D^c, D^d (diagnostics/dissipation.py); every run.profile_every steps the box
                       profiles of the momentum balance (diagnostics/box_profiles.py, plug-in ProfileSums)
                step += 1; t = step dt
                outputs due: time series sample, HDF5 snapshot, fluid profile, profile row, VTK frame,
                             steady-state test
            at exit: flush outputs, final checkpoint
        ``checkpoint`` is a callable(sim) that writes a checkpoint (io/checkpoint.py).
        """
        duration = self.scene.run.duration if duration is None else duration
        if self.step == 0 and self.last_boundary_step < 0:
            if self.fluid is not None:
                self.solve_fluid()
            self.last_boundary_step = 0
            self._outputs_due()
        elif self.step == self.last_boundary_step and self.should_stop(duration) == "duration":
            return "duration"  # resumed from the final checkpoint of a finished run: nothing to add
        n = self.coupling_interval
        last_report = _time.monotonic()
        last_step = self.step
        reason = None
        try:
            while True:
                if self.step % n == 0 and self.step != self.last_boundary_step:
                    if self.fluid is not None:
                        self.solve_fluid()
                    self.last_boundary_step = self.step
                    self.check_state()
                    reason = self.should_stop(duration)
                    if checkpoint is not None and (reason is not None or self.checkpoint_schedule.is_due()):
                        self.flush_samples()
                        checkpoint(self)
                    if reason is not None:
                        break
                    now = _time.monotonic()
                    if self.progress is not None and now - last_report > 0.25:
                        rate = (self.step - last_step) / (now - last_report)
                        self.progress.update(self.time, rate, self.steady, t_steady=self.t_steady)
                        last_report, last_step = now, self.step
                t0 = _time.perf_counter()
                np.copyto(self.velocity_before, self.state.velocity)
                self.dem.step_positions()
                self.dem.step_velocities()
                t1 = _time.perf_counter()
                self.dem_seconds += t1 - t0
                if self.fluid is not None:
                    self._apply_fluid_forces()
                    self.coupling_seconds += _time.perf_counter() - t1
                s = self.state
                dc, dd = symmetric_power_sums(s.force, self.fluid_force, s.velocity, self.velocity_before, s.fixed,
                                              self.added_mass, self.dt)
                self.dissipation_sums[0] += dc
                self.dissipation_sums[1] += dd
                self.dissipation_sums[2] += 1
                if self.profile_sums is not None:
                    self.profile_sums.accumulate(self)
                self.step += 1
                self.time = self.step * self.dt
                self._outputs_due()
        finally:
            self.flush_samples()
        if self.progress is not None:
            self.progress.update(self.time, None, self.steady, t_steady=self.t_steady)
        return reason

    # ------------------------------------------------------------------ results
    def summary(self, stop_reason: str | None = None) -> dict:
        """Steady-state averages with block-averaging errors, and the scene's numbers (summary.json)."""
        self.update_steady_state()
        t = np.asarray(self.series["t"])
        steady = self.t_steady is not None
        t_from = self.t_steady if steady else (t[-1] / 2 if t.size else 0.0)
        sel = t >= t_from
        out = {"s": self.scene.physics.s, "Ga": self.scene.physics.Ga, "Theta": self.scene.physics.Theta,
               "slope_deg": self.scene.physics.slope_deg, "steady": bool(steady),
               "t_steady": float(self.t_steady) if steady else None, "steady_from": float(t_from),
               "steady_final_check": self.steady_check_passed,
               "t_end": float(self.time), "steps": int(self.step), "dt": self.dt,
               "n_particles": int(self.state.n), "n_mobile": int(self.state.n_mobile),
               "fluid_backend": self.scene.fluid.backend, "stop_reason": stop_reason,
               "bed_surface_criterion": "provisional: z_bed = highest fluid-cell top with phi >= 0.5 max(phi); "
                                        "M counts mobile grains whose centre is above z_bed",
               "z_r": float("nan"),
               "wall_seconds": self.wall_seconds(), "dem_seconds": self.dem_seconds,
               "fluid_seconds": self.fluid_seconds, "coupling_seconds": self.coupling_seconds,
               "code_version": __version__,
               **self.top_wall_summary(),
               "units": {"Q_star": "Q/(rho_p d sqrt(s g~ d))", "M_star": "M/(rho_p d)", "vx_star": "v/sqrt(s g~ d)",
                         "t": "sqrt(d/g~)"}}
        reasons: dict[str, str] = {}  # why a number is not determined (summary.json: null + null_reasons)
        if self.steady_check_passed is None:
            reasons["steady_final_check"] = ("fewer than 64 time-series samples: the steady-state detector has "
                                             "not looked at this run (run longer)")
        if not steady:
            reasons["t_steady"] = (f"not steady by t = {self.time:.4g}: the averages are over t >= steady_from "
                                   "(the last half of the run)")
        for key, name in (("Q_star", "Q_star"), ("M_star", "M_star"), ("D_c_star", "D_c_star"),
                          ("D_d_star", "D_d_star")):
            x = np.asarray(self.series[name])[sel]
            ba = mean_with_error(x)  # diagnostics/steady_averages.py: the one estimator of the summary and postprocess
            n = int(np.count_nonzero(np.isfinite(x)))
            out[key], out[key + "_err"] = float(ba.mean), float(ba.std_error)
            # item 23: whether the blocking found a plateau, and the window's effective number of samples
            out[key + "_err_converged"] = bool(ba.converged)
            out[key + "_n_effective"] = float(n / ba.correlation_time) if n >= 2 else float("nan")
            if n >= 2 and not ba.converged and key in ("Q_star", "M_star"):
                log.warning("%s: the blocked error over t >= %.4g found no plateau (window too short to tell, "
                            "~%.0f independent samples): %s_err = %.2g is likely low (run longer)", name, t_from,
                            out[key + "_n_effective"], key, out[key + "_err"])
            if n == 1:
                reasons[key + "_err"] = f"one sample of {name} at t >= {t_from:.4g}: no error estimate (run longer)"
            elif n == 0:
                reasons[key] = reasons[key + "_err"] = (f"no sample of {name} at t >= {t_from:.4g} "
                                                        f"(t_end = {self.time:.4g}): run longer")
            if n < 2:
                reasons[key + "_n_effective"] = reasons[key + "_err"]
        self._bed_surface_from_profiles(out, t_from)
        if not math.isfinite(out["z_r"]):
            reasons["z_r"] = (f"z_r not determined: the on-the-fly profile rows from t = {t_from:.4g} to "
                              f"{self.time:.4g} are too few, or absent (run.profile_every / run.profile_interval "
                              "= 0), or show no maximum of P_zz d<v_x>/dz; M_star is the provisional "
                              "time-series rule (run longer)")
        # paper Eq. (2): Q* cos(alpha)/2 = D^c* + D^d*, from every-step sums; the formula postprocess uses too
        out["energy_balance_residual"] = energy_balance_residual(out["Q_star"], out["D_c_star"], out["D_d_star"],
                                                                 self.scene.physics.slope_deg)
        if not math.isfinite(out["energy_balance_residual"]):
            reasons["energy_balance_residual"] = (
                "Q* cos(alpha)/2 = 0 (no transport): the relative residual of Eq. (2) is undefined"
                if out["Q_star"] == 0 else "Q_star, D_c_star or D_d_star not determined")
        q, m = out["Q_star"], out["M_star"]
        out["vx_star"] = q / m if m > 0 else float("nan")
        if m > 0 and q != 0:
            out["vx_star_err"] = abs(out["vx_star"]) * math.hypot(out["Q_star_err"] / q, out["M_star_err"] / m)
        else:
            out["vx_star_err"] = float("nan")
        if not m > 0:
            reasons["vx_star"] = reasons["vx_star_err"] = "M_star = 0 or not determined: vx = Q/M is undefined"
        elif q == 0:
            reasons["vx_star_err"] = "Q_star = 0: no relative error of vx = Q/M"
        out[NULL_REASONS] = {k: v for k, v in reasons.items() if not _finite(out.get(k))}
        return out

    def top_wall_summary(self) -> dict:
        """Did grains reach the reflective top? ``z_max_reached``: the highest grain top at the time-series
        samples [d] (near a hop's apex z moves g~ dt_s^2/8 between samples), or domain.height once a grain was
        reflected; ``n_top_wall_contacts``: reflections (integrators.kick_drift); ``clean``: false when the top was
        touched (the paper's top is never reached), with the reason in ``clean_reason``."""
        height = float(self.state.box.height)
        hits = int(self.dem.top_wall_contacts)
        z_max = height if hits else min(self.z_max_reached, height)
        reason = None
        if hits:
            reason = (f"grains touched the reflective top wall {hits} times (domain.height = {height:g} d, ballistic "
                      f"bound {self.scene.top_wall_bound:.0f} d): raise domain.height or omit it for the automatic "
                      f"height")
        return {"domain_height": height, "z_max_reached": z_max, "n_top_wall_contacts": hits,
                "clean": hits == 0, "clean_reason": reason}

    def _bed_surface_from_profiles(self, out: dict, t_from: float) -> None:
        """Replace the provisional M* of ``out`` by the paper's: M* = ∫_{z_r}^top φ dz with z_r the maximum of
        P_zz d<v_x>/dz (diagnostics/bed_surface.py) of the on-the-fly profiles (diagnostics/box_profiles.py) averaged over the rows from
        ``t_from``; M*(t) per row gives the block error. Keeps ``M_star_provisional``. No-op without rows."""
        rows = self.writer.profile_rows(ROW_FIELDS) if self.writer is not None else None
        if rows is None:
            return
        surface = bed_surface_from_rows(rows, t_from)  # the rule `demcouple analyze` applies to the same rows
        if surface is None:
            return
        z_r = surface.z_r
        out["M_star_provisional"], out["M_star_provisional_err"] = out["M_star"], out["M_star_err"]
        out["M_star"], out["M_star_err"] = surface.M_star, surface.M_star_err
        out["z_r"] = z_r
        out["bed_surface_criterion"] = ("z_r = height of the maximum of P_zz d<v_x>/dz (paper, supplement) of the "
                                        f"on-the-fly profiles over t >= {t_from:.4g}; M* = integral of phi above "
                                        "z_r; M_star_provisional: grains above the provisional z_bed (time series)")

    def write_summary(self, stop_reason: str | None = None) -> dict:
        """Write ``summary()`` as strict JSON (io/summary.py): a number that cannot be determined is null, with
        its reason under ``null_reasons`` and in run.log. Returns the summary (NaN where the file has null)."""
        out = self.summary(stop_reason)
        out[NULL_REASONS] = write_summary_json(self.run_dir / "summary.json", out)
        for key, why in out[NULL_REASONS].items():  # an unsteady run's t_steady is no surprise: info only
            log.log(logging.INFO if key == "t_steady" else logging.WARNING, "summary.json: %s is null: %s", key, why)
        return out

    def close(self) -> None:
        self.flush_samples()
        if self.writer is not None:
            self.writer.close()
        if self.vtk is not None:
            self.vtk.close()
        if self.fluid is not None:
            self.fluid.close()

    def active_forces(self) -> str:
        ph = self.scene.physics
        parts = ["contacts (linear spring-dashpot e = %g, Coulomb mu_c = %g)" % (ph.restitution, ph.friction),
                 "gravity with buoyancy (g~, slope %g deg)" % ph.slope_deg]
        if self.fluid is None:
            parts.append("no fluid (fluid.backend = none): no drag, no added mass")
        else:
            parts.append("drag (C_inf = %g, Re_c = %g, implicit relaxation)" % (ph.drag_c_inf, ph.drag_re_c))
            parts.append("added mass (C_a = 0.5, as inertial mass; its reaction in the fluid's source, running "
                         "mean over %g time units)" % self.added_mass_source_time if self.scene.added_mass_enabled
                         else "added mass off (s = %g: its effect ~ 1/(2s) is negligible)" % ph.s)
        return "; ".join(parts)


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def make_state(scene, bed) -> ParticleState:
    """Particle state of a scene from a settled bed (grains at rest)."""
    dm = scene.domain
    return ParticleState.from_arrays(bed.position.copy(), bed.radius.copy(), bed.fixed.copy(),
                                     Box(dm.length, dm.periodic_width, dm.height),
                                     added_mass_ratio=scene.added_mass_ratio)
