"""The one-pass coupling kernels (coupling/coupled_step.py) against the separate kernels (bit for bit) and
against a brute-force NumPy oracle of the whole step (interpolation, drag relaxation, deposit by exact slices
over all cells, added-mass velocity change, dissipation sums)."""
import math

import numpy as np
import pytest

from demcouple.coupling.averaging import (deposit_to_cells, deposit_to_columns, interpolate_velocity,
                                          interpolate_velocity_xz)
from demcouple.coupling.coupled_step import coupled_step_channel, coupled_step_column
from demcouple.coupling.fluid_forces import apply_drag
from demcouple.diagnostics.dissipation import symmetric_power_sums
from demcouple.fluid.grid import make_grid
from tests.oracles import sphere_slab_volume

RHO_F, NU, C_INF, RE_C, DT = 1.0 / 2.65, math.sqrt(2.65) / 50.0, 0.5, 24.0, 1e-3
AREA, LENGTH = 40.0, 40.0


def random_case(seed, n=300, n_columns=1):
    rng = np.random.default_rng(seed)
    faces = np.ascontiguousarray(make_grid(60.0, 0.05, 8.0, 1.05), dtype=np.float64)
    radius = 0.5 * (1.0 + 0.2 * rng.uniform(-1.0, 1.0, n))
    position = np.column_stack([rng.uniform(-5.0, LENGTH + 5.0, n), rng.uniform(0.0, 6.0, n),
                                rng.uniform(-0.3, faces[-1] + 0.3, n)])  # some below the wall, some above the top
    velocity_before = rng.normal(0.0, 1.0, (n, 3))
    velocity = velocity_before + rng.normal(0.0, 0.1, (n, 3))
    force = rng.normal(0.0, 5.0, (n, 3))
    mass = math.pi / 6.0 * (2.0 * radius) ** 3
    inv_mass = 1.0 / mass
    fixed = (rng.uniform(size=n) < 0.15).astype(np.uint8)
    added_mass = np.where(fixed == 0, 0.5 * RHO_F * mass, 0.0)
    if n_columns == 1:
        u = 3.0 * np.log1p(np.maximum(faces, 0.0))
    else:
        u = np.array([3.0 * (1.0 + 0.1 * c) * np.log1p(np.maximum(faces, 0.0)) for c in range(n_columns)])
    return dict(position=position, velocity=velocity, velocity_before=velocity_before, force=force, radius=radius,
                inv_mass=inv_mass, fixed=fixed, added_mass=added_mass, faces=faces, u=u)


def separate(c, n_columns, feed):
    """Simulation's step 5 and the sums with the separate kernels (fused_coupling = False)."""
    n, n_cells = c["radius"].size, c["faces"].size - 1
    vel = c["velocity"].copy()
    u_at, ff, beta = np.zeros(n), np.zeros((n, 3)), np.zeros(n)
    phi, f, b = (np.full((n_columns, n_cells), 0.25) for _ in range(3))  # accumulators already holding sums
    change = np.full(n, 0.125)
    p = c["position"]
    if n_columns == 1:
        interpolate_velocity(p[:, 2], c["faces"], c["u"], u_at)
    else:
        interpolate_velocity_xz(p[:, 0], p[:, 2], c["faces"], c["u"], LENGTH, u_at)
    apply_drag(vel, c["radius"], c["inv_mass"], c["fixed"], u_at, RHO_F, NU, C_INF, RE_C, DT, ff, beta)
    if n_columns == 1:
        deposit_to_cells(p[:, 2], c["radius"], ff[:, 0], beta, c["faces"], AREA, phi[0], f[0], b[0])
    else:
        deposit_to_columns(p[:, 0], p[:, 2], c["radius"], ff[:, 0], beta, c["faces"], LENGTH, AREA, phi, f, b)
    if feed:
        change += vel[:, 0] - c["velocity_before"][:, 0]
    sums = symmetric_power_sums(c["force"], ff, vel, c["velocity_before"], c["fixed"], c["added_mass"], DT)
    return dict(velocity=vel, u_at=u_at, fluid_force=ff, beta=beta, phi=phi, f=f, b=b, change=change, sums=sums)


def fused(c, n_columns, feed):
    n, n_cells = c["radius"].size, c["faces"].size - 1
    vel = c["velocity"].copy()
    u_at, ff, beta = np.zeros(n), np.zeros((n, 3)), np.zeros(n)
    phi, f, b = (np.full((n_columns, n_cells), 0.25) for _ in range(3))
    change = np.full(n, 0.125)
    if n_columns == 1:
        sums = coupled_step_column(c["position"], vel, c["velocity_before"], c["force"], c["radius"], c["inv_mass"],
                                   c["fixed"], c["added_mass"], c["faces"], c["u"], AREA, RHO_F, NU, C_INF, RE_C,
                                   DT, u_at, ff, beta, phi[0], f[0], b[0], change, feed, None)
    else:
        sums = coupled_step_channel(c["position"], vel, c["velocity_before"], c["force"], c["radius"],
                                    c["inv_mass"], c["fixed"], c["added_mass"], c["faces"], c["u"], LENGTH, AREA,
                                    RHO_F, NU, C_INF, RE_C, DT, u_at, ff, beta, phi, f, b, change, feed)
    return dict(velocity=vel, u_at=u_at, fluid_force=ff, beta=beta, phi=phi, f=f, b=b, change=change, sums=sums)


