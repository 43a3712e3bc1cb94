"""On-the-fly box profiles (demcouple/diagnostics/box_profiles.py): the kernel against a NumPy oracle written from the
equations of the module docstring, the contact identity of the momentum balance, a settled column whose contact
stress carries the weight of the grains above, exact sphere-slice volumes, and the plug-in inside a run
(rows, sample counts, the box sums of the contact power against the every-step D^c of the time series)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from demcouple.fluid.grid import make_grid
from demcouple.coupling.averaging import find_cell
from demcouple.diagnostics.box_profiles import N_SUMS, ProfileSums, accumulate_profile_sums, interval_means

LENGTH = 5.0  # [d] x period of the random configurations
AREA = LENGTH  # quasi-2D: area = length * 1 d


def random_configuration(seed, n=14, all_static=False):
    """Grains, a CSR pair list (touching and not, one horizontal branch, one across the x period) and forces."""
    rng = np.random.default_rng(seed)
    radius = rng.uniform(0.4, 0.6, n)
    pos = np.column_stack([rng.uniform(0.0, LENGTH, n), np.zeros(n), rng.uniform(0.7, 5.5, n)])
    pos[1, 2] = pos[0, 2]  # horizontal branch 0-1
    pos[2, 0], pos[3, 0] = 0.1, LENGTH - 0.2  # 2-3 touch across the period
    pos[4, 2] = radius[4] - 0.01  # touches the bottom wall
    fixed = np.zeros(n, np.uint8)
    if not all_static:
        fixed[[5, 6]] = 1
    pairs = sorted({(0, 1), (2, 3), (4, 7), (1, 8), (7, 9), (5, 9), (6, 10), (3, 11), (2, 12), (8, 13), (0, 13)})
    i = np.array([p[0] for p in pairs], np.int64)
    j = np.array([p[1] for p in pairs], np.int64)
    row_start = np.zeros(n + 1, np.int64)
    np.add.at(row_start, i + 1, 1)
    row_start = np.cumsum(row_start)
    pair_force = rng.normal(0.0, 1.0, (i.size, 3))
    pair_overlap = rng.uniform(0.001, 0.02, i.size)
    pair_overlap[[3, 7]] = 0.0  # listed, not touching: must be ignored
    pair_force[[3, 7]] = 0.0
    wall_overlap = np.zeros(n)
    wall_overlap[4] = 0.01
    wall_force = rng.normal(0.0, 1.0, 3)
    contact_force = np.zeros((n, 3))
    np.add.at(contact_force, i, pair_force)
    np.add.at(contact_force, j, -pair_force)
    contact_force[4] += wall_force
    mass = 4.0 / 3.0 * math.pi * radius ** 3
    added_mass = np.where(fixed == 0, 0.19 * mass, 0.0)
    velocity = rng.normal(0.0, 1.0, (n, 3))
    velocity_before = velocity + rng.normal(0.0, 0.01, (n, 3))
    gravity = np.array([0.05, 0.0, -1.0])
    fluid_force = rng.normal(0.0, 0.5, (n, 3))
    dt = 1e-3
    if all_static:  # m a = -F^c for every grain: the load must equal the contact stress box by box
        velocity_before = velocity.copy()
        fluid_force = -contact_force - mass[:, None] * gravity
    return dict(position=pos, velocity=velocity, velocity_before=velocity_before, contact_force=contact_force,
                fluid_force=fluid_force, mass=mass, radius=radius, added_mass=added_mass, fixed=fixed,
                gravity=gravity, dt=dt, row_start=row_start, pair_j=j, pair_force=pair_force,
                pair_overlap=pair_overlap, wall_overlap=wall_overlap, pair_i=i, wall_force=wall_force)


EDGES = make_grid(8.0, 0.05, 3.0, 1.2)  # uniform to 3 d, then growing: both branches of find_cell


def run_kernel(cfg, edges=EDGES):
    sums = np.zeros((edges.size - 1, N_SUMS))
    accumulate_profile_sums(edges, cfg["position"], cfg["velocity"], cfg["velocity_before"],
                            cfg["contact_force"], cfg["fluid_force"], cfg["mass"], cfg["radius"], cfg["added_mass"],
                            cfg["fixed"], cfg["gravity"], cfg["dt"], cfg["row_start"], cfg["pair_j"],
                            cfg["pair_force"], cfg["pair_overlap"], LENGTH, cfg["wall_overlap"],
                            np.zeros((cfg["radius"].size, 3)), sums)
    return interval_means(sums, 1, edges, AREA)


def oracle(cfg, edges=EDGES):
    """The module docstring's sums by brute force over (grains or contacts) x boxes."""
    lo, hi = edges[:-1], edges[1:]
    dz = hi - lo
    nb = dz.size
    z = cfg["position"][:, 2]
    m, r, v = cfg["mass"], cfg["radius"], cfg["velocity"]
    k = np.searchsorted(edges, z, side="right") - 1
    onehot = (np.arange(nb)[None, :] == k[:, None]).astype(float)  # (grains, boxes)
    frac = (z - lo[k]) / dz[k]
    dens = 1.0 / (AREA * dz)
    out = {"count": onehot.sum(0), "phi": (4 / 3 * np.pi * r ** 3) @ onehot * dens}
    # exact slices: antiderivative of pi (r^2 - (z - zc)^2)
    a = np.clip(np.maximum(lo[None, :], (z - r)[:, None]), None, (z + r)[:, None])
    b = np.clip(np.minimum(hi[None, :], (z + r)[:, None]), (z - r)[:, None], None)
    prim = lambda t: np.pi * (r[:, None] ** 2 * t - (t - z[:, None]) ** 3 / 3.0)  # noqa: E731
    out["phi_slice"] = np.clip(prim(b) - prim(a), 0.0, None).sum(0) * dens
    for name, w in (("rho_phi_vx", m * v[:, 0]), ("rho_phi_vz", m * v[:, 2]), ("rho_phi_vxvx", m * v[:, 0] ** 2),
                    ("rho_phi_vzvz", m * v[:, 2] ** 2), ("rho_phi_vzvx", m * v[:, 2] * v[:, 0])):
        out[name] = w @ onehot * dens
    mobile = cfg["fixed"] == 0
    am = -cfg["added_mass"][:, None] * (v - cfg["velocity_before"]) / cfg["dt"]
    fa = np.where(mobile[:, None], m[:, None] * cfg["gravity"] + cfg["fluid_force"] + am, -cfg["contact_force"])
    am = np.where(mobile[:, None], am, 0.0)
    above = (np.arange(nb)[None, :] < k[:, None]).astype(float)  # grain above box
    for c, cn in ((0, "x"), (2, "z")):
        out["f_" + cn] = fa[:, c] @ onehot * dens
        out["f_am_" + cn] = am[:, c] @ onehot * dens
        out["load_" + cn] = -(fa[:, c] @ above + (fa[:, c] * frac) @ onehot) / AREA
        out["load_am_" + cn] = -(am[:, c] @ above + (am[:, c] * frac) @ onehot) / AREA
    fc, fd = cfg["contact_force"], cfg["fluid_force"] + am
    out["contact_power"] = np.where(mobile, 0.5 * (fc[:, 0] * v[:, 2] + fc[:, 2] * v[:, 0]), 0.0) @ onehot * dens
    out["fluid_power"] = np.where(mobile, 0.5 * (fd[:, 0] * v[:, 2] + fd[:, 2] * v[:, 0]), 0.0) @ onehot * dens
    # contacts: pairs (touching) and the wall contact of grain 4 as a segment [0, z_4]
    i, j = cfg["pair_i"], cfg["pair_j"]
    t = cfg["pair_overlap"] > 0
    i, j, F = i[t], j[t], cfg["pair_force"][t]
    bx = cfg["position"][i, 0] - cfg["position"][j, 0]
    bx -= LENGTH * np.round(bx / LENGTH)
    bz = z[i] - z[j]
    zi, zj = z[i], z[j]
    w4 = cfg["wall_force"]
    bx, bz = np.append(bx, 0.0), np.append(bz, z[4])
    zi, zj = np.append(zi, z[4]), np.append(zj, 0.0)
    F = np.vstack([F, w4])
    s_lo, s_hi = np.minimum(zi, zj), np.maximum(zi, zj)
    span = s_hi - s_lo
    share = np.clip(np.minimum(hi[None, :], s_hi[:, None]) - np.maximum(lo[None, :], s_lo[:, None]), 0.0, None)
    flat = span <= 1e-12
    w = np.where(flat[:, None], (np.arange(nb)[None, :] == (np.searchsorted(edges, zi, side="right") - 1)[:, None]),
                 share / np.where(flat, 1.0, span)[:, None])
    for name, coef in (("P_con_xx", bx * F[:, 0]), ("P_con_zz", bz * F[:, 2]), ("P_con_zx", bz * F[:, 0]),
                       ("P_con_xz", bx * F[:, 2])):
        out[name] = coef @ w * dens
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kernel_matches_the_numpy_oracle(seed):
    cfg = random_configuration(seed)
    got, want = run_kernel(cfg), oracle(cfg)
    assert set(got) == set(want)
    for name in want:
        np.testing.assert_allclose(got[name], want[name], rtol=1e-11, atol=1e-11, err_msg=name)
    # the horizontal branch 0-1 and the periodic pair 2-3 are in the sums (not zero by accident)
    assert np.abs(got["P_con_xx"]).max() > 0.01


