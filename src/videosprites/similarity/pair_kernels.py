"""Numba kernels of the per-sample pair features and of listed pairs (Schödl & Essa
2000, §2; definitions in :mod:`videosprites.similarity.features`), each with a
plain-numpy twin that is the test oracle: the per-sample terms (speed, angle,
mean colour, area differences) of every pair of two blocks, the mean colour, and
the six features of listed pairs.

Listed pairs (candidate transitions, labelled pairs; issue 6) go through the
per-pair kernel :func:`pair_terms`: one fused loop computes all six features of
a pair, its pixel loop (:func:`.kernels.pixel_acc`) only over the overlap of the
two samples' per-row alpha spans. Its inputs come from :func:`prepare_stack`, one
fused pass over the uint8 stack (planes, alpha sums and spans, mean colours).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from .align import ALIGN_SPEED
from .kernels import Planes, pixel_acc, pixel_terms_numpy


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


#: Speed (source px/frame) from which a velocity's direction counts in full in
#: feature 1; below it a measured angle is scaled by slower speed / this (:func:`angle_weight`).
#: That of the image alignment: slower directions are mostly noise (``align``).
ANGLE_FULL_SPEED = ALIGN_SPEED
#: ``features.h5``/``candidates.h5`` parameter naming how feature 1 is weighted.
ANGLE = f"measured angle x min(1, slower speed / {ANGLE_FULL_SPEED} px/frame)"


@njit(inline="always")
def _angle(ax, ay, bx, by, sa, sb, min_speed, neutral, full):
    """Feature 1 of one pair: 0 or ``neutral`` below ``min_speed``, else the angle
    between the velocities times :func:`angle_weight` (``full``: its speed)."""
    if sa < min_speed and sb < min_speed:
        return 0.0
    if sa < min_speed or sb < min_speed:
        return neutral
    return np.arctan2(abs(ax * by - ay * bx), ax * bx + ay * by) * min(1.0, min(sa, sb) / full)


def angle_weight(sa: np.ndarray, sb: np.ndarray) -> np.ndarray:
    """Weight w = min(1, min(‖v_a‖, ‖v_b‖) / :data:`ANGLE_FULL_SPEED`) of feature 1
    for broadcastable speed arrays (px/frame): the angle between two velocities
    is only as trustworthy as the slower one's direction. On the legged creature
    (a quarter of its samples at rest) the slow samples' noisy directions made
    the angle the classifier's main term and cost true-pose AUC (0.931 → 0.937
    with w, estimator route; true labels 0.949 → 0.977; fish unchanged, 0.969;
    how-it-works "The six features")."""
    return np.minimum(1.0, np.minimum(sa, sb) / ANGLE_FULL_SPEED)


@njit(parallel=True, cache=True)
def _sample_terms(va, vb, sa, sb, ma, mb, aa, ab, min_speed, neutral, full, speed, angle, colour, area):
    for i in prange(va.shape[0]):
        for j in range(vb.shape[0]):
            speed[i, j] = abs(sa[i] - sb[j])
            angle[i, j] = _angle(va[i, 0], va[i, 1], vb[j, 0], vb[j, 1], sa[i], sb[j], min_speed, neutral, full)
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
        with exactly one such velocity (two give 0); an angle measured between
        two faster velocities is scaled by :func:`angle_weight`.
    out : (6, R, C) float32 ndarray
    """
    (va, ma, aa), (vb, mb, ab) = rows, cols
    _sample_terms(va, vb, np.hypot(*va.T), np.hypot(*vb.T), ma, mb, aa, ab, float(min_speed),
                  float(neutral), float(ANGLE_FULL_SPEED), out[0], out[1], out[4], out[5])


def sample_terms_numpy(rows: tuple, cols: tuple, *, min_speed: float, neutral: float) -> np.ndarray:
    """Plain-numpy twin of :func:`sample_terms`; returns (4, R, C) float64
    (speed, angle, mean-colour, area differences)."""
    (va, ma, aa), (vb, mb, ab) = rows, cols
    sa, sb = np.hypot(*va.T)[:, None], np.hypot(*vb.T)[None, :]
    cross = va[:, None, 0] * vb[None, :, 1] - va[:, None, 1] * vb[None, :, 0]
    angle = np.arctan2(np.abs(cross), va @ vb.T)
    slow_a, slow_b = sa < min_speed, sb < min_speed
    angle = np.where(slow_a | slow_b, np.where(slow_a & slow_b, 0.0, neutral), angle * angle_weight(sa, sb))
    colour = np.sqrt(((ma[:, None, :] - mb[None, :, :]) ** 2).sum(axis=2))
    return np.stack([np.abs(sa - sb), angle, colour, np.abs(aa[:, None] - ab[None, :])])


@njit(parallel=True, fastmath=True, cache=True)
def _pair_terms(x, spans, sums, velocity, speed, mean, area, a, b, min_speed, neutral, full, out):
    side = spans.shape[2]
    for k in prange(a.shape[0]):
        i, j = a[k], b[k]
        colour = shared = np.float32(0.0)
        for r in range(side):   # min(α_i, α_j) > 0 only where both rows' spans overlap
            lo = r * side + max(spans[i, 0, r], spans[j, 0, r])
            for p in range(lo, r * side + min(spans[i, 1, r], spans[j, 1, r])):
                colour, shared = pixel_acc(colour, shared, x[i, 0, p], x[i, 1, p], x[i, 2, p], x[i, 3, p],
                                      x[j, 0, p], x[j, 1, p], x[j, 2, p], x[j, 3, p])
        out[0, k] = abs(speed[i] - speed[j])
        out[1, k] = _angle(velocity[i, 0], velocity[i, 1], velocity[j, 0], velocity[j, 1],
                           speed[i], speed[j], min_speed, neutral, full)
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
                float(neutral), float(ANGLE_FULL_SPEED), out)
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
