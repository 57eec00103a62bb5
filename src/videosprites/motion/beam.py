"""Beam search along a path (§3 of the paper, eq. (1)).

A sequence of samples i_0, i_1, … is drawn at positions p_0 = the path's start,
p_k = p_{k−1} + v(i_k) (screen px, y down). Output frame k costs

    C(k) = T_{i_{k−1}, i_k} + w1·|angle(v(i_k), l_k)| + w2·d(p_k, l_k)²

(T = 0 and d = 0 for frame 0), where l_k is the current segment: it switches
to the next one as soon as the orthogonal projection of p_k reaches or passes
its end (t ≥ 1, so a sprite that lands exactly on a corner turns), and
the sequence is complete when that happens on the last segment. d is the
distance to the segment (see :mod:`videosprites.motion.path`), |angle| ∈ [0, π], with
π/2 for samples slower than ``path.STILL_SPEED``.

Every step expands all out-edges of all kept partial sequences, scores them in
numba and keeps the ``beam`` cheapest: a pilot on a few beams bounds the cost
of the ``beam``-th, the scoring kernel keeps only candidates under the bound
(and, with each row's edges in ascending T, stops a beam at its first edge
whose T alone passes the bound),
and a threshold-select (no sort; see :mod:`videosprites.motion.select`) picks
among those (:mod:`videosprites.motion.beam_kernels`); only int32 back-pointers
and sample ids are stored per step. Ties are
broken by candidate order (beam order, then edge order by T, then by index), so results are
deterministic and equal to the numpy ``argpartition`` reference selection.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from .. import _progress
from .beam_kernels import Step, by_cost, cheapest, children, compress, expand, merge_keep, owners
from .select import select_argpartition, select_threshold
from ..errors import ParameterError
from ..similarity.graph import TransitionGraph
from .path import Path, evaluate, heading_error
from .revisit import RingHistory, RunHistory

#: Default weights in units of τ, the median positive transition cost T of the
#: graph (T is in the classifier's decision-function units, which vary with the
#: labels): w1 = W1_TAU·τ per radian and w2 = W2_TAU·τ / L² per px² for body
#: length L. So one radian of heading error costs two typical jumps per frame,
#: and half a body length off the path costs sixteen. A w1 much below this
#: makes walking backwards cheaper than rounding a corner (the search then
#: dithers and never finishes); a smaller w2 lets sparse graphs wander off.
#: Tuned on the synthetic creature (estimate and truth labels) and the mouse.
W1_TAU = 2.0
W2_TAU = 64.0
#: Steps with fewer candidates than this run on one thread: waking a second
#: thread costs more than it saves on small steps, and far more on a busy machine.
PARALLEL_MIN = 1 << 20
#: Default cell size (px) for merging near-identical partial sequences.
MERGE_PX = 2.0


def default_weights(graph: TransitionGraph, body_length: float) -> tuple[float, float]:
    """(w1 per radian, w2 per px²) for a graph and a sprite ``body_length`` px
    long: ``W1_TAU·τ`` and ``W2_TAU·τ / L²`` with τ = ``graph.tau``."""
    tau = graph.tau
    return W1_TAU * tau, W2_TAU * tau / max(float(body_length), 1.0) ** 2


def default_max_steps(velocity: np.ndarray, alive: np.ndarray, path: Path) -> int:
    """Step limit: 4 × path length / median speed of the alive samples + 100
    (speed floored at 0.1 px/frame)."""
    speed = np.hypot(*velocity[alive].T) if alive.any() else np.zeros(1)
    return int(4 * path.length / max(float(np.median(speed)), 0.1)) + 100


@dataclass
class Result:
    """Outcome of :func:`beam_search`.

    Attributes
    ----------
    samples : (L,) int32 ndarray
        Sample shown at each output frame.
    cost : float
        Total cost Σ_k C(k).
    finished : bool
        The sequence reached the end of the last segment; when False it is the
        cheapest partial sequence at the step limit and should be treated as a warning.
    steps : int
        Search steps run.
    stopped : str
        ``"bound"`` (no partial sequence could beat the best finished one),
        ``"step limit"`` or ``"no candidates"``.
    frames : dict of (L,) ndarrays
        Per-frame ``x``, ``y`` (centroid, screen px), ``segment``, and cost terms
        ``T``, ``angle`` (radians), ``distance`` (px), ``cost`` (C(k)); see :func:`evaluate`.
    """

    samples: np.ndarray
    cost: float
    finished: bool
    steps: int
    stopped: str
    frames: dict = field(default_factory=dict)


#: selection → (k-cheapest selection, revisit history): the numba kernels or
#: their plain-numpy references.
_KERNELS = {"threshold": (select_threshold, RunHistory), "argpartition": (select_argpartition, RingHistory)}


# ---------------------------------------------------------------- the search

def _check(graph: TransitionGraph, velocity: np.ndarray, beam: int, w1: float, w2: float,
           max_steps: int | None, selection: str, merge: float) -> None:
    for name, value in (("w1", w1), ("w2", w2), ("merge", merge)):
        if not (np.isfinite(value) and value >= 0):
            raise ParameterError(f"{name} must be a finite number ≥ 0, got {value!r}")
    if int(beam) != beam or beam < 1:
        raise ParameterError(f"beam must be a whole number ≥ 1, got {beam!r}")
    if max_steps is not None and (int(max_steps) != max_steps or max_steps < 1):
        raise ParameterError(f"max_steps must be a whole number ≥ 1, got {max_steps!r}")
    if velocity.shape != (graph.n, 2):
        raise ParameterError(f"velocity must be ({graph.n}, 2) for this graph, got {velocity.shape}")
    if selection not in _KERNELS:
        raise ParameterError(f"selection must be one of {sorted(_KERNELS)}, got {selection!r}")
    if not graph.alive.any():
        raise ParameterError("the transition graph has no alive samples; rerun `vsprite train`")


#: Most partial sequences (step limit × beam width) one search may score.
MAX_WORK = 2_000_000_000


def _check_work(limit: int, beam: int) -> None:
    """Refuse a search whose step limit × beam width exceeds :data:`MAX_WORK`."""
    if limit * beam > MAX_WORK:
        raise ParameterError(f"this path allows {limit} steps × beam {beam} = {limit * beam:.3g} partial "
                             f"sequences, more than {MAX_WORK:.0e}: use a shorter path, a smaller "
                             "--beam or --max-steps")


@dataclass
class _Beams:
    """The kept partial sequences of one step, each an (N_b,) array, and
    ``history``, the last W samples of each (:mod:`.revisit`; None without a
    revisit cost)."""

    sample: np.ndarray
    x: np.ndarray
    y: np.ndarray
    seg: np.ndarray
    cost: np.ndarray
    history: RunHistory | RingHistory | None


def _seeds(graph: TransitionGraph, acost: np.ndarray, path: Path, w1: float, beam: int,
           kernels, keep) -> tuple[_Beams, np.ndarray]:
    """Frame 0: every alive sample at the path's start (only the angle term);
    ``kernels`` = (selection, history class), ``keep`` = (merge, ρ, W)."""
    select, history = kernels
    start = np.flatnonzero(graph.alive)
    cost = w1 * acost[start, 0]
    pick = select(cost, beam)
    n = pick.shape[0]
    sample = start[pick].astype(np.int32)
    beams = _Beams(sample, np.full(n, path.points[0, 0]), np.full(n, path.points[0, 1]),
                   np.zeros(n, np.int32), cost[pick], history.seed(sample, keep[2]) if keep[1] > 0 else None)
    return beams, np.full(n, -1, np.int32)


def beam_search(graph: TransitionGraph, velocity: np.ndarray, path: Path, *, w1: float,
                w2: float, beam: int = 50_000, max_steps: int | None = None,
                start: int | None = None, merge: float = MERGE_PX, revisit: float = 0.0,
                window: int = 60, selection: str = "threshold", quiet: bool = True) -> Result:
    """Cheapest sample sequence following ``path`` under eq. (1) (§3 of the paper).

    Parameters
    ----------
    graph : TransitionGraph over N samples (T ≥ 0).
    velocity : (N, 2) float64, px/frame (x, y; y down).
    path : Path in screen pixels.
    w1 : cost per radian of heading error; w2 : cost per px² of squared
        distance to the current segment (for users: :func:`default_weights`).
    beam : partial sequences kept per step (the paper: 50,000).
    max_steps : step limit; default :func:`default_max_steps`.
    start : only seed from this sample (default: every alive sample).
    merge : partial sequences showing the same sample on the same segment within
        the same ``merge``-px cell are merged, keeping the cheapest (0: off, the
        paper's plain beam). Their futures differ by less than ``merge`` px, so
        the beam keeps distinct states instead of near-copies.
    revisit : ρ, cost of each output frame that shows a sample already shown in
        the ``window`` frames before it (:mod:`videosprites.motion.revisit`; 0:
        off, the paper's eq. (1)). It is added to the 2·``beam`` cheapest
        candidates of a step before the ``beam`` best are kept, so the scoring
        kernel stays Markov.
    selection : ``"threshold"`` (numba selection, revisit test on runs) or
        ``"argpartition"`` (their numpy references: ``np.argpartition`` and a
        ring of W samples per sequence); both give the same result.
    quiet : hide the progress bar.

    Returns
    -------
    Result
        The finished sequence of least total cost, or with ``finished=False``
        the cheapest partial one when nothing finished within the step limit.

    Examples
    --------
    >>> import numpy as np
    >>> from videosprites.similarity.graph import TransitionGraph
    >>> from videosprites.motion.path import make_path
    >>> g = TransitionGraph.from_dense(np.array([[0.0]]))
    >>> r = beam_search(g, np.array([[5.0, 0.0]]), make_path([[0, 0], [20, 0]], (64, 64)),
    ...                 w1=1.0, w2=0.01)
    >>> r.samples.tolist(), r.finished, r.cost
    ([0, 0, 0, 0, 0], True, 0.0)
    """
    velocity = np.ascontiguousarray(velocity, np.float64)
    _check(graph, velocity, beam, w1, w2, max_steps, selection, merge)
    if not (np.isfinite(revisit) and revisit >= 0) or int(window) != window or window < 1:
        raise ParameterError(f"revisit must be a number ≥ 0 and window a whole number ≥ 1, "
                             f"got {revisit!r}, {window!r}")
    if start is not None:
        if not (0 <= start < graph.n and graph.alive[start]):
            raise ParameterError(f"start must be an alive sample in 0..{graph.n - 1}, got {start!r}")
        graph = TransitionGraph(graph.indptr, graph.indices, graph.cost,
                                np.arange(graph.n) == start, graph.info)
    limit = max_steps or default_max_steps(velocity, graph.alive, path)
    _check_work(limit, int(beam))
    acost = np.ascontiguousarray(heading_error(velocity[:, None, :], path.angles()[None, :]))
    geom = np.ascontiguousarray(np.concatenate([path.starts.T, path.ends.T]))
    result = _search(graph, velocity, acost, geom, path, float(w1), float(w2), int(beam), limit,
                     _KERNELS[selection], quiet, (float(merge), float(revisit), int(window)))
    result.frames = evaluate(graph, velocity, path, result.samples, w1=w1, w2=w2)
    return result


def _search(graph, velocity, acost, geom, path, w1, w2, beam, limit, kernels, quiet, keep) -> Result:
    threads = numba.get_num_threads()
    try:
        return _steps(graph, velocity, acost, geom, path, w1, w2, beam, limit, kernels, quiet, threads,
                      keep)
    finally:
        numba.set_num_threads(threads)


def _steps(graph, velocity, acost, geom, path, w1, w2, beam, limit, kernels, quiet, threads,
           keep) -> Result:
    """The search loop; ``kernels`` = (selection, history class), ``keep`` =
    (merge px, revisit cost ρ, window W)."""
    merge, revisit, _ = keep
    # each row's edges in ascending T, so scoring stops at the bound (tie order: T, then index)
    graph = TransitionGraph(graph.indptr, *by_cost(graph.indptr, graph.indices, graph.cost.astype(np.float64)),
                            graph.alive, graph.info)
    beams, parent = _seeds(graph, acost, path, w1, beam, kernels, keep)
    # kept candidates' (cost, index), reused: fresh pages every step cost page faults
    buffers = (np.empty(0), np.empty(0, np.int64))
    trail = [(parent, beams.sample)]
    best = (np.inf, -1, -1, -1)  # (cost, step, parent beam, sample) of the best finished
    stopped = "step limit"
    bounds = (np.inf, np.inf)  # the pilot's bounds of the last two steps
    problem = (graph.indptr, graph.indices, graph.cost, velocity, acost, geom, w1, w2,
               float(np.hypot(*velocity.T).max()))
    with _progress.bar(total=limit, desc="beam search", unit="step", quiet=quiet) as bar:
        for step in range(1, limit + 1):
            deg = (graph.indptr[beams.sample + 1] - graph.indptr[beams.sample])
            offs = np.zeros(deg.shape[0] + 1, np.int64)
            np.cumsum(deg, out=offs[1:])
            numba.set_num_threads(threads if offs[-1] >= PARALLEL_MIN else 1)
            if buffers[0].shape[0] < offs[-1]:
                size = int(offs[-1] * 1.25)
                buffers = (np.empty(size), np.empty(size, np.int64))
            nchunks = 1 if numba.get_num_threads() == 1 else 4 * numba.get_num_threads()
            pick, cost, done, done_at, bound = cheapest(
                Step(beams.sample, beams.x, beams.y, beams.seg, beams.cost, offs, problem),
                2 * beam if merge > 0 or revisit > 0 else beam, nchunks,
                kernels[0] is select_argpartition, buffers, _guess(bounds))
            bounds = (bounds[1], bound)
            best = _best_finished(done, done_at, offs, beams, graph, step, best)
            bar.update(1)
            if pick.shape[0] == 0 or cost.min() >= best[0]:
                stopped = "bound" if best[1] >= 0 else "no candidates"
                break
            beams, parent = _next_beams(pick, cost, offs, beams, graph, velocity, geom, beam, keep,
                                        kernels[0], step)
            trail.append((parent, beams.sample))
    return _finish(trail, best, beams, step, stopped)


def _guess(bounds: tuple[float, float]) -> float:
    """A guess of this step's pilot bound from the last two, (b₀, b₁): b₁ + 2·|b₁ − b₀|
    (costs grow by about the same each step; +inf without two finite bounds)."""
    b0, b1 = bounds
    return b1 + 2 * abs(b1 - b0) if np.isfinite(b0 + b1) else np.inf


def _best_finished(done, done_at, offs, beams, graph, step, best):
    """Update (cost, step, beam, sample) of the best finished sequence; ties keep
    the earlier step and then the lower candidate index."""
    b = int(np.argmin(done)) if done.shape[0] else 0
    if done.shape[0] == 0 or not done[b] < best[0]:
        return best
    edge = graph.indptr[beams.sample[b]] + done_at[b] - offs[b]
    return float(done[b]), step, b, int(graph.indices[edge])


def _next_beams(pick, cost, offs, beams, graph, velocity, geom, beam, keep, select, step):
    """The next step's beams from the picked candidates (indices ``pick``,
    costs ``cost``): with a revisit cost ρ > 0
    each that shows a sample of its parent's history pays ρ; with ``merge`` > 0
    only the cheapest of each (sample, segment, merge-px cell) is kept; then the
    ``beam`` cheapest of those."""
    merge, revisit, window = keep
    if select is select_argpartition:
        state = _children_reference(pick, cost, offs, beams, graph, velocity, geom, revisit, step)
    else:
        runs = (beams.history.ptr, beams.history.start, beams.history.frame) if revisit > 0 else _NO_RUNS
        state = children(pick, cost, offs, beams.sample, beams.x, beams.y, beams.seg, graph.indptr,
                         graph.indices, velocity, geom, runs, step, window, revisit)
    if merge > 0:
        state = compress(merge_keep(state[1], state[4], state[2], state[3], state[5], merge), *state)
    beam_of, s, x, y, seg, cost = state  # the kept states, in pick order
    if (merge > 0 or revisit > 0) and cost.shape[0] > beam:
        sub = select(cost, beam)
        s, x, y, seg, cost, beam_of = s[sub], x[sub], y[sub], seg[sub], cost[sub], beam_of[sub]
    history = beams.history.advance(beam_of, s, step) if revisit > 0 else None
    return _Beams(s, x, y, seg, cost, history), beam_of


#: The (ptr, start, frame) passed to :func:`~.beam_kernels.children` without a revisit cost.
_NO_RUNS = (np.zeros(1, np.int64), np.zeros(0, np.int32), np.zeros(0, np.int32))


def _children_reference(pick, cost, offs, beams, graph, velocity, geom, revisit, step):
    """:func:`~.beam_kernels.children` step by step (owners, expand, the
    history's revisit test), for the numpy reference search."""
    beam_of = owners(pick, offs)
    edge_of = graph.indptr[beams.sample[beam_of]] + pick - offs[beam_of]
    s, x, y, seg = expand(pick, beam_of, edge_of, beams.x, beams.y, beams.seg, graph.indices,
                          velocity, geom)
    if revisit > 0:
        cost = cost + revisit * beams.history.revisited(beam_of, s, step)
    return beam_of, s, x, y, seg, cost


def _finish(trail, best, beams, step, stopped) -> Result:
    """Follow back-pointers from the best finished (or cheapest partial) sequence."""
    finished = best[1] >= 0
    if finished:
        cost, last, b, sample = best
        out = [sample]
        last -= 1
    else:
        b = int(np.argmin(beams.cost))
        cost, last, out = float(beams.cost[b]), len(trail) - 1, []
    for k in range(last, -1, -1):
        parent, samples = trail[k]
        out.append(int(samples[b]))
        b = int(parent[b])
    return Result(np.array(out[::-1], np.int32), cost, finished, step, stopped)
