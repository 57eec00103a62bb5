"""Motion paths for §3 of the paper: a polyline of line segments in screen pixels
(x, y, y down) on a canvas (read from JSON, SVG or an inline string by
:mod:`videosprites.motion.path_files`), and the vectorised geometry the path
cost of eq. (1) needs.

The distance d(p, l) of eq. (1) is read as the distance from p to the line
*segment* l (the nearest point of the segment, so a point beyond an end is
measured to that end); :func:`line_distance` gives the distance to the infinite
line for comparison.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..similarity.graph import TransitionGraph

#: Largest canvas side and number of points a path may have (bounded work).
MAX_CANVAS, MAX_POINTS = 8192, 10_000
#: Points may lie at most this fraction of the canvas size outside it.
OUTSIDE_MARGIN = 0.25
#: Below this speed (px/frame) a sample has no usable heading (DESIGN.md).
STILL_SPEED = 0.05
#: The angle cost of a still sample: π/2, the mean |angle| of a random heading,
#: so standing still is neither rewarded nor forbidden.
NEUTRAL_ANGLE = np.pi / 2


@dataclass(frozen=True)
class Path:
    """A path of line segments (§3 of the paper).

    Attributes
    ----------
    points : (M, 2) float64 ndarray
        Vertices (x, y) in screen pixels, y down; M ≥ 2, consecutive points distinct.
    canvas : (int, int)
        (width, height) of the output frame in pixels.
    """

    points: np.ndarray
    canvas: tuple[int, int]

    @property
    def starts(self) -> np.ndarray:
        """(K, 2) float64: first point of each of the K = M − 1 segments."""
        return self.points[:-1]

    @property
    def ends(self) -> np.ndarray:
        """(K, 2) float64: last point of each segment."""
        return self.points[1:]

    @property
    def n_segments(self) -> int:
        return int(self.points.shape[0] - 1)

    @property
    def length(self) -> float:
        """Total length in pixels."""
        return float(np.linalg.norm(self.ends - self.starts, axis=1).sum())

    def angles(self) -> np.ndarray:
        """(K,) float64: direction angle of each segment (see :func:`segment_angle`)."""
        return segment_angle(self.starts, self.ends)

    def to_json(self) -> list[list[float]]:
        return self.points.tolist()


def make_path(points, canvas: tuple[int, int]) -> Path:
    """Validate points and build a :class:`Path`.

    Parameters
    ----------
    points : (M, 2) array-like of float
        Vertices (x, y), screen pixels, y down. Zero-length segments are dropped.
    canvas : (width, height) in pixels.

    Raises
    ------
    ParameterError
        Non-finite numbers, fewer than two distinct points, or a point more than
        ``OUTSIDE_MARGIN`` of the canvas size outside the canvas.

    Examples
    --------
    >>> make_path([[0, 0], [0, 0], [10, 0]], (64, 48)).n_segments
    1
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not all(np.isfinite(float(v)) and 2 <= round(float(v)) <= MAX_CANVAS for v in canvas):
        raise ParameterError(f"path canvas sides must be 2..{MAX_CANVAS} px, got {list(canvas)!r:.60}")
    if len(pts) > MAX_POINTS:
        raise ParameterError(f"path has {len(pts)} points, more than {MAX_POINTS}; simplify it")
    w, h = (int(round(float(v))) for v in canvas)
    if not np.isfinite(pts).all():
        raise ParameterError("path has a non-finite coordinate (nan or inf); give plain numbers")
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    pts = pts[keep]
    if len(pts) < 2:
        raise ParameterError("path needs at least two distinct points, e.g. \"100,100 400,100\"")
    lo, hi = -OUTSIDE_MARGIN * np.array([w, h]), (1 + OUTSIDE_MARGIN) * np.array([w, h])
    bad = np.nonzero(np.any((pts < lo) | (pts > hi), axis=1))[0]
    if len(bad):
        x, y = pts[bad[0]]
        raise ParameterError(f"path point ({x:g}, {y:g}) is far outside the {w}×{h} canvas; "
                             "give points in output pixels (x right, y down)")
    return Path(pts, (w, h))


def figure_eight(canvas: tuple[int, int], *, segments: int = 24, margin: float = 0.15) -> np.ndarray:
    """(segments + 1, 2) float64 vertices of a figure-eight (lemniscate of
    Gerono, lying on its side) filling the canvas but ``margin`` of each side,
    starting and ending at its centre, where it crosses itself; screen px, y down.

    Examples
    --------
    >>> figure_eight((320, 240), segments=8)[[0, -1]].tolist()
    [[160.0, 120.0], [160.0, 120.0]]
    """
    t = np.linspace(0.0, 2 * np.pi, segments + 1)
    w, h = canvas
    x = w / 2 + (0.5 - margin) * w * np.sin(t)
    y = h / 2 + (0.5 - margin) * h * np.sin(t) * np.cos(t) * 2
    pts = np.stack([x, y], 1)
    pts[-1] = pts[0]
    return pts.round(6)


# ---------------------------------------------------------------- geometry

