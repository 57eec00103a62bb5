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

from .morph import _box_of, _crop, _square, square_filter

MIN_THIN = 10   # thin pixels below which no solve is worth it
SNR = 4.0       # median thin-pixel difference over the noise σ below which the part is "faint"
SURE = 0.95     # difference-matting α at or above which a pixel is a known foreground


def thin_pixels(core: np.ndarray, seed: np.ndarray, feather: int) -> np.ndarray:
    """(h, w) bool: pixels of the object's mask ``core`` with no interior pixel
    (:func:`videosprites.extraction.alpha.soft_alpha`'s) within ``feather`` + 1 px: its thin parts."""
    return _thin_kernel(np.ascontiguousarray(core, dtype=bool), np.ascontiguousarray(seed, dtype=bool), int(feather))


@numba.njit(cache=True, nogil=True)
def _thin_kernel(core, seed, feather):  # pragma: no cover - numba
    """The pixelwise steps as flat loops over the C-contiguous masks (numba does
    not vectorise 2-d bool expressions such as ``core & ~grown``)."""
    n = core.size
    cf, sf = core.ravel(), seed.ravel()
    both = np.empty(core.shape, np.bool_)
    bf = both.ravel()
    for i in range(n):
        bf[i] = sf[i] & cf[i]
    eroded, wide = _square(both, 1, False).ravel(), _square(core, 2, False).ravel()
    for i in range(n):
        bf[i] = eroded[i] | wide[i]  # the interior
    near = _square(both, feather + 1, True).ravel()
    out = np.empty(core.shape, np.bool_)
    of = out.ravel()
    for i in range(n):
        of[i] = cf[i] > near[i]  # core and not near the interior
    return out


