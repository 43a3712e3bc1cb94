"""The VTKWriter series opens in ParaView itself (pvpython, when installed) and in pyvista (always)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import types
from pathlib import Path

import numpy as np
import pytest

from demcouple.io import vtk

GRAIN_ARRAYS = ["angular_velocity", "contact_count", "drag", "glued", "radius", "velocity"]
FRAMES = [(0.0, 5, True), (0.5, 7, False), (1.0, 12, True)]  # (time, n_grains, has fluid profile)
N_CELLS = 16

# Runs under pvpython (ParaView's own Python): reads each .pvd with ParaView's PVD reader, steps through
# its time steps and prints what ParaView sees, as JSON on one line.
PVPYTHON_SCRIPT = r"""
import json, sys
from paraview.simple import PVDReader
out = {}
for pvd in sys.argv[1:]:
    reader = PVDReader(FileName=pvd)
    times = list(reader.TimestepValues or [])
    frames = []
    for t in times:
        reader.UpdatePipeline(t)
        info = reader.GetDataInformation()
        frames.append({
            "n_points": info.GetNumberOfPoints(), "n_cells": info.GetNumberOfCells(),
            "point_arrays": sorted(reader.PointData.keys()), "cell_arrays": sorted(reader.CellData.keys()),
            "ranges": {k: list(reader.PointData[k].GetRange(-1)) for k in reader.PointData.keys()},
        })
    out[pvd] = {"times": times, "frames": frames}
print("JSON:" + json.dumps(out))
"""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A run folder written by VTKWriter from stand-in simulations; returns (folder, sims)."""
    rng = np.random.default_rng(7)
    root = tmp_path_factory.mktemp("run")
    writer = vtk.VTKWriter(root, interval=0.5)
    sims = []
    for step, (t, n, has_fluid) in enumerate(FRAMES):
        z = np.linspace(0.0, 20.0, N_CELLS + 1)
        profile = types.SimpleNamespace(z=z, u=np.sqrt(z) * (1 + t), l_m=0.4 * z, tau_f=np.ones(N_CELLS),
                                        phi=np.full(N_CELLS, 0.3)) if has_fluid else None
        counts = rng.integers(0, 6, n)
        state = types.SimpleNamespace(position=rng.uniform(0, 10, (n, 3)), velocity=rng.normal(size=(n, 3)),
                                      omega=rng.normal(size=(n, 3)), radius=rng.uniform(0.4, 0.6, n),
                                      fixed=np.zeros(n, np.uint8))
        sim = types.SimpleNamespace(time=t, step=step, state=state, contact_count=lambda c=counts: c,
                                    fluid_force=rng.normal(size=(n, 3)), fluid_profile=profile)
        assert writer.is_due(t)
        writer.write(sim)
        sims.append(sim)
    writer.close()
    return root, sims


def _expected():
    grains = {"times": [t for t, _, _ in FRAMES], "n_points": [n for _, n, _ in FRAMES]}
    fluid_times = [t for t, _, f in FRAMES if f]
    return grains, fluid_times


def _check(seen_grains, seen_fluid, sims):
    grains, fluid_times = _expected()
    assert seen_grains["times"] == grains["times"]
    assert [f["n_points"] for f in seen_grains["frames"]] == grains["n_points"]
    assert [f["n_cells"] for f in seen_grains["frames"]] == grains["n_points"]  # one vertex per grain
    for f in seen_grains["frames"]:
        assert f["point_arrays"] == GRAIN_ARRAYS
    assert seen_fluid["times"] == fluid_times
    for f in seen_fluid["frames"]:
        assert (f["n_points"], f["n_cells"]) == (N_CELLS + 1, N_CELLS)
        assert f["point_arrays"] == ["l_m", "u"] and f["cell_arrays"] == ["phi", "tau_f"]


