"""Body axis and heading from alpha moments and motion, and the turn of jumps
(issue 11), on ellipses of known orientation and head."""
from __future__ import annotations

import numpy as np
import pytest

from test_quality import S, ellipse, toy_library
from types import SimpleNamespace

from videosprites.motion.turns import (axis_angle, axis_moments, body_headings, edge_turns,
                                       heading_difference, jump_turns, library_graph, library_moments,
                                       orient_run)
from videosprites.similarity.graph import TransitionGraph, synthesis_graph


@pytest.mark.parametrize("angle", [0.0, 0.4, np.pi / 2, 2.5, np.pi + 0.3])
def test_axis_of_an_ellipse_is_its_orientation_modulo_pi(angle):
    got = axis_angle(ellipse(angle)[..., 3])  # y down: angle measured clockwise on screen
    d = np.mod(got - angle, np.pi)
    assert min(d, np.pi - d) == pytest.approx(0.0, abs=0.05)  # a 32-px hard-edged ellipse
    assert axis_angle(np.zeros((5, 5))) == 0.0


def test_heading_difference_folds_into_half_a_turn():
    got = heading_difference(np.array([0.1, 3.0, 0.0, 1.0, 6.2]), np.array([3.0, 0.1, np.pi / 2, 1.0, 0.1]))
    np.testing.assert_allclose(got, [2.9, 2.9, np.pi / 2, 0.0, 2 * np.pi - 6.1])


def fish(heading: float, size: int = 48) -> np.ndarray:
    """(size, size) uint8 alpha of a fish facing ``heading`` (x right, y down):
    an ellipse body (semi-axes 9, 4 px) and a thin tail (10 × 1.5 px) behind it."""
    yy, xx = np.mgrid[0:size, 0:size] - (size - 1) / 2
    u = xx * np.cos(heading) + yy * np.sin(heading)
    v = -xx * np.sin(heading) + yy * np.cos(heading)
    body = (u / 9) ** 2 + (v / 4) ** 2 <= 1
    tail = (u < -7) & (u > -19) & (np.abs(v) <= 1.5)
    return 255 * (body | tail).astype(np.uint8)


def test_library_moments_kernel_equals_axis_moments_on_random_crops():
    rng = np.random.default_rng(7)
    crops = [rng.integers(0, 256, (rng.integers(1, 40), rng.integers(1, 40), 4)).astype(np.uint8)
             for _ in range(30)]
    for c in crops[::3]:
        c[..., 3][rng.random(c.shape[:2]) < 0.6] = 0
    crops[4][..., 3] = 0  # an empty alpha: (0, 0)
    crops += [np.dstack([np.zeros((48, 48, 3), np.uint8), fish(h)]) for h in (0.3, 2.0, 4.0)]
    lib = SimpleNamespace(crops=np.concatenate([c.ravel() for c in crops]),
                          crop_offsets=np.r_[0, np.cumsum([c.size for c in crops])],
                          crop_shapes=np.array([c.shape[:2] for c in crops]))
    pick = rng.permutation(len(crops))
    got = library_moments(lib, pick)
    ref = np.array([axis_moments(crops[i][..., 3]) for i in pick])
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9)


def test_skew_is_negative_toward_the_head():
    for heading in (0.3, 2.0, 4.0):
        angle, skew = axis_moments(fish(heading))
        toward = np.cos(angle - heading) > 0  # the axis angle points at the head
        assert (skew < 0) == toward and abs(skew) > 0.3


@pytest.mark.parametrize("moving", [True, False])
def test_headings_of_a_turning_run_follow_the_known_head(moving):
    """A fish turning through a full circle (10° a frame): its headings are the
    truth modulo 2π, from its motion, or, standing still, from its tail."""
    truth = np.mod(np.radians(10.0) * np.arange(40) + 1.0, 2 * np.pi)
    mom = np.array([axis_moments(fish(h)) for h in truth])
    velocity = (2.0 if moving else 0.0) * np.stack([np.cos(truth), np.sin(truth)], 1)
    got = orient_run(mom[:, 0], mom[:, 1], velocity)
    assert heading_difference(got, truth).max() < 0.1
    backwards = orient_run(mom[:, 0], mom[:, 1], -velocity)  # motion wins over the tail when it moves
    assert heading_difference(backwards, truth).min() > np.pi - 0.1 if moving else \
        heading_difference(backwards, truth).max() < 0.1


def _look_reference(stack, axes, heads, velocity, pick, step):
    """Plain numpy/scipy: the reference look (mean premultiplied image of the
    sure samples turned to their heading) and (d_π − d_0)/(d_π + d_0) per pick,
    bilinear by ``scipy.ndimage.map_coordinates`` on every ``step``-th pixel."""
    from scipy import ndimage

    from videosprites.motion import turns

    side = stack.shape[1]
    mid = (side - 1) / 2
    grid = np.arange(0, side, step) - mid
    yy, xx = np.meshgrid(grid, grid, indexing="ij")

    def turned(k, angle):
        p = stack[k].astype(np.float64) / 255
        p[..., :3] *= p[..., 3:]
        c, s = np.cos(angle), np.sin(angle)
        u, v = c * xx - s * yy + mid, s * xx + c * yy + mid
        inside = (u >= 0) & (u <= side - 1) & (v >= 0) & (v <= side - 1)
        out = np.stack([ndimage.map_coordinates(p[..., ch], [v, u], order=1, mode="nearest") for ch in range(4)], -1)
        return out * inside[..., None]

    speed = np.hypot(*velocity.T)
    sure = np.flatnonzero((speed >= max(turns.LOOK_SPEED, np.median(speed)))
                          & (heading_difference(heads, np.arctan2(velocity[:, 1], velocity[:, 0])) < turns.LOOK_ALIGN))
    ref = np.mean([turned(k, heads[k]) for k in sure], axis=0)
    out = []
    for k in pick:
        d0 = ((turned(k, axes[k]) - ref) ** 2).sum()
        dpi = ((turned(k, axes[k] + np.pi) - ref) ** 2).sum()
        out.append((dpi - d0) / (dpi + d0))
    return np.array(out)


