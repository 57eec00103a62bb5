"""Eased turns (ours): a jump that turns the body round is drawn as a turn over
a few frames, not as a snap.

A jump a → b whose heading turns more than ``turns.BLEND_MAX_TURN`` is cut,
not cross-faded (:mod:`videosprites.render.blend`: two sprites pointing
different ways mixed read as two animals). Drawn as it is, the body snaps
round in one frame: on the mouse maze every corner showed it (a 50–100° pop,
18–24 % of the jumps). For footage filmed from above, a sprite turned about
its centroid is still a plausible view of the animal, so the renderer turns
the new footage back toward the heading the old one had and unwinds the
offset over N frames: at the m-th frame after the jump (m = 1 … N) the sprite
is drawn turned by E·(1 − m / (N + 1)), with E = R − Δ, Δ the jump's signed
heading change (from a + 1, what the footage would have shown, to b) and R the
offset of the frame before the jump (0 unless a turn is still unwinding). The
shown heading therefore changes by (Δ − R)/(N + 1) at the jump and by E/(N + 1)
on each of the next N frames, on top of the footage's own motion; N = 0 draws
every sprite as filmed. The sequence, positions and velocities are unchanged:
the sprite turns on the spot at its centroid, where the path puts it.

Which way round: a heading is an end of the body axis
(:func:`videosprites.motion.turns.orient_run`), and one on the wrong end makes
the sprite spin half round the wrong way (the maze's first corner, before the
headings read the look: estimated +100°, seen −80°). So Δ is checked on the
images: both analysis images turned to their headings
(:func:`videosprites.similarity.align.turned_to_x`), b is compared with
a + 1 as it is and turned by π (premultiplied L2, :func:`flipped_jumps`), and
where the turned one matches better Δ becomes Δ ∓ π, the same turn the other
way round. On the mouse this reverses 6 % of the turning edges of the
steering graph (39 % with headings from motion and skew alone).

Like the cross-fade, the plan only looks back, so the web player (which cannot
know the next jump) does exactly the same. Side views (a fish filmed through a
tank wall) must not be turned: a turn there is a mirror image, not a rotation;
render them with N = 0.
"""
from __future__ import annotations

import numba
import numpy as np

from ..motion.quality import _premultiplied
from ..motion.steps import natural_steps
from ..motion.turns import BLEND_MAX_TURN, body_headings, heading_change, heading_difference, jump_samples
from ..similarity.align import turned_to_x
from .blend import check_frames, edge_jumps

#: Default number of frames over which a turning jump unwinds (render
#: ``--ease``, steering sessions and the web player): at 30 fps a 90° corner
#: turns in 5 steps of 18° over 1/6 s, about the time a mouse takes to turn
#: round on the spot; chosen on the mouse maze by eye (docs/how-it-works.md,
#: "Eased turns").
DEFAULT_EASE = 4


def ease_plan(lib, samples: np.ndarray, frames: int, *, max_turn: float = BLEND_MAX_TURN,
              heads: np.ndarray | None = None) -> np.ndarray:
    """(L,) float64 turn (radians, x right, y down: positive turns x toward y)
    of the sprite drawn at each output frame of ``samples``, as the module
    docstring says: after each jump whose heading (:func:`videosprites.motion.turns.body_headings`)
    changes by more than ``max_turn``, the offset that unwinds over ``frames``
    frames (the turn checked on the images, :func:`flipped_jumps`: ``lib``
    needs its analysis stack). ``heads`` : (N,) headings of the library's
    samples (default: the runs these jumps involve). 0 everywhere with
    ``frames`` = 0 or no such jump.

    Examples
    --------
    A 90° turn at the jump after frame 1, unwound over 2 frames:

    >>> from types import SimpleNamespace
    >>> lib = SimpleNamespace(has_next=lambda: np.array([True, True, False, True, True, False]),
    ...                       n=6, stack=np.zeros((6, 4, 4, 4), np.uint8))
    >>> heads = np.array([0, 0, 0, np.pi / 2, np.pi / 2, np.pi / 2])
    >>> np.round(np.degrees(ease_plan(lib, [0, 1, 3, 4, 5], 2, heads=heads)), 6).tolist()
    [0.0, 0.0, -60.0, -30.0, 0.0]
    """
    frames = check_frames(frames, "--ease")
    samples = np.asarray(samples, np.int64)
    spin = np.zeros(samples.shape[0])
    if frames == 0 or samples.shape[0] < 2:
        return spin
    if lib.stack.shape[0] != lib.n:
        raise ValueError("easing turns needs the analysis stack: load the library with stack=True")
    k = np.flatnonzero(~natural_steps(lib, samples))
    would, to = jump_samples(lib, samples)
    if heads is None:
        heads = body_headings(lib, np.r_[would, to])
    turning = heading_difference(heads[would], heads[to]) > max_turn
    turn = jump_turns(lib.stack, heads, would[turning], to[turning])
    start = dict(zip(k[turning].tolist(), turn.tolist()))
    full, m = 0.0, frames + 1
    for f in range(1, samples.shape[0]):
        if f - 1 in start:  # the jump between frames f − 1 and f
            full, m = spin[f - 1] - start[f - 1], 0
        m += 1
        spin[f] = full * (1 - m / (frames + 1)) if m <= frames else 0.0
    return spin


