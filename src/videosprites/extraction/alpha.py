"""The soft alpha of one object for :func:`videosprites.extraction.matte.matte`:
difference matting against the local foreground colour (Schödl & Essa 2000,
§2: sprites are cut out by background subtraction and kept with an alpha
channel; I = αF + (1 − α)B). The numba kernel and its numpy twin
(:func:`soft_alpha`, the test oracle).

Images are (h, w) uint8 (gray) or (h, w, 3) uint8 (RGB); masks (h, w) bool.
Pixel (x, y) has its centre at integer coordinates (x, y), y down.
"""
from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage

from .morph import _square, square_filter

NEAR = (1, 2)  # px: an edge pixel is un-mixed against the mean interior colour (RGB video: the sampled one,
               # sampled_alpha) within these radii first (the nearest interior pixels: a striped or shaded
               # body changes colour within a few px; radius 2 biased the synthetic fish's edge α by −0.05,
               # radius 1 by −0.03), else feather + 1

LUMA = (0.299, 0.587, 0.114)  # BT.601 luma weights: Y of the RGB a decoder makes from Y'CbCr 4:2:0 is its
                              # full-resolution Y whatever the half-resolution chroma did (the weights cancel
                              # Cb and Cr), so colour video is un-mixed in Y where the object's luma differs

UNEXPLAINED, STRONG = 0.8, 4.0  # a colour that the best interior candidate leaves unexplained (residual over
                                # UNEXPLAINED of |I − B|²), both differing from the plate by ≥ STRONG·lo, is
                                # opaque: F = I (the legged creature's yellow bands and white eye beside a
                                # blue-green or red interior came out transparent; a weak candidate is the
                                # floor the grown mask took in between a spider's legs, not a colour of it)

SHADOW = 0.5  # where a shadow band was cut off next to the object, α (of the object over the
              # plate) up to this is the shadow's darkening, not the object: α' = (α − s)/(1 − s)


def _channels(a: np.ndarray) -> np.ndarray:
    """(h, w, C) view of an (h, w) or (h, w, C) array."""
    return a[..., None] if a.ndim == 2 else a


