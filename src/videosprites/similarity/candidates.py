"""The six features of candidate transitions only, and their file ``candidates.h5``
(issue 6: libraries of 20,000+ samples).

For each sample i with a natural successor, :mod:`videosprites.similarity.prune` picks K
candidate transitions i→j; this module computes the exact features (§2 of
Schödl & Essa, NIPS 2000) of the two pairs that judge each of them, (i, j−1)
and (i+1, j), in row blocks written as they finish — resumable, and optionally
farmed out to a Dask cluster (:mod:`videosprites.similarity.dask_blocks`). T is then computed
from ``candidates.h5`` in row blocks too (:mod:`videosprites.similarity.candidate_graph`).
Memory grows with N·K, never N².

``candidates.h5`` (kind ``"candidates"``): ``indptr`` (N+1,) int64 and
``indices`` (E,) int32, the candidate transitions as CSR (row i's j ascending),
and ``features`` (2, 6, E) float32: ``[0]`` the features of (i, j−1), ``[1]``
those of (i+1, j), in the order of ``features.FEATURE_NAMES``.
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

from .. import _store
from . import prune
from .._progress import bar
from ..errors import InputError, ParameterError
from .features import MIN_SPEED, Side, hashing, side_pair_features
from .features import library_side as library_side_of
from .align import ALIGN
from .pair_kernels import ANGLE
from ..library import FORMAT_VERSION as SPRITES_VERSION, successors_in

FORMAT_VERSION = 1
#: Candidate transitions per sample (besides the natural successor), at most.
DEFAULT_K = 300
#: Default K is N / K_SHARE for smaller libraries, but at least MIN_K.
K_SHARE = 16
MIN_K = 50
#: Libraries with more samples than this use candidates by default.
SPARSE_ABOVE = 4000
#: Share of each sample's K candidates reserved for the library's other symmetric
#: variants (``sprites.h5`` ``variant``), split equally among them; the rest are
#: searched in its own variant. Without it the K nearest of a sample lie almost
#: all in its own variant (the mouse, topdown: 0.6 % of the edges joined two
#: variants), so no transition between variants was ever scored.
VARIANT_SHARE = 0.5
#: Samples (rows) per resumable block.
ROW_BLOCK = 2048
#: Default block with --dask: enough blocks to keep several workers busy.
DASK_BLOCK = 512


class Candidates(NamedTuple):
    """Candidate transitions and their pair features (see the module docstring)."""

    indptr: np.ndarray     #: (N + 1,) int64
    indices: np.ndarray    #: (E,) int32
    features: np.ndarray | None   #: (2, 6, E) float32 (None: not read)

    def rows(self) -> np.ndarray:
        """(E,) int64 sample i of each candidate transition."""
        return np.repeat(np.arange(self.indptr.shape[0] - 1), np.diff(self.indptr))


# ---------------------------------------------------------------- features of transitions

def transition_pair_features(side: Side, i: np.ndarray, j: np.ndarray, *,
                             min_speed: float = MIN_SPEED) -> np.ndarray:
    """Features of the pairs (i, j−1) and (i+1, j) of transitions i→j.

    Parameters
    ----------
    side : features.Side
        The library, ``features.prepare_side(stack, velocity, area)``.
    i, j : (M,) int ndarray
        Transitions; i+1 and j−1 must be samples.

    Returns
    -------
    (2, 6, M) float32 ndarray
        ``[0, :, m]`` = ``pair_features(...)[:, i_m, j_m − 1]``, ``[1, :, m]`` for (i_m + 1, j_m).
    """
    i, j = np.asarray(i, np.int64), np.asarray(j, np.int64)
    values = side_pair_features(side, np.concatenate([i, i + 1]), np.concatenate([j - 1, j]),
                                min_speed=min_speed)
    return values.reshape(6, 2, -1).transpose(1, 0, 2).copy()


class Arrays(NamedTuple):
    """What the candidate path reads from ``sprites.h5`` (no crops)."""

    stack: np.ndarray      #: (N, S, S, 4) uint8
    velocity: np.ndarray   #: (N, 2) float64, px/frame
    area: np.ndarray       #: (N,) float64
    has_next: np.ndarray   #: (N,) bool, ``SpriteLibrary.has_next()``
    variant: np.ndarray    #: (N,) uint8 symmetric variant (0 before format_version 3)


@functools.lru_cache(maxsize=1)
def _library_arrays(path: str, mtime_ns: int) -> Arrays:
    with _store.open_checked(path, kind="sprites", format_version=SPRITES_VERSION,
                             datasets=("stack", "velocity", "area", "run", "frame")) as f:
        variant = f["variant"][()] if "variant" in f else np.zeros(f["area"].shape[0], np.uint8)
        return Arrays(f["stack"][()], f["velocity"][()], f["area"][()], successors_in(f), variant)


def library_arrays(path: str | os.PathLike) -> Arrays:
    """:class:`Arrays` of ``sprites.h5``, cached per process (a Dask worker reads
    them once for all its blocks)."""
    return _library_arrays(str(path), os.stat(path).st_mtime_ns)


@functools.lru_cache(maxsize=1)
def _library_side(path: str, mtime_ns: int) -> Side:
    lib = _library_arrays(path, mtime_ns)
    return library_side_of(lib.stack, lib.velocity, lib.area)


def library_side(path: str | os.PathLike) -> Side:
    """``features.library_side`` of ``sprites.h5`` (the kernels' planes, 16 bytes
    per canvas pixel and sample), made once per process for all row blocks."""
    return _library_side(str(path), os.stat(path).st_mtime_ns)


def warm_worker(sprites_path: str, *, threads: int | None = None) -> None:
    """Read ``sprites.h5``, make its :func:`library_side` and load the pair kernel
    on a Dask worker, while the client still runs the descriptor search."""
    with _limited(threads):
        side_pair_features(library_side(sprites_path), np.zeros(1), np.zeros(1), min_speed=MIN_SPEED)


def block_features(sprites_path: str, i: np.ndarray, j: np.ndarray, *, min_speed: float,
                   threads: int | None = None) -> np.ndarray:
    """:func:`transition_pair_features` of one row block, reading ``sprites.h5``
    (the task a Dask worker runs); ``threads`` limits numba and BLAS threads."""
    with _limited(threads):
        return transition_pair_features(library_side(sprites_path), i, j, min_speed=min_speed)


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

def default_k(n: int) -> int:
    """Default candidates per sample for N samples: N / :data:`K_SHARE` clipped to
    [:data:`MIN_K`, :data:`DEFAULT_K`] (the mouse's 2,314 samples: 144). A few
    hundred partners per sample suffice whatever N (issue 6); a small library needs
    fewer (the dense T of the mouse accepts about 11 transitions per row), and K
    near N would cost more than the dense path."""
    return int(np.clip(n // K_SHARE, MIN_K, DEFAULT_K))


def _check_options(k: int | None, block: int) -> None:
    if k is not None and (int(k) != k or k < 1):
        raise ParameterError(f"--candidates must be a whole number ≥ 1, got {k!r}; try {DEFAULT_K}")
    if int(block) != block or block < 1:
        raise ParameterError(f"block must be a whole number ≥ 1, got {block!r}; try {ROW_BLOCK}")


def variant_quota(k: int, variants: int, *, share: float = VARIANT_SHARE) -> tuple[int, int]:
    """Candidates per sample searched in its own variant and in each other one.

    Parameters
    ----------
    k : int, candidates per sample (≥ 1).
    variants : int, symmetric variants in the library (≥ 1).
    share : float in [0, 1), part of ``k`` reserved for the other variants.

    Returns
    -------
    (own, other) : ints with own + (variants − 1)·other = k, other ≥ 1 when
    there are other variants and ``k`` allows it (K = 300, 8 variants: 153 and 21).
    """
    if variants < 2:
        return int(k), 0
    other = max(1, int(k * share) // (variants - 1)) if k >= variants else 0
    return int(k) - other * (variants - 1), other


def variant_candidates(desc: np.ndarray, has_next: np.ndarray, variant: np.ndarray, k: int, *,
                       share: float = VARIANT_SHARE, block: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """``prune.candidate_transitions`` with a quota per symmetric variant: for
    each sample i with a successor, its ``own`` nearest transitions i→j inside
    its variant and its ``other`` nearest in each other variant
    (:func:`variant_quota`), by the same descriptor distance
    ‖t_i − u_j‖² (the transitions still face the same features and classifier).

    Parameters
    ----------
    desc : (N, F) float32 ndarray, ``prune.descriptors``.
    has_next : (N,) bool ndarray; a natural successor stays inside its variant.
    variant : (N,) int ndarray, variant id of each sample.
    k : int, candidates per sample (≥ 1), besides the natural successor.

    Returns
    -------
    indptr : (N + 1,) int64 ndarray; indices : (E,) int32 ndarray, CSR with
    row i's j ascending (one variant: equal to ``prune.candidate_transitions``).
    """
    if int(k) != k or k < 1:
        raise ParameterError(f"candidates must be a whole number ≥ 1, got {k!r}; try {DEFAULT_K}")
    rows, t, cols, u = prune.transition_descriptors(desc, np.asarray(has_next, bool))
    row_var, col_var = np.asarray(variant)[rows], np.asarray(variant)[cols]
    ids = np.unique(row_var)
    own, other = variant_quota(int(k), len(ids), share=share)
    pairs_i, pairs_j = [], []
    for a in ids:
        ra = np.flatnonzero(row_var == a)
        for b in ids:
            cb = np.flatnonzero(col_var == b)
            # inside a variant the natural successor cols[m] of rows[m] has the same position m
            exclude = np.arange(ra.shape[0]) if a == b else None
            nn = prune.nearest(t[ra], u[cb], own if a == b else other, exclude=exclude, block=block)
            pairs_i.append(np.repeat(rows[ra], nn.shape[1]))
            pairs_j.append(cols[cb][nn].reshape(-1))
    i, j = np.concatenate(pairs_i), np.concatenate(pairs_j)
    order = np.lexsort((j, i))
    counts = np.bincount(i, minlength=has_next.shape[0])
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64), j[order].astype(np.int32)


def _search(lib: Arrays, params: dict) -> tuple[np.ndarray, np.ndarray]:
    """The candidate lists (indptr, indices) of the descriptor search
    (:mod:`videosprites.similarity.prune`), with :func:`variant_candidates`' quotas."""
    thumbs = prune.thumbnails(lib.stack, side=params["thumb"])
    desc = prune.descriptors(thumbs, lib.velocity, lib.area, components=params["components"])
    return variant_candidates(desc, lib.has_next, lib.variant, params["k"], share=params["variant_share"])


def _setup(indptr: np.ndarray, indices: np.ndarray, block: int):
    """``create`` of ``_store.resume_partial`` for ``candidates.h5.partial``: lists, empty features."""
    def create(f: h5py.File) -> None:
        f.create_dataset("indptr", data=indptr)
        f.create_dataset("indices", data=indices)
        f.create_dataset("features", (2, 6, indices.shape[0]), np.float32,
                         chunks=(2, 6, max(1, min(indices.shape[0], 1 << 16))))
        f.create_dataset("done", (-(-(indptr.shape[0] - 1) // block),), bool)
    return create


def _jobs(f: h5py.File, block: int) -> list[tuple[int, tuple]]:
    """(block number, (i, j)) of each row block not yet done: the candidate
    transitions of samples k·block … (k+1)·block − 1."""
    indptr, indices = f["indptr"][()], f["indices"][()]
    rows = np.repeat(np.arange(indptr.shape[0] - 1), np.diff(indptr))
    jobs = []
    for k, finished in enumerate(f["done"][()]):
        if not finished:
            lo, hi = block_span(indptr, k, block)
            jobs.append((k, (rows[lo:hi], indices[lo:hi].astype(np.int64))))
    return jobs


def block_span(indptr: np.ndarray, k: int, block: int) -> tuple[int, int]:
    """CSR positions [lo, hi) of the candidates of row block k."""
    return int(indptr[k * block]), int(indptr[min(k * block + block, indptr.shape[0] - 1)])


def _fill(f: h5py.File, src: Path, params: dict, client, quiet: bool) -> None:
    """Compute and write every row block not yet done, locally or on Dask."""
    block, indptr = params["block"], f["indptr"][()]
    jobs = _jobs(f, block)
    kwargs = {"min_speed": params["min_speed"]}
    if client is None:
        results = ((k, block_features(str(src), i, j, **kwargs)) for k, (i, j) in jobs)
    else:
        from .dask_blocks import run_blocks, worker_threads

        results = run_blocks(client, block_features, [(k, (str(src), i, j)) for k, (i, j) in jobs],
                             threads=worker_threads(client), **kwargs)
    with bar(total=sum(j[1][0].shape[0] for j in jobs), desc="candidate features", unit="transition",
             quiet=quiet) as progress:
        for k, values in results:
            lo, hi = block_span(indptr, k, block)
            f["features"][:, :, lo:hi] = values
            f["done"][k] = True
            f.flush()
            progress.update(hi - lo)


def _warm_workers(client, src: Path) -> list:
    """Futures of :func:`warm_worker` on every Dask worker (none without Dask)."""
    if client is None:
        return []
    from .dask_blocks import on_every_worker, worker_threads

    return on_every_worker(client, warm_worker, str(src), threads=worker_threads(client))


def compute_candidates(folder: str | os.PathLike, *, k: int | None = None, block: int = ROW_BLOCK,
                       min_speed: float = MIN_SPEED, dask: str | None = None, quiet: bool = True) -> Path:
    """Compute ``DIR/candidates.h5`` from ``DIR/sprites.h5``, resumably.

    The descriptor search (:mod:`videosprites.similarity.prune`) picks ``k`` candidate
    transitions per sample; their pair features are computed in row blocks of
    ``block`` samples and written to ``DIR/candidates.h5.partial`` as each block
    finishes. A run interrupted at any point and started again with the same
    ``sprites.h5`` and parameters continues after the finished blocks.

    Parameters
    ----------
    folder : path
        Project folder holding ``sprites.h5``.
    k : int, optional
        Candidate transitions per sample; default :func:`default_k`.
    block : int
        Samples per block (memory grows as block·k).
    min_speed : float
        Speed (px/frame) below which a velocity has no direction.
    dask : str, optional
        Dask scheduler address (``tcp://HOST:PORT``) or ``local:N``: blocks run as
        futures there (:mod:`videosprites.similarity.dask_blocks`); results equal the local run.
    quiet : bool

    Returns
    -------
    Path of ``DIR/candidates.h5``.
    """
    folder = Path(folder)
    src = _store.require(folder / "sprites.h5")
    _check_options(k, block)
    from .dask_blocks import connect

    with connect(dask) if dask else contextlib.nullcontext() as client:  # fail before writing
        warm = _warm_workers(client, src)
        with hashing(src) as digest:
            lib = library_arrays(src)
            if lib.area.shape[0] < 2:
                raise InputError(f"{src} has fewer than 2 samples; rerun `vsprite extract` with other settings")
            k = default_k(lib.area.shape[0]) if k is None else k
            params = {"k": int(k), "block": int(block), "min_speed": float(min_speed), "thumb": prune.THUMB,
                      "components": prune.COMPONENTS, "weights": list(prune.WEIGHTS), "align": ALIGN,
                      "angle": ANGLE, "variant_share": VARIANT_SHARE}
            lists = _search(lib, params)    # deterministic: equal to a partial file's lists
            if client is None:
                library_side(src)           # the kernels' inputs, made while the file is hashed
            inputs = {"sprites.h5": digest.result()}
        partial, out = folder / "candidates.h5.partial", folder / "candidates.h5"
        key = json.dumps({"n": lib.area.shape[0], "params": params, "inputs": inputs}, sort_keys=True)
        with _store.resume_partial(partial, key, _setup(*lists, params["block"])) as f:
            _fill(f, src, params, client, quiet)
            del f["done"], f.attrs["resume_key"], warm    # warm-up futures lived until the blocks were done
            _store.stamp(f, kind="candidates", format_version=FORMAT_VERSION, params=params, inputs=inputs)
    return _store.finish_partial(partial, out)


def open_checked(path: Path) -> h5py.File:
    """``candidates.h5`` at ``path`` open for reading, checked (kind, version, datasets)."""
    return _store.open_checked(path, kind="candidates", format_version=FORMAT_VERSION,
                               datasets=("indptr", "indices", "features"))


def open_candidates(folder: str | os.PathLike) -> h5py.File:
    """``DIR/candidates.h5`` open for reading, checked (kind, version, datasets) and
    fresh (``sprites.h5`` has not changed since)."""
    path = Path(folder) / "candidates.h5"
    f = open_checked(path)
    try:
        _store.check_fresh(path, _store.inputs_of(f), Path(folder))
    except BaseException:
        f.close()
        raise
    return f


def load_candidates(folder: str | os.PathLike, *, features: bool = True) -> Candidates:
    """Read ``DIR/candidates.h5`` (:func:`open_candidates`); with ``features=False``
    only the lists (``Candidates.features`` is None)."""
    with open_candidates(folder) as f:
        return Candidates(f["indptr"][()], f["indices"][()], f["features"][()] if features else None)
