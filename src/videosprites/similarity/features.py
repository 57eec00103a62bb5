"""The six pair features of §2 of Schödl & Essa (NIPS 2000), and ``features.h5``,
which holds them and the L2 baseline of :mod:`videosprites.similarity.l2`.

For samples i and j of the aligned analysis stack (straight RGB and alpha scaled
to [0, 1], P = S·S canvas pixels), the features are, in this order:

0. |‖v_i‖ − ‖v_j‖|, velocity magnitude difference (source px/frame);
1. the angle between v_i and v_j in [0, π] (rad). Below ``min_speed`` a
   velocity's direction is noise: when exactly one of the two speeds is below it
   the angle is the neutral π/2 (the mean angle between independent random
   directions), when both are, 0 (two resting samples agree); never NaN. An
   angle measured between two faster velocities is scaled by
   w = min(1, min(‖v_i‖, ‖v_j‖) / 0.5 px/frame) (``pair_kernels.angle_weight``,
   ours): a slow velocity's direction is mostly noise;
2. Σ_p min(α_i[p], α_j[p])·‖rgb_i[p] − rgb_j[p]‖₂, colour L2 weighted by the
   smaller alpha (canvas pixels × colour distance in [0, √3]);
3. Σ_p |α_i[p] − α_j[p]|, alpha difference (canvas pixels);
4. ‖c̄_i − c̄_j‖₂ with c̄ = Σ_p α·rgb / Σ_p α the alpha-weighted mean colour
   (0 for a sample with no alpha);
5. |area_i − area_j|, blob-area difference, ``SpriteLibrary.area`` (source px).

All six are symmetric; the pixel terms 2 and 3 come from one fused numba kernel
(:mod:`videosprites.similarity.kernels`) that visits each unordered pair once.
"""
from __future__ import annotations

import concurrent.futures
import contextlib
import json
import os
from pathlib import Path
from typing import NamedTuple

import h5py
import numpy as np

from . import kernels as _kernels, pair_kernels as _pair_kernels
from .align import ALIGN, heading_aligned
from .l2 import chain_extent, l2_rows, l2_vectors
from .. import _store
from .._progress import bar
from ..errors import InputError, ParameterError
from ..library import SpriteLibrary

FORMAT_VERSION = 1
#: Names of the six features, in the order of the ``features`` dataset.
FEATURE_NAMES = ("speed", "angle", "colour", "alpha", "mean_colour", "area")
#: Speed (source px/frame) below which a velocity has no direction.
MIN_SPEED = 0.1
#: Angle (rad) of a pair where exactly one speed is below ``min_speed``.
NEUTRAL_ANGLE = np.pi / 2
#: Rows of the pair matrices computed and written at a time.
BLOCK = 256


class Side(NamedTuple):
    """Per-sample inputs of the kernels for the samples of one side (rows or
    columns) of a pair block, or of a whole library (:func:`prepare_side`)."""

    planes: _kernels.Planes
    velocity: np.ndarray   # (n, 2) float64
    mean_rgb: np.ndarray   # (n, 3) float64
    area: np.ndarray       # (n,) float64


def planes(stack: np.ndarray) -> np.ndarray:
    """Channel planes of an analysis stack, the input of the pixel kernel.

    Parameters
    ----------
    stack : (N, S, S, 4) uint8 ndarray
        Straight-alpha RGBA.

    Returns
    -------
    (N, 4, S·S) float32 ndarray
        R, G, B in [0, 1] and alpha in 0…255 (integer-valued, so that sums of
        alpha are exact), one contiguous run of pixels per channel.
    """
    flat = stack.reshape(stack.shape[0], -1, 4).transpose(0, 2, 1)
    out = np.ascontiguousarray(flat, dtype=np.float32)
    out[:, :3] *= np.float32(1 / 255)
    return out


