"""x–z channel coupling kernels: per-column deposit and bilinear periodic interpolation against NumPy oracles."""
import numpy as np
import pytest

from demcouple.coupling.averaging import (column_index, deposit_to_cells, deposit_to_columns, interpolate_velocity,
                                          interpolate_velocity_xz)
from demcouple.fluid.grid import make_grid

from test_averaging import deposit_oracle

L = 40.0
AREA = L * 1.0


def _grains(rng, n=300):
    x = rng.uniform(-5.0, L + 5.0, n)  # some outside [0, L): the column index must wrap
    z = rng.uniform(-0.2, 12.0, n)
    r = rng.uniform(0.4, 0.6, n)
    return x, z, r, rng.normal(size=n), rng.uniform(0.0, 2.0, n)


def test_column_index_wraps_periodically():
    nx = 8
    for x in (-0.01, 0.0, 4.99, 5.0, 39.99, 40.0, 81.0, -45.0):
        assert column_index(x, L, nx) == int(np.floor(x * nx / L)) % nx


def test_deposit_to_columns_matches_a_per_column_oracle():
    """Each column holds exactly the grains whose centre lies in it, sliced in z with the column's area
    A/nx (the 1D oracle of test_averaging), and the columns' mean is the 1D deposit of all grains."""
    rng = np.random.default_rng(3)
    x, z, r, wx, wb = _grains(rng)
    faces = make_grid(15.0, dz_fine=0.25, z_fine_top=8.0, stretch=1.2)
    nx, n = 5, faces.size - 1
    phi, f, b = np.zeros((nx, n)), np.zeros((nx, n)), np.zeros((nx, n))
    assert deposit_to_columns(x, z, r, wx, wb, faces, L, AREA, phi, f, b) == 0
    col = np.floor(np.mod(x, L) * nx / L).astype(int)
    for c in range(nx):
        sel = col == c
        expect = deposit_oracle(z[sel], r[sel], wx[sel], wb[sel], faces, AREA / nx)
        for got, want in zip((phi[c], f[c], b[c]), expect):
            np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-12)
    one = [np.zeros(n), np.zeros(n), np.zeros(n)]
    deposit_to_cells(z, r, wx, wb, faces, AREA, *one)
    for got, want in zip((phi, f, b), one):
        np.testing.assert_allclose(got.mean(axis=0), want, rtol=1e-12, atol=1e-14)


def _bilinear_oracle(x, z, faces, u, length):
    """Periodic bilinear interpolation by padding the column-centre grid with one wrapped column each side."""
    nx = u.shape[0]
    xc = (np.arange(-1, nx + 1) + 0.5) * length / nx
    up = np.vstack([u[-1:], u, u[:1]])
    out = np.empty(x.size)
    for i, (xi, zi) in enumerate(zip(np.mod(x, length), np.clip(z, faces[0], faces[-1]))):
        col = np.array([np.interp(zi, faces, up[c]) for c in range(nx + 2)])
        out[i] = np.interp(xi, xc, col)
    return out


@pytest.mark.parametrize("nx", [1, 2, 7])
def test_interpolate_velocity_xz_matches_bilinear_oracle(nx):
    rng = np.random.default_rng(nx)
    x, z, _, _, _ = _grains(rng, 200)
    faces = make_grid(15.0, dz_fine=0.5, z_fine_top=6.0, stretch=1.3)
    u = rng.normal(size=(nx, faces.size))
    out = np.empty(x.size)
    assert interpolate_velocity_xz(x, z, faces, u, L, out) == 0
    np.testing.assert_allclose(out, _bilinear_oracle(x, z, faces, u, L), rtol=1e-12, atol=1e-12)
    if nx == 1:  # the column case is the 1D interpolation
        ref = np.empty(x.size)
        interpolate_velocity(z, faces, u[0], ref)
        np.testing.assert_allclose(out, ref, rtol=1e-14, atol=1e-14)
