"""``averaging.deposit_to_cells_prefix`` (O(1) per grain) against ``deposit_to_cells`` (exact slices) and the
brute-force quadrature oracle of test_averaging."""
import numpy as np
import pytest

from demcouple.coupling.averaging import deposit_to_cells, deposit_to_cells_prefix
from demcouple.fluid.grid import make_grid
from tests.coupling.test_averaging import deposit_oracle

AREA = 100.0


def case(seed, n):
    rng = np.random.default_rng(seed)
    faces = np.ascontiguousarray(make_grid(60.0), dtype=np.float64)
    r = rng.uniform(0.4, 0.6, n)
    z = np.concatenate([rng.uniform(0.3, 9.0, n - n // 5), rng.uniform(-0.4, 61.0, n // 5)])  # bed, everywhere
    return faces, z, r, rng.normal(size=n), rng.uniform(size=n)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_prefix_deposit_equals_the_slice_deposit(seed):
    faces, z, r, wx, wb = case(seed, 3000)
    want = [np.full(faces.size - 1, 0.5) for _ in range(3)]
    got = [np.full(faces.size - 1, 0.5) for _ in range(3)]
    work = np.zeros((9, faces.size))
    deposit_to_cells(z, r, wx, wb, faces, AREA, *want)
    for _ in range(2):  # work is left zeroed: a second call adds the same again
        deposit_to_cells_prefix(z, r, wx, wb, faces, AREA, *got, work)
    assert not work.any()
    for g, w in zip(got, want):
        # the method's precision: ~1e-12 of the column's largest value (docstring of deposit_to_cells_prefix)
        np.testing.assert_allclose(g - 0.5, 2.0 * (w - 0.5), rtol=1e-9, atol=1e-11 * np.abs(w - 0.5).max())
        np.testing.assert_array_equal(g[w == 0.5], 0.5)  # cells no sphere spans: nothing, exactly
    dz = np.diff(faces)
    total_phi = np.sum((got[0] - 0.5) * dz) * AREA
    np.testing.assert_allclose(total_phi, 2.0 * np.sum(4.0 / 3.0 * np.pi * r ** 3), rtol=1e-12)
    np.testing.assert_allclose(np.sum((got[1] - 0.5) * dz) * AREA, 2.0 * wx.sum(), rtol=1e-11, atol=1e-11)


def test_prefix_deposit_equals_the_quadrature_oracle():
    faces, z, r, wx, wb = case(5, 40)
    got = [np.zeros(faces.size - 1) for _ in range(3)]
    deposit_to_cells_prefix(z, r, wx, wb, faces, AREA, *got, np.zeros((9, faces.size)))
    for g, w in zip(got, deposit_oracle(z, r, wx, wb, faces, AREA)):
        np.testing.assert_allclose(g, w, rtol=1e-8, atol=1e-10)


def test_simulation_step_with_the_prefix_deposit(make_scene, tmp_path):
    """Simulation.prefix_deposit (fluid.deposit = "prefix", the default): one coupled step from the same state gives the exact-slice step's
    accumulators to ~1e-12 and the same grain velocities, forces and dissipation sums bit for bit."""
    from demcouple import api

    sim = api.prepare(make_scene(physics={"Theta": 0.3}), tmp_path)
    try:
        sim.run(0.3)
        s = sim.state
        np.copyto(sim.velocity_before, s.velocity)
        saved = [a.copy() for a in (s.velocity, sim.phi_sum, sim.f_sum, sim.b_sum, sim.velocity_change_x)]
        results = []
        for prefix in (False, True):
            for a, b in zip((s.velocity, sim.phi_sum, sim.f_sum, sim.b_sum, sim.velocity_change_x), saved):
                a[:] = b
            sim.fused_coupling = True  # the one call, with the slice deposit, then with the prefix deposit
            sim.prefix_deposit = prefix
            sums = sim._apply_fluid_forces()
            results.append([np.array(sums), s.velocity.copy(), sim.fluid_force.copy(), sim.phi_sum.copy(),
                            sim.f_sum.copy(), sim.b_sum.copy()])
    finally:
        sim.close()
    exact, prefix = results
    for a, b in zip(exact[:3], prefix[:3]):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(exact[3:], prefix[3:]):
        assert np.abs(a).max() > 0.0
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-11 * np.abs(a).max())


def test_the_scene_chooses_the_deposit(make_scene, tmp_path):
    """``fluid.deposit``: "prefix" (the default) turns the prefix deposit on for the column, "slices" off; a
    short run with each stays within round-off growth of the other (the same shares, not the same bits)."""
    from demcouple import api
    from demcouple.scene import SceneError

    sims = {}
    for deposit in ("prefix", "slices"):
        overrides = {} if deposit == "prefix" else {"fluid": {"deposit": "slices"}}
        sim = api.prepare(make_scene(physics={"Theta": 0.3}, **overrides), tmp_path / deposit)
        try:
            assert sim.prefix_deposit is (deposit == "prefix")
            sim.run(0.2)
        finally:
            sim.close()
        sims[deposit] = sim
    a, b = sims["prefix"], sims["slices"]
    assert a.step == b.step > 0
    scale = np.abs(b.state.position).max()
    np.testing.assert_allclose(a.state.position, b.state.position, rtol=0, atol=1e-9 * scale)
    with pytest.raises(SceneError, match="fluid.deposit"):
        make_scene(fluid={"deposit": "exact"})
