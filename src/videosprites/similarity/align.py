"""The images the pixel features compare (issue 12): the analysis stack,
aligned at the centroid as extracted and, for a moving sample, also turned so
that its velocity points along +x.

Why: the paper compares sprites aligned at their centroids (§2). On the
synthetic fish a heading difference that still looks alike (up to 0.3 rad)
changes the silhouette (Σ|Δα|) as much as a tail-beat phase that is one and a
half frames off, so a linear classifier on the six features learns to ignore
the image terms and the graph offers jumps that break the body phase (38 % of
its jumps, measured against the true pose). Heading is what feature 1 (the
velocity angle) measures; with the images turned to a common heading the
silhouette terms measure the body's shape: the best jump per sample breaks
the true phase half as often (29 % → 13 % on the fish, with true labels).
A sample slower than :data:`ALIGN_SPEED` is compared as it was extracted:
its velocity direction is noise (on the legged creature, which stands still
a quarter of the time, the direction of a sample at 0.1–0.3 px/frame is off
its true heading by 1.55 rad in the median, at 0.3–0.6 by 0.34, at 0.6–1 by
0.07), and turning its image by it would throw away the heading that only the
image still shows.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

#: Speed (source px/frame) from which a sample's image is turned to its velocity.
ALIGN_SPEED = 0.5
#: ``features.h5``/``candidates.h5`` parameter naming how the images are aligned.
ALIGN = f"centroid; velocity along +x from {ALIGN_SPEED} px/frame"


@njit(parallel=True, cache=True)
def _turn(stack, cos, sin, moving, out):
    """Bilinear turn of ``stack[k]`` for each k in ``moving`` about the canvas
    centre: output pixel (x, y) (from the centre) samples the input at
    (c·x − s·y, s·x + c·y); a sample point outside the canvas gives transparent
    black (``scipy.ndimage``'s ``mode="constant"``)."""
    side, channels = stack.shape[1], stack.shape[3]
    mid = (side - 1) / 2.0
    for m in prange(moving.shape[0]):
        k = moving[m]
        c, s = cos[k], sin[k]
        for row in range(side):
            for col in range(side):
                x, y = col - mid, row - mid
                u, v = c * x - s * y + mid, s * x + c * y + mid     # input column, row
                if not (0.0 <= u <= side - 1 and 0.0 <= v <= side - 1):
                    for ch in range(channels):
                        out[k, row, col, ch] = 0
                    continue
                u0, v0 = int(np.floor(u)), int(np.floor(v))
                fu, fv = u - u0, v - v0
                for ch in range(channels):
                    acc = 0.0
                    for dv in range(2):
                        for du in range(2):
                            uu, vv = u0 + du, v0 + dv
                            if 0 <= uu < side and 0 <= vv < side:
                                w = (fu if du else 1.0 - fu) * (fv if dv else 1.0 - fv)
                                acc += w * stack[k, vv, uu, ch]
                    out[k, row, col, ch] = np.uint8(min(255.0, np.floor(acc + 0.5)))


def heading_aligned(stack: np.ndarray, velocity: np.ndarray, *, min_speed: float = ALIGN_SPEED) -> np.ndarray:
    """Each analysis image turned about the canvas centre (the centroid) by its
    velocity angle, so that the velocity points along +x.

    Parameters
    ----------
    stack : (N, S, S, 4) uint8 ndarray
        Straight-alpha analysis stack (``SpriteLibrary.stack``).
    velocity : (N, 2) float ndarray
        Velocity (x, y) in source px/frame, image coordinates (y down).
    min_speed : float
        Samples slower than this are left as they are.

    Returns
    -------
    (N, S, S, 4) uint8 ndarray
        Bilinear, rounded to the nearest level: a parallel numba kernel equal to
        ``scipy.ndimage.rotate(image, degrees, axes=(1, 0), reshape=False,
        order=1)`` (the test oracle; level for level on the legged creature's
        2000 samples), which took 4.6 s of the mouse's `make` against 0.9 s
        (2000 samples, same run, loaded machine). What turns past the canvas
        corners is dropped, what comes in is transparent black.
    """
    velocity = np.asarray(velocity, np.float64)
    moving = np.flatnonzero(np.hypot(velocity[:, 0], velocity[:, 1]) >= min_speed)
    return turned_to_x(stack, np.arctan2(velocity[:, 1], velocity[:, 0]), moving)


def turned_to_x(stack: np.ndarray, angle: np.ndarray, pick: np.ndarray) -> np.ndarray:
    """(N, S, S, 4) uint8 copy of the straight-alpha ``stack`` with each image
    k in ``pick`` (K,) int turned about the canvas centre so that the direction
    ``angle[k]`` (radians, x right, y down; ``angle`` (N,) float) points along
    +x, bilinear (:func:`_turn`, as :func:`heading_aligned`); the others as they are."""
    stack = np.ascontiguousarray(stack)
    out = stack.copy()
    angle = np.asarray(angle, np.float64)
    _turn(stack, np.cos(angle), np.sin(angle), np.asarray(pick, np.int64), out)
    return out
