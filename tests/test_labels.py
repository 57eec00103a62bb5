"""labels.jsonl store, candidate transitions, rough estimator, truth labels,
active-learning proposals."""
from __future__ import annotations

import json

import numpy as np
import pytest

from videosprites.errors import ParameterError
from videosprites.similarity.active import classifier_scores, propose_pairs, rough_scores
from videosprites.similarity import labels as L
from videosprites.similarity.labels import (LabelStore, Labels, PoseTolerance, RoughEstimator, candidate_pairs,
                                 rough_estimate, transition_features, truth_labels)
from videosprites.similarity.source import DenseSource
from videosprites.similarity.metric import TransitionClassifier


class ToyLib:
    """The two things labelling needs from a SpriteLibrary: frames and runs."""

    def __init__(self, frame, run):
        self.frame, self.run = np.asarray(frame), np.asarray(run)
        self.n = self.frame.size

    def has_next(self):
        nxt = np.zeros(self.n, bool)
        nxt[:-1] = (self.run[1:] == self.run[:-1]) & (self.frame[1:] == self.frame[:-1] + 1)
        return nxt


# ---------------------------------------------------------------- store

def test_store_last_label_wins_and_undo_restores_the_previous_one(tmp_path):
    store = LabelStore(tmp_path / "labels.jsonl", n=10)
    store.append(1, 2, 1)
    store.append(3, 4, 0, "estimate")
    store.append(1, 2, 0)
    assert store.read().label.tolist() == [0, 0]          # (3,4) then (1,2): last wins
    assert store.undo() == (1, 2)                         # withdraws the human 0 …
    got = store.read()
    assert dict(zip(zip(got.i.tolist(), got.j.tolist()), got.label.tolist())) == {(1, 2): 1, (3, 4): 0}
    assert store.undo() == (1, 2)                         # … then the human 1; estimates stay
    assert store.undo() is None
    got = store.read()
    assert (got.i.tolist(), got.source.tolist()) == ([3], ["estimate"])
    assert got.counts() == {"estimate": {"0": 1, "1": 0}}


def test_store_skips_and_counts_garbage_and_out_of_range_lines(tmp_path):
    path = tmp_path / "labels.jsonl"
    good = {"i": 1, "j": 2, "label": 1, "source": "human", "time": 1.0}
    bad = ["not json", "[1, 2]", json.dumps({**good, "i": 10}), json.dumps({**good, "j": -1}),
           json.dumps({**good, "label": 2}), json.dumps({**good, "label": True}),
           json.dumps({**good, "source": "robot"}), json.dumps({**good, "i": "1"}),
           json.dumps({"i": 1}), json.dumps({**good, "time": "noon"})]
    path.write_text("\n".join([json.dumps(good), *bad, "", json.dumps({**good, "i": 5})]) + "\n")
    got = LabelStore(path, n=10).read()
    assert got.skipped == len(bad) and not got.torn
    assert got.i.tolist() == [1, 5]
    assert LabelStore(path).read().skipped == len(bad) - 1  # without N, i = 10 is fine


def test_store_torn_last_line_is_skipped_with_a_warning_and_then_closed(tmp_path):
    path = tmp_path / "labels.jsonl"
    store = LabelStore(path, n=10)
    store.append(1, 2, 1)
    with open(path, "a") as f:
        f.write('{"i": 3, "j": 4, "lab')                 # killed while writing
    with pytest.warns(UserWarning, match="cut off"):
        got = store.read()
    assert got.torn and got.skipped == 1 and got.i.tolist() == [1]
    store.append(5, 6, 0)                                 # the next append starts a new line
    got = store.read()
    assert not got.torn and got.skipped == 1 and got.i.tolist() == [1, 5]


def test_store_refuses_bad_appends(tmp_path):
    store = LabelStore(tmp_path / "labels.jsonl", n=4)
    for args in [(4, 1, 1), (1, 1, 3), (-1, 0, 0)]:
        with pytest.raises(ParameterError):
            store.append(*args)
    with pytest.raises(ParameterError, match="source"):
        store.append(1, 2, 1, "guess")
    assert not store.path.exists()


def test_extend_never_overrides_existing_labels(tmp_path):
    store = LabelStore(tmp_path / "labels.jsonl", n=10)
    store.append(1, 2, 0)
    est = Labels.from_arrays([1, 3], [2, 4], [1, 1], "estimate")
    assert store.extend(est) == 1
    assert store.extend(est) == 0                         # idempotent
    got = store.read()
    assert dict(zip(got.i.tolist(), got.label.tolist())) == {1: 0, 3: 1}


