"""The synthetic fish seen from above (the built-in default of ``vsprite demo``):
a smooth swimming path and an anti-aliased body with a travelling tail wave.
Coordinates as :mod:`videosprites.synth.body`."""
from __future__ import annotations

import numpy as np

from .body import LENGTH_FRACTION, SUPERSAMPLE, body_frame, sector, smooth_unit, wall_push, waypoint, waypoint_box, wrap

_BODY = np.array([205, 105, 45], np.float32) / 255      # orange flank
_BAR = np.array([80, 45, 30], np.float32) / 255         # dark cross bars
_HEAD = np.array([225, 170, 60], np.float32) / 255      # yellow head: shows orientation
_FIN = np.array([150, 60, 35], np.float32) / 255        # dark red tail fin
_EYE = np.array([20, 20, 30], np.float32) / 255


def _swim(frames: int, size: tuple[int, int], length: float, rng: np.random.Generator) -> dict:
    """Seeded smooth swimming path that stays inside the canvas.

    Speed varies smoothly over [0.3, 0.06·length] px/frame; the heading steers
    towards waypoints at least 1.25·length from the walls (chosen to fill the
    least visited heading sector) and away from walls closer than 2·length, with a low-passed turn rate
    bounded by 0.14 rad/frame, so headings sweep the full circle, turns have both
    signs, and the turning radius (≤ 0.42·length) keeps the fish off the walls.

    Returns
    -------
    dict of (frames,) float64 arrays ``x, y, heading, speed, turn``.
    """
    speed = 0.3 + (0.06 * length - 0.3) * smooth_unit(rng, frames, (70.0, 220.0))
    box = waypoint_box(size, length, "fish")
    pos = rng.uniform(box[:2], box[2:])
    heading, turn = rng.uniform(-np.pi, np.pi), 0.0
    visits = np.zeros(8)
    target = waypoint(rng, box, pos, visits)
    out = np.empty((frames, 5))
    for k in range(frames):
        out[k] = (*pos, heading, speed[k], turn)
        visits[sector(heading)] += 1
        if np.hypot(*(target - pos)) < 0.6 * length:
            target = waypoint(rng, box, pos, visits)
        aim = (target - pos) / max(np.hypot(*(target - pos)), 1e-9) + wall_push(pos, size, 2.0 * length)
        err = wrap(np.arctan2(aim[1], aim[0]) - heading)
        turn += 0.3 * (float(np.clip(0.6 * err, -0.14, 0.14)) - turn)
        heading = wrap(heading + turn)
        pos = pos + speed[k] * np.array([np.cos(heading), np.sin(heading)])
    return dict(zip(("x", "y", "heading", "speed", "turn"), out.T))


def pose(frames: int, size: tuple[int, int], seed: int) -> tuple[dict, float]:
    """Per-frame pose (x, y, heading, speed, phase, amplitude, bend) and body length."""
    rng = np.random.default_rng(seed)
    length = LENGTH_FRACTION * min(size)
    p = _swim(frames, size, length, rng)
    # Tail-beat frequency grows with speed (0.2 + 0.25·speed rad/frame).
    dphi = 0.2 + 0.25 * p["speed"]
    p["phase"] = np.mod(rng.uniform(0, 2 * np.pi) + np.concatenate([[0], np.cumsum(dphi[:-1])]),
                        2 * np.pi)
    p["amplitude"] = length * (0.04 + 0.05 * p["speed"] / p["speed"].max())
    p["bend"] = 3.0 * p.pop("turn") / length
    return p, length


# ---------------------------------------------------------------- shape

# ---------------------------------------------------------------- shape

def axis(u: np.ndarray, length: float) -> np.ndarray:
    """Tail-to-head coordinate t = u/L + 0.5 (t = 1 at the snout, 0 at the tail base)."""
    return u / length + 0.5


def centreline(u: np.ndarray, length: float, phase: float, amplitude: float, bend: float) -> np.ndarray:
    """Lateral offset (px) of the body's centre line at axial position ``u`` (px):
    a travelling wave whose amplitude grows towards the tail, plus a circular bend."""
    t = axis(u, length)
    envelope = np.clip(1.0 - t, 0.0, None) ** 2
    wave = amplitude * envelope * np.sin(2 * np.pi * (1.0 - t) / 1.1 - phase)
    return wave + 0.5 * bend * u * u


