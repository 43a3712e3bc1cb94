"""Cost and profile error of the fluid backends: built-in, OpenFOAM 1D (N = 100, 400), OpenFOAM 2D (nx = 20).

    .venv/bin/python benchmarks/fluid_backends.py [--calls 5] [--coupling-interval 20] [--nx 20] [--n2d 100]

Scene: s = 2.65, Ga = 20, Θ = 0.1, column 50 d, a fixed bed below z = 5 d (φ = 0.6, B = 10 x Stokes per grain),
grids of N cells resampled from the default-shaped grid (0.05 d cells up to 5 d, then stretched by 1.1).

- A *call* is a warm restart after a 1 % change of B at the settled state (f = B u_prev: the situation of a
  coupled run between two coupling intervals). Each backend is first settled (20 calls, untimed), then timed
  over --calls calls (median wall seconds; the built-in over 50 calls). "runs" = OpenFOAM processes per call.
- *per time unit* = per call x calls per time unit, 1 / (coupling_interval dt), with the scene's automatic dt
  (1.12e-3 sqrt(d/g~)) and the given coupling interval (the default scene has 20: 44.5 calls per time unit).
- *error* = max |u − u_ref| / u* at the nodes after the settling calls, u_ref the built-in solution of the same
  problem on the grid refined 8x (its nodes include the coarse ones). The reference itself is converged to
  (ref 8x − ref 16x) printed below the table. 2D (uniform bed, solve_2d, nx columns of N = --n2d cells): the
  error of the x-averaged profile, and its x variation.
- *x built-in* = the backend's cost over the built-in's on the same N (one column), measured in the same run;
  *same N* = max |u − u_builtin| / u* against the built-in's settled profile on the same grid (OpenFOAM solves
  the same discrete equations, so this is solver round-off and stopping, not discretisation).
- A last row replays the moving-bed inputs of tests/coupling/data/moving_bed_inputs.npz (two calls of a real
  coupled run, 169 cells, Ga = 50, Θ = 0.2, |u − u_prev| = 0.3–0.8 u*): cost per call and max|u_OF − u_builtin|.

``--bump N`` (issue 12 item 7; ``--bump 0`` skips it): the x–z channel of examples/bump_2d.toml (25 columns x 60
cells, 100 d, s = 2.65, Ga = 50, Θ = 0.2). The example runs (bed from the cache, today's solver: one run of
max_iterations = 6000 SIMPLE iterations, p by PCG/DIC) for its first N coupling calls, recording each call's
per-column φ, f, B (the example's own phi/drag, a coupled sequence from the bed at rest); the new solver (p by
GAMG, RRE snapshots every ``rre_interval`` iterations, stop rule ``channel_tolerance`` u*) then replays the same N
calls in a fresh case. Per call: wall s and OpenFOAM CPU s (children's process time), SIMPLE iterations and
max over columns of max|u_new − u_today| / u*; ``--bump-reference`` adds a tightly converged replay (RRE to
1e-7 u*, residual 1e-13) and both solvers' distance from it.
"""
import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from demcouple.scene import scene_from_dict
from demcouple.coupling.backends import BuiltinFluid
from demcouple.fluid.grid import make_grid, refine

S, GA, THETA = 2.65, 20.0, 0.1
RHO_F, NU, TAU = 1.0 / S, np.sqrt(S) / GA, THETA
U_STAR = np.sqrt(TAU / RHO_F)
SETTLE_CALLS = 20
MOVING_BED = ROOT / "tests" / "coupling" / "data" / "moving_bed_inputs.npz"


def bed(faces):
    z = 0.5 * (faces[1:] + faces[:-1])
    phi = 0.6 * 0.5 * (1.0 - np.tanh((z - 5.0) / 0.5))
    return phi, 10.0 * 18.0 * NU * RHO_F * phi / (1.0 - phi) ** 3.1


