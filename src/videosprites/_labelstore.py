"""The append-only label file ``labels.jsonl`` (DESIGN.md, "The stage contract").

Each line is ``{"i", "j", "label": 0|1, "source": "human"|"estimate"|"truth",
"time"}``; an ``{"undo": true, ...}`` line withdraws the latest human label not yet
withdrawn. Reading replays the file: undo records apply, then the last label of
each (i, j) wins. Public names are re-exported by :mod:`videosprites.labels`.
"""
from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _store
from .errors import DiskFullError, ParameterError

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
        entries, _, _ = self._replay()
        human = [e for e in entries if e["source"] == "human"]
        if not human:
            return None
        last = human[-1]
        self._write([{"undo": True, "i": last["i"], "j": last["j"], "time": time.time()}])
        return last["i"], last["j"]

    def read(self, n: int | None = None) -> Labels:
        """Replay the file into :class:`Labels` (undo applied, last label per pair
        wins). ``n`` overrides the store's sample count for the range check."""
        entries, skipped, torn = self._replay(self.n if n is None else n)
        last: dict[tuple[int, int], dict] = {}
        for e in entries:  # re-insert so the order is that of each pair's last label
            last.pop((e["i"], e["j"]), None)
            last[(e["i"], e["j"])] = e
        rows = list(last.values())
        return Labels(np.array([e["i"] for e in rows], np.int64),
                      np.array([e["j"] for e in rows], np.int64),
                      np.array([e["label"] for e in rows], np.int8),
                      np.array([e["source"] for e in rows], dtype="<U8"),
                      np.array([e["time"] for e in rows], np.float64), skipped, torn)

    def _replay(self, n: int | None = None) -> tuple[list[dict], int, bool]:
        """(entries in force in file order, lines skipped, last line torn)."""
        lines, torn = _lines(self.path)
        entries: list[dict] = []
        skipped = int(torn)
        for line in lines:
            record = _parse(line, n)
            if record is None:
                skipped += bool(line.strip())
            elif record.get("undo"):
                _withdraw_last_human(entries)
            else:
                entries.append(record)
        return entries, skipped, torn

    def _write(self, records: list[dict]) -> None:
        if not records:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        data = "".join(json.dumps(r) + "\n" for r in records).encode()
        _store.check_space(self.path, len(data) + 1)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            start = os.lseek(fd, 0, os.SEEK_END)
            if start and not _ends_with_newline(self.path):
                data = b"\n" + data  # close a torn line so it stays a single skipped line
            _append_all(fd, data, start, self.path)
        finally:
            os.close(fd)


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
        if _store.is_disk_full(exc):
            raise DiskFullError(_store.disk_full_message(path)) from None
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


def _withdraw_last_human(entries: list[dict]) -> None:
    for k in range(len(entries) - 1, -1, -1):
        if entries[k]["source"] == "human":
            del entries[k]
            return
