"""Pieces of a sprite's alpha that are not joined to the rest: a tail segment or
a speck floating beside the animal. A viewer sees them at once in a render;
the area, IoU and PSNR figures do not (a matte can score well on all three
and still show the mouse's tail as a loose bar beside its body)."""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from .morph import _label_runs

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
    labels, sizes, _ = _label_runs(np.ascontiguousarray(alpha > 0), True, True)
    if len(sizes) <= 2:
        return alpha, False
    speck = sizes < min_px
    speck[0] = False
    speck[1 + int(np.argmax(sizes[1:]))] = False
    if not speck.any():
        return alpha, False
    return np.where(speck[labels], 0.0, alpha), True
