"""Where a sprite's crop is drawn on an output frame, and how its edges look:
copies across the edges of a canvas that wraps (steering, §4 of the paper,
moves the sprite on a torus), and a fade of alpha at the crop's edges (a part
extraction's crop box cut would otherwise end in a straight edge)."""
from __future__ import annotations

import numpy as np

#: Synthesised sequences fade a crop's alpha to 0 over this many px at its
#: edges (:func:`feather_edges`): where extraction's crop box cut a long thin
#: part (the mouse's tail), the part ended in a square cut.
FEATHER_PX = 4


def feather_edges(crop: np.ndarray, px: int = FEATHER_PX) -> np.ndarray:
    """(h, w, 4) uint8 copy of a straight-RGBA crop with alpha scaled by
    min(1, (d + 0.5) / px), d the distance in px of a pixel to the nearest crop
    edge: a part the crop box cut ends in a soft fade, not a straight edge; a
    sprite inside its box (alpha 0 at the edges) barely changes. px = 0: ``crop``."""
    if px <= 0:
        return crop
    h, w = crop.shape[:2]
    ramp = lambda n: np.minimum(np.minimum(np.arange(n), np.arange(n)[::-1]) + 0.5, px) / px
    out = crop.copy()
    out[..., 3] = np.rint(crop[..., 3] * np.outer(ramp(h), ramp(w))).astype(np.uint8)
    return out


def wrap_copies(x: float, y: float, shape: tuple[int, int], size: tuple[int, int]) -> list[tuple[float, float]]:
    """Top-left corners at which a crop of ``shape`` (h, w) with its top-left at
    (x, y) is drawn on a canvas of ``size`` (W, H) whose edges wrap (a torus, as
    steering moves the sprite): (x, y) plus its copies one canvas to the side
    that reach into the canvas, so a sprite leaving at one edge comes in at the
    other instead of jumping there."""
    out = []
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            cx, cy = x + dx * size[0], y + dy * size[1]
            if cx < size[0] and cy < size[1] and cx + shape[1] + 1 > 0 and cy + shape[0] + 1 > 0:
                out.append((cx, cy))
    return out or [(x, y)]


def placed(parts, size: tuple[int, int], wrap: bool) -> list:
    """The (crop, x, y, weight) parts of one frame, with their wrapped copies when ``wrap``."""
    if not wrap:
        return parts
    return [(c, cx, cy, w) for c, x, y, w in parts for cx, cy in wrap_copies(x, y, c.shape[:2], size)]