class Column2D:
    """solve_2d of a uniform bed behind the 1D call signature (x-averaged profile as ``last_u``).

    f is taken per column, f_i = B ū_i,prev from the column's own previous profile (grains at rest), not the
    x-uniform f built from the x-averaged profile: an f that does not follow each column's u_prev feeds the
    columns' round-off x-differences back through B u_prev, and they grow by ~1e3 per call (measured, also
    before the consistent drag and with positive viscosities; docs/openfoam.md).
    """

    def __init__(self, of):
        self.of = of
        self.last_u = None
        self.u2d = None

    def solve(self, phi, f, B):
        nx = self.of.nx
        f_xz = np.tile(f, (nx, 1)) if self.u2d is None else B[None, :] * 0.5 * (self.u2d[:, 1:] + self.u2d[:, :-1])
        prof = self.of.solve_2d(np.tile(phi, (nx, 1)), f_xz, np.tile(B, (nx, 1)))
        self.u2d = prof.u
        self.last_u = prof.u.mean(axis=0)
        self.x_variation = float(np.ptp(prof.u, axis=0).max())
        return prof

    @property
    def runs(self):
        return self.of.runs


def calls(backend, faces, n_calls, scale=1.0, u=None):
    """Calls with f = B (scale) u_prev from the profile u (None: a cold start); returns u and the wall times."""
    phi, B = bed(faces)
    B = B * scale
    times = []
    for _ in range(n_calls):
        f = np.zeros_like(B) if u is None else B * 0.5 * (u[1:] + u[:-1])
        t0 = time.perf_counter()
        prof = backend.solve(phi, f, B)
        times.append(time.perf_counter() - t0)
        u = backend.last_u if isinstance(backend, Column2D) else prof.u
    return u, times


def reference(faces, factor=8):
    ref_faces = refine(faces, factor)
    u, _ = calls(BuiltinFluid.from_parameters(RHO_F, NU, TAU, ref_faces, tolerance=1e-12), ref_faces, 40)
    return u[::factor]


def measure(make, faces, n_timed):
    """Settle, then time n_timed calls after a 1 % change of B; (median s/call, runs/call, settled u, backend)."""
    backend = make(faces)
    u, _ = calls(backend, faces, SETTLE_CALLS)
    runs0 = getattr(backend, "runs", 0)
    _, times = calls(backend, faces, n_timed, scale=1.01, u=u)
    runs = (getattr(backend, "runs", 0) - runs0) / n_timed
    return float(np.median(times)), runs, u, backend


def moving_bed_replay(tmp):
    from demcouple.coupling.openfoam import OpenFOAMFluid
    from demcouple.fluid.mixing_length import MixingLengthColumn

    d = {k: (v.item() if v.ndim == 0 else v) for k, v in np.load(MOVING_BED).items()}
    u_star = np.sqrt(d["tau"] / d["rho_f"])
    col = MixingLengthColumn(d["faces"], d["rho_f"], d["nu"], d["tau"], d["kappa"], d["R_c"], tolerance=1e-10)
    of = OpenFOAMFluid.from_parameters(d["rho_f"], d["nu"], d["tau"], d["faces"], tmp, kappa=d["kappa"],
                                       R_c=d["R_c"])
    t_b, t_o, err = [], [], 0.0
    runs0 = of.runs
    for i in range(len(d["call"])):
        args = d["phi"][i], d["f"][i], d["B"][i]
        t0 = time.perf_counter()
        ub = col.solve(*args, u_prev=d["u_prev"][i], initial=d["u_prev"][i]).u
        t_b.append(time.perf_counter() - t0)
        of.load_state_dict({"u": d["u_prev"][i]})
        t0 = time.perf_counter()
        uo = of.solve(*args).u
        t_o.append(time.perf_counter() - t0)
        err = max(err, float(np.abs(uo - ub).max()) / u_star)
    return np.median(t_b), np.median(t_o), (of.runs - runs0) / len(t_o), err, d["faces"].size - 1


