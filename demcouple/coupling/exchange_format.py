"""Exchange files between demcouple and its OpenFOAM case (``RUN_DIR/CFD/``): names, layout, units, handshake.

Both sides of the file coupling use this one definition (style guide §4.8). The OpenFOAM case is driven
synchronously (one ``simpleFoam`` process per Picard iteration), so the handshake is simple:

1. demcouple writes the per-cell fields below into the latest time directory, each to a temporary name that
   is atomically renamed (``os.replace``), then the step marker ``exchange/step.json`` (written last);
2. it runs the solver, which restarts from that time directory (``startFrom latestTime``);
3. it reads ``U`` from the newest time directory, writes the marker again with ``"state": "solved"``, and
   removes the older time directories.

A crash between 1 and 3 leaves a marker with ``"state": "inputs"``: the inputs are complete, the solve is not.

Units are demcouple's (d, ρp, g̃, ARCHITECTURE.md "Units"), and OpenFOAM sees them as if they were SI: lengths
in d, velocities in sqrt(g̃ d), kinematic quantities (stresses and forces divided by ρf).

Field files (OpenFOAM ascii, ``writePrecision`` 15 or 17 significant digits, cell order of the mesh):

| file | class | meaning | unit |
|---|---|---|---|
| ``U`` | volVectorField | fluid velocity (x, 0, z) | sqrt(g̃ d) |
| ``k`` | volScalarField | frozen face viscosity − ν_OF (nut = k/ω, ω = 1; includes the drag flux −¼Δz²B/ρf) | sqrt(g̃ d³) |
| ``dragCoeff`` | volScalarField | implicit (lumped) drag W/(ρf V) of the control volume | sqrt(g̃/d) |
| ``dragURef`` | volVectorField | explicit source S as URef = S/c + U_last | sqrt(g̃ d) |
| ``alpha.particles`` | volScalarField | particle volume fraction φ (for ParaView) | - |
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np

FORMAT_VERSION = 1

FIELD_VELOCITY = "U"
FIELD_FROZEN_VISCOSITY = "k"
FIELD_DRAG_COEFFICIENT = "dragCoeff"
FIELD_DRAG_SOURCE = "dragURef"
FIELD_PHI = "alpha.particles"
FIELD_VISCOSITY = "nut"
STEP_MARKER = "exchange/step.json"

_SIDES_1D = {"left": "{ type cyclic; }", "right": "{ type cyclic; }",
             "front": "{ type empty; }", "back": "{ type empty; }"}
_DIMENSIONS = {
    FIELD_VELOCITY: "[0 1 -1 0 0 0 0]",
    FIELD_FROZEN_VISCOSITY: "[0 2 -2 0 0 0 0]",
    FIELD_DRAG_COEFFICIENT: "[0 0 -1 0 0 0 0]",
    FIELD_DRAG_SOURCE: "[0 1 -1 0 0 0 0]",
    FIELD_PHI: "[0 0 0 0 0 0 0]",
    FIELD_VISCOSITY: "[0 2 -1 0 0 0 0]",
}


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and ``os.replace``."""
    path = Path(path)
    tmp = path.with_name("." + path.name + ".tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _header(cls: str, name: str) -> str:
    return ("FoamFile\n{\n    version     2.0;\n    format      ascii;\n"
            f"    class       {cls};\n    object      {name};\n}}\n")


def format_field(name: str, values: np.ndarray, boundary: dict[str, str], dimensions: str | None = None) -> str:
    """Text of an OpenFOAM volScalarField (values (n,)) or volVectorField (values (n, 3)) file.

    boundary: patch name → the patch dictionary as text, e.g. ``"{ type zeroGradient; }"``. The numbers are
    written with ``repr`` (17 significant digits, round-trip exact).
    """
    values = np.asarray(values, dtype=np.float64)
    dims = dimensions or _DIMENSIONS[name]
    if values.ndim == 1:
        cls, kind = "volScalarField", "scalar"
        body = "\n".join(map(repr, values.tolist()))
    elif values.ndim == 2 and values.shape[1] == 3:
        cls, kind = "volVectorField", "vector"
        body = "\n".join(f"({a!r} {b!r} {c!r})" for a, b, c in values.tolist())
    else:
        raise ValueError(f"field {name}: values must have shape (n,) or (n, 3), got {values.shape}")
    patches = "\n".join(f"    {p:<15} {d}" for p, d in boundary.items())
    return (_header(cls, name) + f"dimensions      {dims};\n\n"
            f"internalField   nonuniform List<{kind}>\n{values.shape[0]}\n(\n{body}\n)\n;\n\n"
            f"boundaryField\n{{\n{patches}\n}}\n")


def write_field(time_dir: Path, name: str, values: np.ndarray, boundary: dict[str, str],
                dimensions: str | None = None) -> None:
    """Write one field file atomically into ``time_dir``; the side patches default to the 1D/2D column's."""
    full = dict(boundary)
    for p, d in _SIDES_1D.items():
        full.setdefault(p, d)
    atomic_write_text(Path(time_dir) / name, format_field(name, values, full, dimensions))


_INTERNAL = re.compile(r"internalField\s+(uniform|nonuniform)\s+")
_LIST = re.compile(r"List<(scalar|vector)>\s*(\d+)\s*\(")


def read_internal_field(path: Path, n_cells: int | None = None) -> np.ndarray:
    """Internal field of an ascii OpenFOAM field file: (n,) for scalars, (n, 3) for vectors.

    A ``uniform`` value is expanded to ``n_cells``. Raises ValueError on non-finite values or a bad file
    (a diverged solver writes ``nan``).
    """
    text = Path(path).read_text()
    m = _INTERNAL.search(text)
    if m is None:
        raise ValueError(f"{path}: no internalField")
    rest = text[m.end():]
    if m.group(1) == "uniform":
        if n_cells is None:
            raise ValueError(f"{path}: uniform internalField needs n_cells")
        tok = rest.split(";", 1)[0].strip()
        if tok.startswith("("):
            val = np.array(tok.strip("()").split(), dtype=np.float64)
            out = np.tile(val, (n_cells, 1))
        else:
            out = np.full(n_cells, float(tok))
    else:
        lm = _LIST.match(rest)
        if lm is None:
            raise ValueError(f"{path}: cannot parse the nonuniform internalField")
        n = int(lm.group(2))
        body = rest[lm.end():]
        if lm.group(1) == "vector":
            stop = body.index("\n)")
            out = np.array(body[:stop].replace("(", " ").replace(")", " ").split(), dtype=np.float64)
            out = out.reshape(n, 3)
        else:
            stop = body.index(")")
            out = np.array(body[:stop].split(), dtype=np.float64)
        if out.shape[0] != n:
            raise ValueError(f"{path}: expected {n} values, got {out.shape[0]}")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{path}: non-finite values (the solver diverged)")
    return out


def write_step_marker(case_dir: Path, call: int, time_name: str, state: str, **extra) -> None:
    """Write ``exchange/step.json`` (format_version, call, time, state and ``extra``) atomically, last."""
    marker = Path(case_dir) / STEP_MARKER
    marker.parent.mkdir(exist_ok=True)
    payload = {"format_version": FORMAT_VERSION, "call": int(call), "time": str(time_name), "state": state}
    payload.update(extra)
    atomic_write_text(marker, json.dumps(payload, indent=1) + "\n")


def read_step_marker(case_dir: Path) -> dict | None:
    """The step marker as a dict, or None when there is none; raises ValueError on another format_version."""
    marker = Path(case_dir) / STEP_MARKER
    if not marker.exists():
        return None
    d = json.loads(marker.read_text())
    if d.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{marker}: format_version {d.get('format_version')} != {FORMAT_VERSION}")
    return d


def time_directories(case_dir: Path) -> list[tuple[float, Path]]:
    """Numeric time directories of a case, sorted by time (``0.orig`` and the like are not times)."""
    out = []
    for p in Path(case_dir).iterdir():
        if not p.is_dir():
            continue
        try:
            t = float(p.name)
        except ValueError:
            continue
        out.append((t, p))
    out.sort()
    return out
