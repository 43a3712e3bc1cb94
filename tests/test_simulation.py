"""Coupled runs (Simulation + BuiltinFluid) on small quasi-2D fluvial scenes (tests/conftest.py make_scene):
momentum exchange, the steady horizontal momentum balance, no creep at Theta = 0, Q* increasing with Theta."""
from __future__ import annotations

import numpy as np
import pytest

from demcouple import api


def new_sim(scene, run_dir, outputs=False):
    return api.prepare(scene, run_dir, outputs=outputs)


# ---------------------------------------------------------------------------------------- momentum exchange
def test_momentum_exchange_is_exact(make_scene, tmp_path):
    """Per coupling interval, the mean over its steps of sum_i F_x,i (drag on all grains, glued ones included)
    equals -int s_x dz * area with s_x = -f the fluid's momentum source, to round-off (1e-10 relative):
    the same sphere-slice shares carry F_i to the cells (averaging.deposit_to_cells)."""
    scene = make_scene(physics={"Theta": 0.3})
    sim = new_sim(scene, tmp_path)
    dz = np.diff(sim.z_faces)
    acc = {"sum": 0.0, "n": 0}
    checked = []
    apply, solve = sim._apply_fluid_forces, sim.solve_fluid

    def apply_hook():
        apply()
        acc["sum"] += float(np.sum(sim.fluid_force[:, 0]))
        acc["n"] += 1

    def solve_hook():
        n = acc["n"]
        solve()
        if n:  # not the first (bed-at-rest) solve
            grains = acc["sum"] / n
            source = -sim.last_drag_force_density  # s_x: momentum the fluid receives per volume and time
            fluid = -float(np.sum(source * dz)) * sim.area
            checked.append((grains, fluid))
        acc["sum"], acc["n"] = 0.0, 0

    sim._apply_fluid_forces, sim.solve_fluid = apply_hook, solve_hook
    sim.run(3.0)
    assert len(checked) > 100
    grains, fluid = np.array(checked).T
    assert np.all(np.abs(grains) > 0.1 * scene.physics.Theta * sim.area)  # real momentum is exchanged
    np.testing.assert_allclose(fluid, grains, rtol=1e-10, atol=0.0)


def test_added_mass_reaction_is_in_the_fluid_source(make_scene, tmp_path):
    """Paper Eq. S1: the fluid's source f_x is the whole fluid force on the grains, drag and added mass. Per
    coupling interval of n steps (smoothing off, simulation.added_mass_source_time = 0) the source handed to the
    backend integrates to sum_i <F_drag,i> + sum_i -m_a,i (v_x,i(end) - v_x,i(start))/(n dt), m_a = C_a rho_f V
    = (0.5/s) m for mobile grains, to round-off (1e-10 of the largest term). Before the added-mass reaction was
    fed, the source was the drag alone."""
    scene = make_scene(physics={"Theta": 0.3})
    sim = new_sim(scene, tmp_path)
    sim.added_mass_source_time = 0.0
    s = sim.state
    m_a = np.where(s.fixed == 0, 0.5 / scene.physics.s * s.mass, 0.0)
    dz = np.diff(sim.z_faces)
    seen = {"v": s.velocity[:, 0].copy(), "drag": 0.0, "n": 0}
    checked = []
    apply, solve, fluid_solve = sim._apply_fluid_forces, sim.solve_fluid, sim.fluid.solve

    def apply_hook():
        apply()
        seen["drag"] += float(np.sum(sim.fluid_force[:, 0]))
        seen["n"] += 1

    def fluid_hook(phi, f, b):
        seen["source"] = float(np.sum(f * dz)) * sim.area
        return fluid_solve(phi, f, b)

    def solve_hook():
        n = seen["n"]
        solve()
        if n:  # not the first (bed-at-rest) solve
            reaction = -float(np.sum(m_a * (s.velocity[:, 0] - seen["v"]))) / (n * sim.dt)
            checked.append((seen["source"], seen["drag"] / n, reaction))
        seen["v"] = s.velocity[:, 0].copy()
        seen["drag"], seen["n"] = 0.0, 0

    sim._apply_fluid_forces, sim.solve_fluid, sim.fluid.solve = apply_hook, solve_hook, fluid_hook
    sim.run(3.0)
    assert len(checked) > 100
    source, drag, reaction = np.array(checked).T
    assert np.max(np.abs(reaction)) > 0.05 * np.max(np.abs(drag))  # the grains accelerate: a real reaction
    scale = np.max(np.abs(drag)) + np.max(np.abs(reaction))
    np.testing.assert_allclose(source, drag + reaction, rtol=0, atol=1e-10 * scale)


