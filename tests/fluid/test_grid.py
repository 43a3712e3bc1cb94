"""Fluid grid: faces, uniform fine layer, geometric stretching, exact top."""
import numpy as np
import pytest

from demcouple.fluid.grid import cell_centers, cell_widths, make_grid, refine


@pytest.mark.parametrize("z_top, dz, z_fine, stretch", [(300.0, 0.05, 20.0, 1.03), (1000.0, 0.02, 2.0, 1.1),
                                                        (57.3, 0.05, 12.01, 1.2)])
def test_faces_uniform_then_geometric(z_top, dz, z_fine, stretch):
    faces = make_grid(z_top, dz, z_fine, stretch)
    w = cell_widths(faces)
    assert faces[0] == 0.0 and faces[-1] == z_top
    assert np.all(w > 0.0)
    n_fine = int(np.ceil(z_fine / dz - 1e-9))
    np.testing.assert_allclose(w[:n_fine], dz, rtol=1e-12)
    assert faces[n_fine] >= z_fine - 1e-12
    ratio = w[n_fine + 1:] / w[n_fine:-1]
    np.testing.assert_allclose(ratio, stretch, rtol=1e-9)
    # the first stretched cell is within a factor close to 1 of stretch * dz
    assert 0.8 * dz <= w[n_fine] <= 1.3 * stretch * dz


def test_all_fine_when_fine_layer_reaches_top():
    faces = make_grid(5.0, 0.05, 20.0, 1.03)
    np.testing.assert_allclose(cell_widths(faces), 0.05, rtol=1e-12)
    assert faces[-1] == 5.0 and len(faces) == 101


def test_helpers_and_refine():
    faces = make_grid(100.0, 0.1, 3.0, 1.1)
    np.testing.assert_allclose(cell_centers(faces), 0.5 * (faces[1:] + faces[:-1]))
    fine = refine(faces, 3)
    assert len(fine) == 3 * (len(faces) - 1) + 1
    np.testing.assert_allclose(fine[::3], faces, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cell_widths(fine).reshape(-1, 3), np.repeat(cell_widths(faces), 3).reshape(-1, 3) / 3)


def test_rejects_bad_input():
    with pytest.raises(ValueError):
        make_grid(-1.0)
    with pytest.raises(ValueError):
        make_grid(10.0, stretch=0.9)
