"""Numba kernels of the pair features (Schödl & Essa 2000, §2; definitions in
:mod:`videosprites.features`), each with a plain-numpy twin that is the test
oracle: the pixel terms ("sum of colour L2 differences weighted by the minimum
of the two pixel alphas", "sum of absolute alpha differences"), the per-sample
terms (speed, angle, mean colour, area differences) and the mean colour.

Both terms are computed on *planes*: an (N, 4, P) float32 array holding, for
each sample, its straight red, green, blue and alpha channels in [0, 1] over the
P = S·S pixels of the aligned analysis canvas (one contiguous row of P values per
channel, so the pixel loop is unit-stride and vectorises). For samples a and b:

    colour[a, b] = Σ_p min(α_a[p], α_b[p]) · ‖rgb_a[p] − rgb_b[p]‖₂
    alpha[a, b]  = Σ_p |α_a[p] − α_b[p]|

Both are symmetric, so the dense kernel computes every unordered pair once, in
2×2 register blocks (four pairs share the loads of four samples) inside square
tiles; the tiles of the upper triangle form one flat list that the threads take
in small chunks, which keeps them balanced on a shared machine.
"""
from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

#: Side of the square (i, j) tiles of the dense kernel, in samples: 8 + 8
#: samples × 4 channels × 4096 px float32 = 1 MiB, half the per-core L2 cache.
TILE = 8
#: Tiles a thread takes at a time from the flat tile list.
_CHUNK = 4


@njit(fastmath=True, inline="always")
def _terms(ra, ga, ba, aa, rb, gb, bb, ab):
    """Colour and alpha term of one pixel pair (min-alpha-weighted RGB L2, |Δα|)."""
    dr = ra - rb
    dg = ga - gb
    db = ba - bb
    return min(aa, ab) * np.sqrt(dr * dr + dg * dg + db * db), abs(aa - ab)


@njit(fastmath=True, inline="always")
def _quad(x, i0, i1, y, j0, j1):
    """Pixel terms of the four pairs (i0|i1) × (j0|j1) in one pass over the pixels.

    Returns (colour of i0j0, i0j1, i1j0, i1j1, alpha of i0j0, i0j1, i1j0, i1j1), float32.
    """
    c00 = c01 = c10 = c11 = a00 = a01 = a10 = a11 = np.float32(0.0)
    for p in range(x.shape[2]):
        r0, g0, b0, q0 = x[i0, 0, p], x[i0, 1, p], x[i0, 2, p], x[i0, 3, p]
        r1, g1, b1, q1 = x[i1, 0, p], x[i1, 1, p], x[i1, 2, p], x[i1, 3, p]
        r2, g2, b2, q2 = y[j0, 0, p], y[j0, 1, p], y[j0, 2, p], y[j0, 3, p]
        r3, g3, b3, q3 = y[j1, 0, p], y[j1, 1, p], y[j1, 2, p], y[j1, 3, p]
        c, a = _terms(r0, g0, b0, q0, r2, g2, b2, q2)
        c00 += c
        a00 += a
        c, a = _terms(r0, g0, b0, q0, r3, g3, b3, q3)
        c01 += c
        a01 += a
        c, a = _terms(r1, g1, b1, q1, r2, g2, b2, q2)
        c10 += c
        a10 += a
        c, a = _terms(r1, g1, b1, q1, r3, g3, b3, q3)
        c11 += c
        a11 += a
    return c00, c01, c10, c11, a00, a01, a10, a11


@njit(fastmath=True, inline="always")
def _put(out, i, j, colour, alpha, mirror):
    out[0, i, j] = colour
    out[1, i, j] = alpha
    if mirror and j < out.shape[1]:
        out[0, j, i] = colour
        out[1, j, i] = alpha


@njit(fastmath=True)
def _tile(x, y, i_lo, j_lo, tile, out, mirror):
    """All pairs of rows i_lo:i_lo+tile × columns j_lo:j_lo+tile, in 2×2 blocks
    (an odd edge repeats its last sample; the repeat writes the same value)."""
    i_hi = min(i_lo + tile, x.shape[0])
    j_hi = min(j_lo + tile, y.shape[0])
    for i0 in range(i_lo, i_hi, 2):
        i1 = min(i0 + 1, i_hi - 1)
        for j0 in range(j_lo, j_hi, 2):
            j1 = min(j0 + 1, j_hi - 1)
            c00, c01, c10, c11, a00, a01, a10, a11 = _quad(x, i0, i1, y, j0, j1)
            _put(out, i0, j0, c00, a00, mirror)
            _put(out, i0, j1, c01, a01, mirror)
            _put(out, i1, j0, c10, a10, mirror)
            _put(out, i1, j1, c11, a11, mirror)


