"""What the synthetic creatures share: the screen frame, seeded smooth motion
towards waypoints that cover every heading, the body frame of the supersampled
renderers, and the alpha centroid.

Screen coordinates are (x, y) with y down, in pixels; pixel (i, j) has its
centre at x = i, y = j. Headings are radians, 0 = +x, increasing towards +y
(clockwise on screen), wrapped to (-π, π].
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError

#: Sub-samples per pixel side for the anti-aliased alpha (4 × 4 per pixel).
SUPERSAMPLE = 4
#: Body length as a fraction of the smaller canvas side.
LENGTH_FRACTION = 0.2


# ---------------------------------------------------------------- motion

def smooth_unit(rng: np.random.Generator, frames: int, periods: tuple[float, float]) -> np.ndarray:
    """(frames,) float64 smooth random series rescaled to exactly [0, 1]: a sum of
    four sinusoids with random periods in ``periods`` (frames) and phases."""
    t = np.arange(frames, dtype=np.float64)
    per = rng.uniform(*periods, size=4)
    ph = rng.uniform(0, 2 * np.pi, size=4)
    g = np.sin(2 * np.pi * t[:, None] / per + ph).sum(axis=1)
    span = np.ptp(g)
    return (g - g.min()) / span if span > 0 else np.zeros(frames)


def waypoint(rng: np.random.Generator, box: np.ndarray, pos: np.ndarray,
             visits: np.ndarray) -> np.ndarray:
    """Next target: of 16 random points of ``box`` (x0, y0, x1, y1) at least a
    third of its diagonal away from ``pos``, the one whose bearing falls in the
    least visited of 8 heading sectors (``visits``), so headings cover the circle."""
    diag = np.hypot(box[2] - box[0], box[3] - box[1])
    cand = rng.uniform(box[:2], box[2:], size=(16, 2))
    d = cand - pos
    far = np.hypot(d[:, 0], d[:, 1]) > diag / 3
    bearing = sector(np.arctan2(d[:, 1], d[:, 0]))
    score = np.where(far, visits[bearing], np.inf)
    return cand[int(np.argmin(score))]


def sector(angle):
    """Index 0..7 of the 45° heading sector of ``angle`` (rad)."""
    return (np.floor((angle + np.pi) / (np.pi / 4)).astype(np.int64)) % 8


def wrap(a):
    """Angles wrapped to (-π, π]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def wall_push(pos: np.ndarray, size: tuple[int, int], margin: float) -> np.ndarray:
    """(2,) inward steering vector, growing quadratically within ``margin`` of a wall
    (up to 8 × the unit pull of the waypoint)."""
    lo = np.clip((margin - pos) / margin, 0, None)
    hi = np.clip((margin - (np.asarray(size) - pos)) / margin, 0, None)
    return 8.0 * (lo ** 2 - hi ** 2)


def waypoint_box(size: tuple[int, int], length: float, name: str) -> np.ndarray:
    """(4,) float64 box (x0, y0, x1, y1) of the waypoints: 1.25·length from the
    walls; ParameterError naming creature ``name`` when the canvas is too small."""
    w, h = size
    margin = 1.25 * length
    box = np.array([margin, margin, w - margin, h - margin])
    if np.any(box[2:] - box[:2] < length / 4):
        raise ParameterError(f"size {w}×{h} is too small for the {name}: use at least "
                             f"{int(2.5 * margin)}×{int(2.5 * margin)} pixels")
    return box


def body_frame(pose: dict, box: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame coordinates (u along the heading, v across; px) of the
    ``SUPERSAMPLE``² sub-samples of each pixel of ``box`` (x0, y0, x1, y1):
    two (h·s, w·s) float32 arrays."""
    x0, y0, x1, y1 = box
    s = SUPERSAMPLE
    sub = (np.arange(s) + 0.5) / s - 0.5
    gx = ((np.arange(x0, x1)[:, None] + sub).ravel() - pose["x"]).astype(np.float32)
    gy = ((np.arange(y0, y1)[:, None] + sub).ravel() - pose["y"]).astype(np.float32)
    c, sn = np.float32(np.cos(pose["heading"])), np.float32(np.sin(pose["heading"]))
    return gx[None, :] * c + gy[:, None] * sn, gy[:, None] * c - gx[None, :] * sn

def centroid(origin: tuple[int, int], alpha: np.ndarray) -> tuple[float, float]:
    """Alpha-weighted centroid (x, y) of a box whose top-left pixel is ``origin``."""
    total = alpha.sum(dtype=np.float64)
    ys, xs = np.indices(alpha.shape)
    return (origin[0] + float((xs * alpha).sum(dtype=np.float64) / total),
            origin[1] + float((ys * alpha).sum(dtype=np.float64) / total))



def frame_pose(pose: dict, k: int) -> dict:
    return {name: float(arr[k]) for name, arr in pose.items()}