def prepare_side(stack: np.ndarray, velocity: np.ndarray, area: np.ndarray, name: str = "rows") -> Side:
    """Checked :class:`Side` of (N, S, S, 4) uint8 ``stack``, (N, 2) ``velocity`` and
    (N,) ``area``; ``name`` is the parameter suffix in error messages."""
    stack, velocity, area = np.asarray(stack), np.asarray(velocity, float), np.asarray(area, float)
    n = stack.shape[0] if stack.ndim else -1
    square = stack.ndim == 4 and stack.shape[1] == stack.shape[2]
    if stack.dtype != np.uint8 or not square or stack.shape[3] != 4:
        raise ParameterError(f"stack_{name} must be an (N, S, S, 4) uint8 RGBA stack, got "
                             f"{stack.dtype} {stack.shape}; use SpriteLibrary.stack")
    if velocity.shape != (n, 2) or area.shape != (n,):
        raise ParameterError(f"velocity_{name} must be ({n}, 2) and area_{name} ({n},), got "
                             f"{velocity.shape} and {area.shape}; pass the same samples as the stack")
    pixels, mean_rgb = _pair_kernels.prepare_stack(stack)
    return Side(pixels, velocity, mean_rgb, area)


def library_side(stack: np.ndarray, velocity: np.ndarray, area: np.ndarray) -> Side:
    """:func:`prepare_side` of a library's images as the pixel features compare
    them: centroid-aligned and turned to a common heading
    (:func:`align.heading_aligned`)."""
    return prepare_side(heading_aligned(stack, velocity), velocity, area)


def _block(x: Side, y: Side, rows: np.ndarray, cols: np.ndarray, *, min_speed: float,
           upper: bool) -> np.ndarray:
    """(6, R, C) float32 features of samples ``rows`` of ``x`` × ``cols`` of ``y``
    (ascending index arrays); ``upper``: see ``_kernels.pixel_terms``."""
    if x.planes.data.shape[2] != y.planes.data.shape[2]:
        raise ParameterError(f"row and column stacks must have the same canvas, got "
                             f"{x.planes.data.shape[2]} and {y.planes.data.shape[2]} pixels")
    out = np.empty((6, rows.shape[0], cols.shape[0]), np.float32)
    _pair_kernels.sample_terms(tuple(a[rows] for a in x[1:]), tuple(a[cols] for a in y[1:]),
                          min_speed=min_speed, neutral=NEUTRAL_ANGLE, out=out)
    _kernels.pixel_terms(x.planes, y.planes, rows=rows, cols=cols, upper=upper, out=out[2:4])
    return out


def _all(side: Side) -> np.ndarray:
    return np.arange(side.area.shape[0])


def pair_features_block(stack_rows: np.ndarray, stack_cols: np.ndarray, velocity_rows: np.ndarray,
                        velocity_cols: np.ndarray, area_rows: np.ndarray, area_cols: np.ndarray, *,
                        min_speed: float = MIN_SPEED) -> np.ndarray:
    """The six features of every pair (row sample i, column sample j).

    Parameters
    ----------
    stack_rows, stack_cols : (R, S, S, 4) and (C, S, S, 4) uint8 ndarray
        Aligned straight-alpha analysis stacks (``SpriteLibrary.stack`` rows).
    velocity_rows, velocity_cols : (R, 2) and (C, 2) float ndarray
        px/frame, (x, y), y down.
    area_rows, area_cols : (R,) and (C,) float ndarray
        Sum of alpha in source px (``SpriteLibrary.area``).
    min_speed : float
        Speed (px/frame) below which a velocity has no direction (feature 1).

    Returns
    -------
    (6, R, C) float32 ndarray
        Features in the order of :data:`FEATURE_NAMES` (module docstring).

    References
    ----------
    Schödl & Essa, "Machine Learning for Video-Based Rendering", NIPS 2000, §2.
    """
    rows = prepare_side(stack_rows, velocity_rows, area_rows, "rows")
    cols = prepare_side(stack_cols, velocity_cols, area_cols, "cols")
    return _block(rows, cols, _all(rows), _all(cols), min_speed=min_speed, upper=False)


def pair_features(stack: np.ndarray, velocity: np.ndarray, area: np.ndarray, *,
                  min_speed: float = MIN_SPEED) -> np.ndarray:
    """The six features of every ordered pair (i, j) of one library, each unordered
    pair computed once.

    Parameters
    ----------
    stack : (N, S, S, 4) uint8 ndarray
    velocity : (N, 2) float ndarray
    area : (N,) float ndarray
    min_speed : float

    Returns
    -------
    (6, N, N) float32 ndarray
        Symmetric in (i, j); zero on the diagonal.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> stack = rng.integers(0, 256, (3, 8, 8, 4), dtype=np.uint8)
    >>> f = pair_features(stack, rng.normal(size=(3, 2)), rng.random(3))
    >>> f.shape, bool((f == f.transpose(0, 2, 1)).all()), float(abs(f[:, 1, 1]).max())
    ((6, 3, 3), True, 0.0)
    """
    side = prepare_side(stack, velocity, area, "rows")
    return _block(side, side, _all(side), _all(side), min_speed=min_speed, upper=True)


