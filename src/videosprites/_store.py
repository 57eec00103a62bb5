"""Atomic writes and the attributes every project HDF5 file carries (DESIGN.md,
"The stage contract")."""
from __future__ import annotations

import contextlib
import glob
import hashlib
import io
import json
import os
import re
import secrets
import shutil
import time
from pathlib import Path
from typing import Iterator

import h5py
import numpy as np
import xxhash

from ._disk import check_space, disk_full_message, fsync_dir, fsync_file, is_disk_full
from .errors import DiskFullError, FormatError, InputError, ParameterError, VideoSpritesError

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


def _file_key(path: str | os.PathLike) -> tuple:
    """(real path, inode, size, mtime, ctime): a file's identity while it is not
    rewritten (any write or ``utime`` sets ctime to now; no tool sets it back)."""
    st = os.stat(path)
    return os.path.realpath(path), st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns


#: Most files whose digest :func:`folder_digest` remembers (the oldest are dropped).
DIGEST_CACHE_SIZE = 512
#: A digest is kept only for a file whose last change (ctime) is this much
#: older than the hashing: a write in the same clock tick could leave it unchanged.
RACY_NS = 2_000_000_000


def digest_cache_path() -> Path:
    """The per-user digest cache, ``$XDG_CACHE_HOME/videosprites/digests.json``
    (default ``~/.cache``): outside the project, which a refused command must leave as it was."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "videosprites" / "digests.json"


def folder_digest(path: str | os.PathLike) -> str:
    """:func:`sha256_file`, remembered across processes in
    :func:`digest_cache_path` (JSON real path → {"key": [inode, size,
    mtime_ns, ctime_ns], "sha256"}): trusted while the file keeps that key
    (a write, a rename over it or a ``utime`` changes it), recorded only when
    the file's ctime is :data:`RACY_NS` older than the hashing. Where the cache
    cannot be written it just hashes every time."""
    cache_path, key = digest_cache_path(), _file_key(path)
    name, stat = key[0], list(key[1:])
    try:
        cache = json.loads(cache_path.read_text())
    except (OSError, ValueError):
        cache = {}
    cache = cache if isinstance(cache, dict) else {}
    entry = cache.get(name)
    if isinstance(entry, dict) and entry.get("key") == stat and isinstance(entry.get("sha256"), str):
        return entry["sha256"]
    started = time.time_ns()
    digest = sha256_file(path)
    if stat[3] < started - RACY_NS and _file_key(path) == key:
        cache.pop(name, None)
        cache[name] = {"key": stat, "sha256": digest}
        with contextlib.suppress(OSError, VideoSpritesError):
            write_json(cache_path, dict(list(cache.items())[-DIGEST_CACHE_SIZE:]))
    return digest


def sha256_file(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes (``hashlib.file_digest``: one reused
    buffer, ~1.3 GB/s here); remembered for the life of the process while the
    file keeps its inode, size and mtime (project files are replaced by
    rename, so a rewrite changes the inode), since one command may check the
    same input several times."""
    key = _file_key(path)
    if key not in _DIGESTS:
        with open(path, "rb") as f:
            _DIGESTS[key] = hashlib.file_digest(f, "sha256").hexdigest()
    return _DIGESTS[key]


_TMP_NAME = re.compile(r"\.(?P<name>.+)\.(?P<pid>\d+)-[0-9a-f]{8}\.tmp")
_LEGACY_TMP = re.compile(r"\.(?P<name>.+)\.[a-z0-9_]{8}\.tmp")  # mkstemp's, before pids
LEGACY_TMP_AGE_S = 600
#: What h5py and the readers of attributes raise on damaged content.
_DAMAGE = (OSError, RuntimeError, KeyError, IndexError, ValueError, TypeError)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _orphan(entry: Path, name: str, now: float) -> bool:
    m = _TMP_NAME.fullmatch(entry.name)
    if m and m["name"] == name:
        return int(m["pid"]) != os.getpid() and not _pid_alive(int(m["pid"]))
    m = _LEGACY_TMP.fullmatch(entry.name)
    return bool(m and m["name"] == name and now - entry.lstat().st_mtime > LEGACY_TMP_AGE_S)


def clean_orphans(path: str | os.PathLike) -> list[Path]:
    """Delete the temp files (and temp folders of PNG frames) that an earlier,
    killed write of ``path`` left beside it: names ``.NAME.PID-XXXXXXXX.tmp``
    whose process is gone, or mkstemp's ``.NAME.XXXXXXXX.tmp`` of older versions
    untouched for :data:`LEGACY_TMP_AGE_S`. Only such names are touched."""
    path = Path(path)
    if not path.parent.is_dir():
        return []
    now, removed = time.time(), []
    for entry in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        with contextlib.suppress(OSError):
            if not _orphan(entry, path.name, now):
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed.append(entry)
    return removed


