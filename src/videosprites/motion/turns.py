"""The sprite's body axis and how far a jump turns it (issue 11): a jump whose
two sprites point different ways is the most visible kind, and a cross-fade
across it shows two animals (a ghost).

The body axis of a sample is the major axis of its alpha's second moments
(the orientation of the equivalent ellipse, as
:func:`videosprites.motion.quality.major_axis_lengths` measures its length),
an angle modulo π. The turn of a jump a → b is the axis change from the frame
the footage would have shown, a + 1 (a itself at the end of its run), to b,
folded into [0, π/2].
"""
from __future__ import annotations

import numpy as np

from .steps import natural_steps

#: Cost of a jump's turn, in units of τ per radian of body-axis change: a 90°
#: turn costs about three jumps more than a jump that keeps the heading
#: (docs/how-it-works.md, "Turning jumps"; measured on the mouse maze).
TURN_COST_TAU = 4.0
#: A jump turning the body axis more than this is not cross-faded (a cut
#: instead of a ghost; :func:`videosprites.render.blend.blend_plan`).
BLEND_MAX_TURN = np.radians(30.0)


def axis_angle(alpha: np.ndarray) -> float:
    """Orientation in [0, π) (x right, y down) of the major axis of an alpha
    image's second moments: ½·atan2(2·μ11, μ20 − μ02); 0 for an empty alpha.

    alpha : (h, w) uint8 or float alpha.
    """
    a = np.asarray(alpha, np.float64)
    m0 = a.sum()
    if m0 <= 0:
        return 0.0
    yy, xx = np.mgrid[0:a.shape[0], 0:a.shape[1]]
    mx, my = (a * xx).sum() / m0, (a * yy).sum() / m0
    dx, dy = xx - mx, yy - my
    mu20, mu02, mu11 = (a * dx * dx).sum() / m0, (a * dy * dy).sum() / m0, (a * dx * dy).sum() / m0
    return float(np.mod(0.5 * np.arctan2(2 * mu11, mu20 - mu02), np.pi))


def body_axes(lib) -> np.ndarray:
    """(N,) float64 body-axis angle of every sample of a SpriteLibrary, from its crop's alpha."""
    return np.array([axis_angle(lib.crop(i)[..., 3]) for i in range(lib.n)])


def axis_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unsigned difference of axis angles (modulo π) folded into [0, π/2]; any shapes that broadcast."""
    d = np.mod(np.asarray(a, np.float64) - np.asarray(b, np.float64), np.pi)
    return np.minimum(d, np.pi - d)


def edge_turns(axes: np.ndarray, has_next: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """(E,) float64 turn of each transition rows[e] → cols[e]: the axis change
    from the sample the footage would show next (row + 1, or the row at the end
    of its run) to cols[e]. axes, has_next : (N,); rows, cols : (E,) int."""
    rows = np.asarray(rows, np.int64)
    would = np.where(np.asarray(has_next, bool)[rows], rows + 1, rows)
    return axis_difference(axes[would], axes[np.asarray(cols, np.int64)])


def jump_turns(lib, samples: np.ndarray, axes: np.ndarray | None = None) -> np.ndarray:
    """(J,) float64 turn (radians) of each non-natural step of ``samples``, in order."""
    samples = np.asarray(samples, np.int64)
    k = np.flatnonzero(~natural_steps(lib, samples))
    if axes is None:  # only the samples these jumps involve
        nxt = lib.has_next()
        need = np.unique(np.r_[samples[k], np.where(nxt[samples[k]], samples[k] + 1, samples[k]), samples[k + 1]])
        axes = np.zeros(lib.n)
        axes[need] = [axis_angle(lib.crop(int(i))[..., 3]) for i in need]
    return edge_turns(axes, lib.has_next(), samples[k], samples[k + 1])


def library_graph(trained, lib, *, jump_cost: float | None = None, turn_cost: float = TURN_COST_TAU,
                  axes: np.ndarray | None = None):
    """:func:`~videosprites.similarity.graph.synthesis_graph` of a library's trained
    graph with every jump's turn priced at ``turn_cost`` τ per radian — the graph
    path synthesis (§3) and steering (§4) run on."""
    from ..similarity.graph import JUMP_COST_TAU, synthesis_graph

    rows = np.repeat(np.arange(trained.n), np.diff(trained.indptr))
    turn = edge_turns(body_axes(lib) if axes is None else axes, lib.has_next(), rows, trained.indices)
    return synthesis_graph(trained, lib.has_next(), jump_cost=JUMP_COST_TAU if jump_cost is None else jump_cost,
                           turn=turn, turn_cost=turn_cost)
