"""The SCA 2002 optimiser (issue 15, item 2): the script's cost terms, beam
search on them against brute force, replacement candidates against
enumeration, the re-integrated tail against a full recomputation, a cost that
never increases, and ``vsprite animate`` whose output ``vsprite render`` takes."""
from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

import hostile
from conftest import assert_clean_error
from videosprites.errors import ParameterError
from videosprites.motion.objective import Scale, parse_script
from videosprites.motion.replace import Edges, Replacer, candidates, objective_beam, optimise
from videosprites.motion.several import alpha_overlap, optimise_several
from videosprites.render.depth import depth_order
from videosprites.similarity.graph import TransitionGraph

SCALE = Scale(tau=1.0, body=20.0, speed=2.0)


@pytest.fixture(scope="module")
def clip_lib(synthetic_fish):
    from videosprites.library import SpriteLibrary

    return SpriteLibrary.load(synthetic_fish(300) / "sprites.h5", stack=False)


def toy_graph(n: int = 40, run: int = 8, jumps: int = 3, seed: int = 0) -> tuple[TransitionGraph, np.ndarray]:
    """Runs of ``run`` samples (natural edges i → i+1 inside a run) plus
    ``jumps`` random jumps out of every sample, random costs; (n, 2) random velocities."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        succ = set(rng.choice(n, jumps, replace=False).tolist()) - {i}
        if (i + 1) % run and i + 1 < n:
            succ.add(i + 1)
        rows.append(sorted(succ))
    indptr = np.r_[0, np.cumsum([len(r) for r in rows])].astype(np.int64)
    indices = np.concatenate([np.array(r, np.int32) for r in rows])
    cost = rng.uniform(0.1, 2.0, indices.size).astype(np.float32)
    nat = np.concatenate([[j == i + 1 for j in r] for i, r in enumerate(rows)])
    cost[nat] = 0.05
    graph = TransitionGraph(indptr, indices, cost, np.ones(n, bool), {"tau": 1.0})
    return graph, rng.normal(0, 2.0, (n, 2))


def script(frames: int = 30) -> dict:
    return {"frames": frames, "start": [50, 50], "terms": [
        {"type": "location", "at": [80, 40], "from": 0, "to": frames // 2, "weight": 1},
        {"type": "location", "at": [20, 90], "from": frames // 2, "weight": 2},
        {"type": "direction", "angle": 90, "weight": 0.5},
        {"type": "speed", "speed": 2.0, "from": 3, "to": 9},
        {"type": "avoid", "circle": [50, 70, 10]},
        {"type": "path", "points": [[50, 50], [90, 50], [90, 90]], "speed": 1.5, "weight": 0.5}]}


def valid(graph: TransitionGraph, samples: np.ndarray) -> bool:
    edges = Edges(graph)
    return bool(np.isfinite(edges.lookup(samples[:-1], samples[1:])).all())


def test_terms_against_hand_computed_values():
    obj = parse_script(script(10), scale=SCALE, canvas=(100, 100))
    k, p, v = np.array([0, 7]), np.array([[80.0, 40.0], [20.0, 70.0]]), np.array([[0.0, 3.0], [-3.0, 0.0]])
    loc1, loc2, direction, speed, avoid, path = (t.cost(k, p, v, SCALE) for t in obj.terms[:6])
    np.testing.assert_allclose(loc1, [0.0, 0.0])                      # window [0, 5)
    np.testing.assert_allclose(loc2, [0.0, 1.0])                      # window [5, 10); (20, 70) is 1 L from (20, 90)
    np.testing.assert_allclose(direction, [0.0, np.pi / 2])           # south vs west
    np.testing.assert_allclose(speed, [0.0, 0.25])                    # window [3, 9); ((3 − 2) / 2)² at frame 7
    np.testing.assert_allclose(avoid, [0.0, 0.0])                     # (20, 70) is 30 px from the centre
    assert obj.terms[4].cost(np.array([0]), np.array([[50.0, 66.0]]), v[:1], SCALE)[0] == pytest.approx(1 + 6 / 20)
    target7 = np.array([50 + 1.5 * 7, 50.0])                          # on the first leg at frame 7
    np.testing.assert_allclose(path, [(np.hypot(30, 10) / 20) ** 2, (np.linalg.norm(p[1] - target7) / 20) ** 2])


@pytest.mark.parametrize("bad, words", [
    ({"frames": 1, "terms": [{"type": "speed", "speed": 1}]}, "frames"),
    ({"frames": 10, "terms": []}, "terms"),
    ({"frames": 10, "terms": [{"type": "teleport"}]}, "type"),
    ({"frames": 10, "terms": [{"type": "location", "at": [1, "x"]}]}, "at"),
    ({"frames": 10, "terms": [{"type": "location", "at": [1, 2], "wieght": 3}]}, "unknown"),
    ({"frames": 10, "terms": [{"type": "avoid", "circle": [1, 2, 3], "box": [0, 0, 1, 1]}]}, "exactly one"),
    ({"frames": 10, "terms": [{"type": "speed", "speed": 1, "from": 5, "to": 5}]}, "from < to"),
    ({"frames": 10, "terms": [{"type": "path", "points": [[1, 1]]}]}, "two"),
    ({"frames": 10, "start": [float("nan"), 1], "terms": [{"type": "speed", "speed": 1}]}, "start"),
    ([1, 2], "object"),
])
def test_bad_scripts_are_refused_with_the_key_named(bad, words):
    with pytest.raises(ParameterError, match=words):
        parse_script(bad, scale=SCALE, canvas=(100, 100))


def test_beam_without_pruning_is_the_brute_force_optimum():
    graph, vel = toy_graph(n=9, run=3, jumps=2, seed=1)
    obj = parse_script(script(4), scale=SCALE, canvas=(100, 100))
    edges = Edges(graph)
    best = min((obj.costs(graph, vel, np.array(s)).sum(), s) for s in itertools.product(range(9), repeat=4)
               if np.isfinite(edges.lookup(np.array(s[:-1]), np.array(s[1:]))).all())
    got = objective_beam(graph, vel, obj, beam=10 ** 6, merge=0)
    assert obj.costs(graph, vel, got).sum() == pytest.approx(best[0])


def test_candidates_are_every_one_run_replacement_and_all_valid():
    graph, vel = toy_graph(seed=2)
    edges, rng = Edges(graph), np.random.default_rng(0)
    for u, w, m in [(3, 12, 4), (0, 20, 2), (9, None, 5), (17, 30, 1), (5, None, 12)]:
        cand = candidates(edges, u, w, m, rng)
        for row in cand:
            chain = np.r_[u, row] if w is None else np.r_[u, row, w]
            assert valid(graph, chain)
            assert np.count_nonzero(np.diff(row) != 1) <= 1   # at most two runs of footage
        one = {tuple(r) for r in cand if np.all(np.diff(r) == 1)}
        brute = {tuple(range(j, j + m)) for j in edges.successors(u)
                 if j + m <= graph.n and valid(graph, np.r_[u, np.arange(j, j + m), [] if w is None else [w]])
                 and all(np.isfinite(edges.lookup(i, i + 1)) for i in range(j, j + m - 1))}
        assert one == brute


def test_the_reintegrated_tail_costs_what_a_full_recomputation_says():
    graph, vel = toy_graph(n=30, run=6, jumps=8, seed=3)
    obj = parse_script(script(40), scale=SCALE, canvas=(100, 100))
    rep = Replacer(graph, vel, obj, objective_beam(graph, vel, obj, beam=50))
    rng = np.random.default_rng(1)
    checked = 0
    for a, m in [(1, 3), (5, 6), (20, 10), (30, 10), (12, 1), (8, 2), (25, 4), (35, 5)]:
        w = None if a + m == obj.frames else int(rep.samples[a + m])
        cand = candidates(rep.edges, int(rep.samples[a - 1]), w, m, rng)
        got = rep.evaluate(a, cand)
        for row, g in zip(cand, got):
            new = rep.samples.copy()
            new[a:a + m] = row
            assert g == pytest.approx(obj.costs(graph, vel, new)[a:].sum(), rel=1e-9)
            checked += 1
    assert checked > 20


def test_the_optimiser_never_increases_the_cost_and_beats_its_start():
    graph, vel = toy_graph(n=60, run=10, jumps=10, seed=4)
    obj = parse_script(script(80), scale=SCALE, canvas=(100, 100))
    start = objective_beam(graph, vel, obj, beam=3)
    ticks = iter(np.arange(0, 10_000) * 0.01)
    out = optimise(graph, vel, obj, start, seconds=3.0, seed=0, clock=lambda: next(ticks))  # 300 moves
    costs = [c for _, c in out.history]
    assert np.all(np.diff(costs) <= 1e-9) and out.accepted == len(costs) - 1 > 0
    assert out.cost == pytest.approx(obj.costs(graph, vel, out.samples).sum())
    assert out.cost < obj.costs(graph, vel, start).sum()
    assert valid(graph, out.samples) and out.samples.shape == (80,)


def test_cli_animate_writes_a_sequence_render_takes(tmp_path, cli):
    folder = hostile.project_copy(tmp_path / "P")
    spec = tmp_path / "script.json"
    spec.write_text(json.dumps({"frames": 60, "start": [80, 60], "terms": [
        {"type": "location", "at": [130, 30], "to": 30}, {"type": "location", "at": [30, 90], "from": 30},
        {"type": "path", "points": [[80, 60], [130, 30]], "weight": 1}]}))
    proc = cli("animate", str(folder), "--script", str(spec), "-o", str(tmp_path / "a.json"), "--time", "1",
               "--beam", "200")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "a.json").read_text())
    assert len(doc["frames"]) == 60 and doc["search"]["cost"] <= doc["search"]["beam_cost"]
    assert doc["path"] == [[80, 60], [130, 30]]
    proc = cli("render", str(folder), "--sequence", str(tmp_path / "a.json"), "-o", str(tmp_path / "a.mp4"), "-q")
    assert proc.returncode == 0, proc.stderr
    from videosprites.video import probe
    assert probe(tmp_path / "a.mp4").frames == 60
    bad = tmp_path / "bad.json"
    bad.write_text('{"frames": 60, "terms": [{"type": "location"}]}')
    assert_clean_error(cli("animate", str(folder), "--script", str(bad), "-o", str(tmp_path / "b.json")), "at")
    assert not (tmp_path / "b.json").exists()


def test_alpha_overlap_against_full_frame_masks(clip_lib):
    lib = clip_lib
    rng = np.random.default_rng(5)
    samples = [rng.integers(0, lib.n, 12), rng.integers(0, lib.n, 12)]
    positions = [rng.uniform(40, 120, (12, 2)), rng.uniform(40, 120, (12, 2))]
    got = alpha_overlap(lib, samples, positions)
    for k in range(12):
        masks = []
        for s, p in zip(samples, positions):
            m = np.zeros((400, 400), bool)
            crop = lib.crop(int(s[k]))[..., 3] > 0
            x0, y0 = np.round(p[k] - lib.centroid_in_crop(int(s[k]))).astype(int) + 100
            m[y0:y0 + crop.shape[0], x0:x0 + crop.shape[1]] = crop
            masks.append(m)
        assert got[k] == np.count_nonzero(masks[0] & masks[1])
    assert got.max() > 0 and (got == 0).any()


def test_sprite_discs_cover_every_alpha_pixel_and_hug_the_body(clip_lib):
    from videosprites.motion.several import sprite_discs

    offset, radius = sprite_discs(clip_lib)
    for i in range(0, clip_lib.n, 15):
        y, x = np.nonzero(clip_lib.crop(i)[..., 3])
        xy = np.stack([x, y], axis=1) - clip_lib.centroid_in_crop(i)
        gap = np.linalg.norm(xy[:, None] - offset[i][None], axis=-1) - radius[i][None]
        assert (gap.min(1) <= -1.0 + 1e-9).all()                       # every pixel inside a disc, 1 px in
        single = np.linalg.norm(xy, axis=1).max() + 1.0                  # the one disc about the centroid
        assert radius[i].max() < 0.8 * single


def test_two_sprites_crossing_paths_keep_apart_and_both_reach_their_goals():
    graph, vel = toy_graph(n=80, run=10, jumps=12, seed=6)
    discs = (np.zeros((graph.n, 1, 2)), np.full((graph.n, 1), 6.0))   # one disc of 6 px about the centroid
    goals = (([20, 50], [80, 50]), ([80, 50], [20, 50]))
    objs = [parse_script({"frames": 60, "start": a, "terms": [{"type": "location", "at": b, "from": 40}]},
                         scale=SCALE, canvas=(100, 100)) for a, b in goals]
    ticks = iter(np.arange(0, 10_000) * 0.01)
    seqs = optimise_several(graph, vel, discs, objs, seconds=4.0, beam=400, clock=lambda: next(ticks))
    pos = [o.positions(vel, s) for o, s in zip(objs, seqs)]
    assert np.linalg.norm(pos[0] - pos[1], axis=1).min() >= 12.0       # the discs never meet
    for p, (a, b) in zip(pos, goals):
        assert np.linalg.norm(p[40:] - b, axis=1).mean() < 0.3 * np.linalg.norm(np.subtract(a, b))


def test_two_sprites_crossing_paths_never_overlap_and_render_in_depth_order(tmp_path, cli):
    folder = hostile.project_copy(tmp_path / "P")
    goals = (([30, 50], [130, 70]), ([130, 70], [30, 50]))
    two = [{"frames": 90, "start": a, "terms": [{"type": "location", "at": b, "from": 60}]} for a, b in goals]
    spec = tmp_path / "two.json"
    spec.write_text(json.dumps({"sprites": two}))
    proc = cli("animate", str(folder), "--script", str(spec), "-o", str(tmp_path / "two.out.json"),
               "--time", "2", "--beam", "300")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "two.out.json").read_text())
    assert doc["overlap"] == {"frames": 0, "max_pixels": 0} and len(doc["sprites"]) == 2
    proc = cli("render", str(folder), "--sequence", str(tmp_path / "two.out.json"), "-o", str(tmp_path / "two.mp4"), "-q")
    assert proc.returncode == 0, proc.stderr
    from videosprites.video import probe
    assert probe(tmp_path / "two.mp4").frames == 90


def test_depth_order_draws_the_lower_sprite_last():
    positions = [np.array([[0.0, 50.0]]), np.array([[0.0, 10.0]]), np.array([[5.0, 50.0]])]
    assert depth_order(positions, 0) == [1, 0, 2]
