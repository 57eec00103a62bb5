"""The six features of candidate transitions only, and their file ``candidates.h5``
(issue 6: libraries of 20,000+ samples).

For each sample i with a natural successor, :mod:`videosprites.prune` picks K
candidate transitions i→j; this module computes the exact features (§2 of
Schödl & Essa, NIPS 2000) of the two pairs that judge each of them, (i, j−1)
and (i+1, j), in row blocks written as they finish — resumable, and optionally
farmed out to a Dask cluster (:mod:`videosprites._dask`). Memory grows with
N·K, never N².

``candidates.h5`` (kind ``"candidates"``): ``indptr`` (N+1,) int64 and
``indices`` (E,) int32, the candidate transitions as CSR (row i's j ascending),
and ``features`` (2, 6, E) float32: ``[0]`` the features of (i, j−1), ``[1]``
those of (i+1, j), in the order of ``features.FEATURE_NAMES``; ``order`` (N,)
int64, the order in which each block's rows were computed (``prune.similarity_order``).
"""
from __future__ import annotations

import contextlib
import functools
import json
import os
from pathlib import Path
from typing import NamedTuple

import h5py
import numpy as np

from . import _store, prune
from ._progress import bar
from .errors import InputError, ParameterError
from .features import MIN_SPEED, pair_features_pairs
from .library import SpriteLibrary, natural_successors

FORMAT_VERSION = 1
#: Candidate transitions per sample (besides the natural successor).
DEFAULT_K = 300
#: Libraries with more samples than this use candidates by default.
SPARSE_ABOVE = 4000
#: Samples (rows) per resumable block.
ROW_BLOCK = 2048
#: Default block with --dask: enough blocks to keep several workers busy.
DASK_BLOCK = 512


class Candidates(NamedTuple):
    """Candidate transitions and their pair features (see the module docstring)."""

    indptr: np.ndarray     #: (N + 1,) int64
    indices: np.ndarray    #: (E,) int32
    features: np.ndarray   #: (2, 6, E) float32

    def rows(self) -> np.ndarray:
        """(E,) int64 sample i of each candidate transition."""
        return np.repeat(np.arange(self.indptr.shape[0] - 1), np.diff(self.indptr))


# ---------------------------------------------------------------- features of transitions

def transition_pair_features(stack: np.ndarray, velocity: np.ndarray, area: np.ndarray,
                             i: np.ndarray, j: np.ndarray, *, min_speed: float = MIN_SPEED) -> np.ndarray:
    """Features of the pairs (i, j−1) and (i+1, j) of transitions i→j.

    Parameters
    ----------
    stack : (N, S, S, 4) uint8 ndarray
    velocity : (N, 2) float ndarray
    area : (N,) float ndarray
    i, j : (M,) int ndarray
        Transitions; i+1 and j−1 must be samples. Faster when transitions from
        samples that look alike are next to each other (see ``prune.similarity_order``).

    Returns
    -------
    (2, 6, M) float32 ndarray
        ``[0, :, m]`` = ``pair_features(...)[:, i_m, j_m − 1]``, ``[1, :, m]`` for (i_m + 1, j_m).
    """
    i, j = np.asarray(i, np.int64), np.asarray(j, np.int64)
    a, b = np.concatenate([i, i + 1]), np.concatenate([j - 1, j])
    # The rows' samples first, in the order given (rows alike next to each other),
    # so every pair's smaller local index is a row and the kernel's sub-blocks are
    # runs of rows that share most candidates.
    _, at = np.unique(a, return_index=True)
    first = a[np.sort(at)]
    order = np.concatenate([first, np.setdiff1d(b, first)])
    local = np.empty(stack.shape[0], np.int64)
    local[order] = np.arange(order.shape[0])
    values = pair_features_pairs(stack[order], velocity[order], area[order], local[a], local[b],
                                 min_speed=min_speed)
    return values.reshape(6, 2, -1).transpose(1, 0, 2).copy()


