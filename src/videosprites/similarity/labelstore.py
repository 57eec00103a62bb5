"""The append-only label file ``labels.jsonl`` (DESIGN.md, "The stage contract").

Each line is ``{"i", "j", "label": 0|1, "source": "human"|"estimate"|"truth",
"time"}``; an ``{"undo": true, ...}`` line withdraws the latest human label not yet
withdrawn. Reading replays the file: undo records apply, then the last label of
each (i, j) wins. Public names are re-exported by :mod:`videosprites.similarity.labels`.
"""
from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _disk
from ..errors import DiskFullError, ParameterError

SOURCES = ("human", "estimate", "truth")


@dataclass
class Labels:
    """Labelled transitions after replaying ``labels.jsonl``.

    Attributes
    ----------
    i, j : (M,) int64 ndarray
        Transition i→j.
    label : (M,) int8 ndarray
        1 = acceptable, 0 = not.
    source : (M,) str ndarray
        ``"human"``, ``"estimate"`` or ``"truth"``.
    time : (M,) float64 ndarray
        Unix time each label was written.
    skipped : int
        Lines skipped as garbage or out of range (a torn last line included).
    torn : bool
        The last line was cut off (a process died while writing it).
    """

    i: np.ndarray
    j: np.ndarray
    label: np.ndarray
    source: np.ndarray
    time: np.ndarray
    skipped: int = 0
    torn: bool = False

    def __len__(self) -> int:
        return int(self.i.shape[0])

    @classmethod
    def from_arrays(cls, i, j, label, source: str) -> "Labels":
        """Labels of one source from (M,) arrays, stamped with the current time."""
        i = np.asarray(i, np.int64)
        return cls(i, np.asarray(j, np.int64), np.asarray(label, np.int8),
                   np.full(i.shape[0], source, dtype="<U8"), np.full(i.shape[0], time.time()))

    def counts(self) -> dict[str, dict[str, int]]:
        """``{source: {"0": count, "1": count}}`` for the sources present."""
        return {s: {str(c): int(np.sum((self.source == s) & (self.label == c))) for c in (0, 1)}
                for s in SOURCES if np.any(self.source == s)}

    def pair_keys(self, n: int) -> np.ndarray:
        """(M,) int64 keys ``i·n + j`` for set operations on pairs."""
        return self.i * n + self.j


class LabelStore:
    """The append-only label file ``labels.jsonl``.

    Every :meth:`append` is flushed and fsynced before it returns, so a killed
    process loses at most the line being written; :meth:`read` skips that torn
    line with a warning, and skips (and counts) garbage or out-of-range lines.

    Parameters
    ----------
    path : path-like
        The ``labels.jsonl`` file (created on the first append).
    n : int, optional
        Number of samples N; labels with i or j outside [0, N) are refused on
        append and skipped on read.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> store = LabelStore(pathlib.Path(tempfile.mkdtemp()) / "labels.jsonl", n=10)
    >>> _ = store.append(3, 7, 1)
    >>> _ = store.append(4, 2, 0)
    >>> store.undo()
    (4, 2)
    >>> store.read().label.tolist()
    [1]
    """

    def __init__(self, path: str | os.PathLike, *, n: int | None = None):
        self.path = Path(path)
        self.n = n
        self._replay: _Replay | None = None  # the file replayed, kept in step with our appends
        self._known: tuple | None = None     # (n, size, mtime_ns) the replay reflects

    def append(self, i: int, j: int, label: int, source: str = "human") -> dict:
        """Append one label; it is on disk when this returns. Returns the record."""
        record = _check_record({"i": i, "j": j, "label": label, "source": source}, self.n)
        record["time"] = time.time()
        self._write([record])
        return record

    def extend(self, labels: Labels, *, only_new: bool = True) -> int:
        """Append many labels with one fsync at the end (for machine-made labels,
        which can be made again). With ``only_new``, pairs that already have a
        label of any source are left alone, so re-running an estimator never
        overrides a person. Returns the number of lines written."""
        keep = np.ones(len(labels), dtype=bool)
        if only_new and self.path.exists():
            old = self.read()
            n = 1 + max(int(a.max(initial=0)) for a in (labels.i, labels.j, old.i, old.j))
            keep = ~np.isin(labels.pair_keys(n), old.pair_keys(n))
        records = [_check_record({"i": int(a), "j": int(b), "label": int(c), "source": str(s),
                                  "time": float(t)}, self.n)
                   for a, b, c, s, t in zip(labels.i[keep], labels.j[keep], labels.label[keep],
                                            labels.source[keep], labels.time[keep])]
        self._write(records)
        return len(records)

    def undo(self) -> tuple[int, int] | None:
        """Withdraw the latest human label still in force; returns its (i, j), or
        None when there is nothing to undo."""
        replay = self._state(self.n)
        if not replay.human:
            return None
        pair = replay.pair(replay.human[-1])
        self._write([{"undo": True, "i": pair[0], "j": pair[1], "time": time.time()}])
        return pair

    def read(self, n: int | None = None) -> Labels:
        """Replay the file into :class:`Labels` (undo applied, last label per pair
        wins). ``n`` overrides the store's sample count for the range check.
        The replay is kept in memory and extended by this store's own appends,
        so reading after each label does not parse the file again (it is parsed
        again only when another process changed it)."""
        return self._state(self.n if n is None else n).labels()

    def _state(self, n: int | None) -> "_Replay":
        key = (n, *_stat_key(self.path))
        if self._replay is None or key != self._known:
            lines, torn = _lines(self.path)
            self._replay = _Replay(torn=torn)
            for line in lines:
                self._replay.add_line(line, n)
            self._known = key
        return self._replay

    def _write(self, records: list[dict]) -> None:
        if not records:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        data = "".join(json.dumps(r) + "\n" for r in records).encode()
        _disk.check_space(self.path, len(data) + 1)
        before = _stat_key(self.path)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            start = os.lseek(fd, 0, os.SEEK_END)
            if start and not _ends_with_newline(self.path):
                data = b"\n" + data  # close a torn line so it stays a single skipped line
            _append_all(fd, data, start, self.path)
        finally:
            os.close(fd)
        if self._replay is not None and self._known[1:] == before:  # nobody else wrote meanwhile
            for r in records:
                self._replay.add(r)
            self._replay.torn = False  # a torn last line was closed: it is a skipped line now
            self._known = (self._known[0], *_stat_key(self.path))
        else:
            self._replay = None


