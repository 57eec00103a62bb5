"""The soft alpha of thin, faint parts (a larva's tail, a spider's legs) by
closed-form matting (Levin, Lischinski & Weiss 2008, through pymatting) for
:func:`videosprites.extraction.matte.matte`.

Difference matting (α = d / C) is exact where the object is wide and the
contrast well above the noise. In a thin part C can only be guessed from the
part itself, and when its contrast is a few noise σ the matte breaks into dots.
Closed-form matting fits α as a locally linear function of the colour in 3×3
windows, which regularises it along the part. It costs ~30 ms on a 66×75 crop,
so it is solved only in the box around the thin pixels and only where needed:
at least :data:`MIN_THIN` thin pixels whose median difference is below
:data:`SNR` × the noise σ (the C-start fish's tail; never the mouse's, whose
tail stands ~30σ above the noise).
"""
from __future__ import annotations

import numba
import numpy as np

from .morph import _square, square_filter

MIN_THIN = 10   # thin pixels below which no solve is worth it
SNR = 4.0       # median thin-pixel difference over the noise σ below which the part is "faint"
SURE = 0.95     # difference-matting α at or above which a pixel is a known foreground


def thin_pixels(core: np.ndarray, seed: np.ndarray, feather: int) -> np.ndarray:
    """(h, w) bool: pixels of the object's mask ``core`` with no interior pixel
    (:func:`videosprites.extraction.alpha.soft_alpha`'s) within ``feather`` + 1 px: its thin parts."""
    return _thin_kernel(np.ascontiguousarray(core, dtype=bool), np.ascontiguousarray(seed, dtype=bool), int(feather))


@numba.njit(cache=True, nogil=True)
def _thin_kernel(core, seed, feather):  # pragma: no cover - numba
    interior = _square(seed & core, 1, False) | _square(core, 2, False)
    return core & ~_square(interior, feather + 1, True)


def needed(d: np.ndarray, thin: np.ndarray, noise: float) -> bool:
    """True when the thin part is large and faint enough to solve (module docstring)."""
    return noise > 0 and int(thin.sum()) >= MIN_THIN and float(np.median(d[thin])) < SNR * noise


def refine(image: np.ndarray, alpha: np.ndarray, core: np.ndarray, thin: np.ndarray) -> np.ndarray:
    """Closed-form α in the box around the thin pixels, difference-matting α elsewhere.

    Trimap: foreground where the difference α ≥ :data:`SURE`, background
    outside the mask dilated by one pixel, unknown between.

    Parameters
    ----------
    image : (h, w) or (h, w, 3) uint8 ndarray (already through the luma table).
    alpha : (h, w) float64 ndarray, difference-matting α.
    core : (h, w) bool ndarray, the object's mask.
    thin : (h, w) bool ndarray, :func:`thin_pixels`.

    Returns
    -------
    (h, w) float64 ndarray in [0, 1]: a new array.
    """
    from pymatting import estimate_alpha_cf

    ys, xs = np.flatnonzero(thin.any(axis=1)), np.flatnonzero(thin.any(axis=0))
    sl = (slice(max(ys[0] - 3, 0), ys[-1] + 4), slice(max(xs[0] - 3, 0), xs[-1] + 4))
    a, mask = alpha[sl], core[sl]
    trimap = np.where(square_filter(mask, 1, dilate=True), 0.5, 0.0)
    trimap[mask & (a >= SURE)] = 1.0
    out = alpha.copy()
    if not (trimap == 1.0).any():
        return out
    rgb = image[sl].astype(np.float64) / 255.0
    rgb = np.repeat(rgb[..., None], 3, axis=2) if rgb.ndim == 2 else rgb
    solved = np.clip(estimate_alpha_cf(rgb, trimap), 0.0, 1.0)
    unknown = trimap == 0.5
    out[sl][unknown] = solved[unknown]
    return out


