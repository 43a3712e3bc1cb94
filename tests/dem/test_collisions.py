"""Binary collisions (restitution, contact duration) and a settled bed (packing, coordination, rest).

dt is the automatic one: auto_timestep(k_n, e, polydispersity = 0.2, fraction = 1/20), i.e. t_c/20 of the
smallest pair. For d = 1 grains that is t_c/28 (binary) or t_c/40 (on a glued grain); the velocity-Verlet
restitution error at a generic onset phase is O(dt^2) (0.25 % at t_c/40, e = 0.5), but the dashpot switches
on discontinuously at delta = 0, and a contact that starts (or ends) just after a step boundary gets a full
step of dashpot impulse: an O(dt) error ~ 2 zeta omega_0 dt (3.4 % for e = 0.5 at t_c/40, 0.5 % for
e = 0.9). The phases below include that worst case ("late"), so these tests fail for e = 0.5 until the core
weights the dashpot of a contact younger than a step (see the report of issue 2).
"""
import math

import numpy as np
import pytest

from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.dem.timestep import auto_timestep, contact_time
from demcouple.state import Box, ParticleState
from tests import oracles

K_N = 5000.0 * math.pi / 6.0
MASS = math.pi / 6.0


def params(e, mu=0.5):
    return ContactParameters(K_N, 2.0 / 7.0 * K_N, e, mu)


def run_contact(system, i, j, max_steps=20000):
    """Step until the (i, j) contact has started and ended; returns (step of first overlap, steps in contact)."""
    start = None
    for step in range(max_steps):
        system.step()
        touching = system.n_contacts() > 0
        if touching and start is None:
            start = step
        if start is not None and not touching:
            return start, step - start
    raise AssertionError("contact did not end")


@pytest.mark.parametrize("e", [0.5, 0.9, 0.99])
@pytest.mark.parametrize("phase", [0.3, 0.62, 0.999])  # onset phase within a step (0.999: just after a step)
def test_binary_head_on_restitution(e, phase):
    dt = auto_timestep(K_N, e, 0.2, 1.0 / 20.0)
    v = 1.0
    gap = (12 + phase) * dt * v  # the overlap starts a fraction (1 - phase) of a step before step 13
    pos = [[10.0, 0.0, 5.0], [11.0 + gap, 0.0, 5.0]]
    state = ParticleState.from_arrays(pos, [0.5, 0.5], [0, 0], Box(30.0, 0.0, 20.0),
                                      velocity=[[0.5 * v, 0, 0], [-0.5 * v, 0, 0]])
    system = DEMSystem(state, params(e), dt, np.zeros(3), 0.1)
    _, n_steps = run_contact(system, 0, 1)
    e_measured = (state.velocity[1, 0] - state.velocity[0, 0]) / v
    assert e_measured == pytest.approx(e, rel=0.01)
    # momentum is conserved to round-off (pair forces are equal and opposite)
    assert abs(state.velocity[:, 0].sum()) < 1e-14
    # duration: steps with overlap > 0, resolved to one step
    t_c = contact_time(K_N, e, MASS / 2.0)
    assert abs(n_steps * dt - t_c) <= 1.01 * dt


@pytest.mark.parametrize("e", [0.5, 0.9, 0.99])
def test_drop_on_glued_grain_restitution(e):
    """Dropped from 8 d above a glued grain (impact speed 4): gravity changes the speed during the contact
    by only g t_c / v ~ 1 %, and symmetrically, so the normal-speed ratio equals e to < 0.1 %.

    Strongly damped contacts need a finer step for 1 %: the dashpot's error at the end of a contact is
    O(zeta omega_0 dt) and depends on where the contact ends within a step. Measured over 7 drop heights
    (8.00-8.05 d) for e = 0.5: up to 1.9 % at dt = t_c/20 (the automatic step), 1.7 % at t_c/40, 0.8 % at
    t_c/80; for e = 0.9 (the paper's value) 0.3 % at t_c/20. So e = 0.5 is tested at t_c/80.
    """
    dt = auto_timestep(K_N, e, 0.2, 1.0 / 80.0 if e <= 0.5 else 1.0 / 20.0)
    height = 8.0
    pos = [[5.0, 0.0, 0.5], [5.0, 0.0, 1.5 + height]]
    state = ParticleState.from_arrays(pos, [0.5, 0.5], [1, 0], Box(10.0, 0.0, 50.0))
    system = DEMSystem(state, params(e), dt, np.array([0.0, 0.0, -1.0]), 0.1)
    z_before = v_before = None
    for _ in range(200000):
        z, vz = state.position[1, 2], state.velocity[1, 2]
        system.step()
        if system.n_contacts() > 0:
            z_before, v_before = z, vz
            break
    # approach speed at the moment of contact (free flight from the last step before it: v^2 + 2 g dz)
    v_in = math.sqrt(v_before**2 + 2.0 * (z_before - 1.5))
    while system.n_contacts() > 0:
        z, vz = state.position[1, 2], state.velocity[1, 2]
        system.step()
    z, vz = state.position[1, 2], state.velocity[1, 2]
    v_out = math.sqrt(vz**2 + 2.0 * (z - 1.5))  # back to the moment the overlap vanished
    assert v_out / v_in == pytest.approx(e, rel=0.01)
    assert np.array_equal(state.position[0], [5.0, 0.0, 0.5])  # the glued grain never moves
    assert state.velocity[1, 0] == 0.0 and state.omega[1].tolist() == [0.0, 0.0, 0.0]  # head-on: no spin


