"""The features of a project as one interface, whichever file holds them: the
dense ``features.h5`` (:class:`DenseSource`) or the candidate ``candidates.h5``
(:class:`~.candidate_graph.SparseSource`), picked by one dispatcher,
:func:`feature_source`. Training, the rough estimator and the labelling app use
only what both give:

- ``pair_features(i, j)``: (2, 6, M) float32 features of the two pairs
  (i, j−1), (i+1, j) that T_ij = ½·D_i,j−1 + ½·D_i+1,j compares (§2);
  ``pair_l2(i, j)``: (2, M) their L2 baseline;
- ``transition_features``, ``l2_transition``: the mean of the two pairs, (M, 6) and (M, 1);
- ``margins(clf)``, ``graph(clf, k_best)``: the operating-point margins and the
  transition graph of a classifier;
- ``rough``: the rough estimator calibrated on the clip's natural steps;
  ``rough_labels(n_pairs, seed)``: its labels; ``draw(rng, limit)``: random
  candidate transitions for the labelling app.
"""
from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np

from .. import _store
from .labels import RoughEstimator, candidate_pairs, pair_values, rough_estimate, transition_features
from .metric import TransitionClassifier, distance, transition_graph
from .graph import TransitionGraph


class DenseSource:
    """The feature interface (module docstring) on the dense ``features.h5``.

    Parameters
    ----------
    lib : SpriteLibrary
    features : (6, N, N) float32 ndarray
    l2 : (N, N) float32 ndarray
    """

    name = "features.h5"

    def __init__(self, lib, features: np.ndarray, l2: np.ndarray):
        self.lib, self.has_next, self.features, self.l2 = lib, lib.has_next(), features, l2

    @classmethod
    def load(cls, folder: str | os.PathLike, lib) -> "DenseSource":
        """The source of ``DIR/features.h5`` (checked fresh against ``sprites.h5``)."""
        from .features import load_features

        return cls(lib, *load_features(folder))

    def pair_features(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        return pair_values(self.features, i, j)

    def pair_l2(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        return pair_values(self.l2[None], i, j)[:, 0]

    def transition_features(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        return transition_features(self.features, i, j)

    def l2_transition(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        return transition_features(self.l2[None], i, j)

    def margins(self, clf: TransitionClassifier) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``operating.dense_margins`` of every candidate transition (best TOP_K per sample)."""
        from .operating import dense_margins

        score = np.tensordot(clf.coef_[0].astype(np.float32), self.features, axes=1) + np.float32(
            clf.intercept_[0])
        return dense_margins(score, self.has_next)

    def graph(self, clf: TransitionClassifier, k_best: int | None) -> tuple[TransitionGraph, float]:
        D, accepted = distance(clf, self.features)
        return transition_graph(self.lib, D, accepted, k_best=k_best), float(accepted.mean())

    @functools.cached_property
    def rough(self) -> RoughEstimator:
        """:meth:`RoughEstimator.fit` on the natural steps' features."""
        return RoughEstimator.fit(self.has_next, self.features)

    def rough_labels(self, n_pairs: int, seed: int):
        """:func:`.labels.rough_estimate` on every candidate transition."""
        return rough_estimate(self.lib, self.features, self.l2, n_pairs=n_pairs, seed=seed, estimator=self.rough)

    def draw(self, rng: np.random.Generator, limit: int) -> tuple[np.ndarray, np.ndarray]:
        """(M,) int64 i, j of about ``limit`` random candidate transitions (:func:`.labels.candidate_pairs`)."""
        return candidate_pairs(self.has_next, rng=rng, limit=limit)


def feature_source(folder: str | os.PathLike, lib):
    """The features of a project: ``candidates.h5`` when it is there and newer than
    ``features.h5`` (or that is missing), else ``features.h5``."""
    folder = Path(folder)
    dense, cand = folder / "features.h5", folder / "candidates.h5"
    if cand.is_file() and (not dense.is_file() or cand.stat().st_mtime_ns > dense.stat().st_mtime_ns):
        from .candidate_graph import SparseSource

        return SparseSource(folder, lib)
    _store.require(dense)
    return DenseSource.load(folder, lib)
