"""Cost of the per-step coupling kernels (deposit of φ, f, B; u at the grains), µs per call and ns per grain.

Run: python benchmarks/coupling_kernels.py   (from the repository root). 3400 grains (a 400 d fluvial slab) on
the default grid (0.1 d cells to z = 20 d, stretched to 60 d); heights random in the bed and transport layer
(the order grains have after some transport) and sorted (a freshly poured bed). Baseline in the same run:
the same kernels with a plain binary-search cell lookup (``find_cell`` before its O(1) fine-layer guess).

Part 2 (issue 12 item 2): one step's coupling work as ``Simulation`` did it with separate kernels (interpolation,
``apply_drag``, ``deposit_to_cells``, the added-mass velocity change in NumPy, ``symmetric_power_sums``, called
from Python with the array views it made) against the one-pass kernel ``coupled_step.coupled_step_column``, on
the example's grid (0.05 d cells to 20 d, 508 cells) for 850 and 10038 grains in a bed and transport layer,
interleaved, CPU time; both give the same bits (checked here too); and the one call with the opt-in prefix
deposit (``averaging.deposit_to_cells_prefix``, the same to ~1e-12).
"""
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from demcouple._jit import jit  # noqa: E402
from demcouple.coupling import averaging, coupled_step  # noqa: E402
from demcouple.coupling.fluid_forces import apply_drag  # noqa: E402
from demcouple.diagnostics.dissipation import symmetric_power_sums  # noqa: E402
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


RHO_F, NU, C_INF, RE_C, DT = 1.0 / 2.65, math.sqrt(2.65) / 50.0, 0.5, 24.0, 1.1e-3


def step_case(n, seed=1):
    rng = np.random.default_rng(seed)
    faces = np.ascontiguousarray(make_grid(60.0), dtype=np.float64)
    radius = rng.uniform(0.4, 0.6, n)
    z = np.where(rng.uniform(size=n) < 0.95, rng.uniform(0.5, 9.0, n), rng.uniform(9.0, 15.0, n))
    position = np.column_stack([rng.uniform(0.0, 100.0, n), np.full(n, 0.5), z])
    velocity = rng.normal(0.0, 0.3, (n, 3))
    mass = math.pi / 6.0 * (2.0 * radius) ** 3
    fixed = (z < 1.0).astype(np.uint8)
    c = dict(position=position, velocity=velocity, velocity_before=velocity - 0.01, force=rng.normal(0, 1, (n, 3)),
             radius=radius, inv_mass=1.0 / mass, fixed=fixed, added_mass=np.where(fixed == 0, 0.5 * RHO_F * mass, 0),
             faces=faces, u=3.0 * np.log1p(faces), area=100.0, u_at=np.zeros(n), ff=np.zeros((n, 3)),
             beta=np.zeros(n), acc=np.zeros((3, faces.size - 1)), change=np.zeros(n))
    return c


def step_separate(c):
    """Simulation._apply_fluid_forces + symmetric_power_sums before the one-pass kernel (same calls)."""
    p = c["position"]
    averaging.interpolate_velocity(p[:, 2], c["faces"], c["u"], c["u_at"])
    apply_drag(c["velocity"], c["radius"], c["inv_mass"], c["fixed"], c["u_at"], RHO_F, NU, C_INF, RE_C, DT,
               c["ff"], c["beta"])
    averaging.deposit_to_cells(p[:, 2], c["radius"], c["ff"][:, 0], c["beta"], c["faces"], c["area"],
                               c["acc"][0], c["acc"][1], c["acc"][2])
    c["change"] += c["velocity"][:, 0] - c["velocity_before"][:, 0]
    return symmetric_power_sums(c["force"], c["ff"], c["velocity"], c["velocity_before"], c["fixed"],
                                c["added_mass"], DT)


def step_fused(c, work=None):
    return coupled_step.coupled_step_column(
        c["position"], c["velocity"], c["velocity_before"], c["force"], c["radius"], c["inv_mass"], c["fixed"],
        c["added_mass"], c["faces"], c["u"], c["area"], RHO_F, NU, C_INF, RE_C, DT, c["u_at"], c["ff"], c["beta"],
        c["acc"][0], c["acc"][1], c["acc"][2], c["change"], True, work)


def step_main(repeats=7):
    print("\none step's coupling work (interpolation + drag + deposit + added-mass change + dissipation sums), "
          f"CPU us per step, best of {repeats} interleaved blocks")
    print(f"{'grains':>7s} {'separate':>9s} {'one-call':>9s} {'speed-up':>9s} {'deposit':>8s} {'same bits':>9s} "
          f"{'prefix':>8s} {'speed-up':>9s} {'prefix deposit alone':>21s}")
    for n in (850, 10038):
        a, b, c = step_case(n), step_case(n), step_case(n)
        work = np.zeros((9, c["faces"].size))
        same = step_separate(a) == step_fused(b) and all(
            np.array_equal(a[k], b[k]) for k in ("velocity", "ff", "beta", "u_at", "acc", "change"))
        calls = max(20, 200000 // n)
        best = {"separate": math.inf, "one-pass": math.inf, "deposit": math.inf, "prefix": math.inf,
                "prefix alone": math.inf}
        p = a["position"]
        for _ in range(repeats):
            for name, fn in (("separate", lambda: step_separate(a)), ("one-pass", lambda: step_fused(b)),
                             ("prefix", lambda: step_fused(c, work)),
                             ("deposit", lambda: averaging.deposit_to_cells(
                                 p[:, 2], a["radius"], a["ff"][:, 0], a["beta"], a["faces"], a["area"],
                                 a["acc"][0], a["acc"][1], a["acc"][2])),
                             ("prefix alone", lambda: averaging.deposit_to_cells_prefix(
                                 p[:, 2], a["radius"], a["ff"][:, 0], a["beta"], a["faces"], a["area"],
                                 a["acc"][0], a["acc"][1], a["acc"][2], work))):
                t0 = time.process_time()
                for _ in range(calls):
                    fn()
                best[name] = min(best[name], (time.process_time() - t0) / calls)
        print(f"{n:7d} {best['separate'] * 1e6:9.1f} {best['one-pass'] * 1e6:9.1f} "
              f"{best['separate'] / best['one-pass']:9.2f} {best['deposit'] * 1e6:8.1f} {str(same):>9s} "
              f"{best['prefix'] * 1e6:8.1f} {best['separate'] / best['prefix']:9.2f} "
              f"{best['prefix alone'] * 1e6:21.1f}")


if __name__ == "__main__":
    main()
    step_main()
