"""Rendering: sprite samples composited on a background (the plate, a colour, an
image, or nothing) with premultiplied-alpha "over", to MP4, WebM (VP9 with
alpha), GIF or a PNG-RGBA folder, with an optional overlay of the scripted path
and the achieved trajectory (Schödl & Essa 2000, §3: the sprite is drawn with its
centroid at p_k, p_k = p_{k-1} + v(i_k)).

Positions are screen coordinates (x, y) with y down, in source pixels; pixel
(i, j) has its centre at x = i, y = j. A sample is placed so that its centroid
(``SpriteLibrary.centroid_in_crop``) lands on the given position: the crop's
top-left corner goes to ``position - centroid_in_crop``; an integer corner (within
1e-6 px, as for ``--original``, where it is the crop's recorded origin) copies the
crop exactly, a fractional one shifts the premultiplied crop bilinearly.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from scipy import ndimage

from .._progress import bar
from .blend import BLEND_MIN_OVERLAP, add_at, blend_plan
from ..motion.turns import body_headings
from .ease import ease_plan
from .placing import feather_edges, placed
from ..errors import ParameterError
from ..library import SpriteLibrary
from ..video import WRITERS, VideoWriter, read_image

#: Overlay colours (straight RGB in [0, 1]) and line width (px).
PATH_COLOUR = np.array([0.15, 0.45, 1.0], np.float32)
TRAIL_COLOUR = np.array([0.95, 0.15, 0.1], np.float32)
LINE_WIDTH = 1.5
#: H.264 quality of MP4 output: near-lossless, so that a replay (``--original``)
#: still matches its 4:2:0 source at ≥ 30 dB in the object region.
MP4_CRF = 10
_SNAP = 1e-6

# ---------------------------------------------------------------- compositing

def premultiply(crop: np.ndarray) -> np.ndarray:
    """(h, w, 4) uint8 straight RGBA → (h, w, 4) float32 premultiplied, in [0, 1]."""
    p = crop.astype(np.float32) * np.float32(1 / 255)
    p[..., :3] *= p[..., 3:]
    return p


def to_rgba8(premult: np.ndarray) -> np.ndarray:
    """(..., 4) float premultiplied → (..., 4) uint8 straight RGBA (colour 0 where
    alpha is 0), rounded to nearest."""
    a = premult[..., 3:]
    rgb = np.divide(premult[..., :3], a, out=np.zeros_like(premult[..., :3]), where=a > 0)
    out = np.concatenate([rgb, a], axis=-1)
    return np.rint(np.clip(out, 0, 1) * 255).astype(np.uint8)


def _split(v: float) -> tuple[int, float]:
    """Integer corner and fraction in [0, 1); fractions within 1e-6 of 0 or 1 snap."""
    r = round(v)
    if abs(v - r) < _SNAP:
        return int(r), 0.0
    f = math.floor(v)
    return int(f), float(v - f)


def shift(premult: np.ndarray, fx: float, fy: float) -> np.ndarray:
    """Bilinear sub-pixel shift of a premultiplied image by (fx, fy) ∈ [0, 1)².

    Parameters
    ----------
    premult : (h, w, C) float32 premultiplied image.
    fx, fy : shift right and down (px).

    Returns
    -------
    (h + 1, w + 1, C) float32, or ``premult`` itself when fx = fy = 0;
    ``out[y, x]`` samples the input at (x − fx, y − fy).
    """
    if fx == 0 and fy == 0:
        return premult
    h, w = premult.shape[:2]
    out = np.zeros((h + 1, w + 1, premult.shape[2]), np.float32)
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            if wy * wx:
                out[dy:dy + h, dx:dx + w] += np.float32(wy * wx) * premult
    return out


def over_at(canvas: np.ndarray, src: np.ndarray, ix: int, iy: int) -> tuple[int, int, int, int] | None:
    """In place ``canvas = src over canvas`` with ``src``'s top-left at integer
    (ix, iy), clipped to the canvas; both (·, ·, 4) float32 premultiplied.
    Returns the touched box (x0, y0, x1, y1) or None when nothing overlaps."""
    hh, ww = canvas.shape[:2]
    h, w = src.shape[:2]
    x0, y0, x1, y1 = max(ix, 0), max(iy, 0), min(ix + w, ww), min(iy + h, hh)
    if x0 >= x1 or y0 >= y1:
        return None
    s = src[y0 - iy:y1 - iy, x0 - ix:x1 - ix]
    dst = canvas[y0:y1, x0:x1]
    dst *= 1 - s[..., 3:]
    dst += s
    return x0, y0, x1, y1


def composite(canvas: np.ndarray, crop: np.ndarray, x: float, y: float) -> tuple[int, int, int, int] | None:
    """Premultiplied "over" of one straight-alpha crop onto a canvas, in place.

    Parameters
    ----------
    canvas : (H, W, 4) float32 premultiplied RGBA in [0, 1].
    crop : (h, w, 4) uint8 straight RGBA.
    x, y : where the crop's top-left pixel goes (screen px, y down; fractional
        positions shift the crop bilinearly, see :func:`shift`).

    Returns
    -------
    The touched box (x0, y0, x1, y1), or None when the crop is off the canvas.

    Examples
    --------
    >>> canvas = np.zeros((2, 2, 4), np.float32); canvas[..., 2:] = 1  # opaque blue
    >>> red = np.array([[[255, 0, 0, 128]]], np.uint8)
    >>> composite(canvas, red, 1, 0); canvas[0, 1].round(2).tolist()
    (1, 0, 2, 1)
    [0.5, 0.0, 0.5, 1.0]
    """
    ix, fx = _split(x)
    iy, fy = _split(y)
    return over_at(canvas, shift(premultiply(crop), fx, fy), ix, iy)


def turned(crop: np.ndarray, anchor: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """A straight-RGBA crop turned by ``angle`` (radians, positive from x toward
    y, y down) about ``anchor`` = (x, y) in the crop (the sprite's centroid).

    Bilinear, on premultiplied colour (:func:`scipy.ndimage.affine_transform`,
    ``order=1``, transparent black outside the crop), so soft edges do not darken; the output is large enough for
    the whole turned crop. Returns the (h', w', 4) uint8 turned crop and the
    anchor's (x, y) in it. ``angle`` = 0 returns the inputs unchanged.
    """
    anchor = np.asarray(anchor, np.float64)
    if angle == 0.0:
        return crop, anchor
    h, w = crop.shape[:2]
    corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], np.float64) - anchor
    side = 2 * int(np.ceil(np.hypot(corners[:, 0], corners[:, 1]).max())) + 3
    mid = (side - 1) / 2.0
    c, s = np.cos(angle), np.sin(angle)
    # output (row, col) → input (row, col): input = anchor + R(−angle)·(output − mid), in (y, x)
    matrix = np.array([[c, -s], [s, c]])
    offset = anchor[::-1] - matrix @ np.array([mid, mid])
    src = premultiply(crop)
    out = np.empty((side, side, 4), np.float32)
    for ch in range(4):
        ndimage.affine_transform(src[..., ch], matrix, offset, output=out[..., ch], order=1,
                                 mode="grid-constant", cval=0.0)  # bilinear with transparent black outside
    return to_rgba8(out), np.array([mid, mid])


def paste_box(crop_shape: tuple[int, int], x: float, y: float,
              size: tuple[int, int]) -> tuple[int, int, int, int] | None:
    """Box (x0, y0, x1, y1) of the canvas of ``size`` (W, H) that :func:`composite`
    touches for a crop of ``crop_shape`` (h, w) at (x, y); None when off-canvas."""
    ix, fx = _split(x)
    iy, fy = _split(y)
    x0, y0 = max(ix, 0), max(iy, 0)
    x1 = min(ix + crop_shape[1] + (fx > 0), size[0])
    y1 = min(iy + crop_shape[0] + (fy > 0), size[1])
    return (x0, y0, x1, y1) if x0 < x1 and y0 < y1 else None


# ---------------------------------------------------------------- lines

def draw_lines(coverage: np.ndarray, points: np.ndarray, *, width: float = LINE_WIDTH):
    """Add an anti-aliased polyline to a coverage layer, in place (maximum).

    Coverage of a pixel is ``clip(width/2 + 0.5 − d, 0, 1)`` with d the distance
    from its centre to the nearest segment (a box-filtered line of ``width`` px).

    Parameters
    ----------
    coverage : (H, W) float32 layer in [0, 1].
    points : (M, 2) float (x, y) vertices, screen px, y down.

    Returns
    -------
    Box (x0, y0, x1, y1) of the pixels touched, or None.
    """
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    boxes = [b for p, q in zip(pts[:-1], pts[1:]) if (b := _segment(coverage, p, q, width))]
    if not boxes:
        return None
    b = np.array(boxes)
    return int(b[:, 0].min()), int(b[:, 1].min()), int(b[:, 2].max()), int(b[:, 3].max())


def _segment(coverage: np.ndarray, p: np.ndarray, q: np.ndarray, width: float):
    """One segment p→q of :func:`draw_lines`; returns its clipped box or None."""
    r = width / 2 + 1
    hh, ww = coverage.shape
    x0, y0 = max(int(np.floor(min(p[0], q[0]) - r)), 0), max(int(np.floor(min(p[1], q[1]) - r)), 0)
    x1, y1 = min(int(np.ceil(max(p[0], q[0]) + r)) + 1, ww), min(int(np.ceil(max(p[1], q[1]) + r)) + 1, hh)
    if x0 >= x1 or y0 >= y1:
        return None
    ys, xs = np.mgrid[y0:y1, x0:x1]
    d = q - p
    t = np.clip(((xs - p[0]) * d[0] + (ys - p[1]) * d[1]) / max(d @ d, 1e-12), 0, 1)
    dist = np.hypot(xs - p[0] - t * d[0], ys - p[1] - t * d[1])
    cov = np.clip(width / 2 + 0.5 - dist, 0, 1).astype(np.float32)
    np.maximum(coverage[y0:y1, x0:x1], cov, out=coverage[y0:y1, x0:x1])
    return x0, y0, x1, y1


def _paint(coverage: np.ndarray, colour: np.ndarray) -> np.ndarray:
    """(H, W) coverage → (H, W, 4) float32 premultiplied layer of an opaque colour."""
    return np.concatenate([coverage[..., None] * colour, coverage[..., None]], axis=-1)


# ---------------------------------------------------------------- backgrounds

def _fit(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Crop or mirror-pad an (h, w, C) image to (H, W, C) = size[::-1], keeping
    its pixel scale (sprites stay the size they were filmed at)."""
    w, h = size
    image = image[:h, :w]
    pad = ((0, h - image.shape[0]), (0, w - image.shape[1]), (0, 0))
    return np.pad(image, pad, mode="symmetric") if any(p[1] for p in pad) else image


def make_background(spec: str, lib: SpriteLibrary, size: tuple[int, int]) -> np.ndarray:
    """(H, W, 4) float32 premultiplied canvas for ``spec``.

    ``spec`` is ``"plate"`` (the library's background plate), ``"none"``
    (transparent), ``"#rrggbb"`` (a colour) or the path of an image file; plate
    and image are cropped or mirror-padded to ``size`` (W, H), never scaled.
    """
    w, h = size
    if spec == "none":
        return np.zeros((h, w, 4), np.float32)
    if spec.startswith("#"):
        rgb = _hex_colour(spec)
        return np.broadcast_to(np.append(rgb, 1).astype(np.float32), (h, w, 4)).copy()
    if spec == "plate":
        rgb = lib.background
    elif Path(spec).is_file():
        rgb = read_image(spec)
    else:
        raise ParameterError(f"--background must be plate, none, #rrggbb or an image file; {spec!r} is none of these")
    rgb = _fit(rgb, size).astype(np.float32) * np.float32(1 / 255)
    return np.concatenate([rgb, np.ones((h, w, 1), np.float32)], axis=-1)


def _hex_colour(spec: str) -> np.ndarray:
    """'#rrggbb' → (3,) float32 in [0, 1]."""
    try:
        if len(spec) != 7:
            raise ValueError
        return np.array([int(spec[i:i + 2], 16) for i in (1, 3, 5)], np.float32) / 255
    except ValueError:
        raise ParameterError(f"--background colour must be #rrggbb (six hex digits), got {spec!r}") from None


# ---------------------------------------------------------------- frames

class _Stage:
    """The background with overlays drawn in, kept both premultiplied (float32)
    and as uint8 frames; only the box a new trail segment touches is redrawn."""

    def __init__(self, background: np.ndarray, path: np.ndarray | None):
        self.plain = background
        if path is not None and len(path) >= 2:
            cov = np.zeros(background.shape[:2], np.float32)
            draw_lines(cov, path)
            self.plain = _paint(cov, PATH_COLOUR) + background * (1 - cov[..., None])
        self.trail = None if path is None else np.zeros(background.shape[:2], np.float32)
        self.base = self.plain.copy()
        self.base8 = to_rgba8(self.base)
        self.size = background.shape[1], background.shape[0]

    def extend_trail(self, p: np.ndarray, q: np.ndarray) -> None:
        """Add the trajectory segment p→q (screen px) to the overlay."""
        box = draw_lines(self.trail, np.stack([p, q]))
        if box:
            x0, y0, x1, y1 = box
            cov = self.trail[y0:y1, x0:x1, None]
            self.base[y0:y1, x0:x1] = _paint(cov[..., 0], TRAIL_COLOUR) + self.plain[y0:y1, x0:x1] * (1 - cov)
            self.base8[y0:y1, x0:x1] = to_rgba8(self.base[y0:y1, x0:x1])

    def frame(self, parts) -> np.ndarray:
        """(H, W, 4) uint8 straight RGBA: the ``parts`` [(crop, x, y, weight), …]
        (straight-RGBA crops with their top-left at (x, y)) mixed as
        premultiplied colours (:mod:`videosprites.render.blend`; one part of
        weight 1: plain "over"), over the stage."""
        out = self.base8.copy()
        boxes = [b for b in (paste_box(c.shape[:2], cx, cy, self.size) for c, cx, cy, _ in parts) if b]
        if boxes:
            x0, y0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
            x1, y1 = max(b[2] for b in boxes), max(b[3] for b in boxes)
            region = self.base[y0:y1, x0:x1].copy()
            if len(parts) == 1:
                composite(region, parts[0][0], parts[0][1] - x0, parts[0][2] - y0)
            else:
                over_at(region, _mix(parts, x0, y0, region.shape), 0, 0)
            out[y0:y1, x0:x1] = to_rgba8(region)
        return out


def _mix(parts, x0: int, y0: int, shape) -> np.ndarray:
    """(h, w, 4) float32 Σ weight · premultiplied crop, each crop's top-left at
    its (x, y) minus (x0, y0), shifted bilinearly like :func:`composite`."""
    layer = np.zeros(shape, np.float32)
    for crop, x, y, weight in parts:
        ix, fx = _split(x - x0)
        iy, fy = _split(y - y0)
        add_at(layer, shift(premultiply(crop), fx, fy), ix, iy, weight)
    return layer


# ---------------------------------------------------------------- API

def check_output(path: str | os.PathLike) -> Path:
    """The output path, or ParameterError when its extension is not one we write."""
    path = Path(path)
    if path.suffix and path.suffix.lower() not in WRITERS:
        kinds = ", ".join(sorted(WRITERS))
        raise ParameterError(f"cannot write {path.suffix!r} files: give an output ending in {kinds}, "
                             "or a name without extension for a folder of PNG frames")
    return path


def _check_samples(lib: SpriteLibrary, samples, positions) -> tuple[np.ndarray, np.ndarray]:
    samples = np.asarray(samples, np.int64).reshape(-1)
    positions = np.asarray(positions, np.float64).reshape(-1, 2)
    if len(samples) == 0 or len(samples) != len(positions):
        raise ParameterError(f"need one position per sample and at least one frame, got "
                             f"{len(samples)} samples and {len(positions)} positions")
    bad = np.flatnonzero((samples < 0) | (samples >= lib.n))
    if bad.size:
        raise ParameterError(f"sample {samples[bad[0]]} (frame {bad[0]}) is out of range: the library "
                             f"has {lib.n} samples (0..{lib.n - 1}); make the sequence from this library")
    if not np.isfinite(positions).all():
        raise ParameterError("positions must be finite numbers")
    return samples, positions


def source_size(lib: SpriteLibrary) -> tuple[int, int]:
    """(W, H) of the video the library was extracted from."""
    h, w = lib.background.shape[:2]
    return int(lib.source.get("width", w)), int(lib.source.get("height", h))


def render_sequence(lib: SpriteLibrary, samples, positions, out_path: str | os.PathLike, *,
                    background: str = "plate", size: tuple[int, int] | None = None,
                    fps: float | None = None, overlay_path=None, blend: int = 0,
                    wrap: bool = False, feather: int = 0, ease: int = 0, quiet: bool = True) -> Path:
    """Render a sprite sequence to a video file or PNG folder.

    Parameters
    ----------
    lib : the sprite library.
    samples : (K,) int sample index shown at each output frame.
    positions : (K, 2) float (x, y) where each frame's sprite centroid is drawn
        (screen px, y down).
    out_path : ``.mp4``, ``.webm`` (alpha kept), ``.gif``, or a name without
        extension for a folder of RGBA PNGs.
    background : ``"plate"``, ``"none"``, ``"#rrggbb"`` or an image path
        (:func:`make_background`); only ``"none"`` gives transparent output.
    size : canvas (W, H); default the source video's size.
    fps : frame rate; default the source's.
    overlay_path : (M, 2) float path vertices to draw, and the achieved trajectory
        with it; an empty (0, 2) array draws the trajectory alone; None: no overlay.
    blend : cross-fade this many frames after each non-natural transition
        (:func:`videosprites.render.blend.blend_plan`; 0: none), except across
        a turn or between sprites that overlap less than ``blend.BLEND_MIN_OVERLAP``.
    wrap : the canvas edges wrap (a steering session, ``"edges": "wrap"``): a
        sprite over an edge is drawn on both sides (:func:`videosprites.render.placing.wrap_copies`).
    feather : fade alpha over this many px at each crop's edges
        (:func:`videosprites.render.placing.feather_edges`, e.g.
        ``placing.FEATHER_PX`` for a synthesised sequence; 0: the crops as they are).
    ease : unwind each jump that turns the body by more than
        ``turns.BLEND_MAX_TURN`` over this many frames, the sprite turned about
        its centroid (:func:`videosprites.render.ease.ease_plan`, footage
        filmed from above; 0: every sprite as filmed).

    Returns
    -------
    ``out_path`` as a Path; nothing is written when an error is raised.
    """
    out_path = check_output(out_path)
    samples, positions = _check_samples(lib, samples, positions)
    size = tuple(size) if size is not None else source_size(lib)
    path = None if overlay_path is None else np.asarray(overlay_path, np.float64).reshape(-1, 2)
    stage = _Stage(make_background(background, lib, size), path)
    heads = body_headings(lib, samples) if blend or ease else None  # once for both plans
    ghost, weight = blend_plan(lib, samples, blend, min_overlap=BLEND_MIN_OVERLAP, heads=heads)
    spin = ease_plan(lib, samples, ease, heads=heads)
    with VideoWriter(out_path, fps=fps or lib.fps, width=size[0], height=size[1], crf=MP4_CRF) as out:
        for k in bar(range(len(samples)), desc="render", unit="frame", quiet=quiet):
            if path is not None:
                stage.extend_trail(positions[max(k - 1, 0)], positions[k])
            shown = [(int(samples[k]), 1.0 - weight[k])] + ([(int(ghost[k]), weight[k])] if ghost[k] >= 0 else [])
            parts = [_part(lib, i, positions[k], w, feather, spin[k]) for i, w in shown]
            out.write(stage.frame(placed(parts, size, wrap)))
    return out_path


def _part(lib: SpriteLibrary, i: int, at: np.ndarray, weight: float, feather: int, angle: float) -> tuple:
    """The (crop, x, y, weight) part of sample ``i`` drawn with its centroid at
    ``at`` = (x, y): its crop feathered (:func:`videosprites.render.placing.feather_edges`),
    then turned by ``angle`` about the centroid (:func:`turned`)."""
    crop, anchor = turned(feather_edges(lib.crop(i), feather), lib.centroid_in_crop(i), angle)
    return crop, at[0] - anchor[0], at[1] - anchor[1], weight

