"""Selecting the k cheapest of many candidate costs without sorting them, for
the beam search (§3 of the paper): a strided sample brackets the k-th value,
then three numba passes count, gather the bracket and write the indices. Ties
go to the lower index, so :func:`select_threshold` returns exactly what the
numpy reference :func:`select_argpartition` returns.
"""
from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

_SAMPLE = 16384  # candidates sampled to bracket the k-th cost


@njit(cache=True, parallel=True)
def _bracket(c, lo, hi, nchunks):
    """Per chunk: counts of values below ``lo``, of finite values in [lo, hi],
    and of finite values."""
    n = c.shape[0]
    below, inside, finite = (np.zeros(nchunks, np.int64), np.zeros(nchunks, np.int64),
                             np.zeros(nchunks, np.int64))
    for ch in prange(nchunks):
        nb, ni, nf = 0, 0, 0
        for i in range(ch * n // nchunks, (ch + 1) * n // nchunks):
            v = c[i]
            nb += v < lo
            ni += (v >= lo) & (v <= hi) & (v < np.inf)
            nf += v < np.inf
        below[ch], inside[ch], finite[ch] = nb, ni, nf
    return below, inside, finite


@njit(cache=True, parallel=True)
def _gather(c, lo, hi, start, nchunks):
    """Finite values in [lo, hi] in index order; chunk ch's begin at ``start[ch]``.
    Branch-free: every value is written at the next slot, which only advances
    when it belongs (the guard keeps a full chunk out of the next one's slots)."""
    n = c.shape[0]
    vals = np.empty(start[-1], c.dtype)
    for ch in prange(nchunks):
        q, end = start[ch], start[ch + 1]
        for i in range(ch * n // nchunks, (ch + 1) * n // nchunks):
            v = c[i]
            if q < end:
                vals[q] = v
            q += (v >= lo) & (v <= hi) & (v < np.inf)
    return vals


@njit(cache=True, parallel=True)
def _write(c, thr, take, start, nchunks):
    """Indices of values < thr plus the first ``take[ch]`` ties of each chunk
    (branch-free like :func:`_gather`)."""
    n = c.shape[0]
    out = np.empty(start[-1], np.int64)
    for ch in prange(nchunks):
        q, end, t = start[ch], start[ch + 1], take[ch]
        for i in range(ch * n // nchunks, (ch + 1) * n // nchunks):
            v = c[i]
            tie = (v == thr) & (t > 0)
            if q < end:
                out[q] = i
            q += (v < thr) | tie
            t -= tie
    return out


@njit(cache=True)
def _select(c, k, lo, hi, nchunks):
    """k smallest finite values of c given a bracket [lo, hi] expected to hold the
    k-th (widened to ±inf when it does not): count, gather the bracket, find the
    threshold there, write the indices — three passes over c, no sort of c."""
    below, inside, finite = _bracket(c, lo, hi, nchunks)
    if finite.sum() <= k:
        out_start = np.zeros(nchunks + 1, np.int64)
        out_start[1:] = np.cumsum(finite)
        return _write(c, np.inf, np.zeros(nchunks, np.int64), out_start, nchunks)
    if below.sum() >= k:
        lo, hi = -np.inf, lo
    elif below.sum() + inside.sum() < k:
        lo, hi = hi, np.inf
    if not np.isfinite(lo + hi):
        below, inside, finite = _bracket(c, lo, hi, nchunks)
    start = np.zeros(nchunks + 1, np.int64)
    start[1:] = np.cumsum(inside)
    vals = _gather(c, lo, hi, start, nchunks)
    thr = np.partition(vals, k - below.sum() - 1)[k - below.sum() - 1]
    ties_left = k - below.sum()
    take, out_start = np.zeros(nchunks, np.int64), np.zeros(nchunks + 1, np.int64)
    for ch in range(nchunks):
        seg = vals[start[ch]:start[ch + 1]]
        less = np.sum(seg < thr)
        ties_left -= less
        out_start[ch + 1] = out_start[ch] + below[ch] + less
    for ch in range(nchunks):
        seg = vals[start[ch]:start[ch + 1]]
        take[ch] = min(np.sum(seg == thr), ties_left)
        ties_left -= take[ch]
        out_start[ch + 1:] += take[ch]
    return _write(c, thr, take, out_start, nchunks)


def select_threshold(cost: np.ndarray, k: int) -> np.ndarray:
    """Indices (sorted, int64) of the k smallest finite entries of ``cost``
    ((E,) float64), ties broken by lower index: a strided sample brackets the
    k-th value, then numba counts, gathers the bracket and writes (no sort of cost)."""
    sample = cost[::max(1, cost.shape[0] // _SAMPLE)]
    r = k * sample.shape[0] / max(cost.shape[0], 1)
    margin = 4 * np.sqrt(r) + 8
    ranks = [int(v) for v in (r - margin, r + margin) if 0 <= v < sample.shape[0]]
    part = np.partition(sample, ranks) if ranks else sample
    lo = part[int(r - margin)] if 0 <= r - margin < sample.shape[0] else -np.inf
    hi = part[int(r + margin)] if r + margin < sample.shape[0] else np.inf
    return _select(cost, k, lo, hi, 4 * numba.get_num_threads())


def select_argpartition(cost: np.ndarray, k: int) -> np.ndarray:
    """Reference for :func:`select_threshold` with ``np.argpartition``."""
    finite = np.isfinite(cost)
    if np.count_nonzero(finite) <= k:
        return np.flatnonzero(finite)
    thr = cost[np.argpartition(cost, k - 1)[k - 1]]
    less = np.flatnonzero(cost < thr)
    ties = np.flatnonzero(cost == thr)[:k - less.shape[0]]
    return np.sort(np.concatenate([less, ties]))
