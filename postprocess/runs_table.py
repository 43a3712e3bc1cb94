"""``runs.csv``, the committed per-run numbers of docs/results/paper/ (issue 14): its columns, writer and reader;
and the CSV cells and tables under it, which the other committed result tables (experiments.csv, trade.csv) share.

Floats are written with ``repr`` (they read back bit for bit), NaN and None as empty fields, bools as true/false;
rows sorted by (group, s, Ga, alpha_deg, Theta, point), so a rewrite of the same rows is byte-identical. The rows
come from ``run_numbers`` (one finished run folder each); ``paper_fit`` fits them.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Iterable

import numpy as np

from demcouple.scene.compat import LATER_KEYS

__all__ = ["RUN_COLUMNS", "MODEL_COLUMNS", "MODEL_DEFAULTS", "group_label", "model_variant", "write_runs_csv",
           "read_runs_csv", "format_cell", "parse_cell", "write_table", "read_table"]

# the columns of runs.csv, in this order; columns beyond these (M_star@<est>, z_r@<est>, ...) follow, sorted
RUN_COLUMNS = (
    "group", "sweep", "point", "s", "Ga", "alpha_deg", "Theta",
    "Q_star", "Q_star_err", "M_star", "M_star_err", "vx_star", "vx_star_err", "z_r",
    "steady", "t_from", "t_end", "t_window", "drift_Q", "drift_Q_sigma", "drift_M", "drift_M_sigma", "drift_ok",
    "drift_z_r", "drift_M_rule", "z_r_err", "M_star_err_zr",
    "n_particles", "length_d", "D_c_star", "D_c_star_err", "D_d_star", "D_d_star_err", "clean", "wall_seconds",
)
# the model choices a run made where the paper leaves one open (scene keys; older rows lack them: MODEL_DEFAULTS)
MODEL_COLUMNS = ("tangential_law", "mixing_length_bed")
MODEL_DEFAULTS = {"tangential_law": LATER_KEYS[("physics", "tangential_law")],
                  "mixing_length_bed": LATER_KEYS[("fluid", "mixing_length_bed")]}
STRING_COLUMNS = frozenset({"group", "sweep", "point", "drift_M_rule", *MODEL_COLUMNS})
BOOL_COLUMNS = frozenset({"steady", "drift_ok", "clean"})
INT_COLUMNS = frozenset({"n_particles"})


def group_label(s: float, Ga: float, alpha_deg: float) -> str:
    """The label of an (s, Ga, slope) series, ``fluvial_s2.65_Ga50_a5`` (fluvial for s < 10, else aeolian); the
    fit uses a row's own ``group`` where it has one."""
    return f"{'fluvial' if s < 10 else 'aeolian'}_s{s:g}_Ga{Ga:g}_a{alpha_deg:g}"


def model_variant(row: dict) -> str:
    """"" for a row run with the default model choices (``MODEL_DEFAULTS``; a row without the column ran with
    them), else the non-default choices joined by "+", e.g. "phi_damped" or "viscous+phi_damped"."""
    return "+".join(str(row[k]) for k in MODEL_COLUMNS if row.get(k) not in (None, "", MODEL_DEFAULTS[k]))


def format_cell(value) -> str:
    """One CSV field: None and NaN empty, bools true/false, ints as digits, floats as ``repr`` (the shortest
    string that reads back bit for bit; numpy scalars as Python's), anything else as ``str``."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return "" if math.isnan(value) else repr(float(value))
    return str(value)


def parse_cell(text: str | None, kind: str = "float"):
    """The inverse of ``format_cell`` for a column of ``kind`` "str", "bool" (empty: None, unknown), "int" or
    "float" (empty or a column the file lacks: NaN; a non-number stays text)."""
    if kind == "str":
        return "" if text is None else text
    if text is None or text.strip() == "":
        return None if kind == "bool" else float("nan")
    if kind == "bool":
        return {"true": True, "false": False}.get(text.strip().lower())
    if kind == "int":
        return int(float(text))
    try:
        return float(text)
    except ValueError:
        return text


def write_table(rows: Iterable[dict], path: str | Path, header: Iterable[str]) -> None:
    """Write ``rows`` (in their order) as CSV with ``header``'s columns, each field by ``format_cell``; through a
    temporary file, so a reader never sees half a table."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    header = list(header)
    with tmp.open("w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(header)
        for r in rows:
            writer.writerow([format_cell(r.get(k)) for k in header])
    tmp.replace(path)


def read_table(path: str | Path, kinds: dict[str, str]) -> list[dict]:
    """Read a CSV written by ``write_table``: one dict per row, each column parsed by ``parse_cell`` with its kind
    in ``kinds`` (default "float")."""
    with Path(path).open(newline="") as f:
        return [{k: parse_cell(v, kinds.get(k, "float")) for k, v in r.items()} for r in csv.DictReader(f)]


_RUN_KINDS = {**{k: "str" for k in STRING_COLUMNS}, **{k: "bool" for k in BOOL_COLUMNS},
              **{k: "int" for k in INT_COLUMNS}}


def _sort_key(row: dict) -> tuple:
    num = lambda k: float(row.get(k, float("nan")) if row.get(k) is not None else float("nan"))  # noqa: E731
    return (str(row.get("group", "")), num("s"), num("Ga"), num("alpha_deg"), num("Theta"), str(row.get("point", "")))


def write_runs_csv(rows: Iterable[dict], path: str | Path) -> list[str]:
    """Write runs.csv: ``RUN_COLUMNS`` then the other keys of the rows, sorted; rows sorted by (group, s, Ga,
    alpha_deg, Theta, point); NaN and None as empty fields, floats as ``repr`` (read back bit for bit), bools as
    true/false. Returns the header."""
    rows = sorted((dict(r) for r in rows), key=_sort_key)
    extra = sorted({k for r in rows for k in r} - set(RUN_COLUMNS))
    header = list(RUN_COLUMNS) + extra
    write_table(rows, path, header)
    return header


def read_runs_csv(path: str | Path) -> list[dict]:
    """Read runs.csv: one dict per row, every column present; floats parsed (empty: NaN), ``steady``,
    ``drift_ok``, ``clean`` as bools (empty: None), ``n_particles`` as int, ``group``, ``point`` as text."""
    return sorted(read_table(path, _RUN_KINDS), key=_sort_key)