RIDGE = 7   # px: a ridge of the difference narrower than a line of 2·RIDGE + 1 px across it is a thin part
            # (the mouse's tail, 8–12 px across its two dark edges and the shadow between at its base; a
            # 7 px line or an 11×11 square left 82 % of the crops with the tail cut off a few px from the body)


def ridge(d: np.ndarray, grown: np.ndarray, radius: int, margin: float) -> np.ndarray:
    """(h, w) bool: the pixels of ``grown`` where the difference stands above its
    grey opening by a line of 2r+1 px, in whichever of the four directions
    (0°, 90°, 45°, 135°) gives the lowest opening — the white top-hat by lines
    t = d − min_θ (d ⊖ L_θ) ⊕ L_θ — by hysteresis: t ≥ ``margin``, or t ≥ ¾
    ``margin`` within r px of such a pixel through such pixels (r steps of a
    3×3 dilation; the tail's base, where it meets the body's shadow, stands
    only 15–20 levels above it). A ridge narrower than the
    line across it (a tail lying on the shadow it crosses) stands above it; a
    ramp (the shadow falling off from the body, however strong) does not, since
    the line from the pixel up the ramp fits under it, and neither does a
    plateau wider than the line in every direction (the body).

    d : (h, w) uint8; grown : (h, w) bool. The lines see only the array (the
    erosion and the dilation take their extreme over the part of the line
    inside it: an outside counted 0 made the up-ramp end of a shadow cut by
    the array's edge a ridge). Computed on the box of ``grown`` padded by 2r
    (the opening there reads d no farther), except at the array's edges.
    """
    return _ridge_kernel(np.ascontiguousarray(d), np.ascontiguousarray(grown, dtype=bool), int(radius),
                         float(margin))


def ridge_reference(d: np.ndarray, grown: np.ndarray, radius: int, margin: float) -> np.ndarray:
    """scipy twin of :func:`ridge` (the test oracle): ``ndimage.grey_erosion`` (outside
    255) then ``grey_dilation`` (outside 0) by the four line footprints on the whole array."""
    from scipy import ndimage

    n = 2 * radius + 1
    lines = (np.ones((1, n), bool), np.ones((n, 1), bool), np.eye(n, dtype=bool), np.eye(n, dtype=bool)[::-1])
    opened = np.min([ndimage.grey_dilation(ndimage.grey_erosion(d, footprint=f, mode="constant", cval=255),
                                           footprint=f, mode="constant", cval=0) for f in lines], axis=0)
    top = d.astype(np.int16) - opened
    weak = grown & (top >= 0.75 * margin)
    out = weak & (top >= margin)
    for _ in range(radius):
        out = ndimage.binary_dilation(out, np.ones((3, 3), bool)) & weak
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _extreme_rows(a, b, out, lowest):  # pragma: no cover - numba
    """out = min(a, b) (``lowest``) or max(a, b), element-wise, of three (w,) rows."""
    if lowest:
        for x in range(len(out)):
            out[x] = min(a[x], b[x])
    else:
        for x in range(len(out)):
            out[x] = max(a[x], b[x])


@numba.njit(cache=True, nogil=True)
def _columns(src, radius, lowest):  # pragma: no cover - numba
    """(h, w) uint8: the min (``lowest``) or max of ``src`` over the 2r+1 rows around
    each row that lie in the array, by van Herk/Gil-Werman: running extremes
    forward and backward within blocks of 2r+1 rows of ``src`` padded by r rows
    of 255 (min) or 0 (max) each side, three row operations a row whatever r
    (whole rows at a time, so the loops vectorise; the padding is not copied)."""
    h, w = src.shape
    k, n = 2 * radius + 1, h + 2 * radius
    neutral = np.full(w, 255 if lowest else 0, np.uint8)
    fwd, bwd = np.empty((n, w), np.uint8), np.empty((n, w), np.uint8)
    for i in range(n):
        row = src[i - radius] if radius <= i < radius + h else neutral
        if i % k:
            _extreme_rows(fwd[i - 1], row, fwd[i], lowest)
        else:
            fwd[i] = row
    for i in range(n - 1, -1, -1):
        row = src[i - radius] if radius <= i < radius + h else neutral
        if i % k != k - 1 and i < n - 1:
            _extreme_rows(bwd[i + 1], row, bwd[i], lowest)
        else:
            bwd[i] = row
    out = np.empty((h, w), np.uint8)
    for y in range(h):
        _extreme_rows(bwd[y], fwd[y + 2 * radius], out[y], lowest)
    return out


