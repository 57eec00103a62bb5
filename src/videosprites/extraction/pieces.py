"""Pieces of a sprite's alpha that are not joined to the rest: a tail segment or
a speck floating beside the animal. A viewer sees them at once in a render;
the area, IoU and PSNR figures do not (a matte can score well on all three
and still show the mouse's tail as a loose bar beside its body)."""
from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage

from .morph import _find_root, _runs, _union_runs

#: Pieces smaller than this (px) are not counted as pieces (their pixels still are).
MIN_PIECE = 10
#: Pieces of at least this (px) are counted apart: a tail segment rather than a speck.
LARGE_PIECE = 100
#: Pieces not joined to the body smaller than this (px) are specks, dropped beside a shadow
#: (:func:`without_specks`): bits of the shadow just over the threshold, 10–30 px, opaque.
SPECK = 30
_EIGHT = np.ones((3, 3), bool)


def detached(alpha: np.ndarray, min_px: int = MIN_PIECE) -> tuple[int, int]:
    """(pieces, px) of one crop: the 8-connected components of α > 0 other than
    the largest, counting those of at least ``min_px`` pixels, and the pixels of
    all of them.

    Parameters
    ----------
    alpha : (h, w) uint8 or float ndarray, the crop's alpha.
    """
    labels, n = ndimage.label(alpha > 0, structure=_EIGHT)
    if n <= 1:
        return 0, 0
    sizes = np.bincount(labels.ravel())[1:]
    others = np.delete(sizes, int(np.argmax(sizes)))
    return int((others >= min_px).sum()), int(others.sum())


def library_pieces(lib, step: int = 1, min_px: int = MIN_PIECE, large: int = LARGE_PIECE) -> dict:
    """:func:`detached` over every ``step``-th sample of a
    :class:`~videosprites.library.SpriteLibrary`: the share of crops with a
    piece, the mean number of pieces per crop, the median detached px, and
    the share of crops with a piece of at least ``large`` px (a tail, not a
    speck)."""
    got = np.array([detached(lib.crop(i)[..., 3], min_px) + detached(lib.crop(i)[..., 3], large)[:1]
                    for i in range(0, lib.n, step)] or [(0, 0, 0)], np.int64)
    return {"crops": len(range(0, lib.n, step)), "share": float(np.mean(got[:, 0] > 0)),
            "mean_pieces": float(got[:, 0].mean()), "median_px": float(np.median(got[:, 1])),
            "share_large": float(np.mean(got[:, 2] > 0))}


def without_specks(alpha: np.ndarray, min_px: int = SPECK) -> tuple[np.ndarray, bool]:
    """``alpha`` with its specks at 0: the 8-connected components of α > 0 other
    than the largest (the body) with fewer than ``min_px`` pixels; and whether
    any was dropped (the same array when none was).

    alpha : (h, w) float64 ndarray → (h, w) float64 ndarray, bool.
    """
    drop, any_speck = _speck_kernel(np.ascontiguousarray(alpha > 0), int(min_px))
    if not any_speck:
        return alpha, False
    return np.where(drop, 0.0, alpha), True


@numba.njit(cache=True, nogil=True)
def _speck_kernel(mask, min_px):  # pragma: no cover - numba
    """((h, w) bool, bool): the pixels of the 8-connected components of ``mask``
    under ``min_px`` other than the largest (the first in raster order among
    equals, as ``np.argmax`` over scipy's labels), and whether there are any.
    Sizes are summed over the runs' union-find roots (:func:`videosprites.extraction.morph._union_runs`)
    and only the dropped runs are written: no labels image (its scatter and the
    gather through it were most of the labelling's time)."""
    runs = _runs(mask, True)
    parent = _union_runs(runs, True)
    n = len(runs)
    sizes = np.zeros(n, np.int64)
    for r in range(n):
        sizes[_find_root(parent, r)] += runs[r, 2] - runs[r, 1]
    body = -1
    for r in range(n):  # roots in raster order of their first pixel; the first largest
        if parent[r] == r and (body < 0 or sizes[r] > sizes[body]):
            body = r
    drop = np.zeros(mask.shape, np.bool_)
    found = False
    for r in range(n):
        root = _find_root(parent, r)
        if root != body and sizes[root] < min_px:
            found = True
            row = drop[runs[r, 0], runs[r, 1]:runs[r, 2]]
            for x in range(len(row)):
                row[x] = True
    return drop, found
