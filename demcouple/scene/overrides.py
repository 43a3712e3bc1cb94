"""Command-line overrides ``section.key=value`` (``--set``): parsing, checking the key path against the schema,
and applying them to a scene dict (``apply_overrides``)."""
from __future__ import annotations

import copy
import json
import math
import os
import sys
from collections.abc import Iterable, Mapping
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

from demcouple.scene.scene import _SECTIONS
from demcouple.scene.validation import SceneError, _hint_args, _hints, _field_names, _Section, _unknown


def override_text(value: Any) -> str:
    """A Python value as the TOML value text that the override parser (``--set key=TEXT``) reads back to the
    same value: the inverse of ``_parse_override_value`` for numbers, bools, strings, paths and lists.
    Raises TypeError for anything else."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (str, os.PathLike)):
        return json.dumps(os.fspath(value))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(override_text(v) for v in value) + "]"
    raise TypeError(f"override value {value!r}: expected a number, bool, string or list")


def flatten_keys(table: Mapping, prefix: str = "") -> dict[str, Any]:
    """{"physics": {"Theta": x}} -> {"physics.Theta": x}: nested tables as dotted key paths (the form of
    ``--set`` keys)."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            out.update(flatten_keys(value, name))
        else:
            out[name] = value
    return out


def _parse_override_value(text: str) -> Any:
    text = text.strip()
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _override_target(path: list[str], raw: str) -> None:
    """Check an override key path against the schema; raise a SceneError naming it."""
    section = path[0]
    if section not in _SECTIONS:
        raise _unknown("", section, _SECTIONS, what="section") if len(path) > 1 else \
            SceneError(f"override {raw!r}: the key must be section.key, e.g. physics.Theta=0.1")
    if len(path) < 2:
        raise SceneError(f"override {raw!r}: the key must be section.key, e.g. {section}.KEY=VALUE")
    cls = _SECTIONS[section]
    prefix = section
    for i, key in enumerate(path[1:], start=1):
        names = _field_names(cls)
        if key not in names:
            raise _unknown(prefix, key, names)
        hint = _hints(cls)[key]
        nested = [a for a in _hint_args(hint) if isinstance(a, type) and issubclass(a, _Section)]
        last = i == len(path) - 1
        if nested and not last:
            cls, prefix = nested[0], f"{prefix}.{key}"
            continue
        if not last:
            raise SceneError(f"override {raw!r}: {prefix}.{key} is not a table")
        return


_EXCLUSIVE = {("domain", "bed_layers"): "n_particles", ("domain", "n_particles"): "bed_layers",
              ("material", "u_star"): "Theta", ("material", "Theta"): "u_star"}


def apply_overrides(d: Mapping[str, Any], overrides: Iterable[str] = ()) -> dict[str, Any]:
    """Return a deep copy of ``d`` with CLI overrides ``"section.key=value"`` applied.

    Values are parsed as TOML values (``0.1``, ``true``, ``"auto"``, ``[1, 2]``), falling back to the raw
    string. Nested keys work (``fluid.openfoam.dims=2``). Setting one of domain.bed_layers / n_particles (or
    material.u_star / Theta) drops the other. Unknown keys raise a SceneError naming them.
    """
    out = copy.deepcopy(dict(d))
    if isinstance(overrides, str):
        overrides = [overrides]
    for raw in overrides:
        if "=" not in raw:
            raise SceneError(f"override {raw!r}: expected section.key=value, e.g. physics.Theta=0.1")
        key, _, text = raw.partition("=")
        path = [p.strip() for p in key.strip().split(".")]
        if not all(path):
            raise SceneError(f"override {raw!r}: empty key component; expected section.key=value")
        _override_target(path, raw)
        value = _parse_override_value(text)
        node = out
        for part in path[:-1]:
            child = node.get(part)
            if not isinstance(child, dict):
                child = dict(child) if isinstance(child, Mapping) else {}
                node[part] = child
            node = child
        node[path[-1]] = value
        if len(path) == 2 and tuple(path) in _EXCLUSIVE:
            node.pop(_EXCLUSIVE[tuple(path)], None)
    return out
