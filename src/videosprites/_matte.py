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


@numba.njit(cache=True, nogil=True)
def _difference_kernel(image, plate, keep, lut):  # pragma: no cover - numba
    h, w, nc = image.shape
    out = np.zeros((h, w), np.uint8)
    for y in range(h):
        for x in range(w):
            if keep[y, x]:
                m = 0
                for c in range(nc):
                    m = max(m, abs(np.int16(lut[image[y, x, c]]) - plate[y, x, c]))
                out[y, x] = m
    return out


_IDENTITY = np.arange(256, dtype=np.uint8)


def difference(image: np.ndarray, plate: np.ndarray, keep: np.ndarray | None = None,
               lut: np.ndarray | None = None) -> np.ndarray:
    """Largest absolute channel difference to the plate, 0 where ``keep`` is False.

    Parameters
    ----------
    image : (h, w) or (h, w, 3) uint8 ndarray
    plate : (h, w) or (h, w, 3) int16 ndarray, same shape as ``image``.
    keep : (h, w) bool ndarray or None (keep all).
    lut : (256,) uint8 table applied to ``image`` first, or None.

    Returns
    -------
    (h, w) uint8 ndarray.
    """
    as3 = (lambda a: a[..., None]) if image.ndim == 2 else (lambda a: a)
    if keep is None:
        keep = np.ones(image.shape[:2], bool)
    return _difference_kernel(as3(image), as3(plate), keep, _IDENTITY if lut is None else lut)


def difference_reference(image: np.ndarray, plate: np.ndarray, keep: np.ndarray | None = None,
                         lut: np.ndarray | None = None) -> np.ndarray:
    """numpy twin of :func:`difference` (the test oracle)."""
    d = np.abs((image if lut is None else lut[image]).astype(np.int16) - plate)
    d = d.max(axis=2) if d.ndim == 3 else d
    return (d if keep is None else d * keep).astype(np.uint8)


def _step(mask: np.ndarray, axis: int, dilate: bool) -> np.ndarray:
    """One 3-wide max (dilate) or min (erode) along ``axis`` (0 or 1), outside pixels 0."""
    op = np.logical_or if dilate else np.logical_and
    out = mask.copy()
    lo, hi = (np.s_[:-1], np.s_[1:]) if axis == 0 else (np.s_[:, :-1], np.s_[:, 1:])
    op(out[hi], mask[lo], out=out[hi])
    op(out[lo], mask[hi], out=out[lo])
    if not dilate:
        edge = (np.s_[0], np.s_[-1]) if axis == 0 else (np.s_[:, 0], np.s_[:, -1])
        out[edge[0]] = out[edge[1]] = False
    return out


def square_filter(mask: np.ndarray, radius: int, *, dilate: bool) -> np.ndarray:
    """Binary dilation or erosion with a (2r+1)² square, outside pixels 0 (as
    ``scipy.ndimage.binary_dilation/erosion(mask, np.ones((2r+1,)*2))``), by
    separable shifted logical ops, several times faster than ndimage here.
    (h, w) bool → (h, w) bool."""
    for _ in range(radius):
        mask = _step(_step(mask, 1, dilate), 0, dilate)
    return mask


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


