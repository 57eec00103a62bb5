"""Binary morphology and connected components on the small search box of
:mod:`videosprites._track`: square dilation/erosion, the opening + closing that
cleans the foreground mask, hole filling and 8-connected labelling, each one
numba pass (the per-frame cost of extraction is a few of these on a box of
~30 k pixels). The scipy.ndimage equivalents are the test oracles.

Masks are (h, w) bool ndarrays; pixels outside the array count as background.
"""
from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage

_SQUARE = np.ones((3, 3), bool)


@numba.njit(cache=True, nogil=True)
def _three(src, dst, dilate):  # pragma: no cover - numba
    """dst = 3×3 dilation or erosion (outside counts as 0) of src, separable,
    branch-free inner loops (vectorised)."""
    h, w = src.shape
    tmp = np.empty_like(src)
    for y in range(h):
        row, out = src[y], tmp[y]
        if dilate:
            for x in range(1, w - 1):
                out[x] = row[x - 1] | row[x] | row[x + 1]
            out[0], out[w - 1] = row[0] | row[min(1, w - 1)], row[w - 1] | row[max(w - 2, 0)]
        else:
            for x in range(1, w - 1):
                out[x] = row[x - 1] & row[x] & row[x + 1]
            out[0] = out[w - 1] = False
    for y in range(h):
        up, mid, down, out = tmp[max(y - 1, 0)], tmp[y], tmp[min(y + 1, h - 1)], dst[y]
        if dilate:
            for x in range(w):
                out[x] = up[x] | mid[x] | down[x]
        elif 0 < y < h - 1:
            for x in range(w):
                out[x] = up[x] & mid[x] & down[x]
        else:
            out[:] = False


@numba.njit(cache=True, nogil=True)
def _square(mask, radius, dilate):  # pragma: no cover - numba
    """(2r+1)² square dilation or erosion of an (h, w) bool mask as r 3×3 steps
    (a (2r+1)² square is the r-fold Minkowski sum of the 3×3 one)."""
    out = mask
    for _ in range(radius):
        src, out = out, np.empty_like(mask)
        _three(src, out, dilate)
    return out


def square_filter(mask: np.ndarray, radius: int, *, dilate: bool) -> np.ndarray:
    """Binary dilation or erosion with a (2r+1)² square, outside pixels 0 (as
    ``scipy.ndimage.binary_dilation/erosion(mask, np.ones((2r+1,)*2))``), as r
    separable 3×3 steps. (h, w) bool → (h, w) bool."""
    if radius == 0 or mask.size == 0:
        return mask.copy()
    return _square(np.ascontiguousarray(mask, dtype=bool), int(radius), bool(dilate))


@numba.njit(cache=True, nogil=True)
def _clean_kernel(mask):  # pragma: no cover - numba
    opened = _square(_square(mask, 1, False), 1, True)
    closed = _square(_square(opened, 1, True), 1, False)
    return closed | opened


def clean(mask: np.ndarray) -> np.ndarray:
    """Opening then closing with a 3×3 square: drops isolated noise pixels and
    bridges one-pixel gaps (closing is not allowed to erode the opened mask at
    the image edge). (h, w) bool → (h, w) bool."""
    if mask.size == 0:
        return mask.copy()
    return _clean_kernel(np.ascontiguousarray(mask, dtype=bool))


def clean_reference(mask: np.ndarray) -> np.ndarray:
    """scipy twin of :func:`clean` (the test oracle)."""
    opened = ndimage.binary_opening(mask, _SQUARE)
    return ndimage.binary_closing(opened, _SQUARE) | opened


@numba.njit(cache=True, nogil=True)
def _find_root(parent, r):  # pragma: no cover - numba
    while parent[r] != r:
        parent[r] = parent[parent[r]]
        r = parent[r]
    return r