def pair_features_pairs(stack: np.ndarray, velocity: np.ndarray, area: np.ndarray, i: np.ndarray,
                        j: np.ndarray, *, min_speed: float = MIN_SPEED) -> np.ndarray:
    """The six features of the given pairs (i_k, j_k) only (candidate or labelled pairs).

    Parameters
    ----------
    stack : (N, S, S, 4) uint8 ndarray
    velocity : (N, 2) float ndarray
    area : (N,) float ndarray
    i, j : (K,) int ndarray
        Sample indices in [0, N).
    min_speed : float

    Returns
    -------
    (6, K) float32 ndarray
        Equal to ``pair_features(stack, velocity, area)[:, i, j]``.
    """
    return side_pair_features(prepare_side(stack, velocity, area, "rows"), i, j, min_speed=min_speed)


def side_pair_features(side: Side, i: np.ndarray, j: np.ndarray, *, min_speed: float) -> np.ndarray:
    """:func:`pair_features_pairs` on a prepared library (:func:`prepare_side`):
    each unordered pair once, by the per-pair kernel ``_pair_kernels.pair_terms`` (issue 6)."""
    n = side.area.shape[0]
    i, j = _pair_indices(i, j, n)
    keys, back = np.unique(np.minimum(i, j) * n + np.maximum(i, j), return_inverse=True)
    a, b = np.divmod(keys, n)                   # a ascending: row samples stay in cache
    values = _pair_kernels.pair_terms(side.planes, side[1:], a, b, min_speed=min_speed, neutral=NEUTRAL_ANGLE)
    return values[:, back.reshape(-1)]


def _pair_indices(i, j, n: int) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.asarray(i, np.int64), np.asarray(j, np.int64)
    inside = i.size == 0 or (min(i.min(), j.min()) >= 0 and max(i.max(), j.max()) < n)
    if i.shape != j.shape or i.ndim != 1 or not inside:
        raise ParameterError(f"i and j must be (K,) sample indices in [0, {n}) of equal length, "
                             f"got shapes {i.shape} and {j.shape}; pass candidate pair lists")
    return i, j


def _write_upper(ds: h5py.Dataset, lo: int, hi: int, upper: np.ndarray) -> None:
    """Write the (..., hi−lo, N−lo) block ``upper`` of a symmetric (..., N, N)
    dataset at rows lo:hi, columns lo:N, and its transpose at rows lo:N, columns
    lo:hi, so the blocks before and after fill the rest without reading back."""
    ds[..., lo:hi, lo:] = upper
    ds[..., lo:, lo:hi] = np.swapaxes(upper, -1, -2)