def _children_cpu():
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def bump_capture(n_calls, workdir):
    """The first n_calls coupling calls of examples/bump_2d.toml with today's solver: inputs, u, cost."""
    from demcouple import api
    from demcouple.coupling.openfoam import OpenFOAMFluid, resample_faces
    from demcouple.fluid.grid import scene_grid

    scene = api.load_scene(ROOT / "examples" / "bump_2d.toml", ["run.vtk_interval=0"])
    bed = api.settle(scene)
    opts, ph = scene.fluid.openfoam, scene.physics
    faces = resample_faces(scene_grid(scene), int(opts.n_cells))
    fluid = OpenFOAMFluid.from_parameters(ph.rho_f, ph.nu, ph.tau, faces, workdir / "today",
                                          nx=int(opts.nx), lx=float(scene.domain.length),
                                          max_iterations=int(opts.max_iterations), residual=float(opts.residual),
                                          timeout_s=1e4, kappa=float(scene.fluid.kappa),
                                          R_c=float(scene.fluid.R_c), rre_interval=0, p_solver_2d="PCG")
    workdir.mkdir(parents=True, exist_ok=True)
    sim = api.prepare(scene, workdir, bed=bed, fluid=fluid)
    rec = []

    def solve_2d(phi, f, B):
        c0, w0 = _children_cpu(), time.perf_counter()
        prof = OpenFOAMFluid.solve_2d(fluid, phi, f, B)
        rec.append(dict(phi=np.array(phi), f=np.array(f), B=np.array(B), u=prof.u.copy(), it=prof.iterations,
                        wall=time.perf_counter() - w0, cpu=_children_cpu() - c0))
        return prof

    fluid.solve_2d = solve_2d
    sim.run(scene.fluid.coupling_interval * sim.dt * (n_calls - 0.5))
    sim.close()
    return scene, faces, rec[:n_calls]


def bump_replay(scene, faces, rec, run_dir, **options):
    from demcouple.coupling.openfoam import OpenFOAMFluid

    opts, ph = scene.fluid.openfoam, scene.physics
    kw = dict(max_iterations=int(opts.max_iterations), residual=float(opts.residual))
    kw.update(options)
    of = OpenFOAMFluid.from_parameters(ph.rho_f, ph.nu, ph.tau, faces, run_dir, nx=int(opts.nx),
                                       lx=float(scene.domain.length), timeout_s=1e4,
                                       kappa=float(scene.fluid.kappa), R_c=float(scene.fluid.R_c), **kw)
    out = []
    for r in rec:
        c0, w0 = _children_cpu(), time.perf_counter()
        prof = of.solve_2d(r["phi"], r["f"], r["B"])
        out.append(dict(u=prof.u.copy(), it=prof.iterations, wall=time.perf_counter() - w0,
                        cpu=_children_cpu() - c0))
    return out


