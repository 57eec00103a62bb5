"""Beam search of eq. (1): known answers on a hand-built graph, greedy with one
beam, numba selection and scoring against their numpy references."""
from __future__ import annotations

import numpy as np
import pytest

from videosprites.motion.beam import (beam_search, default_max_steps, select_argpartition,
                               select_threshold)
from videosprites.errors import ParameterError
from videosprites.similarity.graph import TransitionGraph
from videosprites.motion.path import advance, evaluate, heading_error, make_path

R, D = (10.0, 0.0), (0.0, 10.0)
W1, W2 = 1.0, 0.01


def corner_toy():
    """Two right-moving runs (0-2, 6-10) and one down-moving run (3-5, 11).
    Run 6-10 turns down cheaply (10→3, T = 0.1); run 0-2 only dearly (2→3, T = 3)."""
    velocity = np.array([R, R, R, D, D, D, R, R, R, R, R, D])
    edges = {(0, 1): 0, (1, 2): 0, (2, 0): 0.5, (2, 3): 3.0, (3, 4): 0, (4, 5): 0, (5, 11): 0,
             (11, 3): 0.5, (6, 7): 0, (7, 8): 0, (8, 9): 0, (9, 10): 0, (10, 3): 0.1, (10, 6): 0.5,
             (11, 0): 0.5}
    rows, cols = np.array(list(edges)).T
    graph = TransitionGraph.from_edges(rows, cols, np.array(list(edges.values()), float), n=12)
    return graph, velocity, make_path([[0, 0], [40, 0], [40, 40]], (64, 64))


def exhaustive_best(graph, velocity, path, *, depth=14):
    """Cheapest finished sequence by depth-first search over all sequences
    (pruned by cost, all costs ≥ 0), scored by the numpy replay."""
    best = [np.inf, None]

    def visit(seq):
        ev = evaluate(graph, velocity, path, seq, w1=W1, w2=W2)
        total = ev["cost"].sum()
        if total >= best[0]:
            return
        if ev["finished"]:
            best[:] = [total, list(seq)]
            return
        if len(seq) < depth:
            for j in graph.successors(seq[-1])[0]:
                visit(seq + [int(j)])

    for i in range(graph.n):
        visit([i])
    return best


def greedy(graph, velocity, path):
    """Beam width 1 by hand: keep the cheapest unfinished candidate, remember
    the cheapest finished one, stop when the kept one cannot beat it."""
    seq = [int(np.argmin(W1 * heading_error(velocity, path.angles()[0])))]
    best_done = (np.inf, None)
    for _ in range(200):
        ev = evaluate(graph, velocity, path, seq, w1=W1, w2=W2)
        succ = graph.successors(seq[-1])[0]
        options = [(evaluate(graph, velocity, path, seq + [int(j)], w1=W1, w2=W2), int(j)) for j in succ]
        for e, j in options:
            if e["finished"] and e["cost"].sum() < best_done[0]:
                best_done = (e["cost"].sum(), seq + [j])
        open_ = [(e["cost"].sum(), j) for e, j in options if not e["finished"]]
        if not open_ or min(open_)[0] >= best_done[0]:
            return best_done
        seq.append(min(open_)[1])
    raise AssertionError("greedy did not finish")


def test_known_best_sequence():
    graph, velocity, path = corner_toy()
    r = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=1000)
    assert r.samples.tolist() == [6, 7, 8, 9, 10, 3, 4, 5, 11]
    assert r.finished and r.stopped == "bound"
    assert r.cost == pytest.approx(np.pi / 2 + 0.1)  # turning frame at the corner + T(10→3)
    cost, seq = exhaustive_best(graph, velocity, path)
    assert seq == r.samples.tolist() and cost == pytest.approx(r.cost)
    assert r.frames["cost"].sum() == pytest.approx(r.cost)
    assert r.frames["segment"].tolist() == [0, 0, 0, 0, 1, 1, 1, 1, 1]


def test_beam_one_is_greedy():
    graph, velocity, path = corner_toy()
    cost, seq = greedy(graph, velocity, path)
    r = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=1)
    assert r.samples.tolist() == seq and r.cost == pytest.approx(cost)
    assert seq[0] == 0 and cost > np.pi / 2 + 0.1  # greedy starts on the dear run