def _half_width(t: np.ndarray, length: float) -> np.ndarray:
    """Half-width (px) of body and tail fin at axial coordinate ``t``: a rounded
    body peaking at t ≈ 0.7 and a fan-shaped fin over t ∈ [-0.16, 0.14] on a
    caudal peduncle ≥ 0.09·L wide (thick enough to survive morphological cleaning)."""
    tb = np.clip(t, 0.0, 1.0)
    body = 0.28 * length * tb ** 0.9 * (1.0 - tb) ** 0.45 * ((t >= 0) & (t <= 1))
    fin = length * (0.045 + 0.06 * np.clip((0.1 - t) / 0.26, 0, 1)) * ((t >= -0.16) & (t <= 0.14))
    return np.maximum(body, fin)


def _colour(t: np.ndarray, v: np.ndarray, hw: np.ndarray) -> np.ndarray:
    """(..., 3) float32 straight colour of body points at axial ``t`` and lateral
    offset ``v`` from the centre line: yellow head, dark bars, dark dorsal stripe."""
    col = np.broadcast_to(_BODY, (*t.shape, 3)).copy()
    bars = (np.sin(2 * np.pi * 5.0 * t) > 0.55) & (t > 0.2) & (t < 0.7)
    col[bars] = _BAR
    col[np.abs(v) < 0.22 * hw] *= 0.75
    col[t > 0.8] = _HEAD
    col[t < 0.12] = _FIN
    return col


def _eyes(u: np.ndarray, v: np.ndarray, length: float) -> np.ndarray:
    """Bool mask of the two eyes (discs near the snout, bulging at the sides)."""
    u0, v0, r = 0.36 * length, 0.09 * length, 0.045 * length
    return (u - u0) ** 2 + (np.abs(v) - v0) ** 2 < r * r


def _box(pose: dict, length: float, size: tuple[int, int]) -> tuple[int, int, int, int]:
    """Integer pixel box (x0, y0, x1, y1), clipped to the canvas, holding the fish:
    the bounding box of its rotated body rectangle (±0.7·L along, ±0.25·L across)."""
    c, s = abs(np.cos(pose["heading"])), abs(np.sin(pose["heading"]))
    along, across = 0.7 * length, 0.25 * length + 1.4 * pose["amplitude"]
    hx, hy = along * c + across * s, along * s + across * c
    x0, y0 = int(np.floor(pose["x"] - hx)), int(np.floor(pose["y"] - hy))
    x1, y1 = int(np.ceil(pose["x"] + hx)) + 1, int(np.ceil(pose["y"] + hy)) + 1
    return max(x0, 0), max(y0, 0), min(x1, size[0]), min(y1, size[1])


def render_fish(pose: dict, length: float, size: tuple[int, int]) -> tuple[tuple[int, int], np.ndarray, np.ndarray]:
    """Anti-aliased fish for one pose, supersampled ``SUPERSAMPLE``² per pixel.

    Parameters
    ----------
    pose : mapping with scalar ``x, y, heading, phase, amplitude, bend`` (screen
        px, y down; radians).
    length : body length (px).
    size : canvas (W, H); the fish is rendered only inside its box.

    Returns
    -------
    origin : (x0, y0) of the box's top-left pixel.
    premult : (h, w, 3) float32 premultiplied colour in [0, 1].
    alpha : (h, w) float32 coverage in [0, 1].
    """
    x0, y0, x1, y1 = _box(pose, length, size)
    s = SUPERSAMPLE
    u, v = body_frame(pose, (x0, y0, x1, y1))
    v -= centreline(u, length, pose["phase"], pose["amplitude"], pose["bend"])
    t = axis(u, length)
    eyes = _eyes(u, v, length)
    inside = (np.abs(v) < _half_width(t, length)) | eyes
    col = np.zeros((*inside.shape, 3), np.float32)
    col[inside] = _colour(t[inside], v[inside], _half_width(t[inside], length))
    col[eyes] = _EYE
    h, w = y1 - y0, x1 - x0
    alpha = inside.reshape(h, s, w, s).mean(axis=(1, 3), dtype=np.float32)
    premult = col.reshape(h, s, w, s, 3).mean(axis=(1, 3), dtype=np.float32)
    return (x0, y0), premult, alpha
