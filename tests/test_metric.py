"""TransitionClassifier, distance D, transition costs T (known answers and a
brute-force oracle), and training on the synthetic creature."""
from __future__ import annotations

import json

import numpy as np
import pytest

from videosprites.errors import ParameterError
from videosprites.similarity.graph import TransitionGraph, remove_dead_ends
from videosprites.similarity.metric import TransitionClassifier, distance, transition_graph


class Chain:
    """Stands in for a SpriteLibrary: only ``has_next`` matters for T."""

    def __init__(self, has_next):
        self._has_next = np.asarray(has_next, bool)

    def has_next(self):
        return self._has_next


def _rows(graph: TransitionGraph) -> dict[int, dict[int, float]]:
    return {i: dict(zip(*(a.tolist() for a in graph.successors(i))))
            for i in range(graph.n) if graph.alive[i]}


# ---------------------------------------------------------------- classifier

def _blobs(seed=0, m=400):
    rng = np.random.default_rng(seed)
    y = (rng.random(m) < 0.4).astype(int)
    X = np.abs(rng.normal(0, 1, (m, 6))) * np.where(y[:, None] == 1, 0.5, 2.0)
    return X * np.array([1, 0.1, 1000, 50, 3, 200]), y


def test_classifier_matches_a_standardised_sklearn_pipeline():
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    X, y = _blobs()
    clf = TransitionClassifier().fit(X, y)
    ref = make_pipeline(StandardScaler(), LogisticRegression(class_weight={0: 10, 1: 1})).fit(X, y)
    np.testing.assert_allclose(clf.decision_function(X), ref.decision_function(X), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(clf.decision_function(X), X @ clf.coef_[0] + clf.intercept_[0])
    assert clf.classes_.tolist() == [0, 1] and clf.coef_.shape == (1, 6)
    assert np.all(clf.coef_ < 0)                          # bigger differences are worse


def test_monotone_fit_drops_features_that_favour_differences():
    X, y = _blobs(seed=2)
    X[:, 2] = np.where(y == 0, 0.0, 5.0) + np.random.default_rng(0).random(y.size)  # spurious
    free = TransitionClassifier(monotone=False).fit(X, y)
    mono = TransitionClassifier().fit(X, y)
    assert free.coef_[0, 2] > 0 and mono.coef_[0, 2] == 0 and np.all(mono.coef_ <= 0)
    with pytest.raises(ParameterError, match="swapped"):
        TransitionClassifier().fit(X[:, :2], 1 - y)


def test_operating_point_caps_training_false_positives():
    from videosprites.similarity.metric import fit_operating

    X, y = _blobs(seed=4, m=2000)
    X = X + np.random.default_rng(1).normal(0, 0.8, X.shape) * X.std(0)    # overlapping classes
    plain = fit_operating(X, y, fp_target=None)
    capped = fit_operating(X, y, fp_target=0.01)
    fp = lambda c: np.mean(c.predict(X[y == 0]))                              # noqa: E731
    assert plain.threshold == 0.0 and fp(plain) > 0.01
    assert capped.threshold > 0 and fp(capped) <= 0.01
    assert fit_operating(X, y, threshold=50.0).threshold == 50.0            # never lowered
    with pytest.raises(ParameterError, match="fp_target"):
        fit_operating(X, y, fp_target=1.5)


def test_false_positives_cost_ten_times_false_negatives():
    X, y = _blobs(seed=3)
    weighted = TransitionClassifier().fit(X, y).predict(X)
    plain = TransitionClassifier(class_weight={0: 1, 1: 1}).fit(X, y).predict(X)
    fp = lambda p: np.sum((p == 1) & (y == 0))           # noqa: E731
    assert fp(weighted) < fp(plain)
    assert np.sum(weighted) < np.sum(plain)


def test_classifier_json_round_trip_and_validation():
    X, y = _blobs()
    clf = TransitionClassifier(C=0.5, threshold=0.3).fit(X, y)
    back = TransitionClassifier.from_json(json.loads(json.dumps(clf.to_json())))
    np.testing.assert_allclose(back.decision_function(X), clf.decision_function(X))
    assert back.threshold == 0.3 and back.C == 0.5
    with pytest.raises(ParameterError, match="not fitted"):
        TransitionClassifier().decision_function(X)
    with pytest.raises(ParameterError, match="not fitted"):
        TransitionClassifier().to_json()
    with pytest.raises(ParameterError, match="both present"):
        TransitionClassifier().fit(X, np.ones(len(y)))
    with pytest.raises(ParameterError, match="C must be"):
        TransitionClassifier(C=0).fit(X, y)
    with pytest.raises(ParameterError, match=r"\(M, 6\)"):
        clf.decision_function(X[:, :3])


def test_distance_is_badness_relative_to_a_perfect_match(tmp_path):
    import h5py

    X, y = _blobs()
    clf = TransitionClassifier().fit(X, y)
    rng = np.random.default_rng(1)
    f = np.abs(rng.normal(0, 1, (6, 7, 7))).astype(np.float32) * np.float32([1, .1, 1e3, 50, 3, 200])[:, None, None]
    for k in range(6):
        np.fill_diagonal(f[k], 0)
    D, acc = distance(clf, f)
    x = f.reshape(6, -1).T
    h = -clf.decision_function(x)
    h0 = -clf.decision_function(np.zeros((1, 6)))[0]
    np.testing.assert_allclose(D.ravel(), np.maximum(0, h - h0), rtol=1e-4, atol=1e-4)
    assert np.array_equal(acc.ravel(), clf.decision_function(x) >= clf.threshold)
    assert np.all(np.diag(D) == 0) and np.all(np.diag(acc))
    with h5py.File(tmp_path / "f.h5", "w") as h5:                # row blocks from a dataset
        D2, acc2 = distance(clf, h5.create_dataset("f", data=f), block=3)
    assert np.array_equal(D2, D) and np.array_equal(acc2, acc)


# ---------------------------------------------------------------- T

def test_transition_costs_known_answer_and_dead_ends():
    # One run of 4 samples; D = squared time distance. Sample 3 has no successor
    # (dead end) and sample 0 no way in, so only {1, 2} can loop forever.
    t = np.arange(4.0)
    D = (t[:, None] - t[None, :]) ** 2
    g = transition_graph(Chain([1, 1, 1, 0]), D, np.ones((4, 4), bool))
    assert g.info["dead_ends_removed"] == 2 and g.alive.tolist() == [False, True, True, False]
    # T_ij = ½·D_i,j−1 + ½·D_i+1,j: T_11 = ½·1 + ½·1, T_21 = ½·D_20 + ½·D_31 = ½·4 + ½·4
    assert _rows(g) == {1: {1: 1.0, 2: 0.0}, 2: {1: 4.0, 2: 1.0}}


def test_natural_successors_survive_rejected_pairs():
    D = np.full((4, 4), 5.0)
    accepted = np.zeros((4, 4), bool)
    accepted[2, 0] = accepted[3, 1] = True                # only 2→1 is judged smooth
    g = transition_graph(Chain([1, 1, 1, 0]), D, accepted)
    assert _rows(g) == {1: {2: 0.0}, 2: {1: 5.0}}         # natural 1→2 kept at T = 0


def test_k_best_cap_keeps_the_cheapest_and_the_natural_successor():
    n = 6
    D = np.zeros((n, n))
    D[0] = [0, 9, 3, 1, 3, 7]                             # row 0 picks by D_0,j−1 (D_1,j = 0)
    g = transition_graph(Chain([1, 1, 1, 1, 1, 0]), D, np.ones((n, n), bool), k_best=2)
    # Row 0 candidates j=2..5 cost ½·D_0,j−1 = 4.5, 1.5, 0.5, 1.5 (+ j=1 natural);
    # the two cheapest are j=4 (0.5) and j=3 (1.5, tie with j=5 broken by smaller j).
    # Nothing enters sample 0, so it is pruned; check the graph before pruning.
    full = _brute_force(D, np.ones((n, n), bool), np.array([1, 1, 1, 1, 1, 0], bool), 2)
    assert full[0] == {1: 0.0, 3: 1.5, 4: 0.5}
    assert all(len(r) <= 3 for r in _rows(g).values())


def _brute_force(D, accepted, has_next, k_best=None):
    """The definition, one entry at a time: {i: {j: T_ij}} before pruning."""
    n = len(has_next)
    rows = {}
    for i in range(n):
        row = {}
        for j in range(1, n):
            if i + 1 < n and has_next[i] and has_next[j - 1] and j != i + 1 \
                    and accepted[i, j - 1] and accepted[i + 1, j]:
                row[j] = 0.5 * D[i, j - 1] + 0.5 * D[i + 1, j]
        if k_best is not None:
            row = dict(sorted(row.items(), key=lambda kv: (kv[1], kv[0]))[:k_best])
        if has_next[i]:
            row[i + 1] = 0.0
        rows[i] = row
    return rows


@pytest.mark.parametrize("k_best", [None, 1, 4])
def test_transition_graph_matches_brute_force_on_random_data(k_best):
    rng = np.random.default_rng(7)
    n = 40
    D = rng.integers(0, 6, (n, n)).astype(np.float32)     # integers: ties happen
    accepted = rng.random((n, n)) < 0.5
    has_next = rng.random(n) < 0.85
    has_next[-1] = False
    rows = _brute_force(D, accepted, has_next, k_best)
    e = [(i, j, c) for i, r in rows.items() for j, c in r.items()]
    ref = remove_dead_ends(TransitionGraph.from_edges(*map(np.array, zip(*e)), n=n))
    got = transition_graph(Chain(has_next), D, accepted, k_best=k_best, block=7)
    assert got.info["dead_ends_removed"] == ref.info["dead_ends_removed"]
    for name in ("indptr", "indices", "cost", "alive"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))


