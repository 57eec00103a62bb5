"""The SCA 2002 optimiser: repeated replacement of subsequences (Schödl & Essa,
"Controlled Animation of Video Sprites", SCA 2002, §4.2), started from a beam
search over the same objective (:mod:`videosprites.motion.objective`).

A move picks a stretch [a, b) of the current sequence i_0 … i_{L−1} and tries
every replacement of the same length made of original footage joined by few
transitions: from i_{a−1} jump to j, play j, j+1, … (natural successors), and,
for an interior stretch, jump into i_b; either one run (two transitions) or
two runs (three). A stretch reaching the end of the sequence (a tail) has no
join; a few moves (:data:`REPLAN_SHARE`) plan the whole tail after a random
frame again with a small beam search on the objective. A replacement changes
the displacement of the stretch, so the positions of the remaining tail are
re-integrated (shifted by the difference) and its frames re-costed; the
revisit term is re-scored on the stretch and the W frames after it
(:mod:`videosprites.motion.replay`). The cheapest candidate is kept when it
lowers the total cost C of the objective. So C never increases, and the search is anytime:
stop it whenever (a time budget) and the sequence is valid.

Positions are screen coordinates (x, y) with y down, in source-video pixels.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .. import _progress
from ..errors import InputError
from ..similarity.graph import TransitionGraph
from .objective import Objective
from .replay import stretch_revisits
from .revisit import RunHistory

#: Longest stretch a move replaces, frames.
MAX_STRETCH = 60
#: Share of moves that replace a tail (the stretch runs to the last frame).
TAIL_SHARE = 0.25
#: Most candidate pairs (first run, second run) a two-run move evaluates.
MAX_PAIRS = 2048
#: Share of moves that plan the tail again from a random frame, and their beam width.
REPLAN_SHARE = 0.05
REPLAN_BEAM = 256


@dataclass
class Result:
    """Outcome of :func:`optimise`: ``samples`` (L,) int64, ``cost`` (total C),
    ``history`` [(seconds, cost), …] after each accepted move (first entry: the
    start), ``moves`` tried and ``accepted``."""

    samples: np.ndarray
    cost: float
    history: list = field(default_factory=list)
    moves: int = 0
    accepted: int = 0


class Edges:
    """Edge look-ups on a CSR graph: costs of (u, v) pairs, successors,
    predecessors and the natural runs (``extent[i]``: natural steps i → i+1 → …
    offered from i; ``back[i]``: the same backwards into i)."""

    def __init__(self, graph: TransitionGraph):
        self.graph, n = graph, graph.n
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(graph.indptr))
        self.keys, self.cost = rows * n + graph.indices, graph.cost.astype(np.float64)
        order = np.argsort(graph.indices, kind="stable")
        self.pred, self.pred_ptr = rows[order], np.r_[0, np.cumsum(np.bincount(graph.indices, minlength=n))]
        nat = np.isfinite(self.lookup(np.arange(n - 1), np.arange(1, n)))
        self.extent, self.back = _run_lengths(nat[::-1])[::-1], _run_lengths(nat)
        self.extent = np.r_[self.extent, 0]
        self.back = np.r_[0, self.back]

    def lookup(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """T of each edge u → v (broadcast int arrays), +inf where there is none."""
        want = np.asarray(u, np.int64) * self.graph.n + np.asarray(v, np.int64)
        if self.keys.size == 0:
            return np.full(want.shape, np.inf)
        at = np.minimum(np.searchsorted(self.keys, want), self.keys.size - 1)
        return np.where(self.keys[at] == want, self.cost[at], np.inf)

    def successors(self, u: int) -> np.ndarray:
        return self.graph.indices[self.graph.indptr[u]:self.graph.indptr[u + 1]].astype(np.int64)

    def predecessors(self, w: int) -> np.ndarray:
        return self.pred[self.pred_ptr[w]:self.pred_ptr[w + 1]]


def _run_lengths(ok: np.ndarray) -> np.ndarray:
    """(n,) int64: consecutive True values ending at each position of (n,) bool ``ok``."""
    idx = np.arange(ok.shape[0])
    last_false = np.maximum.accumulate(np.where(ok, -1, idx))
    return idx - last_false


def candidates(edges: Edges, u: int, w: int | None, m: int, rng: np.random.Generator) -> np.ndarray:
    """(C, m) int64 replacements for a stretch of ``m`` frames after sample ``u``
    and before ``w`` (None: a tail): one run j … j+m−1, or two runs joined by
    one transition (at most :data:`MAX_PAIRS` of those, drawn at random)."""
    first = edges.successors(u)
    out = [_one_run(edges, first, w, m)]
    if m >= 2:
        out.append(_two_runs(edges, first, w, m, rng))
    out = [c for c in out if c.size]
    return np.concatenate(out) if out else np.zeros((0, m), np.int64)


def _one_run(edges: Edges, first: np.ndarray, w: int | None, m: int) -> np.ndarray:
    j = first[edges.extent[first] >= m - 1]
    if w is not None:
        j = j[np.isfinite(edges.lookup(j + m - 1, w))]
    return j[:, None] + np.arange(m)


def _two_runs(edges: Edges, first: np.ndarray, w: int | None, m: int, rng: np.random.Generator) -> np.ndarray:
    """Runs of m1 and m − m1 frames: j … j+m1−1 → q … (ends at a predecessor of
    ``w``, or any successor for a tail)."""
    m1 = rng.integers(1, m, size=first.shape[0])
    ok = edges.extent[first] >= m1 - 1
    j, m1 = first[ok], m1[ok]
    if w is None:
        ends = [(a, b, s) for a, b in zip(j, m1) for s in edges.successors(a + b - 1)]
        if not ends:
            return np.zeros((0, m), np.int64)
        a, b, s = (np.array(x, np.int64) for x in zip(*ends))
        keep = edges.extent[s] >= m - b - 1
    else:
        q = edges.predecessors(w)
        a, b = np.repeat(j, q.shape[0]), np.repeat(m1, q.shape[0])
        s = np.tile(q, j.shape[0]) - (m - b) + 1
        keep = (s >= 0) & (edges.back[np.tile(q, j.shape[0])] >= m - b - 1)
        keep[keep] = np.isfinite(edges.lookup(a[keep] + b[keep] - 1, s[keep]))
    a, b, s = a[keep], b[keep], s[keep]
    if a.shape[0] > MAX_PAIRS:
        pick = rng.choice(a.shape[0], MAX_PAIRS, replace=False)
        a, b, s = a[pick], b[pick], s[pick]
    col = np.arange(m)
    return np.where(col < b[:, None], a[:, None] + col, s[:, None] + col - b[:, None])


class Replacer:
    """The current sequence of an :class:`Objective` on a graph, its per-frame
    costs and positions, and the move of the optimiser (:meth:`step`)."""

    def __init__(self, graph: TransitionGraph, velocity: np.ndarray, objective: Objective, samples: np.ndarray):
        self.edges, self.velocity, self.obj = Edges(graph), np.asarray(velocity, np.float64), objective
        self.set(np.asarray(samples, np.int64))

    def set(self, samples: np.ndarray) -> None:
        """Make ``samples`` ((L,) int64) current: positions, T and cost per frame."""
        self.samples = samples
        self.positions = self.obj.positions(self.velocity, samples)
        self.transition = np.r_[0.0, self.edges.lookup(samples[:-1], samples[1:])]
        if not np.isfinite(self.transition).all():
            raise InputError("the sequence uses a transition the graph does not offer")
        self.replay = self.obj.replay_costs(samples)
        self.frame_cost = self.transition + self.replay + self.obj.frame_costs(
            np.arange(samples.shape[0]), self.positions, self.velocity[samples], samples)

    @property
    def cost(self) -> float:
        return float(self.frame_cost.sum())

    def evaluate(self, a: int, cand: np.ndarray) -> np.ndarray:
        """(C,) float64 total cost of frames a … L−1 with frames a … a+m−1
        replaced by each row of ``cand`` ((C, m) int) and the tail re-integrated."""
        s, p, obj = self.samples, self.positions, self.obj
        m, b, n = cand.shape[1], a + cand.shape[1], s.shape[0]
        v = self.velocity[cand]
        newp = p[a - 1] + np.cumsum(v, axis=1)
        chain = np.concatenate([np.full((cand.shape[0], 1), s[a - 1]), cand], axis=1)
        total = self.edges.lookup(chain[:, :-1], chain[:, 1:]).sum(1)
        total += obj.frame_costs(np.arange(a, b), newp, v, cand).sum(1)
        if b < n:
            shift = newp[:, -1] - p[b - 1]
            total += self.edges.lookup(cand[:, -1], s[b])
            total += obj.frame_costs(np.arange(b, n), p[b:] + shift[:, None], self.velocity[s[b:]], s[b:]).sum(1)
            total += self.transition[b + 1:].sum()
        return total + self._replay(a, cand)

    def _replay(self, a: int, cand: np.ndarray) -> np.ndarray:
        """(C,) float64 revisit cost of frames a … L−1 with frames a … a+m−1
        replaced by each row of ``cand`` ((C, m) int): re-scored up to W frames
        past the stretch, the same beyond."""
        if self.obj.replay is None:
            return np.zeros(cand.shape[0])
        rho, window, lo, hi = self.obj.replay
        s, b = self.samples, a + cand.shape[1]
        end = min(b + window, s.shape[0])
        hit = stretch_revisits(s[max(a - window, 0):a], cand, s[b:end], window, self.edges.graph.n)
        k = np.arange(a, end)
        return rho * hit[:, (k >= lo) & (k < hi)].sum(1) + self.replay[end:].sum()

    def step(self, rng: np.random.Generator) -> bool:
        """Try one move (a random stretch, every candidate; or, in
        :data:`REPLAN_SHARE` of the moves, the whole tail from a random frame
        planned again by a beam of :data:`REPLAN_BEAM`); keep the best when it
        lowers the total cost. Returns whether it did."""
        n = self.samples.shape[0]
        a = int(rng.integers(1, n))
        if rng.random() < REPLAN_SHARE:
            tail = objective_beam(self.edges.graph, self.velocity, self.obj, beam=REPLAN_BEAM,
                                  after=(a, self.samples[:a], self.positions[a - 1]))
            return self._keep(a, tail[None], self.evaluate(a, tail[None]))
        longest = min(MAX_STRETCH, n - a)
        m = n - a if rng.random() < TAIL_SHARE and n - a <= MAX_STRETCH else int(rng.integers(1, longest + 1))
        w = None if a + m == n else int(self.samples[a + m])
        cand = candidates(self.edges, int(self.samples[a - 1]), w, m, rng)
        if cand.shape[0] == 0:
            return False
        return self._keep(a, cand, self.evaluate(a, cand))

    def _keep(self, a: int, cand: np.ndarray, new: np.ndarray) -> bool:
        """Replace frames a … a+m−1 by the row of ``cand`` ((C, m)) of least
        ``new`` cost when that lowers the cost of frames a … L−1."""
        best = int(np.argmin(new))
        if not new[best] < self.frame_cost[a:].sum() - 1e-9 * max(1.0, abs(self.cost)):
            return False
        samples = self.samples.copy()
        samples[a:a + cand.shape[1]] = cand[best]
        self.set(samples)
        return True


def optimise(graph: TransitionGraph, velocity: np.ndarray, objective: Objective, samples: np.ndarray, *,
             seconds: float, seed: int = 0, quiet: bool = True, clock=time.perf_counter) -> Result:
    """Improve ``samples`` ((L,) int, a valid sequence on ``graph``) by
    subsequence replacement for ``seconds`` of wall time (see the module notes).

    Returns
    -------
    Result; its cost never exceeds the start's, and each entry of its history is
    at most the one before.
    """
    rng, rep = np.random.default_rng(seed), Replacer(graph, velocity, objective, samples)
    t0 = clock()
    out = Result(rep.samples, rep.cost, [(0.0, rep.cost)])
    with _progress.bar(total=round(seconds, 1), desc="animate", unit="s", quiet=quiet) as bar:
        shown = 0.0
        while (now := clock() - t0) < seconds:
            out.moves += 1
            if rep.step(rng):
                out.accepted += 1
                out.history.append((now, rep.cost))
                bar.set_postfix(cost=f"{rep.cost:.1f}", refresh=False)
            bar.update(round(min(now, seconds) - shown, 1))
            shown = round(min(now, seconds), 1)
    out.samples, out.cost = rep.samples, rep.cost
    return out


def objective_beam(graph: TransitionGraph, velocity: np.ndarray, objective: Objective, *, beam: int,
                   merge: float = 2.0, after: tuple | None = None) -> np.ndarray:
    """Sequence by beam search on the objective: at each frame every kept
    partial sequence is extended by every out-edge, states with the same sample
    within ``merge`` px are merged (the cheapest kept) and the ``beam`` cheapest
    survive (the start of the optimiser; SCA 2002 §4.2).

    ``after`` = (a, shown, p): plan frames a … L−1 only, after frames 0 … a−1
    showed ``shown`` ((a,) int), the last at p ((2,) float64), returning
    (L − a,) int64; None: (L,) int64 from frame 0 at the script's start. The
    revisit term is carried as each state's last W samples
    (:class:`~videosprites.motion.revisit.RunHistory`, as in beam search)."""
    vel, n, deg = np.asarray(velocity, np.float64), objective.frames, np.diff(graph.indptr)
    rho, window, lo, hi = objective.replay or (0.0, 1, 0, 0)
    if after is None:
        s, first = np.flatnonzero(graph.alive & (deg > 0)), 1
        if s.size == 0:
            raise InputError("the transition graph has no sample with a successor: rerun `vsprite train`")
        p = np.broadcast_to(objective.start, (s.size, 2)).copy()
        cost = objective.frame_costs(np.zeros(s.size, np.int64), p, vel[s], s)
        keep = np.argsort(cost, kind="stable")[:beam]
        s, p, cost = s[keep], p[keep], cost[keep]
        trail, recent = [(np.full(s.size, -1), s)], RunHistory.seed(s.astype(np.int32), window)
    else:
        first, shown, p0 = after
        s, p, cost, trail = np.array([shown[-1]], np.int64), np.asarray(p0, np.float64).reshape(1, 2), np.zeros(1), []
        k0 = max(first - window, 0)
        recent = RunHistory.of_shown(np.asarray(shown)[k0:], k0, window)
    tcost = graph.cost.astype(np.float64)
    for k in range(first, n):
        d = deg[s]
        parent = np.repeat(np.arange(s.size), d)
        e = np.repeat(graph.indptr[s], d) + np.arange(parent.size) - np.repeat(np.cumsum(d) - d, d)
        j = graph.indices[e].astype(np.int64)
        q = p[parent] + vel[j]
        c = cost[parent] + tcost[e] + objective.frame_costs(np.full(j.size, k), q, vel[j], j)
        if rho > 0 and lo <= k < hi:
            c += rho * recent.revisited(parent.astype(np.int32), j.astype(np.int32), k)
        pick = _merged_best(j, q, c, beam, merge)
        s, p, cost = j[pick], q[pick], c[pick]
        recent = recent.advance(parent[pick].astype(np.int32), s.astype(np.int32), k) if rho > 0 else recent
        trail.append((parent[pick], s))
    b, out = int(np.argmin(cost)), []
    for parent, samples in trail[::-1]:
        out.append(int(samples[b]))
        b = int(parent[b])
    return np.array(out[::-1], np.int64)


def _merged_best(j: np.ndarray, q: np.ndarray, c: np.ndarray, beam: int, merge: float) -> np.ndarray:
    """Indices of the ``beam`` cheapest states after keeping one (the cheapest)
    per (sample, ``merge``-px cell): one key j·2⁴⁰ + cell x·2²⁰ + cell y (cells
    offset to stay positive below 2²⁰), first occurrence in cost order."""
    if merge <= 0:
        return np.argpartition(c, beam - 1)[:beam] if c.size > beam else np.arange(c.size)
    cell = np.clip(np.floor(q / merge).astype(np.int64) + (1 << 19), 0, (1 << 20) - 1)
    order = np.argsort(c, kind="stable")
    key = (j[order] << 40) | (cell[order, 0] << 20) | cell[order, 1]
    idx = order[np.unique(key, return_index=True)[1]]
    if idx.size > beam:
        idx = idx[np.argpartition(c[idx], beam - 1)[:beam]]
    return idx