def smoothstep(d: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """0 below ``lo``, 1 above ``hi``, the cubic 3t² − 2t³ in between.
    Any shape → float64 of the same shape."""
    t = np.clip((d.astype(np.float64) - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def local_contrast(d: np.ndarray, interior: np.ndarray, radius: int, mask: np.ndarray | None = None) -> np.ndarray:
    """|F − B| near each pixel: the mean difference over the object's interior
    pixels within a (2r+1)² window; where there are none (thin parts: a tail,
    a leg), the largest difference of the ``mask`` pixels in the 3×3 window
    (a part at least one pixel wide covers its middle pixel fully).

    d : (h, w) uint8; interior, mask : (h, w) bool (mask None: the interior)
    → (h, w) float64, ≥ 1.
    """
    size = 2 * radius + 1
    inside = interior.astype(np.float64)
    total = ndimage.uniform_filter(d * inside, size, mode="constant") * size ** 2
    count = np.rint(ndimage.uniform_filter(inside, size, mode="constant") * size ** 2)
    peak = ndimage.maximum_filter(d * (interior if mask is None else mask), 3, mode="constant")
    c = np.where(count > 0, total / np.maximum(count, 1), peak)
    return np.maximum(c, 1.0)


def _box_sum(a: np.ndarray, radius: int) -> np.ndarray:
    """(h, w): the sum of ``a`` over the (2r+1)² window around each pixel, outside counting 0
    (int64, float64 for a float ``a``)."""
    h, w = a.shape
    kind = np.float64 if a.dtype.kind == "f" else np.int64
    t = np.zeros((h + 1, w + 1), kind)
    t[1:, 1:] = a.astype(kind).cumsum(0).cumsum(1)
    y0, x0 = np.clip(np.arange(h) - radius, 0, h), np.clip(np.arange(w) - radius, 0, w)
    y1, x1 = np.clip(np.arange(h) + radius + 1, 0, h), np.clip(np.arange(w) + radius + 1, 0, w)
    return t[y1][:, x1] - t[y0][:, x1] - t[y1][:, x0] + t[y0][:, x0]


def projected_alpha(image: np.ndarray, plate: np.ndarray, interior: np.ndarray, radius: int,
                    least: float) -> np.ndarray:
    """α from the colour line of the local foreground and the plate.

    With I = αF + (1 − α)B in every channel, α = (I − B)·(F − B) / |F − B|²
    (the projection of I onto the segment B→F), F the mean colour of the
    object's interior pixels within a (2r+1)² window and B the plate.

    image : (h, w) or (h, w, C) uint8 (through the luma table) or float64
    (luma, :func:`luma`); plate: same shape int16 or float64; interior :
    (h, w) bool → (h, w) float64 in [0, 1], NaN where the window holds no
    interior pixel or |F − B|² < ``least``.
    """
    img, b = _channels(image).astype(np.float64), _channels(plate).astype(np.float64)
    n = _box_sum(interior, radius)
    f = np.stack([_box_sum(img[..., c] * interior, radius) for c in range(img.shape[2])], -1) \
        / np.maximum(n, 1)[..., None] - b
    num, den = ((img - b) * f).sum(-1), (f * f).sum(-1)
    a = np.clip(num / np.maximum(den, 1e-9), 0.0, 1.0)
    return np.where((n > 0) & (den >= least), a, np.nan)


def _shifted(a: np.ndarray, dy: int, dx: int, fill) -> np.ndarray:
    """``a`` moved so that pixel (y, x) holds a[y + dy, x + dx]; ``fill`` outside."""
    out = np.full_like(a, fill)
    h, w = a.shape[:2]
    out[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)] = \
        a[max(0, dy):h - max(0, -dy), max(0, dx):w - max(0, -dx)]
    return out


def sampled_alpha(image: np.ndarray, plate: np.ndarray, interior: np.ndarray, radius: int,
                  least: float) -> np.ndarray:
    """α against the one interior pixel near each pixel whose colour best explains it.

    With the plate B known, each interior pixel q ≠ p within the (2r+1)²
    window is a candidate foreground colour F = I_q (with |F − B|² ≥
    ``least``); its α is the projection of I_p onto B→F (:func:`projected_alpha`)
    and its residual ‖(I_p − B) − α(F − B)‖²; the candidate of least residual
    (first in raster order on a tie) is taken. Its α is then taken in luma,
    (Y_p − Y_B)(Y_F − Y_B)/(Y_F − Y_B)², where (Y_F − Y_B)² ≥ ``least``
    (:data:`LUMA`). Where even that least residual is over :data:`UNEXPLAINED`
    of ‖I_p − B‖² (no candidate's colour lies within ≈ 63° of I_p − B as seen
    from the plate) while both ‖I_p − B‖² and the candidate's ‖F − B‖² are ≥
    :data:`STRONG`² · ``least``, the pixel has a colour the interior near it
    lacks and is taken as its own foreground colour, α = 1 (the low-confidence
    sample of robust matting, Wang & Cohen 2007, resolved towards the object
    since the difference is strong). Sampling (as in sampling-based matting, here with the
    background given) instead of the window's mean colour keeps a pale edge
    beside a dark stripe, or a red head beside a dark thorax, from being
    un-mixed against a colour it does not have.

    image : (h, w, 3) uint8 (through the luma table); plate : (h, w, 3) int16;
    interior : (h, w) bool → (h, w) float64 in [0, 1], NaN where there is no candidate.
    """
    img, b = image.astype(np.float64), plate.astype(np.float64)
    ib, yi, yb = img - b, luma(img), luma(b)
    ib2 = (ib * ib).sum(-1)
    best_e, best, best_f = np.full(interior.shape, np.inf), np.full(interior.shape, np.nan), np.zeros(interior.shape)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            if dy == dx == 0:
                continue
            fb = _shifted(img, dy, dx, 0.0) - b
            den = (fb * fb).sum(-1)
            a = np.clip((ib * fb).sum(-1) / np.maximum(den, 1e-9), 0.0, 1.0)
            e = ((ib - a[..., None] * fb) ** 2).sum(-1)
            fy = _shifted(yi, dy, dx, 0.0) - yb
            ay = np.clip((yi - yb) * fy / np.maximum(fy * fy, 1e-9), 0.0, 1.0)
            take = _shifted(interior, dy, dx, False) & (den >= least) & (e < best_e)
            best_e, best_f = np.where(take, e, best_e), np.where(take, den, best_f)
            best = np.where(take, np.where(fy * fy >= least, ay, a), best)
    strong = STRONG * STRONG * least
    unexplained = (best_e < np.inf) & (best_e > UNEXPLAINED * ib2) & (ib2 >= strong) & (best_f >= strong)
    return np.where(unexplained, 1.0, best)


def luma(image: np.ndarray) -> np.ndarray:
    """(h, w, 3) RGB → (h, w) float64 BT.601 luma Y = 0.299 R + 0.587 G + 0.114 B (:data:`LUMA`)."""
    return image.astype(np.float64) @ np.array(LUMA)


def soft_alpha(image: np.ndarray, plate: np.ndarray, d: np.ndarray, core: np.ndarray, lo: float, hi: float,
               feather: int, seed: np.ndarray | None = None, shadow: np.ndarray | None = None,
               body: float = 255.0) -> np.ndarray:
    """The soft matte of one object by difference matting against the local
    foreground colour (the numpy twin of :func:`matte`'s kernel).

    With I = αF + (1 − α)B, α = (I − B)·(F − B)/|F − B|²
    (:func:`projected_alpha`): F is the mean colour of the object's interior
    within 1 px, else 2 (:data:`NEAR`), else ``feather`` + 1 px. A single contrast
    C = |F − B| for the whole neighbourhood (α = d / C, the largest channel)
    makes the edge of a pale part next to a dark stripe too transparent and
    lets colour the object does not have count; the projection uses all
    channels and the sign of I − B. Where no interior pixel is near (thin
    parts: a tail, a leg) or F ≈ B, α = min(1, d / C) with C the largest
    difference of the mask in the 3×3 window (:func:`local_contrast`).
    An RGB image is un-mixed, within 1 px and 2 px, against the one interior
    colour that best explains the pixel (:func:`sampled_alpha`), and in its
    luma Y (:func:`luma`) first — the projection and the ratio on Y, where
    |F_Y − B_Y| (the ratio: C_Y) reaches ``lo`` — and in RGB only where the
    object's luma is too close to the floor's: video is stored as Y'CbCr
    4:2:0, whose chroma has half the resolution and smears 20–90 levels of R
    or B across a coloured edge, while Y is exact to the pixel.
    Inside the object's mask ``core`` (the hysteresis-grown mask,
    :func:`videosprites.extraction.morph.grow`) that α is used as is: the mask
    already says these pixels belong to the object, however faint. In the
    ring of ``feather`` px around it the same α is gated by the smoothstep
    from ``lo`` to ``hi``, so that noise stays transparent. The interior is
    opaque: the confident ``seed`` mask (default ``core``) eroded by one pixel,
    and the grown mask eroded by two (its 3×3 mean reaches a pixel past the
    edge; eroding it by one would make the partly covered edge opaque) where
    d ≥ ``lo`` (the 3×3 mean bridges the 1–2 px of floor between converging
    legs, which that erosion alone made opaque). Holes
    are not filled, so background seen between legs stays transparent, while
    a low-contrast patch inside the body (a stripe close to the floor's
    colour) is opaque once it is two pixels inside.

    Within ``shadow`` (the object's edge near a broad faint band that
    :func:`videosprites.extraction.morph.keep_and_shadow` cut off: a soft
    shadow), nothing is opaque by rule and the object is un-mixed against the
    shadowed floor B_s = B + s(F − B), s = :data:`SHADOW`: α' = (α − s)/(1 − s)
    clipped at 0, with α = min(1, d / ``body``) against the body's contrast
    (the local interior there holds the shadow's own dark ramp, which made
    the projection ≈ 1 and the shadow a 5–8 px grey rim on the mouse).

    Parameters
    ----------
    image : (h, w) or (h, w, 3) uint8 ndarray (through the luma table).
    plate : same shape int16 ndarray.
    d : (h, w) uint8 ndarray, difference to the plate.
    core : (h, w) bool ndarray, the object's mask.
    lo, hi : gate, difference levels (hi is the mask threshold).
    seed : (h, w) bool ndarray or None, the confident part of ``core``.
    shadow : (h, w) bool ndarray or None, where the object borders a cut-off shadow.
    body : the body's contrast (median ``d`` of its strong pixels), used in ``shadow``.

    Returns
    -------
    (h, w) float64 ndarray in [0, 1].
    """
    interior = square_filter(core if seed is None else seed & core, 1, dilate=False) \
        | (square_filter(core, 2, dilate=False) & (d >= lo))
    pairs = [(image, plate)]  # the channels un-mixed in, first to last
    if image.ndim == 3:
        pairs.insert(0, (luma(image), luma(plate)))
    a = np.full(d.shape, np.nan)
    for r in NEAR:
        if image.ndim == 3:
            a = np.where(np.isnan(a), sampled_alpha(image, plate, interior, r, lo * lo), a)
        else:
            a = np.where(np.isnan(a), projected_alpha(image, plate, interior, r, lo * lo), a)
    for img, b in pairs:
        a = np.where(np.isnan(a) & ~core, projected_alpha(img, b, interior, feather + 1, lo * lo), a)
    ratio = None
    for img, b in pairs[::-1]:  # the part's own contrast C (in the mask) or the interior's near it
        dc = d if img is image else np.abs(img - b)
        c = np.where(core, local_contrast(dc, interior, 0, core), local_contrast(dc, interior, feather + 1, core))
        ratio = np.minimum(1.0, dc / c) if ratio is None else np.where(c >= lo, np.minimum(1.0, dc / c), ratio)
    a = np.where(np.isnan(a), ratio, a)
    ring = square_filter(core, feather, dilate=True) & ~core
    alpha = a * np.where(ring, smoothstep(d, lo, hi), core & (d > 0))
    if shadow is None:
        alpha[interior] = 1.0
        return alpha
    cut = np.clip((np.minimum(1.0, d / body) - SHADOW) / (1.0 - SHADOW), 0.0, 1.0)
    alpha = np.where(shadow, cut * np.where(ring, smoothstep(d, lo, hi), core & (d > 0)), alpha)
    alpha[interior & ~shadow] = 1.0
    return alpha

def soft_alpha_moments(image: np.ndarray, plate: np.ndarray, d: np.ndarray, core: np.ndarray, seed: np.ndarray,
                       lo: float, hi: float, feather: int, lut: np.ndarray | None = None,
                       shadow: np.ndarray | None = None, body: float = 255.0):
    """:func:`soft_alpha` in one numba pass, with the alpha's moments.

    Parameters as :func:`soft_alpha` (``core`` and ``seed`` contiguous bool);
    ``lut`` : (256,) uint8 table applied to ``image`` first, or None;
    ``shadow`` : contiguous bool or None (nowhere), ``body`` its contrast.

    Returns
    -------
    alpha : (h, w) float64 ndarray in [0, 1].
    moments : (3,) float64 (Σα, Σαx, Σαy).
    box : (4,) int64 (x0, y0, x1, y1), inclusive box of α > 0.
    """
    table = np.arange(256, dtype=np.uint8) if lut is None else lut
    zone = np.zeros(d.shape, bool) if shadow is None else shadow
    return _alpha_kernel(d, _channels(image), _channels(plate), table, core, seed, zone, float(body), float(lo),
                         float(hi), int(feather))


@numba.njit(cache=True, nogil=True)
def _interior(core, seed, d, lo):  # pragma: no cover - numba
    """(h, w) bool: the pixels :func:`soft_alpha` makes opaque by rule, ``seed`` ∧ ``core``
    eroded by 1 px, or ``core`` eroded by 2 px where ``d`` ≥ ``lo``, by flat loops over
    the C-contiguous (h, w) masks and ``d`` (numba does not vectorise 2-d bool expressions)."""
    both = np.empty(core.shape, np.bool_)
    bf, cf, sf = both.ravel(), core.ravel(), seed.ravel()
    for i in range(core.size):
        bf[i] = sf[i] & cf[i]
    out = _square(both, 1, False)
    of, wide, df = out.ravel(), _square(core, 2, False).ravel(), d.ravel()
    least = int(min(max(np.ceil(lo), 0.0), 256.0))  # d ≥ lo for integer d
    for i in range(core.size):
        of[i] |= wide[i] & (df[i] >= least)
    return out


@numba.njit(cache=True, nogil=True)
def _float_integral(values, interior):  # pragma: no cover - numba
    """Summed-area table (h+1, w+1) float64 of float values·interior."""
    h, w = values.shape
    total = np.zeros((h + 1, w + 1))
    for y in range(h):
        run = 0.0
        for x in range(w):
            if interior[y, x]:
                run += values[y, x]
            total[y + 1, x + 1] = total[y, x + 1] + run
    return total


@numba.njit(cache=True, nogil=True)
def _luma_planes(image, plate, lut):  # pragma: no cover - numba
    """:func:`luma` of the (lut-mapped) (h, w, 3) image and of the plate: two (h, w) float64."""
    h, w = image.shape[:2]
    yi, yb = np.empty((h, w)), np.empty((h, w))
    for y in range(h):
        for x in range(w):
            yi[y, x] = LUMA[0] * lut[image[y, x, 0]] + LUMA[1] * lut[image[y, x, 1]] + LUMA[2] * lut[image[y, x, 2]]
            yb[y, x] = LUMA[0] * plate[y, x, 0] + LUMA[1] * plate[y, x, 1] + LUMA[2] * plate[y, x, 2]
    return yi, yb


@numba.njit(cache=True, nogil=True, inline="always")
def _box(table, y0, y1, x0, x1):  # pragma: no cover - numba
    return table[y1, x1] - table[y0, x1] - table[y1, x0] + table[y0, x0]


@numba.njit(cache=True, nogil=True, inline="always")
def _window(h, w, y, x, radius):  # pragma: no cover - numba
    """Rows y0:y1 and columns x0:x1 of the (2r+1)² window at (y, x) inside an (h, w) array."""
    return max(0, y - radius), min(h, y + radius + 1), max(0, x - radius), min(w, x + radius + 1)


@numba.njit(cache=True, nogil=True, inline="always")
def _interior_sum(values, c, lut, interior, y0, y1, x0, x1):  # pragma: no cover - numba
    """(n, Σ lut[values[·, ·, c]]) over the ``interior`` pixels of rows y0:y1, columns x0:x1
    (int64: exact, as a summed-area table's box; summed in place, since on the mouse
    ~850 band pixels a frame read a window, of the ~28,000 the tables covered)."""
    n = total = 0
    for yy in range(y0, y1):
        inside, row = interior[yy], values[yy]
        for xx in range(x0, x1):
            if inside[xx]:
                n += 1
                total += lut[row[xx, c]]
    return n, total


@numba.njit(cache=True, nogil=True, inline="always")
def _count(interior, y0, y1, x0, x1):  # pragma: no cover - numba
    """The number of ``interior`` pixels in rows y0:y1, columns x0:x1."""
    n = 0
    for yy in range(y0, y1):
        inside = interior[yy]
        for xx in range(x0, x1):
            n += inside[xx]
    return n


@numba.njit(cache=True, nogil=True)
def _peak_at(d, mask, y, x):  # pragma: no cover - numba
    """The largest ``d`` of the ``mask`` pixels in the 3×3 window at (y, x), at least 1."""
    h, w = d.shape
    peak = 1.0
    for yy in range(max(0, y - 1), min(h, y + 2)):
        for xx in range(max(0, x - 1), min(w, x + 2)):
            if mask[yy, xx]:
                peak = max(peak, float(d[yy, xx]))
    return peak


@numba.njit(cache=True, nogil=True)
def _contrast_at(d, lut, interior, mask, y, x, radius):  # pragma: no cover - numba
    """:func:`local_contrast` at (y, x) of the (h, w, 1) integer ``d`` (``lut``: the identity)."""
    h, w = interior.shape
    y0, y1, x0, x1 = _window(h, w, y, x, radius)
    n, total = _interior_sum(d, 0, lut, interior, y0, y1, x0, x1)
    if n > 0:
        return max(total / n, 1.0)
    return _peak_at(d[:, :, 0], mask, y, x)


@numba.njit(cache=True, nogil=True)
def _luma_contrast_at(ytotal, interior, dy, mask, y, x, radius):  # pragma: no cover - numba
    """:func:`local_contrast` at (y, x) of the float ``dy`` from its interior summed-area table ``ytotal``."""
    h, w = interior.shape
    y0, y1, x0, x1 = _window(h, w, y, x, radius)
    n = _count(interior, y0, y1, x0, x1)
    if n > 0:
        return max(_box(ytotal, y0, y1, x0, x1) / n, 1.0)
    return _peak_at(dy, mask, y, x)


@numba.njit(cache=True, nogil=True, inline="always")
def _projected_at(image, plate, lut, interior, y, x, radius, least):  # pragma: no cover - numba
    """:func:`projected_alpha` at (y, x): α = (I − B)·(F − B) / |F − B|² with F
    the mean interior colour within ``radius``, clipped to [0, 1]; −1 where
    there is no interior pixel or |F − B|² < ``least``."""
    h, w = interior.shape
    y0, y1, x0, x1 = _window(h, w, y, x, radius)
    num = den = 0.0
    for c in range(image.shape[2]):
        n, total = _interior_sum(image, c, lut, interior, y0, y1, x0, x1)
        if n == 0:
            return -1.0
        b = float(plate[y, x, c])
        f = total / n - b
        num += (lut[image[y, x, c]] - b) * f
        den += f * f
    if den < least:
        return -1.0
    return min(max(num / den, 0.0), 1.0)


@numba.njit(cache=True, nogil=True)
def _luma_at(ysum, interior, yi, yb, y, x, radius, least):  # pragma: no cover - numba
    """:func:`_projected_at` on the luma planes ``yi``, ``yb`` (``ysum``: the interior's luma table)."""
    h, w = interior.shape
    y0, y1, x0, x1 = _window(h, w, y, x, radius)
    n = _count(interior, y0, y1, x0, x1)
    if n == 0:
        return -1.0
    f = _box(ysum, y0, y1, x0, x1) / n - yb[y, x]
    if f * f < least:
        return -1.0
    return min(max((yi[y, x] - yb[y, x]) * f / (f * f), 0.0), 1.0)


@numba.njit(cache=True, nogil=True)
def _unmix_at(ysum, image, plate, interior, yi, yb, lut, y, x, radius, least, use_luma):  # pragma: no cover
    """The projected α at (y, x): in luma first (``use_luma``), else in all channels; −1 when neither has it."""
    if use_luma:
        a = _luma_at(ysum, interior, yi, yb, y, x, radius, least)
        if a >= 0.0:
            return a
    return _projected_at(image, plate, lut, interior, y, x, radius, least)


@numba.njit(cache=True, nogil=True)
def _sampled_at(image, plate, lut, interior, yi, yb, y, x, radius, least):  # pragma: no cover - numba
    """:func:`sampled_alpha` at (y, x) of the (h, w, 3) image; −1 where there is no candidate."""
    h, w = interior.shape
    best_e, best, best_f = np.inf, -1.0, 0.0
    ib2 = 0.0
    for c in range(3):
        r = lut[image[y, x, c]] - float(plate[y, x, c])
        ib2 += r * r
    for yy in range(max(0, y - radius), min(h, y + radius + 1)):
        for xx in range(max(0, x - radius), min(w, x + radius + 1)):
            if (yy == y and xx == x) or not interior[yy, xx]:
                continue
            num = den = 0.0
            for c in range(3):
                b = float(plate[y, x, c])
                f = lut[image[yy, xx, c]] - b
                num += (lut[image[y, x, c]] - b) * f
                den += f * f
            if den < least:
                continue
            a = min(max(num / den, 0.0), 1.0)
            e = 0.0
            for c in range(3):
                b = float(plate[y, x, c])
                r = (lut[image[y, x, c]] - b) - a * (lut[image[yy, xx, c]] - b)
                e += r * r
            if e < best_e:
                best_e, best_f = e, den
                fy = yi[yy, xx] - yb[y, x]
                best = min(max((yi[y, x] - yb[y, x]) * fy / (fy * fy), 0.0), 1.0) if fy * fy >= least else a
    strong = STRONG * STRONG * least
    if best >= 0.0 and best_e > UNEXPLAINED * ib2 and ib2 >= strong and best_f >= strong:
        return 1.0
    return best


@numba.njit(cache=True, nogil=True)
def _alpha_kernel(d, image, plate, lut, core, seed, shadow, body, lo, hi, feather):  # pragma: no cover - numba
    """Soft alpha (h, w) float64 of :func:`soft_alpha` with its moments
    (Σα, Σαx, Σαy) and the box (x0, y0, x1, y1) inclusive of α > 0; the band
    (core dilated by ``feather``) and the interior (:func:`_interior`) are made
    here. ``image`` and ``plate`` are (h, w, C); with C = 3 the luma planes and
    their summed-area tables are made too (for C = 1, unused 1×1 zeros). Each
    pixel's case (opaque, an α to find, nothing) is marked in one flat pass; the
    windows of the interior's colour and difference are summed in place
    (:func:`_interior_sum`) for the pixels that read them; the moments are summed
    in raster order."""
    band, radius = _square(core, feather, True), feather + 1
    interior = _interior(core, seed, d, lo)
    h, w = d.shape
    use_luma = image.shape[2] == 3
    if use_luma:
        yi, yb = _luma_planes(image, plate, lut)
    else:
        yi = yb = np.zeros((1, 1))  # unused: nothing made for gray
    dy = np.abs(yi - yb)
    ysum, ytotal = _float_integral(yi, interior), _float_integral(dy, interior)
    d3, identity = d.reshape(h, w, 1), np.arange(256).astype(np.uint8)
    least = lo * lo
    alpha = np.zeros((h, w))
    m0 = m1 = m2 = 0.0
    bx0, by0, bx1, by1 = w, h, -1, -1
    # each pixel's case in one flat pass: 1 opaque by rule, 2 an α to find (in the mask with d > 0,
    # or in the band with d > lo), 0 neither
    kind = np.empty((h, w), np.uint8)
    kf, of, zf, cf, nf, df = kind.ravel(), interior.ravel(), shadow.ravel(), core.ravel(), band.ravel(), d.ravel()
    above = int(min(max(np.floor(lo), -1.0), 255.0))  # d > lo for integer d
    for i in range(h * w):
        opaque = of[i] > zf[i]
        kf[i] = opaque + 2 * (opaque < ((cf[i] & (df[i] > 0)) | (nf[i] & (df[i] > above))))
    for y in range(h):
        todo, zone, mask, dif, out = kind[y], shadow[y], core[y], d[y], alpha[y]
        for x in range(w):
            k = todo[x]
            if k == 0:
                continue
            if k == 1:
                a = 1.0
            else:
                inside = mask[x] and dif[x] > 0
                if zone[x]:  # against the body's contrast, the shadowed floor
                    a = max(min(dif[x] / body, 1.0) - SHADOW, 0.0) / (1.0 - SHADOW)
                elif use_luma:
                    a = _sampled_at(image, plate, lut, interior, yi, yb, y, x, NEAR[0], least)
                    if a < 0.0:
                        a = _sampled_at(image, plate, lut, interior, yi, yb, y, x, NEAR[1], least)
                else:
                    a = _projected_at(image, plate, lut, interior, y, x, NEAR[0], least)
                    if a < 0.0:
                        a = _projected_at(image, plate, lut, interior, y, x, NEAR[1], least)
                if a < 0.0 and not inside:
                    a = _unmix_at(ysum, image, plate, interior, yi, yb, lut, y, x, radius, least, use_luma)
                if a < 0.0:  # thin part (in the mask) or F ≈ B: the contrast of the part itself
                    r = 0 if inside else radius
                    a = min(1.0, dif[x] / _contrast_at(d3, identity, interior, core, y, x, r))
                    if use_luma:
                        c = _luma_contrast_at(ytotal, interior, dy, core, y, x, r)
                        if c >= lo:
                            a = min(1.0, dy[y, x] / c)
                if not inside:
                    t = min((dif[x] - lo) / (hi - lo), 1.0)
                    a *= t * t * (3.0 - 2.0 * t)
                if a <= 0.0:
                    continue
            out[x] = a
            m0 += a
            m1 += a * x
            m2 += a * y
            bx0, by0 = min(bx0, x), min(by0, y)
            bx1, by1 = max(bx1, x), max(by1, y)
    return alpha, np.array([m0, m1, m2]), np.array([bx0, by0, bx1, by1])
