"""Following one object through a video for :mod:`videosprites.extract`:
search box around the last position, component choice, soft matte per frame.

Screen coordinates (x, y), y down, in source pixels.
"""
from __future__ import annotations

import numpy as np

from . import _matte, _morph

MIN_AREA = 10   # px; smaller components are noise
ROI_MARGIN = 8  # px searched around the last crop, plus 3 × the last displacement


def keep_mask(ignore, height: int, width: int) -> np.ndarray | None:
    """(H, W) bool, False inside the ``ignore`` box (x0, y0, x1, y1); None without one."""
    if ignore is None:
        return None
    keep = np.ones((height, width), bool)
    keep[ignore[1]:ignore[3], ignore[0]:ignore[2]] = False
    return keep


class Tracker:
    """Find the object frame after frame.

    The first frame (and any frame after the object was lost) is searched whole;
    later frames only in a box around the last crop, widened by the last
    displacement. The object is the largest component, or with ``pick`` the one
    nearest the pick point and then nearest its last centroid.

    Parameters
    ----------
    plate : (H, W) or (H, W, 3) uint8 ndarray.
    threshold : mask threshold on the difference; alpha at the edge is gated
        from threshold/2 (0) to threshold (1), see :func:`_matte.soft_alpha`.
    feather : dilation of the mask, px, within which alpha may be soft.
    ignore : (x0, y0, x1, y1) region whose difference is set to zero, or None.
    pick : (x, y) start point, or None for the largest component.
    lut : (256,) uint8 table applied to each searched region first (raw luma
        planes, see :func:`videosprites.video.luma_lut`), or None.
    out : callable (h, w) → (h, w, 4) uint8 array that receives each crop
        (see :func:`_matte.matte`), or None.
    """

    def __init__(self, plate: np.ndarray, *, threshold: float, feather: int, ignore=None, pick=None,
                 lut: np.ndarray | None = None, out=None):
        self.lut, self.out = lut, out
        self.plate = plate.astype(np.int16)
        self.height, self.width = plate.shape[:2]
        self.full = (0, 0, self.width, self.height)
        self.threshold, self.feather = threshold, feather
        self.lo, self.hi = 0.5 * threshold, threshold
        self.keep = keep_mask(ignore, self.height, self.width)
        self.near = pick
        self.pick = pick is not None
        self.last: _matte.Cutout | None = None
        self.shift = (0.0, 0.0)

    def _box(self, grow: float) -> tuple[int, int, int, int]:
        """Search box (x0, y0, x1, y1): the last crop moved by the last
        displacement, widened by ``grow`` × the margin; the frame when lost."""
        if self.last is None:
            return self.full
        h, w = self.last.rgba.shape[:2]
        m = grow * (ROI_MARGIN + 3.0 * np.hypot(*self.shift))
        x0, y0 = self.last.origin[0] + self.shift[0] - m, self.last.origin[1] + self.shift[1] - m
        return (max(0, int(x0)), max(0, int(y0)), min(self.width, int(x0 + w + 2 * m) + 1),
                min(self.height, int(y0 + h + 2 * m) + 1))

    def _find(self, image: np.ndarray, box) -> _matte.Cutout | None:
        x0, y0, x1, y1 = box
        region, plate = image[y0:y1, x0:x1], self.plate[y0:y1, x0:x1]
        d = _matte.difference(region, plate, None if self.keep is None else self.keep[y0:y1, x0:x1], self.lut)
        labels, ids, sizes, boxes = _morph.segment(d, self.threshold, MIN_AREA)
        if len(ids) == 0:
            return None
        near = None if not self.pick else (self.near[0] - x0, self.near[1] - y0)
        j = _matte.choose(labels, ids, sizes, near)
        pad = self.feather + 1
        sl = tuple(slice(max(0, s.start - pad), min(n, s.stop + pad)) for s, n in zip(boxes[j], d.shape))
        core = _morph.fill_holes(labels[sl] == ids[j])
        return _matte.matte(region[sl], plate[sl], d[sl], core, self.lo, self.hi, self.feather,
                            (x0 + sl[1].start, y0 + sl[0].start), lut=self.lut, out=self.out)

    def touches(self, cut: _matte.Cutout, box, *, inner: bool) -> bool:
        """True when the crop reaches an edge of ``box`` = (x0, y0, x1, y1); with
        ``inner`` only edges of the box that are not the frame's count."""
        h, w = cut.rgba.shape[:2]
        hit = (cut.origin[0] <= box[0], cut.origin[1] <= box[1], cut.origin[0] + w >= box[2],
               cut.origin[1] + h >= box[3])
        return any(edge and not (inner and b == f) for edge, b, f in zip(hit, box, self.full))

    def step(self, image: np.ndarray) -> tuple[_matte.Cutout | None, bool]:
        """Matte one (H, W[, 3]) uint8 frame → (cutout or None, touches the frame border).

        The box around the last position is tried, then one four times wider,
        then the whole frame, until the object lies inside the box.
        """
        for grow in (1.0, 4.0, None):
            box = self.full if grow is None else self._box(grow)
            cut = self._find(image, box)
            if box == self.full or (cut is not None and not self.touches(cut, box, inner=True)):
                break
        if cut is None:
            self.last, self.shift = None, (0.0, 0.0)
            return None, False
        if self.last is not None:
            self.shift = (cut.centroid[0] - self.last.centroid[0], cut.centroid[1] - self.last.centroid[1])
        self.last, self.near = cut, cut.centroid
        return cut, self.touches(cut, self.full, inner=False)