def faint_part(d: np.ndarray, core: np.ndarray, seed: np.ndarray, feather: int, noise: float) -> np.ndarray | None:
    """The :func:`thin_pixels` of the object when they are :func:`needed`, else None.
    Their median difference can only be below :data:`SNR` × ``noise`` if half of at
    least :data:`MIN_THIN` of them, ⌈MIN_THIN / 2⌉ pixels of ``core``, are (the
    lower of the two middle values is); when fewer core pixels are, the thin
    pixels are not made (the mouse: 97 % of frames, 0.03 ms each).

    d : (h, w) uint8; core, seed : (h, w) bool."""
    if noise <= 0 or _below(np.ascontiguousarray(d), np.ascontiguousarray(core, dtype=bool),
                            SNR * noise) < -(-MIN_THIN // 2):
        return None
    thin = thin_pixels(core, seed, feather)
    return thin if needed(d, thin, noise) else None


@numba.njit(cache=True, nogil=True)
def _below(d, mask, bound):  # pragma: no cover - numba
    """The number of ``mask`` pixels whose ``d`` is below ``bound``."""
    df, mf = d.ravel(), mask.ravel()
    n = 0
    for i in range(mf.size):
        n += mf[i] & (df[i] < bound)
    return n


def needed(d: np.ndarray, thin: np.ndarray, noise: float) -> bool:
    """True when the thin part is large and faint enough to solve (module docstring): at
    least :data:`MIN_THIN` ``thin`` pixels, the median of their (h, w) uint8 ``d`` below
    :data:`SNR` × ``noise``, in one numba pass (``thin.sum()``, ``d[thin]`` and
    ``np.median`` took 0.03 ms a frame on the mouse)."""
    return noise > 0 and bool(_faint(np.ascontiguousarray(d), np.ascontiguousarray(thin, dtype=bool), MIN_THIN,
                                     SNR * noise))


@numba.njit(cache=True, nogil=True)
def _faint(d, thin, least, below):  # pragma: no cover - numba
    """At least ``least`` ``thin`` pixels and the median of their ``d`` (as ``np.median``) below ``below``."""
    df, tf = d.ravel(), thin.ravel()
    n = 0
    for i in range(tf.size):
        n += tf[i]
    if n < least:
        return False
    values, k = np.empty(n), 0
    for i in range(tf.size):
        if tf[i]:
            values[k] = df[i]
            k += 1
    return np.median(values) < below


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
    """out = min(a, b) (``lowest``) or max(a, b), element-wise, of three 1-d views."""
    if lowest:
        for x in range(len(out)):
            out[x] = min(a[x], b[x])
    else:
        for x in range(len(out)):
            out[x] = max(a[x], b[x])


@numba.njit(cache=True, nogil=True)
def _along(p, step, n, lowest):  # pragma: no cover - numba
    """Flat uint8: the min (``lowest``) or max of p[j], p[j + step], …, p[j + (n − 1)·step],
    valid for j < len(p) − (n − 1)·step (garbage beyond), by doubling: the extreme over 2L
    is that of two over L, L·step apart, so ⌈log₂ n⌉ + 1 flat passes on shifted views
    (4 for n = 15) that vectorise, whatever the line's direction in the padded image."""
    size, cur, length = len(p), p, 1
    while length < n:
        reach = min(length, n - length)  # the last pass overlaps the previous extent
        m = max(size - (length + reach - 1) * step, 0)
        nxt = np.empty(size, np.uint8)
        _extreme_rows(cur[:m], cur[reach * step:reach * step + m], nxt[:m], lowest)
        cur, length = nxt, length + reach
    return cur


@numba.njit(cache=True, nogil=True)
def _line_opening(src, radius):  # pragma: no cover - numba
    """(h, w) uint8: the least grey opening of ``src`` by a line of 2r+1 px at 0°, 90°,
    45° and 135°, each line seeing only the array. The image is padded by r px of 255
    (the erosion's neutral), flattened, and each direction is one flat step (1, W, W + 1,
    W − 1 for a padded width W: the padding keeps a line from wrapping into the next
    row); the eroded image is pasted into padding of 0 (the dilation's neutral)."""
    h, w = src.shape
    pad, n = radius, 2 * radius + 1
    wide = w + 2 * pad
    size = (h + 2 * pad) * wide
    padded, eroded = np.full(size, 255, np.uint8), np.zeros(size, np.uint8)
    for y in range(h):
        row, at = src[y], padded[(y + pad) * wide + pad:(y + pad) * wide + pad + w]
        for x in range(w):
            at[x] = row[x]
    low = np.empty((h, w), np.uint8)
    first = True
    for step in (1, wide, wide + 1, wide - 1):
        back = radius * step  # the line's start from its centre
        e = _along(padded, step, n, True)
        for y in range(h):
            c = (y + pad) * wide + pad
            got, at = e[c - back:c - back + w], eroded[c:c + w]
            for x in range(w):
                at[x] = got[x]
        opened = _along(eroded, step, n, False)
        for y in range(h):
            c = (y + pad) * wide + pad - back
            got, row = opened[c:c + w], low[y]
            if first:
                for x in range(w):
                    row[x] = got[x]
            else:
                for x in range(w):
                    row[x] = min(row[x], got[x])
        first = False
    return low


@numba.njit(cache=True, nogil=True)
def _set_indices(flags, out):  # pragma: no cover - numba
    """Write the indices of the set pixels of the 1-d bool ``flags`` into ``out`` in
    order and return their count, reading 8 pixels at a time (a uint64 view) and
    only the words with one set (a branch per pixel over the box took ~25 µs)."""
    b = flags.view(np.uint8)
    words = b[:b.size - b.size % 8].view(np.uint64)
    k = 0
    for j in range(len(words)):
        if words[j]:
            for i in range(8 * j, 8 * j + 8):
                if b[i]:
                    out[k] = i
                    k += 1
    for i in range(8 * len(words), b.size):
        if b[i]:
            out[k] = i
            k += 1
    return k


@numba.njit(cache=True, nogil=True)
def _ridge_kernel(d, grown, radius, margin):  # pragma: no cover - numba
    h, w = d.shape
    out = np.zeros((h, w), np.bool_)
    y0, x0, y1, x1 = _box_of(grown)
    if y1 < 0 or margin > 255:
        return out
    pad = 2 * radius
    y0, x0, y1, x1 = max(0, y0 - pad), max(0, x0 - pad), min(h, y1 + pad + 1), min(w, x1 + pad + 1)
    bh, bw = y1 - y0, x1 - x0
    box = _crop(d, y0, y1, x0, x1)
    low = _line_opening(box, radius)
    least = np.uint8(min(max(np.ceil(margin), 0.0), 255.0))  # t ≥ margin for integer t
    weak_least = np.uint8(min(max(np.ceil(0.75 * margin), 0.0), 255.0))
    # hysteresis: r steps of a 3×3 dilation inside ``weak`` reach the weak pixels at an
    # 8-connected distance ≤ r through weak pixels from a sure one: a breadth-first search
    # over the weak pixels that are not sure (the first step: those beside a sure one)
    weak, sure = np.empty(bh * bw, np.bool_), np.empty(bh * bw, np.bool_)
    for y in range(bh):
        row, opened, keep = box[y], low[y], grown[y0 + y, x0:x1]
        wr, sr = weak[y * bw:(y + 1) * bw], sure[y * bw:(y + 1) * bw]
        for x in range(bw):
            top = row[x] - opened[x]  # ≥ 0: an opening lies under d
            wr[x] = keep[x] & (top >= weak_least)
            sr[x] = keep[x] & (top >= least)
    pend, count = np.empty(bh * bw, np.bool_), 0  # weak, not sure
    for i in range(bh * bw):
        pend[i] = weak[i] > sure[i]
        count += pend[i]
    queue, tail = np.empty(count, np.int64), 0
    if radius > 0 and count > 0:
        near = _square(sure.reshape(bh, bw), 1, True).ravel()  # within 1 px of a sure pixel
        for i in range(bh * bw):
            pend[i] = pend[i] & near[i]
        tail = _set_indices(pend, queue)
        for p in range(tail):
            sure[queue[p]] = True
    head = 0
    for _ in range(radius - 1):
        end = tail
        while head < end:
            i = queue[head]
            head += 1
            y, x = i // bw, i % bw
            for yy in range(max(y - 1, 0), min(y + 2, bh)):
                for xx in range(max(x - 1, 0), min(x + 2, bw)):
                    j = yy * bw + xx
                    if weak[j] and not sure[j]:
                        sure[j] = True
                        queue[tail] = j
                        tail += 1
    for y in range(bh):
        row, got = out[y0 + y, x0:x1], sure[y * bw:(y + 1) * bw]
        for x in range(bw):
            row[x] = got[x]
    return out