def compass_toy(speed=5.0):
    """Eight samples moving in the compass directions, any change T = 0.2, repeats T = 0."""
    ang = np.arange(8) * np.pi / 4
    velocity = speed * np.stack([np.cos(ang), np.sin(ang)], 1)
    cost = np.full((8, 8), 0.2)
    np.fill_diagonal(cost, 0.0)
    return TransitionGraph.from_dense(cost), velocity


def test_cross_follows_segment_order():
    graph, velocity = compass_toy()
    # the third segment crosses the first at (200, 200)
    path = make_path([[100, 100], [300, 300], [300, 100], [100, 300]], (400, 400))
    r = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=200)
    seg = r.frames["segment"]
    assert r.finished and seg[0] == 0 and seg[-1] == 2
    assert np.all(np.diff(seg) >= 0) and set(seg.tolist()) == {0, 1, 2}
    p = np.stack([r.frames["x"], r.frames["y"]], 1)
    at_cross = np.linalg.norm(p - [200, 200], axis=1) < 10
    assert set(seg[at_cross].tolist()) == {0, 2}  # passed twice, once per segment
    assert r.frames["distance"].max() < 5.0


def test_threshold_select_matches_argpartition():
    rng = np.random.default_rng(3)
    for n, k in [(0, 5), (7, 3), (7, 10), (50_000, 1), (200_000, 5_000), (200_000, 199_000)]:
        c = rng.random(n)
        c[rng.random(n) < 0.1] = np.inf
        ties = np.round(c * 50) / 50  # many equal costs: ties go to lower indices
        for arr in (c, ties, np.sort(c)):
            got = select_threshold(arr, k)
            assert np.array_equal(got, select_argpartition(arr, k)), (n, k)
            finite = np.isfinite(arr)
            assert got.shape[0] == min(k, finite.sum())


def random_step(rng, n=40, nb=300):
    """A random scoring step: graph, velocities, path, beams; and the numpy
    twin's cost and finished flag of every candidate (beam-major, edge order)."""
    from videosprites.motion.beam_kernels import Step, by_cost

    dense = np.where(rng.random((n, n)) < 0.3, rng.random((n, n)), np.inf)
    dense[rng.random((n, n)) < 0.05] = 0.5  # ties of T within rows
    graph = TransitionGraph.from_dense(dense)
    indices, tcost = by_cost(graph.indptr, graph.indices, graph.cost.astype(float))
    assert all(np.all(np.diff(tcost[a:b]) >= 0) for a, b in zip(graph.indptr[:-1], graph.indptr[1:]))
    graph = TransitionGraph(graph.indptr, indices, tcost, graph.alive)
    velocity = rng.normal(0, 4, (n, 2))
    velocity[0] = 0.0  # still sample: neutral angle
    path = make_path(rng.uniform(0, 200, (6, 2)), (200, 200))
    bs = rng.integers(0, n, nb).astype(np.int32)
    bx, by = rng.uniform(0, 200, nb), rng.uniform(0, 200, nb)
    bseg = rng.integers(0, path.n_segments, nb).astype(np.int32)
    bcost = rng.random(nb)
    deg = np.diff(graph.indptr)[bs]
    offs = np.concatenate([[0], np.cumsum(deg)]).astype(np.int64)
    acost = heading_error(velocity[:, None], path.angles()[None])
    geom = np.ascontiguousarray(np.concatenate([path.starts.T, path.ends.T]))
    step = Step(bs, bx, by, bseg, bcost, offs, (graph.indptr, graph.indices, graph.cost, velocity, acost,
                                                geom, W1, W2, np.hypot(*velocity.T).max()))
    b = np.repeat(np.arange(nb), deg)
    e = np.concatenate([np.arange(graph.indptr[s], graph.indptr[s + 1]) for s in bs])
    j = graph.indices[e]
    _, _, seg, fin, d = advance(bx[b], by[b], bseg[b], velocity[j], path)
    return step, bcost[b] + graph.cost[e] + W1 * acost[j, seg] + W2 * d ** 2, fin, b