def test_written_fields_are_the_layout_of_run_h5():
    from demcouple.io.hdf5 import PROFILE_FIELDS

    written_per_row = {"momentum_above_x", "momentum_above_z"}  # instantaneous, from the state at the row's end
    assert set(run_kernel(random_configuration(0))) | written_per_row == set(PROFILE_FIELDS)


def test_box_lookup_agrees_with_searchsorted():
    z = np.concatenate([np.random.default_rng(5).uniform(-1.0, 9.0, 4000), EDGES, EDGES[:-1] + 1e-13])
    want = np.clip(np.searchsorted(EDGES, z, side="right") - 1, 0, EDGES.size - 2)
    got = np.array([find_cell(EDGES, zz) for zz in z])
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("seed", [3, 4])
def test_contact_identity_of_the_box_balance(seed):
    """With m a = -F^c for every grain (glued or given that fluid force), the box load equals the contact stress
    in every box, for arbitrary forces: the line kernel (walls included) is the exact box form (1e-12)."""
    got = run_kernel(random_configuration(seed, all_static=True))
    for c in ("x", "z"):
        scale = np.abs(got["P_con_z" + c]).max()
        np.testing.assert_allclose(got["load_" + c], got["P_con_z" + c], rtol=0, atol=1e-12 * scale, err_msg=c)