@numba.njit(cache=True, nogil=True)
def _fill_holes_kernel(mask):  # pragma: no cover - numba
    """Flood the 4-connected background from the border of an (h, w) uint8 0/1
    mask; what the flood does not reach is object or hole → 1."""
    h, w = mask.shape
    out = np.ones((h, w), np.uint8)
    stack = np.empty(h * w + 1, np.int64)
    top = 0
    for y in range(h):
        for x in range(w):
            if (y == 0 or x == 0 or y == h - 1 or x == w - 1) and mask[y, x] == 0:
                out[y, x] = 0
                stack[top] = y * w + x
                top += 1
    flat_m, flat_o = mask.ravel(), out.ravel()
    while top:
        top -= 1
        p = stack[top]
        x = p % w
        for q, ok in ((p - w, p >= w), (p + w, p < (h - 1) * w), (p - 1, x > 0), (p + 1, x < w - 1)):
            if ok and flat_o[q] == 1 and flat_m[q] == 0:
                flat_o[q] = 0
                stack[top] = q
                top += 1
    return out


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill background regions not connected to the image border, as
    ``scipy.ndimage.binary_fill_holes`` (4-connected background) but with one
    flood fill instead of iterated dilations. (h, w) bool → (h, w) bool."""
    return _fill_holes_kernel(np.ascontiguousarray(mask, dtype=np.uint8)).view(bool)


@numba.njit(cache=True, nogil=True)
def _label_stats(labels, n):  # pragma: no cover - numba
    """Pixel count and bounding box (y0, x0, y1, x1) of labels 0..n in one pass."""
    sizes = np.zeros(n + 1, np.int64)
    boxes = np.empty((n + 1, 4), np.int64)
    boxes[:, 0:2] = 1 << 40
    boxes[:, 2:4] = -1
    h, w = labels.shape
    for y in range(h):
        for x in range(w):
            k = labels[y, x]
            if k == 0:
                continue
            sizes[k] += 1
            boxes[k, 0], boxes[k, 1] = min(boxes[k, 0], y), min(boxes[k, 1], x)
            boxes[k, 2], boxes[k, 3] = max(boxes[k, 2], y), max(boxes[k, 3], x)
    return sizes, boxes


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
    sizes, boxes = _label_stats(labels, n)
    ids = np.flatnonzero(sizes[1:] >= min_area) + 1
    return labels, ids, sizes[ids], [np.s_[b[0]:b[2] + 1, b[1]:b[3] + 1] for b in boxes[ids]]


def choose(labels: np.ndarray, ids: np.ndarray, sizes: np.ndarray, near: tuple[float, float] | None) -> int:
    """Index into ``ids`` of the largest component, or with ``near`` = (x, y) of
    the one with a pixel closest to that point."""
    if near is None or len(ids) == 1:
        return int(np.argmax(sizes))
    y, x = np.nonzero(np.isin(labels, ids))
    d2 = (x - near[0]) ** 2 + (y - near[1]) ** 2
    return int(np.flatnonzero(ids == labels[y, x][np.argmin(d2)])[0])


def smoothstep(d: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """0 below ``lo``, 1 above ``hi``, the cubic 3t² − 2t³ in between.
    Any shape → float64 of the same shape."""
    t = np.clip((d.astype(np.float64) - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def local_contrast(d: np.ndarray, interior: np.ndarray, radius: int) -> np.ndarray:
    """|F − B| near each pixel: the mean difference over the object's interior
    pixels within a (2r+1)² window; where there are none (thin parts), the mean
    over the whole interior.

    d : (h, w) uint8; interior : (h, w) bool → (h, w) float64, ≥ 1.
    """
    size = 2 * radius + 1
    inside = interior.astype(np.float64)
    total = ndimage.uniform_filter(d * inside, size, mode="constant") * size ** 2
    count = np.rint(ndimage.uniform_filter(inside, size, mode="constant") * size ** 2)
    fallback = float(d[interior].mean()) if interior.any() else 1.0
    c = np.where(count > 0, total / np.maximum(count, 1), fallback)
    return np.maximum(c, 1.0)


def soft_alpha(d: np.ndarray, core: np.ndarray, lo: float, hi: float, feather: int) -> np.ndarray:
    """The soft matte of one object by difference matting.

    With I = αF + (1 − α)B, |I − B| = α|F − B|, so at the object's edge
    α = d / C with C the local contrast (:func:`local_contrast`), gated by the
    smoothstep from ``lo`` to ``hi`` so that noise stays transparent. Alpha is
    restricted to the core dilated by ``feather`` px; the interior (the core
    eroded by one pixel, filled holes included) is opaque.

    Parameters
    ----------
    d : (h, w) uint8 ndarray, difference to the plate.
    core : (h, w) bool ndarray, the cleaned, hole-filled mask of the object.
    lo, hi : gate, difference levels (hi is the mask threshold).

    Returns
    -------
    (h, w) float64 ndarray in [0, 1].
    """
    interior = square_filter(core, 1, dilate=False)
    c = local_contrast(d, interior, feather + 1)
    alpha = np.minimum(1.0, d / c) * smoothstep(d, lo, hi) * square_filter(core, feather, dilate=True)
    alpha[interior] = 1.0
    return alpha


def unmix(image: np.ndarray, plate: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Sprite colour F from I = αF + (1 − α)B, i.e. F = (I − (1 − α)B)/α,
    clipped to [0, 255]; where α = 0 the image colour is kept.

    Parameters
    ----------
    image, plate : (h, w) or (h, w, 3) uint8 / int16 ndarrays.
    alpha : (h, w) float64 ndarray in [0, 1].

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
    alpha : (h, w) float64 ndarray, not all zero.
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


@numba.njit(cache=True, nogil=True)
def _integral(values, interior):  # pragma: no cover - numba
    """Summed-area tables (h+1, w+1) of values·interior and of interior."""
    h, w = values.shape
    total = np.zeros((h + 1, w + 1))
    count = np.zeros((h + 1, w + 1))
    for y in range(h):
        for x in range(w):
            v, c = (float(values[y, x]), 1.0) if interior[y, x] else (0.0, 0.0)
            total[y + 1, x + 1] = v + total[y, x + 1] + total[y + 1, x] - total[y, x]
            count[y + 1, x + 1] = c + count[y, x + 1] + count[y + 1, x] - count[y, x]
    return total, count


@numba.njit(cache=True, nogil=True)
def _contrast_at(total, count, y, x, radius, fallback):  # pragma: no cover - numba
    h, w = total.shape[0] - 1, total.shape[1] - 1
    y0, y1, x0, x1 = max(0, y - radius), min(h, y + radius + 1), max(0, x - radius), min(w, x + radius + 1)
    n = count[y1, x1] - count[y0, x1] - count[y1, x0] + count[y0, x0]
    if n < 0.5:
        return max(fallback, 1.0)
    return max((total[y1, x1] - total[y0, x1] - total[y1, x0] + total[y0, x0]) / n, 1.0)


@numba.njit(cache=True, nogil=True)
def _cutout_kernel(image, plate, d, band, interior, lo, hi, radius):  # pragma: no cover - numba
    """Fused soft alpha + un-mixing + moments over an (h, w, C) region; see
    :func:`matte` (its numpy twin is ``cutout(..., soft_alpha(...))``)."""
    h, w, nc = image.shape
    total, count = _integral(d, interior)
    fallback = total[h, w] / count[h, w] if count[h, w] > 0 else 1.0
    rgba = np.zeros((h, w, 4), np.uint8)
    moments = np.zeros(3)
    box = np.array([w, h, -1, -1])
    for y in range(h):
        for x in range(w):
            a = 0.0
            if interior[y, x]:
                a = 1.0
            elif band[y, x] and d[y, x] > lo:
                t = min((d[y, x] - lo) / (hi - lo), 1.0)
                a = min(1.0, d[y, x] / _contrast_at(total, count, y, x, radius, fallback)) * (t * t * (3.0 - 2.0 * t))
            if a <= 0:  # transparent: keep the image colour, as unmix does
                for c in range(3):
                    rgba[y, x, c] = image[y, x, c if nc == 3 else 0]
                continue
            safe = max(a, 1.0 / 255.0)
            for c in range(3):
                k = c if nc == 3 else 0
                f = (image[y, x, k] - (1.0 - a) * plate[y, x, k]) / safe
                rgba[y, x, c] = np.uint8(min(max(np.rint(f), 0.0), 255.0))
            rgba[y, x, 3] = np.uint8(np.rint(a * 255.0))
            moments[0] += a
            moments[1] += a * x
            moments[2] += a * y
            box[0], box[1] = min(box[0], x), min(box[1], y)
            box[2], box[3] = max(box[2], x), max(box[3], y)
    return rgba, moments, box


def matte(image: np.ndarray, plate: np.ndarray, d: np.ndarray, core: np.ndarray, lo: float, hi: float,
          feather: int, origin: tuple[int, int]) -> Cutout:
    """Soft-matte one object and cut it out: :func:`soft_alpha`, :func:`unmix`
    and :func:`cutout` fused in one numba pass.

    Parameters
    ----------
    image : (h, w) or (h, w, 3) uint8 ndarray, the frame region.
    plate : same shape int16 ndarray.
    d : (h, w) uint8 ndarray, difference to the plate.
    core : (h, w) bool ndarray, hole-filled object mask (not empty).
    origin : (x, y) of the region's top-left in the frame.
    """
    as3 = (lambda a: a[..., None]) if image.ndim == 2 else (lambda a: a)
    band = square_filter(core, feather, dilate=True)
    interior = square_filter(core, 1, dilate=False)
    rgba, (area, mx, my), (x0, y0, x1, y1) = _cutout_kernel(
        np.ascontiguousarray(as3(image)), np.ascontiguousarray(as3(plate)), d, band, interior,
        float(lo), float(hi), feather + 1)
    return Cutout(rgba=rgba[y0:y1 + 1, x0:x1 + 1], origin=(origin[0] + int(x0), origin[1] + int(y0)),
                  centroid=(origin[0] + mx / area, origin[1] + my / area), area=float(area))
