"""The background plate for :mod:`videosprites.extraction.extract`: a temporal median of
frames sampled cheaply over the whole video (key frames when the codec has
them), a chroma-key colour, or a given image; and the automatic threshold.

Images are (H, W, 3) uint8 RGB; screen coordinates (x, y), y down.
"""
from __future__ import annotations

import os

import av
import numba
import numpy as np

from ..errors import InputError
from ..video import VideoInfo, iter_frames, read_image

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


def plate_samples(path: str | os.PathLike, info: VideoInfo, count: int = 60) -> np.ndarray:
    """(K, H, W, 3) uint8 RGB: the frames the plate is judged on, up to ``count``
    spread over the video (:func:`sample_frames`) and at most ~400 MB of them
    (60 at 640×480, 16 at 3840×2160)."""
    return sample_frames(path, min(count, max(9, int(4e8 // (3 * info.width * info.height)))))


def background_plate(samples: np.ndarray, info: VideoInfo, *, key: tuple[int, int, int] | None = None,
                     background: str | None = None, gray: bool | None = None) -> np.ndarray:
    """The background plate of the sampled frames ``samples`` (:func:`plate_samples`):
    their temporal median (default), a uniform chroma-key colour (``key`` RGB),
    or the image file ``background`` of the video's size. ``gray``: whether the
    samples are gray (:func:`is_gray`), when the caller knows; None tests them.

    Returns
    -------
    (H, W, 3) uint8 ndarray.
    """
    if key is not None:
        return key_plate(samples, key)
    if background not in (None, "median"):
        plate = read_image(background)
        if plate.shape[:2] != (info.height, info.width):
            raise InputError(f"background plate {background} is {plate.shape[1]}×{plate.shape[0]} "
                             f"but the video is {info.width}×{info.height}: give a plate of the same size")
        return plate
    gray = is_gray(samples) if gray is None else gray
    work = samples[..., :1] if gray else samples  # one channel's median, a third of the work
    plate = mode_plate(work, np.median(work, axis=0).round().astype(np.uint8))
    return np.repeat(plate, 3, axis=2) if gray else plate


MODE_SIGMA = 3.0   # half-width, in noise σ, of the window of values taken as one background value ...
MODE_FLOOR = 10.0  # ... and at least this many grey levels (compression noise)


@numba.njit(cache=True, nogil=True)
def _mode_kernel(samples, median, gain, tol):  # pragma: no cover - numba
    """:func:`mode_plate` on (K, H, W, C) uint8 samples, (H, W, C) median, (K,) gains."""
    k, h, w, nc = samples.shape
    out = median.copy()
    v = np.empty((k, nc))
    near = np.empty(k, np.bool_)
    for y in range(h):
        for x in range(w):
            count = 0
            for i in range(k):
                m = 0.0
                for c in range(nc):
                    v[i, c] = samples[i, y, x, c] / gain[i]
                    m = max(m, abs(v[i, c] - median[y, x, c]))
                count += m <= tol
            if 2 * count > k:
                continue  # the median lies in the majority: it is the background
            best, centre = -1, 0
            for j in range(k):
                n = 0
                for i in range(k):
                    m = 0.0
                    for c in range(nc):
                        m = max(m, abs(v[i, c] - v[j, c]))
                    n += m <= tol
                if n > best:
                    best, centre = n, j
            for i in range(k):
                m = 0.0
                for c in range(nc):
                    m = max(m, abs(v[i, c] - v[centre, c]))
                near[i] = m <= tol
            for c in range(nc):
                out[y, x, c] = np.uint8(min(255.0, np.rint(np.median(v[near, c]))))
    return out


def mode_plate(samples: np.ndarray, median: np.ndarray) -> np.ndarray:
    """The background as the most frequent value of each pixel, not its median.

    The temporal median is the background only where the object covers a
    pixel in fewer than half the samples; an animal that rests for half a
    short clip leaves its ghost in it, and every frame then shows that ghost
    as foreground joined to the animal (a false merge) or the animal over its
    own ghost with holes (a false split). Where fewer than half the samples
    lie within the tolerance τ of the median, the plate is instead the median
    of the largest set of samples within τ of one sample (a mode): the
    background repeats one value up to noise while a moving, bending animal
    shows many. Each sample is divided by its light (:func:`fit_light`
    against the median) first, so a lighting drift is not taken for an
    object. τ = max(:data:`MODE_SIGMA` σ, :data:`MODE_FLOOR`) with σ the
    robust noise of the samples against the median (:func:`noise_level`).

    Parameters
    ----------
    samples : (K, H, W, C) uint8 ndarray, the sampled frames (C = 1 or 3).
    median : (H, W, C) uint8 ndarray, their temporal median.

    Returns
    -------
    (H, W, C) uint8 ndarray.
    """
    frames, ref = (samples, median) if samples.shape[-1] == 3 else (samples[..., 0], median[..., 0])
    full = ref.astype(np.int16)
    gain = np.array([fit_light(f, full) for f in frames])
    sigma = noise_level(sample_differences(frames, ref))
    return _mode_kernel(np.ascontiguousarray(samples), np.ascontiguousarray(median), gain,
                        max(MODE_SIGMA * sigma, MODE_FLOOR))


def is_gray(*images: np.ndarray) -> bool:
    """True when every (..., 3) uint8 image has equal R, G and B."""
    return all(np.array_equal(im[..., 0], im[..., 1]) and np.array_equal(im[..., 0], im[..., 2])
               for im in images)


def sample_differences(samples: np.ndarray, plate: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
    """Differences of every 4th pixel of the sampled frames to the plate, each
    frame's light fitted first (:func:`fit_light`).

    samples : (K, H, W[, 3]) uint8; plate : (H, W[, 3]) uint8; keep : (H, W)
    bool or None, pixels to use → (K, P) uint8, P the kept subsampled pixels.
    """
    sub = np.s_[::2, ::2]
    # numpy, not the numba difference kernel: numba's first-call start-up (~0.2 s)
    # then happens on the matting thread while the first frames are decoded
    ref, full = plate[sub].astype(np.float64), plate.astype(np.int16)
    d = []
    for f in samples:
        lit = np.abs(f[sub] - fit_light(f, full, keep) * ref)
        d.append(lit.max(axis=-1) if f.ndim == 3 else lit)
    d = np.stack(d)
    return np.rint(d if keep is None else d[:, keep[sub]]).clip(0, 255).astype(np.uint8)


def noise_level(d: np.ndarray) -> float:
    """Robust noise σ of the differences ``d`` (any shape): 1.4826 × their median."""
    return 1.4826 * float(np.median(d))


def auto_threshold(d: np.ndarray) -> float:
    """Mask threshold when none is given, from :func:`sample_differences`.

    The largest of 20 grey levels, 3σ (σ = :func:`noise_level`) and a quarter
    of the object's contrast (the 90th percentile of the differences above the
    first two).
    """
    floor = max(20.0, 3.0 * noise_level(d))
    fg = d[d > floor]
    return max(floor, 0.25 * float(np.percentile(fg, 90))) if fg.size else floor


# ------------------------------------------------------------- lighting drift

LIGHT_STEP = 16  # px between the grid pixels each frame's light is fitted on


@numba.njit(cache=True, nogil=True)
def _light_kernel(image, plate, keep, lut, step):  # pragma: no cover - numba
    """Gain g of the least-squares line lut[I] ≈ g·B through the origin over
    the grid pixels, refitted twice on the pixels within 3 robust σ of the last fit."""
    h, w = plate.shape
    n = ((h + step - 1) // step) * ((w + step - 1) // step)
    b, i = np.empty(n), np.empty(n)
    k = 0
    for y in range(step // 2, h, step):
        for x in range(step // 2, w, step):
            if keep[y, x]:
                b[k], i[k] = plate[y, x], lut[image[y, x]]
                k += 1
    b, i = b[:k], i[:k]
    use = np.ones(k, np.bool_)
    g = 1.0
    for _ in range(3):
        bb = b[use]
        if bb.size < 8 or (bb * bb).sum() == 0:
            break
        g = min(max((bb * i[use]).sum() / (bb * bb).sum(), 0.5), 2.0)
        r = np.abs(i - g * b)
        use = r <= 3.0 * 1.4826 * np.median(r[use]) + 1.0
    return g


def fit_light(image: np.ndarray, plate: np.ndarray, keep: np.ndarray | None = None,
              lut: np.ndarray | None = None) -> float:
    """The frame's light against the plate: the gain g with I ≈ g·B, fitted
    on a grid of pixels every :data:`LIGHT_STEP` px (the object covers few of
    them; pixels off the line by more than 3 robust σ are dropped and the line
    refitted). A gain alone, not gain and offset: on a plate of little texture
    under sensor noise (the C-start fish: plate σ 20, noise σ 13) the two trade
    off against each other from frame to frame (measured swings of gain ±0.15
    with offset ∓30), while one gain is well determined and is what a lamp
    dimming or a camera's exposure changes.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8 ndarray (the green channel is used for RGB).
    plate : (H, W) or (H, W, 3) int16 ndarray.
    keep : (H, W) bool ndarray or None (pixels to use).
    lut : (256,) uint8 table applied to ``image`` first, or None.

    Returns
    -------
    float, the gain clipped to [0.5, 2].
    """
    if image.ndim == 3:
        image, plate = image[..., 1], plate[..., 1]
    keep = np.ones(plate.shape, bool) if keep is None else keep
    lut = np.arange(256, dtype=np.uint8) if lut is None else lut
    return float(_light_kernel(image, plate, keep, lut, LIGHT_STEP))
