"""Atomic writes and the attributes every project HDF5 file carries (DESIGN.md,
"The stage contract")."""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Iterator

import h5py

from .errors import FormatError, InputError

#: Names of the files of a project folder and the command that makes each.
MAKERS = {
    "sprites.h5": "vsprite extract VIDEO -o {dir}",
    "features.h5": "vsprite features {dir}",
    "candidates.h5": "vsprite features {dir} --candidates 300",
    "labels.jsonl": "vsprite label {dir}",
    "metric.json": "vsprite train {dir}",
    "transitions.h5": "vsprite train {dir}",
    "control.h5": "vsprite control {dir}",
}


def version() -> str:
    from . import __version__

    return __version__


_DIGESTS: dict[tuple, str] = {}


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes (``hashlib.file_digest``: one reused
    buffer, ~1.3 GB/s here); remembered for the life of the process while the
    file keeps its inode, size and mtime (project files are replaced by
    rename, so a rewrite changes the inode), since one command may check the
    same input several times."""
    st = os.stat(path)
    key = (os.path.realpath(path), st.st_ino, st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        with open(path, "rb") as f:
            _DIGESTS[key] = hashlib.file_digest(f, "sha256").hexdigest()
    return _DIGESTS[key]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_file(path: str | os.PathLike) -> None:
    """Flush a file's data to disk (it may be open elsewhere, e.g. by h5py)."""
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


def fsync_dir(folder: str | os.PathLike) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success fsync it and rename it
    over ``path``, on any exception delete it, so no half-written file is left."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
    tmp = Path(tmp)
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, path)
        fsync_dir(path.parent)
    finally:
        tmp.unlink(missing_ok=True)


def resume_partial(path: Path, key: str, create) -> h5py.File:
    """The ``*.partial`` file of an interrupted run started with the same ``key``
    (its ``done`` dataset marks finished row blocks), else a new one set up by
    ``create(f)`` (see :func:`finish_partial`)."""
    with contextlib.suppress(OSError, KeyError):
        f = h5py.File(path, "r+")
        if f.attrs.get("resume_key") == key and "done" in f:
            return f
        f.close()
    path.unlink(missing_ok=True)
    f = h5py.File(path, "w")
    f.attrs["resume_key"] = key
    create(f)
    f.flush()
    return f


def finish_partial(partial: Path, out: Path) -> Path:
    """Publish a finished resumable ``*.partial`` file as ``out``: fsync, rename, fsync the folder."""
    fsync_file(partial)
    os.replace(partial, out)
    fsync_dir(out.parent)
    return out


def write_json(path: str | os.PathLike, obj) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=False) + "\n")


def read_json(path: str | os.PathLike, *, folder: str | os.PathLike | None = None):
    path = Path(path)
    require(path)
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path} is not valid JSON ({exc}); rerun `{maker(path)}`") from None


def maker(path: Path) -> str:
    """The command that makes a project file, for error messages."""
    template = MAKERS.get(path.name, "the stage that writes {name}")
    return template.format(dir=path.parent, name=path.name)


def require(path: str | os.PathLike) -> Path:
    """Raise InputError naming the command that makes ``path`` when it is missing."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path} is missing: run `{maker(path)}` first")
    return path


def stamp(f: h5py.File, *, kind: str, format_version: int, params: dict, inputs: dict[str, str]) -> None:
    """Set the attributes every project HDF5 file carries."""
    f.attrs["kind"] = kind
    f.attrs["format_version"] = format_version
    f.attrs["videosprites_version"] = version()
    f.attrs["params"] = json.dumps(params, sort_keys=True)
    f.attrs["inputs"] = json.dumps(inputs, sort_keys=True)


def open_checked(path: str | os.PathLike, *, kind: str, format_version: int, datasets: tuple[str, ...]) -> h5py.File:
    """Open a project HDF5 file for reading, checking kind, version and datasets."""
    path = require(path)
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise FormatError(f"{path} is not a readable HDF5 file; rerun `{maker(path)}`") from None
    try:
        found = int(f.attrs.get("format_version", -1))
        if f.attrs.get("kind") != kind:
            raise FormatError(f"{path} is not a videosprites {kind} file; rerun `{maker(path)}`")
        if found > format_version:
            raise FormatError(
                f"{path} has format_version {found}, newer than this videosprites reads "
                f"({format_version}); upgrade videosprites or rerun `{maker(path)}`")
        missing = [d for d in datasets if d not in f]
        if missing:
            raise FormatError(f"{path} lacks dataset(s) {', '.join(missing)}; rerun `{maker(path)}`")
    except Exception:
        f.close()
        raise
    return f


def params_of(f: h5py.File) -> dict:
    return json.loads(f.attrs.get("params", "{}"))


def inputs_of(f: h5py.File) -> dict:
    return json.loads(f.attrs.get("inputs", "{}"))


def check_fresh(path: Path, recorded: dict[str, str], folder: Path) -> None:
    """Raise StaleError when an input named in ``recorded`` (file name → SHA-256)
    changed since ``path`` was written."""
    from .errors import StaleError

    for name, digest in recorded.items():
        src = folder / name
        if src.is_file() and sha256_file(src) != digest:
            raise StaleError(f"{src} changed after {path.name} was made: rerun `{maker(path)}`")
