"""Numba kernels of the pair features (Schödl & Essa 2000, §2; definitions in
:mod:`videosprites.similarity.features`), each with a plain-numpy twin that is the test
oracle: the pixel terms ("sum of colour L2 differences weighted by the minimum
of the two pixel alphas", "sum of absolute alpha differences"), the per-sample
terms (speed, angle, mean colour, area differences), the mean colour, and the
six features of listed pairs.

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

Listed pairs (candidate transitions, labelled pairs; issue 6) go through the
per-pair kernel :func:`pair_terms` instead: one fused loop computes all six
features of a pair, its pixel loop only over the overlap of the two samples'
per-row alpha spans. Its inputs come from :func:`prepare_stack`, one fused pass
over the uint8 stack (planes, alpha sums and spans, mean colours).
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
def _acc(colour, shared, ra, ga, ba, aa, rb, gb, bb, ab):
    """Add one pixel pair's min(α_a, α_b)·‖rgb_a − rgb_b‖₂ to ``colour`` and its
    min(α_a, α_b) to ``shared``."""
    dr = ra - rb
    dg = ga - gb
    db = ba - bb
    m = min(aa, ab)
    return colour + m * np.sqrt(dr * dr + dg * dg + db * db), shared + m


@njit(fastmath=True, inline="always")
def _quad(x, i0, i1, y, j0, j1):
    """Sums over all pixels of :func:`_acc`'s terms for the four pairs (i0|i1) × (j0|j1)
    in one pass: (colour of i0j0, i0j1, i1j0, i1j1, min-alpha of the same), float32."""
    c00 = c01 = c10 = c11 = m00 = m01 = m10 = m11 = np.float32(0.0)
    for p in range(x.shape[2]):
        r0, g0, b0, q0 = x[i0, 0, p], x[i0, 1, p], x[i0, 2, p], x[i0, 3, p]
        r1, g1, b1, q1 = x[i1, 0, p], x[i1, 1, p], x[i1, 2, p], x[i1, 3, p]
        r2, g2, b2, q2 = y[j0, 0, p], y[j0, 1, p], y[j0, 2, p], y[j0, 3, p]
        r3, g3, b3, q3 = y[j1, 0, p], y[j1, 1, p], y[j1, 2, p], y[j1, 3, p]
        c00, m00 = _acc(c00, m00, r0, g0, b0, q0, r2, g2, b2, q2)
        c01, m01 = _acc(c01, m01, r0, g0, b0, q0, r3, g3, b3, q3)
        c10, m10 = _acc(c10, m10, r1, g1, b1, q1, r2, g2, b2, q2)
        c11, m11 = _acc(c11, m11, r1, g1, b1, q1, r3, g3, b3, q3)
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


@njit(parallel=True, cache=True)
def _prepare_stack(px, side, data, sums, spans, mean):
    """One pass over an (N, S·S, 4) uint8 stack: planes, alpha sums, alpha spans
    and mean colour (see :func:`prepare_stack`); no fastmath, so the planes equal
    numpy's float32 products bit for bit."""
    scale_rgb = np.float32(1 / 255)
    for n in prange(px.shape[0]):
        w = r = g = b = 0
        for row in range(side):
            spans[n, 0, row], spans[n, 1, row] = side, 0
            for col in range(side):
                p = row * side + col
                a = np.int64(px[n, p, 3])
                for c in range(3):
                    data[n, c, p] = np.float32(px[n, p, c]) * scale_rgb
                data[n, 3, p] = np.float32(a)
                if a > 0:
                    spans[n, 0, row] = min(spans[n, 0, row], col)
                    spans[n, 1, row] = col + 1
                w += a
                r += a * px[n, p, 0]
                g += a * px[n, p, 1]
                b += a * px[n, p, 2]
        sums[n] = np.float32(w)
        scale = 1.0 / (255.0 * max(w, 1))
        mean[n, 0], mean[n, 1], mean[n, 2] = r * scale, g * scale, b * scale


