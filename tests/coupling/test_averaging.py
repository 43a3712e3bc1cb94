"""Exact sphere slices: volumes, packing fraction, momentum conservation, NumPy quadrature oracle."""
import math

import numpy as np
import pytest

from demcouple.coupling.averaging import (deposit_to_cells, deposit_to_cells_prefix, deposit_to_columns, find_cell,
                                         interpolate_velocity, sphere_slab_volume)
from demcouple.fluid.grid import cell_widths, make_grid


def slab_volume_quadrature(zc, r, lo, hi, n=20001):
    """Oracle: ∫ π (r² − (z − zc)²) dz over [lo, hi] ∩ [zc − r, zc + r] by Simpson's rule."""
    a, b = max(lo, zc - r), min(hi, zc + r)
    if b <= a:
        return 0.0
    z = np.linspace(a, b, n)
    y = np.pi * np.maximum(r * r - (z - zc) ** 2, 0.0)
    h = (b - a) / (n - 1)
    return h / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum() + 2.0 * y[2:-1:2].sum())


def deposit_oracle(z, radius, wx, wb, faces, area):
    """Oracle: brute force over all cells with quadrature slices (walls/top shares go to the end cells)."""
    n = len(faces) - 1
    phi, f, b = np.zeros(n), np.zeros(n), np.zeros(n)
    dz = np.diff(faces)
    for zc, r, x, y in zip(z, radius, wx, wb):
        vs = 4.0 / 3.0 * np.pi * r ** 3
        for k in range(n):
            lo = -np.inf if k == 0 else faces[k]
            hi = np.inf if k == n - 1 else faces[k + 1]
            v = slab_volume_quadrature(zc, r, lo, hi)
            phi[k] += v / (area * dz[k])
            f[k] += x * v / vs / (area * dz[k])
            b[k] += y * v / vs / (area * dz[k])
    return phi, f, b


def run_deposit(z, radius, wx, wb, faces, area):
    n = len(faces) - 1
    phi, f, b = np.zeros(n), np.zeros(n), np.zeros(n)
    assert deposit_to_cells(z, radius, wx, wb, faces, area, phi, f, b) == 0
    return phi, f, b


def test_slab_volume_closed_forms():
    r = 0.5
    assert math.isclose(sphere_slab_volume(1.0, r, -10.0, 10.0), 4.0 / 3.0 * math.pi * r ** 3, rel_tol=1e-15)
    assert math.isclose(sphere_slab_volume(1.0, r, 1.0, 10.0), 2.0 / 3.0 * math.pi * r ** 3, rel_tol=1e-15)
    assert sphere_slab_volume(1.0, r, 2.0, 3.0) == 0.0
    h = 0.2  # cap of height h: π h² (3r − h)/3
    assert math.isclose(sphere_slab_volume(0.0, r, r - h, 5.0), math.pi * h * h * (3 * r - h) / 3, rel_tol=1e-13)
    rng = np.random.default_rng(1)
    for _ in range(50):
        zc, rr = rng.uniform(-1, 1), rng.uniform(0.1, 1.0)
        lo, hi = np.sort(rng.uniform(-2, 2, 2))
        assert math.isclose(sphere_slab_volume(zc, rr, lo, hi), slab_volume_quadrature(zc, rr, lo, hi),
                            rel_tol=1e-9, abs_tol=1e-12)


@pytest.mark.parametrize("grid", [(50.0, 0.05, 2.0, 1.2), (60.0, 0.1, 20.0, 1.1), (10.0, 0.25, 10.0, 1.0)])
def test_find_cell_nonuniform(grid):
    """O(1) guess in the uniform fine layer, binary search above: both agree with searchsorted, on faces too
    (and on faces nudged by one ulp, where the guess's division can round the wrong way)."""
    faces = make_grid(*grid)
    rng = np.random.default_rng(2)
    probes = np.concatenate([rng.uniform(-1, grid[0] + 1, 2000), faces, np.nextafter(faces, np.inf),
                             np.nextafter(faces, -np.inf)])
    for zz in probes:
        k = find_cell(faces, zz)
        assert k == min(max(np.searchsorted(faces, zz, side="right") - 1, 0), len(faces) - 2)