def bump_table(n_calls, reference):
    import os

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scene, faces, today = bump_capture(n_calls, tmp / "run")
        new = bump_replay(scene, faces, today, tmp / "new")
        ref = bump_replay(scene, faces, today, tmp / "ref", max_iterations=30000, residual=1e-13,
                          channel_tolerance=1e-7, rre_interval=200) if reference else None
    u_star = float(np.sqrt(scene.physics.tau / scene.physics.rho_f))

    def dist(a, b):
        return float(np.abs(a - b).max()) / u_star

    print(f"\nx-z channel of examples/bump_2d.toml, {n_calls} coupling calls from the bed at rest "
          f"(load average {os.getloadavg()[0]:.1f}):")
    print("| call | solver | wall s | OpenFOAM CPU s | SIMPLE it. | max\\|u−u_today\\|/u* | max\\|u−u_ref\\|/u* |")
    print("|---:|---|---:|---:|---:|---:|---:|")
    for i, (t, n) in enumerate(zip(today, new)):
        for name, r in (("today (PCG, 1 run of 6000)", t), ("new (GAMG + RRE)", n)):
            e = "" if ref is None else f"{dist(r['u'], ref[i]['u']):.1e}"
            print(f"| {i + 1} | {name} | {r['wall']:.2f} | {r['cpu']:.2f} | {r['it']} | "
                  f"{dist(r['u'], t['u']):.1e} | {e} |")
    speed = np.median([t["wall"] / n["wall"] for t, n in zip(today[1:], new[1:])]) if n_calls > 1 else float("nan")
    print(f"bump_call_wall_today_over_new (calls 2..{n_calls}, median): {speed:.2f}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=5, help="timed OpenFOAM calls per backend")
    ap.add_argument("--coupling-interval", type=int, default=20, help="DEM steps per fluid call")
    ap.add_argument("--nx", type=int, default=20, help="columns of the 2D channel")
    ap.add_argument("--n2d", type=int, default=100, help="vertical cells of the 2D channel")
    ap.add_argument("--bump", type=int, default=3, help="coupling calls of the bump example (0: skip)")
    ap.add_argument("--bump-reference", action="store_true", help="also a tightly converged bump replay")
    ap.add_argument("--bump-only", action="store_true", help="only the bump part")
    args = ap.parse_args()
    if args.bump_only:
        bump_table(args.bump, args.bump_reference)
        return
    from demcouple.coupling.openfoam import OpenFOAMFluid, resample_faces

    dt = scene_from_dict({"physics": {"s": S, "Ga": GA, "Theta": THETA}}).dt
    per_unit = 1.0 / (args.coupling_interval * dt)
    base = make_grid(50.0, dz_fine=0.05, z_fine_top=5.0, stretch=1.1)
    builtin = {}
    builtin_u = {}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        def openfoam_1d(faces):
            return OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, Path(tmp) / f"of{faces.size - 1}")

        def openfoam_2d(faces):
            return Column2D(OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, Path(tmp) / "of2d", nx=args.nx,
                                                          lx=40.0, max_iterations=3000))

        def builtin_1d(faces):
            return BuiltinFluid.from_parameters(RHO_F, NU, TAU, faces, tolerance=1e-10)

        cases = [("builtin", 100, builtin_1d, 50), ("openfoam-1D", 100, openfoam_1d, args.calls),
                 ("builtin", 400, builtin_1d, 50), ("openfoam-1D", 400, openfoam_1d, args.calls)]
        if args.n2d not in (100, 400):
            cases.append(("builtin", args.n2d, builtin_1d, 50))
        cases.append((f"openfoam-2D nx={args.nx}", args.n2d, openfoam_2d, args.calls))
        refs = {}
        for label, n, make, n_timed in cases:
            faces = resample_faces(base, n)
            if n not in refs:
                refs[n] = reference(faces)
            t, runs, u, backend = measure(make, faces, n_timed)
            err = np.abs(u - refs[n]).max() / U_STAR
            note = ""
            if isinstance(backend, Column2D):
                note = f"x variation {backend.x_variation / U_STAR:.0e} u*"
            if label == "builtin":
                builtin[n] = t
                builtin_u[n] = u
                runs = same = float("nan")
            else:
                same = np.abs(u - builtin_u[n]).max() / U_STAR
            rows.append((label, n, t, t * per_unit, t / builtin[n], runs, err, same, note))
        mb = moving_bed_replay(Path(tmp) / "moving")
    ref8, ref16 = reference(base, 8), reference(base, 16)

    print(f"coupling interval {args.coupling_interval} DEM steps, dt = {dt:.4g}: {per_unit:.1f} calls per time unit")
    head = ("| backend | N | s/call | s/time unit | x built-in | runs/call | max\\|u−u_ref\\|/u* | "
            "max\\|u−u_builtin\\|/u* (same N) | note |")
    print(head)
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|")
    for label, n, t, tu, ratio, runs, err, same, note in rows:
        r = "" if np.isnan(runs) else f"{runs:.1f}"
        d = "" if np.isnan(same) else f"{same:.0e}"
        print(f"| {label} | {n} | {t:.2e} | {tu:.3g} | {ratio:.0f} | {r} | {err:.1e} | {d} | {note} |")
    t_b, t_o, runs, err, n = mb
    print(f"| moving-bed replay: built-in / openfoam-1D | {n} | {t_b:.1e} / {t_o:.2f} | {t_b * per_unit:.2g} / "
          f"{t_o * per_unit:.3g} | {t_o / t_b:.0f} | {runs:.1f} | | {err:.0e} | |")
    print(f"reference convergence (N = {base.size - 1}, 8x vs 16x): {np.abs(ref8 - ref16).max() / U_STAR:.1e} u*")
    if args.bump > 0:
        bump_table(args.bump, args.bump_reference)


if __name__ == "__main__":
    main()