def test_numba_scoring_matches_numpy_twin():
    from videosprites.motion.beam_kernels import _compact, score

    step, want, fin, b = random_step(np.random.default_rng(5))
    assert fin.any() and (~fin).any()
    nb, n = step.sample.shape[0], step.offs[-1]
    for bound, chunks in ((np.inf, 1), (np.inf, 7), (np.median(want), 5)):
        out, at, count = np.empty(n), np.empty(n, np.int64), np.empty(chunks, np.int64)
        done, done_at = np.empty(nb), np.empty(nb, np.int64)
        score(step.sample, step.x, step.y, step.seg, step.cost, step.offs, *step.problem, bound, chunks,
              out, at, count, done, done_at)
        cost, idx = _compact(out, at, count, step.offs, chunks)
        kept = np.flatnonzero(~fin & (want <= bound))  # the fast path may differ by rounding only
        assert np.array_equal(idx, kept)
        np.testing.assert_allclose(cost, want[kept], rtol=1e-9, atol=1e-9)
        for q in range(nb):
            mine = np.where(fin & (b == q), want, np.inf)
            assert done[q] == pytest.approx(mine.min()) if np.isfinite(mine.min()) else done[q] == np.inf
            assert done_at[q] == (np.argmin(mine) if np.isfinite(mine.min()) else -1)


def test_bounded_cheapest_equals_the_reference_also_when_the_pilot_misses(monkeypatch):
    from videosprites.motion import beam_kernels

    step, want, fin, _ = random_step(np.random.default_rng(9), nb=3000)
    buffers = (np.empty(step.offs[-1]), np.empty(step.offs[-1], np.int64))
    ref = beam_kernels.cheapest(step, 500, 1, True, buffers)
    unfinished = np.flatnonzero(~fin)
    by_cost = unfinished[np.argsort(want[unfinished], kind="stable")]  # ties: lower index first
    assert np.array_equal(ref[0], np.sort(by_cost[:500]))
    for pilot in (None, 0.0):  # the pilot's bound, then one far too low: rescored unbounded
        if pilot is not None:
            monkeypatch.setattr(beam_kernels, "_pilot_bound", lambda *a: pilot)
        got = beam_kernels.cheapest(step, 500, 4, False, buffers)
        assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])
        assert np.array_equal(got[2], ref[2]) and np.array_equal(got[3], ref[3])


def test_pilot_bound_is_the_same_whatever_its_guess():
    """A guess above the pilot's rank-th cost only stops its beams early; one
    below it (too few pass) is scored again without it."""
    from videosprites.motion import beam_kernels

    step, want, _, _ = random_step(np.random.default_rng(13), nb=3000)
    buffers = (np.empty(step.offs[-1]), np.empty(step.offs[-1], np.int64))
    exact = beam_kernels._pilot_bound(step, 500, buffers)
    assert np.isfinite(exact) and np.quantile(want, 0.01) < exact < np.median(want)
    for guess in (0.0, np.quantile(want, 0.01), exact, np.nextafter(exact, 0), np.median(want), np.inf):
        assert beam_kernels._pilot_bound(step, 500, buffers, guess) == exact, guess


def test_fused_children_equal_owners_expand_and_the_revisit_test():
    """children (one numba pass) gives what owners + expand + the run
    history's revisit test give, on random picks of a random step."""
    from videosprites.motion.beam_kernels import children, expand, owners
    from videosprites.motion.revisit import RunHistory

    rng = np.random.default_rng(21)
    step, _, _, _ = random_step(rng, nb=400)
    indptr, indices, _, velocity, _, geom = step.problem[:6]
    pick = np.sort(rng.choice(step.offs[-1], 900, replace=False)).astype(np.int64)
    cost = rng.random(pick.shape[0])
    history = RunHistory.seed(step.sample, 5)
    for k in range(1, 4):  # a few frames of natural steps and jumps
        nxt = np.where(rng.random(step.sample.shape[0]) < 0.6, step.sample + 1,
                       rng.integers(0, 40, step.sample.shape[0])).astype(np.int32)
        history = history.advance(np.arange(step.sample.shape[0], dtype=np.int32), nxt, k)
    beam_of = owners(pick, step.offs)
    edge_of = indptr[step.sample[beam_of]] + pick - step.offs[beam_of]
    want = expand(pick, beam_of, edge_of, step.x, step.y, step.seg, indices, velocity, geom)
    shown = history.revisited(beam_of, want[0], 4)
    assert 0 < shown.mean() < 1
    for rho in (0.0, 0.7):
        got = children(pick, cost, step.offs, step.sample, step.x, step.y, step.seg, indptr, indices, velocity,
                       geom, (history.ptr, history.start, history.frame), 4, 5, rho)
        assert np.array_equal(got[0], beam_of)
        for a, b in zip(got[1:5], want):
            assert np.array_equal(a, b)
        assert np.array_equal(got[5], cost + rho * shown)


