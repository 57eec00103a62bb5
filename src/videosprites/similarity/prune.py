"""Candidate pruning for large libraries: which transitions are worth the six
exact features of §2 of Schödl & Essa (NIPS 2000).

Dense features cost 6·N² floats (9.6 GB at N = 20,000), yet each sample has only
a few hundred plausible partners. A cheap per-sample descriptor d_i — a small
premultiplied thumbnail of the aligned stack reduced by PCA, the velocity and
the blob area — stands in for the pair features. Transition i→j is judged by
the pairs (i, j−1) and (i+1, j) (T_ij = ½·D_i,j−1 + ½·D_i+1,j), so the search
compares transition descriptors t_i = [d_i, d_i+1] with u_j = [d_j−1, d_j]:
‖t_i − u_j‖² = ‖d_i − d_j−1‖² + ‖d_i+1 − d_j‖² mirrors the sum in T. The K
nearest u_j of each t_i are found exactly by blocked BLAS
(‖a‖² + ‖b‖² − 2a·b in row blocks, then ``argpartition``); only those
transitions get exact features (:mod:`videosprites.similarity.candidates`).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..errors import ParameterError
from .l2 import premultiplied

#: Side of the thumbnail (px) the descriptor is made from.
THUMB = 16
#: PCA components of the thumbnail kept in the descriptor.
COMPONENTS = 32
#: Samples the PCA is fitted on.
PCA_SAMPLE = 2000
#: Weights of the descriptor's parts (image, velocity, area), each part first
#: scaled to unit total variance: the velocity carries the speed and angle features.
WEIGHTS = (1.0, 1.0, 0.5)


@njit(parallel=True, cache=True)
def _thumbs(stack, f, out):
    t = out.shape[1]
    for n in prange(stack.shape[0]):
        for ty in range(t):
            for tx in range(t):
                acc = np.zeros(4)
                for y in range(ty * f, ty * f + f):
                    for x in range(tx * f, tx * f + f):
                        a = np.float64(stack[n, y, x, 3])
                        for c in range(3):
                            acc[c] += a * stack[n, y, x, c]
                        acc[3] += 255.0 * a
                for c in range(4):
                    out[n, ty, tx, c] = acc[c] / (65025.0 * f * f)


def thumbnails(stack: np.ndarray, *, side: int = THUMB) -> np.ndarray:
    """Premultiplied RGBA thumbnails by block means.

    Parameters
    ----------
    stack : (N, S, S, 4) uint8 ndarray
        Aligned straight-alpha analysis stack.
    side : int
        Thumbnail side t; the block is f = max(1, S // t) pixels and the canvas
        is cut to a multiple of f.

    Returns
    -------
    (N, t'·t'·4) float32 ndarray with t' = S // f: block means of
    :func:`l2.premultiplied`, values in [0, 1].
    """
    n, s = stack.shape[0], stack.shape[1]
    f = max(1, s // side)
    out = np.empty((n, s // f, s // f, 4), np.float32)
    _thumbs(np.ascontiguousarray(stack), f, out)
    return out.reshape(n, -1)


def thumbnails_numpy(stack: np.ndarray, *, side: int = THUMB) -> np.ndarray:
    """Plain-numpy twin of :func:`thumbnails` (test oracle)."""
    n, s = stack.shape[0], stack.shape[1]
    f = max(1, s // side)
    t = s // f
    px = premultiplied(stack[:, :t * f, :t * f]).reshape(n, t, f, t, f, 4)
    return px.mean(axis=(2, 4), dtype=np.float64).reshape(n, -1)


def _unit(x: np.ndarray) -> np.ndarray:
    """x − mean scaled so the total variance of its columns is 1 (0 stays 0)."""
    x = x - x.mean(axis=0)
    total = float(np.sqrt((x ** 2).sum(axis=1).mean()))
    return x / total if total > 0 else x


def _principal_axes(x: np.ndarray, k: int, seed: int):
    """The k' = min(k, M, D) leading principal axes of rows ``x`` (M, D):
    scikit-learn's randomized PCA (Halko, Martinsson & Tropp 2011) with 3 power
    iterations, seeded; a fitted ``sklearn.decomposition.PCA``. Without
    normalisation between the iterations (stable below 5 of them, says
    scikit-learn): 2.3× faster than its default LU here, same captured variance."""
    from sklearn.decomposition import PCA  # lazy: sklearn takes seconds to import

    k = min(k, *x.shape)
    return PCA(k, svd_solver="randomized", iterated_power=3, power_iteration_normalizer="none",
               random_state=seed).fit(x)


def descriptors(thumbs: np.ndarray, velocity: np.ndarray, area: np.ndarray, *,
                components: int = COMPONENTS, seed: int = 0) -> np.ndarray:
    """Per-sample descriptors: thumbnail PCA, velocity and area, weighted by :data:`WEIGHTS`.

    Parameters
    ----------
    thumbs : (N, D) float ndarray
        :func:`thumbnails`.
    velocity : (N, 2) float ndarray
        px/frame (x, y), y down.
    area : (N,) float ndarray
        Source px.
    components : int
        PCA components kept (fitted on at most :data:`PCA_SAMPLE` samples drawn
        with ``np.random.default_rng(seed)``; scikit-learn's randomized PCA).

    Returns
    -------
    (N, components' + 3) float32 ndarray
    """
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(thumbs.shape[0], min(thumbs.shape[0], PCA_SAMPLE), replace=False))
    pca = _principal_axes(np.asarray(thumbs[pick], np.float64), components, seed)
    image = (thumbs - pca.mean_.astype(np.float32)) @ pca.components_.T.astype(np.float32)
    parts = (image, np.asarray(velocity, np.float64), np.asarray(area, np.float64)[:, None])
    return np.hstack([w * _unit(p) for w, p in zip(WEIGHTS, parts)]).astype(np.float32)


def transition_descriptors(desc: np.ndarray, has_next: np.ndarray):
    """Rows and columns of the transition search.

    Returns
    -------
    rows : (R,) int64 ndarray
        Samples i with a natural successor (transitions leave only from them).
    t : (R, 2F) float32 ndarray
        [d_i, d_i+1].
    cols : (C,) int64 ndarray
        Samples j with a natural predecessor.
    u : (C, 2F) float32 ndarray
        [d_j−1, d_j].
    """
    rows = np.flatnonzero(has_next[:-1])
    cols = rows + 1
    return rows, np.hstack([desc[rows], desc[rows + 1]]), cols, np.hstack([desc[cols - 1], desc[cols]])


def nearest(a: np.ndarray, b: np.ndarray, k: int, *, exclude: np.ndarray | None = None,
            block: int = 1024) -> np.ndarray:
    """Exact k nearest rows of ``b`` for each row of ``a`` (squared Euclidean), by
    blocked BLAS: ‖a‖² + ‖b‖² − 2a·b for ``block`` rows at a time, then ``argpartition``.

    Parameters
    ----------
    a : (R, F) float32 ndarray
    b : (C, F) float32 ndarray
    k : int
        Neighbours per row (at most C, or C − 1 with ``exclude``).
    exclude : (R,) int ndarray, optional
        Per row one column of ``b`` that may not be chosen (−1: none).
    block : int
        Rows of ``a`` per BLAS call; memory is block·C floats.

    Returns
    -------
    (R, k) int64 ndarray
        Column indices into ``b``, ascending within each row (not by distance).
    """
    k = min(k, b.shape[0] - (exclude is not None))
    if k < 1:
        return np.zeros((a.shape[0], 0), np.int64)
    nb = np.einsum("ij,ij->i", b, b)
    out = np.empty((a.shape[0], k), np.int64)
    for lo in range(0, a.shape[0], block):
        ab = a[lo:lo + block]
        d = np.einsum("ij,ij->i", ab, ab)[:, None] + nb[None, :] - 2 * (ab @ b.T)
        if exclude is not None:
            ex = exclude[lo:lo + block]
            d[np.flatnonzero(ex >= 0), ex[ex >= 0]] = np.inf
        out[lo:lo + block] = np.sort(np.argpartition(d, k - 1, axis=1)[:, :k], axis=1)
    return out


def nearest_numpy(a: np.ndarray, b: np.ndarray, k: int, *, exclude=None) -> np.ndarray:
    """Plain-numpy twin of :func:`nearest` (test oracle): full distance matrix in
    float64 and a stable argsort."""
    d = ((np.asarray(a, np.float64)[:, None] - np.asarray(b, np.float64)[None]) ** 2).sum(axis=2)
    if exclude is not None:
        ok = exclude >= 0
        d[np.flatnonzero(ok), exclude[ok]] = np.inf
    k = min(k, b.shape[0] - (exclude is not None))
    return np.sort(np.argsort(d, axis=1, kind="stable")[:, :k], axis=1)


def candidate_transitions(desc: np.ndarray, has_next: np.ndarray, k: int, *,
                          block: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """The K most promising transitions i→j of each sample i with a successor.

    Parameters
    ----------
    desc : (N, F) float32 ndarray
        :func:`descriptors`.
    has_next : (N,) bool ndarray
        ``SpriteLibrary.has_next()``.
    k : int
        Candidates per sample (≥ 1), besides the natural successor i+1 (which is
        never a candidate: it is always kept with T = 0).

    Returns
    -------
    indptr : (N + 1,) int64 ndarray
    indices : (E,) int32 ndarray
        CSR: row i's candidates j, ascending; every j has a natural predecessor.
    """
    if int(k) != k or k < 1:
        raise ParameterError(f"candidates must be a whole number ≥ 1, got {k!r}; try 300")
    n = has_next.shape[0]
    rows, t, cols, u = transition_descriptors(desc, np.asarray(has_next, bool))
    # cols[m] = i + 1 exactly for row i = rows[m] (both come from the same list)
    nn = nearest(t, u, int(k), exclude=np.arange(rows.shape[0]), block=block)
    counts = np.zeros(n, np.int64)
    counts[rows] = nn.shape[1]
    indptr = np.concatenate([[0], np.cumsum(counts)])
    return indptr, cols[nn].reshape(-1).astype(np.int32)


# ---------------------------------------------------------------- exact L2 of given pairs

@njit(parallel=True, fastmath=False, cache=True)
def _pair_l2(px, i, j, out):
    for k in prange(i.shape[0]):
        a, b = px[i[k]], px[j[k]]
        s = 0.0
        for p in range(a.shape[0]):
            aa, ab = np.int64(a[p, 3]), np.int64(b[p, 3])
            if aa == 0 and ab == 0:
                continue
            for c in range(3):
                d = np.int64(a[p, c]) * aa - np.int64(b[p, c]) * ab
                s += d * d
            d = (aa - ab) * 255
            s += d * d
        out[k] = np.sqrt(s) / 65025.0


def pair_l2(stack: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """The L2 baseline (``l2.l2_distance``, m = 0) of the given pairs only.

    Parameters
    ----------
    stack : (N, S, S, 4) uint8 ndarray
    i, j : (M,) int ndarray
        Sample indices.

    Returns
    -------
    (M,) float32 ndarray
        ‖premultiplied(stack[i]) − premultiplied(stack[j])‖₂, from exact integer
        products (255²·α·c) summed in float64.
    """
    out = np.empty(np.shape(i)[0], np.float64)
    _pair_l2(stack.reshape(stack.shape[0], -1, 4), np.asarray(i, np.int64), np.asarray(j, np.int64), out)
    return out.astype(np.float32)


def pair_l2_numpy(stack: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Plain-numpy twin of :func:`pair_l2` (test oracle), in float64."""
    x = premultiplied(stack).astype(np.float64)
    return np.sqrt(((x[i] - x[j]) ** 2).sum(axis=1))