def prepare_stack(stack: np.ndarray) -> tuple[Planes, np.ndarray]:
    """:class:`Planes` and mean colours of an (N, S, S, 4) uint8 straight-alpha
    analysis stack in one parallel pass.

    Returns
    -------
    planes : Planes
        Equal to ``prepare(features.planes(stack))``.
    mean_rgb : (N, 3) float64 ndarray
        Alpha-weighted mean colour c̄ = Σ_p α·rgb / Σ_p α in [0, 1] from exact
        integer sums (:func:`mean_colour_numpy`); 0 for a sample whose alpha is 0
        everywhere.
    """
    n, side = stack.shape[0], stack.shape[1]
    data = np.empty((n, 4, side * side), np.float32)
    sums, spans, mean = np.empty(n, np.float32), np.empty((n, 2, side), np.int64), np.empty((n, 3))
    _prepare_stack(np.ascontiguousarray(stack).reshape(n, -1, 4), side, data, sums, spans, mean)
    return Planes(data, sums, spans), mean


def mean_colour_numpy(stack: np.ndarray) -> np.ndarray:
    """Plain-numpy twin of :func:`prepare_stack`'s mean colours; (N, S, S, 4) uint8 →
    (N, 3) float64."""
    px = stack.reshape(stack.shape[0], -1, 4).astype(np.float64)
    weight = px[..., 3].sum(axis=1)
    return np.einsum("npc,np->nc", px[..., :3], px[..., 3]) / np.maximum(weight, 1)[:, None] / 255


@njit(inline="always")
def _angle(ax, ay, bx, by, slow_a, slow_b, neutral):
    if slow_a and slow_b:
        return 0.0
    if slow_a or slow_b:
        return neutral
    return np.arctan2(abs(ax * by - ay * bx), ax * bx + ay * by)


@njit(parallel=True, cache=True)
def _sample_terms(va, vb, sa, sb, ma, mb, aa, ab, min_speed, neutral, speed, angle, colour, area):
    for i in prange(va.shape[0]):
        for j in range(vb.shape[0]):
            speed[i, j] = abs(sa[i] - sb[j])
            angle[i, j] = _angle(va[i, 0], va[i, 1], vb[j, 0], vb[j, 1], sa[i] < min_speed,
                                 sb[j] < min_speed, neutral)
            dr, dg, db = ma[i, 0] - mb[j, 0], ma[i, 1] - mb[j, 1], ma[i, 2] - mb[j, 2]
            colour[i, j] = np.sqrt(dr * dr + dg * dg + db * db)
            area[i, j] = abs(aa[i] - ab[j])


def sample_terms(rows: tuple, cols: tuple, *, min_speed: float, neutral: float, out: np.ndarray) -> None:
    """Features 0, 1, 4 and 5 (speed, angle, mean-colour and area differences) of
    every pair, written into ``out[0]``, ``out[1]``, ``out[4]``, ``out[5]``.

    Parameters
    ----------
    rows, cols : tuple of ((n, 2), (n, 3), (n,)) float64 ndarrays
        Velocity (px/frame), mean colour and area of the row and column samples.
    min_speed, neutral : float
        Speed below which a velocity has no direction, and the angle of a pair
        with exactly one such velocity (two give 0).
    out : (6, R, C) float32 ndarray
    """
    (va, ma, aa), (vb, mb, ab) = rows, cols
    _sample_terms(va, vb, np.hypot(*va.T), np.hypot(*vb.T), ma, mb, aa, ab, float(min_speed),
                  float(neutral), out[0], out[1], out[4], out[5])


def sample_terms_numpy(rows: tuple, cols: tuple, *, min_speed: float, neutral: float) -> np.ndarray:
    """Plain-numpy twin of :func:`sample_terms`; returns (4, R, C) float64
    (speed, angle, mean-colour, area differences)."""
    (va, ma, aa), (vb, mb, ab) = rows, cols
    sa, sb = np.hypot(*va.T)[:, None], np.hypot(*vb.T)[None, :]
    cross = va[:, None, 0] * vb[None, :, 1] - va[:, None, 1] * vb[None, :, 0]
    angle = np.arctan2(np.abs(cross), va @ vb.T)
    slow_a, slow_b = sa < min_speed, sb < min_speed
    angle = np.where(slow_a | slow_b, np.where(slow_a & slow_b, 0.0, neutral), angle)
    colour = np.sqrt(((ma[:, None, :] - mb[None, :, :]) ** 2).sum(axis=2))
    return np.stack([np.abs(sa - sb), angle, colour, np.abs(aa[:, None] - ab[None, :])])