# ---------------------------------------------------------------- candidates

def test_candidate_pairs_need_both_neighbours_and_skip_natural_successors():
    lib = ToyLib([0, 1, 2, 7, 8], [0, 0, 0, 1, 1])       # runs 0-2 and 3-4
    i, j = candidate_pairs(lib.has_next(), rng=np.random.default_rng(0))
    assert sorted(zip(i.tolist(), j.tolist())) == [(0, 2), (0, 4), (1, 1), (1, 4), (3, 1), (3, 2)]
    i, j = candidate_pairs(np.ones(400, bool), rng=np.random.default_rng(0), limit=1000)
    assert 900 < i.size <= 1000 and np.all(j != i + 1) and np.all(j >= 1) and np.all(i < 399)
    assert np.unique(i * 400 + j).size == i.size


def test_transition_features_average_the_two_pairs():
    f = np.arange(2 * 4 * 4, dtype=np.float32).reshape(2, 4, 4)
    x = transition_features(f, np.array([0]), np.array([2]))
    np.testing.assert_allclose(x, [[(f[0, 0, 1] + f[0, 1, 2]) / 2, (f[1, 0, 1] + f[1, 1, 2]) / 2]])


# ---------------------------------------------------------------- estimators

def _toy_features(n=60, seed=0):
    """A library of one looping motion: sample k has phase 2πk/15, so samples a
    period apart look alike; L2 and angle grow with the phase difference."""
    phase = 2 * np.pi * np.arange(n) / 15
    d = np.abs(np.angle(np.exp(1j * (phase[:, None] - phase[None, :]))))
    rng = np.random.default_rng(seed)
    f = np.stack([d * 0.1, d, d * 3, d, d * 0.2, d * 0.5]).astype(np.float32)
    f += rng.uniform(0, 0.01, f.shape).astype(np.float32)
    return ToyLib(np.arange(n), np.zeros(n)), f, (2 * d).astype(np.float32), phase


def test_rough_estimate_labels_both_classes_by_its_thresholds():
    lib, f, l2, _ = _toy_features()
    est = RoughEstimator.fit(lib.has_next(), f)
    got = rough_estimate(lib, f, n_pairs=200, seed=1)
    assert set(got.source) == {"estimate"} and len(got) == 200
    assert 0 < got.label.sum() <= 100
    s = est.score(f, got.i, got.j)
    assert np.all(s[got.label == 1] <= 1) and np.all(est.rejected(f, got.i, got.j)[got.label == 0])
    assert all(a >= b for a, b in zip(est.scale, est.reject_scale))   # ACCEPT_SHARE ≥ REJECT_SHARE
    again = rough_estimate(lib, f, n_pairs=200, seed=1)
    assert np.array_equal(again.i, got.i) and np.array_equal(again.label, got.label)


def test_rough_estimator_is_calibrated_on_the_clips_own_steps():
    """Each feature's scale is the same quantile of that feature over the natural
    steps, chosen so that ACCEPT_SHARE of the steps pass in every feature; a
    feature that varies more from frame to frame gets a larger scale."""
    rng = np.random.default_rng(3)
    steps = rng.gamma(2.0, 1.0, (6, 4000)) * np.array([1, 10, 0.1, 2, 5, 0.5])[:, None]
    for share in (0.3, 0.5, 0.8):
        est = RoughEstimator.from_steps(steps, accept_share=share)
        inside = np.all(steps <= np.asarray(est.scale)[:, None], axis=0).mean()
        assert inside == pytest.approx(share, abs=0.01)
        q = [np.mean(steps[k] <= est.scale[k]) for k in range(6)]
        assert np.ptp(q) < 0.01                            # one quantile level for all features
        assert np.argsort(est.scale).tolist() == [2, 5, 0, 3, 4, 1]
    pair = np.stack([steps[:, :5] * 0.5, steps[:, 5:10]])  # (2, 6, 5): the worse pair decides
    np.testing.assert_allclose(est.score_pairs(pair),
                               np.maximum(pair[0] / np.asarray(est.scale)[:, None],
                                          pair[1] / np.asarray(est.scale)[:, None]).max(axis=0))
    with pytest.raises(ParameterError, match="consecutive"):
        RoughEstimator.from_steps(np.zeros((6, 0)))


