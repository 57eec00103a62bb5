"""The numba kernels of the beam search (:mod:`videosprites.motion.beam`, §3
of the paper, eq. (1)) and one search step's choice of the k cheapest
candidates: a pilot on every 32nd beam bounds the k-th cost, the scoring
kernel keeps only candidates under that bound (about k of the E), and the
threshold-select runs on those. The numpy reference scores all E and takes
``np.argpartition``; both return the same indices (ties by lower index).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .revisit import shown_before
from .select import select_argpartition, select_threshold

#: Every PILOT-th beam is scored first to bound the k-th cheapest cost.
PILOT = 32


@njit(cache=True, inline="always")
def _advance(x, y, seg, vx, vy, sx, sy, ex, ey):
    """Move by (vx, vy) and switch segments by projection; return
    (x, y, segment, finished, d²) with d the distance to the current segment."""
    x += vx
    y += vy
    while True:
        dx, dy = ex[seg] - sx[seg], ey[seg] - sy[seg]
        t = ((x - sx[seg]) * dx + (y - sy[seg]) * dy) / (dx * dx + dy * dy)
        if t < 1.0:
            break
        if seg == sx.shape[0] - 1:
            return x, y, seg, True, (x - ex[seg]) ** 2 + (y - ey[seg]) ** 2
        seg += 1
    t = max(t, 0.0)
    return x, y, seg, False, (x - sx[seg] - t * dx) ** 2 + (y - sy[seg] - t * dy) ** 2


#: Margin on the projection parameter t within which :func:`_score` leaves its
#: fast path for :func:`_advance`, so both agree on the segment.
_T_EPS = 1e-9


def by_cost(indptr: np.ndarray, indices: np.ndarray, cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(indices, cost) of a CSR graph with each row's edges in ascending cost
    (ties: the original order), as :func:`score` needs them to stop early.

    indptr : (N + 1,) int64; indices : (E,) int32; cost : (E,) float64."""
    row = np.repeat(np.arange(indptr.shape[0] - 1), np.diff(indptr))
    order = np.lexsort((cost, row))
    return np.ascontiguousarray(indices[order]), np.ascontiguousarray(cost[order])


