"""Profiles (supplement Eqs. S5-S9) on synthetic particle data with known answers."""
from types import SimpleNamespace

import numpy as np
import pytest

from postprocess.profiles import (BinningRule, compute_profiles, line_kernel_fractions, make_edges,
                                  sphere_slice_volumes)
from postprocess.transport import analyze_samples, bed_elevation, momentum_balance

R = 0.5
M = np.pi / 6  # mass of a d = 1 grain, rho_p = 1


@pytest.fixture
def rng():
    return np.random.default_rng(20200420)


def sample(pos, vel, fc=None, fd=None, pi=(), pj=(), pf=None, pb=None):
    n = len(pos)
    z3 = np.zeros((n, 3))
    return SimpleNamespace(position=pos, velocity=vel, contact_force=z3 if fc is None else fc,
                           fluid_force=z3 if fd is None else fd, pair_i=np.asarray(pi, int),
                           pair_j=np.asarray(pj, int), pair_force=np.zeros((0, 3)) if pf is None else pf,
                           pair_branch=np.zeros((0, 3)) if pb is None else pb)


def gas(rng, n, lx, z0, z1, mean, sigma, n_samples):
    out = []
    for _ in range(n_samples):
        pos = np.column_stack([rng.uniform(0, lx, n), rng.uniform(0, 1, n), rng.uniform(z0, z1, n)])
        out.append(sample(pos, mean + sigma * rng.standard_normal((n, 3))))
    return out


def test_uniform_gas_phi_velocity_kinetic_stress(rng):
    n, lx, z0, z1, n_s, sigma = 2000, 100.0, 10.0, 30.0, 20, 0.5
    mean = np.array([2.0, 0.0, 0.0])
    prof = compute_profiles(gas(rng, n, lx, z0, z1, mean, sigma, n_s), np.full(n, M), np.full(n, R), lx, [0, 0, -1],
                            rule=BinningRule(mode="uniform", dz=1.0, z_min=z0, z_max=z1))
    phi_true = n * M / (lx * (z1 - z0))
    n_box = n * n_s / (z1 - z0)  # particle samples per box
    # phi: every particle is inside, so the box mean is exact; each box has Poisson scatter 1/sqrt(n_box)
    assert prof.phi.mean() == pytest.approx(phi_true, rel=1e-12)
    assert np.all(np.abs(prof.phi / phi_true - 1) < 5 / np.sqrt(n_box))
    # <v> within 5 standard errors sigma/sqrt(n_box)
    assert np.all(np.abs(prof.vel - mean) < 5 * sigma / np.sqrt(n_box))
    # kinetic stress rho_p phi sigma^2 delta_ij: relative scatter sqrt(2/n_box) on the diagonal per box
    P = prof.P_kin.mean(axis=0)
    assert np.allclose(np.diag(P), phi_true * sigma ** 2, rtol=5 * np.sqrt(2 / n_box / (z1 - z0)) + 0.01)
    off = P[~np.eye(3, dtype=bool)]
    assert np.all(np.abs(off) < 5 * phi_true * sigma ** 2 / np.sqrt(n_box * (z1 - z0)))
    assert np.all(prof.P_con == 0)
    # heat flux of a Gaussian gas: third central moment 0
    assert np.all(np.abs(prof.q).mean(axis=0) < 5 * phi_true * sigma ** 3 * np.sqrt(6 / n_box))


def column(n_col=4, layers=6, load=3.0, shear=0.7, z0=0.52):
    """Simple-cubic stack: columns at x = 0..n_col-1, width 1 (area n_col); load per column on top."""
    pos, pi, pj, pf, pb = [], [], [], [], []
    idx = lambda c, k: c * layers + k  # noqa: E731
    for c in range(n_col):
        for k in range(layers):
            pos.append([c + 0.5, 0.5, z0 + k])
    pos = np.array(pos)
    fc = np.zeros_like(pos)
    for c in range(n_col):
        for k in range(layers - 1):  # contact upper (i) on lower (j)
            above = load + M * (layers - 1 - k)
            F = np.array([shear * above, 0.0, above])
            i, j = idx(c, k + 1), idx(c, k)
            pi.append(i), pj.append(j), pf.append(F), pb.append([0.0, 0.0, 1.0])
            fc[i] += F
            fc[j] -= F
        fc[idx(c, 0)] += np.array([shear, 0, 1]) * (load + M * layers)  # bottom wall
        fc[idx(c, layers - 1)] -= np.array([shear, 0, 1]) * load  # applied load
    return pos, fc, np.array(pi), np.array(pj), np.array(pf), np.array(pb)


