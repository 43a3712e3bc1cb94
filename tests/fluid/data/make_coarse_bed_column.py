"""Regenerate coarse_bed_column.npz: the fluid inputs of a coupled call on which the column once stalled.

    .venv/bin/python tests/fluid/data/make_coarse_bed_column.py [--duration 40]

Runs tests/conftest.py's SMALL_SCENE (20 d slab, 5 layers, run.seed = 1) with s = 2.65, Ga = 2000, Θ = 0.5
(about 7 mm gravel in water) and wraps its fluid's ``solve`` (the Simulation is not edited). Each call is
first tried with the solver as it was before Anderson mixing (``strategies = ((0, inf),)``, relaxations 1, 0.5, 0.25
with a cold restart); the inputs (φ, f, B, u_prev = the backend's previous solution) of the first call on
which all three fail are written, with the grid and a ``meta`` JSON (scene, time, code). The run itself
continues with the current solver. Takes a few minutes; stops at the first such call.
"""
import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))  # tests/ (conftest.SMALL_SCENE)
sys.path.insert(0, str(HERE.parents[2]))


def main():
    from conftest import SMALL_SCENE, _merge

    from demcouple.bed import prepare_bed
    from demcouple.scene import scene_from_dict
    from demcouple.coupling.backends import FluidSolverError
    from demcouple.fluid.mixing_length import MixingLengthColumn
    from demcouple.simulation import Simulation, make_state

    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=40.0)
    args = ap.parse_args()
    physics = {"s": 2.65, "Ga": 2000.0, "Theta": 0.5}
    scene = scene_from_dict(_merge(SMALL_SCENE, {"physics": physics, "run": {"bed_cache": tempfile.mkdtemp()}}))
    bed, _, _ = prepare_bed(scene)
    sim = Simulation(scene, make_state(scene, bed), tempfile.mkdtemp())
    column = sim.fluid.column
    found = {}

    def solve(phi, f, B=None, u_prev=None, initial=None):
        if column.last_u is not None and not found:
            old = MixingLengthColumn(column.faces, column.rho_f, column.nu, column.tau, column.kappa, column.R_c,
                                     column.tolerance, column.max_iterations, strategies=((0, math.inf),))
            old.last_u = column.last_u.copy()
            try:
                old.solve(phi, f, B)
            except FluidSolverError:
                found.update(phi=np.array(phi), f=np.array(f), B=np.array(B), u_prev=column.last_u.copy(),
                             t=sim.time)
                raise StopIteration
        return MixingLengthColumn.solve(column, phi, f, B, u_prev, initial)

    column.solve = solve
    try:
        sim.run(args.duration)
    except StopIteration:
        pass
    if not found:
        sys.exit(f"no stalling call in {args.duration} time units; nothing written")
    code = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=HERE, capture_output=True,
                          text=True).stdout.strip()
    meta = dict(physics, t=float(found.pop("t")), code=code,
                source="tests/fluid/data/make_coarse_bed_column.py (SMALL_SCENE, run.seed = 1)")
    np.savez_compressed(HERE / "coarse_bed_column.npz", faces=column.faces, meta=json.dumps(meta), **found)
    print("t =", meta["t"], "written", HERE / "coarse_bed_column.npz")


if __name__ == "__main__":
    main()