@pytest.mark.skipif(shutil.which("pvpython") is None, reason="ParaView's pvpython is not installed")
def test_series_opens_in_paraview(run_dir):
    root, sims = run_dir
    pvds = [str(root / "vtk" / "grains.pvd"), str(root / "vtk" / "fluid.pvd")]
    proc = subprocess.run([shutil.which("pvpython"), "-c", PVPYTHON_SCRIPT, *pvds],
                          capture_output=True, text=True, timeout=120)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("JSON:")]
    assert proc.returncode == 0 and lines, proc.stdout + proc.stderr
    seen = json.loads(lines[-1][5:])
    _check(seen[pvds[0]], seen[pvds[1]], sims)
    for frame, sim in zip(seen[pvds[0]]["frames"], sims):  # the values ParaView reads are ours
        r = sim.state.radius
        assert frame["ranges"]["radius"] == [r.min(), r.max()]
        speed = np.linalg.norm(sim.state.velocity, axis=1)
        assert frame["ranges"]["velocity"] == pytest.approx([speed.min(), speed.max()], rel=1e-12)


def test_series_opens_in_pyvista(run_dir):
    import pyvista as pv

    root, sims = run_dir
    seen = {}
    for name in ("grains", "fluid"):
        reader = pv.get_reader(str(root / "vtk" / f"{name}.pvd"))
        frames = []
        for t in reader.time_values:
            reader.set_active_time_value(t)
            block = reader.read()
            assert block.n_blocks == 1
            mesh = block[0]
            frames.append({"n_points": mesh.n_points, "n_cells": mesh.n_cells,
                           "point_arrays": sorted(mesh.point_data.keys()),
                           "cell_arrays": sorted(mesh.cell_data.keys()), "mesh": mesh})
        seen[name] = {"times": list(reader.time_values), "frames": frames}
    _check(seen["grains"], seen["fluid"], sims)
    for frame, sim in zip(seen["grains"]["frames"], sims):
        np.testing.assert_array_equal(frame["mesh"].points, sim.state.position)
        np.testing.assert_array_equal(frame["mesh"].point_data["drag"], sim.fluid_force)
    # each file on its own, as pyvista.read opens it
    for t, f in vtk.read_pvd(root / "vtk" / "grains.pvd"):
        assert pv.read(root / "vtk" / f).n_points == dict((tt, n) for tt, n, _ in FRAMES)[t]


def _purple_fraction(png):
    """Share of pixels in the dark purple that viridis gives to resting grains (68, 1, 84), shaded."""
    import pyvista as pv

    shot = pv.read(png)
    rgb = np.asarray(shot.point_data[shot.point_data.keys()[0]])[:, :3].astype(int)
    return float(np.mean((rgb[:, 1] < 25) & (rgb[:, 2] > 25) & (rgb[:, 0] > 0.5 * rgb[:, 2])))


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("pvpython") is None or shutil.which("xvfb-run") is None,
                    reason="needs ParaView's pvpython and xvfb-run (Debian: python3-paraview, xvfb)")
def test_example_script_renders_a_screenshot(tmp_path):
    # a resting bed of 400 grains and one moving grain, so almost every grain is drawn in dark purple
    ix, iy, iz = np.meshgrid(np.arange(20), np.arange(4), np.arange(5), indexing="ij")
    pos = np.c_[ix.ravel(), iy.ravel(), iz.ravel() + 0.5].astype(float)
    n = len(pos)
    vel = np.zeros((n, 3))
    vel[-1, 0] = 5.0
    z = np.linspace(0.0, 20.0, 21)
    state = types.SimpleNamespace(position=pos, velocity=vel, omega=np.zeros((n, 3)), radius=np.full(n, 0.5),
                                  fixed=np.zeros(n, np.uint8))
    sim = types.SimpleNamespace(time=0.0, step=0, state=state, contact_count=lambda: np.zeros(n, int),
                                fluid_force=np.zeros((n, 3)),
                                fluid_profile=types.SimpleNamespace(z=z, u=np.sqrt(z), l_m=0.4 * z,
                                                                    tau_f=np.ones(20), phi=np.zeros(20)))
    vtk.VTKWriter(tmp_path, interval=1.0).write(sim)

    script = Path(__file__).resolve().parents[2] / "examples" / "paraview_grains.py"
    png = tmp_path / "shot.png"
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}  # headless: the script uses xvfb-run
    proc = subprocess.run([shutil.which("pvpython"), str(script), str(tmp_path), "--screenshot", str(png),
                           "--resolution", "400", "300"], capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # the bed covers ~6 % of the frame; the fluid line, bars and text are not this purple (measured: 0.1 %)
    assert _purple_fraction(png) > 0.03
