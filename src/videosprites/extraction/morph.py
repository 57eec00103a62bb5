"""Binary morphology and connected components on the small search box of
:mod:`videosprites.extraction.track`: square dilation/erosion, the opening + closing that
cleans the foreground mask, hysteresis growth and 8-connected labelling, each one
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
def _rows3(a, out, w, dilate):  # pragma: no cover - numba
    """out = the 3-pixel OR (``dilate``) or AND along the rows of the flat
    (h·w,) mask ``a`` of rows ``w`` long, outside counting 0: one loop over
    the whole array on shifted views (plain indices, so it is vectorised),
    then each row's first and last pixel set apart."""
    n = a.size
    left, mid, right, dst = a[:n - 2], a[1:n - 1], a[2:], out[1:n - 1]
    if dilate:
        for i in range(n - 2):
            dst[i] = left[i] | mid[i] | right[i]
        for s in range(0, n, w):
            e = s + w - 1
            out[s], out[e] = a[s] | a[min(s + 1, e)], a[e] | a[max(e - 1, s)]
    else:
        for i in range(n - 2):
            dst[i] = left[i] & mid[i] & right[i]
        for s in range(0, n, w):
            out[s] = out[s + w - 1] = False


@numba.njit(cache=True, nogil=True)
def _cols3(a, out, w, dilate):  # pragma: no cover - numba
    """:func:`_rows3` down the columns: rows y − 1, y and y + 1 of the flat mask."""
    n = a.size
    if n <= w:  # one row
        if dilate:
            out[:] = a
        else:
            out[:] = False
        return
    up, mid, down, dst = a[:n - 2 * w], a[w:n - w], a[2 * w:], out[w:n - w]
    if dilate:
        for i in range(n - 2 * w):
            dst[i] = up[i] | mid[i] | down[i]
        first, second, top = a[:w], a[w:2 * w], out[:w]
        for i in range(w):
            top[i] = first[i] | second[i]
        last, before, bottom = a[n - w:], a[n - 2 * w:n - w], out[n - w:]
        for i in range(w):
            bottom[i] = last[i] | before[i]
    else:
        for i in range(n - 2 * w):
            dst[i] = up[i] & mid[i] & down[i]
        out[:w] = False
        out[n - w:] = False


@numba.njit(cache=True, nogil=True)
def _square(mask, radius, dilate):  # pragma: no cover - numba
    """(2r+1)² square dilation or erosion of an (h, w) bool mask, outside
    counting 0 (a (2r+1)² square is the r-fold Minkowski sum of the 3×3 one,
    and that of a row of 3 and a column of 3): r passes along the rows, then
    r down the columns, between two flat buffers. ``mask`` itself for r = 0
    or an empty mask. (Per-row loops indexed x − 1, x + 1 were not
    vectorised: 3.5–6× slower on the mouse's 244×137 box.)"""
    if radius == 0 or mask.size == 0:
        return mask
    h, w = mask.shape
    a, b = np.empty(h * w, np.bool_), np.empty(h * w, np.bool_)
    _rows3(mask.ravel(), a, w, dilate)
    for _ in range(radius - 1):
        _rows3(a, b, w, dilate)
        a, b = b, a
    for _ in range(radius):
        _cols3(a, b, w, dilate)
        a, b = b, a
    return a.reshape(h, w)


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
    closed, flat = _square(_square(opened, 1, True), 1, False).ravel(), opened.ravel()
    out = np.empty(flat.size, np.bool_)
    for i in range(flat.size):  # closed | opened, as a flat loop (see _keep_kernel)
        out[i] = closed[i] | flat[i]
    return out.reshape(mask.shape)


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


@numba.njit(cache=True, nogil=True, inline="always")
def _skip(flat, words, i, e, v, word):  # pragma: no cover - numba
    """The first index from ``i`` (before ``e``) whose byte in ``flat`` is ``v``, else ``e``;
    the aligned words of ``words`` (the uint64 view of ``flat``) equal to ``word`` (eight
    bytes other than ``v``) are passed whole."""
    last = e >> 3  # words 8k..8k + 7 wholly before e
    while i < e and flat[i] != v:
        if i & 7 == 0:
            k = i >> 3
            while k < last and words[k] == word:
                k += 1
            if k > i >> 3:
                i = k << 3
                continue
        i += 1
    return i


