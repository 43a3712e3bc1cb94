"""Coupled x–z channel (OpenFOAM solve_2d + DEM): a bump bed of grains accelerates the flow over its crest.

Scene: s = 2.65, Ga = 50, Θ = 0.2, a 40 d slab with a cos² bump 3 d high and 20 d wide (bed.py), 10 columns
of 4 d, 2 time units (7 coupling calls). Expectation: at a fixed height above the local bed surface the flow
over the crest is faster than over the flat part. Continuity over a bump of height h under a flow of depth
H ≈ 15 d bounds the outer (inviscid) speed-up by H/(H − h) ≈ 1.25; near the bed the crest sits in faster fluid
than the sheltered flat part (inner layer), so the ratio is larger there (the uncoupled solve_2d test
measured 1.94 at 2 d above a 1.5 d bump). Asserted: ratio at 2 d above the bed > 1.1 (sign and a clear
magnitude), < 2.5 (no runaway), and it decreases with height; plus exact momentum exchange.
Measured (default x-mean closure): 1.556 at 2 d, 1.125 at 6 d above the local bed (per-column closure:
1.535, 1.147); ~25 s on the 2-core machine.
"""
import numpy as np
import pytest

from openfoam_support import OPENFOAM_MARKS

from demcouple import api

pytestmark = OPENFOAM_MARKS
NX = 10


def surface_heights(z_faces, phi_xz, fraction=0.3):
    """Highest cell centre with φ ≥ fraction per column [d] (the local bed surface)."""
    zc = 0.5 * (z_faces[1:] + z_faces[:-1])
    return np.array([zc[np.nonzero(p >= fraction)[0][-1]] for p in phi_xz])


def test_bump_accelerates_the_coupled_flow_over_its_crest(make_scene, tmp_path):
    scene = make_scene(domain={"length": 40.0, "bed_layers": 5.0, "height": 25.0},
                       fluid={"backend": "openfoam", "coupling_interval": 300,
                              "openfoam": {"dims": 2, "nx": NX, "n_cells": 60, "bed_profile": "bump",
                                           "bump_height": 3.0, "bump_width": 20.0}})
    sim = api.prepare(scene, tmp_path)
    exchanged = []
    apply = sim._apply_fluid_forces

    def apply_and_check():
        apply()
        exchanged.append(float(np.sum(sim.fluid_force[:, 0])))

    sim._apply_fluid_forces = apply_and_check
    try:
        sim.run(2.0)
    finally:
        sim.close()
    ch = sim.channel_profile
    assert ch.u.shape == (NX, sim.z_faces.size)
    assert np.all(np.isfinite(ch.u)) and np.abs(ch.w).max() < 0.5 * np.abs(ch.u).max()
    # momentum: the last interval's drag on the grains equals the column sources the fluid received
    dz = np.diff(sim.z_faces)
    n = sim.coupling_interval
    grains = np.mean(exchanged[-n:])
    fluid = float(np.sum(sim.last_drag_force_density * dz)) * sim.area
    assert abs(fluid - grains) < 1e-9 * abs(grains)
    surf = surface_heights(sim.z_faces, ch.phi)
    crest = int(np.argmax(surf))
    x = ch.x
    flat = np.abs(x - 20.0) > 12.0
    assert surf[crest] - surf[flat].mean() > 1.5  # the bump is still there
    ratio = {}
    for dz_above in (2.0, 6.0):
        u = np.array([np.interp(s + dz_above, sim.z_faces, uu) for s, uu in zip(surf, ch.u)])
        ratio[dz_above] = u[crest] / u[flat].mean()
    print(f"crest speed-up at 2 d, 6 d above the local bed: {ratio[2.0]:.3f}, {ratio[6.0]:.3f}")
    assert 1.1 < ratio[2.0] < 2.5, ratio
    assert ratio[6.0] < ratio[2.0], ratio


@pytest.mark.slow
def test_coupled_channel_resume_is_bit_identical(make_scene, tmp_path):
    """A coupled x–z run checkpointed at the first coupling boundary after t = 0.5 (t = 0.67), continued past it
    (to t = 1.01) in the same folder, then resumed there from the checkpoint (the same CFD case, whose latest
    time directory is now newer than the checkpoint) ends with the grains and u(x, z) of the uninterrupted run,
    bit for bit. 300 SIMPLE iterations per call, so the calls are not converged and OpenFOAM's restart state
    (w, p, phi, ν_OF, the last equilibrium columns) matters. Before the fix the first call after the resume
    started from u_prev with the newer case's w and p: u(x, z) 0.047 apart. ~100 s on the 2-core machine."""
    from demcouple.io.checkpoint import load_checkpoint, restore, save_checkpoint

    scene = make_scene(domain={"length": 40.0, "bed_layers": 5.0, "height": 25.0},
                       fluid={"backend": "openfoam", "coupling_interval": 300,
                              "openfoam": {"dims": 2, "nx": 4, "n_cells": 40, "max_iterations": 300,
                                           "bed_profile": "bump", "bump_height": 3.0, "bump_width": 20.0}})
    bed = api.settle(scene)

    def new(run_dir):
        run_dir.mkdir(exist_ok=True)
        return api.prepare(scene, run_dir, bed=bed)

    ref = new(tmp_path / "ref")
    ref.run(1.0)
    half = new(tmp_path / "half")
    half.run(0.5)
    save_checkpoint(half)
    half.run(0.75)
    meta, arrays, _ = load_checkpoint(tmp_path / "half")
    again = new(tmp_path / "half")
    restore(again, meta, arrays)
    again.run(1.0)
    assert again.step == ref.step
    np.testing.assert_array_equal(again.fluid_velocity_xz, ref.fluid_velocity_xz)
    np.testing.assert_array_equal(again.state.position, ref.state.position)
