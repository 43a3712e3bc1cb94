"""The scene's validation engine: ``SceneError``, value formatting, type coercion, range and choice checks,
unknown keys with a "did you mean", and ``_Section``, the base class of every section.

A section is a frozen keyword-only dataclass whose ``__post_init__`` coerces each field to its annotated type
(``_coerce``, which builds nested sections with ``_build``) and then runs the section's own ``_validate``; every
problem is a one-line ``SceneError`` naming the key, the allowed range and the fix.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
import math
import numbers
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any, ClassVar


class SceneError(ValueError):
    """An invalid scene: the (one-line) message names the key, the allowed range and the fix."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


# --------------------------------------------------------------------------------------------------------
# Helpers: value formatting, type coercion, unknown keys
# --------------------------------------------------------------------------------------------------------
def _fmt(value: Any) -> str:
    """A value as it would be written in TOML (for messages)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if value is None:
        return "(absent)"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _err(key: str, value: Any, message: str) -> SceneError:
    return SceneError(f"{key} = {_fmt(value)}: {message}")


def _suggest(word: str, candidates: Iterable[str]) -> str | None:
    candidates = list(candidates)
    lower = {c.lower(): c for c in candidates}
    if word.lower() in lower:
        return lower[word.lower()]
    match = difflib.get_close_matches(word, candidates, n=1, cutoff=0.6)
    if not match:
        match = difflib.get_close_matches(word.lower(), list(lower), n=1, cutoff=0.6)
        match = [lower[m] for m in match]
    return match[0] if match else None


def _unknown(prefix: str, key: str, valid: Iterable[str], what: str = "key") -> SceneError:
    valid = sorted(valid)
    full = f"{prefix}.{key}" if prefix else key
    hint = _suggest(key, valid)
    tip = f"; did you mean {prefix + '.' if prefix else ''}{hint}?" if hint else ""
    return SceneError(f"unknown {what} {full}{tip} (valid: {', '.join(valid)})")


_TYPE_WORDS = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}


def _hint_args(hint: Any) -> tuple:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return typing.get_args(hint)
    return (hint,)


def _coerce(key: str, value: Any, hint: Any) -> Any:
    """Convert a TOML/Python value to the field's annotated type or raise a SceneError naming ``key``."""
    args = _hint_args(hint)
    allowed = [a for a in args if a is not type(None)]
    if value is None:
        if type(None) in args:
            return None
        raise SceneError(f"{key} is missing: it must be {' or '.join(_TYPE_WORDS.get(a, str(a)) for a in allowed)}")
    section_types = [a for a in allowed if isinstance(a, type) and issubclass(a, _Section)]
    if section_types:
        cls = section_types[0]
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            return _build(cls, value, key)
        raise _err(key, value, f"must be a table ([{key}])")
    words = " or ".join(_TYPE_WORDS.get(a, str(a)) for a in allowed)
    if isinstance(value, bool):
        if bool in allowed:
            return value
    elif isinstance(value, str):
        if str in allowed:
            return value
    elif isinstance(value, numbers.Integral):
        if int in allowed:
            return int(value)
        if float in allowed:
            return float(value)
    elif isinstance(value, numbers.Real):
        v = float(value)
        if float in allowed:
            if not math.isfinite(v):
                raise _err(key, value, "must be a finite number")
            return v
        if int in allowed and math.isfinite(v) and v.is_integer():
            return int(v)
    raise _err(key, value, f"must be {words}")


def _hints(cls: type) -> dict[str, Any]:
    cache = cls.__dict__.get("_hint_cache")
    if cache is None:
        cache = typing.get_type_hints(cls)
        setattr(cls, "_hint_cache", cache)
    return cache


def _field_names(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _build(cls: type, mapping: Mapping, prefix: str):
    """Construct a section from a mapping, rejecting unknown keys (with a suggestion)."""
    if not isinstance(mapping, Mapping):
        raise _err(prefix, mapping, f"must be a table ([{prefix}])")
    names = _field_names(cls)
    for key in mapping:
        if key not in names:
            raise _unknown(prefix, str(key), names)
    for f in dataclasses.fields(cls):
        if (f.name not in mapping and f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING):
            raise SceneError(f"{prefix}.{f.name} is missing: it is required")
    return cls(**dict(mapping))


def _range(key: str, value: float, lo: float | None = None, hi: float | None = None, *,
           lo_open: bool = False, hi_open: bool = False, meaning: str = "", fix: str = "") -> None:
    ok = True
    if lo is not None:
        ok &= value > lo if lo_open else value >= lo
    if hi is not None:
        ok &= value < hi if hi_open else value <= hi
    if ok:
        return
    if lo is not None and hi is not None:
        rng = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    elif lo is not None:
        rng = f"{'>' if lo_open else '>='} {lo:g}"
    else:
        rng = f"{'<' if hi_open else '<='} {hi:g}"
    text = f"{meaning} must be {rng}" if meaning else f"must be {rng}"
    if fix:
        text += f" ({fix})"
    raise _err(key, value, text)


def _choice(key: str, value: Any, choices: Iterable[Any], meaning: str = "") -> None:
    choices = list(choices)
    if any(value == c and type(value) is type(c) for c in choices):
        return
    listed = " | ".join(_fmt(c) for c in choices)
    tip = ""
    if isinstance(value, str):
        hint = _suggest(value, [c for c in choices if isinstance(c, str)])
        if hint is not None:
            tip = f"; did you mean {_fmt(hint)}?"
    raise _err(key, value, f"{meaning + ' ' if meaning else ''}must be one of {listed}{tip}")


class _Section:
    """Base of the scene sections: coerce annotated types, then run ``_validate``."""

    _name: ClassVar[str] = ""

    def __post_init__(self):
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            new = _coerce(self._key(f.name), value, hints[f.name])
            if new is not value:
                object.__setattr__(self, f.name, new)
        self._validate()

    def _key(self, name: str) -> str:
        return f"{self._name}.{name}"

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    def _validate(self) -> None:  # pragma: no cover - overridden
        pass

    def to_dict(self) -> dict[str, Any]:
        """The section as a plain dict (nested sections as dicts; ``None`` values kept)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if isinstance(v, _Section) else v
        return out
