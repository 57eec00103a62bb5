"""D and T of the candidate transitions of ``candidates.h5`` (issue 6), in row
blocks: T_ij = ½·D_i,j−1 + ½·D_i+1,j (Schödl & Essa, NIPS 2000, §2) of the
candidates whose two pairs the classifier accepts, written block by block to
``transitions.h5.partial`` (resumable); the training source that ``vsprite
train`` uses on a candidates-only project (:class:`SparseSource`); and the
agreement of a pruned graph with the dense oracle. Memory grows with N·K,
never N².
"""
from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import h5py
import numpy as np

from .. import _store
from . import prune
from .features import MIN_SPEED
from .labels import RoughEstimator, natural_steps, rough_estimate_sparse
from ..library import SpriteLibrary
from .candidates import ROW_BLOCK, block_features, block_span, library_arrays, load_candidates, open_checked


def _keep_k_best(rows: np.ndarray, cols: np.ndarray, cost: np.ndarray, k: int) -> np.ndarray:
    """(E,) bool: per row the k cheapest edges, ties by smaller j."""
    order = np.lexsort((cols, cost, rows))
    start = np.searchsorted(rows[order], rows[order], side="left")
    keep = np.zeros(rows.shape[0], bool)
    keep[order] = np.arange(rows.shape[0]) - start < k
    return keep


def _block_edges(feats: np.ndarray, rows: np.ndarray, cols: np.ndarray, clf, k_best: int | None):
    """Accepted transitions of one row block of candidates: (rows, cols, T) of those
    whose two pairs (``feats``, (2, 6, m)) are both accepted, and the number of
    accepted pairs."""
    score = np.einsum("f,pfe->pe", clf.coef_[0], feats)       # (2, m) w·x
    ok = score + (clf.intercept_[0] - clf.threshold) >= 0
    cost = 0.5 * np.maximum(0.0, -score).sum(axis=0)          # ½·D_i,j−1 + ½·D_i+1,j
    keep = ok.all(axis=0)
    if k_best is not None:
        keep[keep] = _keep_k_best(rows[keep], cols[keep], cost[keep], k_best)
    return (rows[keep], cols[keep], cost[keep]), int(ok.sum())


#: Datasets of ``transitions.h5.partial``: the accepted edges of the finished blocks.
_EDGES = (("rows", np.int64), ("cols", np.int64), ("cost", np.float32))


def _edge_setup(blocks: int):
    """``create`` of ``_store.resume_partial`` for ``transitions.h5.partial``: growing edge
    lists, and per block its end in them and its count of accepted pairs."""
    def create(f: h5py.File) -> None:
        for name, dtype in _EDGES:
            f.create_dataset(name, (0,), dtype, maxshape=(None,), chunks=(1 << 16,))
        for name in ("ends", "accepted"):
            f.create_dataset(name, (blocks,), np.int64)
        f.create_dataset("done", (blocks,), bool)
    return create


def _edge_file(partial: Path | None, key: str, blocks: int) -> h5py.File:
    if partial is not None:
        return _store.resume_partial(partial, key, _edge_setup(blocks))
    f = h5py.File(f"edges-{id(key)}", "w", driver="core", backing_store=False)
    _edge_setup(blocks)(f)
    return f


def _append_block(f: h5py.File, k: int, edges: tuple, accepted: int) -> None:
    """Write row block k's edges after those of blocks 0 … k−1 (done in order)."""
    start = int(f["ends"][k - 1]) if k else 0
    for (name, _), values in zip(_EDGES, edges):
        f[name].resize((start + values.shape[0],))
        f[name][start:] = values
    f["ends"][k], f["accepted"][k], f["done"][k] = start + edges[0].shape[0], accepted, True
    f.flush()