@njit(cache=True, parallel=True)
def score(bs, bx, by, bseg, bcost, offs, indptr, indices, tcost, vel, acost, geom, w1, w2, vmax, bound,
          nchunks, out_cost, out_at, count, done, done_at):
    """Score every candidate (beam b, edge e), candidate index ``offs[b]`` + its
    edge's rank, and keep those not finishing the path with total cost ≤
    ``bound``: chunk ch of the beams writes its kept (cost, index) pairs, in
    index order, into ``out_cost``/``out_at`` from the first candidate index of
    its first beam, ``count[ch]`` of them. Per beam, the least finishing cost in
    ``done`` and its candidate index in ``done_at`` (+inf, −1: none).

    bs, bseg : (B,) int32; bx, by, bcost : (B,) float64; offs : (B + 1,) int64;
    out_cost : (E,) float64, out_at : (E,) int64 for E = offs[B]; count :
    (nchunks,) int64; done : (B,) float64, done_at : (B,) int64. Each row of
    the graph must list its edges in ascending ``tcost`` (:func:`by_cost`):
    a beam that cannot reach the end of the path this step (its projection on
    the last segment is more than ``vmax``, the fastest sample's speed, from
    the end) stops at its first edge with bcost + T > ``bound``, as every
    later edge costs at least as much (the other terms are ≥ 0 and
    floating-point addition of them is monotone), so the kept set is unchanged.

    Per beam the projection t and the cross product c of its position on its
    segment (direction d) are computed once; a move v then has t + v·d/|d|²
    and c + d×v; while the new t < 1 the segment stays and d² is
    (c + d×v)²/|d|² (or the squared distance to the start for t ≤ 0): no
    division, no loop. Candidates near or past the end take :func:`_advance`.
    """
    sx, sy, ex, ey = geom[0], geom[1], geom[2], geom[3]
    nb, last = bs.shape[0], geom.shape[1] - 1
    lx, ly = ex[last] - sx[last], ey[last] - sy[last]
    reach = vmax / np.sqrt(lx * lx + ly * ly) + 1e-6  # most t on the last segment a move adds
    for ch in prange(nchunks):
        p0 = offs[ch * nb // nchunks]
        p = p0
        for b in range(ch * nb // nchunks, (ch + 1) * nb // nchunks):
            o, best, at, g = offs[b], np.inf, -1, bseg[b]
            dx, dy = ex[g] - sx[g], ey[g] - sy[g]
            inv = 1.0 / (dx * dx + dy * dy)
            rx, ry = bx[b] - sx[g], by[b] - sy[g]
            tb, cb, base = (rx * dx + ry * dy) * inv, dx * ry - dy * rx, bcost[b]
            tl = ((bx[b] - sx[last]) * lx + (by[b] - sy[last]) * ly) / (lx * lx + ly * ly)
            stop = bound if tl + reach < 1.0 else np.inf  # no edge can finish: stop at the bound
            for e in range(indptr[bs[b]], indptr[bs[b] + 1]):
                if base + tcost[e] > stop:
                    break
                j = indices[e]
                vx, vy = vel[j, 0], vel[j, 1]
                t = tb + (vx * dx + vy * dy) * inv
                if t < 1.0 - _T_EPS:  # stays on segment g
                    cq = cb + dx * vy - dy * vx
                    px, py = rx + vx, ry + vy
                    c = base + tcost[e] + w1 * acost[j, g] + w2 * (cq * cq * inv if t > 0.0 else
                                                                   px * px + py * py)
                    out_cost[p], out_at[p] = c, o  # branch-free: p only advances when kept
                    p += c <= bound
                else:
                    _, _, seg, fin, d2 = _advance(bx[b], by[b], g, vx, vy, sx, sy, ex, ey)
                    c = base + tcost[e] + w1 * acost[j, seg] + w2 * d2
                    if fin:
                        if c < best:
                            best, at = c, o
                    elif c <= bound:
                        out_cost[p], out_at[p] = c, o
                        p += 1
                o += 1
            done[b], done_at[b] = best, at
        count[ch] = p - p0


@njit(cache=True)
def _compact(out_cost, out_at, count, offs, nchunks):
    """The kept (cost, index) pairs of all chunks of :func:`score`, contiguous
    (one chunk: views of the buffers, valid until they are written again)."""
    if nchunks == 1:
        return out_cost[:count[0]], out_at[:count[0]]
    nb = offs.shape[0] - 1
    n = count.sum()
    cost, at = np.empty(n, np.float64), np.empty(n, np.int64)
    q = 0
    for ch in range(nchunks):
        p0 = offs[ch * nb // nchunks]
        cost[q:q + count[ch]] = out_cost[p0:p0 + count[ch]]
        at[q:q + count[ch]] = out_at[p0:p0 + count[ch]]
        q += count[ch]
    return cost, at


@njit(cache=True, parallel=True)
def expand(pick, beam_of, edge_of, bx, by, bseg, indices, vel, geom):
    """New (sample, x, y, segment) of the picked candidates."""
    n = pick.shape[0]
    ns, nx, ny, nseg = (np.empty(n, np.int32), np.empty(n), np.empty(n), np.empty(n, np.int32))
    for q in prange(n):
        b, j = beam_of[q], indices[edge_of[q]]
        x, y, seg, _, _ = _advance(bx[b], by[b], bseg[b], vel[j, 0], vel[j, 1],
                                   geom[0], geom[1], geom[2], geom[3])
        ns[q], nx[q], ny[q], nseg[q] = j, x, y, seg
    return ns, nx, ny, nseg


@njit(cache=True)
def merge_keep(sample, seg, x, y, cost, q):
    """(n,) bool: the cheapest state of each (sample, segment, q-px position cell)
    (ties: the earlier), by open addressing on a packed int64 key with a
    Fibonacci hash (the high bits of key × 2^64/φ)."""
    n = sample.shape[0]
    size, bits = 1, 0
    while size < 2 * n:
        size, bits = size * 2, bits + 1
    table = np.full((size, 2), -1, np.int64)  # (key, index) per slot
    shift = np.uint64(64 - bits)
    keep = np.zeros(n, np.bool_)
    for i in range(n):
        ix = min(max(int(np.floor(x[i] / q)) + 32768, 0), 65535)
        iy = min(max(int(np.floor(y[i] / q)) + 32768, 0), 65535)
        key = ((np.int64(sample[i]) * 1024 + seg[i]) << 32) | (ix << 16) | iy
        h = np.int64((np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)) >> shift)
        while table[h, 1] != -1 and table[h, 0] != key:
            h = (h + 1) & (size - 1)
        j = table[h, 1]
        if j == -1 or cost[i] < cost[j]:
            table[h, 0], table[h, 1], keep[i] = key, i, True
            if j != -1:
                keep[j] = False
    return keep


@njit(cache=True)
def compress(keep, beam_of, sample, x, y, seg, cost):
    """The states where ``keep`` ((n,) bool) holds, in order, in one pass:
    (owner beam, sample, x, y, segment, cost) as given ((n,) each)."""
    m = np.count_nonzero(keep)
    out = (np.empty(m, beam_of.dtype), np.empty(m, sample.dtype), np.empty(m), np.empty(m),
           np.empty(m, seg.dtype), np.empty(m))
    p = 0
    for i in range(keep.shape[0]):
        if keep[i]:
            out[0][p], out[1][p], out[2][p], out[3][p], out[4][p], out[5][p] = (beam_of[i], sample[i], x[i], y[i],
                                                                             seg[i], cost[i])
            p += 1
    return out


@njit(cache=True)
def children(pick, cost, offs, bsample, bx, by, bseg, indptr, indices, vel, geom, history, step, window,
             revisit):
    """The picked candidates (sorted indices ``pick`` (n,) int64, costs (n,))
    as new states in one pass: owner beam (n,) int32, sample (n,) int32, x,
    y (n,) float64, segment (n,) int32, and the cost plus ``revisit`` when the
    sample is among the beam's last ``window`` frames (``history`` = a
    :class:`~.revisit.RunHistory`'s (ptr, start, frame)): what :func:`owners`,
    :func:`expand` and ``RunHistory.revisited`` give, fused."""
    n = pick.shape[0]
    s, nseg, beam_of = np.empty(n, np.int32), np.empty(n, np.int32), np.empty(n, np.int32)
    x, y, c = np.empty(n), np.empty(n), np.empty(n)
    b = 0
    for q in range(n):
        while offs[b + 1] <= pick[q]:
            b += 1
        j = indices[indptr[bsample[b]] + pick[q] - offs[b]]
        x[q], y[q], nseg[q], _, _ = _advance(bx[b], by[b], bseg[b], vel[j, 0], vel[j, 1],
                                             geom[0], geom[1], geom[2], geom[3])
        s[q], beam_of[q], c[q] = j, b, cost[q]
        if revisit > 0:
            c[q] += revisit * shown_before(history[0], history[1], history[2], b, j, step, window)
    return beam_of, s, x, y, nseg, c


@njit(cache=True)
def owners(pick, offs):
    """(n,) int32 beam of each picked candidate index (``pick`` sorted, ``offs``
    (B + 1,) the beams' first candidate indices): one merge walk, no search."""
    out = np.empty(pick.shape[0], np.int32)
    b = 0
    for q in range(pick.shape[0]):
        while offs[b + 1] <= pick[q]:
            b += 1
        out[q] = b
    return out




@dataclass
class Step:
    """Inputs of one step's scoring: the kept beams (sample, x, y, seg, cost:
    (B,) arrays), ``offs`` (B + 1,) int64 first candidate index per beam, and
    the fixed ``problem`` = (indptr, indices, tcost, velocity, acost, geom, w1, w2,
    vmax), rows in ascending tcost (:func:`by_cost`), vmax the fastest speed (px/frame)."""

    sample: np.ndarray
    x: np.ndarray
    y: np.ndarray
    seg: np.ndarray
    cost: np.ndarray
    offs: np.ndarray
    problem: tuple


def _run(step: Step, beams: slice, offs: np.ndarray, bound: float, nchunks: int, buffers):
    """:func:`score` on the beams ``beams`` (a slice) with candidate offsets ``offs``."""
    out_cost, out_at = buffers
    b = beams
    count = np.empty(nchunks, np.int64)
    done, done_at = np.empty(offs.shape[0] - 1), np.empty(offs.shape[0] - 1, np.int64)
    score(step.sample[b], step.x[b], step.y[b], step.seg[b], step.cost[b], offs, *step.problem, bound,
          nchunks, out_cost, out_at, count, done, done_at)
    return _compact(out_cost, out_at, count, offs, nchunks), done, done_at


def _pilot_bound(step: Step, k: int, buffers, guess: float = np.inf) -> float:
    """An upper estimate of the k-th cheapest candidate cost from every
    :data:`PILOT`-th beam (+inf when the pilot cannot tell): the rank-th
    cheapest of the pilot's candidates. With a ``guess`` of that cost the
    pilot keeps only candidates under it (and stops its beams early, as the
    full pass does), scoring again without it when too few pass, so the value
    is the same whatever the guess."""
    sub = slice(0, None, PILOT)
    deg = np.diff(step.offs)[sub]
    offs = np.zeros(deg.shape[0] + 1, np.int64)
    np.cumsum(deg, out=offs[1:])
    r = k * offs[-1] / max(step.offs[-1], 1)
    rank = int(1.2 * r + 4 * np.sqrt(r) + 8)
    (cost, _), _, _ = _run(step, sub, offs, guess, 1, buffers)
    if cost.shape[0] <= rank and guess < np.inf:
        (cost, _), _, _ = _run(step, sub, offs, np.inf, 1, buffers)
    return float(np.partition(cost, rank)[rank]) if rank < cost.shape[0] else np.inf


def cheapest(step: Step, k: int, nchunks: int, reference: bool, buffers, guess: float = np.inf):
    """The k cheapest unfinished candidates of a step: (index (n,) int64 sorted,
    cost (n,) float64), n = min(k, unfinished); per beam the least finishing
    cost ``done`` (B,) and its candidate index ``done_at`` (B,); and the bound
    used (+inf for the reference).

    ``reference``: score all and select with ``np.argpartition``; else bound by
    :func:`_pilot_bound` (``guess``: see there; falling back to no bound when
    fewer than k pass)."""
    whole = slice(None)
    if reference:
        (cost, at), done, done_at = _run(step, whole, step.offs, np.inf, 1, buffers)
        pick = select_argpartition(cost, k)
        return at[pick], cost[pick], done, done_at, np.inf
    bound = _pilot_bound(step, k, buffers, guess)
    (cost, at), done, done_at = _run(step, whole, step.offs, bound, nchunks, buffers)
    if cost.shape[0] < k and bound < np.inf:
        (cost, at), done, done_at = _run(step, whole, step.offs, np.inf, nchunks, buffers)
    pick = select_threshold(cost, k)
    return at[pick], cost[pick], done, done_at, bound
