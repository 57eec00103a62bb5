"""Loading the matting kernels before the stream needs them.

Numba loads each cached kernel at its first call in a process (and starts
itself up at the very first: ~0.35 s), and ``extract`` imports the figure
module (~0.3 s). Done on the stream's matting thread, that work delays the
stage that bounds the call while a core sits half idle during the plate; so
:func:`videosprites.extraction.extract.extract` steps a small tracker
configured like the real one (:func:`step_shadowed`) on another thread while
the plate is made. The same stepping is the warm-up's shadow path
(:mod:`videosprites.warmup`): it reaches the kernels that only a
shadow-casting object needs.
"""
from __future__ import annotations

import numpy as np

from .track import SHADOWED, Tracker


def shadowed_frame() -> np.ndarray:
    """(240, 320) uint8: a dark body (20 on a floor of 180) casting a soft shadow
    (the floor lit 0.55 beside it, back to 1 over 16 px) crossed by a pale 5-px
    tail: the mouse's case (tests/test_pieces.py steps a tracker over it)."""
    yy, xx = np.mgrid[:240, :320].astype(float)
    r = np.hypot((yy - 100) / 22, (xx - 100) / 34)  # body: r ≤ 1
    floor = 180 * np.clip(0.55 + 0.45 * (r - 1) * 28 / 16, 0.55, 1.0)
    tail = (np.abs(yy - 100) <= 2) & (xx > 125) & (xx < 200)
    frame = np.where(tail, np.minimum(floor - 25, 120), floor)
    frame[r <= 1] = 20
    return np.rint(frame).astype(np.uint8)


def with_piece(frame: np.ndarray) -> np.ndarray:
    """A copy of (240, 320) ``frame`` (:func:`shadowed_frame`) with a 5×5 px piece past its tail's tip,
    joined by a 1-px neck that segmentation's opening cuts: a leg cut off, which
    :func:`videosprites.extraction.morph.join_pieces` joins back (its kernel runs
    only in frames that have such a piece)."""
    out = frame.copy()
    out[98:103, 204:209] = 20   # past the tail's tip (x = 199), inside the search box ...
    out[100, 200:204] = 20      # ... and a neck to it, too long for the closing to bridge
    return out


def step_shadowed(*, colour: bool = False, raw: bool = False, ignore: bool = False, feather: int = 3) -> None:
    """Step a tracker over :func:`shadowed_frame` until its object is taken to
    cast a shadow (:data:`videosprites.extraction.track.SHADOWED` frames, and
    two more), with the argument types extraction passes its kernels: an
    (H, W, 3) frame and plate when ``colour``, a luma table when ``raw`` (gray
    video read as raw luma planes), a keep mask when ``ignore`` (a 1-px
    ignored corner here), the given ``feather``; then once more with a piece cut
    off (:func:`with_piece`)."""
    frame = shadowed_frame()
    plate = np.full(frame.shape, 180, np.uint8)
    if colour:
        frame, plate = np.repeat(frame[..., None], 3, axis=2), np.repeat(plate[..., None], 3, axis=2)
    tracker = Tracker(plate, threshold=40, noise=1.5, feather=feather, ignore=(0, 0, 1, 1) if ignore else None,
                      lut=np.arange(256, dtype=np.uint8) if raw else None)
    for _ in range(SHADOWED + 2):
        tracker.step(frame)
    pieced = with_piece(shadowed_frame())
    tracker.step(np.repeat(pieced[..., None], 3, axis=2) if colour else pieced)