def test_transition_graph_rejects_bad_shapes():
    with pytest.raises(ParameterError, match="k_best"):
        transition_graph(Chain([1, 0]), np.zeros((2, 2)), np.ones((2, 2), bool), k_best=0)
    with pytest.raises(ParameterError, match=r"\(3, 3\)"):
        transition_graph(Chain([1, 1, 0]), np.zeros((2, 2)), np.ones((2, 2), bool))


# ---------------------------------------------------------------- the synthetic creature

@pytest.fixture(scope="module")
def fish(tmp_path_factory, synthetic_fish):
    """A short synthetic clip → sprites → features → truth labels → train, once.
    At 320×240 the fish is 48 px long; at 160×120 its ~1 px tail beat, hence the
    body phase that the truth labels compare, is barely visible."""
    from videosprites.similarity.features import compute_features
    from videosprites.project.learn import label_folder
    from videosprites.project.learn import train

    from conftest import project_copy

    folder = project_copy(synthetic_fish(300, (320, 240), seed=0), tmp_path_factory.mktemp("fish") / "p")
    compute_features(folder)
    label_folder(folder, truth=folder / "fish.pose.csv", seed=0)
    return folder, train(folder)


def test_learned_metric_beats_l2_on_held_out_truth(fish):
    _, report = fish
    held = report["held_out"]
    assert min(held["n"].values()) >= 250
    assert held["learned"]["auc"] >= 0.95
    assert held["learned"]["auc"] > held["l2"]["auc"]
    assert held["against"].startswith("the synthetic creature's true pose")
    op, g = report["operating_point"], report["graph"]
    assert held["learned"]["fp_rate"] <= op["fp_rate_train"] + 0.02   # held-out FP as chosen
    assert op["chosen_by"] in ("fp_target", "coverage") and op["fp_rate_train"] <= 0.1
    assert g["samples_alive"] >= 0.9 * g["samples"]


