"""The sweep file: a base scene and a grid and/or a list of points over scene keys, validated at load.

A sweep file is TOML (docs/sweeps.md)::

    base = "fluvial.toml"                 # a scene file (relative to the sweep file), or an inline [base] table
    [set]                                 # optional: every point (like --set)
    run.duration = 100.0
    [grid]                                # the Cartesian product of these axes
    physics.Theta = [0.1, 0.2, 0.4]
    run.seed = [1, 2]
    [[zip]]                               # one axis whose keys vary together (the i-th values form one point)
    physics.s = [2.65, 2000.0]
    physics.Ga = [50.0, 5.0]
    [[points]]                            # points added as they are (after the grid's)
    physics.Theta = 0.05
    [sweep]                               # optional: series that continue from each other (docs/sweeps.md)
    continue_along = "physics.Theta"      # each point starts from the previous point's final state ...
    order = "descending"                  # ... along this key, from the largest value down (or "ascending")

Every point's scene is built and validated at load (``load_sweep``); any problem is a ``SweepError`` whose one-line
message names the key. A point's folder name (``SweepPoint.name``) is made from the values of the keys the file
varies (those in [grid], [[zip]] and [[points]]), in the order the file names them, so it is stable across
invocations of the same file.

With ``[sweep] continue_along = KEY``, the points that agree in every other varying key form a series ordered by
KEY (``order``): each point's ``previous`` is the point before it, whose final state it starts from
(``demcouple.run(..., from_run=...)``, demcouple/continuation.py); the first of a series starts from its bed. The
successive scenes must share the domain, grains and contact model (checked at load, a SweepError naming the key).
"""
from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from demcouple.scene.loader import read_toml_file
from demcouple.scene.overrides import flatten_keys, override_text

__all__ = ["SweepError", "SweepPoint", "Sweep", "load_sweep", "sweep_from_dict", "point_name"]

TOP_LEVEL_KEYS = ("base", "set", "grid", "zip", "points", "sweep")
SWEEP_OPTIONS = ("continue_along", "order")
ORDERS = ("descending", "ascending")
MAX_NAME_LENGTH = 200  # [characters] longer folder names end in a hash instead
_UNSAFE = re.compile(r"[^A-Za-z0-9._+=-]")


class SweepError(ValueError):
    """An invalid sweep file: the one-line message names the key (exit status 2)."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


@dataclass(frozen=True)
class SweepPoint:
    """One point: its folder ``name``, the ``values`` of the varying keys (dotted key -> value) and its ``scene``;
    ``previous``: the name of the point whose final state it starts from ([sweep] continue_along), else None."""

    name: str
    values: dict[str, Any]
    scene: Any = field(repr=False)
    previous: str | None = None


@dataclass(frozen=True)
class Sweep:
    """A loaded sweep: the varying ``keys`` (in the file's order) and the ``points`` (in the sweep's order);
    ``continue_along``/``order``: the [sweep] series (None: every point starts from its bed)."""

    keys: tuple[str, ...]
    points: tuple[SweepPoint, ...]
    source: str = ""
    continue_along: str | None = None
    order: str = "descending"


def _toml_value(value: Any) -> str:
    """A value as the TOML text that the scene's override parser reads back to the same value."""
    try:
        return override_text(value)
    except TypeError:
        raise SweepError(f"value {value!r}: expected a number, bool, string or list") from None


def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _short_names(keys: Iterable[str]) -> dict[str, str]:
    """The last component of each dotted key, or the whole key where two keys share their last component."""
    keys = list(keys)
    last = [k.rsplit(".", 1)[-1] for k in keys]
    return {k: (s if last.count(s) == 1 else k) for k, s in zip(keys, last)}


def point_name(values: Mapping[str, Any], keys: Iterable[str] | None = None) -> str:
    """The folder name of a point: ``Theta=0.2_seed=1`` (short key names, values as written; unsafe characters
    become '-'; a name longer than MAX_NAME_LENGTH keeps its start and ends in a hash of the whole)."""
    keys = list(values) if keys is None else list(keys)
    short = _short_names(keys)
    parts = [f"{short[k]}={_format_value(values[k])}" for k in keys if k in values]
    name = _UNSAFE.sub("-", "_".join(parts)) or "point"
    if len(name) > MAX_NAME_LENGTH:
        digest = hashlib.sha256(name.encode()).hexdigest()[:12]
        name = f"{name[:MAX_NAME_LENGTH - 13]}-{digest}"
    return name


