"""Path measures, body length from alpha moments and jump visibility on
hand-built libraries with known answers."""
from __future__ import annotations

import numpy as np
import pytest

from videosprites.library import SpriteLibrary
from videosprites.motion.path import make_path
from videosprites.motion.steps import natural_steps
from videosprites.motion.quality import (aligned_l2, back_steps, body_length, frozen_lengths, jump_visibility,
                                  loop_frames, major_axis_lengths, naturalness,
                                  naturalness_warnings, path_measures, pose_jumps, progress, revisit_window,
                                  revisits)

S = 32  # analysis canvas
SCALE = 0.5  # analysis px per source px


def ellipse(angle: float, a: float = 8.0, b: float = 3.0, colour=(200, 80, 40)) -> np.ndarray:
    """(S, S, 4) uint8 hard-alpha ellipse with semi-axes a, b (analysis px) at ``angle``."""
    yy, xx = np.mgrid[0:S, 0:S] - (S - 1) / 2
    u = xx * np.cos(angle) + yy * np.sin(angle)
    v = -xx * np.sin(angle) + yy * np.cos(angle)
    img = np.zeros((S, S, 4), np.uint8)
    inside = (u / a) ** 2 + (v / b) ** 2 <= 1
    img[inside] = (*colour, 255)
    return img


def toy_library(velocity: np.ndarray, run: np.ndarray, *, size=(200, 200)) -> SpriteLibrary:
    """Samples whose sprite is an ellipse along their velocity; ``run`` ids make
    consecutive samples of a run natural successors. Body length 2a / SCALE = 32 px."""
    velocity = np.asarray(velocity, np.float64)
    n = velocity.shape[0]
    stack = np.stack([ellipse(np.arctan2(v[1], v[0])) for v in velocity])
    frame = np.arange(n, dtype=np.int32)
    position = np.tile(np.array(size, float) / 2, (n, 1))
    return SpriteLibrary(
        crops=stack.reshape(-1).copy(), crop_offsets=np.arange(n + 1, dtype=np.int64) * S * S * 4,
        crop_shapes=np.full((n, 2), S, np.int32), crop_origin=(position - S / 2).astype(np.int32),
        frame=frame, position=position, velocity=velocity,
        area=stack[..., 3].sum(axis=(1, 2)) / 255.0, run=np.asarray(run, np.int32),
        background=np.full((size[1], size[0], 3), 90, np.uint8), stack=stack, stack_scale=SCALE,
        fps=30.0, source={"width": size[0], "height": size[1], "frames": n})


def test_major_axis_is_full_ellipse_length():
    stack = np.stack([ellipse(0.0), ellipse(np.pi / 3, a=10, b=4), np.zeros((S, S, 4), np.uint8)])
    got = major_axis_lengths(stack, 1.0)
    assert got[0] == pytest.approx(16.0, rel=0.03) and got[1] == pytest.approx(20.0, rel=0.03)
    assert got[2] == 0.0
    lib = toy_library(np.array([[1.0, 0], [0, 1.0], [1.0, 1.0]]), [0, 0, 0])
    assert body_length(lib) == pytest.approx(2 * 8 / SCALE, rel=0.03)


def test_jump_visibility_known_share():
    ang = np.r_[np.linspace(0, 0.3, 5), np.linspace(2.0, 2.3, 5)]  # two runs, small steps inside
    lib = toy_library(np.stack([np.cos(ang), np.sin(ang)], 1), [0] * 5 + [1] * 5)
    seq = np.array([0, 1, 2, 1, 2, 3, 7, 8])  # jumps 2→1 (similar) and 3→7 (very different)
    assert natural_steps(lib, seq).tolist() == [True, True, False, True, True, False, True]
    v = jump_visibility(lib, seq)
    assert v["jumps"] == 2 and v["visible"] == 1 and v["share"] == 0.5
    natural = aligned_l2(lib.stack, np.r_[0:4, 5:9], np.r_[1:5, 6:10])
    assert v["threshold"] == pytest.approx(np.percentile(natural, 95))
    assert v["l2"][0] <= v["threshold"] < v["l2"][1]
    assert jump_visibility(lib, np.arange(5))["share"] == 0.0  # no jumps


def test_aligned_l2_matches_direct_formula():
    rng = np.random.default_rng(0)
    stack = rng.integers(0, 256, (6, 8, 8, 4), dtype=np.uint8)
    f = stack.astype(np.float64) / 255
    pre = np.concatenate([f[..., :3] * f[..., 3:], f[..., 3:]], axis=-1)
    want = np.sqrt(((pre[[0, 2]] - pre[[5, 1]]) ** 2).mean(axis=(1, 2, 3)))
    np.testing.assert_allclose(aligned_l2(stack, [0, 2], [5, 1]), want, rtol=1e-5)


def test_path_measures_in_body_lengths():
    lib = toy_library(np.array([[4.0, 0], [4.0, 0], [0.0, 0.0]]), [0, 0, 0])
    path = make_path([[0, 100], [100, 100]], (200, 200))
    frames = {"sample": np.array([0, 1, 2, 0]), "distance": np.array([0.0, 8.0, 16.0, 4.0]),
              "angle": np.array([0.0, 0.5, np.pi / 2, 0.1]), "T": np.array([0.0, 0.0, 0.0, 2.5]),
              "x": np.array([4.0, 8, 8, 12]), "y": np.full(4, 100.0), "segment": np.zeros(4, int)}
    m = path_measures(lib, path, frames, finished=True)
    assert m["max_deviation_bl"] == pytest.approx(16 / 32, rel=0.03)
    assert m["mean_deviation_bl"] == pytest.approx(7 / 32, rel=0.03)
    assert m["heading_error_deg"] == pytest.approx(np.degrees(0.6 / 3), abs=1e-3)  # still sample 2 left out
    assert m["non_natural"] == 1 and m["non_natural_T"] == [2.5]
    assert m["frames"] == 4 and m["finished"] and m["path_length_px"] == 100 and m["progress"] == 1.0
    assert m["back_step_share"] == pytest.approx(1 / 3, abs=1e-4) and m["mean_natural_run"] == 2.0  # 2 → 0
    assert progress(path, np.c_[frames["x"], frames["y"]], frames["segment"], finished=False) == 0.12


