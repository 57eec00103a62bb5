"""One consistency check per stage file, called by its loader after the
checksums (``_store.verify``) passed: shapes, index ranges, CSR structure,
finite values. A file that fails is refused with a "rerun STAGE" message
instead of reaching a kernel that would read out of bounds."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import FormatError, ParameterError


def _fail(path: Path, what: str, maker: str) -> FormatError:
    return FormatError(f"{path} is inconsistent ({what}); rerun `{maker}`")


def _shape_ok(a: np.ndarray, shape: tuple) -> bool:
    """``a.shape`` matches ``shape`` (None = any length)."""
    return a.ndim == len(shape) and all(s is None or s == t for s, t in zip(shape, a.shape))


def _finite(a: np.ndarray) -> bool:
    return bool(np.isfinite(a).all()) if a.dtype.kind == "f" else True


def sprites(path: Path, arrays: dict, fps: float, stack_scale: float) -> None:
    """Check the arrays of ``sprites.h5`` (see :class:`SpriteLibrary` for the shapes).

    Parameters
    ----------
    arrays : dict of name → ndarray: crops (P,), crop_offsets (N + 1,),
        crop_shapes (N, 2), crop_origin (N, 2), frame (N,), position (N, 2),
        velocity (N, 2), area (N,), run (N,), background (H, W, 3), stack (N | 0, S, S, 4);
        since format_version 2 also flags (N,) and light (N,), since 3 variant (N,).
    """
    maker = f"vsprite extract VIDEO -o {path.parent}"
    n = arrays["frame"].shape[0] if arrays["frame"].ndim == 1 else -1
    shapes = {"crops": (None,), "crop_offsets": (n + 1,), "crop_shapes": (n, 2), "crop_origin": (n, 2),
              "frame": (n,), "position": (n, 2), "velocity": (n, 2), "area": (n,), "run": (n,),
              "background": (None, None, 3), "stack": (None, None, None, 4),
              "flags": (n,), "light": (n,), "variant": (n,)}
    for name, shape in shapes.items():
        if name not in arrays:      # flags and light: since format_version 2, variant: 3
            continue
        if not _shape_ok(arrays[name], shape) or not _finite(arrays[name]):
            raise _fail(path, f"{name} has shape {arrays[name].shape} or non-finite values", maker)
    off, hw = arrays["crop_offsets"].astype(np.int64), arrays["crop_shapes"].astype(np.int64)
    if n < 1 or off[0] != 0 or off[-1] != arrays["crops"].size or (hw < 1).any() \
            or not np.array_equal(np.diff(off), 4 * hw[:, 0] * hw[:, 1]):
        raise _fail(path, "crop_offsets do not match crop_shapes and crops", maker)
    if arrays["stack"].shape[0] not in (0, n) or min(arrays["background"].shape[:2]) < 2:
        raise _fail(path, "stack or background has the wrong size", maker)
    if not (np.isfinite(fps) and fps > 0 and np.isfinite(stack_scale) and stack_scale > 0):
        raise _fail(path, f"fps {fps} or stack_scale {stack_scale} is not a positive number", maker)


def transitions(path: Path, indptr: np.ndarray, indices: np.ndarray, cost: np.ndarray,
                alive: np.ndarray) -> None:
    """Check a CSR transition graph: (N + 1,) indptr from 0, non-decreasing, up to
    E; (E,) indices in [0, N); (E,) finite costs; (N,) bool alive."""
    maker = f"vsprite train {path.parent}"
    if indptr.ndim != 1 or indptr.shape[0] < 2 or indices.ndim != 1 or cost.shape != indices.shape:
        raise _fail(path, "indptr, indices and cost have mismatched shapes", maker)
    n = indptr.shape[0] - 1
    if indptr[0] != 0 or indptr[-1] != indices.shape[0] or (np.diff(indptr) < 0).any():
        raise _fail(path, "indptr is not a non-decreasing index from 0 to the edge count", maker)
    if indices.size and (indices.min() < 0 or indices.max() >= n):
        raise _fail(path, f"a successor index lies outside 0..{n - 1}", maker)
    if not _finite(cost) or alive.shape != (n,) or alive.dtype != np.bool_:
        raise _fail(path, "costs are not finite or alive has the wrong length", maker)


def control(path: Path, directions: tuple, unit: np.ndarray, value: np.ndarray, free: np.ndarray,
            angle: np.ndarray) -> None:
    """Check value tables: (D, 2) finite unit, (D, K + 1, N) value, (N,) free,
    (D, N) angle, D = len(directions); no NaN (a value is +inf at a removed sample)."""
    maker = f"vsprite control {path.parent}"
    d = len(directions)
    n = free.shape[0] if free.ndim == 1 else -1
    for name, a, shape in (("unit", unit, (d, 2)), ("value", value, (d, None, n)),
                           ("free", free, (n,)), ("angle", angle, (d, n))):
        if not _shape_ok(a, shape) or np.isnan(a).any() or (name == "unit" and not _finite(a)):
            raise _fail(path, f"{name} has shape {a.shape} or NaN values", maker)
    if d < 1 or n < 1 or value.shape[1] < 1:
        raise _fail(path, "the tables are empty", maker)


def same_samples(path: Path, n_file: int, n_sprites: int, maker: str) -> None:
    """A stage file of ``n_file`` samples belongs to a library of ``n_sprites``."""
    if n_file != n_sprites:
        raise FormatError(f"{path} has {n_file} samples but sprites.h5 has {n_sprites}; rerun `{maker}`")


def usable_graph(graph, folder: Path, threshold: float) -> None:
    """Refuse to publish a transition graph with no sample left (nothing could
    be played from it) before anything is written.

    Parameters
    ----------
    graph : TransitionGraph with (N,) bool ``alive``.
    """
    if not graph.alive.any():
        raise ParameterError(f"no transition of {folder} passes the operating point (threshold "
                             f"{threshold:g}): lower --threshold or raise --fp-target, or add "
                             "labels; nothing was changed")