def temp_name(path: Path) -> Path:
    """A fresh temp name beside ``path`` that :func:`clean_orphans` recognises."""
    return path.parent / f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp"


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, need: int | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success fsync it and rename it
    over ``path``, on any exception delete it, so no half-written file is left.

    The write protocol: orphans of earlier killed writes are removed
    (:func:`clean_orphans`); the folder must have ``need`` bytes (default: the
    size of the file replaced) plus :data:`._disk.MARGIN` free, else DiskFullError
    before anything is written; a full disk while writing becomes DiskFullError
    too, with the old file untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_orphans(path)
    check_space(path, path.stat().st_size if need is None and path.is_file() else need or 0)
    tmp = temp_name(path)
    os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))  # the umask applies
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except (OSError, RuntimeError) as exc:  # h5py reports some failed writes as RuntimeError
        if is_disk_full(exc):
            raise DiskFullError(disk_full_message(path)) from None
        raise
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def h5_output(path: str | os.PathLike) -> Iterator[h5py.File]:
    """A new HDF5 file built in memory, sealed (:func:`seal`) and written to
    ``path`` with :func:`atomic_path` when the block ends: a full disk then
    fails in a plain write, never inside HDF5's close (which leaves HDF5 in a
    state that crashes the interpreter)."""
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        yield f
        seal(f)
    data = buf.getbuffer()
    with atomic_path(path, need=data.nbytes) as tmp, open(tmp, "wb") as out:
        out.write(data)
    written_sealed(path)


XXH3 = "xxh3-128:"  # prefix of the checksums :func:`seal` writes; unprefixed ones are SHA-256


