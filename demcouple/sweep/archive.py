"""The sweep archive (``--archive ARCHIVE``): the small files of each finished point, kept where git can keep them.

``ARCHIVE/<point name>/`` holds a finished point's ``summary.json`` and ``scene.resolved.toml`` (what
``tasks.point_state`` needs to call a folder done), plus its ``checkpoint.npz`` while a point that continues from it
([sweep] continue_along) has not finished. Every file is written under a temporary name, then renamed, so a kill
never leaves a torn copy. On a fresh machine (the run folders gone) ``restore`` puts the two files back into
``OUT/points/<name>/`` with a ``RESTORED_FROM_ARCHIVE`` marker: the point counts as done and is not run again.
"""
from __future__ import annotations

import os
import re
import shutil
import time
from pathlib import Path

from demcouple.sweep.tasks import _read_summary, _scene_difference, finished

__all__ = ["ARCHIVED_FILES", "CHECKPOINT", "MARKER", "archived_copy", "save", "drop_checkpoint", "restore",
           "has_checkpoint", "is_restored"]

ARCHIVED_FILES = ("summary.json", "scene.resolved.toml")
CHECKPOINT = "checkpoint.npz"
MARKER = "RESTORED_FROM_ARCHIVE"  # one line in a restored point's folder: where from, when


def _copy_atomic(source: Path, target: Path) -> None:
    tmp = target.with_name(f".{target.name}.tmp{os.getpid()}")
    try:
        shutil.copyfile(source, tmp)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def archived_copy(archive: Path, name: str, scene) -> tuple[bool, str]:
    """Whether ``ARCHIVE/<name>`` holds a finished run of ``scene`` (True, ""), else (False, why in one line; ""
    when there is no copy at all). Same comparison as ``tasks.point_state``: a key outside [run] that differs."""
    from demcouple import load_scene
    from demcouple.scene import SceneError

    folder = Path(archive) / name
    if not all((folder / f).exists() for f in ARCHIVED_FILES):
        return False, ""
    try:
        old = load_scene(folder / "scene.resolved.toml")
    except SceneError as exc:
        return False, f"its scene.resolved.toml cannot be read as a scene ({exc})"
    diff = _scene_difference(old, scene)
    if diff:
        return False, f"it holds a run of another scene ({diff})"
    if not finished(_read_summary(folder), scene):
        return False, "its summary.json is not of a run finished for this scene (run.duration raised?)"
    return True, ""


def has_checkpoint(archive: Path, name: str) -> bool:
    return (Path(archive) / name / CHECKPOINT).exists()


def is_restored(run_dir: Path) -> bool:
    return (Path(run_dir) / MARKER).exists()


# the [run] line that names this machine's bed cache (the sweep makes it absolute for its workers): the archive is
# committed and read on other machines, and [run] keys are not compared on restore
_BED_CACHE_LINE = re.compile(r"^bed_cache = .*\n", re.MULTILINE)


def _write_atomic(text: str, target: Path) -> None:
    tmp = target.with_name(f".{target.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, target)


def save(archive: Path, name: str, run_dir: Path, with_checkpoint: bool) -> None:
    """Copy a finished point's summary.json and scene.resolved.toml (and its checkpoint.npz when
    ``with_checkpoint`` and the folder has one) into ``ARCHIVE/<name>/``; without ``with_checkpoint`` an archived
    checkpoint is removed."""
    folder = Path(archive) / name
    folder.mkdir(parents=True, exist_ok=True)
    _copy_atomic(Path(run_dir) / "summary.json", folder / "summary.json")
    scene_text = (Path(run_dir) / "scene.resolved.toml").read_text()
    _write_atomic(_BED_CACHE_LINE.sub("", scene_text), folder / "scene.resolved.toml")
    if with_checkpoint and (Path(run_dir) / CHECKPOINT).exists():
        _copy_atomic(Path(run_dir) / CHECKPOINT, folder / CHECKPOINT)
    elif not with_checkpoint:
        drop_checkpoint(archive, name)


def drop_checkpoint(archive: Path, name: str) -> None:
    """Remove ``ARCHIVE/<name>/checkpoint.npz`` (every point that continues from it has finished)."""
    (Path(archive) / name / CHECKPOINT).unlink(missing_ok=True)


def restore(archive: Path, name: str, run_dir: Path) -> None:
    """Copy the archived files of ``name`` (its checkpoint.npz too, when archived) into ``run_dir`` with the
    ``RESTORED_FROM_ARCHIVE`` marker; ``archived_copy`` said the copy fits the point's scene."""
    source, run_dir = Path(archive) / name, Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    files = ARCHIVED_FILES + ((CHECKPOINT,) if has_checkpoint(archive, name) else ())
    for f in files:
        _copy_atomic(source / f, run_dir / f)
    (run_dir / MARKER).write_text(f"restored from {source.resolve()} at {time.strftime('%Y-%m-%d %H:%M:%S %Z')}: "
                                  f"{', '.join(files)} only (no run.h5)\n")
