"""``load_scene``: read a scene TOML file, apply the overrides, validate."""
from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

from demcouple.scene.compat import RESOLVED_SCENE_FILE, with_older_defaults
from demcouple.scene.overrides import apply_overrides
from demcouple.scene.scene import Scene, scene_from_dict
from demcouple.scene.validation import SceneError


def read_toml_file(path: Path, error: type[Exception], what: str) -> dict:
    """The table of the TOML file ``path``; ``error`` naming ``what`` (e.g. "scene file") and the path when the
    file is missing, unreadable or not valid TOML."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{what} {str(path)!r} not found") from None
    except OSError as exc:
        raise error(f"{what} {str(path)!r} cannot be read: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: invalid TOML: {exc}") from None


def load_scene(path: str | os.PathLike, overrides: Iterable[str] = ()) -> Scene:
    """Read a scene TOML file, apply CLI overrides and validate (SceneError on any problem).

    A run folder's ``scene.resolved.toml`` written before a key existed gets that key's old value
    (``compat.with_older_defaults``): the folder resumes as it ran."""
    path = Path(path)
    data = read_toml_file(path, SceneError, "scene file")
    if path.name == RESOLVED_SCENE_FILE:
        data = with_older_defaults(data)
    return scene_from_dict(apply_overrides(data, overrides))