def _axis_values(where: str, key: str, values: Any) -> list:
    if not isinstance(values, list):
        raise SweepError(f"{where}.{key} = {_toml_text(values)}: must be a list of values, e.g. [0.1, 0.2]")
    if not values:
        raise SweepError(f"{where}.{key} = []: give at least one value")
    for v in values:
        if isinstance(v, (Mapping, list)):
            raise SweepError(f"{where}.{key}: each value must be a number, bool or string, got {_toml_text(v)}")
    return values


def _toml_text(value: Any) -> str:
    try:
        return _toml_value(value)
    except SweepError:
        return repr(value)


def _check_key(key: str, where: str) -> None:
    """Raise a SweepError naming ``where``.``key`` if it is not a scene key."""
    from demcouple.scene import SceneError, apply_overrides

    try:
        apply_overrides({}, [f"{key}=0"])
    except SceneError as exc:
        raise SweepError(f"{where}.{key}: {exc}") from None


def _read_base(base: Any, folder: Path) -> tuple[dict, str]:
    if isinstance(base, str):
        path = Path(os.path.expanduser(base))
        path = path if path.is_absolute() else folder / path
        return read_toml_file(path, SweepError, f"base = {json.dumps(base)}: scene file"), str(path)
    if isinstance(base, Mapping):
        return dict(base), "[base]"
    raise SweepError(f"base = {_toml_text(base)}: must be a scene file path or a [base] table of scene sections")


def sweep_from_dict(data: Mapping[str, Any], folder: str | os.PathLike = ".", overrides: Iterable[str] = (),
                    source: str = "") -> Sweep:
    """Build and validate a sweep from its TOML table. ``folder``: where a relative base path starts;
    ``overrides``: ``--set`` strings applied to every point (after the file's [set], before the point's values)."""
    from demcouple import load_scene
    from demcouple.scene import SceneError

    for key in data:
        if key not in TOP_LEVEL_KEYS:
            import difflib

            near = difflib.get_close_matches(str(key), TOP_LEVEL_KEYS, n=1)
            tip = f"; did you mean {near[0]}?" if near else ""
            raise SweepError(f"{key}: unknown sweep key (valid: {', '.join(TOP_LEVEL_KEYS)}){tip}")
    if "base" not in data:
        raise SweepError("base is missing: give a scene file (base = \"fluvial.toml\") or a [base] table")
    base, _ = _read_base(data["base"], Path(folder))
    overrides = [overrides] if isinstance(overrides, str) else list(overrides)

    fixed = data.get("set", {})
    if not isinstance(fixed, Mapping):
        raise SweepError(f"set = {_toml_text(fixed)}: must be a table [set] of scene keys, e.g. run.duration = 100")
    fixed = flatten_keys(fixed)
    for key in fixed:
        _check_key(key, "set")

    axes: list[tuple[list[str], list[tuple]]] = []  # (keys, [values per point of the axis])
    named: list[str] = []  # the varying keys in the order the file names them

    def claim(key: str, where: str) -> None:
        _check_key(key, where)
        if key in named:
            raise SweepError(f"{where}.{key}: the key is varied twice (in [grid], [[zip]] or [[points]] already); "
                             "name each key in one axis")
        if key in fixed:
            raise SweepError(f"{where}.{key}: the key is also in [set]; a key is either fixed or varied")
        named.append(key)

    grid = data.get("grid", {})
    if not isinstance(grid, Mapping):
        raise SweepError(f"grid = {_toml_text(grid)}: must be a table [grid] of key = [values]")
    for key, values in flatten_keys(grid).items():
        claim(key, "grid")
        axes.append(([key], [(v,) for v in _axis_values("grid", key, values)]))

    zips = data.get("zip", [])
    if isinstance(zips, Mapping):
        zips = [zips]
    if not isinstance(zips, list):
        raise SweepError(f"zip = {_toml_text(zips)}: must be tables [[zip]] of key = [values] of equal length")
    for i, table in enumerate(zips):
        where = f"zip[{i}]"
        if not isinstance(table, Mapping) or not table:
            raise SweepError(f"{where}: must be a table of key = [values], e.g. physics.s = [2.65, 2000.0]")
        flat = flatten_keys(table)
        columns = []
        for key, values in flat.items():
            claim(key, where)
            columns.append(_axis_values(where, key, values))
        lengths = {len(c) for c in columns}
        if len(lengths) > 1:
            sizes = ", ".join(f"{k} has {len(c)}" for k, c in zip(flat, columns))
            raise SweepError(f"{where}: the keys vary together, so their lists must be of equal length ({sizes})")
        axes.append((list(flat), list(zip(*columns))))

    listed = data.get("points", [])
    if isinstance(listed, Mapping):
        listed = [listed]
    if not isinstance(listed, list):
        raise SweepError(f"points = {_toml_text(listed)}: must be tables [[points]] of key = value")
    point_values: list[dict[str, Any]] = []
    if axes:
        for combo in itertools.product(*(values for _, values in axes)):
            values = {}
            for (keys, _), row in zip(axes, combo):
                values.update(zip(keys, row))
            point_values.append(values)
    for i, table in enumerate(listed):
        where = f"points[{i}]"
        if not isinstance(table, Mapping) or not table:
            raise SweepError(f"{where}: must be a table of key = value, e.g. physics.Theta = 0.1")
        flat = flatten_keys(table)
        for key, value in flat.items():
            if key in fixed:
                raise SweepError(f"{where}.{key}: the key is also in [set]; a key is either fixed or varied")
            if isinstance(value, Mapping):
                raise SweepError(f"{where}.{key}: must be a value")
            _check_key(key, where)
            if key not in named:
                named.append(key)
        point_values.append(dict(flat))
    if not point_values:
        raise SweepError("no points: give a [grid], [[zip]] or [[points]] table")

    fixed_strings = [f"{k}={_toml_value(v)}" for k, v in fixed.items()]
    for raw in overrides:
        key = raw.partition("=")[0].strip()
        if key in named:
            raise SweepError(f"--set {raw}: the sweep varies {key}; change its values in the sweep file")
    points: list[SweepPoint] = []
    seen: dict[str, int] = {}
    for i, values in enumerate(point_values):
        name = point_name(values, named)
        if name in seen:
            raise SweepError(f"points {seen[name]} and {i} are the same point ({name}): remove one")
        seen[name] = i
        sets = fixed_strings + list(overrides) + [f"{k}={_toml_value(v)}" for k, v in values.items()]
        try:
            scene = load_scene(base, sets)
        except SceneError as exc:
            raise SweepError(f"point {name}: {exc}") from None
        points.append(SweepPoint(name, dict(values), scene))
    along, order = _sweep_options(data.get("sweep", {}), named)
    if along is not None:
        points = _series(points, along, order)
    return Sweep(tuple(named), tuple(points), source, along, order)


