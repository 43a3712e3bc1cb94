"""Regenerate moving_bed_inputs.npz: the fluid inputs of two coupling calls of a real mobile-bed run.

    .venv/bin/python tests/coupling/data/make_moving_bed_inputs.py

Runs the coupled scene of tests/coupling/test_openfoam.py (20 d slab, s = 2.65, Ga = 50, Θ = 0.2, built-in
fluid on its own 169-cell grid, coupling_interval 500 = 0.56 time units) for 17 time units and records, for
every call of ``Simulation.solve_fluid``, the averaged (φ, f, B) it passes to the backend, the profile u_prev
the drag was measured with (the backend's previous solution) and the built-in solution u. Calls 18 and 28
(t = 10.1 and 15.7, the bed moving; |u − u_prev| = 0.3–0.8 u*) are kept. The Simulation is only wrapped
(its fluid's ``solve``), not edited. Takes a few seconds.
"""
import copy
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE.parents[2]))

KEEP = (18, 28)


def main():
    from test_openfoam import COUPLED_SCENE

    from demcouple.bed import prepare_bed
    from demcouple.scene import scene_from_dict
    from demcouple.simulation import Simulation, make_state

    d = copy.deepcopy(COUPLED_SCENE)
    d["fluid"]["backend"] = "builtin"
    d["run"]["duration"] = 17.0
    rec = {k: [] for k in ("phi", "f", "B", "u_prev", "u", "t")}
    with tempfile.TemporaryDirectory() as tmp:
        d["run"]["bed_cache"] = str(Path(tmp) / "beds")
        scene = scene_from_dict(d)
        bed, _, _ = prepare_bed(scene)
        sim = Simulation(scene, make_state(scene, bed), Path(tmp) / "run")
        col = sim.fluid.column
        solve = sim.fluid.solve

        def recording(phi, f, B):
            up = col.last_u.copy() if col.last_u is not None else np.zeros(col.n_cells + 1)
            out = solve(phi, f, B)
            for k, v in (("phi", phi), ("f", f), ("B", B), ("u_prev", up), ("u", out.u)):
                rec[k].append(np.array(v, dtype=np.float64))
            rec["t"].append(sim.time)
            return out

        sim.fluid.solve = recording
        sim.run()
        sim.close()
    keep = list(KEEP)
    np.savez_compressed(HERE / "moving_bed_inputs.npz", faces=col.faces, rho_f=col.rho_f, nu=col.nu, tau=col.tau,
                        kappa=col.kappa, R_c=col.R_c, call=np.array(keep),
                        **{k: np.array(v)[keep] for k, v in rec.items()})
    print(f"{len(rec['t'])} calls; kept {keep} at t = {np.array(rec['t'])[keep]}")


if __name__ == "__main__":
    main()
