"""Round trips of the VTK writers/readers, the atomic .pvd index and the VTKWriter plug-in."""
from __future__ import annotations

import copy
import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest

from demcouple.io import vtk

PARTICLE_NAMES = {"radius", "velocity", "angular_velocity", "contact_count", "glued", "drag"}


@pytest.fixture
def rng():
    return np.random.default_rng(20240605)


def make_grains(rng, n):
    return dict(
        position=rng.uniform(0.0, 20.0, (n, 3)),
        radius=rng.uniform(0.4, 0.6, n),
        velocity=rng.normal(size=(n, 3)),
        omega=rng.normal(size=(n, 3)),
        n_contacts=rng.integers(0, 9, n),
        fixed=(rng.random(n) < 0.2).astype(np.uint8),
        fluid_force=rng.normal(size=(n, 3)),
    )


def make_profile(n_cells, scale=1.0):
    z = np.linspace(0.0, 30.0, n_cells + 1) ** 1.2
    return types.SimpleNamespace(
        z=z, u=scale * np.sqrt(z), l_m=0.4 * z, tau_f=scale * np.linspace(1.0, 0.0, n_cells),
        phi=np.clip(0.6 - 0.1 * z[:-1], 0.0, None),
    )


def make_sim(rng, n, time=0.0, step=0, profile=True):
    g = make_grains(rng, n)
    state = types.SimpleNamespace(position=g["position"], velocity=g["velocity"], omega=g["omega"],
                                  radius=g["radius"], fixed=g["fixed"])
    counts = g["n_contacts"]
    return types.SimpleNamespace(time=time, step=step, state=state, contact_count=lambda: counts,
                                 fluid_force=g["fluid_force"],
                                 fluid_profile=make_profile(40) if profile else None)


@pytest.mark.parametrize("byte_format", vtk.BYTE_FORMATS)
def test_particles_round_trip(tmp_path, rng, byte_format):
    g = make_grains(rng, 57)
    g["fixed"] = g["fixed"].astype(bool)  # bool is accepted and stored as uint8
    tag = np.arange(57, dtype=np.int64)
    vtk.write_particles(tmp_path / "g.vtu", **g, byte_format=byte_format, tag=tag, field_data={"time": 1.25})
    back = vtk.read_particles(tmp_path / "g.vtu")
    for key, value in g.items():
        # float64 stored in binary is exact; VTK's ASCII writer prints 17 significant digits, also exact
        np.testing.assert_array_equal(back[key], value, err_msg=key)
    assert back["fixed"].dtype == np.uint8 and back["n_contacts"].dtype == np.int32
    np.testing.assert_array_equal(back["tag"], tag)
    assert back["field_data"]["time"][0] == 1.25


def test_particle_array_names_in_file(tmp_path, rng):
    import pyvista as pv

    vtk.write_particles(tmp_path / "g.vtu", **make_grains(rng, 10))
    mesh = pv.read(tmp_path / "g.vtu")
    assert set(mesh.point_data.keys()) == PARTICLE_NAMES
    assert mesh.n_points == 10 and mesh.n_cells == 10
    assert set(np.unique(mesh.celltypes)) == {pv.CellType.VERTEX}
    head = (tmp_path / "g.vtu").read_bytes()[:400]
    assert b'compressor="vtkZLibDataCompressor"' in head  # compressed, appended raw binary
    assert b"<AppendedData encoding=\"raw\">" in (tmp_path / "g.vtu").read_bytes()


def test_particles_shape_checked(tmp_path, rng):
    g = make_grains(rng, 5)
    g["radius"] = g["radius"][:4]
    with pytest.raises(ValueError, match="radius"):
        vtk.write_particles(tmp_path / "g.vtu", **g)
    assert not list(tmp_path.iterdir())  # nothing half-written left behind


def test_profile_round_trip(tmp_path):
    p = make_profile(25)
    vtk.write_profile(tmp_path / "f.vtp", p.z, {"u": p.u, "l_m": p.l_m}, {"phi": p.phi, "tau_f": p.tau_f}, x=-3.5)
    back = vtk.read_profile(tmp_path / "f.vtp")
    np.testing.assert_array_equal(back["z"], p.z)
    assert back["x"] == -3.5
    np.testing.assert_array_equal(back["point_data"]["u"], p.u)
    np.testing.assert_array_equal(back["point_data"]["l_m"], p.l_m)
    np.testing.assert_array_equal(back["cell_data"]["phi"], p.phi)
    np.testing.assert_array_equal(back["cell_data"]["tau_f"], p.tau_f)