def test_trained_graph_has_no_dead_end_and_natural_steps_are_cheapest(fish):
    from scipy.sparse.csgraph import connected_components

    from videosprites.library import SpriteLibrary

    folder, report = fish
    g = TransitionGraph.load(folder / "transitions.h5")
    lib = SpriteLibrary.load(folder / "sprites.h5", stack=False)
    alive = np.flatnonzero(g.alive)
    assert alive.size == report["graph"]["samples_kept"] > lib.n // 2
    sub = g.to_csr()[alive][:, alive]
    sub.data[:] = 1
    assert connected_components(sub, directed=True, connection="strong")[0] == 1
    assert np.all(np.diff(g.indptr)[alive] >= 1) and np.all(g.alive[g.indices])
    nxt = lib.has_next()
    strict = []
    for i in alive[nxt[alive] & g.alive[np.minimum(alive + 1, lib.n - 1)]]:
        j, t = g.successors(i)
        assert t[j == i + 1].tolist() == [0.0]                      # natural successor kept at T = 0
        strict.append(t[j != i + 1].min(initial=np.inf) > 0)
    assert np.mean(strict) >= 0.9                                    # and strictly cheapest


def test_metric_json_and_roc_figure_read_back(fish):
    import matplotlib.image

    folder, report = fish
    doc = json.loads((folder / "metric.json").read_text())
    clf = TransitionClassifier.from_json(doc)
    assert clf.coef_.shape == (1, 6) and doc["report"] == report
    assert doc["report"]["labels"] == {"truth": {"0": report["used"]["0"], "1": report["used"]["1"]}}
    img = matplotlib.image.imread(folder / "out" / "roc.png")
    assert img.shape[0] > 200 and img.shape[1] > 200 and img[..., :3].std() > 0.05


