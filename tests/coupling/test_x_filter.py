"""The x-z channel's closure filter (openfoam._x_filter): a periodic moving average over columns."""
import numpy as np

from demcouple.coupling.openfoam import _x_filter


def test_x_filter_is_a_periodic_box_average():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(9, 4))
    np.testing.assert_array_equal(_x_filter(a, 1), a)
    got = _x_filter(a, 3)
    for i in range(9):
        np.testing.assert_allclose(got[i], (a[i - 1] + a[i] + a[(i + 1) % 9]) / 3.0, rtol=1e-14)
    np.testing.assert_allclose(_x_filter(a, 4), _x_filter(a, 5), rtol=1e-14)  # even widths round up
    np.testing.assert_allclose(_x_filter(a, 9), np.repeat(a.mean(0)[None], 9, 0), rtol=1e-14)
    np.testing.assert_allclose(_x_filter(a, 100), np.repeat(a.mean(0)[None], 9, 0), rtol=1e-14)
    np.testing.assert_allclose(_x_filter(a, 5).mean(0), a.mean(0), rtol=1e-12)  # the x-mean is kept
