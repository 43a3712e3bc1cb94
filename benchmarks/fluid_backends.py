"""Cost per coupling call and profile error of the fluid backends (built-in, OpenFOAM 1D N = 100, 400).

    .venv/bin/python benchmarks/fluid_backends.py [--calls 5]

A call = a restart after a 1 % change of the bed drag (the situation of a coupled run). The error is
max|u − u_ref|/u* against the built-in solver on the grid refined 8x (grid-converged reference), compared
at the common nodes. Scene: s = 2.65, Ga = 20, Θ = 0.1, column 50 d, fixed bed below z = 5 d.
"""
import argparse
import sys
from pathlib import Path
import tempfile
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from demcouple.coupling.backends import BuiltinFluid
from demcouple.fluid.grid import make_grid, refine

S, GA, THETA = 2.65, 20.0, 0.1
RHO_F, NU, TAU = 1.0 / S, np.sqrt(S) / GA, THETA
U_STAR = np.sqrt(TAU / RHO_F)


def bed(faces):
    z = 0.5 * (faces[1:] + faces[:-1])
    phi = 0.6 * 0.5 * (1.0 - np.tanh((z - 5.0) / 0.5))
    return phi, 10.0 * 18.0 * NU * RHO_F * phi / (1.0 - phi) ** 3.1


def settle(backend, faces, n_calls, scale=1.0):
    """Fixed bed (f = B u_prev); returns the profile and the wall seconds of each call."""
    phi, B = bed(faces)
    B = B * scale
    u = None
    times = []
    for _ in range(n_calls):
        f = np.zeros_like(B) if u is None else B * 0.5 * (u[1:] + u[:-1])
        t0 = time.perf_counter()
        prof = backend.solve(phi, f, B)
        times.append(time.perf_counter() - t0)
        u = prof.u
    return prof, times


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=5)
    args = ap.parse_args()
    from demcouple.coupling.openfoam import OpenFOAMFluid, resample_faces

    base = make_grid(50.0, dz_fine=0.05, z_fine_top=5.0, stretch=1.1)
    rows = []
    for label, n in (("builtin", None), ("openfoam-1D", 100), ("openfoam-1D", 400), ("builtin", 400)):
        faces = base if n is None else resample_faces(base, n)
        ref_faces = refine(faces, 8)
        ref, _ = settle(BuiltinFluid.from_parameters(RHO_F, NU, TAU, ref_faces, tolerance=1e-12), ref_faces, 40)
        with tempfile.TemporaryDirectory() as tmp:
            if label == "builtin":
                backend = BuiltinFluid.from_parameters(RHO_F, NU, TAU, faces, tolerance=1e-10)
            else:
                backend = OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp, picard_tolerance=1e-6)
            prof, _ = settle(backend, faces, 20)             # spin-up (not timed)
            _, times = settle_more(backend, faces, args.calls)
            err = np.abs(prof.u - ref.u[::8]).max() / U_STAR
        rows.append((label, faces.size - 1, np.median(times), err))
    print(f"{'backend':<14}{'N':>6}{'s/call (median)':>18}{'max|u-u_ref|/u*':>18}")
    for label, n, t, e in rows:
        print(f"{label:<14}{n:>6}{t:>18.4f}{e:>18.2e}")


def settle_more(backend, faces, n_calls):
    """Calls after a 1 % change of B (warm restarts)."""
    phi, B = bed(faces)
    B = 1.01 * B
    u = backend.last_u if hasattr(backend, "last_u") and backend.last_u is not None else backend.column.last_u
    times = []
    for _ in range(n_calls):
        f = B * 0.5 * (u[1:] + u[:-1])
        t0 = time.perf_counter()
        prof = backend.solve(phi, f, B)
        times.append(time.perf_counter() - t0)
        u = prof.u
    return prof, times


if __name__ == "__main__":
    main()