def test_profile_is_a_line_of_segments(tmp_path):
    import pyvista as pv

    p = make_profile(12)
    vtk.write_profile(tmp_path / "f.vtp", p.z, {"u": p.u}, {"phi": p.phi})
    mesh = pv.read(tmp_path / "f.vtp")
    assert mesh.n_points == 13 and mesh.n_lines == 12
    np.testing.assert_array_equal(mesh.lines.reshape(-1, 3)[:, 1:], np.c_[np.arange(12), np.arange(1, 13)])


def test_pvd_times_and_files(tmp_path):
    times = [0.0, 0.1, 0.2 + 1e-17, 1.0 / 3.0, 12345.678901234567]
    pvd = vtk.PVDCollection(tmp_path / "a.pvd")
    assert vtk.read_pvd(tmp_path / "a.pvd") == []  # valid even before the first frame
    for i, t in enumerate(times):
        pvd.add(t, f"a_{i:06d}.vtu")
        assert vtk.read_pvd(tmp_path / "a.pvd") == [(tt, f"a_{j:06d}.vtu") for j, tt in enumerate(times[: i + 1])]
    assert [p.name for p in tmp_path.iterdir()] == ["a.pvd"]  # no temporary files left


def test_pvd_add_is_atomic(tmp_path, monkeypatch):
    pvd = vtk.PVDCollection(tmp_path / "a.pvd")
    pvd.add(0.0, "a_0.vtu")
    before = (tmp_path / "a.pvd").read_bytes()
    seen = []

    def failing_replace(src, dst):  # the process "dies" between writing the new index and renaming it
        seen.append((Path(src).parent, Path(src).read_bytes()))
        raise KeyboardInterrupt

    monkeypatch.setattr(vtk.os, "replace", failing_replace)
    with pytest.raises(KeyboardInterrupt):
        pvd.add(1.0, "a_1.vtu")
    assert (tmp_path / "a.pvd").read_bytes() == before  # the old index is untouched
    assert seen and seen[0][0] == tmp_path and b"a_1.vtu" in seen[0][1]  # temp file in the same folder
    assert [p.name for p in tmp_path.iterdir()] == ["a.pvd"]