def jump_turns(stack: np.ndarray, heads: np.ndarray, would: np.ndarray, to: np.ndarray) -> np.ndarray:
    """(J,) float64 signed turn (radians, [−π, π)) of each jump from ``would``
    (a + 1) to ``to`` (b), (J,) int: the heading change
    (:func:`videosprites.motion.turns.heading_change` of ``heads`` (N,)),
    ∓ π where :func:`flipped_jumps` finds b the other way round."""
    turn = heading_change(heads[would], heads[to])
    return np.where(flipped_jumps(stack, heads, would, to), turn - np.pi * np.sign(turn), turn)



def edge_flips(lib, graph, heads: np.ndarray) -> np.ndarray:
    """(E,) bool per edge i → j of ``graph``: a jump that turns the heading
    (``heads`` (N,)) by more than ``turns.BLEND_MAX_TURN`` from the sample the
    footage would show (:func:`videosprites.render.blend.edge_jumps`) to j and
    that :func:`flipped_jumps` reverses; the web player reads it per edge to
    ease as :func:`ease_plan` does (``lib`` with its analysis stack)."""
    would, jump = edge_jumps(lib, graph)
    turning = jump & (heading_difference(heads[would], heads[graph.indices]) > BLEND_MAX_TURN)
    out = np.zeros(graph.n_edges, np.bool_)
    out[turning] = flipped_jumps(lib.stack, heads, would[turning], graph.indices[turning])
    return out

def flipped_jumps(stack: np.ndarray, heads: np.ndarray, would: np.ndarray, to: np.ndarray) -> np.ndarray:
    """(J,) bool: sprite b (``to``) turned to the heading of a + 1 (``would``)
    matches it worse than turned a further π, i.e. one of the two headings is
    the wrong end of its body axis. Both analysis images ((N, S, S, 4) uint8
    ``stack``) are turned so their heading (``heads`` (N,)) points along +x
    (:func:`videosprites.similarity.align.turned_to_x`); b turned by π is the
    same image reversed in both axes, exactly. Premultiplied L2 in [0, 1]."""
    would, to = np.asarray(would, np.int64), np.asarray(to, np.int64)
    out = np.zeros(would.shape[0], np.bool_)
    if would.size:
        idx, inverse = np.unique(np.r_[would, to], return_inverse=True)
        images = turned_to_x(stack[idx], heads[idx], np.arange(idx.size))
        _flip_kernel(images, inverse[:would.size], inverse[would.size:], out)
    return out


@numba.njit(cache=True)
def _flip_kernel(images, a, b, out):  # pragma: no cover - numba
    """out[p] = premultiplied Σ(A − B_π)² < Σ(A − B)² for A = images[a[p]],
    B = images[b[p]], B_π = B reversed in rows and columns (turned by π)."""
    side = images.shape[1]
    for p in range(a.shape[0]):
        same = turned = 0.0
        for r in range(side):
            for c in range(side):
                wa = images[a[p], r, c, 3] / 255.0
                wb = images[b[p], r, c, 3] / 255.0
                wt = images[b[p], side - 1 - r, side - 1 - c, 3] / 255.0
                same += (wa - wb) ** 2
                turned += (wa - wt) ** 2
                for ch in range(3):
                    pa = images[a[p], r, c, ch] / 255.0 * wa
                    same += (pa - images[b[p], r, c, ch] / 255.0 * wb) ** 2
                    turned += (pa - images[b[p], side - 1 - r, side - 1 - c, ch] / 255.0 * wt) ** 2
        out[p] = turned < same


def seen_turns(stack: np.ndarray, a: np.ndarray, turn_a: np.ndarray, b: np.ndarray, turn_b: np.ndarray, *,
               step: float = np.radians(2.0)) -> np.ndarray:
    """(P,) float64 turn in [−π, π) that a viewer sees from sprite a[p] drawn
    turned by turn_a[p] to sprite b[p] drawn turned by turn_b[p] (the measure
    of eased turns, independent of the headings): the angle θ on a grid of
    ``step`` that minimises the premultiplied L2 between a turned by
    turn_a + θ and b turned by turn_b, both analysis images of ``stack``
    (N, S, S, 4) uint8 turned about their centroid
    (:func:`videosprites.similarity.align.turned_to_x`). a, b : (P,) int;
    turn_a, turn_b : (P,) float radians."""
    grid = np.arange(-np.pi, np.pi, step)
    out = np.empty(len(a))
    for p in range(len(a)):
        tried = turned_to_x(np.repeat(stack[a[p]][None], grid.size, 0), -(turn_a[p] + grid), np.arange(grid.size))
        seen = turned_to_x(stack[b[p]][None], np.array([-turn_b[p]]), np.arange(1))[0]
        out[p] = grid[np.argmin(((_premultiplied(tried) - _premultiplied(seen[None])) ** 2).sum(axis=(1, 2, 3)))]
    return out

