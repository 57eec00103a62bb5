"""Training and transition-graph build (issue 3, §2 of the paper) on the mouse
clip (N = 2330): fit the classifier on rough-estimator labels, compute D for all
N² pairs, build T = ½·D_i,j−1 + ½·D_i+1,j with dead-end removal.

Ours: ``metric.distance`` (float32 row blocks) and ``metric.transition_graph``
(row blocks straight to CSR). Reference: the plain dense version — a
scikit-learn pipeline scoring all N² pairs as an (N², 6) float64 matrix, dense
shifted-view T, ``TransitionGraph.from_dense`` and the same dead-end removal.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ._harness import DATA, in_child, median_time, row

STAGE = "train"


def prepare(folder: str, quick: bool) -> str:
    """Extract the mouse clip (or a synthetic fish when quick) and its features
    into ``folder`` with the CLI; returns the folder."""
    def cli(*args):
        subprocess.run([sys.executable, "-m", "videosprites", *map(str, args), "-q"], check=True)

    if quick:
        cli("synth", "-o", Path(folder) / "fish.mp4", "--frames", 300, "--size", "160x120")
        cli("extract", Path(folder) / "fish.mp4", "-o", folder)
    else:
        cli("extract", DATA / "mouse_openfield_dlc.mp4", "-o", folder)
    cli("features", folder)
    cli("label", folder, "--estimate", "--pairs", 2000)
    return folder


def _inputs(folder: str):
    from videosprites.features import load_features
    from videosprites.labels import LabelStore, transition_features
    from videosprites.library import SpriteLibrary
    from videosprites.metric import usable_labels

    lib = SpriteLibrary.load(Path(folder) / "sprites.h5", stack=False)
    features, _ = load_features(folder)
    i, j, y = usable_labels(lib, LabelStore(Path(folder) / "labels.jsonl", n=lib.n).read())
    return lib, features, transition_features(features, i, j), y


def ours(folder: str) -> int:
    """Fit, D, T as ``vsprite train`` does; returns the number of edges."""
    from videosprites.metric import TransitionClassifier, distance, transition_graph

    lib, features, X, y = _inputs(folder)
    clf = TransitionClassifier().fit(X, y)
    return transition_graph(lib, *distance(clf, features)).n_edges


def reference(folder: str) -> int:
    """The same with dense numpy and scikit-learn over all N² pairs."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    from videosprites.graph import TransitionGraph, remove_dead_ends

    lib, features, X, y = _inputs(folder)
    pipe = make_pipeline(StandardScaler(), LogisticRegression(class_weight={0: 10, 1: 1})).fit(X, y)
    n = features.shape[1]
    score = pipe.decision_function(features.reshape(6, -1).T.astype(np.float64)).reshape(n, n)
    D = np.maximum(0.0, pipe.decision_function(np.zeros((1, 6)))[0] - score)
    acc = score >= 0.0
    nxt = lib.has_next()
    T = np.full((n, n), np.inf)
    ok = acc[:-1, :-1] & acc[1:, 1:] & nxt[:-1, None] & nxt[None, :-1]
    T[:-1, 1:] = np.where(ok, 0.5 * (D[:-1, :-1] + D[1:, 1:]), np.inf)
    k = np.flatnonzero(nxt)
    T[k, k + 1] = 0.0
    return remove_dead_ends(TransitionGraph.from_dense(T)).n_edges


def _timed(fn, folder: str) -> tuple[float, int]:
    med, _ = median_time(lambda: fn(folder), repeat=3, warmup=1)
    return med, fn(folder)


def run(quick: bool) -> list[dict]:
    with tempfile.TemporaryDirectory() as folder:
        prepare(folder, quick)
        t_ours, e_ours = _timed(ours, folder)
        t_ref, e_ref = _timed(reference, folder)
        _, _, mem_ours = in_child("benchmarks.bench_train:ours", folder=folder)
        _, _, mem_ref = in_child("benchmarks.bench_train:reference", folder=folder)
        from videosprites.library import SpriteLibrary
        n = SpriteLibrary.load(Path(folder) / "sprites.h5", stack=False).n
    same = "same graph" if e_ours == e_ref else f"EDGES DIFFER: {e_ours} vs {e_ref}"
    return [row(STAGE, f"fit + D + T, N={n} ({'synthetic fish' if quick else 'mouse'}), "
                       "2000 rough-estimator labels",
                f"{t_ours:.3f} s", f"{t_ref:.3f} s (dense numpy + sklearn)", f"{t_ref / t_ours:.1f}×",
                mem_ours, f"{e_ours} edges, {same}; reference peak {mem_ref / 2**20:.0f} MiB; "
                          "times include loading features.h5, median of 3")]
