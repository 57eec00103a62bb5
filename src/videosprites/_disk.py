"""Disk space and durability of project writes: fsync of files and folders, the
free-space check before a write, and the one-line message for a full disk."""
from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

from .errors import DiskFullError

#: Bytes kept free beyond what a write is expected to need (HDF5 metadata, the
#: file system's own blocks).
MARGIN = 1 << 20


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


def _mount_point(path: Path) -> Path:
    path = Path(os.path.abspath(path))
    while not os.path.ismount(path) and path != path.parent:
        path = path.parent
    return path


def _mb(nbytes: int) -> str:
    return f"{nbytes / 2 ** 20:.1f} MB"


def disk_full_message(target: str | os.PathLike, *, free: int | None = None, need: int | None = None,
                      kept: Path | None = None) -> str:
    """The one line for a full disk: where, how much, and that nothing changed
    (``kept``: the resumable partial file of the finished blocks, which stays)."""
    target = Path(target)
    room = "" if free is None else f" ({_mb(free)} free, about {_mb(need or 0)} needed)"
    again = f"; the finished blocks stay in {kept.name}: free some space and rerun to resume" if kept \
        else ": free some space and rerun"
    return f"no space left on {_mount_point(target.parent)} for {target}{room}; nothing was changed{again}"


def is_disk_full(exc: BaseException) -> bool:
    """True for ENOSPC/EDQUOT, also when HDF5 reports it inside its own message."""
    return (getattr(exc, "errno", None) in (errno.ENOSPC, errno.EDQUOT)
            or "errno = 28" in str(exc) or "No space left on device" in str(exc))


def check_space(target: str | os.PathLike, need: int) -> None:
    """Raise DiskFullError unless the file system of ``target``'s folder (or
    its nearest existing ancestor) has ``need`` + :data:`MARGIN` bytes free."""
    target = Path(target)
    folder = Path(os.path.abspath(target.parent))
    while not folder.exists() and folder != folder.parent:  # a folder -o is yet to make
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if free < need + MARGIN:
        raise DiskFullError(disk_full_message(target, free=free, need=need + MARGIN))