# ---------------------------------------------------------------------------------------- steady transport
STEADY_THETA = 0.2
SPIN_UP = 80.0  # [sqrt(d/g~)] measured: the bed momentum drifts 2 % of Theta per unit time over t = 20..80
# and < 0.4 % after t = 80 (sum of grain forces / area vs d/dt of the momentum, L = 30 d, 5 layers)
STEADY_END = 160.0
SNAPSHOT_INTERVAL = 0.05  # 1600 samples after the spin-up


@pytest.fixture(scope="module")
def steady_run(make_scene, tmp_path_factory):
    from postprocess.reader import read_run

    scene = make_scene(physics={"Theta": STEADY_THETA}, domain={"length": 30.0},
                       run={"snapshot_interval": SNAPSHOT_INTERVAL, "fluid_output_interval": SNAPSHOT_INTERVAL})
    out = tmp_path_factory.mktemp("steady")
    sim = new_sim(scene, out, outputs=True)
    sim.run(STEADY_END)
    sim.write_summary()
    sim.close()
    return read_run(out)


def stress_profiles(run, t_from, dz=0.5):
    """Profiles above t_from on uniform boxes; tau_f time-averaged and interpolated to the box centres; the
    spread of the total stress over 4 consecutive blocks of samples (its standard error)."""
    from postprocess.profiles import BinningRule, compute_profiles
    from postprocess.transport import bed_elevation

    samples = list(run.snapshots(int(np.searchsorted(run.snapshot_t, t_from))))
    rule = BinningRule(mode="uniform", dz=dz, z_min=0.0, z_max=10.0)
    z_faces = run.fluid["z"]
    z_cells = 0.5 * (z_faces[1:] + z_faces[:-1])
    ca = 0.5 / run.s if run.s < 100 else 0.0  # added mass C_a rho_f/rho_p (physics.added_mass = "auto")

    def one(ss):
        prof = compute_profiles(ss, run.mass, run.radius, run.area, run.gravity, rule=rule)
        sel = (run.fluid["t"] >= ss[0].t - 1e-9) & (run.fluid["t"] <= ss[-1].t + 1e-9)
        tau_f = np.interp(prof.z, z_cells, run.fluid["tau_f"][sel].mean(axis=0))
        plain = tau_f - prof.P[:, 2, 0]
        inertial = tau_f - prof.P_con[:, 2, 0] - (1.0 + ca) * prof.P_kin[:, 2, 0]
        return prof, plain, inertial

    prof, plain, inertial = one(samples)
    n = len(samples)
    blocks = [one(samples[i * n // 4:(i + 1) * n // 4])[1] for i in range(4)]
    sem = np.std(blocks, axis=0, ddof=1) / 2.0
    return prof, bed_elevation(prof), plain, inertial, sem


@pytest.mark.slow
@pytest.mark.physics
def test_steady_total_shear_stress_is_theta(steady_run):
    """tau_f(z) - P_zx(z) = Theta above the bed (the steady horizontal momentum balance; P_zx = P[:, 2, 0], the
    contact + kinetic stress of the grain mass m).

    Added mass is on for s = 2.65 and carried by the inertial mass m (1 + C_a/s); its reaction is in the fluid's
    source (paper Eq. S1, smoothed over constants.ADDED_MASS_SOURCE_TIME), so the fluid loses the momentum
    flux C_a/s P_kin,zx that the added mass carries and the plain P_zx closes the balance (measured on this
    run: 0.998, 0.988, 0.990 at z_r + 0.4, 0.9, 1.4 d; with the drag-only source 0.983, 0.971, 0.980, which
    needed P_con,zx + (1 + C_a/s) P_kin,zx; the drag-only run still meets this tolerance from z_r + 1 d, so
    test_added_mass_reaction_is_in_the_fluid_source is the one that fails without it). Tolerance: 2 % of
    Theta (issue 3) plus 3 standard errors of
    the 4-block spread (the collisional contact stress near the bed surface is noisy: 1-2 % with 1600
    samples, measured), checked from z_r + 1 d (where phi < 0.5): within one grain diameter of z_r the fluid
    stress (drag shared by sphere-slice volumes) and the particle stress (centre deltas) differ by
    O(d^2 df/dz), measured +2 % at z_r + 0.25 d.
    """
    prof, z_r, plain, inertial, sem = stress_profiles(steady_run, SPIN_UP)
    theta = STEADY_THETA
    above = (prof.z >= z_r + 1.0) & (prof.phi < 0.5) & (prof.z < 9.0)
    assert np.count_nonzero(above) >= 4
    dev = plain[above] / theta - 1.0
    tol = 0.02 + 3.0 * sem[above] / theta
    table = "\n".join(f"z = {z:5.2f}  phi = {p:.3f}  (tau_f - P_zx)/Theta = {1 + d:.4f} +- {e / theta:.4f}"
                      for z, p, d, e in zip(prof.z[above], prof.phi[above], dev, sem[above]))
    assert np.all(np.abs(dev) <= tol), f"z_r = {z_r}\n{table}"
    # far above the grains the fluid carries all of it
    assert abs(plain[prof.z > 9.0][0] / theta - 1.0) < 1e-3


@pytest.mark.slow
def test_steady_run_transports(steady_run):
    s = steady_run.summary
    assert s["Q_star"] > 0.05 and s["M_star"] > 0.05
    ts = steady_run.timeseries
    late = ts["t"] >= SPIN_UP
    assert np.all(np.isfinite(ts["Q_star"])) and np.max(ts["max_overlap"][late]) < 0.05


# ---------------------------------------------------------------------------------------- Theta = 0, Theta trend
def test_bed_at_rest_without_shear(make_scene, tmp_path):
    """Theta = 0 (u = 0): no creep. The settled bed starts at rest; its kinetic energy stays at the level of
    the settling residue (< 1e-6 m g~ d per grain, bed.SETTLED_KE_BOUND, plus the elastic relaxation of the
    glued contact network) and decays; Q* stays ~0 (a decaying elastic transient only)."""
    scene = make_scene(physics={"Theta": 0.0})
    sim = new_sim(scene, tmp_path)
    sim.run(10.0)
    ts = {k: np.asarray(v) for k, v in sim.series.items()}
    n = sim.state.n_mobile
    m = np.pi / 6.0
    ke = ts["kinetic_energy"] / (n * m)  # [m g~ d] per grain
    assert np.max(ke) < 1e-4, np.max(ke)
    assert ke[-1] <= max(ke[len(ke) // 2], 1e-12) and ke[-1] < 1e-6
    # the glued layer takes up the elastic relaxation of the contact network after the velocities were zeroed:
    # a damped x-momentum oscillation of Q* ~ 4e-3 at t < 1 (measured), 2 % of Q* at Theta = 0.1
    # and it decays (no creep): measured over three seeds, max |Q*| falls from 2-4e-3 (t < 2) to 0.5-0.7e-3
    # (t > 8); the amplitude depends on the bed (settling is chaotic), the decay does not
    q, t = np.abs(ts["Q_star"]), ts["t"]
    assert np.max(q) < 1e-2
    assert np.max(q[t > 8.0]) < 0.5 * np.max(q[t < 2.0])
    assert np.max(np.abs(sim.state.velocity)) < 1e-2


@pytest.mark.physics
def test_transport_rate_increases_with_theta(make_scene, tmp_path):
    """Q* at Theta = 0.1, 0.2, 0.4 (means over t = 10..30 of short runs): strictly increasing by more than the
    spread of these short means (block errors ~ 20 %, measured)."""
    q = []
    for theta in (0.1, 0.2, 0.4):
        sim = new_sim(make_scene(physics={"Theta": theta}, domain={"length": 30.0}), tmp_path / f"t{theta}")
        sim.run(30.0)
        t, qs = np.asarray(sim.series["t"]), np.asarray(sim.series["Q_star"])
        q.append(float(qs[t >= 10.0].mean()))
    assert q[0] > 0.0 and q[1] > 1.3 * q[0] and q[2] > 1.3 * q[1], q


@pytest.mark.slow
@pytest.mark.physics
def test_steady_energy_balance_eq2(steady_run):
    """Paper Eq. (2): 1/2 Q* = D^c* + D^d* in steady transport (slope 0), with D^c, D^d summed at every DEM step
    (demcouple/diagnostics/dissipation.py; the fluid force includes the added-mass force so m dv/dt = F^c + m g + F^d).
    The balance is exact for the time average up to the boundary term d/dt <sum m v_x v_z>/2, which vanishes in
    a steady state. Tolerance: 5 % of 1/2 Q* (issue 4); measured on this scene -0.7 +- 1.6 % (block error)."""
    from demcouple.diagnostics.steady_averages import block_average

    ts = steady_run.timeseries
    sel = (ts["t"] >= SPIN_UP) & np.isfinite(ts["D_c_star"])
    half_q = 0.5 * block_average(ts["Q_star"][sel]).mean
    residual = block_average(0.5 * ts["Q_star"][sel] - ts["D_c_star"][sel] - ts["D_d_star"][sel])
    assert half_q > 0.02
    assert abs(residual.mean) < 0.05 * half_q, (residual.mean / half_q, residual.std_error / half_q)
    # both dissipation channels are active: collisions dominate, drag is a sizeable share (fluvial, paper Fig. S1b)
    d_c = block_average(ts["D_c_star"][sel]).mean
    d_d = block_average(ts["D_d_star"][sel]).mean
    assert d_c > 0.0 and d_d > 0.0


# ---------------------------------------------------------------------------------------- no fluid (vacuum)
def test_backend_none_has_no_added_mass(make_scene, tmp_path):
    """fluid.backend = "none" is vacuum (run.log: "no drag, no added mass"): for s = 2.65, where
    physics.added_mass = "auto" is on, the grains keep their own mass as inertial mass (inv_mass = 1/m), the
    resolved scene says added mass is off, and the fluid part of Eq. (2), D^d, is exactly 0 while grains
    collide (before the fix: the inertial mass m (1 + C_a/s) and D^d = <sum -m_a dv/dt . v> != 0)."""
    scene = make_scene(fluid={"backend": "none"})
    assert scene.physics.added_mass_enabled  # the physics section alone would switch it on
    assert scene.to_dict()["resolved"]["added_mass_enabled"] is False and scene.added_mass_ratio == 0.0
    sim = new_sim(scene, tmp_path)
    s = sim.state
    mobile = s.fixed == 0
    np.testing.assert_array_equal(s.inv_mass[mobile], 1.0 / s.mass[mobile])
    assert "no drag, no added mass" in sim.active_forces()
    s.velocity[mobile, 0] = 1.0  # set the bed in motion: collisions with the glued layer decelerate grains
    s.velocity[mobile, 2] = 0.5
    sim.run(1.0)
    d_d = np.asarray(sim.series["D_d_star"])
    d_c = np.asarray(sim.series["D_c_star"])
    assert np.count_nonzero(np.isfinite(d_d)) >= 10
    assert np.all(d_d[np.isfinite(d_d)] == 0.0)
    assert np.max(np.abs(d_c[np.isfinite(d_c)])) > 1e-3  # grains did collide