def test_pvd_survives_sigkill(tmp_path):
    """A process killed while appending frames leaves a parsable index of consecutive frames."""
    script = (
        "import sys; from demcouple.io.vtk import PVDCollection\n"
        "p = PVDCollection(sys.argv[1])\n"
        "for i in range(10**6): p.add(0.5 * i, f'g_{i:06d}.vtu')\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(vtk.__file__).parents[2]),
                                                        os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", script, str(tmp_path / "g.pvd")], env=env)
    try:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            if (tmp_path / "g.pvd").exists() and (tmp_path / "g.pvd").stat().st_size > 4000:
                break
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    entries = vtk.read_pvd(tmp_path / "g.pvd")
    assert len(entries) > 10
    assert entries == [(0.5 * i, f"g_{i:06d}.vtu") for i in range(len(entries))]


def test_read_pvd_rejects_foreign_xml(tmp_path):
    (tmp_path / "x.pvd").write_text('<?xml version="1.0"?><VTKFile type="UnstructuredGrid"/>')
    with pytest.raises(ValueError, match="Collection"):
        vtk.read_pvd(tmp_path / "x.pvd")


def test_schedule_time_interval(tmp_path, rng):
    writer = vtk.VTKWriter(tmp_path, interval=0.1)
    dt = 0.03
    due = []
    for step in range(40):
        t = step * dt  # round-off: 30 * 0.03 is 0.8999999999999999, still due at the multiple 0.9
        if writer.is_due(t):
            due.append(step)
            writer.write(make_sim(rng, 2, time=t, step=step, profile=False))
    # the first step at or after each multiple of 0.1 (aligned, not "interval after the last write")
    assert due == [0, 4, 7, 10, 14, 17, 20, 24, 27, 30, 34, 37]
    assert [e[0] for e in vtk.read_pvd(tmp_path / "vtk" / "grains.pvd")] == [s * dt for s in due]


def test_writer_with_stand_in_sim(tmp_path, rng):
    writer = vtk.VTKWriter(tmp_path, interval=0.5)
    sizes = [30, 30, 31]
    written_times = []
    sims = []
    t, step = 0.0, 0
    while len(written_times) < len(sizes):
        if writer.is_due(t):
            sim = make_sim(rng, sizes[len(written_times)], time=t, step=step,
                           profile=len(written_times) != 1)  # frame 1 has no fluid profile yet
            snapshot = copy.deepcopy({"state": vars(sim.state), "ff": sim.fluid_force,
                                      "prof": vars(sim.fluid_profile) if sim.fluid_profile else None})
            writer.write(sim)
            # the writer did not modify anything it read
            for k, v in snapshot["state"].items():
                np.testing.assert_array_equal(getattr(sim.state, k), v, err_msg=k)
                assert getattr(sim.state, k).dtype == v.dtype
            np.testing.assert_array_equal(sim.fluid_force, snapshot["ff"])
            if snapshot["prof"]:
                for k, v in snapshot["prof"].items():
                    np.testing.assert_array_equal(getattr(sim.fluid_profile, k), v, err_msg=k)
            assert sim.time == t and sim.step == step
            written_times.append(t)
            sims.append(sim)
        t += 0.2
        step += 1
    writer.close()
    assert written_times == pytest.approx([0.0, 0.6, 1.0], abs=1e-12)  # due at multiples of 0.5

    grains = vtk.read_pvd(tmp_path / "vtk" / "grains.pvd")
    assert [e[0] for e in grains] == written_times
    assert [e[1] for e in grains] == [f"grains_{i:06d}.vtu" for i in range(3)]
    fluid = vtk.read_pvd(tmp_path / "vtk" / "fluid.pvd")
    assert fluid == [(written_times[0], "fluid_000000.vtp"), (written_times[2], "fluid_000002.vtp")]
    for (tt, name), sim in zip(grains, sims):
        back = vtk.read_particles(tmp_path / "vtk" / name)
        np.testing.assert_array_equal(back["position"], sim.state.position)
        np.testing.assert_array_equal(back["omega"], sim.state.omega)
        np.testing.assert_array_equal(back["fixed"], sim.state.fixed)
        np.testing.assert_array_equal(back["n_contacts"], sim.contact_count())
        np.testing.assert_array_equal(back["fluid_force"], sim.fluid_force)
        assert back["field_data"]["time"][0] == tt and back["field_data"]["step"][0] == sim.step
    prof = vtk.read_profile(tmp_path / "vtk" / "fluid_000002.vtp")
    np.testing.assert_array_equal(prof["point_data"]["u"], sims[2].fluid_profile.u)
    np.testing.assert_array_equal(prof["cell_data"]["tau_f"], sims[2].fluid_profile.tau_f)
    assert prof["x"] == writer.profile_x


def test_writer_resume_has_no_gap_or_duplicate(tmp_path, rng):
    w = vtk.VTKWriter(tmp_path, interval=1.0)
    for k in range(5):  # frames at 0..4; the run is then "killed" and resumed from a checkpoint at t = 2.5
        w.write(make_sim(rng, 8, time=float(k)))
    w2 = vtk.VTKWriter(tmp_path, interval=1.0, resume_time=2.5)
    assert not w2.is_due(2.5) and w2.is_due(3.0)
    for k in (3, 4, 5):
        w2.write(make_sim(rng, 9, time=float(k)))
    grains = vtk.read_pvd(tmp_path / "vtk" / "grains.pvd")
    assert [e[0] for e in grains] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert [e[1] for e in grains] == [f"grains_{i:06d}.vtu" for i in range(6)]
    assert vtk.read_particles(tmp_path / "vtk" / "grains_000003.vtu")["radius"].size == 9  # rewritten


def test_size_estimate_bounds_real_files(tmp_path, rng):
    for n in (1, 200, 5000):
        vtk.write_particles(tmp_path / f"g{n}.vtu", **make_grains(rng, n))
        size = (tmp_path / f"g{n}.vtu").stat().st_size
        est = vtk.estimate_bytes_per_frame(n)
        # an upper bound, and not wildly pessimistic for large N (zlib gains ~30 % on this random state)
        assert size <= est and (n < 1000 or est < 1.6 * size), (n, size, est)
    p = make_profile(100)
    vtk.write_profile(tmp_path / "f.vtp", p.z, {"u": p.u, "l_m": p.l_m}, {"phi": p.phi, "tau_f": p.tau_f})
    fluid = (tmp_path / "f.vtp").stat().st_size
    assert fluid <= vtk.estimate_bytes_per_frame(0, 100) - vtk.estimate_bytes_per_frame(0)
    dt = vtk.interval_for_budget(2000, t_end=600.0, budget_bytes=200e6, n_fluid_cells=100)
    n_frames = int(600.0 / dt) + 1
    assert n_frames * vtk.estimate_bytes_per_frame(2000, 100) <= 200e6