def test_progress_counts_finished_segments():
    path = make_path([[0, 0], [100, 0], [100, 50]], (200, 200))
    assert progress(path, np.array([[90.0, 20.0]]), np.array([1]), finished=False) == pytest.approx(120 / 150)
    assert progress(path, np.array([[-5.0, 0.0]]), np.array([0]), finished=False) == 0.0


def test_frozen_stretches_and_short_loops():
    assert frozen_lengths([3, 3, 3, 4, 5, 5]).tolist() == [3, 1, 2]
    cycle = [0, 1, 2] * 4 + list(range(10, 30))  # i → i+1 → i+2 → i, then 20 distinct frames
    got = loop_frames(cycle)
    assert got[:12].all() and not got[12:].any()  # only the first window shows ≤ 3 samples
    assert not loop_frames(np.arange(40)).any()
    assert loop_frames([7] * 5).all()  # shorter than a window: one window
    assert loop_frames([0, 1, 2, 3] * 6, distinct=3).sum() == 0  # a 4-frame cycle is not a short loop


def test_back_steps_stay_within_a_run():
    lib = toy_library(np.full((8, 2), 4.0), [0] * 6 + [1] * 2)     # runs 0…5 and 6…7
    steps = back_steps(lib, [0, 1, 1, 2, 1, 4, 0, 6, 5, 7, 6])
    # 1→1 repeat, 2→1 back 1, 4→0 back 4, 6→5 changes runs, 7→6 back 1
    assert steps.tolist() == [False, False, False, True, False, False, False, False, False, True]


def test_naturalness_of_a_degenerate_and_a_natural_sequence():
    lib = toy_library(np.full((40, 2), 4.0), [0] * 40)
    frozen = naturalness(lib, [5] * 30)
    assert frozen["repeated_share"] == 1.0 and frozen["longest_frozen"] == 30
    assert frozen["loop_frame_share"] == 1.0 and frozen["distinct_samples"] == 1
    loop = naturalness(lib, [0, 1, 2] * 10)  # every step 2→0 goes back two frames
    assert loop["back_step_share"] == pytest.approx(9 / 29, abs=1e-4) and loop["loop_frame_share"] == 1.0
    assert loop["mean_natural_run"] == pytest.approx(30 / 10)
    good = naturalness(lib, list(range(0, 20)) + list(range(30, 40)))  # one jump forward 10 frames
    assert good == {"repeated_share": 0.0, "longest_frozen": 1, "loop_frame_share": 0.0,
                    "back_step_share": 0.0, "mean_natural_run": 15.0, "jumps": 1, "revisit_share": 0.0,
                    "turning_jump_share": 0.0,
                    "distinct_samples": 30}
    assert naturalness_warnings(good) == []
    assert len(naturalness_warnings(frozen)) == 4 and len(naturalness_warnings(loop)) == 3
    replay = naturalness(lib, list(range(0, 20)) + list(range(5, 25)))  # back 15 frames: 5…19 again
    assert replay["revisit_share"] == pytest.approx(15 / 40) and replay["loop_frame_share"] == 0.0
    assert any("replays" in w for w in naturalness_warnings(replay))


def test_revisits_see_long_cycles_that_short_loops_miss():
    cycle = list(range(10, 16)) * 4  # a 6-frame cycle shown 4 times (the steering sheet's 1247–1252)
    assert not loop_frames(cycle).any()  # 6 distinct samples in every window of 12: invisible there
    assert revisits(cycle, 60).tolist() == [False] * 6 + [True] * 18
    assert not revisits(cycle, 5).any()  # each sample comes back after 6 frames
    samples = np.random.default_rng(0).integers(0, 30, 200)
    for window in (1, 7, 40):  # against the definition, frame by frame
        want = [samples[k] in samples[max(k - window, 0):k] for k in range(200)]
        assert revisits(samples, window).tolist() == want
    assert revisit_window(toy_library(np.zeros((2, 2)), [0, 0])) == 150  # 5 s at 30 fps


def test_pose_jumps_use_the_truth_label_definition():
    from videosprites.similarity.labels import PoseTolerance

    lib = toy_library(np.full((8, 2), 4.0), [0] * 4 + [1] * 4)
    pose = {"frame": np.arange(8), "speed": np.full(8, 2.0),
            "heading": np.r_[0.0, 0.1, 0.2, 0.3, 0.0, 0.1, 0.2, 2.0],
            "phase": np.r_[0.0, 0.5, 1.0, 1.5, 0.0, 0.5, 1.0, 1.5]}
    # 1→6: pose(1)≈pose(5), pose(2)≈pose(6): fine; 6→2: pose(7) heads 2.0 rad, not ≈ pose(2);
    # 2→3 natural; 3→0: no 4 in run 0, 3 stands in, phase 1.5 vs 0 jumps
    got = pose_jumps(lib, pose, [0, 1, 6, 2, 3, 0], tol=PoseTolerance())
    assert got.tolist() == [False, False, True, False, True]
