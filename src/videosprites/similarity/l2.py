"""The L2 baseline of Video Textures (Schödl et al., SIGGRAPH 2000, §3.1–3.2):
the distance of the aligned premultiplied RGBA, with its dynamics filter over
runs of consecutive frames; ``features.h5`` stores it beside the six features."""
from __future__ import annotations

import numpy as np
from scipy.special import comb

from ..errors import ParameterError


def premultiplied(stack: np.ndarray) -> np.ndarray:
    """The vectors of the L2 baseline: an (N, S, S, 4) uint8 straight-alpha stack
    as (N, 4·S·S) float32 premultiplied (α·r, α·g, α·b, α) per pixel in [0, 1], so
    fully transparent pixels are 0 whatever their stored colour."""
    px = stack.reshape(stack.shape[0], -1, 4).astype(np.float32) * np.float32(1 / 255)
    px[..., :3] *= px[..., 3:]
    return px.reshape(stack.shape[0], -1)


def l2_vectors(stack: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, D) float32 :func:`premultiplied` vectors less their mean (which leaves
    distances unchanged and shrinks rounding), and their (N,) float64 ‖x‖²; the
    D ≤ 4·S·S dimensions are those not 0 in every sample (the others add nothing)."""
    x = premultiplied(stack)
    x = x[:, x.any(axis=0)]
    x -= x.mean(axis=0)
    return x, np.einsum("ij,ij->i", x, x, dtype=np.float64)


def _sq_dist(vectors: tuple[np.ndarray, np.ndarray], rows: slice, cols: slice) -> np.ndarray:
    """(R, C) float64 ‖a − b‖² by BLAS, ‖a‖² + ‖b‖² − 2a·b, clipped at 0."""
    x, norms = vectors
    return np.maximum(norms[rows, None] + norms[None, cols] - 2.0 * (x[rows] @ x[cols].T), 0.0)


def chain_extent(has_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How far each sample's chain of natural successors reaches.

    Parameters
    ----------
    has_next : (N,) bool ndarray
        ``SpriteLibrary.has_next()``: i+1 is i's natural successor.

    Returns
    -------
    back, ahead : (N,) int64 ndarrays
        Samples i−back[i] … i+ahead[i] are consecutive frames of i's run, so the
        shift i+k exists for −back[i] ≤ k ≤ ahead[i].
    """
    n = has_next.shape[0]
    idx = np.arange(n)
    link = np.asarray(has_next, bool).copy()
    link[-1:] = False
    start = np.maximum.accumulate(np.where(np.r_[True, ~link[:-1]], idx, 0))
    end = np.minimum.accumulate(np.where(~link, idx, n - 1)[::-1])[::-1]
    return idx - start, end - idx


def binomial_weights(m: int) -> np.ndarray:
    """(2m,) float64 weights w_k, k = −m … m−1, of the dynamics filter: binomial
    coefficients C(2m−1, k+m) / 2^(2m−1) (Schödl et al. 2000, §3.2)."""
    return comb(2 * m - 1, np.arange(2 * m)) / 2.0 ** (2 * m - 1)


def _shift_ok(back: np.ndarray, ahead: np.ndarray, idx: np.ndarray, k: int) -> np.ndarray:
    return (-back[idx] <= k) & (k <= ahead[idx])


def _filtered(d: np.ndarray, origin: tuple[int, int], rows: np.ndarray, cols: np.ndarray,
              extent: tuple[np.ndarray, np.ndarray], m: int) -> np.ndarray:
    """D'_ij = Σ_k w_k D_{i+k, j+k} / Σ_k w_k over the shifts k = −m … m−1 where both
    i+k and j+k lie in the chains of i and j (k = 0 always does).

    ``d`` holds D for samples origin[0] + (0 … d.shape[0]−1) × origin[1] + (…);
    ``rows`` and ``cols`` are the global sample indices wanted, and every shift of
    them that exists must lie inside ``d``.
    """
    num = np.zeros((rows.shape[0], cols.shape[0]))
    den = np.zeros_like(num)
    for k, w in zip(range(-m, m), binomial_weights(m)):
        ok = _shift_ok(*extent, rows, k)[:, None] & _shift_ok(*extent, cols, k)[None, :]
        ri = np.clip(rows + k - origin[0], 0, d.shape[0] - 1)
        ci = np.clip(cols + k - origin[1], 0, d.shape[1] - 1)
        num += np.where(ok, w * d[np.ix_(ri, ci)], 0.0)
        den += np.where(ok, w, 0.0)
    return num / den


def l2_rows(vectors: tuple, lo: int, hi: int, extent, m: int) -> np.ndarray:
    """(hi−lo, N−lo) float32 L2 baseline of rows lo:hi × columns lo:N (upper part),
    from :func:`l2_vectors`."""
    n = vectors[1].shape[0]
    h_lo, h_hi, c_lo = max(lo - m, 0), min(hi + m, n), max(lo - m, 0)
    d = np.sqrt(_sq_dist(vectors, slice(h_lo, h_hi), slice(c_lo, None)))
    rows, cols = np.arange(lo, hi), np.arange(lo, n)
    if m > 0:
        d = _filtered(d, (h_lo, c_lo), rows, cols, extent, m)
    else:
        d = d[lo - h_lo:hi - h_lo, lo - c_lo:]
    d[rows[:, None] == cols[None, :]] = 0.0
    return d.astype(np.float32)


def l2_distance(stack: np.ndarray, *, has_next: np.ndarray | None = None, m: int = 0) -> np.ndarray:
    """The L2 baseline of Video Textures: distance of the aligned premultiplied RGBA.

    Parameters
    ----------
    stack : (N, S, S, 4) uint8 ndarray
        Straight-alpha analysis stack; compared as :func:`premultiplied` vectors.
    has_next : (N,) bool ndarray, optional
        ``SpriteLibrary.has_next()``; needed for ``m > 0``.
    m : int
        Dynamics filter half-width: D'_ij = Σ_{k=−m}^{m−1} w_k D_{i+k,j+k} with
        binomial weights (:func:`binomial_weights`), renormalised over the shifts
        that stay inside the runs of both i and j. 0: no filter.

    Returns
    -------
    (N, N) float32 ndarray
        Symmetric, 0 on the diagonal. Computed with float32 BLAS: other entries
        are accurate to about 1e-3 × ‖x‖.

    References
    ----------
    Schödl, Szeliski, Salesin & Essa, "Video Textures", SIGGRAPH 2000, §3.1–3.2.
    """
    n = stack.shape[0]
    if m < 0 or (m > 0 and (has_next is None or np.shape(has_next) != (n,))):
        raise ParameterError(f"m must be ≥ 0 and m > 0 needs has_next of shape ({n},), got m={m}; "
                             "pass has_next=library.has_next()")
    return l2_rows(l2_vectors(stack), 0, n, chain_extent(has_next if m else np.zeros(n, bool)), m)
