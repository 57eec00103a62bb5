"""The preview of a candidate transition on the labelling page (§2 of the
paper): which samples the loop … i−1, i, j, j+1 … shows, where each is drawn on
the plate, and the PNG tiles. Positions are screen coordinates (x, y), y down,
in source pixels.
"""
from __future__ import annotations

import av
import numpy as np

#: Natural predecessors of i and successors of j shown around the jump.
PREVIEW_CONTEXT = 8


def png_bytes(image: np.ndarray) -> bytes:
    """Encode an (H, W, 3) RGB or (H, W, 4) RGBA uint8 image as PNG with PyAV."""
    fmt = {3: "rgb24", 4: "rgba"}[image.shape[2]]
    ctx = av.CodecContext.create("png", "w")
    ctx.width, ctx.height, ctx.pix_fmt = image.shape[1], image.shape[0], fmt
    frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format=fmt)
    return b"".join(bytes(p) for p in [*ctx.encode(frame), *ctx.encode(None)])


def preview_samples(has_next: np.ndarray, i: int, j: int, *, context: int = PREVIEW_CONTEXT) -> list[int]:
    """The looping preview of transition i→j: up to ``context`` natural predecessors
    of i, then i, then j and up to ``context`` natural successors of j.

    Parameters
    ----------
    has_next : (N,) bool ndarray
        ``SpriteLibrary.has_next()``: sample k+1 naturally follows sample k.
    """
    start = i
    while start > 0 and has_next[start - 1] and i - start < context:
        start -= 1
    stop = j
    while has_next[stop] and stop - j < context:
        stop += 1
    return [*range(start, i + 1), *range(j, stop + 1)]


def preview_track(position: np.ndarray, velocity: np.ndarray, samples: list[int]) -> np.ndarray:
    """(K, 2) float64 centroids (x, y) of the preview frames, y down: the first at its
    recorded position, then p_k = p_{k−1} + v(s_k), so the motion continues across the jump.

    Parameters
    ----------
    position, velocity : (N, 2) float64 ndarrays (source px, px/frame).
    samples : the K sample indices shown.
    """
    steps = velocity[samples].copy()
    steps[0] = position[samples[0]]
    return np.cumsum(steps, axis=0)


def view_box(tops: np.ndarray, sizes: np.ndarray, plate: tuple[int, int], *, margin: float = 0.5,
             minimum: int = 96) -> list[int]:
    """Rectangle [x, y, w, h] of the plate that holds every preview sprite plus a
    margin (a fraction of the largest crop), at least ``minimum`` px a side, clipped.

    Parameters
    ----------
    tops : (K, 2) float64 top-left corners (x, y) of the drawn crops.
    sizes : (K, 2) int (w, h) of the crops.
    plate : (W, H) of the background plate.
    """
    pad = margin * sizes.max()
    lo = np.floor(tops.min(0) - pad)
    hi = np.ceil((tops + sizes).max(0) + pad)
    centre, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, minimum / 2)
    size = np.minimum(2 * half, plate)
    corner = np.clip(centre - size / 2, 0, np.asarray(plate) - size)
    return [int(v) for v in (*corner, *size)]


def preview_loop(lib, has_next: np.ndarray, i: int, j: int) -> dict:
    """The looping preview of transition i→j as the page draws it.

    Parameters
    ----------
    lib : SpriteLibrary
    has_next : (N,) bool ndarray, ``lib.has_next()``.
    i, j : the candidate transition.

    Returns
    -------
    dict
        ``{"fps", "jump", "view", "frames"}``: the source frame rate, the index of
        the first frame after the jump (sample j), the plate rectangle
        [x, y, w, h] to show, and per frame ``{"sample", "x", "y", "left",
        "top"}``: the centroid p_k and the crop's top-left corner on the plate.
    """
    samples = preview_samples(has_next, i, j)
    track = preview_track(lib.position, lib.velocity, samples)
    tops = track - (lib.position[samples] - lib.crop_origin[samples])
    sizes = lib.crop_shapes[samples][:, ::-1]
    plate = (lib.background.shape[1], lib.background.shape[0])
    frames = [{"sample": s, "x": float(x), "y": float(y), "left": float(lx), "top": float(ty)}
              for s, (x, y), (lx, ty) in zip(samples, track, tops)]
    return {"fps": lib.fps, "jump": i - samples[0] + 1, "view": view_box(tops, sizes, plate),
            "frames": frames}