@numba.njit(cache=True, nogil=True)
def _runs(mask, value):  # pragma: no cover - numba
    """Horizontal runs of pixels equal to ``value``: (R, 3) int32 rows (y, x0, x1), x1 exclusive,
    of a C-contiguous (h, w) bool mask. The flat mask is read 8 pixels at a time
    (a uint64 view) wherever an aligned word lies in one row and is all outside or all
    inside a run, pixel by pixel elsewhere."""
    h, w = mask.shape
    runs = np.empty((h * ((w + 1) // 2) + 1, 3), np.int32)
    flat = mask.ravel().view(np.uint8)
    words = flat[:flat.size - flat.size % 8].view(np.uint64)
    v = np.uint8(1 if value else 0)
    ones = np.uint64(0x0101010101010101)
    gap, full = (np.uint64(0), ones) if value else (ones, np.uint64(0))
    n = 0
    for y in range(h):
        s, e = y * w, (y + 1) * w
        i = s
        while i < e:
            i = _skip(flat, words, i, e, v, gap)
            if i == e:
                break
            x0 = i
            i = _skip(flat, words, i, e, 1 - v, full)
            runs[n, 0], runs[n, 1], runs[n, 2] = y, x0 - s, i - s
            n += 1
    return runs[:n]


@numba.njit(cache=True, nogil=True)
def _union_runs(runs, eight):  # pragma: no cover - numba
    """Union-find forest (R,) over ``runs`` (:func:`_runs`): runs of adjacent
    rows that touch (8- or 4-connected) share a root, the lowest run index."""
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
    return parent


@numba.njit(cache=True, nogil=True)
def _label_runs(mask, value, eight):  # pragma: no cover - numba
    """Connected components of the pixels equal to ``value`` (8- or 4-connected)
    by union-find over runs; labels 1..n in raster order of each component's
    first pixel (as scipy.ndimage.label). Returns labels (h, w) int32, pixel
    counts (n+1,) and boxes (n+1, 4) = (y0, x0, y1, x1) inclusive."""
    h, w = mask.shape
    runs = _runs(mask, value)
    n = len(runs)
    parent = _union_runs(runs, eight)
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
def _grow_kernel(d, labels, seed, low9):  # pragma: no cover - numba
    """Flood fill (8-connected) from the pixels labelled ``seed`` through pixels
    whose 3×3 sum of ``d`` is ≥ ``low9`` and that no other component owns. The
    3×3 sums: 3-px row sums (uint16) into a zero-padded table, then three rows
    added in the pass that writes the allowed and own masks, on row views (a
    2-d indexed pass over an int32 table of sums took ~1.2× as long)."""
    h, w = d.shape
    rows = np.zeros((h + 2, w), np.uint16)
    for y in range(h):
        src, row = d[y], rows[y + 1]
        for x in range(w):
            row[x] = src[x]
        for x in range(1, w):
            row[x] += src[x - 1]
        for x in range(w - 1):
            row[x] += src[x + 1]
    own, allowed = np.empty((h, w), np.bool_), np.empty((h, w), np.bool_)
    for y in range(h):
        up, mid, down, lab, mine, ok = rows[y], rows[y + 1], rows[y + 2], labels[y], own[y], allowed[y]
        for x in range(w):
            here = lab[x] == seed
            mine[x] = here
            ok[x] = ((np.int32(up[x]) + mid[x] + down[x] >= low9) & (lab[x] == 0)) | here
    return _flood(allowed, own)


def grow(d: np.ndarray, labels: np.ndarray, seed: int, low: float) -> np.ndarray:
    """Hysteresis: the component ``seed`` of ``labels`` grown into the faint
    pixels connected to it (8-connected) whose 3×3 mean difference is ≥ ``low``,
    never into another labelled component. The mean, not the pixel, is
    thresholded so that sensor noise (σ) does not leak: a 3×3 mean of |noise|
    has a third of its spread, while a 2-px-wide faint tail keeps ~⅔ of its
    contrast.

    Parameters
    ----------
    d : (h, w) uint8 ndarray, difference to the plate.
    labels : (h, w) int32 ndarray, components of the confident mask.
    seed : label of the object.
    low : weak threshold on the 3×3 mean of ``d`` (grey levels).

    Returns
    -------
    (h, w) bool ndarray, the object's mask (holes stay open).
    """
    return _grow_kernel(np.ascontiguousarray(d), np.ascontiguousarray(labels, dtype=np.int32), int(seed),
                        int(np.ceil(9 * low)))


def grow_reference(d: np.ndarray, labels: np.ndarray, seed: int, low: float) -> np.ndarray:
    """scipy twin of :func:`grow` (the test oracle)."""
    weak = ndimage.uniform_filter(d.astype(np.float64), 3, mode="constant") * 9 >= np.ceil(9 * low) - 1e-6
    allowed = (weak & ((labels == 0) | (labels == seed))) | (labels == seed)
    lab, _ = ndimage.label(allowed, np.ones((3, 3)))
    return np.isin(lab, np.unique(lab[labels == seed]))


def join_pieces(d: np.ndarray, threshold: float, labels: np.ndarray, seed: int, fraction: float,
                box: tuple[slice, slice], counts: np.ndarray | None = None) -> tuple[np.ndarray, tuple[slice, slice]]:
    """The object's own pieces that the 3×3 opening of :func:`clean` cut off
    (2–3 px legs): every labelled component smaller than ``fraction`` × the
    component ``seed`` that the raw mask (``d`` ≥ ``threshold``, before the
    opening) connects to it (8-connected) is relabelled ``seed``, so that
    :func:`grow` may enter it and the merge judgement counts it. The path may
    not pass within 1 px of a larger component (another creature: its own
    cut-off legs stay its own). One numba pass, none when no component is
    smaller (most of the mouse's frames: ``labels`` itself is returned).

    d : (h, w) uint8; labels : (h, w) int32 (:func:`segment`); box : the
    seed's (rows, columns) box as :func:`segment` gives it; counts : (n+1,)
    int64 pixel counts of every label (:func:`foreground`), or None (counted
    here) → (labels with the joined pieces set to ``seed`` (a new array), or
    ``labels`` when nothing was joined; the box of the joined object: ``box``
    itself when nothing was joined).
    """
    labels = np.ascontiguousarray(labels, dtype=np.int32)
    if counts is None:
        counts = np.bincount(labels.ravel(), minlength=1)
    if len(counts) <= 2:  # the seed is the only component
        return labels, box
    large = counts >= fraction * counts[seed]
    large[0] = large[seed] = False
    if np.all(large[1:] | (np.arange(1, len(counts)) == seed) | (counts[1:] == 0)):
        return labels, box   # no smaller piece to join
    out, (y0, x0, y1, x1) = _join_kernel(np.ascontiguousarray(d), float(threshold), labels, int(seed), large)
    if y1 < 0:
        return labels, box
    return out, np.s_[min(y0, box[0].start):max(y1 + 1, box[0].stop), min(x0, box[1].start):max(x1 + 1, box[1].stop)]


@numba.njit(cache=True, nogil=True)
def _join_kernel(d, threshold, labels, seed, large):  # pragma: no cover - numba
    """:func:`join_pieces` given ``large`` (n+1,) bool: the labels whose path is
    blocked (not 0, not ``seed``). Passable and own are one flat pass, the ring
    round the large components is dilated only when there are any, and only
    the pixels of the flood's runs are relabelled."""
    h, w = labels.shape
    flat, df = labels.ravel(), d.ravel()
    n = flat.size
    passable, own = np.empty(n, np.bool_), np.empty(n, np.bool_)
    for i in range(n):
        lab = flat[i]
        own[i] = lab == seed
        passable[i] = (df[i] >= threshold) | (lab > 0)
    if large.any():
        big = np.empty(n, np.bool_)
        for i in range(n):
            big[i] = large[flat[i]]
        other = _square(big.reshape(h, w), 1, True).ravel()
        for i in range(n):
            passable[i] = passable[i] & ~other[i] | own[i]
    runs, parent, hit = _seeded_runs(passable.reshape(h, w), own.reshape(h, w))
    out = labels.copy()
    y0, x0, y1, x1 = h, w, -1, -1  # the joined pixels' box, y1 = -1 when none
    for r in range(len(runs)):
        if not hit[_find_root(parent, r)]:
            continue
        y = runs[r, 0]
        src, dst = labels[y], out[y]
        for x in range(runs[r, 1], runs[r, 2]):
            lab = src[x]
            if lab > 0 and lab != seed and not large[lab]:
                dst[x] = seed
                y0, x0, y1, x1 = min(y0, y), min(x0, x), max(y1, y), max(x1, x)
    return out, (y0, x0, y1, x1)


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
    flat = d.ravel()
    over = np.empty(flat.size, np.bool_)
    for i in range(flat.size):
        over[i] = flat[i] >= threshold
    return _label_runs(_clean_kernel(over.reshape(d.shape)), True, True)


def segment(d: np.ndarray, threshold: float, min_area: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """``components(clean(d >= threshold), min_area)`` in one numba call: the
    per-frame foreground of :mod:`videosprites.extraction.track`. d : (h, w) uint8."""
    return foreground(d, threshold, min_area)[:4]


def foreground(d: np.ndarray, threshold: float, min_area: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list,
                                                                          np.ndarray]:
    """:func:`segment`'s (labels, ids, sizes, slices) and the (n+1,) int64 pixel
    counts of every label, the small ones too (:func:`join_pieces`'s ``counts``)."""
    labels, counts, boxes = _segment(np.ascontiguousarray(d), float(threshold))
    return (*_kept(labels, counts, boxes, min_area), counts)


def _kept(labels, sizes, boxes, min_area):
    ids = np.flatnonzero(sizes[1:] >= min_area) + 1
    return labels, ids, sizes[ids], [np.s_[b[0]:b[2] + 1, b[1]:b[3] + 1] for b in boxes[ids]]


def rim(mask: np.ndarray, radius: int, exempt: np.ndarray, box: tuple[slice, slice]) -> np.ndarray:
    """``~square_filter(mask[box], radius, dilate=False) & ~square_filter(exempt[box], 1, dilate=True)``
    in one numba call, cropping the box there: the pixels of the box within ``radius``
    px of its outside of ``mask`` (outside the box counts as outside) and not within 1 px
    of ``exempt``. mask, exempt : (h, w) bool; box : (rows, columns) slices with
    starts and stops → (rows, columns) bool."""
    return _rim_kernel(np.ascontiguousarray(mask, dtype=bool), np.ascontiguousarray(exempt, dtype=bool),
                       int(radius), box[0].start, box[0].stop, box[1].start, box[1].stop)


@numba.njit(cache=True, nogil=True)
def _rim_kernel(mask, exempt, radius, y0, y1, x0, x1):  # pragma: no cover - numba
    inner = _square(_crop(mask, y0, y1, x0, x1), radius, False).ravel()
    near = _square(_crop(exempt, y0, y1, x0, x1), 1, True).ravel()
    out = np.empty(inner.size, np.bool_)
    for i in range(out.size):
        out[i] = ~(inner[i] | near[i])
    return out.reshape(y1 - y0, x1 - x0)


def keep_edges_and_thin_parts(grown: np.ndarray, strong: np.ndarray, core: np.ndarray, edge: int,
                              broad: int, ridge: np.ndarray | None = None) -> np.ndarray:
    """:func:`keep_and_shadow`'s mask alone."""
    return keep_and_shadow(grown, strong, core, edge, broad, ridge)[0]


def keep_and_shadow(grown: np.ndarray, strong: np.ndarray, core: np.ndarray, edge: int,
                    broad: int, ridge: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Limit a hysteresis-grown mask to what the object can be: its strong
    pixels, a soft edge of ``edge`` px around them, thin parts (a tail, a leg)
    and low-contrast patches the object encloses — but not a *broad* faint
    band open to the outside, which is a shadow or a reflection (the mouse's
    soft shadow is a 10–15 px band at ~⅓ of its contrast along the body).

    A faint pixel (``grown`` but more than ``edge`` px from ``strong``, and
    not in a thin part of ``core``) is broad when it survives an opening with
    a (2·broad+1)² square, i.e. lies in a faint region at least that wide. Broad regions that touch a pixel
    outside ``grown`` are dropped, with whatever is then cut off from the
    confident ``core`` (a tail over the threshold whose base lies in the
    shadow stays; the tail's own fainter shadow goes). The ``ridge`` pixels
    (:func:`videosprites.extraction.thin.ridge`: a tail standing above the
    shadow it crosses, where tail and shadow together are broad) are thin
    parts too.

    Parameters
    ----------
    grown : (h, w) bool ndarray, :func:`grow`'s mask.
    strong : (h, w) bool ndarray, the object's high-contrast pixels (⊂ core).
    core : (h, w) bool ndarray, its pixels over the mask threshold (⊂ grown).
    edge, broad : radii in px.
    ridge : (h, w) bool ndarray or None (none), more thin parts.

    Returns
    -------
    mask : (h, w) bool ndarray ⊂ grown, ⊇ strong.
    shadow : (h, w) bool ndarray, the dropped broad bands (⊂ grown, disjoint from mask).
    """
    extra = np.zeros(grown.shape, bool) if ridge is None else ridge
    grown, strong, core, extra = (np.ascontiguousarray(m, dtype=bool) for m in (grown, strong, core, extra))
    return _keep_kernel(grown, strong, core, extra, int(edge), int(broad))


@numba.njit(cache=True, nogil=True)
def _seeded_runs(mask, seeds):  # pragma: no cover - numba
    """The runs of ``mask`` (:func:`_runs`), their union-find forest
    (:func:`_union_runs`, 8-connected) and (R,) bool marking the roots whose
    component holds a pixel of ``seeds``: :func:`_flood`'s pixels are the runs
    of marked roots."""
    runs = _runs(mask, True)
    parent = _union_runs(runs, True)
    hit = np.zeros(len(runs), np.bool_)
    for r in range(len(runs)):
        y, x0, x1 = runs[r, 0], runs[r, 1], runs[r, 2]
        row = seeds[y]
        for x in range(x0, x1):
            if row[x]:
                hit[_find_root(parent, r)] = True
                break
    return runs, parent, hit


@numba.njit(cache=True, nogil=True)
def _flood(mask, seeds):  # pragma: no cover - numba
    """(h, w) bool: the pixels of ``mask`` 8-connected within it to a pixel of
    ``seeds & mask``, on the mask's runs (:func:`_seeded_runs`): a run holding a
    seed marks its root, the runs of marked roots are written out. (A
    pixel-by-pixel flood fill took 5–10× longer on the mouse's 40 k-px box;
    a labels image scattered and gathered pixel by pixel 2×.)"""
    h, w = mask.shape
    runs, parent, hit = _seeded_runs(mask, seeds)
    out = np.zeros((h, w), np.bool_)
    for r in range(len(runs)):
        if hit[_find_root(parent, r)]:
            out[runs[r, 0], runs[r, 1]:runs[r, 2]] = True
    return out


@numba.njit(cache=True, nogil=True)
def _box_of(mask):  # pragma: no cover - numba
    """Inclusive box (y0, x0, y1, x1) of an (h, w) bool mask, y1 = −1 when
    empty: each row ORed into a column mask (vectorised), then two scans
    (a branch per pixel took 10×)."""
    h, w = mask.shape
    cols = np.zeros(w, np.bool_)
    y0, y1 = h, -1
    for y in range(h):
        row, hit = mask[y], False
        for x in range(w):
            cols[x] |= row[x]
            hit |= row[x]
        if hit:
            y0, y1 = min(y0, y), y
    x0, x1 = w, -1
    for x in range(w):
        if cols[x]:
            x0, x1 = min(x0, x), x
    return y0, x0, y1, x1


@numba.njit(cache=True, nogil=True)
def _crop(mask, y0, y1, x0, x1):  # pragma: no cover - numba
    """C-contiguous copy of mask[y0:y1, x0:x1], row by row (``.copy()`` of the
    strided view, like assigning one, goes element by element through numba's
    n-d iterator)."""
    out = np.empty((y1 - y0, x1 - x0), mask.dtype)
    for y in range(y1 - y0):
        src, dst = mask[y0 + y, x0:x1], out[y]
        for x in range(x1 - x0):
            dst[x] = src[x]
    return out


@numba.njit(cache=True, nogil=True)
def _paste(dst, y0, x0, src):  # pragma: no cover - numba
    """dst[y0:y0 + h, x0:x0 + w] = the (h, w) ``src``, row by row."""
    h, w = src.shape
    for y in range(h):
        row, out = src[y], dst[y0 + y, x0:x0 + w]
        for x in range(w):
            out[x] = row[x]


@numba.njit(cache=True, nogil=True)
def _keep_kernel(grown, strong, core, ridge, edge, broad):  # pragma: no cover - numba
    """:func:`keep_edges_and_thin_parts` on the box of ``grown`` plus 2 px (all
    three masks are empty outside it, so the square filters, whose outside
    counts as 0, and the flood fills give the whole array's answer): the
    faint bands with a broad part open to the outside are flood-filled from
    those broad pixels next to a pixel outside ``grown`` (a broad component
    touching the outside lies inside one band), and what stays is flood-filled
    from the core. The pixelwise steps are loops over the flat box (numba's
    2-d bool array expressions are not vectorised: this kernel took 3.7× as
    long written with them)."""
    h, w = grown.shape
    out, shadow = np.zeros((h, w), np.bool_), np.zeros((h, w), np.bool_)
    y0, x0, y1, x1 = _box_of(grown)
    if y1 < 0:
        return out, shadow
    y0, y1, x0, x1 = max(y0 - 2, 0), min(y1 + 3, h), max(x0 - 2, 0), min(x1 + 3, w)
    g, c = _crop(grown, y0, y1, x0, x1), _crop(core, y0, y1, x0, x1)
    shape, n = g.shape, g.size
    gf, cf, rf = g.ravel(), c.ravel(), _crop(ridge, y0, y1, x0, x1).ravel()
    opened = _square(_square(c, broad, False), broad, True).ravel()
    near = _square(_crop(strong, y0, y1, x0, x1), edge, True).ravel()
    thin_core, faint, outside = np.empty(n, np.bool_), np.empty(n, np.bool_), np.empty(n, np.bool_)
    for i in range(n):
        thin_core[i] = (cf[i] & ~opened[i]) | (rf[i] & gf[i])
        faint[i] = gf[i] & ~near[i] & ~thin_core[i]
        outside[i] = ~gf[i]
    wide = _square(_square(faint.reshape(shape), broad, False), broad, True).ravel()
    border = _square(outside.reshape(shape), 1, True).ravel()
    seeds, any_wide = np.empty(n, np.bool_), False
    for i in range(n):
        broad_here = wide[i] & faint[i]
        any_wide |= broad_here
        seeds[i] = broad_here & border[i]
    if not any_wide:
        _paste(out, y0, x0, g)
        return out, shadow
    drop = _flood(faint.reshape(shape), seeds.reshape(shape))
    kept, dropped = np.empty(n, np.bool_), drop.ravel()
    for i in range(n):
        kept[i] = gf[i] & ~dropped[i]
    _paste(out, y0, x0, _flood(kept.reshape(shape), c))
    _paste(shadow, y0, x0, drop)
    return out, shadow


def keep_edges_and_thin_parts_reference(grown: np.ndarray, strong: np.ndarray, core: np.ndarray, edge: int,
                                        broad: int, ridge: np.ndarray | None = None) -> np.ndarray:
    """numpy/scipy twin of :func:`keep_edges_and_thin_parts` (the test oracle):
    labellings and ``np.isin`` instead of flood fills."""
    def opened(mask):
        return square_filter(square_filter(mask, broad, dilate=False), broad, dilate=True) & mask

    thin = (core & ~opened(core)) | (grown & (False if ridge is None else ridge))  # thin core parts stay
    faint = grown & ~square_filter(strong, edge, dilate=True) & ~thin
    wide = opened(faint)
    if not wide.any():
        return grown
    labels, _, _, _ = components(wide, 1)
    open_ids = np.unique(labels[square_filter(~grown, 1, dilate=True) & wide])
    bands, _, _, _ = components(faint, 1)  # a band's narrower ends go with it
    drop = np.unique(bands[np.isin(labels, open_ids[open_ids > 0])])
    keep = grown & ~np.isin(bands, drop[drop > 0])
    parts, kept, _, _ = components(keep, 1)
    return np.isin(parts, np.unique(parts[core & keep]))