def test_search_selections_agree_on_random_graph():
    rng = np.random.default_rng(11)
    n = 300
    rows = np.repeat(np.arange(n), 8)
    graph = TransitionGraph.from_edges(np.r_[rows, np.arange(n)], np.r_[rng.integers(0, n, rows.size),
                                       (np.arange(n) + 1) % n], np.r_[rng.random(rows.size), np.zeros(n)], n=n)
    ang = np.cumsum(rng.normal(0, 0.3, n))
    velocity = 3 * np.stack([np.cos(ang), np.sin(ang)], 1)
    path = make_path([[20, 20], [180, 20], [180, 150], [60, 150]], (200, 200))
    a = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=500)
    b = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=500, selection="argpartition")
    assert np.array_equal(a.samples, b.samples) and a.cost == b.cost and a.finished
    again = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=500)
    assert np.array_equal(a.samples, again.samples)  # deterministic
    wide = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=2000)
    assert wide.cost <= a.cost + 1e-9  # a wider beam never does worse here
    for rho in (0.5, 3.0):  # with a revisit cost: fused pass and runs against the ring
        a = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=500, revisit=rho, window=30)
        b = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=500, revisit=rho, window=30,
                        selection="argpartition")
        assert np.array_equal(a.samples, b.samples) and a.cost == b.cost and a.finished


def test_step_limit_returns_partial_with_flag():
    graph, velocity = compass_toy(speed=0.01)  # far too slow to finish
    path = make_path([[10, 10], [390, 10]], (400, 400))
    assert default_max_steps(velocity, graph.alive, path) == int(4 * 380 / 0.1) + 100
    r = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=50, max_steps=30)
    assert not r.finished and r.stopped == "step limit" and len(r.samples) == 31
    assert r.frames["cost"].sum() == pytest.approx(r.cost)


def test_start_sample_and_bad_parameters():
    graph, velocity, path = corner_toy()
    r = beam_search(graph, velocity, path, w1=W1, w2=W2, start=0)
    assert r.samples[0] == 0 and r.finished
    for bad in (dict(beam=0), dict(beam=2.5), dict(w1=-1.0), dict(w2=np.nan), dict(max_steps=0),
                dict(start=99), dict(selection="sort")):
        kw = dict(w1=W1, w2=W2) | bad
        with pytest.raises(ParameterError):
            beam_search(graph, velocity, path, **kw)
    with pytest.raises(ParameterError, match="velocity"):
        beam_search(graph, velocity[:3], path, w1=W1, w2=W2)


def test_merge_keeps_cheapest_per_cell_like_a_dict():
    from videosprites.motion.beam_kernels import merge_keep as _merge_keep

    rng = np.random.default_rng(8)
    n = 5000
    sample, seg = rng.integers(0, 20, n).astype(np.int32), rng.integers(0, 3, n).astype(np.int32)
    x, y = rng.uniform(-5, 5, n), rng.uniform(0, 4, n)
    cost = np.round(rng.random(n), 2)  # ties: the earlier one is kept
    best = {}
    for i in range(n):
        key = (sample[i], seg[i], np.floor(x[i] / 0.5), np.floor(y[i] / 0.5))
        if key not in best or cost[i] < cost[best[key]]:
            best[key] = i
    want = np.zeros(n, bool)
    want[list(best.values())] = True
    assert np.array_equal(_merge_keep(sample, seg, x, y, cost, 0.5), want)


def test_plain_beam_without_merging_finds_the_same_known_best():
    graph, velocity, path = corner_toy()
    r = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=1000, merge=0.0)
    assert r.samples.tolist() == [6, 7, 8, 9, 10, 3, 4, 5, 11]
    with pytest.raises(ParameterError, match="merge"):
        beam_search(graph, velocity, path, w1=W1, w2=W2, merge=-1.0)