@pytest.mark.parametrize("zc", [0.3, 0.5, 1.77, 2.0, 11.9, 12.2, 15.0])
def test_volumes_sum_to_sphere_volume_any_placement(zc):
    faces = make_grid(12.0, 0.01, 1.0, 1.3)  # many small cells near the wall, few big ones above
    r = np.array([0.6])
    phi, _, _ = run_deposit(np.array([zc]), r, np.zeros(1), np.zeros(1), faces, 2.5)
    total = np.sum(phi * cell_widths(faces)) * 2.5
    assert total == pytest.approx(4.0 / 3.0 * math.pi * 0.6 ** 3, rel=1e-13)


def test_lattice_packing_fraction():
    """Simple cubic lattice (spacing 1, d = 1): the plane average of φ is analytic; mean over a period π/6."""
    faces = np.linspace(0.0, 20.0, 801)  # dz = 0.025
    nx = 7  # a 7 × 7 lattice in an area of 49 (horizontal positions do not enter the slab average)
    n_layers = 15
    zz = np.repeat(np.arange(n_layers) + 0.5, nx * nx).astype(float)
    radius = np.full(zz.shape, 0.5)
    phi, _, _ = run_deposit(zz, radius, np.zeros_like(zz), np.zeros_like(zz), faces, float(nx * nx))
    zc = 0.5 * (faces[1:] + faces[:-1])
    inside = (zc > 2.0) & (zc < 13.0)
    # plane average, one sphere per unit area and layer: π (r² − (z − z_i)²)₊ summed over layers, cell-averaged
    exact = np.array([sum(slab_volume_quadrature(z0, 0.5, faces[k], faces[k + 1], n=201)
                          for z0 in np.arange(n_layers) + 0.5) / (faces[k + 1] - faces[k]) for k in range(len(zc))])
    np.testing.assert_allclose(phi[inside], exact[inside], rtol=1e-9)
    period = (zc > 3.0) & (zc < 8.0)  # five whole periods
    assert np.mean(phi[period]) == pytest.approx(math.pi / 6.0, rel=1e-12)


