"""TOML text of a nested dict of scalars, lists and tables (no tomli_w dependency; ``None`` values omitted):
what ``Scene.to_toml`` writes."""
from __future__ import annotations

import json
import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def _toml_table(lines: list[str], prefix: str, table: Mapping[str, Any]) -> None:
    scalars = [(k, v) for k, v in table.items() if v is not None and not isinstance(v, Mapping)]
    tables = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
    if prefix:
        lines.append(f"[{prefix}]")
    for k, v in scalars:
        lines.append(f"{k} = {_toml_value(v)}")
    if prefix or scalars:
        lines.append("")
    for k, v in tables:
        _toml_table(lines, f"{prefix}.{k}" if prefix else k, v)


def dumps(table: Mapping[str, Any], header: Iterable[str] = ()) -> str:
    """TOML text of ``table``: the ``header`` lines (comments), then its scalars, then its sub-tables in order."""
    lines = list(header)
    _toml_table(lines, "", table)
    return "\n".join(lines).rstrip("\n") + "\n"
