"""The operating point chosen with the graph in view: margins against plain numpy,
coverage is monotone and the chosen threshold the highest that keeps it, the
FP target and FP cap are respected, and the warning names the remedy."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from videosprites.similarity import operating
from videosprites.errors import ParameterError
from videosprites.similarity.graph import TransitionGraph, remove_dead_ends


def _random_case(n=120, seed=0):
    rng = np.random.default_rng(seed)
    has_next = rng.random(n) > 0.05
    has_next[-1] = False
    score = rng.normal(0, 1, (n, n)).astype(np.float32)
    return has_next, score


def _reference_margins(score, has_next):
    """All candidate transitions i→j and min(score[i, j−1], score[i+1, j]), plain loops."""
    n = has_next.size
    out = {}
    for i in range(n - 1):
        for j in range(1, n):
            if has_next[i] and has_next[j - 1] and j != i + 1:
                out[(i, j)] = min(score[i, j - 1], score[i + 1, j])
    return out


def test_dense_margins_are_each_rows_best_k_of_the_plain_formula():
    has_next, score = _random_case()
    ref = _reference_margins(score, has_next)
    rows, cols, m = operating.dense_margins(score, has_next, k=7, block=33)
    got = dict(zip(zip(rows.tolist(), cols.tolist()), m.tolist()))
    assert all(ref[key] == pytest.approx(v) for key, v in got.items())
    for i in range(has_next.size - 1):
        want = sorted((v for (a, _), v in ref.items() if a == i), reverse=True)[:7]
        mine = sorted((v for (a, _), v in got.items() if a == i), reverse=True)
        np.testing.assert_allclose(mine, want, rtol=1e-6)


def test_alive_is_dead_end_removal_plus_a_choice_of_successor():
    # 0→1→2→3→0 is a loop with natural steps 0→1, 1→2, 2→3; 3→0 and 1→3 jump; 4 is a dead end.
    has_next = np.array([True, True, True, False, False])
    rows, cols = np.array([3, 1, 2]), np.array([0, 3, 4])
    got = operating.alive(has_next, rows, cols, min_successors=2)
    assert got.tolist() == [False, True, False, False, False]   # only 1 has two successors kept
    kept = remove_dead_ends(TransitionGraph.from_edges(np.r_[rows, 0, 1, 2], np.r_[cols, 1, 2, 3],
                                                       np.zeros(6), n=5)).alive
    assert operating.alive(has_next, rows, cols, min_successors=1).tolist() == kept.tolist()


@pytest.mark.parametrize("seed", range(3))
def test_coverage_threshold_is_the_highest_that_keeps_the_target(seed):
    has_next, score = _random_case(seed=seed)
    rows, cols, m = operating.dense_margins(score, has_next, k=12)

    def share(theta):          # of the usable samples (those with a natural successor)
        keep = m >= theta
        return operating.alive(has_next, rows[keep], cols[keep]).sum() / has_next.sum()

    for target in (0.5, 0.8, 0.9):
        theta = operating.coverage_threshold(has_next, rows, cols, m, coverage=target)
        if theta == -np.inf:                               # not even every transition keeps it
            assert share(-np.inf) < target
            continue
        assert share(theta) >= target
        higher = m[m > theta]
        assert higher.size == 0 or share(higher.min()) < target
    assert operating.coverage_threshold(has_next, rows[:0], cols[:0], m[:0], coverage=0.9) == -np.inf
    with pytest.raises(ParameterError, match="coverage"):
        operating.coverage_threshold(has_next, rows, cols, m, coverage=1.5)


def test_choose_threshold_keeps_the_fp_target_lowers_for_coverage_and_stops_at_fp_max():
    has_next, score = _random_case(seed=4)
    rows, cols, m = operating.dense_margins(score, has_next, k=12)
    neg = np.random.default_rng(1).normal(0, 1, 2000)
    cov = operating.coverage_threshold(has_next, rows, cols, m, coverage=0.9)
    strict = operating.choose_threshold(neg, has_next, rows, cols, m, fp_target=0.01, coverage=None)
    assert strict["chosen_by"] == "fp_target" and strict["fp_rate_train"] <= 0.01
    assert cov < strict["threshold"]                       # so coverage has to lower it …
    op = operating.choose_threshold(neg, has_next, rows, cols, m, fp_target=0.01, fp_max=0.99)
    assert op["chosen_by"] == "coverage" and op["threshold"] == cov
    assert op["fp_rate_train"] == pytest.approx(np.mean(neg >= cov))
    capped = operating.choose_threshold(neg, has_next, rows, cols, m, fp_target=0.01,
                                        fp_max=0.5 * op["fp_rate_train"])
    assert capped["chosen_by"] == "fp_max" and capped["threshold"] > cov    # … but not past fp_max
    assert capped["fp_rate_train"] <= 0.5 * op["fp_rate_train"]
    loose = operating.choose_threshold(neg, has_next, rows, cols, m, fp_target=0.3, coverage=None)
    easy = operating.choose_threshold(neg, has_next, rows, cols, m, fp_target=0.3, coverage=0.2)
    assert easy == loose | {"coverage_target": 0.2}      # coverage already met: FP target stands
    for bad in ({"fp_target": 2.0}, {"fp_max": 0.0}):
        with pytest.raises(ParameterError):
            operating.choose_threshold(neg, has_next, rows, cols, m, **bad)


def test_candidate_margins_equal_the_direct_formula(tmp_path):
    from videosprites.similarity.candidate_graph import candidate_margins
    from videosprites.similarity.metric import TransitionClassifier

    rng = np.random.default_rng(2)
    n, k = 50, 6
    indices = np.sort(rng.choice(np.arange(1, n), (n, k)), axis=1).ravel()
    indptr = np.arange(0, n * k + 1, k)
    feats = rng.random((2, 6, n * k)).astype(np.float32)
    X = rng.random((200, 6))
    clf = TransitionClassifier().fit(X, (X.sum(1) < 3).astype(int))
    with h5py.File(tmp_path / "c.h5", "w") as f:
        f["indptr"], f["indices"], f["features"] = indptr, indices, feats
    with h5py.File(tmp_path / "c.h5", "r") as f:
        rows, cols, m = candidate_margins(f, clf, k=2, block=7)
    direct = np.minimum(*(clf.decision_function(feats[p].T) for p in (0, 1)))
    all_rows = np.repeat(np.arange(n), k)
    for r in range(n):
        want = np.sort(direct[all_rows == r])[::-1][:2]
        np.testing.assert_allclose(np.sort(m[rows == r])[::-1], want, rtol=1e-6)
    assert np.all(np.isin(cols, indices))


def test_coverage_counts_only_usable_samples():
    # 0→1→2→0 is a loop; samples 3…9 are flagged (no natural successor, no transition):
    # 0, 1, 2 are all the samples that can be alive, so 0.9 coverage is reachable.
    has_next = np.array([True, True, False] + [False] * 7)
    rows, cols, m = np.array([2, 0, 1]), np.array([0, 2, 0]), np.array([3.0, 2.0, 1.0])
    assert operating.usable_count(has_next) == 2
    assert operating.coverage_threshold(has_next, rows, cols, m, coverage=0.9) == 1.0
    assert operating.coverage_threshold(has_next, rows, cols, m, coverage=0.5) == 2.0


def test_warning_names_the_remedy_only_below_the_warning_share():
    report = {"graph": {"samples": 1000, "samples_kept": 700, "samples_alive": 650},
              "operating_point": {"chosen_by": "fp_max", "fp_rate_train": 0.25}}
    line = operating.coverage_warning(report, "proj")
    assert "\n" not in line and "700 of 1000" in line and "vsprite label proj" in line and "--fp-max" in line
    report["graph"].update(samples_kept=950, samples_alive=900)
    assert operating.coverage_warning(report) is None
    report["graph"].update(samples_usable=900, samples_alive=700)   # 100 flagged: 78 % of the usable
    assert "700 (78 % of the 900 usable)" in operating.coverage_warning(report)
    report["graph"].update(samples_alive=750)
    assert operating.coverage_warning(report) is None