@pytest.mark.parametrize("n_columns", [1, 5])
@pytest.mark.parametrize("feed", [True, False])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_pass_is_bit_identical_to_the_separate_kernels(seed, feed, n_columns):
    c = random_case(seed, n_columns=n_columns)
    want, got = separate(c, n_columns, feed), fused(c, n_columns, feed)
    for key in want:
        np.testing.assert_array_equal(np.asarray(got[key]), np.asarray(want[key]), err_msg=key)


def oracle(c, feed):
    """Brute force in NumPy: every grain against every cell with exact slab volumes (tests/oracles.py)."""
    faces, u, p, r = c["faces"], c["u"], c["position"], c["radius"]
    z = np.clip(p[:, 2], faces[0], faces[-1])
    u_at = np.interp(z, faces, u)
    v0 = c["velocity"]
    w = np.column_stack([u_at - v0[:, 0], -v0[:, 1], -v0[:, 2]])
    speed = np.linalg.norm(w, axis=1)
    d = 2.0 * r
    visc = RE_C * NU / d
    beta = np.pi / 8.0 * RHO_F * d * d * (C_INF * speed + 2.0 * np.sqrt(C_INF * visc * speed) + visc)
    cc = np.where(c["fixed"] == 0, DT * beta * c["inv_mass"], 0.0)
    vel = v0.copy()
    vel[:, 0] = (v0[:, 0] + cc * u_at) / (1.0 + cc)
    vel[:, 1:] = v0[:, 1:] / (1.0 + cc)[:, None]
    ff = beta[:, None] * (np.column_stack([u_at, 0 * u_at, 0 * u_at]) - vel)
    n_cells = faces.size - 1
    lo = faces[:-1].copy()
    hi = faces[1:].copy()
    lo[0], hi[-1] = -np.inf, np.inf
    share = sphere_slab_volume(p[:, 2:3], r[:, None], lo[None, :], hi[None, :])  # (n, n_cells)
    inv_v = 1.0 / (AREA * np.diff(faces))
    vs = 4.0 / 3.0 * np.pi * r ** 3
    phi = 0.25 + share.sum(axis=0) * inv_v
    f = 0.25 + (share * (ff[:, 0] / vs)[:, None]).sum(axis=0) * inv_v
    b = 0.25 + (share * (beta / vs)[:, None]).sum(axis=0) * inv_v
    change = 0.125 + (vel[:, 0] - c["velocity_before"][:, 0] if feed else 0.0)
    mobile = c["fixed"] == 0
    vb, am, fc = c["velocity_before"], c["added_mass"], c["force"]
    fd = ff - am[:, None] * (vel - vb) / DT
    dc = np.sum(0.5 * (fc[:, 0] * vel[:, 2] + fc[:, 2] * vel[:, 0])[mobile])
    dd = np.sum(0.5 * (fd[:, 0] * vel[:, 2] + fd[:, 2] * vel[:, 0])[mobile])
    assert n_cells == phi.size
    return dict(velocity=vel, u_at=u_at, fluid_force=ff, beta=beta, phi=phi, f=f, b=b, change=change,
                sums=(dc, dd))


@pytest.mark.parametrize("feed", [True, False])
def test_one_pass_equals_the_brute_force_oracle(feed):
    c = random_case(7)
    got, want = fused(c, 1, feed), oracle(c, feed)
    for key in ("velocity", "u_at", "fluid_force", "beta", "change"):
        np.testing.assert_allclose(got[key], want[key], rtol=1e-12, atol=1e-12, err_msg=key)
    for key in ("phi", "f", "b"):
        np.testing.assert_allclose(got[key][0], want[key], rtol=1e-9, atol=1e-9, err_msg=key)
    np.testing.assert_allclose(got["sums"], want["sums"], rtol=1e-10, atol=1e-10)
    # momentum: what the cells received is what the grains received, for any placement
    dz = np.diff(c["faces"])
    np.testing.assert_allclose(np.sum((got["f"][0] - 0.25) * dz) * AREA, np.sum(got["fluid_force"][:, 0]),
                               rtol=1e-12)


@pytest.mark.parametrize("added_mass", [True, False])
def test_simulation_with_the_one_pass_step_is_bit_identical(make_scene, tmp_path, added_mass):
    """Simulation.fused_coupling (opt-in) against the separate kernels, both with the slice deposit: the same
    trajectory, fluid accumulators, dissipation sums and added-mass bookkeeping after several coupling intervals."""
    from demcouple import api

    scene = make_scene(physics={"Theta": 0.3, "added_mass": added_mass}, fluid={"deposit": "slices"})
    runs = []
    for fused_on in (False, True):
        sim = api.prepare(scene, tmp_path / f"run_{fused_on}")
        sim.fused_coupling = fused_on
        try:
            sim.run(0.5)
        finally:
            sim.close()
        runs.append((sim.state.position.copy(), sim.state.velocity.copy(), sim.fluid_force.copy(),
                     sim.phi_sum.copy(), sim.f_sum.copy(), sim.b_sum.copy(), sim.velocity_change_x.copy(),
                     np.array(sim.dissipation_sums), sim.fluid_profile.u.copy(), sim.step))
    assert runs[0][-1] > 0 and np.abs(runs[0][2][:, 0]).max() > 0.0  # steps were taken, drag acted
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
