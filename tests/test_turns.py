"""Body axis from alpha moments and the turn of jumps (issue 11), on ellipses
of known orientation."""
from __future__ import annotations

import numpy as np
import pytest

from test_quality import ellipse, toy_library
from videosprites.motion.turns import (axis_angle, axis_difference, body_axes, edge_turns, jump_turns,
                                       library_graph)
from videosprites.similarity.graph import TransitionGraph, synthesis_graph


@pytest.mark.parametrize("angle", [0.0, 0.4, np.pi / 2, 2.5, np.pi + 0.3])
def test_axis_of_an_ellipse_is_its_orientation_modulo_pi(angle):
    got = axis_angle(ellipse(angle)[..., 3])  # y down: angle measured clockwise on screen
    assert axis_difference(got, angle) == pytest.approx(0.0, abs=0.05)  # a 32-px hard-edged ellipse
    assert axis_angle(np.zeros((5, 5))) == 0.0


def test_axis_difference_folds_into_a_quarter_turn():
    got = axis_difference(np.array([0.1, 3.0, 0.0, 1.0]), np.array([3.0, 0.1, np.pi / 2, 1.0]))
    np.testing.assert_allclose(got, [np.pi - 2.9, np.pi - 2.9, np.pi / 2, 0.0])


def test_turns_of_edges_and_jumps_against_the_known_headings():
    ang = np.r_[np.zeros(4), np.full(4, np.pi / 3)]  # run 0…3 east, run 4…7 at 60°
    lib = toy_library(np.stack([np.cos(ang), np.sin(ang)], 1), [0] * 4 + [1] * 4)
    axes = body_axes(lib)
    turns = edge_turns(axes, lib.has_next(), np.array([0, 0, 3, 5]), np.array([2, 5, 6, 7]))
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
