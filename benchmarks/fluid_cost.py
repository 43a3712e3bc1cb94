"""Cost of one steady mixing-length column solve (µs) and its iterations, cold and warm-started.

Run: python benchmarks/fluid_cost.py   (from the repository root). s = 2.65, Ga = 50, Θ = 0.1; a dense bed
(φ = 0.58 below z = 8, B = 3 φ) with a drag layer above it; "warm" perturbs f by 1 % (a coupling interval).
"""
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from demcouple.fluid.grid import cell_centers, make_grid  # noqa: E402
from demcouple.fluid.mixing_length import MixingLengthColumn  # noqa: E402

S, GA, THETA = 2.65, 50.0, 0.1


def grid_with_cells(n_target):
    """About n_target cells up to z = 300: a fine layer to z = 14 (dz 0.1, 0.05 or 0.0125), stretching tuned."""
    dz = 0.1 if n_target < 400 else (0.05 if n_target < 1000 else 0.0125)
    lo, hi = 1.0001, 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if len(make_grid(300.0, dz, 14.0, mid)) - 1 > n_target else (lo, mid)
    return make_grid(300.0, dz, 14.0, hi)


def forcing(faces):
    zc = cell_centers(faces)
    phi = np.where(zc < 8.0, 0.58, 0.02 * np.exp(-(zc - 8.0)))
    return phi, 0.05 * np.exp(-((zc - 9.0) ** 2)), 3.0 * phi


def timed(fn, repeat):
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best * 1e6, out


def main(tolerance=1e-10):
    print(f"tolerance {tolerance:.0e}")
    print(f"{'cells':>6} {'cold µs':>9} {'cold it':>8} {'warm µs':>9} {'warm it':>8} {'µs/cell/it':>11}")
    for n_target in (200, 600, 2000):
        faces = grid_with_cells(n_target)
        phi, f, B = forcing(faces)
        col = MixingLengthColumn(faces, 1 / S, math.sqrt(S) / GA, THETA, tolerance=tolerance)
        col.solve(phi, f, B)  # compile

        def cold():
            col.last_u = None
            return col.solve(phi, f, B)

        t_cold, p_cold = timed(cold, 20)
        base = col.solve(phi, f, B)

        def warm():
            col.last_u = base.u
            return col.solve(phi, 1.01 * f, B, u_prev=base.u)

        t_warm, p_warm = timed(warm, 20)
        n = len(faces) - 1
        print(f"{n:6d} {t_cold:9.1f} {p_cold.iterations:8d} {t_warm:9.1f} {p_warm.iterations:8d} "
              f"{t_warm / n / p_warm.iterations * 1e3:11.1f}")
    print("(µs/cell/it in ns; best of 20)")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 1e-10)