def segment_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Direction angle of segments a→b, radians in (−π, π], measured from +x
    towards +y (screen coordinates, so positive is clockwise on screen).

    a, b : (..., 2) float64 arrays of (x, y). Returns (...,) float64.
    """
    d = np.asarray(b, np.float64) - np.asarray(a, np.float64)
    return np.arctan2(d[..., 1], d[..., 0])


def project_t(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Parameter t of the orthogonal projection of p onto the line through a, b
    (t = 0 at a, 1 at b; < 0 before a, > 1 past b).

    p : (..., 2), a, b : (..., 2) broadcastable float64. Returns (...,) float64.
    """
    d = np.asarray(b, np.float64) - a
    return np.sum((p - a) * d, axis=-1) / np.sum(d * d, axis=-1)


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from p to the segment [a, b] — d(p, l) of eq. (1), in px.

    p, a, b : (..., 2) broadcastable float64. Returns (...,) float64.
    """
    t = np.clip(project_t(p, a, b), 0.0, 1.0)[..., None]
    return np.linalg.norm(p - (a + t * (np.asarray(b, np.float64) - a)), axis=-1)


def line_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from p to the infinite line through a and b, in px.

    p, a, b : (..., 2) broadcastable float64. Returns (...,) float64.
    """
    d = np.asarray(b, np.float64) - a
    q = p - a
    return np.abs(q[..., 0] * d[..., 1] - q[..., 1] * d[..., 0]) / np.linalg.norm(d, axis=-1)


def heading_error(velocity: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """|angle(v, l)| of eq. (1): the absolute angle in [0, π] between velocities
    and directions; ``NEUTRAL_ANGLE`` where |v| < ``STILL_SPEED`` px/frame.

    velocity : (..., 2) float64 px/frame; angle : (...,) float64 radians,
    broadcastable. Returns (...,) float64.
    """
    v = np.asarray(velocity, np.float64)
    diff = np.abs(np.angle(np.exp(1j * (np.arctan2(v[..., 1], v[..., 0]) - angle))))
    return np.where(np.hypot(v[..., 0], v[..., 1]) < STILL_SPEED, NEUTRAL_ANGLE, diff)


def polyline_distance(p: np.ndarray, path: Path) -> np.ndarray:
    """Distance from each point to the nearest segment of the path, px.

    p : (N, 2) float64 (x, y). Returns (N,) float64.
    """
    return segment_distance(p[:, None, :], path.starts[None], path.ends[None]).min(axis=1)


# ---------------------------------------------------------------- eq. (1) in numpy
# The numpy twin of the numba kernels in beam.py, and the replay of a sequence.

def advance(x: np.ndarray, y: np.ndarray, seg: np.ndarray, v: np.ndarray, path: Path):
    """Numpy twin of the numba step: move each state by its velocity and switch
    segments by projection.

    x, y : (n,) float64 positions (screen px); seg : (n,) int current segment;
    v : (n, 2) float64 velocities. Returns (x, y, seg, finished (n,) bool,
    d (n,) float64 distance to the (new) current segment).
    """
    x, y, seg = x + v[:, 0], y + v[:, 1], np.array(seg, np.int64)
    p = np.stack([x, y], 1)
    finished = np.zeros(x.shape[0], bool)
    for _ in range(path.n_segments):
        past = ~finished & (project_t(p, path.starts[seg], path.ends[seg]) >= 1.0)
        finished |= past & (seg == path.n_segments - 1)
        seg = np.where(past & ~finished, seg + 1, seg)
    t = np.clip(project_t(p, path.starts[seg], path.ends[seg]), 0.0, 1.0)[:, None]
    near = path.starts[seg] + t * (path.ends[seg] - path.starts[seg])
    return x, y, seg, finished, np.linalg.norm(p - near, axis=1)


def transition_costs(graph: TransitionGraph, samples: np.ndarray) -> np.ndarray:
    """(L,) float64: T_{i_{k−1}, i_k} of a sequence (0 for frame 0); raises
    ParameterError when a transition is not in the graph."""
    samples = np.asarray(samples, np.int64)
    out = np.zeros(samples.shape[0])
    for k in range(1, samples.shape[0]):
        succ, cost = graph.successors(samples[k - 1])
        q = np.searchsorted(succ, samples[k])
        if q >= succ.shape[0] or succ[q] != samples[k]:
            raise ParameterError(f"transition {samples[k - 1]}→{samples[k]} is not in the graph")
        out[k] = cost[q]
    return out


def evaluate(graph: TransitionGraph, velocity: np.ndarray, path: Path, samples: np.ndarray, *,
             w1: float, w2: float) -> dict:
    """Replay a sequence under eq. (1) with the numpy twin.

    Returns a dict of (L,) arrays: ``x``, ``y`` (centroid, screen px),
    ``segment``, ``T``, ``angle`` (|angle(v, l_k)|, radians), ``distance``
    (d(p_k, l_k), px), ``cost`` (C(k)), and ``finished`` (bool, last frame completes the path).
    """
    samples = np.asarray(samples, np.int64)
    n = samples.shape[0]
    x, y, seg, dist = np.empty(n), np.empty(n), np.zeros(n, np.int64), np.zeros(n)
    x[0], y[0] = path.points[0]
    done = False
    for k in range(1, n):
        xs, ys, sg, fin, d = advance(x[k - 1:k], y[k - 1:k], seg[k - 1:k], velocity[samples[k:k + 1]], path)
        x[k], y[k], seg[k], dist[k], done = xs[0], ys[0], sg[0], d[0], bool(fin[0])
    angle = heading_error(velocity[samples], path.angles()[seg])
    t = transition_costs(graph, samples)
    return {"x": x, "y": y, "segment": seg, "T": t, "angle": angle, "distance": dist,
            "cost": t + w1 * angle + w2 * dist ** 2, "finished": done}