def test_rough_estimator_rejects_past_the_narrower_scales():
    """A clip that is mostly still with a few bursts (the zebrafish C-start): the
    accept scales (ACCEPT_SHARE of the steps) take in the bursts, so nothing is 3×
    past them; the reject side uses the scales of REJECT_SHARE of the steps."""
    rng = np.random.default_rng(4)
    steps = rng.gamma(2.0, 1.0, (6, 4000))
    steps[:, :1200] *= 40.0                                 # 30 % bursts
    est = RoughEstimator.from_steps(steps)
    scale, narrow = np.asarray(est.scale), np.asarray(est.reject_scale)
    assert np.all(narrow < scale / 3)
    pair = np.stack([steps[:, 1200:1205], np.repeat(narrow[:, None] * 3.5, 5, axis=1)])   # (2, 6, 5)
    assert est.rejected_pairs(pair).all() and np.all(est.score_pairs(pair) < est.reject)
    calm = np.stack([steps[:, 1300:1305], steps[:, 1305:1310]])
    assert not est.rejected_pairs(calm * 0.5).any()


def test_local_image_allowance_equals_a_plain_loop():
    """score_pairs with i, j: image features 2–5 over min(scale, LOCAL_FACTOR × the
    largest step at the pair's two samples, floored), velocity features over the
    clip-wide scale; samples without steps (run ends) fall back to the scale."""
    rng = np.random.default_rng(5)
    n = 40
    has_next = rng.uniform(size=n) > 0.15
    has_next[-1] = False
    a = L.natural_steps(has_next)
    steps = rng.gamma(2.0, 1.0, (6, a.size)) * np.array([1, 2, 50, 300, 0.1, 20])[:, None]
    est = RoughEstimator.from_steps(steps, at=a, n=n)
    i, j = candidate_pairs(has_next, rng=rng)
    pair = rng.gamma(2.0, 1.0, (2, 6, i.size)) * np.array([1, 2, 50, 300, 0.1, 20])[None, :, None]
    step = {int(s): steps[:, k] for k, s in enumerate(a)}
    floor = np.quantile(steps[2:], L.LOCAL_FLOOR, axis=1)
    want = np.empty(i.size)
    for m in range(i.size):
        worst = 0.0
        for t, (p, q) in enumerate(((i[m], j[m] - 1), (i[m] + 1, j[m]))):
            allow = np.array(est.scale, float)
            near = [step[s] for s in (p - 1, p, q - 1, q) if s in step]
            if near:
                local = np.maximum(np.max(near, axis=0)[2:] * L.LOCAL_FACTOR, floor)
                allow[2:] = np.minimum(allow[2:], local)
            worst = max(worst, float(np.max(pair[t, :, m] / allow)))
        want[m] = worst
    np.testing.assert_allclose(est.score_pairs(pair, i, j), want, rtol=1e-5)
    np.testing.assert_allclose(est.score_pairs(pair), (pair / np.asarray(est.scale)[None, :, None]).max(axis=(0, 1)))


def test_pairs_of_a_still_creature_must_differ_no_more_than_its_own_steps():
    """A clip that rests (image steps ~1) then walks (image steps ~10): two resting
    samples 5 apart in alpha are not accepted (5 > 1.5 × their steps) though 5 is
    within the clip-wide scale; two walking samples 5 apart are."""
    n = 200
    has_next = np.ones(n, bool)
    has_next[-1] = False
    a = L.natural_steps(has_next)
    steps = np.ones((6, a.size))
    steps[2:, a >= 100] = 10.0                               # walking from sample 100
    est = RoughEstimator.from_steps(steps, at=a, n=n)
    assert est.scale[3] == pytest.approx(10.0)
    i, j = np.array([20, 150]), np.array([60, 120])
    pair = np.zeros((2, 6, 2))
    pair[:, 3] = 5.0
    assert est.score_pairs(pair, i, j).tolist() == [pytest.approx(5 / 1.5), pytest.approx(0.5)]
    assert np.all(est.score_pairs(pair) <= 1)                # clip-wide scales alone accept both
    steps[4] = 0.0                                           # a gray clip: mean colour never changes
    flat = RoughEstimator.from_steps(steps, at=a, n=n)
    with np.errstate(all="raise"):
        assert flat.score_pairs(np.zeros((2, 6, 2)), i, j).tolist() == [0.0, 0.0]