def test_settled_column_carries_the_weight_above():
    """Six grains stacked on the bottom wall (DEM, damped to rest): in each box between two centres the contact
    stress P_zz is the weight of the grains above / area; its integral is sum m z / area (g~ = 1)."""
    from demcouple.dem.system import ContactParameters, DEMSystem
    from demcouple.dem.timestep import auto_timestep
    from demcouple.state import Box, ParticleState

    n, k_n = 6, 5000.0 * math.pi / 6.0
    pos = np.column_stack([np.full(n, 2.5), np.zeros(n), 0.5 + 1.02 * np.arange(n)])
    state = ParticleState.from_arrays(pos, np.full(n, 0.5), np.zeros(n, np.uint8), Box(LENGTH, 0.0, 20.0))
    dt = auto_timestep(k_n, 0.3, 0.0, 1.0 / 20.0)
    dem = DEMSystem(state, ContactParameters(k_n, 2.0 / 7.0 * k_n, 0.3, 0.5), dt, np.array([0.0, 0.0, -1.0]), 0.2)
    for _ in range(40000):
        dem.step()
        state.velocity *= 1.0 - dt / 0.1  # damp to rest
    for _ in range(200):
        dem.step()
    assert np.abs(state.velocity).max() < 1e-8
    nl = dem.neighbors
    edges = make_grid(12.0, 0.05, 10.0, 1.2)
    sums = np.zeros((edges.size - 1, N_SUMS))
    accumulate_profile_sums(edges, state.position, state.velocity, state.velocity,
                            state.force, np.zeros((n, 3)), state.mass, state.radius, np.zeros(n), state.fixed,
                            dem.gravity, dt, nl.row_start, nl.pair_j, nl.pair_force, nl.pair_overlap, LENGTH,
                            dem.wall_overlap, np.zeros((n, 3)), sums)
    out = interval_means(sums, 1, edges, AREA)
    m = state.mass[0]
    z = np.sort(state.position[:, 2])
    zc = 0.5 * (edges[1:] + edges[:-1])
    for k in range(n):  # boxes strictly between the wall (k = 0) or centre k - 1 and centre k
        below = 0.0 if k == 0 else z[k - 1]
        inside = (edges[:-1] >= below) & (edges[1:] <= z[k])
        assert inside.sum() >= 8
        np.testing.assert_allclose(out["P_con_zz"][inside], (n - k) * m / AREA, rtol=1e-7)
    assert np.all(out["P_con_zz"][zc > z[-1] + 0.05] == 0.0)
    dz = np.diff(edges)
    assert np.sum(out["P_con_zz"] * dz) == pytest.approx(np.sum(state.mass * state.position[:, 2]) / AREA,
                                                         rel=1e-7)
    # the full box balance (gravity only, at rest): P_zz = load_z, and P_zx = 0
    np.testing.assert_allclose(out["load_z"], out["P_con_zz"], rtol=0, atol=1e-7 * n * m / AREA)
    assert np.abs(out["P_con_zx"]).max() < 1e-9


