"""``sweep.csv``: one row per point (the varying keys, status, reason, wall time, every summary.json number).

Rewritten whole and atomically (temporary file, then rename) each time a point finishes, so a kill never leaves a
torn file, and rows are keyed by the point's folder name, so no point appears twice. Values: numbers in full
precision (``repr``), booleans ``true``/``false``, a number summary.json holds as null (not determined) empty.
"""
from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

__all__ = ["TABLE_NAME", "LEAD_COLUMNS", "summary_numbers", "write_table", "read_table"]

TABLE_NAME = "sweep.csv"
LEAD_COLUMNS = ("point",)
STATUS_COLUMNS = ("status", "reason", "wall_s", "stop_reason")


def summary_numbers(summary: Mapping[str, Any] | None) -> dict[str, Any]:
    """The numbers of a summary.json (top level: numbers, booleans, and the nulls it gives a reason for)."""
    if not summary:
        return {}
    null_reasons = summary.get("null_reasons") or {}
    out = {}
    for key, value in summary.items():
        if isinstance(value, (bool, int, float)) or (value is None and key in null_reasons):
            out[key] = value
    return out


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if value != value else repr(value)
    return str(value)


def write_table(path: str | os.PathLike, rows: Iterable[Mapping[str, Any]], keys: Iterable[str]) -> None:
    """Write ``rows`` (dicts: point, the varying ``keys``, status, reason, wall_s, stop_reason, summary numbers)
    to ``path`` atomically; the summary columns are the union of the rows' numbers, in order of appearance."""
    rows = list(rows)
    keys = list(keys)
    head = list(LEAD_COLUMNS) + keys + list(STATUS_COLUMNS)
    extra: list[str] = []
    for row in rows:
        for name in row:
            if name not in head and name not in extra:
                extra.append(name)
    columns = head + extra
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in columns])
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        tmp.write_text(buf.getvalue())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def read_table(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """The rows of a sweep.csv by point name (strings as written); {} when there is none or it is unreadable."""
    try:
        with open(path, newline="") as f:
            return {row["point"]: row for row in csv.DictReader(f) if row.get("point")}
    except (OSError, KeyError, csv.Error):
        return {}