def cycle_toy():
    """A cheap 3-frame cycle 0→1→2→0 (T = 0.1 back) and, for T = 2, a way out
    into a long run 3…39 (39 → 3 closes it); everything moves right."""
    edges = {(0, 1): 0.0, (1, 2): 0.0, (2, 0): 0.1, (2, 3): 2.0, (39, 3): 0.1,
             **{(i, i + 1): 0.0 for i in range(3, 39)}}
    rows, cols = np.array(list(edges)).T
    graph = TransitionGraph.from_edges(rows, cols, np.array(list(edges.values())), n=40)
    return graph, np.tile(R, (40, 1)), make_path([[0, 0], [300, 0]], (400, 64))


def test_revisit_cost_leaves_a_cheap_cycle_for_new_footage():
    from videosprites.motion.quality import revisits

    graph, velocity, path = cycle_toy()
    plain = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=100, start=0)
    assert revisits(plain.samples, 60).sum() > 20  # the paper's eq. (1) replays the cycle
    rho = 1.0
    r = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=100, start=0, revisit=rho, window=60)
    assert r.finished and r.samples.tolist() == list(range(31))
    replayed = revisits(r.samples, 60).sum()
    assert replayed == 0 and r.cost == pytest.approx(r.frames["cost"].sum() + rho * replayed)
    short = beam_search(graph, velocity, path, w1=W1, w2=W2, beam=100, start=0, revisit=rho, window=2)
    assert short.samples.tolist() == plain.samples.tolist()  # a 3-cycle is not seen within 2 frames
    with pytest.raises(ParameterError, match="revisit"):
        beam_search(graph, velocity, path, w1=W1, w2=W2, revisit=-1.0)


def test_revisit_runs_match_the_numpy_ring_on_random_sequences():
    """Random beams (parents, natural steps, jumps, repeats) for 40 frames:
    the run history answers every revisit test like the ring of W samples."""
    from videosprites.motion.revisit import RingHistory, RunHistory

    rng = np.random.default_rng(5)
    for window in (1, 3, 17):
        sample = rng.integers(0, 60, 200).astype(np.int32)
        runs, ring = RunHistory.seed(sample, window), RingHistory.seed(sample, window)
        for step in range(1, 25):
            beam_of = np.sort(rng.integers(0, sample.shape[0], 300)).astype(np.int32)
            move = rng.choice([1, 0, -2, 5], beam_of.shape[0], p=[0.7, 0.1, 0.1, 0.1])
            child = np.where(rng.random(beam_of.shape[0]) < 0.1, rng.integers(0, 60, beam_of.shape[0]),
                             (sample[beam_of] + move) % 60).astype(np.int32)  # ids ≥ 0
            got, want = runs.revisited(beam_of, child, step), ring.revisited(beam_of, child, step)
            assert np.array_equal(got, want), (window, step)
            keep = np.sort(rng.choice(beam_of.shape[0], 200, replace=False))
            runs = runs.advance(beam_of[keep], child[keep], step)
            ring = ring.advance(beam_of[keep], child[keep], step)
            sample = child[keep]
        assert 0.05 < got.mean() < 0.95  # both answers occur
        assert np.diff(runs.ptr).max() <= window  # at most W runs kept per sequence


def test_run_history_of_a_shown_prefix_answers_like_the_ring_of_it():
    """RunHistory.of_shown (the optimiser's replanned tail starts after a shown
    prefix): the same revisit answers as a ring filled with that prefix."""
    from videosprites.motion.revisit import RingHistory, RunHistory

    rng = np.random.default_rng(8)
    for window, k0, m in ((1, 0, 1), (5, 3, 5), (17, 40, 12), (30, 7, 30)):
        start = int(rng.integers(0, 50))
        shown = np.where(rng.random(m) < 0.7, start + np.arange(m), rng.integers(0, 60, m)).astype(np.int32)
        ring = np.full((1, window), -1, np.int32)
        ring[0, (k0 + np.arange(m)) % window] = shown
        runs, ref = RunHistory.of_shown(shown, k0, window), RingHistory(ring)
        child = np.arange(0, 80, dtype=np.int32)
        beam_of = np.zeros(child.shape[0], np.int32)
        step = k0 + m
        assert np.array_equal(runs.revisited(beam_of, child, step), ref.revisited(beam_of, child, step))
        nxt = np.array([shown[-1] + 1], np.int32)  # one natural step more, then the test again
        runs, ref = runs.advance(beam_of[:1], nxt, step), ref.advance(beam_of[:1], nxt, step)
        assert np.array_equal(runs.revisited(beam_of, child, step + 1), ref.revisited(beam_of, child, step + 1))
