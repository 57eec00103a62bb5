"""Training and transition-graph build (issue 3, §2 of the paper) on the mouse
clip (N = 2330): fit the classifier on rough-estimator labels, compute D for all
N² pairs, build T = ½·D_i,j−1 + ½·D_i+1,j with dead-end removal.

Ours: ``metric.distance`` (one numba pass) and ``metric.transition_graph``
(row blocks straight to CSR). Reference: the plain dense version — the same
classifier scoring all N² pairs as an (N², 6) float64 matrix, dense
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
    from videosprites.similarity.features import load_features
    from videosprites.similarity.labels import LabelStore, transition_features
    from videosprites.library import SpriteLibrary
    from videosprites.similarity.metric import usable_labels

    lib = SpriteLibrary.load(Path(folder) / "sprites.h5", stack=False)
    features, _ = load_features(folder)
    i, j, y = usable_labels(lib, LabelStore(Path(folder) / "labels.jsonl", n=lib.n).read())
    return lib, features, transition_features(features, i, j), y


def fit_d_t(lib, features, X, y) -> int:
    """Ours: fit, D, T as ``vsprite train`` does; returns the number of edges."""
    from videosprites.similarity.metric import TransitionClassifier, distance, transition_graph

    clf = TransitionClassifier().fit(X, y)
    return transition_graph(lib, *distance(clf, features)).n_edges


def dense_reference(lib, features, X, y) -> int:
    """The same D and T with dense numpy over all N² pairs (same fit)."""
    from videosprites.similarity.graph import TransitionGraph, remove_dead_ends
    from videosprites.similarity.metric import TransitionClassifier

    clf = TransitionClassifier().fit(X, y)
    n = features.shape[1]
    score = clf.decision_function(features.reshape(6, -1).T.astype(np.float64)).reshape(n, n)
    D = np.maximum(0.0, clf.decision_function(np.zeros((1, 6)))[0] - score)
    acc = score >= clf.threshold
    nxt = lib.has_next()
    T = np.full((n, n), np.inf)
    ok = acc[:-1, :-1] & acc[1:, 1:] & nxt[:-1, None] & nxt[None, :-1]
    T[:-1, 1:] = np.where(ok, 0.5 * (D[:-1, :-1] + D[1:, 1:]), np.inf)
    k = np.flatnonzero(nxt)
    T[k, k + 1] = 0.0
    return remove_dead_ends(TransitionGraph.from_dense(T)).n_edges


def ours(folder: str) -> int:
    """Load the inputs, then :func:`fit_d_t` (for peak memory in a child)."""
    return fit_d_t(*_inputs(folder))


def reference(folder: str) -> int:
    return dense_reference(*_inputs(folder))


def train_command(folder: str) -> dict:
    from videosprites.project.learn import train

    return train(folder)


def run(quick: bool) -> list[dict]:
    with tempfile.TemporaryDirectory() as folder:
        prepare(folder, quick)
        # Peak memory first, while this process is small: a spawned child's
        # ru_maxrss starts from its parent's resident size (Linux keeps it across exec).
        _, _, mem_ours = in_child("benchmarks.bench_train:ours", folder=folder)
        _, _, mem_ref = in_child("benchmarks.bench_train:reference", folder=folder)
        inputs = _inputs(folder)
        t_ours, _ = median_time(lambda: fit_d_t(*inputs), repeat=3, warmup=1)
        t_ref, _ = median_time(lambda: dense_reference(*inputs), repeat=3, warmup=1)
        e_ours, e_ref = fit_d_t(*inputs), dense_reference(*inputs)
        t_train, _ = median_time(lambda: train_command(folder), repeat=3, warmup=1)
    n = inputs[0].n
    what = f"N={n} ({'synthetic fish' if quick else 'mouse'}), {inputs[3].size} rough-estimator labels"
    same = "same graph" if e_ours == e_ref else f"EDGES DIFFER: {e_ours} vs {e_ref}"
    return [row(STAGE, f"fit + D + T, {what}", f"{t_ours:.3f} s", f"{t_ref:.3f} s (dense numpy)",
                f"{t_ref / t_ours:.1f}×", mem_ours,
                f"{e_ours} edges, {same}; peak memory incl. loading features.h5, reference "
                f"{mem_ref / 2**20:.0f} MiB; median of 3"),
            row(STAGE, f"whole `vsprite train` (load, held-out report, fit, D, T, save, ROC), {what}",
                f"{t_train:.3f} s", notes="median of 3, in process")]