def transition_graph(cand: h5py.File, has_next: np.ndarray, clf, *, k_best: int | None = None,
                     block: int = ROW_BLOCK, partial: Path | None = None):
    """T_ij = ½·D_i,j−1 + ½·D_i+1,j of the candidate transitions whose two pairs are
    both accepted, plus every natural successor (T = 0), without dead ends
    (``graph.remove_dead_ends``), as ``metric.transition_graph`` does for dense D.

    Computed in row blocks of ``block`` samples (issue 6): each block's candidate
    features are read, and its accepted transitions written to ``partial`` as it
    finishes; a run interrupted and started again with the same candidates,
    classifier and options continues after the finished blocks. Memory:
    12·block·K floats for a block's features plus the accepted edges, never N².

    Parameters
    ----------
    cand : h5py.File
        ``candidates.h5`` open for reading (``indptr``, ``indices``, ``features``).
    has_next : (N,) bool ndarray
    clf : TransitionClassifier (fitted)
    k_best : int, optional
        Keep at most this many transitions per row besides the natural successor.
    block : int
        Samples per row block.
    partial : Path, optional
        Resumable file of the finished blocks (``DIR/transitions.h5.partial``);
        None: kept in memory.

    Returns
    -------
    graph : TransitionGraph
    accepted : float
        Share of the candidate pairs accepted.
    """
    from .graph import TransitionGraph, remove_dead_ends

    indptr, indices = cand["indptr"][()], cand["indices"][()]
    rows = np.repeat(np.arange(indptr.shape[0] - 1), np.diff(indptr))
    blocks = -(-(indptr.shape[0] - 1) // block)
    key = json.dumps({"candidates": [_store.params_of(cand), _store.inputs_of(cand)], "clf": clf.to_json(),
                      "k_best": k_best, "block": block}, sort_keys=True)
    with _edge_file(partial, key, blocks) as f:
        for k in range(blocks):
            if not f["done"][k]:
                lo, hi = block_span(indptr, k, block)
                _append_block(f, k, *_block_edges(cand["features"][:, :, lo:hi], rows[lo:hi],
                                                  indices[lo:hi].astype(np.int64), clf, k_best))
        r, c, t = (f[name][()] for name, _ in _EDGES)
        accepted = float(f["accepted"][()].sum() / max(2 * indices.shape[0], 1))
    nat = np.flatnonzero(has_next[:-1])
    graph = TransitionGraph.from_edges(np.r_[r, nat], np.r_[c, nat + 1], np.r_[t, np.zeros(nat.size)],
                                       n=has_next.shape[0], k_best=k_best,
                                       edges_before_pruning=int(r.shape[0] + nat.size),
                                       candidates=int(indices.shape[0]))
    return remove_dead_ends(graph), accepted


def candidate_margins(cand: h5py.File, clf, *, k: int | None = None, block: int = ROW_BLOCK):
    """Margins m = min(decision of (i, j−1), decision of (i+1, j)) of the candidate
    transitions (``operating.choose_threshold``), read in row blocks; with ``k``,
    only each row's ``k`` highest.

    Returns
    -------
    rows, cols : (E,) int64; margin : (E,) float64.
    """
    from .operating import TOP_K

    k = TOP_K if k is None else k
    indptr, indices = cand["indptr"][()], cand["indices"][()]
    rows = np.repeat(np.arange(indptr.shape[0] - 1), np.diff(indptr))
    margin = np.empty(indices.shape[0], np.float64)
    for b in range(-(-(indptr.shape[0] - 1) // block)):
        lo, hi = block_span(indptr, b, block)
        score = np.einsum("f,pfe->pe", clf.coef_[0], cand["features"][:, :, lo:hi]) + clf.intercept_[0]
        margin[lo:hi] = score.min(axis=0)
    keep = _keep_k_best(rows, indices.astype(np.int64), -margin, k)
    return rows[keep].astype(np.int64), indices[keep].astype(np.int64), margin[keep]


def _read_columns(ds, pos: np.ndarray, step: int = 1 << 18) -> np.ndarray:
    """``ds[:, :, pos]`` of a (2, 6, E) dataset, read ``step`` columns at a time
    (only the stretches that hold some of ``pos``)."""
    out = np.empty(ds.shape[:2] + pos.shape, ds.dtype)
    order = np.argsort(pos, kind="stable")
    bounds = np.searchsorted(pos[order], np.arange(0, ds.shape[2] + step, step))
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        if b > a:
            pick, lo = order[a:b], k * step
            out[:, :, pick] = ds[:, :, lo:lo + step][:, :, pos[pick] - lo]
    return out


class SparseSource:
    """The feature interface of :mod:`.source` on ``candidates.h5``: features of
    labelled transitions (looked up, or computed on demand for pairs that are not
    candidates), their L2 baseline, the transition graph, the rough estimator and
    draws from the candidate transitions. Memory O(N·K), never N²."""

    name = "candidates.h5"

    def __init__(self, folder: str | os.PathLike, lib: SpriteLibrary):
        self.folder, self.lib, self.n, self.has_next = Path(folder), lib, lib.n, lib.has_next()
        self.cand = load_candidates(folder, features=False)     # features read in blocks
        self.keys = self.cand.rows() * lib.n + self.cand.indices

    def pair_features(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(2, 6, M) float32 features of (i, j−1) and (i+1, j) (see module docstring)."""
        key = np.asarray(i, np.int64) * self.has_next.shape[0] + np.asarray(j, np.int64)
        pos = np.clip(np.searchsorted(self.keys, key), 0, max(self.keys.shape[0] - 1, 0))
        found = self.keys[pos] == key if self.keys.size else np.zeros(key.shape, bool)
        out = np.empty((2, 6, key.shape[0]), np.float32)
        with open_checked(self.folder / self.name) as f:
            out[:, :, found] = _read_columns(f["features"], pos[found])
        miss = ~found
        if miss.any():
            out[:, :, miss] = block_features(str(self.folder / "sprites.h5"), i[miss], j[miss],
                                             min_speed=MIN_SPEED)
        return out

    def transition_features(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(M, 6) float64 mean of the two pairs' features (``labels.transition_features``)."""
        return self.pair_features(i, j).mean(axis=0, dtype=np.float64).T

    def stack(self) -> np.ndarray:
        """(N, S, S, 4) uint8 analysis stack (read once per process)."""
        return library_arrays(self.folder / "sprites.h5").stack

    def pair_l2(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(2, M) float32 L2 baseline of (i, j−1) and (i+1, j)."""
        stack = self.stack()
        return np.stack([prune.pair_l2(stack, i, j - 1), prune.pair_l2(stack, i + 1, j)])

    def l2_transition(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(M, 1) float64 mean L2 of the two pairs."""
        return self.pair_l2(i, j).mean(axis=0, dtype=np.float64)[:, None]

    def margins(self, clf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`candidate_margins` of the project's candidates."""
        with open_checked(self.folder / self.name) as f:
            return candidate_margins(f, clf)

    @functools.cached_property
    def rough(self) -> RoughEstimator:
        """:meth:`RoughEstimator.from_steps` on the natural steps a→a+1: the first
        pair of transition a→a+2 (computed on demand where not a candidate)."""
        a = natural_steps(self.has_next)
        return RoughEstimator.from_steps(self.pair_features(a, a + 2)[0], at=a, n=self.n)

    def rough_labels(self, n_pairs: int, seed: int):
        """:func:`.labels.rough_estimate_sparse` on this source."""
        return rough_estimate_sparse(self, n_pairs=n_pairs, seed=seed)

    def draw(self, rng: np.random.Generator, limit: int) -> tuple[np.ndarray, np.ndarray]:
        """(M,) int64 i, j of min(``limit``, E) distinct candidate transitions drawn uniformly."""
        pick = self.keys[rng.choice(self.keys.size, min(self.keys.size, limit), replace=False)]
        return pick // self.n, pick % self.n

    def graph(self, clf, k_best: int | None):
        """:func:`transition_graph`, resumable in ``DIR/transitions.h5.partial``
        (``project.learn.train`` deletes it once ``transitions.h5`` is saved)."""
        with open_checked(self.folder / self.name) as f:
            return transition_graph(f, self.has_next, clf, k_best=k_best,
                                    partial=self.folder / "transitions.h5.partial")


def agreement(dense, pruned, *, best: int = 50) -> float:
    """Share of the transitions of ``dense`` among each row's ``best`` cheapest
    (ties by j) that ``pruned`` offers too — how much candidate pruning loses.
    Natural successors (always in both) are left out.

    Parameters
    ----------
    dense, pruned : TransitionGraph
        Of the same library (the dense oracle and the candidate path).
    best : int

    Returns
    -------
    float in [0, 1] (1.0 when ``dense`` has no transitions).
    """
    rows = np.repeat(np.arange(dense.n), np.diff(dense.indptr))
    cols = dense.indices.astype(np.int64)
    jump = cols != rows + 1
    rows, cols = rows[jump], cols[jump]
    top = _keep_k_best(rows, cols, dense.cost[jump].astype(np.float64), best)
    have = pruned.to_csr()
    have.data = np.ones_like(have.data)
    hit = np.asarray(have[rows[top], cols[top]]).reshape(-1) > 0
    return float(hit.mean()) if hit.size else 1.0
