"""A second synthetic creature of a different build from the fish: a six-legged
beetle seen from above that walks in bouts, stops, turns on the spot and walks on.

It exists so that what is tuned on the fish (the rough estimator, the operating
point of the metric) is judged on an animal with another shape (thin jointed legs
with gaps between them, a rigid body), other colours (blue-green with yellow bands,
red head) and another motion (speed falls to zero, heading changes while standing).
Coordinates and the pose CSV are those of :mod:`videosprites.synth`
(``vsprite synth --creature legged``): ``phase`` is the tripod-gait phase in
[0, 2π) (legs L1, R2, L3 swing together, the other three in antiphase), advancing
with the distance walked and with turning on the spot; ``amplitude`` is the leg
swing amplitude (rad) and ``bend`` the body curvature (1/px).
"""
from __future__ import annotations

import numpy as np

from . import body

_ABDOMEN = np.array([40, 120, 150], np.float32) / 255   # blue-green
_BAND = np.array([230, 200, 60], np.float32) / 255      # yellow bands across the abdomen
_THORAX = np.array([35, 60, 75], np.float32) / 255
_HEAD = np.array([200, 50, 40], np.float32) / 255       # red head: shows orientation
_EYE = np.array([240, 240, 230], np.float32) / 255
_LEG = np.array([60, 40, 25], np.float32) / 255

#: Gait phase per pixel walked (rad/px): one stride ≈ 0.37 body lengths at 48 px.
PHASE_PER_PX = 0.35
#: Gait phase per radian turned on the spot.
PHASE_PER_RAD = 2.0
#: Largest turn rate while walking and while standing (rad/frame).
WALK_TURN, SPOT_TURN = 0.06, 0.12

# Legs: (axial attachment / L, base angle from the lateral direction, rad, + = forward).
_LEGS = ((0.15, 0.8), (0.08, 0.0), (0.01, -0.8))
_FEMUR, _TIBIA, _LEG_HALF_WIDTH = 0.2, 0.2, 0.03   # fractions of L


# ---------------------------------------------------------------- motion

def _walk(frames: int, size: tuple[int, int], length: float, rng: np.random.Generator) -> dict:
    """Seeded walk in bouts: accelerate to a bout speed in [0.3, 0.05·length]
    px/frame, steer towards a waypoint (turn ≤ ``WALK_TURN``), stop 15–45 frames
    on reaching it or when the bout ends, turn on the spot (≤ ``SPOT_TURN``)
    towards the next waypoint, walk again. Waypoints are those of the fish
    (``body.waypoint``: least visited heading sector, ≥ 1.25·length from walls),
    so the creature walks straight inside the canvas.

    Returns
    -------
    dict of (frames,) float64 arrays ``x, y, heading, speed, turn``.
    """
    box = body.waypoint_box(size, length, "legged creature")
    pos = rng.uniform(box[:2], box[2:])
    heading, turn, speed = rng.uniform(-np.pi, np.pi), 0.0, 0.0
    visits = np.zeros(8)
    target = body.waypoint(rng, box, pos, visits)
    walking, left, bout_speed = False, int(rng.integers(5, 20)), 0.0
    out = np.empty((frames, 5))
    for k in range(frames):
        out[k] = (*pos, heading, speed, turn)
        visits[body.sector(heading)] += 1
        d = target - pos
        err = body.wrap(np.arctan2(d[1], d[0]) - heading)
        if walking and (np.hypot(*d) < 0.4 * length or left <= 0):
            walking, left = False, int(rng.integers(15, 46))
            target = body.waypoint(rng, box, pos, visits)
        elif not walking and left <= 0 and abs(err) < 0.2 and speed == 0.0:
            walking, left = True, int(rng.integers(60, 200))
            bout_speed = rng.uniform(0.3, 0.05 * length)
        limit = WALK_TURN if walking else (SPOT_TURN if speed == 0.0 else 0.0)
        turn += 0.35 * (float(np.clip(0.5 * err, -limit, limit)) - turn)
        heading = body.wrap(heading + turn)
        pos = pos + speed * np.array([np.cos(heading), np.sin(heading)])
        goal = bout_speed if walking else 0.0
        speed = float(np.clip(speed + np.clip(goal - speed, -0.2, 0.12), 0.0, None))
        left -= 1
    return dict(zip(("x", "y", "heading", "speed", "turn"), out.T))


