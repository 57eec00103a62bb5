"""The one rule for every ``-o``: a command never removes or replaces what it
did not make (docs/how-it-works.md, "Outputs").

* A **file** output (a video, a JSON, a CSV) may be new or replace a regular
  file of the same extension; never a folder, a project stage file
  (``sprites.h5``, ``labels.jsonl``, … made by another command) or one of the
  command's own inputs.
* A **folder** output (PNG frames, the player bundle) may be new, an empty
  folder, or a folder that carries the marker of its kind and holds nothing but
  the files of that kind; it is built beside the target and swapped in.

Either is refused at once, before any work, where its file system has less than
:data:`_disk.MARGIN` free (the write itself checks again as it goes).
"""
from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from . import _disk, _store
from .errors import ParameterError

#: kind → (marker file, pattern of the only names such a folder may hold, name).
FOLDER_KINDS = {
    "frames": (".vsprite-frames", re.compile(r"frame_\d{5,}\.png|\.vsprite-frames"),
               "folder of PNG frames"),
    "player": ("vsprite-data.js", re.compile(r"index\.html|player\.js|atlas\.png|plate\.png|"
                                             r"vsprite-data\.js"), "player bundle"),
}


def _refuse(path: Path, why: str) -> ParameterError:
    return ParameterError(f"-o {path} {why}; choose another -o (nothing was changed)")


def check_file(path: str | os.PathLike, *, inputs=()) -> Path:
    """``path`` if a file output may be written there and its file system has
    room to start, else ParameterError or DiskFullError."""
    path = Path(path)
    if path.is_dir():
        raise _refuse(path, "is a folder, not a file")
    if path.exists() and not path.is_file():
        raise _refuse(path, "exists and is not a regular file")
    if path.name in _store.MAKERS and path.suffix:
        raise _refuse(path, f"would replace a project file made by `{_store.maker(path)}`")
    for src in inputs:
        if src is not None and Path(src).exists() and path.exists() and os.path.samefile(src, path):
            raise _refuse(path, "is an input of this command")
    _disk.check_space(path, 0)
    return path


def check_folder(path: str | os.PathLike, kind: str) -> Path:
    """``path`` if a ``kind`` folder (see :data:`FOLDER_KINDS`) may be put
    there and its file system has room to start, else ParameterError or
    DiskFullError."""
    path = _folder_rule(Path(path), kind)
    _disk.check_space(path, 0)
    return path


def _folder_rule(path: Path, kind: str) -> Path:
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        raise _refuse(path, "exists and is not a folder")
    if path.exists() and Path.cwd().resolve().is_relative_to(path.resolve()):
        raise _refuse(path, "is the current folder or holds it")
    if not path.exists():
        return path
    marker, allowed, name = FOLDER_KINDS[kind]
    entries = list(path.iterdir())
    if not entries:
        return path
    foreign = [e.name for e in entries if not (e.is_file() and allowed.fullmatch(e.name))]
    if foreign or not (path / marker).is_file():
        held = f"it holds {foreign[0]!r}" if foreign else f"it lacks the marker {marker}"
        raise _refuse(path, f"is not a {name} made by vsprite ({held})")
    return path


def check_video(path: str | os.PathLike, *, inputs=()) -> Path:
    """A video output: a file when it has an extension, else a folder of PNG frames."""
    path = Path(path)
    return check_file(path, inputs=inputs) if path.suffix else check_folder(path, "frames")


def publish_folder(tmp: Path, path: Path, kind: str) -> None:
    """Put the finished folder ``tmp`` (built beside ``path``) at ``path``,
    marking it, after checking the rule again; a replaced folder is moved aside
    first and deleted only once the new one is in place."""
    marker = FOLDER_KINDS[kind][0]
    path = Path(os.path.abspath(path))
    (tmp / marker).touch()
    _folder_rule(path, kind)
    old = None
    if path.exists():
        old = _store.temp_name(path)
        os.replace(path, old)
    os.replace(tmp, path)
    _disk.fsync_dir(path.parent)
    if old is not None:
        shutil.rmtree(old)


def temp_folder(path: Path) -> Path:
    """A new, empty folder beside ``path`` to build a folder output in."""
    path = Path(os.path.abspath(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    _store.clean_orphans(path)
    tmp = _store.temp_name(path)
    tmp.mkdir(mode=0o755)
    return tmp