class Arrays(NamedTuple):
    """What the candidate path reads from ``sprites.h5`` (no crops)."""

    stack: np.ndarray      #: (N, S, S, 4) uint8
    velocity: np.ndarray   #: (N, 2) float64, px/frame
    area: np.ndarray       #: (N,) float64
    has_next: np.ndarray   #: (N,) bool, ``SpriteLibrary.has_next()``


@functools.lru_cache(maxsize=1)
def _library_arrays(path: str, mtime_ns: int) -> Arrays:
    with _store.open_checked(path, kind="sprites", format_version=1,
                             datasets=("stack", "velocity", "area", "run", "frame")) as f:
        return Arrays(f["stack"][()], f["velocity"][()], f["area"][()],
                      natural_successors(f["run"][()], f["frame"][()]))


def library_arrays(path: str | os.PathLike) -> Arrays:
    """:class:`Arrays` of ``sprites.h5``, cached per process (a Dask worker reads
    them once for all its blocks)."""
    return _library_arrays(str(path), os.stat(path).st_mtime_ns)


def block_features(sprites_path: str, i: np.ndarray, j: np.ndarray, *, min_speed: float,
                   threads: int | None = None) -> np.ndarray:
    """:func:`transition_pair_features` of one row block, reading ``sprites.h5``
    (the task a Dask worker runs); ``threads`` limits numba and BLAS threads."""
    stack, velocity, area, _ = library_arrays(sprites_path)
    with _limited(threads):
        return transition_pair_features(stack, velocity, area, i, j, min_speed=min_speed)


@contextlib.contextmanager
def _limited(threads: int | None):
    if threads is None:
        yield
        return
    import numba
    from threadpoolctl import threadpool_limits

    previous = numba.get_num_threads()
    numba.set_num_threads(max(1, min(threads, previous)))
    try:
        with threadpool_limits(threads):
            yield
    finally:
        numba.set_num_threads(previous)


# ---------------------------------------------------------------- candidates.h5, resumable

def _check_options(k: int, block: int) -> None:
    if int(k) != k or k < 1:
        raise ParameterError(f"--candidates must be a whole number ≥ 1, got {k!r}; try {DEFAULT_K}")
    if int(block) != block or block < 1:
        raise ParameterError(f"block must be a whole number ≥ 1, got {block!r}; try {ROW_BLOCK}")


