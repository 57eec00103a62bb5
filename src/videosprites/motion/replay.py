"""Revisits of many candidate stretches at once: the ``revisit`` term of the
SCA 2002 objective (:mod:`videosprites.motion.objective`) for every
replacement a move of the optimiser (:mod:`videosprites.motion.replace`) tries.

A frame k revisits when its sample was shown at one of the W frames before it
(:func:`videosprites.motion.quality.revisits`, the cost of
:mod:`videosprites.motion.revisit`). Replacing frames a … b−1 changes that for
those frames and for the W frames after them only, so each candidate is
scored on the W frames before it, itself and the W frames after it: one pass
per row with the last frame each sample was seen at, O(rows × (2W + m)).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .quality import revisits


@njit(cache=True)
def stretch_revisits(before: np.ndarray, rows: np.ndarray, after: np.ndarray, window: int,
                     n: int) -> np.ndarray:
    """(C, m + Q) bool: frame t of ``rows`` (C, m) int64 then ``after`` (Q,) int64
    shows a sample shown at most ``window`` frames before it, with ``before``
    (P,) int64 the frames just before each row; samples are < ``n``."""
    c, m, p, q = rows.shape[0], rows.shape[1], before.shape[0], after.shape[0]
    out = np.zeros((c, m + q), np.bool_)
    last = np.zeros(n, np.int64)
    stamp = np.full(n, -1, np.int64)
    for r in range(c):
        for t in range(p + m + q):
            x = before[t] if t < p else (rows[r, t - p] if t < p + m else after[t - p - m])
            if t >= p and stamp[x] == r and t - last[x] <= window:
                out[r, t - p] = True
            last[x], stamp[x] = t, r
    return out


def stretch_revisits_numpy(before: np.ndarray, rows: np.ndarray, after: np.ndarray, window: int) -> np.ndarray:
    """Plain-numpy twin of :func:`stretch_revisits`: :func:`~videosprites.motion.quality.revisits`
    of each row between ``before`` and ``after``."""
    return np.stack([revisits(np.r_[before, row, after], window)[before.shape[0]:] for row in rows])