@numba.njit(cache=True, nogil=True)
def _sheared(src, step, fill):  # pragma: no cover - numba
    """(h, w + h − 1) uint8 with row y of ``src`` moved right by y (``step`` 1) or by
    h − 1 − y (−1), ``fill`` elsewhere: the 45° (135°) diagonals become columns."""
    h, w = src.shape
    out = np.full((h, w + h - 1), fill, np.uint8)
    for y in range(h):
        s = y if step > 0 else h - 1 - y
        out[y, s:s + w] = src[y]
    return out


@numba.njit(cache=True, nogil=True)
def _unsheared(sheared, step, w):  # pragma: no cover - numba
    """The (h, w) array that :func:`_sheared` moved."""
    h = sheared.shape[0]
    out = np.empty((h, w), np.uint8)
    for y in range(h):
        s = y if step > 0 else h - 1 - y
        out[y] = sheared[y, s:s + w]
    return out


@numba.njit(cache=True, nogil=True)
def _line_opening(src, radius):  # pragma: no cover - numba
    """(h, w) uint8: the least grey opening of ``src`` by a line of 2r+1 px at 0°, 90°,
    45° and 135°, each line seeing only the array (a sheared diagonal's padding is
    255 for the erosion, then 0 for the dilation)."""
    h, w = src.shape
    low = _columns(_columns(src, radius, True), radius, False)
    across = _columns(_columns(np.ascontiguousarray(src.T), radius, True), radius, False)
    low = np.minimum(low, np.ascontiguousarray(across.T))  # contiguous: a strided minimum took 4× longer
    for step in (1, -1):
        eroded = _columns(_sheared(src, step, 255), radius, True)
        for y in range(h):
            s = y if step > 0 else h - 1 - y
            eroded[y, :s] = 0
            eroded[y, s + w:] = 0
        low = np.minimum(low, _unsheared(_columns(eroded, radius, False), step, w))
    return low


@numba.njit(cache=True, nogil=True)
def _ridge_kernel(d, grown, radius, margin):  # pragma: no cover - numba
    h, w = d.shape
    out = np.zeros((h, w), np.bool_)
    y0, x0, y1, x1 = h, w, -1, -1
    for y in range(h):
        for x in range(w):
            if grown[y, x]:
                y0, x0, y1, x1 = min(y0, y), min(x0, x), max(y1, y), max(x1, x)
    if y1 < 0 or margin > 255:
        return out
    pad = 2 * radius
    y0, x0, y1, x1 = max(0, y0 - pad), max(0, x0 - pad), min(h, y1 + pad + 1), min(w, x1 + pad + 1)
    box = d[y0:y1, x0:x1].copy()
    top = box - _line_opening(box, radius)  # ≥ 0: an opening lies under d
    least = np.uint8(min(max(np.ceil(margin), 0.0), 255.0))  # t ≥ margin for integer t
    weak_least = np.uint8(min(max(np.ceil(0.75 * margin), 0.0), 255.0))
    weak = np.zeros(box.shape, np.bool_)
    sure = np.zeros(box.shape, np.bool_)
    for y in range(y1 - y0):
        row, keep = top[y], grown[y0 + y, x0:x1]
        for x in range(x1 - x0):
            weak[y, x] = keep[x] & (row[x] >= weak_least)
            sure[y, x] = keep[x] & (row[x] >= least)
    for _ in range(radius):
        sure = _square(sure, 1, True) & weak
    out[y0:y1, x0:x1] = sure
    return out