class _Replay:
    """``labels.jsonl`` replayed: every record in file order as growing numpy
    columns, with withdrawn ones (undo) marked, and the human records still in
    force, so :meth:`labels` is a few vectorised passes."""

    _DTYPES = {"i": np.int64, "j": np.int64, "label": np.int8, "source": np.int8,
               "time": np.float64, "alive": np.bool_}

    def __init__(self, *, torn: bool = False):
        self.cols = {k: np.empty(1024, dt) for k, dt in self._DTYPES.items()}
        self.size = 0
        self.human: list[int] = []
        self.skipped, self.torn = int(torn), torn

    def add_line(self, line: str, n: int | None) -> None:
        record = _parse(line, n)
        if record is None:
            self.skipped += bool(line.strip())
        else:
            self.add(record)

    def add(self, record: dict) -> None:
        """Apply one valid record: a label, or an undo of the latest human label."""
        if record.get("undo"):
            if self.human:
                self.cols["alive"][self.human.pop()] = False
            return
        k = self.size
        if k == self.cols["i"].shape[0]:
            self.cols = {name: np.resize(c, 2 * k) for name, c in self.cols.items()}
        if record["source"] == "human":
            self.human.append(k)
        row = {**record, "source": SOURCES.index(record["source"]), "alive": True}
        for name, column in self.cols.items():
            column[k] = row[name]
        self.size = k + 1

    def pair(self, k: int) -> tuple[int, int]:
        return int(self.cols["i"][k]), int(self.cols["j"][k])

    def labels(self) -> Labels:
        """The last label in force of each pair, in the order of those labels."""
        pick = np.flatnonzero(self.cols["alive"][:self.size])
        i, j = self.cols["i"][pick], self.cols["j"][pick]
        key = i * (int(j.max(initial=0)) + 1) + j
        _, first_from_end = np.unique(key[::-1], return_index=True)
        pick = pick[np.sort(key.size - 1 - first_from_end)]
        c = {name: column[pick] for name, column in self.cols.items()}
        return Labels(c["i"], c["j"], c["label"], np.array(SOURCES, dtype="<U8")[c["source"]],
                      c["time"], self.skipped, self.torn)


def _stat_key(path: Path) -> tuple:
    try:
        st = path.stat()
    except FileNotFoundError:
        return (None, None)
    return (st.st_size, st.st_mtime_ns)


def _append_all(fd: int, data: bytes, start: int, path: Path) -> None:
    """Write all of ``data`` at the end of ``fd`` and fsync; on any failure cut
    the file back to ``start`` bytes, so no part of a batch stays (a full
    disk becomes DiskFullError)."""
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    except OSError as exc:
        os.ftruncate(fd, start)
        if _disk.is_disk_full(exc):
            raise DiskFullError(_disk.disk_full_message(path)) from None
        raise


def _ends_with_newline(path: Path) -> bool:
    with open(path, "rb") as f:
        f.seek(-1, os.SEEK_END)
        return f.read(1) == b"\n"


def _lines(path: Path) -> tuple[list[str], bool]:
    """Complete lines of the file and whether a torn (unparseable, unterminated)
    last line was dropped, with a warning."""
    if not path.exists():
        return [], False
    text = path.read_bytes().decode("utf-8", errors="replace")
    lines = text.split("\n")
    tail = lines.pop()  # "" when the file ends with a newline
    if tail.strip() and _parse(tail, None) is None:
        warnings.warn(f"{path}: the last line is cut off (a labeller was killed while "
                      "writing it); it is skipped", stacklevel=3)
        return lines, True
    return lines + [tail], False


def _parse(line: str, n: int | None) -> dict | None:
    """The record on one line, or None when the line is not a valid record."""
    try:
        record = json.loads(line)
        if not isinstance(record, dict):
            return None
        if record.get("undo") is True:
            return record
        return _check_record(record, n)
    except (ValueError, ParameterError):
        return None


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _check_record(record: dict, n: int | None) -> dict:
    """Validated copy of a label record; ParameterError names what is wrong."""
    i, j, label, source = (record.get(k) for k in ("i", "j", "label", "source"))
    if not (_is_int(i) and _is_int(j) and 0 <= i and 0 <= j and (n is None or (i < n and j < n))):
        raise ParameterError(f"label pair (i, j) must be integers in [0, {n or 'N'}), got ({i!r}, {j!r})")
    if not _is_int(label) or label not in (0, 1):
        raise ParameterError(f"label must be 0 or 1, got {label!r}")
    if source not in SOURCES:
        raise ParameterError(f"label source must be one of {', '.join(SOURCES)}, got {source!r}")
    t = record.get("time", 0.0)
    if not isinstance(t, (int, float)) or isinstance(t, bool):
        raise ParameterError(f"label time must be a number, got {t!r}")
    return {"i": int(i), "j": int(j), "label": int(label), "source": source, "time": float(t)}
