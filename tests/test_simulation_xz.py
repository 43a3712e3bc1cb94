"""The x–z channel path of Simulation (fluid.openfoam.dims = 2) and the bump bed, without OpenFOAM.

The fluid is a test double, ``ColumnsChannel``: nx independent built-in columns, each solved with its own
φ, f, B (no x-coupling; OpenFOAM's ``solve_2d`` adds advection and pressure, tests/coupling/test_openfoam_2d.py).
It exercises what Simulation owns: per-column deposit, u(x, z) at the grains, the x-averaged profile for outputs,
VTK channel frames and checkpoints.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from demcouple.bed import bump_profile, prepare_bed
from demcouple.coupling.averaging import interpolate_velocity_xz
from demcouple.coupling.backends import BuiltinFluid, _scene_grid
from demcouple.io.checkpoint import load_checkpoint, restore, save_checkpoint
from demcouple.simulation import Simulation, make_state

NX = 4


class ColumnsChannel:
    """nx built-in columns side by side; the ``solve_2d`` interface of OpenFOAMFluid (ChannelProfile fields)."""

    def __init__(self, scene, nx=NX):
        self.nx = nx
        self.lx = float(scene.domain.length)
        self.columns = [BuiltinFluid(scene) for _ in range(nx)]
        self.z_faces = self.columns[0].z_faces
        self.inputs, self.outputs = [], []

    def solve_2d(self, phi, f, b):
        self.inputs.append(np.array(phi))
        profs = [c.solve(phi[i], f[i], b[i]) for i, c in enumerate(self.columns)]
        u = np.array([p.u for p in profs])
        self.outputs.append(u)
        return SimpleNamespace(x=(np.arange(self.nx) + 0.5) * self.lx / self.nx, z=self.z_faces.copy(), u=u,
                               w=np.zeros_like(u), l_m=np.array([p.l_m for p in profs]), phi=np.array(phi),
                               iterations=max(p.iterations for p in profs), change=0.0)

    def close(self):
        pass

    def state_dict(self):
        return {f"col{i}_{k}": v for i, c in enumerate(self.columns) for k, v in c.state_dict().items()}

    def load_state_dict(self, d):
        for i, c in enumerate(self.columns):
            c.load_state_dict({k.split("_", 1)[1]: v for k, v in d.items() if k.startswith(f"col{i}_")})


BUMP = {"dims": 2, "nx": NX, "bed_profile": "bump", "bump_height": 3.0, "bump_width": 30.0}


@pytest.fixture(scope="module")
def bump_scene(make_scene):
    return make_scene(domain={"length": 60.0, "bed_layers": 5.0}, fluid={"openfoam": BUMP})


def surface_profile(bed, length, bins):
    """Highest grain top per x bin [d]."""
    edges = np.linspace(0.0, length, bins + 1)
    top = bed.position[:, 2] + bed.radius
    k = np.clip(np.searchsorted(edges, bed.position[:, 0] % length, side="right") - 1, 0, bins - 1)
    return 0.5 * (edges[1:] + edges[:-1]), np.array([top[k == i].max() for i in range(bins)])


def test_bump_bed_carries_the_bump(bump_scene, make_scene):
    """The settled bed's surface follows h(x) = H cos²(π (x − L/2)/W) above the flat bed of the same seed
    (same glued layer and poured lattice; the bump grains come on top): crest H higher (within 25 %,
    grain-scale roughness), the flat part unchanged, and the extra grain count is ∫h dx = HW/2 times the
    quasi-2D number density 0.81/(π⟨d²⟩/4)."""
    bed, _, _ = prepare_bed(bump_scene)
    flat, _, _ = prepare_bed(make_scene(domain={"length": 60.0, "bed_layers": 5.0}))
    H, W, L = 3.0, 30.0, 60.0
    extra = bed.radius.size - flat.radius.size
    p = bump_scene.physics.polydispersity
    expected = 0.5 * H * W * 0.81 / (0.25 * math.pi * (1.0 + p * p / 3.0))
    assert abs(extra - expected) < 0.1 * expected
    x, top = surface_profile(bed, L, 12)
    _, flat_top = surface_profile(flat, L, 12)
    rise = top - flat_top
    h = bump_profile(x, L, H, W)
    crest = np.abs(x - L / 2) < 3
    far = h == 0.0
    assert 0.75 * H < rise[crest].mean() < 1.25 * H
    assert np.abs(rise[far]).max() < 0.6
    assert np.corrcoef(rise, h)[0, 1] > 0.9


def test_xz_channel_coupling(bump_scene, tmp_path):
    """Per-column deposit reaches the backend; grains feel u(x, z) of their column; outputs get the x-mean."""
    bed, _, _ = prepare_bed(bump_scene)
    fluid = ColumnsChannel(bump_scene)
    sim = Simulation(bump_scene, make_state(bump_scene, bed), tmp_path, fluid=fluid)
    assert sim.n_columns == NX
    sim.run(1.0)
    s = sim.state
    # the first solve saw the bed at rest: each column holds exactly the volume of the grains centred in it
    # (column area A/nx), and the bump's columns (1, 2) hold more than the flat ones
    x0 = bed.position[:, 0] % bump_scene.domain.length
    col = np.floor(x0 * NX / bump_scene.domain.length).astype(int)
    volume = 4.0 / 3.0 * np.pi * bed.radius**3
    solid = np.array([np.sum(p * np.diff(fluid.z_faces)) for p in fluid.inputs[0]]) * sim.area / NX
    np.testing.assert_allclose(solid, [volume[col == c].sum() for c in range(NX)], rtol=1e-12)
    assert solid[1:3].min() > solid[[0, 3]].max()
    # the grains' last drag used u(x, z) of the solve before the final one (the run ends at a boundary solve)
    np.testing.assert_array_equal(sim.fluid_velocity_xz, fluid.outputs[-1])
    u = np.empty(s.n)
    interpolate_velocity_xz(s.position[:, 0], s.position[:, 2], sim.z_faces, fluid.outputs[-2], s.box.length, u)
    np.testing.assert_array_equal(u, sim.u_at_grain)
    np.testing.assert_allclose(sim.fluid_profile.u, sim.channel_profile.u.mean(axis=0), rtol=1e-14)
    np.testing.assert_allclose(sim.fluid_profile.phi, sim.channel_profile.phi.mean(axis=0), rtol=1e-14)
    # tau_f of the x-mean balances the top stress minus the drag above (no drag at the top cell)
    assert abs(sim.fluid_profile.tau_f[-1] - bump_scene.physics.tau) < 1e-9
    # over the bump the columns are shallower: at a fixed height above the flat bed the flow is slower there
    # (local-equilibrium columns have no continuity; that is OpenFOAM's job) -- a sign check of the x mapping
    k = np.searchsorted(sim.z_faces, 8.0)
    assert sim.fluid_velocity_xz[1:3, k].max() < sim.fluid_velocity_xz[[0, 3], k].min()


def test_xz_checkpoint_resume_is_bit_identical(bump_scene, tmp_path):
    bed, _, _ = prepare_bed(bump_scene)

    def new(run_dir):
        run_dir.mkdir(exist_ok=True)
        return Simulation(bump_scene, make_state(bump_scene, bed), run_dir, fluid=ColumnsChannel(bump_scene))

    ref = new(tmp_path / "ref")
    ref.run(1.0)
    half = new(tmp_path / "half")
    half.run(0.5)
    save_checkpoint(half)
    meta, arrays, _ = load_checkpoint(tmp_path / "half")
    again = new(tmp_path / "half")
    restore(again, meta, arrays)
    again.run(1.0)
    assert again.step == ref.step
    np.testing.assert_array_equal(again.state.position, ref.state.position)
    np.testing.assert_array_equal(again.fluid_velocity_xz, ref.fluid_velocity_xz)


def test_scene_grid_keeps_the_crest_in_the_fine_layer(bump_scene, make_scene):
    fine = _scene_grid(bump_scene)
    flat = _scene_grid(make_scene(domain={"length": 60.0, "bed_layers": 5.0}))
    dz = bump_scene.fluid.grid_dz
    top_fine = lambda f: f[np.nonzero(np.diff(f) <= dz * (1 + 1e-9))[0][-1] + 1]  # noqa: E731
    assert top_fine(fine) == pytest.approx(top_fine(flat) + 3.0, abs=dz)


def test_xz_channel_vtk_frames(make_scene, tmp_path):
    """vtk/fluid_xz.pvd indexes .vtr frames holding u, w, φ per column and cell (VTK order: x fastest)."""
    import pyvista as pv

    from demcouple.io.vtk import PVDCollection

    scene = make_scene(domain={"length": 60.0, "bed_layers": 5.0}, fluid={"openfoam": BUMP},
                       run={"vtk_interval": 0.5})
    bed, _, _ = prepare_bed(scene)
    fluid = ColumnsChannel(scene)
    sim = Simulation(scene, make_state(scene, bed), tmp_path, fluid=fluid)
    sim.open_outputs()
    sim.run(0.5)
    sim.close()
    entries = PVDCollection(tmp_path / "vtk" / "fluid_xz.pvd", append=True).entries
    assert len(entries) == 2
    mesh = pv.read(tmp_path / "vtk" / entries[-1][1])
    n = sim.z_faces.size - 1
    assert mesh.n_cells == NX * n
    # the t = 0.5 frame is written after the step that reaches it, before that boundary's solve
    u_nodes, phi = fluid.outputs[-2], fluid.inputs[-2]
    u = np.asarray(mesh.cell_data["u"]).reshape(n, NX).T
    np.testing.assert_allclose(u, 0.5 * (u_nodes[:, 1:] + u_nodes[:, :-1]), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(mesh.cell_data["phi"]).reshape(n, NX).T, phi, rtol=1e-12)
    np.testing.assert_allclose(mesh.bounds[:2], [0.0, 60.0])
