"""Cost of the per-step coupling kernels (deposit of φ, f, B; u at the grains), µs per call and ns per grain.

Run: python benchmarks/coupling_kernels.py   (from the repository root). 3400 grains (a 400 d fluvial slab) on
the default grid (0.1 d cells to z = 20 d, stretched to 60 d); heights random in the bed and transport layer
(the order grains have after some transport) and sorted (a freshly poured bed). Baseline in the same run:
the same kernels with a plain binary-search cell lookup (``find_cell`` before its O(1) fine-layer guess).
"""
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from demcouple._jit import jit  # noqa: E402
from demcouple.coupling import averaging  # noqa: E402
from demcouple.fluid.grid import make_grid  # noqa: E402

N_GRAINS = 3400
REPEATS = 200


@jit
def find_cell_bisect(faces, z):
    n = faces.shape[0] - 1
    if z < faces[1]:
        return 0
    if z >= faces[n - 1]:
        return n - 1
    lo, hi = 1, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if faces[mid] <= z:
            lo = mid
        else:
            hi = mid
    return lo


@jit
def deposit_bisect(z, radius, weight_x, weight_b, faces, area, phi_out, f_out, b_out):
    n_cells = faces.shape[0] - 1
    for i in range(z.shape[0]):
        zc, r = z[i], radius[i]
        v_sphere = (4.0 / 3.0) * math.pi * r * r * r
        fx, fb = weight_x[i] / v_sphere, weight_b[i] / v_sphere
        k = find_cell_bisect(faces, zc - r)
        w_lo = averaging.sphere_cap_primitive(-r, r)
        while True:
            x_hi = r if k == n_cells - 1 else min(max(faces[k + 1] - zc, -r), r)
            w_hi = averaging.sphere_cap_primitive(x_hi, r)
            v = w_hi - w_lo
            w_lo = w_hi
            inv = 1.0 / (area * (faces[k + 1] - faces[k]))
            phi_out[k] += v * inv
            f_out[k] += fx * v * inv
            b_out[k] += fb * v * inv
            if x_hi >= r:
                break
            k += 1
    return 0


@jit
def interpolate_bisect(z, faces, u, out):
    top = faces[faces.shape[0] - 1]
    for i in range(z.shape[0]):
        zi = min(max(z[i], faces[0]), top)
        k = find_cell_bisect(faces, zi)
        t = (zi - faces[k]) / (faces[k + 1] - faces[k])
        out[i] = u[k] + t * (u[k + 1] - u[k])
    return 0


def best_time(fn, *args):
    fn(*args)
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(REPEATS):
            fn(*args)
        best = min(best, (time.perf_counter() - t0) / REPEATS)
    return best


def main():
    rng = np.random.default_rng(0)
    n = N_GRAINS
    faces = make_grid(60.0, dz_fine=0.1, z_fine_top=20.0, stretch=1.1)
    m = faces.size - 1
    r = rng.uniform(0.4, 0.6, n)
    wx, wb = rng.normal(size=n), rng.uniform(size=n)
    u = rng.normal(size=m + 1)
    out = np.empty(n)
    acc = [np.zeros(m) for _ in range(3)]
    rows = []
    for order in ("random", "sorted"):
        z = rng.uniform(0.5, 14.0, n)
        if order == "sorted":
            z.sort()
        for name, new, base, args in (
                ("deposit_to_cells", averaging.deposit_to_cells, deposit_bisect, (z, r, wx, wb, faces, 400.0, *acc)),
                ("interpolate_velocity", averaging.interpolate_velocity, interpolate_bisect, (z, faces, u, out))):
            t_new, t_base = best_time(new, *args), best_time(base, *args)
            rows.append((name, order, t_new, t_base))
    print(f"{n} grains, {m} cells; best of 5 x {REPEATS} calls")
    print(f"{'kernel':22s} {'heights':8s} {'us/call':>9s} {'ns/grain':>9s} {'bisect us':>10s} {'speed-up':>9s}")
    for name, order, t_new, t_base in rows:
        print(f"{name:22s} {order:8s} {t_new * 1e6:9.0f} {t_new / n * 1e9:9.1f} {t_base * 1e6:10.0f} "
              f"{t_base / t_new:9.2f}")


if __name__ == "__main__":
    main()