@njit(parallel=True, fastmath=True, cache=True)
def _pair_terms(x, spans, sums, velocity, speed, mean, area, a, b, min_speed, neutral, out):
    side = spans.shape[2]
    for k in prange(a.shape[0]):
        i, j = a[k], b[k]
        colour = shared = np.float32(0.0)
        for r in range(side):   # min(α_i, α_j) > 0 only where both rows' spans overlap
            lo = r * side + max(spans[i, 0, r], spans[j, 0, r])
            for p in range(lo, r * side + min(spans[i, 1, r], spans[j, 1, r])):
                colour, shared = _acc(colour, shared, x[i, 0, p], x[i, 1, p], x[i, 2, p], x[i, 3, p],
                                      x[j, 0, p], x[j, 1, p], x[j, 2, p], x[j, 3, p])
        out[0, k] = abs(speed[i] - speed[j])
        out[1, k] = _angle(velocity[i, 0], velocity[i, 1], velocity[j, 0], velocity[j, 1],
                           speed[i] < min_speed, speed[j] < min_speed, neutral)
        out[2, k] = colour / np.float32(255)
        out[3, k] = (sums[i] + sums[j] - 2 * shared) / np.float32(255)
        dr, dg, db = mean[i, 0] - mean[j, 0], mean[i, 1] - mean[j, 1], mean[i, 2] - mean[j, 2]
        out[4, k] = np.sqrt(dr * dr + dg * dg + db * db)
        out[5, k] = abs(area[i] - area[j])


def pair_terms(x: Planes, samples: tuple, a: np.ndarray, b: np.ndarray, *, min_speed: float,
               neutral: float) -> np.ndarray:
    """All six features of the listed pairs (a_k, b_k) only, one pair per loop
    iteration (no tiles): the per-pair kernel for candidate and labelled pairs
    (issue 6), each pair's pixel loop limited to the overlap of the two samples'
    per-row alpha spans.

    Parameters
    ----------
    x : Planes
        Of all N samples (:func:`prepare_stack`).
    samples : tuple of ((N, 2), (N, 3), (N,)) float64 ndarrays
        Velocity (px/frame), mean colour and area of all samples.
    a, b : (M,) int ndarray
        Sample indices of each pair; faster when equal ``a`` are next to each other.
    min_speed, neutral : float
        As in :func:`sample_terms`.

    Returns
    -------
    (6, M) float32 ndarray
        Features in the order of ``features.FEATURE_NAMES``.
    """
    velocity, mean, area = (np.ascontiguousarray(s, np.float64) for s in samples)
    out = np.empty((6, np.shape(a)[0]), np.float32)
    _pair_terms(x.data, x.spans, x.sums, velocity, np.hypot(*velocity.T), mean, area,
                np.ascontiguousarray(a, np.int64), np.ascontiguousarray(b, np.int64), float(min_speed),
                float(neutral), out)
    return out


def pair_terms_numpy(x: np.ndarray, samples: tuple, a: np.ndarray, b: np.ndarray, *,
                     min_speed: float, neutral: float) -> np.ndarray:
    """Plain-numpy twin of :func:`pair_terms` (test oracle): each pair through
    :func:`pixel_terms_numpy` and :func:`sample_terms_numpy`; ``x`` is (N, 4, P)
    planes. Returns (6, M) float64."""
    out = np.empty((6, len(a)))
    for k, (i, j) in enumerate(zip(a, b)):
        pick = [tuple(s[[q]] for s in samples) for q in (i, j)]
        out[[0, 1, 4, 5], k] = sample_terms_numpy(*pick, min_speed=min_speed, neutral=neutral)[:, 0, 0]
        out[[2, 3], k] = pixel_terms_numpy(x[[i]], x[[j]])[:, 0, 0]
    return out
