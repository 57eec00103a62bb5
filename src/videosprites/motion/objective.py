"""The flexible cost of the SCA 2002 optimiser (Schödl & Essa, "Controlled
Animation of Video Sprites", SCA 2002, §4): a script of terms a user combines,
each a cost per output frame of the sprite's position p_k and velocity v_k,

    C = Σ_k T_{i_{k−1}, i_k} + Σ_terms Σ_{k in window} c_term(k, p_k, v(i_k)),

p_0 = ``start``, p_k = p_{k−1} + v(i_k) (screen px, y down). Every term is
scaled by τ (the graph's median positive T, as in
:func:`videosprites.motion.beam.default_weights`) and distances by the body length
L, so a weight of 1 means "one typical transition per frame" at one body
length off (path, location, avoid), one radian off (direction) or one
median speed off (speed).

Terms (``"type"``; every term takes ``"weight"`` and a frame window ``"from"``
(default 0), ``"to"`` (default the sequence's length, exclusive)):

- ``path``: follow ``points`` (a polyline) at ``speed`` px/frame (default the
  library's median speed), starting at its first point at frame ``from``:
  (|p_k − q(k)| / L)² with q(k) the point ``speed``·(k − from) along it (its
  end once reached). A moving target, so that standing at the start is not free.
- ``location``: be at ``at`` = [x, y] during the window: (|p_k − at| / L)².
- ``direction``: move at ``angle`` degrees (0 east, 90 south: y down): |angle(v, ·)|,
  π/2 for a sample slower than ``path.STILL_SPEED`` (the neutral angle).
- ``speed``: move at ``speed`` px/frame: ((|v| − speed) / median speed)².
- ``avoid``: stay out of ``circle`` = [x, y, r] or ``box`` = [x0, y0, x1, y1]:
  1 + depth / L inside (depth: distance to the region's edge), 0 outside.
- ``arrive``: be at ``at`` from frame ``from`` on: (|p_k − at| / L)²; without
  them, the end of the first path term and the frame its moving target gets
  there (so a sprite that has followed its path stays at its end instead of
  walking on: the path term alone weighs being one body length past the end
  as little as one body length off the path).
- ``inside``: stay inside ``box`` = [x0, y0, x1, y1] (default the canvas less
  half a body length on every side): 1 + depth / L outside it (depth: distance
  to the box), 0 inside. Every script gets one at its default weight unless it
  has its own (``"weight": 0`` turns it off): a sprite off the canvas is not seen.
- ``revisit``: 1 for a frame that shows a sample already shown in the
  ``window`` frames before it (default :data:`~videosprites.motion.quality.REVISIT_SECONDS`
  of the library's frames), the same cost as beam search's
  (:mod:`videosprites.motion.revisit`) and the same definition as the
  ``revisit_share`` measure. Not a cost of one frame but of the sequence, so it
  is kept apart (:attr:`Objective.replay`); every script gets one at
  :data:`~videosprites.motion.revisit.PATH_REVISIT_COST_TAU` unless it has its own.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from .path import heading_error
from .quality import revisits
from .revisit import PATH_REVISIT_COST_TAU

#: Default weight of each term type (units of τ per frame, see the module notes).
DEFAULT_WEIGHTS = {"path": 16.0, "location": 16.0, "direction": 2.0, "speed": 1.0, "avoid": 16.0,
                   "arrive": 16.0, "inside": 16.0, "revisit": PATH_REVISIT_COST_TAU}
#: Keys a term may have besides ``type``, ``weight``, ``from`` and ``to``.
_KEYS = {"path": {"points", "speed"}, "location": {"at"}, "direction": {"angle"}, "speed": {"speed"},
         "avoid": {"circle", "box"}, "arrive": {"at"}, "inside": {"box"}, "revisit": {"window"}}
#: Term types every script gets (at their default weight) unless it has its own.
IMPLIED = ("inside", "revisit")
MAX_FRAMES = 100_000


@dataclass
class Term:
    """One term of a script (see the module notes): ``kind``, ``weight``, the
    frame window [``start``, ``stop``) and its numbers in ``data``."""

    kind: str
    weight: float
    start: int
    stop: int
    data: dict = field(default_factory=dict)

    def cost(self, k: np.ndarray, p: np.ndarray, v: np.ndarray, scale: "Scale",
             i: np.ndarray | None = None) -> np.ndarray:
        """(...,) float64 cost of frames ``k`` ((...,) int) at positions ``p`` and
        velocities ``v`` ((..., 2) float64) showing samples ``i`` ((...,) int;
        only the apart term needs them), before the weight; 0 outside the window."""
        raw = self._apart(k, p, i, scale) if self.kind == "apart" else getattr(self, f"_{self.kind}")(k, p, v, scale)
        return np.where((k >= self.start) & (k < self.stop), raw, 0.0)

    def _path(self, k, p, v, scale):
        pts, cum = self.data["points"], self.data["arc"]
        s = np.clip(self.data["speed"] * (k - self.start), 0.0, cum[-1])
        seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(pts) - 2)
        t = ((s - cum[seg]) / np.maximum(cum[seg + 1] - cum[seg], 1e-12))[..., None]
        target = pts[seg] + t * (pts[seg + 1] - pts[seg])
        return (np.linalg.norm(p - target, axis=-1) / scale.body) ** 2

    def _location(self, k, p, v, scale):
        return (np.linalg.norm(p - self.data["at"], axis=-1) / scale.body) ** 2

    _arrive = _location

    def _inside(self, k, p, v, scale):
        x0, y0, x1, y1 = self.data["box"]
        dx = np.maximum(np.maximum(x0 - p[..., 0], p[..., 0] - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - p[..., 1], p[..., 1] - y1), 0.0)
        depth = np.hypot(dx, dy)
        return np.where(depth > 0, 1.0 + depth / scale.body, 0.0)

    def _direction(self, k, p, v, scale):
        return heading_error(v, math.radians(self.data["angle"]))

    def _speed(self, k, p, v, scale):
        return ((np.hypot(v[..., 0], v[..., 1]) - self.data["speed"]) / scale.speed) ** 2

    def _avoid(self, k, p, v, scale):
        if "circle" in self.data:
            x, y, r = self.data["circle"]
            depth = r - np.hypot(p[..., 0] - x, p[..., 1] - y)
        else:
            x0, y0, x1, y1 = self.data["box"]
            depth = np.minimum(np.minimum(p[..., 0] - x0, x1 - p[..., 0]), np.minimum(p[..., 1] - y0, y1 - p[..., 1]))
        return np.where(depth > 0, 1.0 + depth / scale.body, 0.0)

    def _apart(self, k, p, i, scale):
        """Other sprites (``motion.several``): Σ_t 1 + depth / L where one of our
        discs (``offset``, ``radius`` of sample i about p) and one of sprite t's
        at frame k (``centres``, ``radii``) overlap by ``depth`` px, the most."""
        kk = np.clip(k, 0, self.data["radii"].shape[1] - 1)
        lead = (1,) * max(p.ndim - 1 - kk.ndim, 0)   # others (S, *lead, *k.shape, D) against p (..., 2)
        s, d = self.data["radii"].shape[0], self.data["radii"].shape[2]
        centres = self.data["centres"][:, kk].reshape(s, *lead, *kk.shape, d, 2)
        radii = self.data["radii"][:, kk].reshape(s, *lead, *kk.shape, d)
        own, own_r = p[..., None, :] + self.data["offset"][i], self.data["radius"][i]   # (..., D, 2), (..., D)
        depth = np.full((s, *np.broadcast_shapes(p.shape[:-1], kk.shape)), -np.inf)
        for q in range(own.shape[-2]):   # one own disc at a time: (S, ..., D) gaps to theirs
            gap = np.linalg.norm(own[..., q:q + 1, :] - centres, axis=-1) - own_r[..., q:q + 1] - radii
            depth = np.maximum(depth, -gap.min(axis=-1))
        return np.where(depth > 0, 1.0 + depth / scale.body, 0.0).sum(0)


@dataclass
class Scale:
    """The units of the terms: ``tau`` (cost of a typical transition), ``body``
    (body length L, px), ``speed`` (median speed of the library, px/frame) and
    ``window`` (frames a revisit looks back by default: 5 s of the library)."""

    tau: float
    body: float
    speed: float
    window: int = 150


@dataclass
class Objective:
    """A parsed script: ``frames`` L, ``start`` (2,) position of frame 0, the
    ``terms`` and their ``scale``; optional ``canvas`` (W, H)."""

    frames: int
    start: np.ndarray
    terms: list
    scale: Scale
    canvas: tuple | None = None

    @property
    def replay(self) -> tuple[float, int, int, int] | None:
        """(ρ = weight·τ, window W, from, to) of the revisit term, None without
        one (or at weight 0)."""
        t = next((t for t in self.terms if t.kind == "revisit" and t.weight > 0), None)
        return None if t is None else (t.weight * self.scale.tau, t.data["window"], t.start, t.stop)

    def replay_costs(self, samples: np.ndarray) -> np.ndarray:
        """(L,) float64 revisit cost of each frame of ``samples`` ((L,) int):
        ρ where it shows a sample shown in the W frames before it (module notes)."""
        samples = np.asarray(samples, np.int64)
        if self.replay is None:
            return np.zeros(samples.shape[0])
        rho, window, lo, hi = self.replay
        k = np.arange(samples.shape[0])
        return np.where(revisits(samples, window) & (k >= lo) & (k < hi), rho, 0.0)

    def frame_costs(self, k: np.ndarray, p: np.ndarray, v: np.ndarray, i: np.ndarray) -> np.ndarray:
        """(...,) float64 Σ_terms weight·τ·c_term at frames ``k`` ((...,) int),
        positions ``p`` and velocities ``v`` ((..., 2) float64) of samples ``i``
        ((...,) int); neither the T term nor the revisit term (:meth:`replay_costs`)
        is included."""
        k = np.asarray(k)
        total = np.zeros(np.broadcast_shapes(k.shape, p.shape[:-1], v.shape[:-1]))
        for term in self.terms:
            if term.kind != "revisit":
                total += term.weight * self.scale.tau * term.cost(k, p, v, self.scale, i)
        return total

    def positions(self, velocity: np.ndarray, samples: np.ndarray) -> np.ndarray:
        """(L, 2) float64 p_k of ``samples`` ((L,) int): p_0 = start, p_k = p_{k−1} + v(i_k)."""
        v = velocity[np.asarray(samples, np.int64)]
        v[0] = 0.0
        return self.start + np.cumsum(v, axis=0)

    def costs(self, graph, velocity: np.ndarray, samples: np.ndarray) -> np.ndarray:
        """(L,) float64 cost of each frame of ``samples``: T_{i_{k−1}, i_k} (0 for
        frame 0) plus the terms and the revisit term; raises ParameterError for a
        transition not in ``graph``."""
        from .path import transition_costs

        samples = np.asarray(samples, np.int64)
        p = self.positions(velocity, samples)
        return (transition_costs(graph, samples) + self.replay_costs(samples)
                + self.frame_costs(np.arange(len(samples)), p, velocity[samples], samples))

    def polyline(self) -> np.ndarray | None:
        """(M, 2) points of the first path term (for the render overlay), or None."""
        return next((t.data["points"] for t in self.terms if t.kind == "path"), None)


def parse_script(doc: dict, *, scale: Scale, canvas: tuple[int, int]) -> Objective:
    """Validate a script (the parsed SCRIPT.json) into an :class:`Objective`.

    ``doc``: ``{"frames": L, "start": [x, y] (default the canvas centre),
    "terms": [{"type": ..., ...}, ...]}``; see the module notes. Raises
    ParameterError naming the key, the rule and the value."""
    if not isinstance(doc, dict):
        raise ParameterError("the script must be a JSON object with \"frames\" and \"terms\"")
    frames = doc.get("frames")
    if not isinstance(frames, int) or isinstance(frames, bool) or not 2 <= frames <= MAX_FRAMES:
        raise ParameterError(f"script \"frames\" must be a whole number from 2 to {MAX_FRAMES}, got {frames!r:.40}")
    start = _numbers(doc.get("start", [canvas[0] / 2, canvas[1] / 2]), 2, "start")
    terms = doc.get("terms")
    if not isinstance(terms, list) or not terms or len(terms) > 1000:
        raise ParameterError("script \"terms\" must be a list of 1 to 1000 terms, e.g. "
                             "[{\"type\": \"location\", \"at\": [100, 80]}]")
    parsed = [_term(t, frames, scale, n, canvas) for n, t in enumerate(terms)]
    parsed += [_term({"type": kind}, frames, scale, len(parsed), canvas) for kind in IMPLIED
               if all(t.kind != kind for t in parsed)]
    _resolve_arrivals(parsed)
    return Objective(frames, start, parsed, scale, tuple(canvas))


def _resolve_arrivals(terms: list[Term]) -> None:
    """Fill each ``arrive`` term's missing ``at`` / ``from`` from the first path
    term: its last point and the frame its moving target reaches it."""
    path = next((t for t in terms if t.kind == "path"), None)
    for n, t in enumerate(terms):
        if t.kind != "arrive":
            continue
        from_path = t.data.pop("from_path") and path is not None
        if "at" not in t.data and path is None:
            raise ParameterError(f"script term {n} (arrive) needs \"at\": [x, y] (or a path term to arrive "
                                 "at the end of)")
        t.data.setdefault("at", None if path is None else path.data["points"][-1])
        if from_path:
            arrival = path.start + int(np.ceil(path.data["arc"][-1] / max(path.data["speed"], 1e-9)))
            t.start = min(arrival, t.stop - 1)


def _numbers(value, count: int, name: str) -> np.ndarray:
    """(count,) float64 of a JSON list of finite numbers, or ParameterError."""
    try:
        out = np.asarray(value, np.float64).reshape(-1)
    except (TypeError, ValueError):
        out = np.zeros(0)
    if out.shape != (count,) or not np.isfinite(out).all() or np.abs(out).max(initial=0) > 1e6:
        raise ParameterError(f"script {name} must be {count} finite numbers (px, |v| ≤ 1e6), got {value!r:.60}")
    return out


def _term(t, frames: int, scale: Scale, n: int, canvas: tuple) -> Term:
    """Term number ``n`` of the script, checked."""
    kind = t.get("type") if isinstance(t, dict) else None
    if kind not in _KEYS:
        raise ParameterError(f"script term {n} needs \"type\" one of {', '.join(_KEYS)}, got {kind!r:.40}")
    extra = set(t) - _KEYS[kind] - {"type", "weight", "from", "to"}
    if extra:
        raise ParameterError(f"script term {n} ({kind}) has unknown key(s) {sorted(extra)}")
    weight = float(_numbers(t.get("weight", DEFAULT_WEIGHTS[kind]), 1, f"term {n} weight")[0])
    lo, hi = (int(_numbers(t.get(key, d), 1, f"term {n} {key!r}")[0]) for key, d in (("from", 0), ("to", frames)))
    if weight < 0 or not 0 <= lo < hi:
        raise ParameterError(f"script term {n} ({kind}) needs weight ≥ 0 and 0 ≤ from < to, "
                             f"got weight {weight:g}, from {lo}, to {hi}")
    data = _term_data(t, kind, scale, n, canvas)
    if kind == "arrive":
        data["from_path"] = "from" not in t   # the frame the path's target arrives (_resolve_arrivals)
    return Term(kind, weight, lo, hi, data)


def _term_data(t: dict, kind: str, scale: Scale, n: int, canvas: tuple) -> dict:
    name = f"term {n} ({kind})"
    if kind == "path":
        pts = np.asarray(t.get("points", []), dtype=object)
        pts = np.stack([_numbers(q, 2, f"{name} point") for q in pts]) if pts.size else np.zeros((0, 2))
        if len(pts) < 2:
            raise ParameterError(f"script {name} needs \"points\": at least two [x, y] points")
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
        speed = float(_numbers(t.get("speed", scale.speed), 1, f"{name} speed")[0])
        return {"points": pts, "arc": arc, "speed": abs(speed)}
    if kind == "location":
        return {"at": _numbers(t.get("at"), 2, f"{name} \"at\"")}
    if kind == "arrive":
        return {"at": _numbers(t["at"], 2, f"{name} \"at\"")} if "at" in t else {}
    if kind == "inside":
        m = scale.body / 2
        return {"box": _numbers(t.get("box", [m, m, canvas[0] - m, canvas[1] - m]), 4, f"{name} box")}
    if kind == "revisit":
        w = _numbers(t.get("window", scale.window), 1, f"{name} \"window\" (frames)")[0]
        if w != int(w) or w < 1:
            raise ParameterError(f"script {name} \"window\" must be a whole number of frames ≥ 1, got {w:g}")
        return {"window": int(w)}
    if kind == "direction":
        return {"angle": float(_numbers(t.get("angle"), 1, f"{name} \"angle\" (degrees)")[0])}
    if kind == "speed":
        return {"speed": abs(float(_numbers(t.get("speed"), 1, f"{name} \"speed\" (px/frame)")[0]))}
    if ("circle" in t) == ("box" in t):
        raise ParameterError(f"script {name} needs exactly one of \"circle\": [x, y, r] or \"box\": [x0, y0, x1, y1]")
    return {"circle": _numbers(t["circle"], 3, f"{name} circle")} if "circle" in t else \
        {"box": _numbers(t["box"], 4, f"{name} box")}
