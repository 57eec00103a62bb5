"""Harder scenes for :func:`videosprites.synth.synthesize`, each with exact truth:
a second creature that crosses and touches the first, a thin faint tail on the
fish, and lighting drift (``vsprite synth --second --tail --drift G``).

- **Second creature**: a smaller (0.75 L), grey-blue fish drawn *under* the
  first. It circles the first at a distance that swings between 1.6 L (at
  the start) and 0 (they overlap) with a period of :data:`SECOND_PERIOD` frames, so the two
  touch, merge and separate several times. Its own pose (same columns) goes to
  ``<stem>.second.pose.csv``; the first creature's alpha is unchanged.
- **Thin faint tail**: a filament 1.8 px wide and 0.45 L long behind the tail
  fin, continuing the body wave, ~35 grey levels from the floor (the fish
  body is 60–120). It is part of the first creature's true alpha.
- **Lighting drift**: every frame is I' = g(k)·I + o(k) with the gain falling
  linearly from 1 to 1 − ``drift`` and an offset flicker o(k) = 6·sin(2πk/97)
  grey levels; :func:`light` gives (g, o).

Coordinates as :mod:`videosprites.synth` (screen px, y down).
"""
from __future__ import annotations

import numpy as np

from .fish import axis, centreline

SECOND_PERIOD = 150.0   # frames per approach–overlap–retreat cycle of the second creature
SECOND_SCALE = 0.75     # its length over the first's
SECOND_COLOUR = np.array([70, 100, 150], np.float32) / 255  # grey-blue ...
SECOND_TINT = 0.6       # ... mixed into its own colours by this much
TAIL_LENGTH = 0.45      # of L, behind the fin (t from −0.16 to −0.61)
TAIL_HALF_WIDTH = 0.9   # px
TAIL_COLOUR = np.array([140, 130, 105], np.float32) / 255
FLICKER = (6.0, 97.0)   # offset amplitude (grey levels) and period (frames) of the drift


def light(drift: float, frames: int, k: int) -> tuple[float, float]:
    """(gain, offset in grey levels) of frame ``k`` of ``frames`` under ``drift``."""
    g = 1.0 - drift * k / max(frames - 1, 1)
    return g, (FLICKER[0] * np.sin(2 * np.pi * k / FLICKER[1]) if drift else 0.0)


def second_pose(first: dict, length: float) -> dict:
    """The second creature's pose (x, y, heading, speed, phase, amplitude, bend
    arrays): circling the first at distance 1.6 L·|cos(πk/P)| (apart at the
    start), heading along
    its own motion."""
    n = len(first["x"])
    k = np.arange(n, dtype=np.float64)
    r = 1.6 * length * np.abs(np.cos(np.pi * k / SECOND_PERIOD))
    around = 2 * np.pi * k / (2.3 * SECOND_PERIOD)
    x, y = first["x"] + r * np.cos(around), first["y"] + r * np.sin(around)
    vx, vy = np.gradient(x), np.gradient(y)
    heading = np.arctan2(vy, vx)
    return {"x": x, "y": y, "heading": heading, "speed": np.hypot(vx, vy),
            "phase": np.mod(first["phase"] + 1.7, 2 * np.pi), "amplitude": first["amplitude"] * 0.8,
            "bend": np.zeros(n)}


def tail(pose: dict, length: float, size: tuple[int, int], supersample: int):
    """The thin faint tail of one pose: (origin, premult (h, w, 3), alpha (h, w)) float32, or None
    when it lies outside the canvas."""
    c, s = np.cos(pose["heading"]), np.sin(pose["heading"])
    u_tip, u_base = (-0.61 - 0.5) * length, (-0.16 - 0.5) * length
    ends = np.array([[pose["x"] + u * c, pose["y"] + u * s] for u in (u_tip, u_base)])
    reach = 1.6 * pose["amplitude"] * 2.6 + abs(pose["bend"]) * u_tip ** 2 + 3
    x0, y0 = np.floor(ends.min(0) - reach).astype(int)
    x1, y1 = np.ceil(ends.max(0) + reach).astype(int) + 1
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, size[0]), min(y1, size[1])
    if x1 <= x0 or y1 <= y0:
        return None
    sub = (np.arange(supersample) + 0.5) / supersample - 0.5
    gx = ((np.arange(x0, x1)[:, None] + sub).ravel() - pose["x"])
    gy = ((np.arange(y0, y1)[:, None] + sub).ravel() - pose["y"])
    u = gx[None, :] * c + gy[:, None] * s
    v = gy[:, None] * c - gx[None, :] * s
    v = v - centreline(u, length, pose["phase"], pose["amplitude"], pose["bend"])
    t = axis(u, length)
    inside = (np.abs(v) < TAIL_HALF_WIDTH) & (t >= -0.61) & (t <= -0.1)
    h, w = y1 - y0, x1 - x0
    alpha = inside.reshape(h, supersample, w, supersample).mean(axis=(1, 3)).astype(np.float32)
    return (int(x0), int(y0)), alpha[..., None] * TAIL_COLOUR, alpha


def over(top, bottom):
    """``top`` over ``bottom``, each (origin, premult (h, w, 3), alpha (h, w)) or
    None, as one layer on the union of their boxes."""
    if top is None or bottom is None:
        return top if bottom is None else bottom
    (ax, ay), (bx, by) = top[0], bottom[0]
    x0, y0 = min(ax, bx), min(ay, by)
    x1 = max(ax + top[2].shape[1], bx + bottom[2].shape[1])
    y1 = max(ay + top[2].shape[0], by + bottom[2].shape[0])
    premult, alpha = np.zeros((y1 - y0, x1 - x0, 3), np.float32), np.zeros((y1 - y0, x1 - x0), np.float32)
    for (ox, oy), p, a in (bottom, top):
        sl = np.s_[oy - y0:oy - y0 + a.shape[0], ox - x0:ox - x0 + a.shape[1]]
        premult[sl] = p + premult[sl] * (1 - a[..., None])
        alpha[sl] = a + alpha[sl] * (1 - a)
    return (x0, y0), premult, alpha
