"""The revisit, arrive and inside terms of the SCA 2002 objective (issue 15):
hand-computed values, the revisit kernel of the optimiser against its numpy
twin, and the optimiser replaying less with the revisit term than without."""
from __future__ import annotations

import numpy as np
import pytest

from test_animate import SCALE, script, toy_graph

from videosprites.errors import ParameterError
from videosprites.motion.objective import parse_script
from videosprites.motion.quality import revisits
from videosprites.motion.replace import Replacer, candidates, objective_beam, optimise
from videosprites.motion.replay import stretch_revisits, stretch_revisits_numpy


def test_stretch_revisits_against_the_numpy_twin_on_random_rows():
    rng = np.random.default_rng(0)
    for p, m, q, window, n in [(0, 5, 0, 3, 4), (6, 9, 6, 6, 10), (3, 20, 1, 8, 30), (10, 1, 10, 10, 40)]:
        before, after = rng.integers(0, n, p), rng.integers(0, n, q)
        rows = rng.integers(0, n, (50, m))
        got = stretch_revisits(before, rows, after, window, n)
        np.testing.assert_array_equal(got, stretch_revisits_numpy(before, rows, after, window))
        assert got.any() and not got.all()


def test_implied_inside_and_revisit_terms_and_their_costs():
    obj = parse_script({"frames": 10, "start": [50, 50], "terms": [{"type": "speed", "speed": 1}]},
                       scale=SCALE, canvas=(100, 100))
    assert [t.kind for t in obj.terms] == ["speed", "inside", "revisit"]
    inside = obj.terms[1]
    np.testing.assert_allclose(inside.data["box"], [10, 10, 90, 90])          # half a body length in
    p = np.array([[50.0, 50.0], [0.0, 50.0], [95.0, 96.0]])
    np.testing.assert_allclose(inside.cost(np.zeros(3, int), p, p, SCALE),
                               [0.0, 1 + 10 / 20, 1 + np.hypot(5, 6) / 20])
    assert obj.replay == (3.0, SCALE.window, 0, 10)                           # ρ = 3 τ, 5 s by default
    s = np.array([1, 2, 1, 3, 3, 4, 2, 5, 6, 1])
    np.testing.assert_allclose(obj.replay_costs(s), 3.0 * revisits(s, SCALE.window))
    off = parse_script({"frames": 10, "terms": [{"type": "revisit", "weight": 0}, {"type": "inside", "weight": 0,
                                                                                  "box": [0, 0, 5, 5]}]},
                       scale=SCALE, canvas=(100, 100))
    assert off.replay is None and len(off.terms) == 2
    short = parse_script({"frames": 10, "terms": [{"type": "revisit", "window": 2, "from": 5}]},
                         scale=SCALE, canvas=(100, 100))
    np.testing.assert_allclose(short.replay_costs(s), [0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(short.replay_costs(np.array([1, 1, 1, 1, 1, 1, 2, 1, 3, 3])),
                               3.0 * np.array([0, 0, 0, 0, 0, 1, 0, 1, 0, 1]))


def test_arrive_defaults_to_the_end_of_the_path_and_the_frame_its_target_gets_there():
    doc = {"frames": 50, "terms": [{"type": "path", "points": [[0, 0], [30, 0], [30, 40]], "speed": 2, "from": 3},
                                   {"type": "arrive"}]}
    arrive = parse_script(doc, scale=SCALE, canvas=(100, 100)).terms[1]
    np.testing.assert_allclose(arrive.data["at"], [30, 40])
    assert (arrive.start, arrive.stop) == (3 + 35, 50)                        # 70 px at 2 px/frame
    k, p = np.array([37, 38, 49]), np.array([[30.0, 40.0], [30.0, 60.0], [50.0, 40.0]])
    np.testing.assert_allclose(arrive.cost(k, p, p, SCALE), [0.0, 1.0, 1.0])
    doc["terms"][1] = {"type": "arrive", "at": [10, 10], "from": 5}
    arrive = parse_script(doc, scale=SCALE, canvas=(100, 100)).terms[1]
    assert arrive.start == 5 and list(arrive.data["at"]) == [10, 10]


@pytest.mark.parametrize("bad, words", [
    ({"frames": 10, "terms": [{"type": "arrive"}]}, "needs \"at\""),
    ({"frames": 10, "terms": [{"type": "revisit", "window": 2.5}]}, "whole number"),
    ({"frames": 10, "terms": [{"type": "revisit", "window": 0}]}, "whole number"),
    ({"frames": 10, "terms": [{"type": "inside", "box": [0, 0, 1]}]}, "box"),
])
def test_bad_new_terms_are_refused_with_the_key_named(bad, words):
    with pytest.raises(ParameterError, match=words):
        parse_script(bad, scale=SCALE, canvas=(100, 100))


@pytest.mark.parametrize("window", [3, 12])
def test_a_replacement_costs_what_a_full_recomputation_says_with_a_short_revisit_window(window):
    graph, vel = toy_graph(n=30, run=6, jumps=8, seed=3)
    doc = script(40)
    doc["terms"].append({"type": "revisit", "window": window, "weight": 5, "from": 4})
    obj = parse_script(doc, scale=SCALE, canvas=(100, 100))
    rep = Replacer(graph, vel, obj, objective_beam(graph, vel, obj, beam=50))
    rng = np.random.default_rng(1)
    for a, m in [(1, 3), (5, 6), (20, 10), (30, 10), (12, 1), (25, 4), (35, 5)]:
        w = None if a + m == obj.frames else int(rep.samples[a + m])
        cand = candidates(rep.edges, int(rep.samples[a - 1]), w, m, rng)
        for row, got in zip(cand, rep.evaluate(a, cand)):
            new = rep.samples.copy()
            new[a:a + m] = row
            assert got == pytest.approx(obj.costs(graph, vel, new)[a:].sum(), rel=1e-9)


def test_the_revisit_term_makes_the_optimiser_replay_less():
    """Standing at one place is cheapest as a short cycle of footage; with
    the revisit term the optimiser shows other samples instead."""
    graph, vel = toy_graph(n=60, run=10, jumps=10, seed=4)
    vel = vel * 0.2
    shares = []
    for weight in (0.0, 20.0):
        obj = parse_script({"frames": 60, "start": [50, 50], "terms": [
            {"type": "location", "at": [50, 50]}, {"type": "revisit", "weight": weight, "window": 30}]},
            scale=SCALE, canvas=(100, 100))
        ticks = iter(np.arange(0, 10_000) * 0.01)
        out = optimise(graph, vel, obj, objective_beam(graph, vel, obj, beam=20), seconds=0.3,
                       clock=lambda: next(ticks))
        shares.append(revisits(out.samples, 30).mean())
    assert shares[1] < 0.5 * shares[0]


def test_the_apart_term_pays_only_where_two_discs_overlap_by_their_depth():
    from videosprites.motion.several import with_apart

    offset = np.array([[[-10.0, 0.0], [10.0, 0.0]], [[0.0, -10.0], [0.0, 10.0]]])   # sample 0 lies along x, 1 along y
    radius = np.full((2, 2), 5.0)
    obj = parse_script({"frames": 3, "terms": [{"type": "speed", "speed": 0}]}, scale=SCALE, canvas=(100, 100))
    other = (np.array([[50.0, 50.0]] * 3), np.array([1, 1, 1]))                   # sprite t shows 1 at (50, 50)
    term = with_apart(obj, [other], (offset, radius)).terms[-1]
    k = np.array([0, 1, 2])
    p = np.array([[75.0, 50.0], [50.0, 30.0], [50.0, 75.0]])                      # ours shows 0 there
    got = term.cost(k, p, np.zeros((3, 2)), SCALE, np.array([0, 0, 0]))
    # discs 18.0, 14.1 and 18.0 px apart centre to centre (10 px would touch)
    np.testing.assert_allclose(got, [0.0, 0.0, 0.0])
    p = np.array([[62.0, 45.0], [50.0, 24.0], [60.0, 50.0]])
    got = term.cost(k, p, np.zeros((3, 2)), SCALE, np.array([0, 1, 1]))
    # frame 0: our (52, 45) vs their (50, 40); frame 1: our (50, 34) vs their (50, 40); frame 2: touching
    np.testing.assert_allclose(got, [1 + (10 - np.hypot(2, 5)) / 20, 1 + 4 / 20, 0.0])
