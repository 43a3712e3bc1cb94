"""Why every periodic length must hold two contact distances (issue 10 item 2): the contact kernels take the
minimum image only, so a pair that touches through two images is counted once when a period is shorter than
2 d_max, and exactly as a brute force over all images counts it when the period is at least 2 d_max."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from demcouple.dem.system import ContactParameters, DEMSystem
from demcouple.state import Box, ParticleState


def contacts_over_all_images(position, radius, length, width):
    """Touching (pair, image) combinations, images -1, 0, 1 in x and y (oracle)."""
    n, count = len(radius), 0
    for i, j in itertools.combinations(range(n), 2):
        for kx, ky in itertools.product((-1, 0, 1), repeat=2):
            d = position[j] - position[i] + np.array([kx * length, ky * width, 0.0])
            count += np.linalg.norm(d) < radius[i] + radius[j]
    return int(count)


@pytest.mark.parametrize("width,expected", [(2.0, 2), (2.1, 2), (2.4, 1), (3.0, 1)])
def test_minimum_image_counts_every_contact_only_for_periods_of_two_contact_distances(width, expected):
    """Two of the largest grains (d_max = 1.2, polydispersity 0.2) 1.0 d apart across y: through the image at
    width - 1.0 they touch a second time while width < 2.2 (any separation: width < 2 d_max = 2.4), and a
    minimum-image kernel sees one contact only."""
    position = np.array([[5.0, 0.1, 5.0], [5.0, 1.1, 5.0]])
    radius = np.full(2, 0.6)
    state = ParticleState.from_arrays(position, radius, np.zeros(2), Box(10.0, width, 20.0))
    system = DEMSystem(state, ContactParameters(2618.0, 748.0, 0.9, 0.5), 1e-4, np.zeros(3), 0.3)
    oracle = contacts_over_all_images(position, radius, 10.0, width)
    assert oracle == (2 if width - 1.0 < 1.2 else 1)
    assert system.n_contacts() == 1
    assert (system.n_contacts() == oracle) == (expected == 1)