def test_column_contact_stress_equals_weight_above():
    n_col, layers, load, shear, z0 = 4, 6, 3.0, 0.7, 0.52
    pos, fc, pi, pj, pf, pb = column(n_col, layers, load, shear, z0)
    n = len(pos)
    s = sample(pos, np.zeros((n, 3)), fc, None, pi, pj, pf, pb)
    prof = compute_profiles([s], np.full(n, M), np.full(n, R), float(n_col), [0, 0, -1],
                            rule=BinningRule(mode="uniform", dz=0.05, z_min=0.0, z_max=layers + 0.0))
    centres = z0 + np.arange(layers)
    # weight (per unit area) of grains above z, plus the load
    above = lambda z: load + M * np.sum(centres[None, :] > z[:, None], axis=1)  # noqa: E731
    lo, hi = prof.edges[:-1], prof.edges[1:]
    clean = ~np.any((centres[None, :] >= lo[:, None]) & (centres[None, :] < hi[:, None]), axis=1)
    between = clean & (prof.z > centres[0]) & (prof.z < centres[-1])
    assert between.sum() > 50
    assert np.allclose(prof.P[between, 2, 2], above(prof.z[between]), rtol=1e-12)
    assert np.allclose(prof.P[between, 2, 0], shear * above(prof.z[between]), rtol=1e-12)
    # integral of P_zz over z equals the virial sum of F_z b_z / Delta
    assert np.sum(prof.P[:, 2, 2] * prof.dz) == pytest.approx(np.sum(pf[:, 2] * pb[:, 2]) / n_col, rel=1e-12)
    # integrated momentum balance: P_zz - (-int rho phi a_z) = applied load in the gaps
    z_e, P_e, load_e = momentum_balance(prof)
    gap = np.all(np.abs(z_e[:, None] - centres[None, :]) > 0.1, axis=1) & (z_e > centres[0]) & (z_e < centres[-1])
    assert np.allclose(P_e[gap, 2] - load_e[gap, 2], load, rtol=1e-10)


def test_line_kernel_integrates_to_one(rng):
    edges = make_edges(rng.uniform(0, 10, 2000), np.full(2000, M), 10.0, 1,
                       BinningRule(mode="merge", dz=0.05, min_count=30, z_min=0.0, z_max=10.0))
    za, zb = rng.uniform(0.5, 9.5, 500), rng.uniform(0.5, 9.5, 500)
    za[:20] = zb[:20]  # horizontal contacts
    seg, box, frac = line_kernel_fractions(edges, za, zb)
    total = np.bincount(seg, weights=frac, minlength=za.size)
    assert np.allclose(total, 1.0, atol=1e-12)
    # each box gets exactly its overlap length / segment length
    k = 100
    s = seg == k
    lo, hi = min(za[k], zb[k]), max(za[k], zb[k])
    ov = np.clip(np.minimum(edges[box[s] + 1], hi) - np.maximum(edges[box[s]], lo), 0, None)
    assert np.allclose(frac[s], ov / (hi - lo))


def test_sphere_slice_volumes_sum_to_sphere_volume(rng):
    edges = np.linspace(0, 5, 101)
    z = rng.uniform(1, 4, 50)
    r = rng.uniform(0.4, 0.6, 50)
    v = sphere_slice_volumes(edges, z, r)
    assert v.sum() == pytest.approx(np.sum(4 / 3 * np.pi * r ** 3), rel=1e-12)


def test_merge_rule_dense_boxes_fine_rarefied_boxes_hold_min_count(rng):
    n = 5000
    z = np.concatenate([rng.uniform(0, 5, n), 5 + rng.exponential(3.0, 300)])
    vol = np.full(z.size, M)
    rule = BinningRule(mode="merge", dz=0.05, phi_dense=0.1, min_count=40, dz_max=50.0)
    e = make_edges(z, vol, 1000.0, 1, rule)
    dz = np.diff(e)
    counts = np.histogram(z, e)[0]
    assert np.allclose(dz[e[1:] <= 5.0], 0.05)  # dense bed: phi = 5000 M /(1000*5) = 0.52
    wide = dz > 0.0501
    assert wide.any() and np.all(counts[wide][:-1] >= 40)
    g = make_edges(z, vol, 1000.0, 1, BinningRule(mode="geometric", growth=1.3, dz_max=4.0))
    dg = np.diff(g)
    assert np.all(np.diff(dg[g[1:] > 5.1]) >= -1e-12) and dg.max() <= 4.0 + 1e-12


