"""x–z OpenFOAM channel against the built-in column on real per-column DEM inputs (docs/openfoam.md, "Coupled").

1. Runs the flat version of ``examples/bump_2d.toml`` (100 d, s = 2.65, Ga = 50, Θ = 0.2) for ``--spin-up`` time
   units with the built-in column on the channel's 60-cell grid, then deposits one coupling interval (500 steps)
   per column (25 columns of 4 d, ``averaging.deposit_to_columns``) as well as per cell.
2. Solves the channel with these inputs at the consistent linearisation point (u_prev = the profile the grains
   felt, in every column) for closure filters W = 1 (per column) and 0 (the x-mean), and compares the x-mean
   velocity with the built-in column of the x-mean inputs and with independent built-in columns (per column,
   then x-averaged).

Run: python benchmarks/openfoam_2d_vs_1d.py [--spin-up 8] [--iterations 2000]   (~2-4 min; needs OpenFOAM)
Measured 2026-12-15 (--spin-up 8, 2000 iterations, ~5 s per channel call): u_top ratio to the built-in column
0.987 (per-column closure), 1.016 (x-mean closure), independent columns 1.036. One call at a consistent
linearisation point is close; in a coupled run the per-column closure drifts far lower (docs/openfoam.md).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from demcouple import api  # noqa: E402
from demcouple.coupling.averaging import deposit_to_columns  # noqa: E402
from demcouple.coupling.backends import BuiltinFluid  # noqa: E402
from demcouple.fluid.grid import scene_grid as _scene_grid  # noqa: E402
from demcouple.coupling.openfoam import OpenFOAMFluid, resample_faces  # noqa: E402
from demcouple.fluid.mixing_length import MixingLengthColumn  # noqa: E402

NX, N_CELLS, INTERVAL = 25, 60, 500


def capture(spin_up: float, workdir: Path):
    """Per-column (phi, f, B) of one coupling interval of a built-in run, the profile the grains felt, faces."""
    scene = api.load_scene(ROOT / "examples" / "bump_2d.toml",
                       ["run.vtk_interval=0", "fluid.openfoam.bed_profile=", "fluid.backend=builtin",
                        "fluid.openfoam.dims=1", f"fluid.coupling_interval={INTERVAL}"])
    faces = resample_faces(_scene_grid(scene), N_CELLS)
    ph = scene.physics
    fluid = BuiltinFluid.from_parameters(ph.rho_f, ph.nu, ph.tau, faces)
    sim = api.prepare(scene, workdir, fluid=fluid)
    sim.run(spin_up)
    felt = sim.fluid_profile.u.copy()
    acc = [np.zeros((NX, N_CELLS)) for _ in range(3)]
    apply = sim._apply_fluid_forces

    def deposit_too():
        apply()
        s = sim.state
        deposit_to_columns(s.position[:, 0], s.position[:, 2], s.radius, sim.fluid_force[:, 0], sim.beta, faces,
                           s.box.length, sim.area, *acc)

    sim._apply_fluid_forces = deposit_too
    sim.run(spin_up + (INTERVAL - 0.5) * sim.dt)  # to the next coupling boundary: one interval
    phi, f, b = (a / INTERVAL for a in acc)
    return scene, faces, phi, f, b, felt


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spin-up", type=float, default=8.0)
    p.add_argument("--iterations", type=int, default=2000)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scene, faces, phi, f, b, felt = capture(args.spin_up, tmp / "run")
        ph = scene.physics
        col = MixingLengthColumn(faces, ph.rho_f, ph.nu, ph.tau, tolerance=1e-12, max_iterations=400)
        u1 = col.solve(phi.mean(0), f.mean(0), b.mean(0), u_prev=felt, initial=felt).u
        per_col = np.array([col.solve(phi[i], f[i], b[i], u_prev=felt, initial=felt).u for i in range(NX)])
        print(f"flat bed, {NX} columns of {scene.domain.length / NX:g} d, {N_CELLS} cells; u_prev = the profile the "
              f"grains felt (t = {args.spin_up:g})")
        print(f"{'model':34s} {'u_top':>8s} {'ratio to 1D':>12s} {'SIMPLE it.':>11s} {'s':>6s}")
        print(f"{'built-in column of the x-mean':34s} {u1[-1]:8.4f} {1.0:12.3f}")
        print(f"{'independent built-in columns':34s} {per_col[:, -1].mean():8.4f} {per_col[:, -1].mean() / u1[-1]:12.3f}")
        for width, name in ((1, "channel, per-column closure"), (0, "channel, x-mean closure (default)")):
            of = OpenFOAMFluid.from_parameters(ph.rho_f, ph.nu, ph.tau, faces, tmp / f"of{width}", nx=NX,
                                               lx=scene.domain.length, max_iterations=args.iterations,
                                               closure_filter=width)
            of.load_state_dict({"z_faces": faces, "u": np.repeat(felt[None], NX, 0)})
            t0 = time.perf_counter()
            prof = of.solve_2d(phi, f, b)
            u = prof.u[:, -1].mean()
            print(f"{name:34s} {u:8.4f} {u / u1[-1]:12.3f} {prof.iterations:11d} {time.perf_counter() - t0:6.1f}")
            of.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