def _sweep_options(table: Any, named: list[str]) -> tuple[str | None, str]:
    """([sweep] continue_along or None, order), validated."""
    if not isinstance(table, Mapping):
        raise SweepError(f"sweep = {_toml_text(table)}: must be a table [sweep] (continue_along, order)")
    for key in table:
        if key not in SWEEP_OPTIONS:
            raise SweepError(f"sweep.{key}: unknown option (valid: {', '.join(SWEEP_OPTIONS)})")
    order = table.get("order", "descending")
    if order not in ORDERS:
        raise SweepError(f"sweep.order = {_toml_text(order)}: must be \"descending\" or \"ascending\"")
    along = table.get("continue_along")
    if along is None:
        if "order" in table:
            raise SweepError("sweep.order: needs sweep.continue_along, the key the series is ordered by")
        return None, order
    if not isinstance(along, str) or along not in named:
        varied = ", ".join(named) or "none"
        raise SweepError(f"sweep.continue_along = {_toml_text(along)}: must name a key the sweep varies "
                         f"(varied: {varied})")
    return along, order


def _series(points: list[SweepPoint], along: str, order: str) -> list[SweepPoint]:
    """The points with ``previous`` set: a series per combination of the other varying keys, ordered by ``along``;
    the successive scenes checked for a continuation (demcouple.continuation.check_compatible)."""
    from demcouple.continuation import ContinuationError, check_compatible

    groups: dict[str, list[SweepPoint]] = {}
    for p in points:
        value = p.values.get(along)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SweepError(f"sweep.continue_along = \"{along}\": point {p.name} has "
                             f"{'no value' if value is None else _toml_text(value)} for it; the series key needs a "
                             f"number at every point")
        rest = json.dumps({k: v for k, v in p.values.items() if k != along}, sort_keys=True, default=str)
        groups.setdefault(rest, []).append(p)
    previous: dict[str, str] = {}
    for members in groups.values():
        members = sorted(members, key=lambda p: p.values[along], reverse=(order == "descending"))
        for before, p in zip(members, members[1:]):
            try:
                check_compatible(before.scene, p.scene, before.name)
            except ContinuationError as exc:
                raise SweepError(f"sweep.continue_along: point {p.name} cannot start from {before.name}: {exc}") \
                    from None
            previous[p.name] = before.name
    return [SweepPoint(p.name, p.values, p.scene, previous.get(p.name)) for p in points]


def load_sweep(path: str | os.PathLike, overrides: Iterable[str] = ()) -> Sweep:
    """Read and validate a sweep file (SweepError naming the key on any problem)."""
    path = Path(path)
    data = read_toml_file(path, SweepError, "sweep file")
    return sweep_from_dict(data, path.resolve().parent, overrides, source=str(path))