def _open_partial(path: Path, n: int, params: dict, inputs: dict) -> h5py.File:
    """The resumable partial file (``_store.resume_partial``): reopened when it was
    started with the same input and parameters, else new with empty datasets."""
    def create(f: h5py.File) -> None:
        c = min(params["block"], n)
        f.create_dataset("features", (6, n, n), np.float32, chunks=(1, c, c))
        f.create_dataset("l2", (n, n), np.float32, chunks=(c, c))
        f.create_dataset("done", (-(-n // c),), bool)

    key = json.dumps({"n": n, "params": params, "inputs": inputs}, sort_keys=True)
    return _store.resume_partial(path, key, create)


def _fill(f: h5py.File, lib: SpriteLibrary, side: Side, params: dict, quiet: bool) -> None:
    """Compute and write every row block not yet marked done, in order."""
    n, b, m = lib.n, params["block"], params["l2_filter"]
    vectors, extent = l2_vectors(lib.stack), chain_extent(lib.has_next())
    done = f["done"]
    pairs = [(n - k * b) * min(b, n - k * b) for k in range(done.shape[0])]
    with bar(total=sum(pairs), desc="features", unit="pair", quiet=quiet) as progress:
        for k, finished in enumerate(done[()]):
            lo, hi = k * b, min(n, (k + 1) * b)
            if not finished:
                feats = _block(side, side, np.arange(lo, hi), np.arange(lo, n),
                               min_speed=params["min_speed"], upper=True)
                _write_upper(f["features"], lo, hi, feats)
                _write_upper(f["l2"], lo, hi, l2_rows(vectors, lo, hi, extent, m))
                done[k] = True
                f.flush()
            progress.update(pairs[k])


def _check_options(block: int, l2_filter: int, min_speed: float) -> None:
    if int(block) != block or block < 1:
        raise ParameterError(f"block must be a whole number ≥ 1, got {block}; try --block {BLOCK}")
    if int(l2_filter) != l2_filter or l2_filter < 0:
        raise ParameterError(f"l2_filter must be a whole number ≥ 0, got {l2_filter}; try 0 or 2")
    if not min_speed >= 0:
        raise ParameterError(f"min_speed must be ≥ 0 px/frame, got {min_speed}; try {MIN_SPEED}")


@contextlib.contextmanager
def hashing(path: Path):
    """Yield a future of ``_store.sha256_file(path)`` computed on a thread while the
    caller reads and prepares the library: hashlib releases the GIL, so hashing
    ``sprites.h5`` (0.2 s for the mouse's 260 MB) overlaps numba's start-up."""
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        yield pool.submit(_store.sha256_file, path)


def compute_features(folder: str | os.PathLike, *, block: int = BLOCK, l2_filter: int = 0,
                     min_speed: float = MIN_SPEED, quiet: bool = True) -> Path:
    """Compute ``DIR/features.h5`` from ``DIR/sprites.h5``, resumably.

    Row blocks of ``block`` samples are computed (each unordered pair once) and
    written to ``DIR/features.h5.partial``; a run interrupted at any point and
    started again with the same ``sprites.h5`` and parameters continues after the
    last finished block. The finished file is renamed to ``features.h5``.

    Parameters
    ----------
    folder : path
        Project folder holding ``sprites.h5``.
    block : int
        Rows per block (memory grows as 6·block·N float32).
    l2_filter : int
        Dynamics filter half-width m of the L2 baseline (:func:`.l2.l2_distance`).
    min_speed : float
        Speed (px/frame) below which a velocity has no direction (feature 1).
    quiet : bool
        No progress bar.

    Returns
    -------
    Path
        ``DIR/features.h5`` with ``features`` (6, N, N) float32 and ``l2`` (N, N) float32.
    """
    folder = Path(folder)
    src = _store.require(folder / "sprites.h5")
    _check_options(block, l2_filter, min_speed)
    with hashing(src) as digest:
        lib = SpriteLibrary.load(src)
        if lib.n == 0:
            raise InputError(f"{src} has no samples; rerun `vsprite extract` with other settings")
        side = library_side(lib.stack, lib.velocity, lib.area)
        inputs = {"sprites.h5": digest.result()}
    params = {"block": int(block), "l2_filter": int(l2_filter), "min_speed": float(min_speed),
              "features": list(FEATURE_NAMES), "align": ALIGN, "angle": _pair_kernels.ANGLE,
              "l2": "premultiplied RGBA in [0, 1]"}
    partial, out = folder / "features.h5.partial", folder / "features.h5"
    with _open_partial(partial, lib.n, params, inputs) as f:
        _fill(f, lib, side, params, quiet)
        del f["done"], f.attrs["resume_key"]
        _store.stamp(f, kind="features", format_version=FORMAT_VERSION, params=params, inputs=inputs)
    return _store.finish_partial(partial, out)


def load_features(folder: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read ``DIR/features.h5``, checking that ``sprites.h5`` has not changed since.

    Returns
    -------
    features : (6, N, N) float32 ndarray
        In the order of :data:`FEATURE_NAMES`.
    l2 : (N, N) float32 ndarray
        The L2 baseline.
    """
    folder = Path(folder)
    path = folder / "features.h5"
    with _store.open_checked(path, kind="features", format_version=FORMAT_VERSION,
                             datasets=("features", "l2")) as f:
        _store.check_fresh(path, _store.inputs_of(f), folder)
        return f["features"][()], f["l2"][()]