def test_momentum_conservation_and_oracle():
    rng = np.random.default_rng(3)
    faces = make_grid(8.0, 0.05, 3.0, 1.25)
    n = 60
    z = rng.uniform(-0.3, 8.3, n)  # some across the wall and the top
    radius = rng.uniform(0.4, 0.6, n)
    wx = rng.normal(size=n)
    wb = rng.uniform(0.0, 2.0, n)
    area = 37.0
    phi, f, b = run_deposit(z, radius, wx, wb, faces, area)
    dz = cell_widths(faces)
    assert area * np.sum(f * dz) == pytest.approx(wx.sum(), rel=1e-12, abs=1e-12 * np.abs(wx).sum())
    assert area * np.sum(b * dz) == pytest.approx(wb.sum(), rel=1e-12)
    assert area * np.sum(phi * dz) == pytest.approx(np.sum(4 / 3 * np.pi * radius ** 3), rel=1e-12)
    phi_o, f_o, b_o = deposit_oracle(z[:15], radius[:15], wx[:15], wb[:15], faces, area)
    phi_1, f_1, b_1 = run_deposit(z[:15], radius[:15], wx[:15], wb[:15], faces, area)
    np.testing.assert_allclose(phi_1, phi_o, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(f_1, f_o, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(b_1, b_o, rtol=1e-8, atol=1e-12)


def test_deposit_accumulates():
    faces = np.linspace(0.0, 4.0, 41)
    z, r, w = np.array([1.3]), np.array([0.5]), np.array([2.0])
    phi, f, b = run_deposit(z, r, w, w, faces, 1.0)
    deposit_to_cells(z, r, w, w, faces, 1.0, phi, f, b)
    phi1, f1, _ = run_deposit(z, r, w, w, faces, 1.0)
    np.testing.assert_allclose(phi, 2 * phi1, rtol=1e-15)
    np.testing.assert_allclose(f, 2 * f1, rtol=1e-15)


def pole_cases(n=3000, seed=0):
    """Grains whose top or bottom pole lies 1e-12 … 1e-6 d beyond a face of the 0.025 d grid (the accurate
    preset's): where W(x) = π (r² x − x³/3) is flat, so the rounded difference of two W values can be < 0."""
    rng = np.random.default_rng(seed)
    faces = np.ascontiguousarray(make_grid(300.0, dz_fine=0.025), dtype=np.float64)
    r = rng.uniform(0.45, 0.55, n)
    k = rng.integers(40, 700, n)
    delta = 10.0 ** rng.uniform(-12.0, -6.0, n)
    zc = np.where(rng.random(n) < 0.5, faces[k] - r + delta, faces[k] + r - delta)
    return faces, zc, r


def test_shares_near_a_pole_are_not_negative():
    """φ and B shares are volumes: >= 0 in every cell, one grain at a time (no other grain's share to hide a
    negative one), for the exact, prefix and x–z deposits; the totals stay the sphere volume and Σ β.
    (Before ``slice_share`` clamped them, ~7 % of these cases gave B ~ −1e-14 in the pole's cell, and an
    aeolian run at grid 0.025 d stopped with "B (drag coefficient density) must be >= 0".)"""
    faces, zc, r = pole_cases()
    n_cells = faces.size - 1
    dz = np.diff(faces)
    work = np.zeros((9, faces.size))
    for i in range(zc.size):
        z1, r1 = zc[i:i + 1], r[i:i + 1]
        beta = np.array([2.0])
        cells = [np.zeros(n_cells) for _ in range(3)]
        deposit_to_cells(z1, r1, np.ones(1), beta, faces, 1.0, *cells)
        prefix = [np.zeros(n_cells) for _ in range(3)]
        deposit_to_cells_prefix(z1, r1, np.ones(1), beta, faces, 1.0, *prefix, work)
        columns = [np.zeros((3, n_cells)) for _ in range(3)]
        deposit_to_columns(np.array([1.0]), z1, r1, np.ones(1), beta, faces, 3.0, 3.0, *columns)
        # rel: exact slices telescope to rounding; the prefix sums to its stated ~1e-12 (test_deposit_prefix)
        for phi, b, rel in ((cells[0], cells[2], 1e-13), (prefix[0], prefix[2], 1e-11),
                            (columns[0], columns[2], 1e-13)):
            assert phi.min() >= 0.0 and b.min() >= 0.0, (zc[i], r[i])
            volume = 4.0 / 3.0 * np.pi * r[i] ** 3
            assert np.sum(phi * dz) == pytest.approx(volume, rel=rel)
            assert np.sum(b * dz) == pytest.approx(2.0, rel=rel)


def test_interpolate_velocity():
    faces = make_grid(30.0, 0.1, 2.0, 1.2)
    u = 3.0 * faces + 1.0  # linear: reproduced exactly
    z = np.array([-1.0, 0.0, 0.05, 1.234, 7.7, 29.99, 30.0, 45.0])
    out = np.empty_like(z)
    interpolate_velocity(z, faces, u, out)
    expected = 3.0 * np.clip(z, 0.0, 30.0) + 1.0
    np.testing.assert_allclose(out, expected, rtol=1e-13)
    u2 = faces ** 2
    interpolate_velocity(z, faces, u2, out)
    np.testing.assert_allclose(out, np.interp(z, faces, u2), rtol=1e-13)
