"""Per-frame matting kernels for :mod:`videosprites.extract`: the difference to
the background plate, mask cleaning, the soft alpha matte and the un-mixed sprite
colour (Schödl & Essa 2000, §2: sprites are cut out by background subtraction and
kept with an alpha channel).

Images are (h, w) uint8 (gray) or (h, w, 3) uint8 (RGB). Pixel (x, y) has its
centre at integer coordinates (x, y), y down.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

_SQUARE = np.ones((3, 3), bool)


def difference(image: np.ndarray, plate: np.ndarray) -> np.ndarray:
    """Largest absolute channel difference to the plate.

    Parameters
    ----------
    image : (h, w) or (h, w, 3) uint8 ndarray
    plate : (h, w) or (h, w, 3) int16 ndarray, same shape as ``image``.

    Returns
    -------
    (h, w) int16 ndarray, values in [0, 255].
    """
    d = np.abs(image.astype(np.int16) - plate)
    return d.max(axis=2) if d.ndim == 3 else d


@numba.njit(cache=True)
def _square_kernel(src, radius, need):  # pragma: no cover - numba
    """(h, w) uint8 0/1 → 1 where at least ``need`` of the (2r+1)² square around
    a pixel are 1, pixels outside counting as 0 (running sums, rows then columns)."""
    h, w = src.shape
    rows = np.zeros((h, w), np.int32)
    for y in range(h):
        count = 0
        for x in range(min(radius, w)):
            count += src[y, x]
        for x in range(w):
            if x + radius < w:
                count += src[y, x + radius]
            if x > radius:
                count -= src[y, x - radius - 1]
            rows[y, x] = count
    out = np.empty((h, w), np.uint8)
    acc = np.zeros(w, np.int32)
    for y in range(min(radius, h)):
        acc += rows[y]
    for y in range(h):
        if y + radius < h:
            acc += rows[y + radius]
        if y > radius:
            acc -= rows[y - radius - 1]
        for x in range(w):
            out[y, x] = acc[x] >= need
    return out


def square_filter(mask: np.ndarray, radius: int, *, dilate: bool) -> np.ndarray:
    """Binary dilation or erosion with a (2r+1)² square, outside pixels 0 (as
    ``scipy.ndimage.binary_dilation/erosion(mask, np.ones((2r+1,)*2))``).
    (h, w) bool → (h, w) bool."""
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    return _square_kernel(m, radius, 1 if dilate else (2 * radius + 1) ** 2).view(bool)


def clean(mask: np.ndarray) -> np.ndarray:
    """Opening then closing with a 3×3 square: drops isolated noise pixels and
    bridges one-pixel gaps (closing is not allowed to erode the opened mask at
    the image edge). (h, w) bool → (h, w) bool."""
    opened = square_filter(square_filter(mask, 1, dilate=False), 1, dilate=True)
    return square_filter(square_filter(opened, 1, dilate=True), 1, dilate=False) | opened


def clean_reference(mask: np.ndarray) -> np.ndarray:
    """scipy twin of :func:`clean` (the test oracle)."""
    opened = ndimage.binary_opening(mask, _SQUARE)
    return ndimage.binary_closing(opened, _SQUARE) | opened


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill background regions not connected to the image border.

    Same result as ``scipy.ndimage.binary_fill_holes`` but with one labelling
    pass instead of iterated dilations. (h, w) bool → (h, w) bool.
    """
    lab, n = ndimage.label(~mask)
    if n == 0:
        return mask
    edge = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    outside = np.zeros(n + 1, bool)
    outside[edge] = True
    outside[0] = True  # label 0 is the mask itself
    return mask | ~outside[lab]


