"""summary.json writer and reader: strict JSON (RFC 8259, no NaN or Infinity).

A number that cannot be determined (NaN or infinite in ``Simulation.summary``) is written as ``null``, and
the key ``null_reasons`` maps each such key (dotted for nested ones) to why; a key without a reason from the
simulation gets a generic one. The file is written atomically (temporary file, then rename).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

NULL_REASONS = "null_reasons"
NOT_FINITE = "not determined: the value is not finite (no reason recorded)"


def _strict(value, key: str, reasons: dict[str, str]):
    if isinstance(value, float) and not math.isfinite(value):
        reasons.setdefault(key, NOT_FINITE)
        return None
    if isinstance(value, dict):
        return {k: _strict(v, f"{key}.{k}" if key else str(k), reasons) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v, f"{key}[{i}]", reasons) for i, v in enumerate(value)]
    return value


def strict_summary(summary: dict) -> dict:
    """A copy of ``summary`` with every non-finite float replaced by None and ``null_reasons`` completed.

    Reasons already in ``summary["null_reasons"]`` are kept for the keys that are null (None or non-finite);
    those of keys that hold a number are dropped.
    """
    given = dict(summary.get(NULL_REASONS) or {})
    body = {k: v for k, v in summary.items() if k != NULL_REASONS}
    reasons: dict[str, str] = {}
    out = {}
    for key, value in body.items():
        found: dict[str, str] = {}
        out[key] = _strict(value, key, found)
        if value is None and key in given:  # null already, with its reason (e.g. t_steady of an unsteady run)
            found[key] = given[key]
        for k in found:
            reasons[k] = given.get(k, found[k])
    out[NULL_REASONS] = reasons
    return out


def write_summary_json(path: Path, summary: dict) -> dict[str, str]:
    """Write ``summary`` as strict JSON to ``path`` (atomically); returns ``null_reasons`` (key -> reason)."""
    path = Path(path)
    out = strict_summary(summary)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(out, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)
    return out[NULL_REASONS]


def _reject_constant(name: str):
    raise ValueError(f"summary.json holds {name}, which is not JSON (RFC 8259)")


def read_summary_json(path: Path) -> dict:
    """Read a summary.json strictly: NaN, Infinity and -Infinity are refused (as jq or JavaScript would)."""
    return json.loads(Path(path).read_text(), parse_constant=_reject_constant)


def _nan_for_nulls(value, key: str, reasons: dict[str, str]):
    if value is None and key in reasons:
        return float("nan")
    if isinstance(value, dict):
        return {k: _nan_for_nulls(v, f"{key}.{k}" if key else str(k), reasons) for k, v in value.items()}
    if isinstance(value, list):
        return [_nan_for_nulls(v, f"{key}[{i}]", reasons) for i, v in enumerate(value)]
    return value


def read_summary(path: Path) -> tuple[dict, dict[str, str]]:
    """(summary, null_reasons) of a summary.json read strictly (``read_summary_json``): each ``null`` that
    ``null_reasons`` names (a number not determined) reads as NaN, the inverse of ``strict_summary``; a null
    without a reason (a value that is absent, not a number) stays None. ``summary`` keeps its
    ``null_reasons`` key."""
    raw = read_summary_json(path)
    reasons = dict(raw.get(NULL_REASONS) or {})
    out = {k: (v if k == NULL_REASONS else _nan_for_nulls(v, k, reasons)) for k, v in raw.items()}
    return out, reasons