def test_volume_fraction_is_the_deposit_of_known_spheres():
    """Three spheres: phi_slice * area * dz per box is the exact slice volume (postprocess's formula as the
    reference), it sums to the spheres' volume; phi puts each whole volume into the box of its centre."""
    from postprocess.profiles import sphere_slice_volumes

    edges = make_grid(8.0, 0.05, 3.0, 1.2)
    cfg = random_configuration(0, n=14)
    cfg["position"][:3, 2] = [0.5, 1.234, 3.4]  # one centre in the stretched region, one sphere straddling it
    cfg["radius"][:3] = [0.5, 0.45, 0.6]
    keep = slice(0, 3)
    cfg3 = {**cfg, "position": cfg["position"][keep].copy(), "velocity": cfg["velocity"][keep],
            "velocity_before": cfg["velocity_before"][keep], "contact_force": cfg["contact_force"][keep],
            "fluid_force": cfg["fluid_force"][keep], "mass": cfg["mass"][keep], "radius": cfg["radius"][keep],
            "added_mass": cfg["added_mass"][keep], "fixed": cfg["fixed"][keep], "wall_overlap": np.zeros(3),
            "row_start": np.zeros(4, np.int64), "pair_j": np.zeros(0, np.int64), "pair_force": np.zeros((0, 3)),
            "pair_overlap": np.zeros(0)}
    out = run_kernel(cfg3, edges)
    dz = np.diff(edges)
    vol = 4.0 / 3.0 * np.pi * cfg3["radius"] ** 3
    np.testing.assert_allclose(out["phi_slice"] * AREA * dz,
                               sphere_slice_volumes(edges, cfg3["position"][:, 2], cfg3["radius"]), rtol=1e-12,
                               atol=1e-15)
    assert np.sum(out["phi_slice"] * AREA * dz) == pytest.approx(vol.sum(), rel=1e-12)
    k = np.searchsorted(edges, cfg3["position"][:, 2], side="right") - 1
    want = np.zeros(dz.size)
    np.add.at(want, k, vol)
    np.testing.assert_allclose(out["phi"] * AREA * dz, want, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(out["count"][k], [1.0, 1.0, 1.0])


@pytest.mark.parametrize("every", [1, 3])
def test_plugin_in_a_run(make_scene, tmp_path, every):
    """A 2-unit run: rows at each profile interval, n_samples = steps/every; with every = 1 the box sum of the
    contact power is the every-step D^c of the time series over the same steps (round-off)."""
    from demcouple import api
    from demcouple.io.hdf5 import RunFileReader

    scene = make_scene(run={"profile_every": every, "profile_interval": 0.5, "timeseries_interval": 0.05})
    sim = api.prepare(scene, tmp_path, outputs=True)
    sim.run(2.0)
    sim.close()
    with RunFileReader(tmp_path / "run.h5") as r:
        rows, ts = r.profiles(), r.timeseries()
    assert isinstance(sim.profile_sums, ProfileSums)
    np.testing.assert_allclose(rows["t"], [0.5, 1.0, 1.5, 2.0], atol=2 * sim.dt)
    np.testing.assert_allclose(rows["t_start"][1:], rows["t"][:-1])
    steps = np.round(np.diff(np.concatenate([[0.0], rows["t"]])) / sim.dt)
    np.testing.assert_allclose(rows["n_samples"], np.floor(steps / every), atol=1)
    assert rows["every"] == every and rows["edges"][0] == 0.0 and rows["edges"][-1] == scene.domain.height
    dz = np.diff(rows["edges"])
    # every grain is in a box, every sample: the mean count is the number of grains
    np.testing.assert_allclose(rows["count"].sum(axis=1), sim.state.n)
    if every == 1:
        rs = math.sqrt(scene.physics.s)
        n_ts = np.round(np.diff(np.concatenate([[0.0], ts["t"]])) / sim.dt)  # DEM steps per time-series row
        for k in range(rows["t"].size):
            sel = (ts["t"] > rows["t_start"][k] + 1e-9) & (ts["t"] <= rows["t"][k] + 1e-9)
            d_c = np.average(ts["D_c_star"][sel], weights=n_ts[sel]) * rs
            d_f = np.average(ts["D_d_star"][sel], weights=n_ts[sel]) * rs
            assert np.sum(rows["contact_power"][k] * dz) == pytest.approx(d_c, rel=1e-9)
            assert np.sum(rows["fluid_power"][k] * dz) == pytest.approx(d_f, rel=1e-9)
