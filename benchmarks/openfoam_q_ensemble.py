"""Steady Q* of the coupled OpenFOAM test scene over an ensemble of realisations, for both fluid backends.

    .venv/bin/python benchmarks/openfoam_q_ensemble.py [--builtin 16] [--openfoam 6] [--duration 60]

Scene: ``COUPLED_SCENE`` of tests/coupling/test_openfoam.py (20 d slab, s = 2.65, Ga = 50, Θ = 0.2, 169-cell
column, coupling_interval 500). Realisation k is the same run with the fluid profile multiplied by
(1 + k·1e-12) after every solve (k = 0, ±1, ±2, ...): a round-off-sized change, which the grains' chaos turns
into an independent realisation (Q*(t) 0.1 % apart at t = 3, 10 % at t = 6, long before the window t >= 25). Prints each run's mean Q* over t >= STEADY_FROM with
its block-averaging error, then per backend the ensemble mean, the run-to-run standard deviation and the
error of the ensemble mean. ~4 s per built-in run and ~25 s per OpenFOAM run on a shared 2-core machine.
"""
import argparse
import copy
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "coupling"))


def realisation(backend, k, duration, bed_cache):
    from test_openfoam import COUPLED_SCENE, STEADY_FROM

    from demcouple import api
    from demcouple.diagnostics.steady_averages import block_average

    d = copy.deepcopy(COUPLED_SCENE)
    d["fluid"]["backend"] = backend
    d["run"]["bed_cache"] = str(bed_cache)
    d["run"]["duration"] = float(duration)
    scene = api.load_scene(d)
    with tempfile.TemporaryDirectory() as tmp:
        sim = api.prepare(scene, tmp)
        solve = sim.fluid.solve
        factor = 1.0 + 1e-12 * k

        def perturbed(*args):
            prof = solve(*args)
            prof.u[:] *= factor
            return prof

        if k:
            sim.fluid.solve = perturbed
        sim.run()
        sim.close()
    t, q = np.asarray(sim.series["t"]), np.asarray(sim.series["Q_star"])
    return block_average(q[t >= STEADY_FROM])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--builtin", type=int, default=16, help="built-in realisations")
    ap.add_argument("--openfoam", type=int, default=6, help="OpenFOAM realisations")
    ap.add_argument("--duration", type=float, default=60.0)
    args = ap.parse_args()
    ks = [0, 1, -1, 2, -2, 3, -3, 4, -4, 5, -5, 6, -6, 7, -7, 8, -8, 9, -9]
    with tempfile.TemporaryDirectory() as beds:
        means = {}
        for backend, n in (("builtin", args.builtin), ("openfoam", args.openfoam)):
            means[backend] = []
            for k in ks[:n]:
                m = realisation(backend, k, args.duration, beds)
                means[backend].append(m.mean)
                print(f"{backend:<9} k = {k:+d}: Q* = {m.mean:.4f} +- {m.std_error:.4f} (block average)", flush=True)
    print(f"\n{'backend':<10}{'runs':>5}{'mean Q*':>10}{'sd (run to run)':>17}{'error of mean':>15}")
    for backend, v in means.items():
        v = np.asarray(v)
        if v.size:
            sd = v.std(ddof=1) if v.size > 1 else float("nan")
            print(f"{backend:<10}{v.size:>5}{v.mean():>10.4f}{sd:>17.4f}{sd / np.sqrt(v.size):>15.4f}")


if __name__ == "__main__":
    main()