@njit(parallel=True, fastmath=True, cache=True)
def _pixel_tiles(x, y, starts, tile, out, mirror):
    for t in prange(starts.shape[0]):
        _tile(x, y, starts[t, 0], starts[t, 1], tile, out, mirror)


def tile_starts(rows: int, cols: int, *, upper: bool, tile: int = TILE) -> np.ndarray:
    """(T, 2) int64 first row and column of each tile of a rows × cols block, in
    row-major order; with ``upper`` only tiles that reach the upper triangle j ≥ i."""
    ti, tj = np.meshgrid(np.arange(0, rows, tile), np.arange(0, cols, tile), indexing="ij")
    keep = (tj + tile > ti) if upper else np.ones(ti.shape, bool)
    return np.stack([ti[keep], tj[keep]], axis=1).astype(np.int64)


def pixel_terms(x: np.ndarray, y: np.ndarray, *, upper: bool = False, tile: int = TILE,
                out: np.ndarray | None = None) -> np.ndarray:
    """Colour and alpha terms of every pair (rows of ``x``) × (rows of ``y``).

    Parameters
    ----------
    x : (R, 4, P) float32 ndarray
        Planes (straight RGB and alpha in [0, 1]) of the row samples, C-contiguous.
    y : (C, 4, P) float32 ndarray
        Planes of the column samples.
    upper : bool
        ``x`` and ``y`` start at the same sample (``x`` is a prefix of ``y``): compute
        only pairs j ≥ i (each unordered pair once) and mirror them into j < i.
    tile : int
        Tile side in samples.
    out : (2, R, C) float32 C-contiguous ndarray, optional
        Where to write the result.

    Returns
    -------
    (2, R, C) float32 ndarray
        ``[0]`` Σ_p min(α_i, α_j)·‖rgb_i − rgb_j‖₂, ``[1]`` Σ_p |α_i − α_j|.
    """
    x = np.ascontiguousarray(x, dtype=np.float32)
    y = np.ascontiguousarray(y, dtype=np.float32)
    if out is None:
        out = np.empty((2, x.shape[0], y.shape[0]), np.float32)
    starts = tile_starts(x.shape[0], y.shape[0], upper=upper, tile=tile)
    previous = numba.set_parallel_chunksize(_CHUNK)
    try:
        _pixel_tiles(x, y, starts, tile, out, upper)
    finally:
        numba.set_parallel_chunksize(previous)
    return out


def pixel_terms_numpy(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Plain-numpy twin of :func:`pixel_terms` (the test oracle), in float64.

    Parameters
    ----------
    x : (R, 4, P) float ndarray
    y : (C, 4, P) float ndarray

    Returns
    -------
    (2, R, C) float64 ndarray
    """
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    out = np.empty((2, x.shape[0], y.shape[0]))
    for i, xi in enumerate(x):
        dist = np.sqrt(((xi[None, :3] - y[:, :3]) ** 2).sum(axis=1))     # (C, P)
        out[0, i] = (np.minimum(xi[3], y[:, 3]) * dist).sum(axis=1)
        out[1, i] = np.abs(xi[3] - y[:, 3]).sum(axis=1)
    return out


@njit(parallel=True, cache=True)
def _mean_colour(px, out):
    for n in prange(px.shape[0]):
        w = r = g = b = 0
        for p in range(px.shape[1]):
            a = np.int64(px[n, p, 3])
            w += a
            r += a * px[n, p, 0]
            g += a * px[n, p, 1]
            b += a * px[n, p, 2]
        scale = 1.0 / (255.0 * max(w, 1))
        out[n, 0], out[n, 1], out[n, 2] = r * scale, g * scale, b * scale


def mean_colour(stack: np.ndarray) -> np.ndarray:
    """Alpha-weighted mean colour c̄ = Σ_p α·rgb / Σ_p α of each sample.

    Parameters
    ----------
    stack : (N, S, S, 4) uint8 ndarray
        Straight-alpha RGBA.

    Returns
    -------
    (N, 3) float64 ndarray
        Mean RGB in [0, 1] from exact integer sums; 0 where alpha is 0 everywhere.
    """
    out = np.empty((stack.shape[0], 3))
    _mean_colour(np.ascontiguousarray(stack).reshape(stack.shape[0], -1, 4), out)
    return out


def mean_colour_numpy(stack: np.ndarray) -> np.ndarray:
    """Plain-numpy twin of :func:`mean_colour`; (N, S, S, 4) uint8 → (N, 3) float64."""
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
