"""Active learning (§2: "a rough estimator proposes, a person corrects"): which
unlabelled transitions to ask a person about next, from either feature source
(:mod:`.source`), most uncertain first."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .labelstore import Labels
from .source import DenseSource

if TYPE_CHECKING:
    from .candidate_graph import SparseSource


def rough_scores(pairs: DenseSource | SparseSource, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(M,) float64 rough-estimator score s of transitions i→j (:meth:`RoughEstimator.score`)."""
    return pairs.rough.score_pairs(pairs.pair_features(i, j), i, j)


def classifier_scores(pairs: DenseSource | SparseSource, clf, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(M,) float64 ``clf.decision_function`` of transitions i→j (the mean of their two pairs' features)."""
    return clf.decision_function(pairs.transition_features(i, j))


def propose_pairs(lib, features: np.ndarray, l2: np.ndarray, labels: Labels, clf=None, *,
                  k: int = 10, rng: np.random.Generator, pool: int = 20_000) -> np.ndarray:
    """The unlabelled candidate transitions to ask a person about next
    (:func:`propose_from` on the dense features).

    Parameters
    ----------
    lib : SpriteLibrary
    features : (6, N, N) float32 ndarray
    l2 : (N, N) float32 ndarray
    labels, clf, k, rng, pool
        As in :func:`propose_from`.

    Returns
    -------
    (k', 2) int64 ndarray of (i, j), most uncertain first; k' ≤ k.
    """
    return propose_from(DenseSource(lib, features, l2), labels, clf, k=k, rng=rng, pool=pool)


def propose_from(pairs: DenseSource | SparseSource, labels: Labels, clf=None, *, k: int = 10,
                 rng: np.random.Generator, pool: int = 20_000) -> np.ndarray:
    """The unlabelled transitions to ask a person about next: those the current
    classifier is least sure of (|decision − threshold| smallest), or, before
    any classifier exists, those nearest the rough estimator's boundary.

    Parameters
    ----------
    pairs : DenseSource or SparseSource (:mod:`.source`)
        Draws the pool of ``pool`` random transitions that are ranked (all
        candidates, or those of ``candidates.h5``) and gives their features.
    labels : Labels
        Labels so far. Pairs a person (or the ground truth) labelled are never
        proposed again; pairs labelled only by the rough estimator are, so a
        person can correct the estimator (§2: "a rough estimator proposes, a
        person corrects"); the page shows the machine's guess beside them.
    clf : TransitionClassifier, optional
        A fitted classifier (``decision_function``, ``threshold``).
    k : int
    rng : numpy Generator
    pool : int

    Returns
    -------
    (k', 2) int64 ndarray of (i, j), most uncertain first; k' ≤ k.
    """
    i, j = pairs.draw(rng, pool)
    n = pairs.has_next.shape[0]
    settled = labels.pair_keys(n)[labels.source != "estimate"]
    fresh = ~np.isin(i * n + j, settled)
    i, j = i[fresh], j[fresh]
    if clf is None:
        with np.errstate(divide="ignore"):  # score 0 (identical pairs) is far from the boundary
            margin = np.abs(np.log(rough_scores(pairs, i, j)))
    else:
        margin = np.abs(classifier_scores(pairs, clf, i, j) - clf.threshold)
    best = np.argsort(margin, kind="stable")[:k]
    return np.stack([i[best], j[best]], axis=1)
