"""Value iteration over the sparse transition graph (§4 of the paper, eq. 2):
the Bellman backup out(j) = min_k [T_jk + c(k)] as a numba kernel with a numpy
twin, the discounted fixed point V, and the response-delay lead-in vectors
(§4.1) that :mod:`videosprites.motion.control` builds its tables from."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..similarity.graph import TransitionGraph


@njit(cache=True)
def _sweep_kernel(indptr, indices, cost, c, out):
    for j in range(indptr.shape[0] - 1):
        best = np.inf
        for e in range(indptr[j], indptr[j + 1]):
            s = np.float64(cost[e]) + c[indices[e]]
            if s < best:
                best = s
        out[j] = best


def sweep(graph: TransitionGraph, c: np.ndarray) -> np.ndarray:
    """One Bellman backup out(j) = min_k [T_jk + c(k)] over the sparse graph.

    Parameters
    ----------
    graph : the transitions T.
    c : (N,) float64 ndarray, the per-target term (w1·A + α·V).

    Returns
    -------
    (N,) float64 ndarray; ``inf`` for samples without successors.
    """
    out = np.empty(graph.n, np.float64)
    _sweep_kernel(graph.indptr, graph.indices, graph.cost, np.ascontiguousarray(c, np.float64), out)
    return out


def sweep_numpy(graph: TransitionGraph, c: np.ndarray) -> np.ndarray:
    """Plain-numpy twin of :func:`sweep` (``np.minimum.reduceat`` over CSR rows)."""
    s = graph.cost.astype(np.float64) + np.asarray(c, np.float64)[graph.indices]
    out = np.full(graph.n, np.inf)
    rows = np.diff(graph.indptr) > 0
    if rows.any():
        out[rows] = np.minimum.reduceat(s, graph.indptr[:-1][rows])
    return out


def _relative_change(new: np.ndarray, old: np.ndarray) -> float:
    ok = np.isfinite(new) & np.isfinite(old)
    if not ok.any():
        return 0.0
    scale = max(float(np.abs(new[ok]).max()), 1e-12)
    return float(np.abs(new[ok] - old[ok]).max()) / scale


def value_iteration(graph: TransitionGraph, bias: np.ndarray, *, alpha: float, tol: float = 1e-9,
                    max_sweeps: int = 10_000) -> tuple[np.ndarray, int, float]:
    """Solve V(j) = min_k [T_jk + bias(k) + α·V(k)] (eq. 2 with bias = w1·A) by
    Jacobi value iteration from V = 0.

    Parameters
    ----------
    graph : the transitions T.
    bias : (N,) float64 ndarray, w1·A(k) (zeros for the unconstrained table).
    alpha : discount α in (0, 1).
    tol : stop when max|ΔV| / max|V| < tol.
    max_sweeps : give up after this many sweeps.

    Returns
    -------
    V : (N,) float64 ndarray (``inf`` where a sample has no successors).
    sweeps : int, sweeps made.
    change : float, the last relative change (≥ tol means not converged).

    References
    ----------
    Schödl & Essa (2000), §4, eq. (2).
    """
    bias = np.asarray(bias, np.float64)
    v = np.zeros(graph.n)
    change = math.inf
    for count in range(1, max_sweeps + 1):
        new = sweep(graph, bias + alpha * v)
        change = _relative_change(new, v)
        v = new
        if change < tol:
            return v, count, change
    return v, max_sweeps, change


def lead_in(graph: TransitionGraph, v0: np.ndarray, *, alpha: float, steps: int) -> np.ndarray:
    """Response-delay vectors V^(0..K): V^(0) = v0, V^(n)(j) = min_k [T_jk + α·V^(n−1)(k)].

    Returns
    -------
    (K + 1, N) float64 ndarray.

    References
    ----------
    Schödl & Essa (2000), §4.1 (response delay).
    """
    out = [np.asarray(v0, np.float64)]
    for _ in range(steps):
        out.append(sweep(graph, alpha * out[-1]))
    return np.stack(out)
