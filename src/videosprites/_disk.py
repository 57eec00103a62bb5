"""Disk space and durability of project writes: fsync of files and folders, the
free-space check before a write, and the one-line message for a full disk."""
from __future__ import annotations

import errno
import os
import shutil
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from .errors import DiskFullError

#: Bytes kept free beyond what a write is expected to need (HDF5 metadata, the
#: file system's own blocks).
MARGIN = 1 << 20


def fsync_file(path: str | os.PathLike) -> None:
    """Flush a file's data to disk (it may be open elsewhere, e.g. by h5py)."""
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


class Writeback:
    """Writes a growing file's data to disk while it is still being written:
    each :meth:`kick` starts an fdatasync on a thread of its own unless one is
    running, so the final :func:`fsync_file` waits for the last bytes only (the
    mouse's 250 MB sprites.h5: 0.33–0.38 s of fsync at the end of extraction,
    measured at load 5). A context manager: leaving it waits for the running
    flush and raises its error (unless another error is already on its way)."""

    def __init__(self, path: str | os.PathLike):
        self._fd = os.open(path, os.O_RDONLY)
        self._pool = ThreadPoolExecutor(1)
        self._running: Future | None = None

    def kick(self) -> None:
        """Start flushing what has been written so far, unless a flush is running
        (an earlier flush's error is raised here)."""
        if self._running is not None:
            if not self._running.done():
                return
            self._running.result()
        self._running = self._pool.submit(os.fdatasync, self._fd)

    def __enter__(self) -> "Writeback":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if self._running is not None and exc_type is None:
                self._running.result()
        finally:
            self._pool.shutdown(wait=True)
            os.close(self._fd)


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