def test_cli_label_truth_then_train(fish, tmp_path, cli):
    import shutil

    from conftest import assert_clean_error

    folder, _ = fish
    for name in ("sprites.h5", "features.h5", "fish.pose.csv"):
        shutil.copy(folder / name, tmp_path / name)
    assert_clean_error(cli("train", tmp_path), "labels.jsonl", "vsprite label")
    (tmp_path / "labels.jsonl").write_text("".join(
        json.dumps({"i": 3, "j": j, "label": 1, "source": "human", "time": 0}) + "\n"
        for j in range(10, 15)) + "garbage\n")
    assert_clean_error(cli("train", tmp_path), "at least 10 acceptable", "found 5 and 0")
    assert not (tmp_path / "metric.json").exists()
    proc = cli("label", tmp_path, "--truth", tmp_path / "fish.pose.csv", "--pairs", "600")
    assert proc.returncode == 0, proc.stderr
    assert "wrote 600 truth labels" in proc.stdout and "1 bad line(s)" in proc.stdout
    with open(tmp_path / "labels.jsonl", "a") as f:
        f.write('{"i": 3, "j": 7, "lab')  # a labeller killed while writing
    proc = cli("train", tmp_path, "--k-best", "5")
    assert proc.returncode == 0, proc.stderr
    assert "ROC AUC" in proc.stdout and "graph keeps" in proc.stdout
    assert [ln for ln in proc.stderr.splitlines() if "cut off" in ln] == [
        f"vsprite train: warning: {tmp_path / 'labels.jsonl'}: the last line is cut off "
        "(a labeller was killed while writing it); it is skipped"], proc.stderr
    assert "measured against the synthetic creature's true pose (" in proc.stdout
    g = TransitionGraph.load(tmp_path / "transitions.h5")
    assert np.diff(g.indptr).max() <= 6
    assert_clean_error(cli("train", tmp_path, "--fp-target", "2"), "fp-target")
    assert_clean_error(cli("train", tmp_path, "--fp-max", "2"), "fp-max")
    assert_clean_error(cli("train", tmp_path, "--coverage", "2"), "coverage")


def test_cli_train_on_an_empty_folder_names_the_first_stage(tmp_path, cli):
    from conftest import assert_clean_error, run_cli

    assert_clean_error(run_cli("train", tmp_path), "sprites.h5", "vsprite extract")  # a real process
    assert_clean_error(cli("label", tmp_path, "--estimate"), "sprites.h5", "vsprite extract")


def test_make_runs_every_stage_and_keeps_a_persons_labels(cstart, tmp_path, cli):
    from videosprites.similarity.labels import LabelStore

    proc = cli("make", cstart, "-o", tmp_path)
    assert proc.returncode == 0, proc.stderr
    for name in ("sprites.h5", "features.h5", "labels.jsonl", "metric.json", "transitions.h5",
                 "out/roc.png"):
        assert (tmp_path / name).is_file(), name
    made = LabelStore(tmp_path / "labels.jsonl").read()
    assert set(made.source) == {"estimate"} and set(made.label) == {0, 1}
    store = LabelStore(tmp_path / "labels.jsonl")   # a person corrects one label …
    store.append(int(made.i[0]), int(made.j[0]), 1 - int(made.label[0]))
    assert cli("make", cstart, "-o", tmp_path).returncode == 0
    again = store.read()                             # … and make adds no estimates over it
    assert len(again) == len(made) and again.label[-1] == 1 - made.label[0]