def test_shear_profile_recovered_and_z_r_at_maximum_shear(rng):
    n, lx, n_s, z0, w, U, sigma = 3000, 50.0, 10, 6.0, 1.0, 3.0, 0.3
    samples = []
    for _ in range(n_s):
        pos = np.column_stack([rng.uniform(0, lx, n), rng.uniform(0, 1, n), rng.uniform(0, 12, n)])
        vel = sigma * rng.standard_normal((n, 3))
        vel[:, 0] += U * np.tanh((pos[:, 2] - z0) / w)
        samples.append(sample(pos, vel))
    prof = compute_profiles(samples, np.full(n, M), np.full(n, R), lx, [0, 0, -1],
                            rule=BinningRule(mode="uniform", dz=0.25, z_min=0.0, z_max=12.0))
    expect = U * np.tanh((prof.z - z0) / w)
    n_box = n * n_s * 0.25 / 12
    # box mean of a curved profile: bias <= U dz^2 max|f''|/24 ~ 0.006; noise sigma/sqrt(n_box)
    assert np.all(np.abs(prof.vel[:, 0] - expect) < 5 * sigma / np.sqrt(n_box) + 0.01)
    # P_zz is kinetic and uniform, so P_zz d<v_x>/dz peaks where the shear peaks
    assert bed_elevation(prof) == pytest.approx(z0, abs=0.25)


def test_contact_dissipation_two_ways_agree(rng):
    """Eq. (2) sum F^c_(x v_z) per grain = -int Gamma^c_(xz) dz from the pair list (S8a)."""
    n, n_c = 400, 900
    samples = []
    for _ in range(4):
        pos = np.column_stack([rng.uniform(0, 20, n), rng.uniform(0, 1, n), rng.uniform(0, 8, n)])
        vel = rng.standard_normal((n, 3))
        pi = rng.integers(0, n, n_c)
        pj = (pi + rng.integers(1, n, n_c)) % n
        F = rng.standard_normal((n_c, 3))
        b = pos[pi] - pos[pj]
        fc = np.zeros((n, 3))
        np.add.at(fc, pi, F)
        np.add.at(fc, pj, -F)
        # fluid force with zero mean vz per grain pair: mirror-symmetric in vz handled below
        samples.append(sample(pos, vel, fc, 0.1 * rng.standard_normal((n, 3)), pi, pj, F, b))
    prof, res = analyze_samples(lambda: samples, np.full(n, M), np.full(n, R), 20.0, s=2.65, Ga=50, Theta=0.1,
                                rule=BinningRule(mode="uniform", dz=0.5, z_min=-1.0, z_max=9.0))
    assert res.D_c_star_S == pytest.approx(res.D_c_star, rel=1e-10)


def test_drag_dissipation_two_ways_agree(rng):
    """Eq. (2) D^d equals supplement Eq. (Dd) when <v_z> = 0 in every box (grains mirrored in v_z)."""
    n = 300
    samples = []
    for _ in range(3):
        pos = np.column_stack([rng.uniform(0, 20, n), rng.uniform(0, 1, n), rng.uniform(0, 8, n)])
        vel = rng.standard_normal((n, 3)) + [1.5, 0, 0]
        fd = rng.standard_normal((n, 3)) + [0.3, 0, 0.1]
        vel2 = vel * [1, 1, -1]
        samples.append(sample(np.vstack([pos, pos]), np.vstack([vel, vel2]), None, np.vstack([fd, fd])))
    mass = np.full(2 * n, M)
    prof, res = analyze_samples(lambda: samples, mass, np.full(2 * n, R), 20.0, s=2.65, Ga=50, Theta=0.1,
                                rule=BinningRule(mode="uniform", dz=0.5, z_min=-1.0, z_max=9.0))
    assert np.allclose(prof.vel[:, 2], 0, atol=1e-12)
    assert res.D_d_star_S == pytest.approx(res.D_d_star, rel=1e-10)