# ---------------------------------------------------------------- settled bed
def settle_bed(dims, n, seed=3):
    """Pour n grains (polydispersity 0.2) on a glued rough layer and damp them to rest.

    Settling uses e = 0.5 and a velocity relaxation v <- v (1 - dt/tau) applied between steps (tau = 0.2),
    then the damping is switched off for 2000 steps so that the bed is at rest under its own contacts.
    """
    rng = np.random.default_rng(seed)
    if dims == "3d":
        box = Box(7.0, 7.0, 200.0)
        gx, gy = np.meshgrid(np.arange(7) + 0.5, np.arange(7) + 0.5, indexing="ij")
        glued = np.column_stack([gx.ravel(), gy.ravel(), rng.uniform(0.3, 0.55, gx.size)])
        area = box.length * box.width
    else:
        box = Box(30.0, 0.0, 200.0)
        gx = np.arange(30) + 0.5
        glued = np.column_stack([gx, np.zeros_like(gx), rng.uniform(0.3, 0.55, gx.size)])
        area = box.length
    n_glued = len(glued)
    # mobile grains on a loose lattice above the glued layer, spacing 1.25 d
    per_layer = int(box.length / 1.25) * (int(box.width / 1.25) if dims == "3d" else 1)
    idx = np.arange(n)
    layer, k = idx // per_layer, idx % per_layer
    nxl = int(box.length / 1.25)
    x = (k % nxl) * 1.25 + 0.6 + rng.uniform(-0.1, 0.1, n)
    y = (k // nxl) * 1.25 + 0.6 + rng.uniform(-0.1, 0.1, n) if dims == "3d" else np.zeros(n)
    z = 2.0 + 1.25 * layer
    pos = np.vstack([glued, np.column_stack([x, y, z])])
    radius = np.concatenate([np.full(n_glued, 0.5), 0.5 * rng.uniform(0.8, 1.2, n)])
    fixed = np.concatenate([np.ones(n_glued), np.zeros(n)]).astype(np.uint8)
    state = ParticleState.from_arrays(pos, radius, fixed, box)
    dt = auto_timestep(K_N, 0.5, 0.2, 1.0 / 20.0)
    system = DEMSystem(state, params(0.5), dt, np.array([0.0, 0.0, -1.0]), 0.2)
    glued_before = state.position[:n_glued].copy()
    relax = 1.0 - dt / 0.2
    for step in range(30000):
        system.step()
        if step > 8000:  # free fall and inelastic collisions first, then damping
            state.velocity *= relax
            state.omega *= relax
            if step % 500 == 499 and state.kinetic_energy() < 1e-9 * n:
                break
    for _ in range(2000):
        system.step()
    return system, glued_before, area


def packing_and_coordination(system, area, dims):
    s = system.state
    mobile = s.fixed == 0
    z_top = np.percentile(s.position[mobile, 2], 90)
    z_lo, z_hi = 2.0, z_top - 1.5  # interior: away from the glued layer and the free surface
    if dims == "3d":
        solid = oracles.sphere_slab_volume(s.position[:, 2], s.radius, z_lo, z_hi).sum()
    else:
        solid = oracles.disk_band_area(s.position[:, 2], s.radius, z_lo, z_hi).sum()
    phi = solid / (area * (z_hi - z_lo))
    counts = system.contact_count()
    inner = mobile & (s.position[:, 2] > z_lo) & (s.position[:, 2] < z_hi)
    non_rattler = inner & (counts >= 2)
    return phi, counts[non_rattler].mean(), z_hi - z_lo


@pytest.mark.parametrize("dims,n", [("quasi2d", 300), ("3d", 300)])
def test_settled_bed_packing_coordination_rest(dims, n):
    """Expected ranges (frictional mu = 0.5, gravity-deposited, mildly polydisperse):
    3D: phi between random loose (0.55, Onoda & Liniger 1990) and random close packing (0.64, Scott &
    Kilgour 1969); Z (non-rattlers) 4-6 (Silbert et al. 2002 PRE 65 031304: Z -> 4.5 at mu = 0.5;
    Agnolin & Roux 2007 PRE 76 061302).
    Quasi-2D disks: area fraction 0.75-0.84 (random loose ~0.76 for frictional disks to random close
    0.82-0.84, Berryman 1983; O'Hern et al. 2003), Z 3-4 (isostatic frictional limit 3, frictionless 4)."""
    system, glued_before, area = settle_bed(dims, n)
    s = system.state
    phi, z_mean, band = packing_and_coordination(system, area, dims)
    assert band > 2.0
    if dims == "3d":
        assert 0.55 <= phi <= 0.64, phi
        assert 4.0 <= z_mean <= 6.0, z_mean
    else:
        assert 0.75 <= phi <= 0.84, phi
        assert 3.0 <= z_mean <= 4.0, z_mean
    # at rest: kinetic energy per grain far below m g d times the elastic scale m g/k_n (~2e-4 d)
    assert s.kinetic_energy() / s.n_mobile < 1e-6
    assert system.max_overlap() < 0.01
    assert np.array_equal(s.position[s.fixed != 0], glued_before)
