"""Cost of per-cell fvOptions entries against the field mechanism of the OpenFOAM backend (simpleFoam v1912).

    .venv/bin/python benchmarks/openfoam_fvoptions_scaling.py [--iterations 100]

For each mesh (1D column N = 100, 400; 2D channel nx x N = 10 x 100, 20 x 100) a case is prepared by the
backend itself (one ``solve``/``solve_2d`` of the fixed bed of benchmarks/fluid_backends.py, B scaled by 0.01 so
that the drag is moderate) and then copied into two variants that differ only in system/fvOptions:

- ``fields``: the backend's two entries (``explicitPorositySource`` with the ``solidification`` model reading the
  volScalarField ``dragCoeff``; one ``acousticDampingSource`` whose ``URef`` field carries the explicit source);
- ``per-cell``: the notes' §5/§8 mechanism, two entries per cell: one ``explicitPorositySource`` on a
  one-cell cellZone (same solidification model, so the same implicit drag) and one ``vectorSemiImplicitSource``
  (Su = the same explicit source, Sp = 0, volumeMode specific) on the same zone; the nx·N one-cell zones are
  written directly to constant/polyMesh/cellZones (what topoSet would make, without its cost);

Each variant runs simpleFoam for 1 and for 1 + --iterations SIMPLE iterations (the residual stop disabled).
Printed per variant: start-up [s] (the 1-iteration run: process start, mesh, fields, fvOptions parsing),
ms per SIMPLE iteration ((t_long − t_short) / iterations), the number of fvOptions entries, and for
``per-cell`` the max difference of its U from the ``fields`` U after the same iterations (the two are the
same discrete equations up to the 1e-6 lag term of the acoustic-damping source).
"""
import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from demcouple.coupling import exchange_format as xf
from demcouple.coupling.openfoam import SOURCE_FREQUENCY, OpenFOAMFluid, resample_faces
from demcouple.fluid.grid import make_grid

S, GA, THETA = 2.65, 20.0, 0.1
RHO_F, NU, TAU = 1.0 / S, np.sqrt(S) / GA, THETA
U_STAR = np.sqrt(TAU / RHO_F)
MESHES = ((1, 100), (1, 400), (10, 100), (20, 100))

CELL_ZONE = """c{i}
{{
    type cellZone;
    cellLabels List<label> 1({i});
}}
"""
PER_CELL = """drag{i}
{{
    type explicitPorositySource;
    active yes;
    explicitPorositySourceCoeffs
    {{
        selectionMode cellZone;
        cellZone c{i};
        type solidification;
        solidificationCoeffs
        {{
            D polynomial ((1 1));
            T dragCoeff;
            coordinateSystem {{ origin (0 0 0); rotation {{ type none; }} }}
        }}
    }}
}}
source{i}
{{
    type vectorSemiImplicitSource;
    active yes;
    vectorSemiImplicitSourceCoeffs
    {{
        selectionMode cellZone;
        cellZone c{i};
        volumeMode specific;
        injectionRateSuSp {{ U (({su!r} 0 0) 0); }}
    }}
}}
"""
HEADER = "FoamFile\n{{\n    version 2.0;\n    format ascii;\n    class {cls};\n    object {obj};\n}}\n"


def prepared_case(tmp, nx, n):
    base = make_grid(50.0, dz_fine=0.05, z_fine_top=5.0, stretch=1.1)
    faces = resample_faces(base, n)
    z = 0.5 * (faces[1:] + faces[:-1])
    phi = 0.6 * 0.5 * (1.0 - np.tanh((z - 5.0) / 0.5))
    B = 0.01 * 10.0 * 18.0 * NU * RHO_F * phi / (1.0 - phi) ** 3.1
    of = OpenFOAMFluid.from_parameters(RHO_F, NU, TAU, faces, tmp / "prepared", nx=nx, lx=40.0 if nx > 1 else 1.0)
    solve = (lambda: of.solve(phi, np.zeros(n), B)) if nx == 1 else \
        (lambda: of.solve_2d(np.tile(phi, (nx, 1)), np.zeros((nx, n)), np.tile(B, (nx, 1))))
    solve()
    # the inputs of the next call, written by the backend itself, which then stops before running simpleFoam

    class Written(Exception):
        pass

    def stop(app, deadline=None):
        raise Written

    of._run = stop
    try:
        solve()
    except Written:
        pass
    _, tdir = of._latest()
    u = xf.read_internal_field(tdir / xf.FIELD_VELOCITY, n * nx)[:, 0]
    uref = xf.read_internal_field(tdir / xf.FIELD_DRAG_SOURCE, n * nx)[:, 0]
    su = SOURCE_FREQUENCY * (uref - u)   # the explicit source S the field mechanism applies (at U = U_last)
    return of, su