def _digest(ds: h5py.Dataset, kind: str = XXH3, values: np.ndarray | None = None) -> str:
    """Digest of a dataset's dtype, shape and values (read in ~16 MB slices):
    XXH3-128 (``kind`` = :data:`XXH3`, prefixed) or SHA-256 (``kind`` = "", the
    checksums of files sealed before). A damage check, not a signature: XXH3
    hashes the mouse's 234 MB of crops in 0.09 s where SHA-256 took 2.4–3.5 s.
    ``values``: the array just written to ``ds``, hashed from memory instead
    of read back (used when it has the dataset's dtype and shape)."""
    h = xxhash.xxh3_128(f"{ds.dtype.str}{ds.shape}".encode()) if kind == XXH3 else \
        hashlib.sha256(f"{ds.dtype.str}{ds.shape}".encode())
    if values is not None and values.dtype == ds.dtype and values.shape == ds.shape:
        h.update(np.ascontiguousarray(values).data)  # the bytes the slices below would give, in one call
    elif ds.shape == () or ds.size == 0:
        h.update(np.asarray(ds[()]).tobytes())
    else:
        rows = max(1, (16 << 20) // max(1, ds.dtype.itemsize * (ds.size // ds.shape[0])))
        for start in range(0, ds.shape[0], rows):
            h.update(np.ascontiguousarray(ds[start:start + rows]).data)  # the slice's bytes, not a copy
    return kind + h.hexdigest()


def _datasets(f: h5py.File) -> list[str]:
    names: list[str] = []
    f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    return names


def seal(f: h5py.File, written: dict[str, np.ndarray] | None = None) -> None:
    """Record the :func:`_digest` of every dataset in the ``checksums`` attribute
    (JSON name → hex), checked by :func:`open_checked`. ``written``: name →
    the array just written to that dataset, hashed from memory instead of read
    back through h5py (which holds the GIL: the mouse's 260 MB of crops read
    back slowed the figure drawn meanwhile)."""
    known = written or {}
    f.attrs["checksums"] = json.dumps({name: _digest(f[name], values=known.get(name)) for name in _datasets(f)},
                                      sort_keys=True)


_VERIFIED: set[tuple] = set()


def verify(f: h5py.File, path: Path) -> None:
    """Raise FormatError when a dataset's values no longer match the checksum
    recorded by :func:`seal` (files written before checksums pass); once per
    process for a file that keeps its inode, size and mtime."""
    recorded = f.attrs.get("checksums")
    key = _file_key(path)
    if recorded is None or key in _VERIFIED:
        return
    try:
        for name, digest in json.loads(recorded).items():
            if name not in f or _digest(f[name], XXH3 if digest.startswith(XXH3) else "") != digest:
                raise FormatError(f"{path} is damaged (dataset {name} does not match its checksum); "
                                  f"rerun `{maker(path)}`")
    except _DAMAGE as exc:
        raise FormatError(f"{path} is damaged ({type(exc).__name__} reading it); rerun "
                          f"`{maker(path)}`") from None
    _VERIFIED.add(key)


def written_sealed(path: Path) -> None:
    """Mark a file this process has just sealed (:func:`seal`) and published as
    verified: its checksums were computed from the very bytes written, so the
    next stage of the same process (``make``) need not hash them again
    (:func:`verify`; the mouse's sprites.h5 and features.h5: 1.3 + 0.6 s CPU).
    A later rewrite changes the file's key and is verified as usual."""
    _VERIFIED.add(_file_key(path))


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
    check_space(path, 0)
    f = h5py.File(path, "w")
    f.attrs["resume_key"] = key
    create(f)
    f.flush()
    return f


def finish_partial(partial: Path, out: Path) -> Path:
    """Publish a finished resumable ``*.partial`` file as ``out``: seal it
    (:func:`seal`), fsync, rename, fsync the folder."""
    try:
        check_space(partial, 0)
    except DiskFullError:
        raise DiskFullError(disk_full_message(out, kept=partial)) from None
    with h5py.File(partial, "r+") as f:
        seal(f)
    fsync_file(partial)
    os.replace(partial, out)
    fsync_dir(out.parent)
    written_sealed(out)
    return out


def write_json(path: str | os.PathLike, obj) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    try:
        text = json.dumps(obj, indent=2, sort_keys=False, allow_nan=False) + "\n"
    except ValueError:
        raise ParameterError(f"{path} would hold a non-finite number (NaN or infinity); check the "
                             "options that led to it (nothing was changed)") from None
    with atomic_path(path, need=len(text.encode())) as tmp:
        tmp.write_text(text)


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


class _CheckedFile(h5py.File):
    """An HDF5 file whose ``with`` block turns a failed read of damaged content
    (h5py's OSError, a missing attribute, bad JSON in one) into FormatError."""

    def __exit__(self, exc_type, exc, tb):
        path = Path(self.filename)
        super().__exit__(exc_type, exc, tb)
        if exc_type is not None and issubclass(exc_type, _DAMAGE) \
                and not issubclass(exc_type, VideoSpritesError):
            raise FormatError(f"{path} is damaged ({exc_type.__name__} reading it); rerun "
                              f"`{maker(path)}`") from None


def open_checked(path: str | os.PathLike, *, kind: str, format_version: int, datasets: tuple[str, ...]) -> h5py.File:
    """Open a project HDF5 file for reading, checking kind, version and datasets."""
    path = require(path)
    try:
        f = _CheckedFile(path, "r")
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
        verify(f, path)
    except _DAMAGE as exc:
        f.close()
        raise FormatError(f"{path} is damaged ({type(exc).__name__} reading its attributes); "
                          f"rerun `{maker(path)}`") from None
    except Exception:
        f.close()
        raise
    return f


def params_of(f: h5py.File) -> dict:
    return json.loads(f.attrs.get("params", "{}"))


def inputs_of(f: h5py.File) -> dict:
    return json.loads(f.attrs.get("inputs", "{}"))


def check_fresh(path: Path, recorded: dict[str, str], folder: Path, *, _seen: set | None = None) -> None:
    """Raise StaleError when an input named in ``recorded`` (file name → SHA-256)
    changed since ``path`` was written, or, for an input that is itself an
    HDF5 stage file, when one of *its* recorded inputs changed (so a
    re-extracted ``sprites.h5`` is noticed through ``features.h5`` by every
    later stage, whatever its sample count)."""
    from .errors import StaleError

    seen = set() if _seen is None else _seen
    for name, digest in recorded.items():
        src = folder / name
        if not src.is_file() or name in seen:
            continue
        seen.add(name)
        if folder_digest(src) != digest:
            raise StaleError(f"{src} changed after {path.name} was made: rerun `{maker(path)}`")
        # byte for byte the file the stage that made ``path`` read, and verified
        # then: its datasets need not be hashed again in this process
        _VERIFIED.add(_file_key(src))
        if src.suffix == ".h5":
            with contextlib.suppress(OSError, ValueError):
                with h5py.File(src, "r") as f:
                    upstream = inputs_of(f)
                check_fresh(src, upstream, folder, _seen=seen)