def _create(path: Path, key: str, lib: Arrays, params: dict) -> h5py.File:
    """Start the partial file: the candidate lists (descriptor search), empty features."""
    thumbs = prune.thumbnails(lib.stack, side=params["thumb"])
    desc = prune.descriptors(thumbs, lib.velocity, lib.area, components=params["components"])
    indptr, indices = prune.candidate_transitions(desc, lib.has_next, params["k"])
    f = h5py.File(path, "w")
    f.attrs["resume_key"] = key
    f.create_dataset("indptr", data=indptr)
    f.create_dataset("indices", data=indices)
    f.create_dataset("order", data=prune.similarity_order(desc, params["block"]))
    f.create_dataset("features", (2, 6, indices.shape[0]), np.float32,
                     chunks=(2, 6, max(1, min(indices.shape[0], 1 << 16))))
    f.create_dataset("done", (-(-lib.area.shape[0] // params["block"]),), bool)
    f.flush()
    return f


def _open_partial(path: Path, lib: Arrays, params: dict, inputs: dict) -> h5py.File:
    """Reopen the partial file of an interrupted run with the same input and
    parameters, else start a new one."""
    key = json.dumps({"n": lib.area.shape[0], "params": params, "inputs": inputs}, sort_keys=True)
    with contextlib.suppress(OSError, KeyError):
        f = h5py.File(path, "r+")
        if f.attrs.get("resume_key") == key and "done" in f:
            return f
        f.close()
    path.unlink(missing_ok=True)
    return _create(path, key, lib, params)


def _positions(indptr: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(E',) int64 CSR positions of the entries of ``rows``, row after row."""
    counts = np.diff(indptr)[rows]
    starts = np.repeat(indptr[rows] - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    return starts + np.arange(counts.sum())


def _jobs(f: h5py.File, block: int) -> list[tuple[int, tuple]]:
    """(block number, (i, j)) of each row block not yet done, its rows in the
    file's similarity ``order`` (see ``prune.similarity_order``)."""
    indptr, indices, order = f["indptr"][()], f["indices"][()], f["order"][()]
    jobs = []
    for k, finished in enumerate(f["done"][()]):
        if not finished:
            rows = order[k * block:(k + 1) * block]
            i = np.repeat(rows, np.diff(indptr)[rows])
            jobs.append((k, (i, indices[_positions(indptr, rows)].astype(np.int64))))
    return jobs


def _fill(f: h5py.File, src: Path, params: dict, client, quiet: bool) -> None:
    """Compute and write every row block not yet done, locally or on Dask."""
    block, indptr, order = params["block"], f["indptr"][()], f["order"][()]
    jobs = _jobs(f, block)
    kwargs = {"min_speed": params["min_speed"]}
    if client is None:
        results = ((k, block_features(str(src), i, j, **kwargs)) for k, (i, j) in jobs)
    else:
        from ._dask import run_blocks, worker_threads

        results = run_blocks(client, block_features, [(k, (str(src), i, j)) for k, (i, j) in jobs],
                             threads=worker_threads(client), **kwargs)
    with bar(total=sum(j[1][0].shape[0] for j in jobs), desc="candidate features", unit="transition",
             quiet=quiet) as progress:
        for k, values in results:
            lo, hi = indptr[k * block], indptr[min(k * block + block, indptr.shape[0] - 1)]
            put = np.empty_like(values)
            put[:, :, _positions(indptr, order[k * block:(k + 1) * block]) - lo] = values
            f["features"][:, :, lo:hi] = put
            f["done"][k] = True
            f.flush()
            progress.update(hi - lo)


def compute_candidates(folder: str | os.PathLike, *, k: int = DEFAULT_K, block: int = ROW_BLOCK,
                       min_speed: float = MIN_SPEED, dask: str | None = None, quiet: bool = True) -> Path:
    """Compute ``DIR/candidates.h5`` from ``DIR/sprites.h5``, resumably.

    The descriptor search (:mod:`videosprites.prune`) picks ``k`` candidate
    transitions per sample; their pair features are computed in row blocks of
    ``block`` samples and written to ``DIR/candidates.h5.partial`` as each block
    finishes. A run interrupted at any point and started again with the same
    ``sprites.h5`` and parameters continues after the finished blocks.

    Parameters
    ----------
    folder : path
        Project folder holding ``sprites.h5``.
    k : int
        Candidate transitions per sample.
    block : int
        Samples per block (memory grows as block·k).
    min_speed : float
        Speed (px/frame) below which a velocity has no direction.
    dask : str, optional
        Dask scheduler address (``tcp://HOST:PORT``) or ``local:N``: blocks run as
        futures there (:mod:`videosprites._dask`); results equal the local run.
    quiet : bool

    Returns
    -------
    Path of ``DIR/candidates.h5``.
    """
    folder = Path(folder)
    src = _store.require(folder / "sprites.h5")
    _check_options(k, block)
    from ._dask import connect

    with connect(dask) if dask else contextlib.nullcontext() as client:  # fail before writing
        lib = library_arrays(src)
        if lib.area.shape[0] < 2:
            raise InputError(f"{src} has fewer than 2 samples; rerun `vsprite extract` with other settings")
        params = {"k": int(k), "block": int(block), "min_speed": float(min_speed), "thumb": prune.THUMB,
                  "components": prune.COMPONENTS, "weights": list(prune.WEIGHTS)}
        inputs = {"sprites.h5": _store.sha256_file(src)}
        partial, out = folder / "candidates.h5.partial", folder / "candidates.h5"
        with _open_partial(partial, lib, params, inputs) as f:
            _fill(f, src, params, client, quiet)
            del f["done"], f.attrs["resume_key"]
            _store.stamp(f, kind="candidates", format_version=FORMAT_VERSION, params=params, inputs=inputs)
    return _store.finish_partial(partial, out)


def load_candidates(folder: str | os.PathLike) -> Candidates:
    """Read ``DIR/candidates.h5``, checking that ``sprites.h5`` has not changed since."""
    folder = Path(folder)
    path = folder / "candidates.h5"
    with _store.open_checked(path, kind="candidates", format_version=FORMAT_VERSION,
                             datasets=("indptr", "indices", "features")) as f:
        _store.check_fresh(path, _store.inputs_of(f), folder)
        return Candidates(f["indptr"][()], f["indices"][()], f["features"][()])


def use_sparse(n: int, *, candidates: int | None = None, dense: bool = False) -> bool:
    """Whether ``vsprite features`` takes the candidate path: ``--candidates K``
    forces it, ``--dense`` forbids it, else above :data:`SPARSE_ABOVE` samples."""
    if dense and candidates is not None:
        raise ParameterError("--dense and --candidates exclude each other; pass one of them")
    return candidates is not None or (not dense and n > SPARSE_ABOVE)


# ---------------------------------------------------------------- D and T of the candidates

def _keep_k_best(rows: np.ndarray, cols: np.ndarray, cost: np.ndarray, k: int) -> np.ndarray:
    """(E,) bool: per row the k cheapest edges, ties by smaller j."""
    order = np.lexsort((cols, cost, rows))
    start = np.searchsorted(rows[order], rows[order], side="left")
    keep = np.zeros(rows.shape[0], bool)
    keep[order] = np.arange(rows.shape[0]) - start < k
    return keep


def transition_graph(has_next: np.ndarray, cand: Candidates, clf, *, k_best: int | None = None):
    """T_ij = ½·D_i,j−1 + ½·D_i+1,j of the candidate transitions whose two pairs are
    both accepted, plus every natural successor (T = 0), without dead ends
    (``graph.remove_dead_ends``), as ``metric.transition_graph`` does for dense D.

    Parameters
    ----------
    has_next : (N,) bool ndarray
    cand : Candidates
    clf : TransitionClassifier (fitted)
    k_best : int, optional
        Keep at most this many transitions per row besides the natural successor.

    Returns
    -------
    graph : TransitionGraph
    accepted : float
        Share of the candidate pairs accepted.
    """
    from .graph import TransitionGraph, remove_dead_ends

    score = np.einsum("f,pfe->pe", clf.coef_[0], cand.features)       # (2, E) w·x
    ok = (score + (clf.intercept_[0] - clf.threshold) >= 0)
    cost = 0.5 * np.maximum(0.0, -score).sum(axis=0)
    rows, cols = cand.rows(), cand.indices.astype(np.int64)
    keep = ok.all(axis=0)
    if k_best is not None:
        keep[keep] = _keep_k_best(rows[keep], cols[keep], cost[keep], k_best)
    nat = np.flatnonzero(has_next[:-1])
    graph = TransitionGraph.from_edges(np.r_[rows[keep], nat], np.r_[cols[keep], nat + 1],
                                       np.r_[cost[keep], np.zeros(nat.size)], n=has_next.shape[0],
                                       k_best=k_best, edges_before_pruning=int(keep.sum() + nat.size),
                                       candidates=int(rows.shape[0]))
    return remove_dead_ends(graph), float(ok.mean()) if ok.size else 0.0


class SparseSource:
    """What ``vsprite train`` needs, from ``candidates.h5``: features of labelled
    transitions (looked up, or computed on demand for pairs that are not
    candidates), their L2 baseline, and the transition graph."""

    name = "candidates.h5"

    def __init__(self, folder: str | os.PathLike, lib: SpriteLibrary):
        self.folder, self.has_next = Path(folder), lib.has_next()
        self.cand = load_candidates(folder)
        self.keys = self.cand.rows() * lib.n + self.cand.indices

    def pair_features(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(2, 6, M) float32 features of (i, j−1) and (i+1, j) (see module docstring)."""
        key = np.asarray(i, np.int64) * self.has_next.shape[0] + np.asarray(j, np.int64)
        pos = np.clip(np.searchsorted(self.keys, key), 0, max(self.keys.shape[0] - 1, 0))
        found = self.keys[pos] == key if self.keys.size else np.zeros(key.shape, bool)
        out = np.empty((2, 6, key.shape[0]), np.float32)
        out[:, :, found] = self.cand.features[:, :, pos[found]]
        miss = ~found
        if miss.any():
            out[:, :, miss] = block_features(str(self.folder / "sprites.h5"), i[miss], j[miss],
                                             min_speed=MIN_SPEED)
        return out

    def transition_features(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(M, 6) float64 mean of the two pairs' features (``labels.transition_features``)."""
        return self.pair_features(i, j).mean(axis=0, dtype=np.float64).T

    def stack(self) -> np.ndarray:
        """(N, S, S, 4) uint8 analysis stack (read once per process)."""
        return library_arrays(self.folder / "sprites.h5").stack

    def pair_l2(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(2, M) float32 L2 baseline of (i, j−1) and (i+1, j)."""
        stack = self.stack()
        return np.stack([prune.pair_l2(stack, i, j - 1), prune.pair_l2(stack, i + 1, j)])

    def l2_transition(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """(M, 1) float64 mean L2 of the two pairs."""
        return self.pair_l2(i, j).mean(axis=0, dtype=np.float64)[:, None]

    def graph(self, clf, k_best: int | None):
        return transition_graph(self.has_next, self.cand, clf, k_best=k_best)


def agreement(dense, pruned, *, best: int = 50) -> float:
    """Share of the transitions of ``dense`` among each row's ``best`` cheapest
    (ties by j) that ``pruned`` offers too — how much candidate pruning loses.
    Natural successors (always in both) are left out.

    Parameters
    ----------
    dense, pruned : TransitionGraph
        Of the same library (the dense oracle and the candidate path).
    best : int

    Returns
    -------
    float in [0, 1] (1.0 when ``dense`` has no transitions).
    """
    rows = np.repeat(np.arange(dense.n), np.diff(dense.indptr))
    cols = dense.indices.astype(np.int64)
    jump = cols != rows + 1
    rows, cols = rows[jump], cols[jump]
    top = _keep_k_best(rows, cols, dense.cost[jump].astype(np.float64), best)
    have = pruned.to_csr()
    have.data = np.ones_like(have.data)
    hit = np.asarray(have[rows[top], cols[top]]).reshape(-1) > 0
    return float(hit.mean()) if hit.size else 1.0


def features_stage(folder: str | os.PathLike, *, candidates: int | None = None, dense: bool = False,
                   dask: str | None = None, block: int | None = None, l2_filter: int = 0,
                   quiet: bool = True) -> Path:
    """``vsprite features DIR``: the dense ``features.h5`` for small libraries, the
    candidate path (``candidates.h5``, :func:`compute_candidates`) above
    :data:`SPARSE_ABOVE` samples, with ``candidates`` (K) or with ``dask``
    (which farms out candidate blocks); ``dense`` forces ``features.h5``."""
    from .features import BLOCK, compute_features

    with _store.open_checked(Path(folder) / "sprites.h5", kind="sprites", format_version=1,
                             datasets=("frame",)) as f:
        n = int(f["frame"].shape[0])
    if dense and dask:
        raise ParameterError("--dask runs the candidate path; drop --dense (or --dask)")
    if dask or use_sparse(n, candidates=candidates, dense=dense):
        return compute_candidates(folder, k=DEFAULT_K if candidates is None else candidates,
                                  block=block or (DASK_BLOCK if dask else ROW_BLOCK), dask=dask,
                                  quiet=quiet)
    return compute_features(folder, block=block or BLOCK, l2_filter=l2_filter, quiet=quiet)