def run_variant(of, variant, su, iterations, tmp):
    out = {}
    for n_it in (1, 1 + iterations):
        case = tmp / f"{variant}_{n_it}"
        shutil.copytree(of.case_dir, case)
        n = of.n_cells * of.nx
        if variant == "per-cell":
            zones = "".join(CELL_ZONE.format(i=i) for i in range(n))
            xf.atomic_write_text(case / "constant/polyMesh/cellZones",
                                 HEADER.format(cls="regIOobject", obj="cellZones") + f"{n}\n(\n{zones})\n")
            body = "".join(PER_CELL.format(i=i, su=float(su[i])) for i in range(n))
            xf.atomic_write_text(case / "system/fvOptions", HEADER.format(cls="dictionary", obj="fvOptions") + body)
        t_latest, _ = xf.time_directories(case)[-1]
        _set(case / "system/controlDict", {"endTime": round(t_latest) + n_it, "writeInterval": n_it,
                                           "functions/converged/conditions/c1/value": 1e-300})
        t0 = time.perf_counter()
        with open(case / "log.simpleFoam", "w") as fh:
            proc = subprocess.run(["simpleFoam"], cwd=case, env=dict(of.env, PWD=str(case)), stdout=fh,
                                  stderr=subprocess.STDOUT, check=False)
        wall = time.perf_counter() - t0
        log = (case / "log.simpleFoam").read_text(errors="replace")
        if proc.returncode != 0 or "FOAM FATAL" in log:
            raise RuntimeError(f"{variant}: simpleFoam failed\n" + "\n".join(l for l in log.splitlines()[-60:] if "Solving" in l or "Time =" in l or "FOAM" in l))
        done = log.count("\nTime = ")
        if done != n_it:
            raise RuntimeError(f"{variant}: {done} iterations instead of {n_it}")
        _, tdir = xf.time_directories(case)[-1]
        out[n_it] = (wall, xf.read_internal_field(tdir / "U", n)[:, 0])
        shutil.rmtree(case)
    (t1, _), (t2, u) = out[1], out[1 + iterations]
    return t1, 1e3 * (t2 - t1) / iterations, u


def _set(path, assignments):
    from PyFoam.RunDictionary.ParsedParameterFile import ParsedParameterFile

    from demcouple.coupling.openfoam import set_entries

    f = ParsedParameterFile(str(path))
    set_entries(f, assignments)
    f.writeFile()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=100)
    args = ap.parse_args()
    print("| mesh | cells | variant | fvOptions entries | start-up [s] | ms / SIMPLE iteration | x fields | "
          "max\\|U − U_fields\\|/u* |")
    print("|---|---:|---|---:|---:|---:|---:|---:|")
    for nx, n in MESHES:
        with tempfile.TemporaryDirectory() as tmpd:
            tmp = Path(tmpd)
            of, su = prepared_case(tmp, nx, n)
            res = {v: run_variant(of, v, su, args.iterations, tmp) for v in ("fields", "per-cell")}
        mesh = f"1D N={n}" if nx == 1 else f"2D {nx}x{n}"
        for v, (t1, ms, u) in res.items():
            entries = {"fields": 2, "per-cell": 2 * n * nx}[v]
            diff = f"{np.abs(u - res['fields'][2]).max() / U_STAR:.0e}" if v == "per-cell" else ""
            print(f"| {mesh} | {n * nx} | {v} | {entries} | {t1:.2f} | {ms:.2f} | {ms / res['fields'][1]:.1f} | "
                  f"{diff} |", flush=True)


if __name__ == "__main__":
    main()