def pose(frames: int, size: tuple[int, int], seed: int) -> tuple[dict, float]:
    """Per-frame pose (x, y, heading, speed, phase, amplitude, bend) and body length
    (the same fraction of the canvas as the fish)."""
    rng = np.random.default_rng([seed, 2])
    length = body.LENGTH_FRACTION * min(size)
    p = _walk(frames, size, length, rng)
    dphi = PHASE_PER_PX * p["speed"] + PHASE_PER_RAD * np.abs(p["turn"])
    p["phase"] = np.mod(rng.uniform(0, 2 * np.pi) + np.concatenate([[0], np.cumsum(dphi[:-1])]),
                        2 * np.pi)
    p["amplitude"] = 0.15 + 0.15 * p["speed"] / max(float(p["speed"].max()), 1e-9)
    p["bend"] = 2.0 * p.pop("turn") / length
    return p, length


# ---------------------------------------------------------------- shape

def _segment_distance(u, v, a: tuple[float, float], b: tuple[float, float]):
    """Distance (px) of points (u, v) to the segment a→b (body-frame px)."""
    du, dv = b[0] - a[0], b[1] - a[1]
    t = np.clip(((u - a[0]) * du + (v - a[1]) * dv) / (du * du + dv * dv), 0.0, 1.0)
    return np.hypot(u - a[0] - t * du, v - a[1] - t * dv)


def _legs(u, v, length: float, phase: float, amplitude: float):
    """Bool mask of the six legs: femur and tibia segments per leg, swung by
    ``amplitude``·sin(phase) (tripod: L1, R2, L3 in phase, the others in antiphase)."""
    mask = np.zeros(u.shape, bool)
    for side in (-1.0, 1.0):
        for n, (attach, base) in enumerate(_LEGS):
            group = (n + (side > 0)) % 2
            angle = base + amplitude * np.sin(phase + np.pi * group)
            a = (attach * length, side * 0.07 * length)
            knee = (a[0] + _FEMUR * length * np.sin(angle), a[1] + side * _FEMUR * length * np.cos(angle))
            tip_angle = 1.5 * angle
            foot = (knee[0] + _TIBIA * length * np.sin(tip_angle),
                    knee[1] + side * _TIBIA * length * np.cos(tip_angle))
            half = _LEG_HALF_WIDTH * length
            mask |= (_segment_distance(u, v, a, knee) < half) | (_segment_distance(u, v, knee, foot) < half)
    return mask


def _ellipse(u, v, centre: float, along: float, across: float):
    return ((u - centre) / along) ** 2 + (v / across) ** 2 < 1.0


def render_legged(pose: dict, length: float, size: tuple[int, int]) -> tuple[tuple[int, int], np.ndarray, np.ndarray]:
    """Anti-aliased beetle for one pose, supersampled ``body.SUPERSAMPLE``² per
    pixel; parameters and returns as :func:`.fish.render_fish`."""
    r = 0.62 * length
    x0, y0 = max(int(np.floor(pose["x"] - r)), 0), max(int(np.floor(pose["y"] - r)), 0)
    x1 = min(int(np.ceil(pose["x"] + r)) + 1, size[0])
    y1 = min(int(np.ceil(pose["y"] + r)) + 1, size[1])
    s = body.SUPERSAMPLE
    u, v = body.body_frame(pose, (x0, y0, x1, y1))
    vb = v - 0.5 * pose["bend"] * u * u
    abdomen = _ellipse(u, vb, -0.2 * length, 0.3 * length, 0.16 * length)
    thorax = _ellipse(u, v, 0.08 * length, 0.12 * length, 0.1 * length)
    head = _ellipse(u, v, 0.26 * length, 0.075 * length, 0.075 * length)
    eyes = (u - 0.29 * length) ** 2 + (np.abs(v) - 0.045 * length) ** 2 < (0.025 * length) ** 2
    legs = _legs(u, v, length, pose["phase"], pose["amplitude"])
    col = np.zeros((*u.shape, 3), np.float32)
    col[legs] = _LEG
    col[abdomen] = _ABDOMEN
    col[abdomen & (np.sin(2 * np.pi * u / (0.11 * length)) > 0.5) & (u < -0.06 * length)] = _BAND
    col[thorax] = _THORAX
    col[head] = _HEAD
    col[eyes & head] = _EYE
    inside = legs | abdomen | thorax | head
    h, w = y1 - y0, x1 - x0
    alpha = inside.reshape(h, s, w, s).mean(axis=(1, 3), dtype=np.float32)
    premult = col.reshape(h, s, w, s, 3).mean(axis=(1, 3), dtype=np.float32)
    return (x0, y0), premult, alpha
