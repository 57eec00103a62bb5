"""The background plate for :mod:`videosprites.extract`: a temporal median of
frames sampled cheaply over the whole video (key frames when the codec has
them), a chroma-key colour, or a given image; and the automatic threshold.

Images are (H, W, 3) uint8 RGB; screen coordinates (x, y), y down.
"""
from __future__ import annotations

import os

import av
import numpy as np

from . import _matte
from .errors import InputError
from .video import VideoInfo, iter_frames, read_image

#: Nominal chroma-key colours (RGB); the screen's actual colour is estimated near them.
KEYS = {"blue": (0, 71, 187), "green": (0, 177, 64)}


def _keyframe_times(path) -> tuple[list[int], int]:
    """Presentation times of the key frames and the number of video packets."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        keys, count = [], 0
        for packet in container.demux(stream):
            if packet.size:
                count += 1
                if packet.is_keyframe and packet.pts is not None:
                    keys.append(packet.pts)
    return keys, count


def _decode_at(path, times: list[int]) -> list[np.ndarray]:
    """(H, W, 3) uint8 RGB of the first frame at or after each time (seek + decode)."""
    out = []
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        for pts in times:
            container.seek(pts, stream=stream)
            frame = next((f for f in container.decode(stream) if f.pts is None or f.pts >= pts), None)
            if frame is not None:
                out.append(frame.to_ndarray(format="rgb24"))
    return out


def sample_frames(path: str | os.PathLike, count: int) -> np.ndarray:
    """Up to ``count`` frames spread evenly over the video, cheaply.

    When the video has at least 8 key frames they are seeked to and decoded
    alone; otherwise every ``n // count``-th frame of one decoding pass is kept.

    Returns
    -------
    (K, H, W, 3) uint8 ndarray, RGB.
    """
    try:
        keys, packets = _keyframe_times(path)
        if len(keys) >= 8:
            pick = np.unique(np.linspace(0, len(keys) - 1, min(count, len(keys))).round().astype(int))
            frames = _decode_at(path, [keys[i] for i in pick])
            if len(frames) >= 3:
                return np.stack(frames)
    except av.error.FFmpegError:
        pass  # fall through: the streaming reader names the problem
    step = max(1, packets // count) if "packets" in locals() and packets else 1
    frames = [f for _, f in iter_frames(path, step=step)]
    return np.stack(frames[:count] if step > 1 else frames[:: max(1, len(frames) // count)])


def key_plate(frames: np.ndarray, key: tuple[int, int, int]) -> np.ndarray:
    """A uniform plate of the screen colour: the median of the pixels within
    RGB distance 120 of the nominal ``key`` colour (or ``key`` itself if none).

    frames : (K, H, W, 3) uint8 → (H, W, 3) uint8.
    """
    px = frames.reshape(-1, 3)[:: max(1, frames[..., 0].size // 200_000)].astype(np.int32)
    near = px[((px - np.array(key)) ** 2).sum(1) < 120 ** 2]
    colour = np.median(near, axis=0).round() if len(near) else np.array(key)
    return np.broadcast_to(colour.astype(np.uint8), frames.shape[1:]).copy()


def background_plate(path, info: VideoInfo, *, key: tuple[int, int, int] | None = None,
                     background: str | None = None, count: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """The background plate and the frames it was judged on.

    Temporal median of up to ``count`` sampled frames (default), a uniform chroma-key
    colour (``key`` RGB), or the image file ``background`` of the video's size.

    Returns
    -------
    plate : (H, W, 3) uint8 ndarray
    samples : (K, H, W, 3) uint8 ndarray, the sampled frames.
    """
    # at most ~400 MB of sampled RGB frames (60 at 640×480, 16 at 3840×2160)
    samples = sample_frames(path, min(count, max(9, int(4e8 // (3 * info.width * info.height)))))
    if key is not None:
        return key_plate(samples, key), samples
    if background not in (None, "median"):
        plate = read_image(background)
        if plate.shape[:2] != (info.height, info.width):
            raise InputError(f"background plate {background} is {plate.shape[1]}×{plate.shape[0]} "
                             f"but the video is {info.width}×{info.height}: give a plate of the same size")
        return plate, samples
    if is_gray(samples):  # one channel's median, a third of the work
        gray = np.median(samples[..., 0], axis=0).round().astype(np.uint8)
        return np.repeat(gray[..., None], 3, axis=2), samples
    return np.median(samples, axis=0).round().astype(np.uint8), samples


def is_gray(*images: np.ndarray) -> bool:
    """True when every (..., 3) uint8 image has equal R, G and B."""
    return all(np.array_equal(im[..., 0], im[..., 1]) and np.array_equal(im[..., 0], im[..., 2])
               for im in images)


def auto_threshold(samples: np.ndarray, plate: np.ndarray, keep: np.ndarray | None = None) -> float:
    """Mask threshold when none is given.

    The largest of 20 grey levels, 3σ (σ = 1.4826 × the median absolute
    difference of the sampled frames to the plate, a robust noise level) and a
    quarter of the object's contrast (the 90th percentile of the differences
    above the first two).

    samples : (K, H, W[, 3]) uint8; plate : (H, W[, 3]) uint8; keep : (H, W)
    bool or None, pixels to use → float.
    """
    sub = np.s_[::2, ::2]  # every 4th pixel is plenty for two percentiles
    keep = None if keep is None else keep[sub]
    # numpy, not the numba kernel: numba's first-call start-up (~0.2 s) then
    # happens on the matting thread while the first frames are decoded
    ref = plate[sub].astype(np.int16)
    d = np.stack([_matte.difference_reference(f[sub], ref, keep) for f in samples])
    d = d if keep is None else d[:, keep]
    floor = max(20.0, 3.0 * 1.4826 * float(np.median(d)))
    fg = d[d > floor]
    return max(floor, 0.25 * float(np.percentile(fg, 90))) if fg.size else floor
