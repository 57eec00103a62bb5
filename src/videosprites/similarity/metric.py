"""The learned similarity of §2 of the paper: a linear classifier on the six pair
features that penalises false positives 10×, the distance D it defines, and the
transition costs T_ij = ½·D_i,j−1 + ½·D_i+1,j.

The classifier is trained on labelled transitions (label 1 = acceptable) whose
features are the mean of the features of the pairs (i, j−1) and (i+1, j), so its
decision on a transition is exactly ½·(decision on one pair + on the other).
With badness h(x) = −decision_function(x), D_ij = max(0, h(x_ij) − h(0)): the
badness relative to a perfect match (all six features 0), so D_ii = 0.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..errors import FormatError, ParameterError
from .graph import TransitionGraph, remove_dead_ends
from .operating import COVERAGE, FP_MAX, choose_threshold, usable_count

#: A false positive (accepting a bad transition) costs 10× a false negative.
FP_COST = {0: 10, 1: 1}


class TransitionClassifier:
    """Linear classifier of transitions, shaped like scikit-learn's.

    Standardised features, then logistic regression with ``class_weight``; the
    learned weights are folded back to raw feature units, so
    ``decision_function(X) = X @ coef_.T + intercept_``.

    Parameters
    ----------
    C : float
        Inverse L2 regularisation strength (> 0).
    class_weight : dict
        Weight of each class; the default makes a false positive cost 10×.
    threshold : float
        Operating point: X is accepted when ``decision_function(X) >= threshold``.
    monotone : bool
        Keep every weight ≤ 0, so a larger difference in any feature never makes
        a pair more acceptable and D = −coef·x is a proper dissimilarity (a
        positive weight would give D = 0 to pairs that differ). Features whose
        weight comes out positive are dropped and the rest refit (active set).

    Attributes
    ----------
    coef_ : (1, F) float64 ndarray
        Weights in raw feature units.
    intercept_ : (1,) float64 ndarray
    classes_ : (2,) int64 ndarray, ``[0, 1]``
    mean_, scale_ : (F,) float64 ndarray
        The standardisation learned in ``fit``.

    Examples
    --------
    >>> X = np.array([[0.0], [0.1], [0.2], [2.0], [2.2], [2.4]])
    >>> clf = TransitionClassifier().fit(X, np.array([1, 1, 1, 0, 0, 0]))
    >>> clf.predict(np.array([[0.05], [2.3]])).tolist()
    [1, 0]
    """

    def __init__(self, *, C: float = 1.0, class_weight: dict | None = None, threshold: float = 0.0,
                 monotone: bool = True):
        self.C = C
        self.class_weight = class_weight
        self.threshold = threshold
        self.monotone = monotone

    def fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None = None):
        """Fit on (M, F) features and (M,) labels in {0, 1}; returns self."""
        from sklearn.linear_model import LogisticRegression  # lazy: sklearn takes seconds to import
        from sklearn.preprocessing import StandardScaler

        X, y = _check_xy(X, y)
        if not (isinstance(self.C, (int, float)) and self.C > 0):
            raise ParameterError(f"C must be a positive number, got {self.C!r}")
        scaler = StandardScaler().fit(X)
        Z = scaler.transform(X)
        active = np.ones(X.shape[1], bool)
        while True:
            model = LogisticRegression(C=float(self.C), class_weight=dict(self.class_weight or FP_COST))
            model.fit(Z[:, active], y, sample_weight=sample_weight)
            w = np.zeros(X.shape[1])
            w[active] = model.coef_[0]
            if not self.monotone or np.all(w <= 0):
                break
            active &= w <= 0
            if not active.any():
                raise ParameterError("no feature is larger for unacceptable transitions than for "
                                     "acceptable ones: the labels look swapped; check labels.jsonl")
        self.mean_, self.scale_ = scaler.mean_.astype(np.float64), scaler.scale_.astype(np.float64)
        self._set_weights(w, float(model.intercept_[0]))
        return self

    def _set_weights(self, w_std: np.ndarray, b_std: float) -> None:
        """Fold standardisation into raw-unit weights: w·(x − μ)/σ + b."""
        self.coef_std_ = np.asarray(w_std, np.float64).reshape(1, -1)
        self.intercept_std_ = np.array([b_std], np.float64)
        self.coef_ = self.coef_std_ / self.scale_
        self.intercept_ = self.intercept_std_ - self.coef_ @ self.mean_
        self.classes_ = np.array([0, 1], np.int64)

    def decision_function(self, X: np.ndarray) -> np.ndarray:
        """(M,) float64 signed score; larger = more acceptable."""
        X = self._check_x(X)
        return X @ self.coef_[0] + self.intercept_[0]

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(M,) int64: 1 where ``decision_function >= threshold``."""
        return (self.decision_function(X) >= self.threshold).astype(np.int64)

    def _check_x(self, X: np.ndarray) -> np.ndarray:
        if not hasattr(self, "coef_"):
            raise ParameterError("the TransitionClassifier is not fitted: call fit(X, y) first")
        X = np.asarray(X, np.float64)
        if X.ndim != 2 or X.shape[1] != self.coef_.shape[1]:
            raise ParameterError(f"X must be (M, {self.coef_.shape[1]}), got shape {X.shape}")
        return X

    def to_json(self) -> dict:
        """The parameters and learned weights as a JSON-ready dict."""
        self._check_x(np.zeros((0, self.coef_.shape[1])))
        return {"C": self.C, "class_weight": {str(k): v for k, v in (self.class_weight or FP_COST).items()},
                "threshold": self.threshold, "monotone": self.monotone, "scaler": {"mean": self.mean_.tolist(),
                                                        "scale": self.scale_.tolist()},
                "coef_standardised": self.coef_std_[0].tolist(),
                "intercept_standardised": float(self.intercept_std_[0]),
                "coef": self.coef_[0].tolist(), "intercept": float(self.intercept_[0])}

    @classmethod
    def from_json(cls, doc: dict) -> "TransitionClassifier":
        """Inverse of :meth:`to_json`; FormatError when a key is missing."""
        try:
            clf = cls(C=doc["C"], class_weight={int(k): v for k, v in doc["class_weight"].items()},
                      threshold=float(doc["threshold"]), monotone=bool(doc["monotone"]))
            clf.mean_ = np.asarray(doc["scaler"]["mean"], np.float64)
            clf.scale_ = np.asarray(doc["scaler"]["scale"], np.float64)
            clf._set_weights(np.asarray(doc["coef_standardised"]), float(doc["intercept_standardised"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(f"classifier JSON lacks or mangles {exc}; rerun `vsprite train DIR`") from None
        return clf


def _check_xy(X, y) -> tuple[np.ndarray, np.ndarray]:
    X, y = np.asarray(X, np.float64), np.asarray(y)
    if X.ndim != 2 or y.shape != (X.shape[0],):
        raise ParameterError(f"X must be (M, F) and y (M,), got shapes {X.shape} and {y.shape}")
    if not np.all(np.isin(y, (0, 1))) or np.unique(y).size != 2:
        raise ParameterError("y must hold labels 0 and 1, both present; label more pairs")
    if not np.all(np.isfinite(X)):
        raise ParameterError("X has NaN or infinite features; rerun `vsprite features DIR`")
    return X, y.astype(np.int64)


# ---------------------------------------------------------------- D and T

def distance(clf: TransitionClassifier, features: np.ndarray, *,
             block: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Distance D between all sample pairs and which pairs are accepted.

    D_ij = max(0, h(x_ij) − h(0)) with h = −decision_function, i.e.
    max(0, −coef·x_ij); pair (i, j) is accepted when decision ≥ threshold.

    Parameters
    ----------
    clf : TransitionClassifier (fitted, 6 features)
    features : (6, N, N) float32 ndarray, or an h5py dataset (then read in row
        blocks, so only 6·block·N floats are in memory at a time)
    block : int
        Rows per block for a dataset.

    Returns
    -------
    D : (N, N) float32 ndarray, ≥ 0, D_ii = 0 (rejected pairs hold their value
        too, but are never used).
    accepted : (N, N) bool ndarray
    """
    n = features.shape[1]
    if features.ndim != 3 or features.shape[2] != n or features.shape[0] != clf.coef_.shape[1]:
        raise ParameterError(f"features must be ({clf.coef_.shape[1]}, N, N), got {features.shape}")
    w = clf.coef_[0].astype(np.float32)
    margin = np.float32(clf.intercept_[0] - clf.threshold)
    D = np.empty((n, n), np.float32)
    accepted = np.empty((n, n), bool)
    if isinstance(features, np.ndarray):  # in memory: one contiguous pass
        _distance_rows(np.ascontiguousarray(features, np.float32), w, margin, D, accepted)
    else:
        for r0 in range(0, n, block):
            rows = np.ascontiguousarray(features[:, r0:r0 + block], np.float32)
            _distance_rows(rows, w, margin, D[r0:r0 + block], accepted[r0:r0 + block])
    np.fill_diagonal(D, 0.0)
    return D, accepted


@njit(parallel=True, fastmath=True, cache=True)
def _distance_rows(rows, w, margin, D, accepted):
    """One pass over (F, R, N) features: score = w·x, D = max(0, −score),
    accepted = score + margin ≥ 0. Rows in parallel; the inner loop runs along
    contiguous columns so it vectorises (``distance``'s tests compare it with
    ``decision_function``)."""
    for r in prange(rows.shape[1]):
        score = np.zeros(rows.shape[2], np.float32)
        for k in range(rows.shape[0]):
            for c in range(rows.shape[2]):
                score[c] += w[k] * rows[k, r, c]
        for c in range(rows.shape[2]):
            D[r, c] = max(np.float32(0.0), -score[c])
            accepted[r, c] = score[c] + margin >= 0


def transition_graph(lib, D: np.ndarray, accepted: np.ndarray, *, k_best: int | None = None,
                     block: int = 256) -> TransitionGraph:
    """Transition costs T_ij = ½·D_i,j−1 + ½·D_i+1,j as a sparse graph without
    dead ends (§2 of the paper).

    Transition i→j is offered where i has a natural successor, j a natural
    predecessor and both (i, j−1) and (i+1, j) are accepted; natural successors
    i→i+1 are always kept with T = 0. With ``k_best``, each row keeps its
    ``k_best`` cheapest other transitions (ties broken by j) plus the natural
    successor. Finally :func:`graph.remove_dead_ends` keeps the largest strongly
    connected part; ``info["dead_ends_removed"]`` counts the samples it removed.

    Parameters
    ----------
    lib : SpriteLibrary (or anything with ``has_next() -> (N,) bool``)
    D : (N, N) float ndarray, ≥ 0
    accepted : (N, N) bool ndarray
    k_best : int, optional
    block : int
        Rows per block; memory stays O(block·N).

    Returns
    -------
    TransitionGraph
    """
    has_next = np.asarray(lib.has_next(), bool)
    n = has_next.size
    if D.shape != (n, n) or accepted.shape != (n, n):
        raise ParameterError(f"D and accepted must be ({n}, {n}) like the library, got "
                             f"{D.shape} and {accepted.shape}")
    if k_best is not None and (not isinstance(k_best, int) or k_best < 1):
        raise ParameterError(f"k_best must be a positive integer or None, got {k_best!r}")
    parts = [_t_block(D, accepted, has_next, r0, min(r0 + block, n), k_best)
             for r0 in range(0, n, block)]
    counts = np.concatenate([p[0] for p in parts])
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=indptr[1:])
    graph = TransitionGraph(indptr, np.concatenate([p[1] for p in parts]).astype(np.int32),
                            np.concatenate([p[2] for p in parts]).astype(np.float32),
                            np.ones(n, bool), {"k_best": k_best, "edges_before_pruning": int(indptr[-1])})
    return remove_dead_ends(graph)


def _t_block(D, accepted, has_next, r0: int, r1: int, k_best: int | None):
    """(row counts, column indices, costs) of rows r0:r1 of T, row-major sorted."""
    n = has_next.size
    rows = np.arange(r0, r1)
    cost = np.full((r1 - r0, n), np.inf, np.float32)
    inner = rows[rows < n - 1]  # i+1 must exist
    if inner.size:
        ok = accepted[inner, :-1] & accepted[inner + 1, 1:] & has_next[:-1]  # j−1 → j natural
        ok &= has_next[inner, None]
        t = 0.5 * (D[inner, :-1] + D[inner + 1, 1:])
        cost[:inner.size, 1:] = np.where(ok, t, np.inf)
        nat = has_next[inner]
        cost[np.flatnonzero(nat), inner[nat] + 1] = np.inf  # re-added below, never capped
        if k_best is not None and k_best < n:
            cut = np.partition(cost, k_best - 1, axis=1)[:, k_best - 1:k_best]
            cost = _keep_k(cost, cut, k_best)
        cost[np.flatnonzero(nat), inner[nat] + 1] = 0.0
    r, c = np.nonzero(np.isfinite(cost))
    return np.bincount(r, minlength=r1 - r0), c, cost[r, c]


def _keep_k(cost: np.ndarray, cut: np.ndarray, k: int) -> np.ndarray:
    """Keep per row the k cheapest finite entries; among ties at the cut, the
    smallest j."""
    below = cost < cut
    tie = (cost == cut) & np.isfinite(cost)
    room = k - below.sum(axis=1, keepdims=True)
    tie &= np.cumsum(tie, axis=1) <= room
    return np.where(below | tie, cost, np.inf)


# ---------------------------------------------------------------- training (vsprite train)

#: Fewest labels of each class that training accepts (a quarter is held out).
MIN_PER_CLASS = 10


def usable_labels(lib, labels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(i, j, label) of the labels that are candidate transitions of ``lib``
    (i has a natural successor, j a natural predecessor, j ≠ i+1)."""
    has_next = lib.has_next()
    ok = (labels.j >= 1) & (labels.j != labels.i + 1)
    ok[ok] = has_next[labels.i[ok]] & has_next[labels.j[ok] - 1]
    return labels.i[ok], labels.j[ok], labels.label[ok].astype(np.int64)


def check_label_counts(y: np.ndarray, *, folder="DIR") -> None:
    """InputError unless both classes have at least MIN_PER_CLASS labels."""
    from ..errors import InputError

    good, bad = int(np.sum(y == 1)), int(np.sum(y == 0))
    if min(good, bad) < MIN_PER_CLASS:
        raise InputError(
            f"training needs at least {MIN_PER_CLASS} acceptable and {MIN_PER_CLASS} unacceptable "
            f"labelled transitions, found {good} and {bad}: label more with `vsprite label {folder}` "
            f"(or `vsprite label {folder} --estimate`)")


def evaluate(clf: TransitionClassifier, X: np.ndarray, y: np.ndarray) -> dict:
    """Held-out quality: ROC AUC, false-positive and false-negative rates at the
    operating point, and the ROC curve (``fpr``, ``tpr`` lists)."""
    from sklearn.metrics import roc_auc_score, roc_curve

    score = clf.decision_function(X)
    pred = score >= clf.threshold
    fpr, tpr, _ = roc_curve(y, score)
    return {"auc": float(roc_auc_score(y, score)),
            "fp_rate": float(np.mean(pred[y == 0])), "fn_rate": float(np.mean(~pred[y == 1])),
            "fpr": fpr.tolist(), "tpr": tpr.tolist()}


#: What a held-out AUC means, by the source of the labels it is measured against.
AGAINST = {"human": "a person's labels", "truth": "the synthetic creature's true pose",
           "estimate": "the rough estimator's own labels, not ground truth"}


def against(sources: dict) -> str:
    """One phrase naming the labels a held-out score is measured against,
    from ``{source: count}`` (the largest first)."""
    parts = [f"{AGAINST[s]} ({n})" for s, n in sorted(sources.items(), key=lambda kv: -kv[1])]
    return " and ".join(parts)


def source_of(labels, lib, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(M,) source of each usable label (i, j) (:func:`usable_labels`)."""
    key = labels.pair_keys(lib.n)
    order = np.argsort(key)
    pos = order[np.searchsorted(key[order], i * lib.n + j)]
    return labels.source[pos]


def fit_operating(X: np.ndarray, y: np.ndarray, *, C: float = 1.0, threshold: float = 0.0,
                  fp_target: float | None = 0.01) -> TransitionClassifier:
    """Fit a TransitionClassifier on (M, F) features and (M,) labels and set its
    operating point: the threshold is raised above ``threshold`` where needed so
    that at most ``fp_target`` of the unacceptable training transitions are
    accepted (None: keep ``threshold``)."""
    if fp_target is not None and not 0 < fp_target < 1:
        raise ParameterError(f"fp_target must be in (0, 1) or None, got {fp_target!r}")
    clf = TransitionClassifier(C=C, threshold=threshold).fit(X, y)
    if fp_target is not None:
        neg = np.sort(clf.decision_function(X[y == 0]))[::-1]
        k = int(fp_target * neg.size)  # accept only the negatives scoring above neg[k]
        clf.threshold = max(float(threshold), float(np.nextafter(neg[k], np.inf)))
    return clf


def held_out_report(X: np.ndarray, X_l2: np.ndarray, y: np.ndarray, *, C: float, threshold: float,
                    fp_target: float | None, test_size: float, seed: int,
                    source: np.ndarray | None = None) -> dict:
    """Fit the learned metric and the L2-only baseline (each with its operating
    point, :func:`fit_operating`) on a stratified split and evaluate both on the
    held-out part. ``source`` ((M,) label sources) says which labels the scores
    are measured against (``against``, :func:`against`)."""
    from sklearn.model_selection import train_test_split

    fit_idx, test_idx = train_test_split(np.arange(y.size), test_size=test_size, stratify=y,
                                         random_state=seed)
    out = {"fraction": test_size, "n": {str(c): int(np.sum(y[test_idx] == c)) for c in (0, 1)}}
    if source is not None:
        names, counts = np.unique(source[test_idx], return_counts=True)
        out["sources"] = {str(a): int(b) for a, b in zip(names, counts)}
        out["against"] = against(out["sources"])
    for name, feats in (("learned", X), ("l2", X_l2)):
        clf = fit_operating(feats[fit_idx], y[fit_idx], C=C, threshold=threshold, fp_target=fp_target)
        out[name] = {**evaluate(clf, feats[test_idx], y[test_idx]), "threshold": clf.threshold}
    return out


class DenseSource:
    """What :func:`train` needs, from the dense ``features.h5`` (see
    ``candidate_graph.SparseSource`` for ``candidates.h5``)."""

    name = "features.h5"

    def __init__(self, folder, lib):
        from .features import load_features

        self.lib = lib
        self.features, self.l2 = load_features(folder)

    def transition_features(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        from .labels import transition_features

        return transition_features(self.features, i, j)

    def l2_transition(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        from .labels import transition_features

        return transition_features(self.l2[None], i, j)

    def margins(self, clf: TransitionClassifier) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``operating.dense_margins`` of every candidate transition (best TOP_K per sample)."""
        from .operating import dense_margins

        score = np.tensordot(clf.coef_[0].astype(np.float32), self.features, axes=1) + np.float32(
            clf.intercept_[0])
        return dense_margins(score, self.lib.has_next())

    def graph(self, clf: TransitionClassifier, k_best: int | None) -> tuple[TransitionGraph, float]:
        D, accepted = distance(clf, self.features)
        return transition_graph(self.lib, D, accepted, k_best=k_best), float(accepted.mean())


def feature_source(folder, lib):
    """The features of a project: ``candidates.h5`` when it is there and newer than
    ``features.h5`` (or that is missing), else ``features.h5``."""
    from pathlib import Path

    from .. import _store

    folder = Path(folder)
    dense, cand = folder / "features.h5", folder / "candidates.h5"
    if cand.is_file() and (not dense.is_file() or cand.stat().st_mtime_ns > dense.stat().st_mtime_ns):
        from .candidate_graph import SparseSource

        return SparseSource(folder, lib)
    _store.require(dense)
    return DenseSource(folder, lib)


def train(folder, *, C: float = 1.0, threshold: float = 0.0, fp_target: float | None = 0.01,
          coverage: float | None = COVERAGE, fp_max: float = FP_MAX, k_best: int | None = None,
          test_size: float = 0.25, seed: int = 0, quiet: bool = True) -> dict:
    """``vsprite train DIR``: fit the transition classifier on ``labels.jsonl`` and
    write ``metric.json``, ``transitions.h5`` and ``out/roc.png``.

    Reads ``sprites.h5``, ``labels.jsonl`` and the features (:func:`feature_source`:
    ``features.h5``, or ``candidates.h5`` of ``vsprite features --candidates``). The held-out
    report (FP and FN rates, ROC AUC, the same for L2 alone, and which labels
    they are measured against) comes from a stratified split with
    ``test_size``, at the false-positive share of the final operating point;
    the saved classifier is fit on all labels. The operating point
    (:func:`operating.choose_threshold`) is ``threshold``, raised where needed so
    that at most ``fp_target`` of the unacceptable training labels are
    accepted, then lowered where the graph would keep fewer than ``coverage``
    of the samples alive (at most ``fp_max`` accepted); ``k_best`` caps
    transitions per sample.

    Returns
    -------
    dict
        The training report also stored in ``metric.json``.
    """
    from pathlib import Path

    from .. import _checks, _store, plots
    from .._progress import bar
    from .labels import LabelStore
    from ..library import SpriteLibrary

    folder = Path(folder)
    paths = {name: _store.require(folder / name) for name in ("sprites.h5", "labels.jsonl")}
    with bar(total=4, desc="train", quiet=quiet) as progress:
        lib = SpriteLibrary.load(paths["sprites.h5"], stack=False)
        source = feature_source(folder, lib)
        paths[source.name] = folder / source.name
        labels = LabelStore(paths["labels.jsonl"], n=lib.n).read()
        i, j, y = usable_labels(lib, labels)
        check_label_counts(y, folder=folder)
        X, X_l2 = source.transition_features(i, j), source.l2_transition(i, j)
        progress.update()
        clf = TransitionClassifier(C=C).fit(X, y)
        op = choose_threshold(clf.decision_function(X[y == 0]), lib.has_next(), *source.margins(clf),
                              threshold=threshold, fp_target=fp_target, coverage=coverage, fp_max=fp_max)
        clf.threshold = op["threshold"]
        held = held_out_report(X, X_l2, y, C=C, threshold=-np.inf,
                               fp_target=float(np.clip(op["fp_rate_train"], 1e-9, 0.999)),
                               test_size=test_size, seed=seed, source=source_of(labels, lib, i, j))
        progress.update()
        graph, accepted = source.graph(clf, k_best)
        progress.update()
        _checks.usable_graph(graph, folder, op["threshold"])
        report = _report(labels, y, held, graph, accepted, op, usable_count(lib.has_next()))
        inputs = {name: _store.sha256_file(paths[name]) for name in (source.name, "labels.jsonl")}
        params = {"C": C, "threshold": threshold, "fp_target": fp_target, "coverage": coverage,
                  "fp_max": fp_max, "k_best": k_best, "test_size": test_size, "seed": seed}
        graph.save(folder / "transitions.h5", params=params, inputs=inputs)  # metric.json names it
        _store.write_json(folder / "metric.json", {**clf.to_json(), "params": params, "inputs": {
            **inputs, "transitions.h5": _store.sha256_file(folder / "transitions.h5")}, "report": report})
        (folder / "transitions.h5.partial").unlink(missing_ok=True)   # sparse T's finished blocks
        plots.roc_figure({"learned metric": held["learned"], "L2 alone": held["l2"]},
                         folder / "out" / "roc.png")
        progress.update()
    return report


def _report(labels, y: np.ndarray, held: dict, graph: TransitionGraph, accepted: float, op: dict,
            usable: int) -> dict:
    """The training report of ``metric.json`` (ROC curves left out); ``usable``:
    ``operating.usable_count`` of the library."""
    strip = {name: {k: v for k, v in held[name].items() if k not in ("fpr", "tpr")}
             for name in ("learned", "l2")}
    deg = np.diff(graph.indptr)
    return {"labels": labels.counts(), "skipped_lines": labels.skipped,
            "used": {"0": int(np.sum(y == 0)), "1": int(np.sum(y == 1))},
            "unusable": int(len(labels) - y.size),
            "held_out": {k: v for k, v in held.items() if k not in ("learned", "l2")} | strip,
            "operating_point": op, "accepted_pair_fraction": accepted,
            "graph": {"samples": graph.n, "samples_usable": usable, "samples_kept": int(graph.alive.sum()),
                      "samples_alive": int(np.sum(graph.alive & (deg >= op["min_successors"]))),
                      "dead_ends_removed": graph.info["dead_ends_removed"], "edges": graph.n_edges}}