def components(mask: np.ndarray, min_area: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """8-connected components of at least ``min_area`` pixels.

    Returns
    -------
    labels : (h, w) int32 ndarray
    ids : (K,) int64 ndarray of kept labels
    sizes : (K,) int64 ndarray, their pixel counts
    slices : list of K (slice, slice) bounding boxes.
    """
    labels, n = ndimage.label(mask, _SQUARE)
    if n == 0:
        return labels, np.zeros(0, np.int64), np.zeros(0, np.int64), []
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    ids = np.flatnonzero(sizes[1:] >= min_area) + 1
    boxes = ndimage.find_objects(labels)
    return labels, ids, sizes[ids], [boxes[i - 1] for i in ids]


def choose(labels: np.ndarray, ids: np.ndarray, sizes: np.ndarray, near: tuple[float, float] | None) -> int:
    """Index into ``ids`` of the largest component, or with ``near`` = (x, y) of
    the one with a pixel closest to that point."""
    if near is None or len(ids) == 1:
        return int(np.argmax(sizes))
    y, x = np.nonzero(np.isin(labels, ids))
    d2 = (x - near[0]) ** 2 + (y - near[1]) ** 2
    return int(np.flatnonzero(ids == labels[y, x][np.argmin(d2)])[0])


def smoothstep(d: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Soft alpha from the difference: 0 below ``lo``, 1 above ``hi``, the cubic
    3t² − 2t³ in between. Any shape → float32 of the same shape."""
    t = np.clip((d.astype(np.float32) - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def soft_alpha(d: np.ndarray, core: np.ndarray, lo: float, hi: float, feather: int) -> np.ndarray:
    """The soft matte of one object.

    Alpha is the smoothstep of the difference between ``lo`` and ``hi``,
    restricted to the core dilated by ``feather`` pixels; the core's interior
    (the core eroded by one pixel, filled holes included) is opaque.

    Parameters
    ----------
    d : (h, w) int16 ndarray, difference to the plate.
    core : (h, w) bool ndarray, the cleaned, hole-filled mask of the object.

    Returns
    -------
    (h, w) float32 ndarray in [0, 1].
    """
    alpha = smoothstep(d, lo, hi) * square_filter(core, feather, dilate=True)
    alpha[square_filter(core, 1, dilate=False)] = 1.0
    return alpha


def unmix(image: np.ndarray, plate: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Sprite colour F from I = αF + (1 − α)B, i.e. F = (I − (1 − α)B)/α,
    clipped to [0, 255]; where α = 0 the image colour is kept.

    Parameters
    ----------
    image, plate : (h, w) or (h, w, 3) uint8 / int16 ndarrays.
    alpha : (h, w) float32 ndarray in [0, 1].

    Returns
    -------
    (h, w) or (h, w, 3) uint8 ndarray.
    """
    a = alpha if image.ndim == 2 else alpha[..., None]
    safe = np.maximum(a, 1.0 / 255.0)
    f = (image - (1.0 - a) * plate) / safe
    f = np.where(a > 0, f, image)
    return np.clip(np.rint(f), 0, 255).astype(np.uint8)


@dataclass
class Cutout:
    """One frame's object: RGBA crop, where it is, and its alpha moments.

    ``origin`` is the crop's top-left (x, y) in frame pixels; ``centroid`` the
    alpha-weighted centroid (x, y) in frame pixels; ``area`` the sum of alpha.
    """

    rgba: np.ndarray  # (h, w, 4) uint8, straight alpha
    origin: tuple[int, int]
    centroid: tuple[float, float]
    area: float


def cutout(image: np.ndarray, plate: np.ndarray, alpha: np.ndarray, origin: tuple[int, int]) -> Cutout:
    """Crop the object to the bounding box of alpha > 0 and measure it.

    Parameters
    ----------
    image : (h, w) or (h, w, 3) uint8 ndarray, the frame region.
    plate : same shape int16 ndarray, the plate region.
    alpha : (h, w) float32 ndarray, not all zero.
    origin : (x, y) of the region's top-left in the frame.
    """
    ys, xs = np.nonzero(alpha.any(axis=1))[0], np.nonzero(alpha.any(axis=0))[0]
    sl = (slice(ys[0], ys[-1] + 1), slice(xs[0], xs[-1] + 1))
    a = alpha[sl]
    rgb = unmix(image[sl], plate[sl], a)
    if rgb.ndim == 2:
        rgb = np.repeat(rgb[..., None], 3, axis=2)
    rgba = np.concatenate([rgb, np.rint(a * 255)[..., None].astype(np.uint8)], axis=2)
    col, row = a.sum(axis=0, dtype=np.float64), a.sum(axis=1, dtype=np.float64)
    area = float(col.sum())
    x0, y0 = origin[0] + int(xs[0]), origin[1] + int(ys[0])
    cx, cy = x0 + float(col @ np.arange(len(col))) / area, y0 + float(row @ np.arange(len(row))) / area
    return Cutout(rgba=rgba, origin=(x0, y0), centroid=(cx, cy), area=area)


# ------------------------------------------------------------- analysis canvas

@numba.njit(cache=True, parallel=True)
def _resample_kernel(crops, offsets, shapes, centres, scale, size, k, out):  # pragma: no cover - numba
    for i in numba.prange(shapes.shape[0]):
        h, w = shapes[i, 0], shapes[i, 1]
        img = crops[offsets[i]:offsets[i + 1]].reshape(h, w, 4)
        half = (size - 1) / 2.0
        for v in range(size):
            for u in range(size):
                acc = np.zeros(4)
                for sj in range(k):
                    for si in range(k):
                        x = centres[i, 0] + (u - half + (si + 0.5) / k - 0.5) / scale
                        y = centres[i, 1] + (v - half + (sj + 0.5) / k - 0.5) / scale
                        x0, y0 = int(np.floor(x)), int(np.floor(y))
                        fx, fy = x - x0, y - y0
                        for dy in range(2):
                            for dx in range(2):
                                yy, xx = y0 + dy, x0 + dx
                                if 0 <= yy < h and 0 <= xx < w:
                                    wgt = (fx if dx else 1 - fx) * (fy if dy else 1 - fy)
                                    a = img[yy, xx, 3] / 255.0
                                    for c in range(3):
                                        acc[c] += wgt * a * img[yy, xx, c]
                                    acc[3] += wgt * a
                a_mean = acc[3] / (k * k)
                out[i, v, u, 3] = min(255, int(a_mean * 255 + 0.5))
                if acc[3] > 1e-9:
                    for c in range(3):
                        out[i, v, u, c] = min(255, int(acc[c] / acc[3] + 0.5))


def supersampling(scale: float) -> int:
    """Samples per output pixel and axis so that downscaling averages every source pixel."""
    return max(1, int(np.ceil(1.0 / scale)))


def resample_stack(crops: np.ndarray, offsets: np.ndarray, shapes: np.ndarray, centres: np.ndarray,
                   scale: float, size: int) -> np.ndarray:
    """Place every crop on a ``size``×``size`` canvas with its centroid at the
    canvas centre, scaled by ``scale`` (canvas px per source px).

    Bilinear interpolation of premultiplied RGBA with k×k supersampling,
    k = ceil(1/scale), so a reduced sprite is an area average, not aliased.

    Parameters
    ----------
    crops : (P,) uint8 ndarray, concatenated (h, w, 4) straight-alpha crops.
    offsets : (N + 1,) int64 ndarray, crop i is ``crops[offsets[i]:offsets[i+1]]``.
    shapes : (N, 2) int ndarray, (h, w) of each crop.
    centres : (N, 2) float64 ndarray, centroid (x, y) relative to each crop's top-left.
    scale : float > 0.
    size : int, canvas side S.

    Returns
    -------
    (N, S, S, 4) uint8 ndarray, straight alpha.
    """
    out = np.zeros((len(shapes), size, size, 4), np.uint8)
    if len(shapes):
        _resample_kernel(crops, offsets.astype(np.int64), shapes.astype(np.int64),
                         centres.astype(np.float64), float(scale), int(size), supersampling(scale), out)
    return out


def resample_reference(crop: np.ndarray, centre: np.ndarray, scale: float, size: int) -> np.ndarray:
    """Plain numpy/scipy twin of :func:`resample_stack` for one (h, w, 4) uint8
    crop (the test oracle). Returns (S, S, 4) uint8."""
    k = supersampling(scale)
    sub = ((np.arange(k) + 0.5) / k - 0.5)
    grid = (np.arange(size)[:, None] - (size - 1) / 2.0 + sub[None, :]).ravel() / scale
    ys, xs = np.meshgrid(centre[1] + grid, centre[0] + grid, indexing="ij")
    a = crop[..., 3] / 255.0
    pre = [ndimage.map_coordinates(np.pad(p, 1), [ys + 1, xs + 1], order=1, mode="constant")
           for p in [a * crop[..., c] for c in range(3)] + [a]]
    pre = [p.reshape(size, k, size, k).sum(axis=(1, 3)) for p in pre]
    out = np.zeros((size, size, 4), np.uint8)
    out[..., 3] = np.minimum(255, np.floor(pre[3] / (k * k) * 255 + 0.5))
    ok = pre[3] > 1e-9
    for c in range(3):
        out[..., c][ok] = np.minimum(255, np.floor(pre[c][ok] / pre[3][ok] + 0.5))
    return out
