"""Numba kernels of the pixel terms of the pair features (Schödl & Essa 2000, §2;
definitions in :mod:`videosprites.similarity.features`), each with a plain-numpy twin
that is the test oracle: "sum of colour L2 differences weighted by the minimum
of the two pixel alphas" and "sum of absolute alpha differences", for every pair
of two sample blocks.

The pixel terms are computed on *planes*: an (N, 4, P) float32 array holding, for
each sample, its straight red, green and blue in [0, 1] and its alpha in 0…255
(integer-valued) over the P = S·S pixels of the aligned analysis canvas, one
contiguous run of P values per channel so that the pixel loop is unit-stride and
vectorises. For samples a and b (α in [0, 1] below):

    colour[a, b] = Σ_p min(α_a, α_b) · ‖rgb_a − rgb_b‖₂
    alpha[a, b]  = Σ_p |α_a − α_b| = Σ_p α_a + Σ_p α_b − 2 Σ_p min(α_a, α_b)

The identity |u − v| = u + v − 2·min(u, v) makes both terms sums of products with
min(α_a, α_b), which is 0 outside the overlap of the two alpha supports, and the
alpha sums are sums of integers, exact in float32 in any order while
2·255·S² < 2**24 (canvases up to 181 × 181). So the kernel visits only pixels
where both samples of a tile may have alpha: a sprite covers a small part of its
canvas (the mouse ≈ 8 %), and a tile of consecutive samples shares most of its
support.

Both terms are symmetric, so the dense kernel computes each unordered pair once,
in 2×2 register blocks (four pairs share the loads of four samples) inside
square tiles. For each tile pair it intersects the tiles' per-row alpha spans;
if the overlap is small it gathers those pixels of the tiles' samples into
contiguous buffers first. The tiles of the upper triangle form one flat list that
the threads take in small chunks, which keeps them balanced on a shared machine.

The per-sample terms and the per-pair kernel of listed pairs are in
:mod:`videosprites.similarity.pair_kernels`.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numba import njit, prange

#: Side of the square (i, j) tiles, in samples; the threads take tiles, and a
#: tile's overlap of alpha support is gathered once for its TILE² pairs.
TILE = 32
#: Side of the sub-tiles looped over in place when a tile is not gathered:
#: 8 + 8 samples × 4 channels × 4096 px float32 = 1 MiB, half the per-core L2.
_SUB = 8
#: Tiles a thread takes at a time from the flat tile list.
_CHUNK = 4
#: Gather a tile pair's overlap into buffers when it covers less than this
#: fraction of the canvas; otherwise loop over the whole canvas in place.
_GATHER_BELOW = 0.5


@njit(fastmath=True, inline="always")
def pixel_acc(colour, shared, ra, ga, ba, aa, rb, gb, bb, ab):
    """Add one pixel pair's min(α_a, α_b)·‖rgb_a − rgb_b‖₂ to ``colour`` and its
    min(α_a, α_b) to ``shared``."""
    dr = ra - rb
    dg = ga - gb
    db = ba - bb
    m = min(aa, ab)
    return colour + m * np.sqrt(dr * dr + dg * dg + db * db), shared + m


@njit(fastmath=True, inline="always")
def _quad(x, i0, i1, y, j0, j1):
    """Sums over all pixels of :func:`pixel_acc`'s terms for the four pairs (i0|i1) × (j0|j1)
    in one pass: (colour of i0j0, i0j1, i1j0, i1j1, min-alpha of the same), float32."""
    c00 = c01 = c10 = c11 = m00 = m01 = m10 = m11 = np.float32(0.0)
    for p in range(x.shape[2]):
        r0, g0, b0, q0 = x[i0, 0, p], x[i0, 1, p], x[i0, 2, p], x[i0, 3, p]
        r1, g1, b1, q1 = x[i1, 0, p], x[i1, 1, p], x[i1, 2, p], x[i1, 3, p]
        r2, g2, b2, q2 = y[j0, 0, p], y[j0, 1, p], y[j0, 2, p], y[j0, 3, p]
        r3, g3, b3, q3 = y[j1, 0, p], y[j1, 1, p], y[j1, 2, p], y[j1, 3, p]
        c00, m00 = pixel_acc(c00, m00, r0, g0, b0, q0, r2, g2, b2, q2)
        c01, m01 = pixel_acc(c01, m01, r0, g0, b0, q0, r3, g3, b3, q3)
        c10, m10 = pixel_acc(c10, m10, r1, g1, b1, q1, r2, g2, b2, q2)
        c11, m11 = pixel_acc(c11, m11, r1, g1, b1, q1, r3, g3, b3, q3)
    return c00, c01, c10, c11, m00, m01, m10, m11


@njit(fastmath=True, inline="always")
def _put(out, i, j, colour, shared, sums, mirror):
    """Write pair (i, j) (and (j, i)) from its colour sum and Σ min α; ``sums`` is
    (Σα_i, Σα_j). Alpha is 0…255 in the planes, so both are divided by 255."""
    c = colour / np.float32(255)
    a = (sums[0] + sums[1] - 2 * shared) / np.float32(255)
    out[0, i, j] = c
    out[1, i, j] = a
    if mirror and j < out.shape[1]:
        out[0, j, i] = c
        out[1, j, i] = a


@njit(fastmath=True)
def _tile(xb, xmap, yb, ymap, rows, cols, sx, sy, out, mirror):
    """All output pairs rows[0]:rows[1] × cols[0]:cols[1] in 2×2 blocks (an odd
    edge repeats its last sample; the repeat writes the same value). Output row i
    has the pixels of row xmap[i − rows[0]] of ``xb``, column j those of row
    ymap[j − cols[0]] of ``yb``; ``sx``, ``sy`` are their alpha sums."""
    for i0 in range(rows[0], rows[1], 2):
        i1 = min(i0 + 1, rows[1] - 1)
        for j0 in range(cols[0], cols[1], 2):
            j1 = min(j0 + 1, cols[1] - 1)
            c00, c01, c10, c11, m00, m01, m10, m11 = _quad(
                xb, xmap[i0 - rows[0]], xmap[i1 - rows[0]], yb, ymap[j0 - cols[0]], ymap[j1 - cols[0]])
            _put(out, i0, j0, c00, m00, (sx[i0], sy[j0]), mirror)
            _put(out, i0, j1, c01, m01, (sx[i0], sy[j1]), mirror)
            _put(out, i1, j0, c10, m10, (sx[i1], sy[j0]), mirror)
            _put(out, i1, j1, c11, m11, (sx[i1], sy[j1]), mirror)


@njit(fastmath=True)
def _pixel_index(spans):
    """(K,) int64 canvas indices of the columns [spans[0, r], spans[1, r]) of each
    row r of an S × S canvas (``spans`` is (2, S)), in order."""
    side = spans.shape[1]
    idx = np.empty(side * side, np.int64)
    k = 0
    for r in range(side):
        for col in range(spans[0, r], spans[1, r]):
            idx[k] = r * side + col
            k += 1
    return idx[:k]


@njit(fastmath=True)
def _gather(x, samples, idx):
    """(len(samples), 4, K rounded up to 8) float32: pixels ``idx`` of the given
    samples, packed, then zeros (alpha 0 adds nothing) to a whole number of vectors."""
    k = idx.shape[0]
    buf = np.empty((samples.shape[0], 4, -(-k // 8) * 8), np.float32)
    buf[:, :, k:] = 0
    for s in range(samples.shape[0]):
        for c in range(4):
            for q in range(k):
                buf[s, c, q] = x[samples[s], c, idx[q]]
    return buf


@njit(fastmath=True)
def _in_place(x, xi, y, yj, rows, cols, sx, sy, out, mirror):
    """:func:`_tile` over the whole canvas, sub-tile by sub-tile (cache-sized)."""
    for i in range(rows[0], rows[1], _SUB):
        for j in range(cols[0], cols[1], _SUB):
            r, c = (i, min(i + _SUB, rows[1])), (j, min(j + _SUB, cols[1]))
            _tile(x, xi[r[0]:r[1]], y, yj[c[0]:c[1]], r, c, sx, sy, out, mirror)


@njit(parallel=True, fastmath=True, cache=True)
def _pixel_tiles(x, xi, y, yj, sx, sy, spans_x, spans_y, starts, tile, out, mirror):
    for t in prange(starts.shape[0]):
        rows = (starts[t, 0], min(starts[t, 0] + tile, xi.shape[0]))
        cols = (starts[t, 1], min(starts[t, 1] + tile, yj.shape[0]))
        a, b = spans_x[rows[0] // tile], spans_y[cols[0] // tile]
        spans = np.empty_like(a)
        spans[0] = np.maximum(a[0], b[0])
        spans[1] = np.minimum(a[1], b[1])
        idx = _pixel_index(spans)
        if idx.shape[0] >= _GATHER_BELOW * x.shape[2]:
            _in_place(x, xi, y, yj, rows, cols, sx, sy, out, mirror)
        else:
            xs, ys = xi[rows[0]:rows[1]], yj[cols[0]:cols[1]]
            _tile(_gather(x, xs, idx), np.arange(xs.shape[0]), _gather(y, ys, idx),
                  np.arange(ys.shape[0]), rows, cols, sx, sy, out, mirror)


def tile_starts(rows: int, cols: int, *, upper: bool, tile: int = TILE) -> np.ndarray:
    """(T, 2) int64 first row and column of each tile of a rows × cols block, in
    row-major order; with ``upper`` only tiles that reach the upper triangle j ≥ i."""
    ti, tj = np.meshgrid(np.arange(0, rows, tile), np.arange(0, cols, tile), indexing="ij")
    keep = (tj + tile > ti) if upper else np.ones(ti.shape, bool)
    return np.stack([ti[keep], tj[keep]], axis=1).astype(np.int64)


class Planes(NamedTuple):
    """Planes of N samples with the per-sample data the pixel kernel uses."""

    data: np.ndarray    #: (N, 4, S·S) float32: RGB in [0, 1], alpha 0…255 (integers)
    sums: np.ndarray    #: (N,) float32 Σ alpha (0…255 units), exact
    spans: np.ndarray   #: (N, 2, S) int64 alpha spans, see :func:`alpha_spans`


def alpha_spans(alpha: np.ndarray) -> np.ndarray:
    """The columns of each canvas row where a sample has alpha > 0.

    Parameters
    ----------
    alpha : (N, S·S) ndarray
        Alpha plane of each sample.

    Returns
    -------
    (N, 2, S) int64 ndarray
        ``[n, 0, r]`` first and ``[n, 1, r]`` one past the last such column of row
        r (S and 0 for an empty row).
    """
    n, side = alpha.shape[0], math.isqrt(alpha.shape[1])
    support = (alpha > 0).reshape(n, side, side)
    found = support.any(axis=2)
    first = np.where(found, support.argmax(axis=2), side)
    last = np.where(found, side - support[..., ::-1].argmax(axis=2), 0)
    return np.stack([first, last], axis=1).astype(np.int64)


def tile_spans(spans: np.ndarray, tile: int) -> np.ndarray:
    """(⌈n / tile⌉, 2, S) int64: per tile of ``tile`` consecutive samples of
    ``spans`` (n, 2, S), the union span of each row (a cover of their alpha)."""
    n, _, side = spans.shape
    padded = np.empty((-(-n // tile) * tile, 2, side), np.int64)
    padded[:, 0], padded[:, 1] = side, 0
    padded[:n] = spans
    padded = padded.reshape(-1, tile, 2, side)
    return np.stack([padded[:, :, 0].min(axis=1), padded[:, :, 1].max(axis=1)], axis=1)


def prepare(planes: np.ndarray) -> Planes:
    """:class:`Planes` of an (N, 4, S·S) array of planes (``features.planes``)."""
    data = np.ascontiguousarray(planes, dtype=np.float32)
    sums = data[:, 3].sum(axis=1, dtype=np.float64).astype(np.float32)
    return Planes(data, sums, alpha_spans(data[:, 3]))


def pixel_terms(x, y, *, rows: np.ndarray | None = None, cols: np.ndarray | None = None,
                upper: bool = False, tile: int = TILE, out: np.ndarray | None = None) -> np.ndarray:
    """Colour and alpha terms of every pair (row sample) × (column sample).

    Parameters
    ----------
    x, y : Planes, or (N, 4, S·S) float32 ndarray
        Planes of the row and column samples: straight RGB in [0, 1], alpha in
        0…255 with integer values (``features.planes``); see :func:`prepare`.
    rows, cols : (R,) and (C,) int ndarray, optional
        Which samples of ``x`` and ``y`` (default all), ascending for speed: tiles
        of neighbouring samples share their alpha support.
    upper : bool
        Rows and columns are the same samples, or the rows a prefix of the columns:
        compute only pairs j ≥ i (each unordered pair once) and mirror them into j < i.
    tile : int
        Tile side in samples.
    out : (2, R, C) float32 C-contiguous ndarray, optional
        Where to write the result.

    Returns
    -------
    (2, R, C) float32 ndarray
        With α = alpha / 255: ``[0]`` Σ_p min(α_i, α_j)·‖rgb_i − rgb_j‖₂,
        ``[1]`` Σ_p |α_i − α_j|.
    """
    x, y = (p if isinstance(p, Planes) else prepare(p) for p in (x, y))
    xi = np.arange(x.sums.shape[0]) if rows is None else np.asarray(rows, np.int64)
    yj = np.arange(y.sums.shape[0]) if cols is None else np.asarray(cols, np.int64)
    if out is None:
        out = np.empty((2, xi.shape[0], yj.shape[0]), np.float32)
    starts = tile_starts(xi.shape[0], yj.shape[0], upper=upper, tile=tile)
    previous = numba.set_parallel_chunksize(_CHUNK)
    try:
        _pixel_tiles(x.data, xi, y.data, yj, x.sums[xi], y.sums[yj], tile_spans(x.spans[xi], tile),
                     tile_spans(y.spans[yj], tile), starts, tile, out, upper)
    finally:
        numba.set_parallel_chunksize(previous)
    return out


def pixel_terms_numpy(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Plain-numpy twin of :func:`pixel_terms` (the test oracle), in float64,
    straight from the definition (no support skipping, no alpha identity).

    Parameters
    ----------
    x : (R, 4, P) float ndarray
    y : (C, 4, P) float ndarray

    Returns
    -------
    (2, R, C) float64 ndarray
    """
    scale = np.array([1, 1, 1, 1 / 255])[:, None]
    x = np.asarray(x, np.float64) * scale
    y = np.asarray(y, np.float64) * scale
    out = np.empty((2, x.shape[0], y.shape[0]))
    for i, xi in enumerate(x):
        dist = np.sqrt(((xi[None, :3] - y[:, :3]) ** 2).sum(axis=1))     # (C, P)
        out[0, i] = (np.minimum(xi[3], y[:, 3]) * dist).sum(axis=1)
        out[1, i] = np.abs(xi[3] - y[:, 3]).sum(axis=1)
    return out