def test_half_the_unacceptable_labels_are_near_pairs():
    """With L2 (here unrelated to the features, so that near pairs can be clearly
    bad), NEAR_SHARE of the unacceptable labels come from its lowest-L2 transitions."""
    lib, f, _, _ = _toy_features(n=120)
    l2 = np.random.default_rng(1).uniform(0, 1, f.shape[1:]).astype(np.float32)
    i, j = candidate_pairs(lib.has_next(), rng=np.random.default_rng(0))
    t = transition_features(l2[None], i, j)[:, 0]
    near = set((i * lib.n + j)[t <= np.quantile(t, L.NEAR_QUANTILE)].tolist())
    est = RoughEstimator.fit(lib.has_next(), f)
    rejected_near = len(near & set((i * lib.n + j)[est.rejected(f, i, j)].tolist()))
    got = rough_estimate(lib, f, l2, n_pairs=400, seed=2)
    bad = (got.i * lib.n + got.j)[got.label == 0]
    assert bad.size == 200
    assert rejected_near > 100 and sum(k in near for k in bad.tolist()) == 100
    assert np.all(est.rejected(f, got.i[got.label == 0], got.j[got.label == 0]))
    plain = rough_estimate(lib, f, n_pairs=400, seed=2)           # without L2: uniform among the rejected
    assert sum(k in near for k in (plain.i * lib.n + plain.j)[plain.label == 0].tolist()) < 40


def test_truth_labels_follow_pose_closeness():
    lib, _, _, phase = _toy_features(n=61)
    lib.frame = lib.frame + 100                            # samples start at source frame 100
    pose = {"frame": np.arange(300), "heading": np.zeros(300), "speed": np.ones(300),
            "phase": np.concatenate([np.zeros(100), np.mod(phase, 2 * np.pi), np.zeros(139)])}
    got = truth_labels(lib, pose, n_pairs=400, seed=0, tol=PoseTolerance(phase=0.2))
    step = (got.j - 1 - got.i) % 15                        # same phase ⇔ a whole number of periods
    assert np.array_equal(got.label == 1, step == 0)
    assert 0 < got.label.sum() <= 200 and len(got) == 400
    with pytest.raises(ParameterError, match="no row for source frame"):
        truth_labels(lib, {k: v[:120] for k, v in pose.items()})


def test_propose_pairs_picks_uncertain_unlabelled_candidates():
    lib, f, l2, _ = _toy_features()
    estimated = rough_estimate(lib, f, n_pairs=100)
    labels = Labels(estimated.i, estimated.j, estimated.label,
                    np.where(np.arange(len(estimated)) % 2 == 0, "human", "estimate"),
                    estimated.time)
    rng = np.random.default_rng(0)
    first = propose_pairs(lib, f, l2, labels, None, k=5, rng=rng)
    assert first.shape == (5, 2)
    human = set(zip(labels.i[labels.source == "human"].tolist(),
                    labels.j[labels.source == "human"].tolist()))
    assert not human & set(map(tuple, first.tolist()))
    X = transition_features(f, labels.i, labels.j)
    clf = TransitionClassifier().fit(X, labels.label)
    picked = propose_pairs(lib, f, l2, labels, clf, k=5, rng=np.random.default_rng(0))
    assert not human & set(map(tuple, picked.tolist()))
    i, j = candidate_pairs(lib.has_next(), rng=np.random.default_rng(0))
    margin = np.abs(clf.decision_function(transition_features(f, i, j)))
    worst_picked = np.abs(clf.decision_function(transition_features(f, *picked.T))).max()
    settled = labels.pair_keys(lib.n)[labels.source == "human"]
    fresh = ~np.isin(i * lib.n + j, settled)
    assert worst_picked <= np.sort(margin[fresh])[4] + 1e-12


def test_dense_pairs_scores_equal_the_dense_formulas():
    lib, f, l2, _ = _toy_features()
    i, j = candidate_pairs(lib.has_next(), rng=np.random.default_rng(0))
    pairs = DenseSource(lib, f, l2)
    est = RoughEstimator.fit(lib.has_next(), f)
    np.testing.assert_array_equal(rough_scores(pairs, i, j), est.score(f, i, j))
    clf = TransitionClassifier().fit(transition_features(f, i, j), (est.score(f, i, j) <= 1).astype(int))
    np.testing.assert_array_equal(classifier_scores(pairs, clf, i, j),
                                  clf.decision_function(transition_features(f, i, j)))
