"""The transition graph: sparse transition costs T_ij (§2 of the paper) as CSR,
its file ``transitions.h5``, and dead-end removal.

Row i lists the samples j that may be shown after sample i, with cost
T_ij = ½·D_i,j−1 + ½·D_i+1,j (T_i,i+1 = 0 for a natural successor).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .. import _checks, _store
from ..errors import InputError, ParameterError

FORMAT_VERSION = 1


@dataclass
class TransitionGraph:
    """Sparse transitions between N samples.

    Attributes
    ----------
    indptr : (N + 1,) int64 ndarray
    indices : (E,) int32 ndarray
        Successor sample j of each edge, sorted within each row.
    cost : (E,) float32 ndarray
        T_ij ≥ 0 of each edge.
    alive : (N,) bool ndarray
        Samples kept in the graph; rows and columns of the others are empty.
    info : dict
        Report of how the graph was built (counts removed, parameters).
    """

    indptr: np.ndarray
    indices: np.ndarray
    cost: np.ndarray
    alive: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.indptr.shape[0] - 1)

    @property
    def n_edges(self) -> int:
        return int(self.indices.shape[0])

    @property
    def tau(self) -> float:
        """τ, the unit of the synthesis weights: the median positive T of the
        graph as trained (``info["tau"]`` once :func:`synthesis_graph` added
        jump costs), 1 when no T is positive."""
        if "tau" in self.info:
            return float(self.info["tau"])
        positive = self.cost[self.cost > 0]
        return float(np.median(positive)) if positive.size else 1.0

    def successors(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(indices, costs) of the transitions out of sample ``i``."""
        lo, hi = self.indptr[i], self.indptr[i + 1]
        return self.indices[lo:hi], self.cost[lo:hi]

    def to_csr(self) -> sp.csr_matrix:
        """(N, N) scipy CSR of T (absent transitions are structural zeros)."""
        return sp.csr_matrix((self.cost, self.indices, self.indptr), shape=(self.n, self.n))

    @classmethod
    def from_dense(cls, cost: np.ndarray, **info) -> "TransitionGraph":
        """From an (N, N) array with ``np.inf`` where a transition is not offered."""
        cost = np.asarray(cost, dtype=np.float64)
        rows, cols = np.nonzero(np.isfinite(cost))
        return cls.from_edges(rows, cols, cost[rows, cols], n=cost.shape[0], **info)

    @classmethod
    def from_edges(cls, rows: np.ndarray, cols: np.ndarray, cost: np.ndarray, *, n: int,
                   **info) -> "TransitionGraph":
        """From edge lists (duplicates keep their minimum cost)."""
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        cost = np.asarray(cost, np.float64)
        order = np.lexsort((cost, cols, rows))
        rows, cols, cost = rows[order], cols[order], cost[order]
        first = np.ones(rows.shape[0], dtype=bool)
        first[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
        rows, cols, cost = rows[first], cols[first], cost[first]
        indptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        return cls(indptr, cols.astype(np.int32), cost.astype(np.float32), np.ones(n, dtype=bool),
                   dict(info))

    def save(self, path: str | Path, *, params: dict | None = None,
             inputs: dict[str, str] | None = None) -> None:
        """Write ``transitions.h5`` atomically."""
        import json

        with _store.h5_output(path) as f:
            _store.stamp(f, kind="transitions", format_version=FORMAT_VERSION,
                         params=params or {}, inputs=inputs or {})
            for name in ("indptr", "indices", "cost", "alive"):
                f.create_dataset(name, data=getattr(self, name))
            f.attrs["info"] = json.dumps(self.info)

    @classmethod
    def load(cls, path: str | Path) -> "TransitionGraph":
        import json

        with _store.open_checked(path, kind="transitions", format_version=FORMAT_VERSION,
                                 datasets=("indptr", "indices", "cost", "alive")) as f:
            arrays = [f[name][()] for name in ("indptr", "indices", "cost", "alive")]
            _checks.transitions(Path(path), *arrays)
            return cls(*arrays, json.loads(f.attrs.get("info", "{}")))


def remove_dead_ends(graph: TransitionGraph) -> TransitionGraph:
    """Keep the largest strongly connected component, so every kept sample can be
    continued forever (no dead ends); edges into removed samples are dropped.
    ``info["dead_ends_removed"]`` counts the samples removed."""
    m = graph.to_csr()
    m.data = np.ones_like(m.data)  # structure only; zero costs must stay edges
    n_comp, label = connected_components(m, directed=True, connection="strong")
    rows = np.repeat(np.arange(graph.n), np.diff(graph.indptr))
    # A component can be walked forever only if it has an edge inside it (a lone
    # sample needs a self-loop).
    internal = label[rows] == label[graph.indices]
    cyclic = np.bincount(label[rows[internal]], minlength=n_comp) > 0
    sizes = np.where(cyclic, np.bincount(label[graph.alive], minlength=n_comp), 0)
    keep = (label == int(np.argmax(sizes))) & bool(sizes.max() > 0)
    ok = keep[rows] & keep[graph.indices]
    out = TransitionGraph.from_edges(rows[ok], graph.indices[ok], graph.cost[ok], n=graph.n,
                                     **graph.info)
    out.alive = keep
    out.info["dead_ends_removed"] = int(graph.alive.sum() - keep.sum())
    return out


#: Jumps landing within this many frames of the natural successor, in its run,
#: are not offered for synthesis (self-transitions and back-steps of 1–3 frames
#: included): they look like a stutter, not like a new piece of footage.
NEAR_BAND = 4
#: Cost added to every non-natural transition for path synthesis, in units of
#: τ, so that long runs of original footage win (Video Textures §3.3 favours
#: them the same way). 8τ (was 2τ): about 70 % of the jumps a path takes break
#: the true pose on the legged synthetic creature whatever their cost, so fewer
#: jumps are fewer bad ones (2.7 % of transitions against 3.7 %, over 4 label
#: seeds); the mouse maze keeps its path (largest deviation 0.11 body lengths)
#: with 10 jumps instead of 18 (docs/how-it-works.md, issue 12).
JUMP_COST_TAU = 8.0


def synthesis_graph(graph: TransitionGraph, has_next: np.ndarray, *, band: int = NEAR_BAND,
                    jump_cost: float = JUMP_COST_TAU, turn: np.ndarray | None = None,
                    turn_cost: float = 0.0) -> TransitionGraph:
    """The graph beam search (§3) and control (§4) run on: ``graph`` as trained
    without self-transitions i→i and without the band of jumps i→j landing
    within ``band`` frames of the natural successor i+1 in its run
    (|j − (i+1)| ≤ band, j ≠ i+1; Video Textures §3.4 keeps only local minima
    there, we keep none), with ``jump_cost`` · τ added to every other
    non-natural transition, dead ends removed again.

    Parameters
    ----------
    graph : TransitionGraph as trained (T ≥ 0, natural successors T = 0).
    has_next : (N,) bool ``SpriteLibrary.has_next()``.
    band : frames either side of the natural successor that are not offered (0: only i→i).
    jump_cost : cost per jump in units of τ (:attr:`TransitionGraph.tau`).
    turn : (E,) float64 radians, how far each edge of ``graph`` turns the body
        axis (:func:`videosprites.motion.turns.edge_turns`), or None.
    turn_cost : cost per radian of ``turn`` in units of τ, added to every jump
        (the trained T of a jump need not see a 90° turn of the body).

    Returns
    -------
    TransitionGraph with ``info`` keys ``tau`` (of ``graph``), ``band``,
    ``jump_cost`` and ``turn_cost`` (in T units), ``band_removed`` (edges) and
    ``dead_ends_removed``.
    A sequence on it never shows a sample twice in a row nor plays 1…band−1
    frames back.
    """
    if int(band) != band or band < 0 or not all(np.isfinite(c) and c >= 0 for c in (jump_cost, turn_cost)):
        raise ParameterError(f"band must be a whole number ≥ 0 and jump_cost, turn_cost numbers ≥ 0, "
                             f"got {band!r}, {jump_cost!r}, {turn_cost!r}")
    has_next = np.asarray(has_next, bool)
    run = np.r_[0, np.cumsum(~has_next[:-1])]
    rows = np.repeat(np.arange(graph.n), np.diff(graph.indptr))
    cols = graph.indices.astype(np.int64)
    natural = has_next[rows] & (cols == rows + 1)
    near = (run[rows] == run[cols]) & (np.abs(cols - rows - 1) <= band) & ~natural
    keep = ~near & (cols != rows)
    tau = graph.tau
    added = float(jump_cost * tau)
    extra = np.full(rows.shape[0], added)
    if turn is not None:
        extra += turn_cost * tau * np.asarray(turn, np.float64)
    cost = graph.cost[keep] + (extra[keep] * ~natural[keep]).astype(np.float32)
    out = remove_dead_ends(TransitionGraph.from_edges(rows[keep], cols[keep], cost, n=graph.n,
                                                      **graph.info))
    out.alive &= graph.alive
    if graph.alive.any() and not out.alive.any():
        raise InputError(f"no sequence can be made: without self-transitions and jumps within {band} "
                         "frames of the natural successor the transition graph has no cycle left; "
                         "use a longer clip or label more transitions, then rerun `vsprite train`")
    out.info.update(tau=tau, band=int(band), jump_cost=added, band_removed=int((~keep).sum()),
                    turn_cost=float(turn_cost * tau) if turn is not None else 0.0)
    return out