@numba.njit(cache=True, nogil=True)
def _runs(mask, value):  # pragma: no cover - numba
    """Horizontal runs of pixels equal to ``value``: (R, 3) int32 rows (y, x0, x1), x1 exclusive."""
    h, w = mask.shape
    runs = np.empty((h * ((w + 1) // 2) + 1, 3), np.int32)
    n = 0
    for y in range(h):
        x = 0
        while x < w:
            if mask[y, x] != value:
                x += 1
                continue
            x0 = x
            while x < w and mask[y, x] == value:
                x += 1
            runs[n, 0], runs[n, 1], runs[n, 2] = y, x0, x
            n += 1
    return runs[:n]


@numba.njit(cache=True, nogil=True)
def _label_runs(mask, value, eight):  # pragma: no cover - numba
    """Connected components of the pixels equal to ``value`` (8- or 4-connected)
    by union-find over runs; labels 1..n in raster order of each component's
    first pixel (as scipy.ndimage.label). Returns labels (h, w) int32, pixel
    counts (n+1,) and boxes (n+1, 4) = (y0, x0, y1, x1) inclusive."""
    h, w = mask.shape
    runs = _runs(mask, value)
    n = len(runs)
    parent = np.arange(n)
    reach = 1 if eight else 0
    prev, cur = 0, 0  # first run of the previous row still to test, first of the current row
    for r in range(n):
        if r > 0 and runs[r, 0] != runs[r - 1, 0]:
            prev, cur = (cur if runs[r, 0] == runs[r - 1, 0] + 1 else r), r
        while prev < cur and runs[prev, 2] + reach <= runs[r, 1]:
            prev += 1  # ends left of this run: cannot touch it or any later run
        q = prev
        while q < cur and runs[q, 1] < runs[r, 2] + reach:  # runs of row y - 1 touching this one
            a, b = _find_root(parent, q), _find_root(parent, r)
            parent[max(a, b)] = min(a, b)
            q += 1
    labels = np.zeros((h, w), np.int32)
    final = np.zeros(n, np.int32)
    sizes, boxes = np.zeros(n + 1, np.int64), np.zeros((n + 1, 4), np.int64)
    k = 0
    for r in range(n):
        root = _find_root(parent, r)
        if final[root] == 0:
            k += 1
            final[root] = k
            boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3] = h, w, -1, -1
        lab, y, x0, x1 = final[root], runs[r, 0], runs[r, 1], runs[r, 2]
        labels[y, x0:x1] = lab
        sizes[lab] += x1 - x0
        boxes[lab, 0], boxes[lab, 1] = min(boxes[lab, 0], y), min(boxes[lab, 1], x0)
        boxes[lab, 2], boxes[lab, 3] = max(boxes[lab, 2], y), max(boxes[lab, 3], x1 - 1)
    return labels, sizes[:k + 1], boxes[:k + 1]


@numba.njit(cache=True, nogil=True)
def _fill_holes_kernel(mask):  # pragma: no cover - numba
    """Background components (4-connected) that do not reach the border are holes."""
    h, w = mask.shape
    labels, _, boxes = _label_runs(mask, False, False)
    hole = (boxes[:, 0] > 0) & (boxes[:, 1] > 0) & (boxes[:, 2] < h - 1) & (boxes[:, 3] < w - 1)
    hole[0] = False
    out = mask.copy()
    for y in range(h):
        for x in range(w):
            out[y, x] |= hole[labels[y, x]]
    return out


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill background regions not connected to the image border, as
    ``scipy.ndimage.binary_fill_holes`` (4-connected background), by labelling
    the background once. (h, w) bool → (h, w) bool."""
    return _fill_holes_kernel(np.ascontiguousarray(mask, dtype=bool))


def components(mask: np.ndarray, min_area: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """8-connected components of at least ``min_area`` pixels.

    Returns
    -------
    labels : (h, w) int32 ndarray, 1..n as ``scipy.ndimage.label(mask, ones((3, 3)))``.
    ids : (K,) int64 ndarray of kept labels
    sizes : (K,) int64 ndarray, their pixel counts
    slices : list of K (slice, slice) bounding boxes.
    """
    return _kept(*_label_runs(np.ascontiguousarray(mask, dtype=bool), True, True), min_area)


@numba.njit(cache=True, nogil=True)
def _segment(d, threshold):  # pragma: no cover - numba
    return _label_runs(_clean_kernel(d >= threshold), True, True)


def segment(d: np.ndarray, threshold: float, min_area: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """``components(clean(d >= threshold), min_area)`` in one numba call: the
    per-frame foreground of :mod:`videosprites._track`. d : (h, w) uint8."""
    return _kept(*_segment(np.ascontiguousarray(d), float(threshold)), min_area)


def _kept(labels, sizes, boxes, min_area):
    ids = np.flatnonzero(sizes[1:] >= min_area) + 1
    return labels, ids, sizes[ids], [np.s_[b[0]:b[2] + 1, b[1]:b[3] + 1] for b in boxes[ids]]