def test_look_evidence_kernel_equals_a_plain_reference_on_random_images():
    from videosprites.motion.turns import LOOK_STEP, look_evidence

    rng = np.random.default_rng(11)
    n = 40
    stack = rng.integers(0, 256, (n, 12, 12, 4), dtype=np.uint8)
    stack[..., :, :5, 3] //= 3  # a fainter end
    heads, axes = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, np.pi, n)
    velocity = 3 * np.stack([np.cos(heads), np.sin(heads)], 1) + rng.normal(0, 0.5, (n, 2))
    pick = rng.permutation(n)[:25]
    got = look_evidence(stack, axes, heads, velocity, pick)
    np.testing.assert_allclose(got, _look_reference(stack, axes, heads, velocity, pick, LOOK_STEP), atol=1e-9)
    assert np.abs(got).max() > 0.01
    assert (look_evidence(stack, axes, heads, np.zeros((n, 2)), pick) == 0).all()  # nobody moves: no reference


def test_a_run_drifting_toward_its_tail_end_faces_the_way_it_looks():
    """Run 0…29 walks east head first (its look is the reference); run 30…39
    faces east too but drifts south-west (135° from its head, 2.1 px/frame),
    as the mouse's centroid does when it turns: motion and skew alone say it
    faces west, its look says east."""
    velocity = np.r_[np.tile([3.0, 0.0], (30, 1)), np.tile([-1.5, 1.5], (10, 1))]
    lib = toy_library(velocity, [0] * 30 + [1] * 10)
    for i in range(lib.n):  # every sprite a fish facing east, tail west
        img = np.dstack([np.full((S, S, 3), (200, 80, 40), np.uint8), fish(0.0, S)])
        lib.stack[i] = img
        lib.crops[lib.crop_offsets[i]:lib.crop_offsets[i + 1]] = img.reshape(-1)
    mom = library_moments(lib, np.arange(lib.n))
    blind = orient_run(mom[30:, 0], mom[30:, 1], lib.velocity[30:])
    assert heading_difference(blind, np.pi).max() < 0.1  # the motion wins without the look
    heads = body_headings(lib)
    assert heading_difference(heads, 0.0).max() < 0.1


def test_a_jump_that_reverses_the_heading_turns_half_a_circle():
    """East-moving run 0…3, west-moving run 4…7: the same body axis, opposite
    heads; the jump 1 → 5 turns π (an axis modulo π would read it as 0)."""
    velocity = np.r_[np.tile([2.0, 0.0], (4, 1)), np.tile([-2.0, 0.0], (4, 1))]
    lib = toy_library(velocity, [0] * 4 + [1] * 4)
    heads = body_headings(lib)
    np.testing.assert_allclose(heading_difference(heads, np.r_[np.zeros(4), np.full(4, np.pi)]), 0, atol=0.05)
    np.testing.assert_allclose(jump_turns(lib, [0, 1, 5, 6]), [np.pi], atol=0.05)
    assert np.isnan(body_headings(lib, [5])[:4]).all()  # only the runs asked for


def test_turns_of_edges_and_jumps_against_the_known_headings():
    ang = np.r_[np.zeros(4), np.full(4, np.pi / 3)]  # run 0…3 east, run 4…7 at 60°
    lib = toy_library(np.stack([np.cos(ang), np.sin(ang)], 1), [0] * 4 + [1] * 4)
    heads = body_headings(lib)
    turns = edge_turns(heads, lib.has_next(), np.array([0, 0, 3, 5]), np.array([2, 5, 6, 7]))
    np.testing.assert_allclose(turns, [0, np.pi / 3, np.pi / 3, 0], atol=0.05)  # 3 ends its run
    np.testing.assert_allclose(jump_turns(lib, [0, 1, 5, 6, 2]), [np.pi / 3, np.pi / 3], atol=0.05)


def test_turn_cost_is_added_to_jumps_only():
    ang = np.r_[np.zeros(4), np.full(4, np.pi / 2)]
    lib = toy_library(np.stack([np.cos(ang), np.sin(ang)], 1), [0] * 8)
    dense = np.full((8, 8), np.inf)
    for i in range(7):
        dense[i, i + 1] = 0.0
    dense[7, 0] = dense[1, 6] = dense[6, 2] = 1.0  # 6→2 and 7→0 turn 90° (from 7, the run end)
    trained = TransitionGraph.from_dense(dense)
    plain = synthesis_graph(trained, lib.has_next())  # 1→6 lies in the band: not offered
    turned = library_graph(trained, lib, turn_cost=2.0)
    extra = turned.cost - plain.cost
    natural = turned.indices == np.repeat(np.arange(8), np.diff(turned.indptr)) + 1
    assert np.all(extra[natural] == 0)
    np.testing.assert_allclose(extra[~natural], 2.0 * trained.tau * np.pi / 2, rtol=0.03)
    assert turned.info["turn_cost"] == pytest.approx(2.0 * trained.tau)
