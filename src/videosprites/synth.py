"""A synthetic creature with exact ground truth: a procedurally animated fish seen
from above, swimming in all directions on a textured static background.

It is the built-in default of ``vsprite demo`` and the ground truth for the
extraction tests (centroid, velocity, alpha) and for the pose-similarity labels of
the learning stage (Schödl & Essa 2000, §2: transitions between samples that look
alike). Screen coordinates are (x, y) with y down, in pixels; pixel (i, j) has its
centre at x = i, y = j. Headings are radians, 0 = +x, increasing towards +y
(clockwise on screen), wrapped to (-π, π].

The pose CSV (``<stem>.pose.csv`` next to the video) starts with one comment line
``# synth {json}`` holding the canvas size, fps, seed and fish length, then a header
and one row per frame: ``frame, x, y, heading, speed, phase, cx, cy, vx, vy,
amplitude, bend``. (x, y) is the body centre (origin of the body frame), (cx, cy)
the centroid of the true alpha, (vx, vy) its central-difference velocity in
px/frame; ``phase`` is the body-wave phase in [0, 2π), ``amplitude`` the tail-beat
amplitude (px) and ``bend`` the body curvature (1/px) of the frame's shape.
"""
from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import numpy as np
from scipy import ndimage

from ._progress import bar
from ._store import atomic_path
from .errors import InputError, ParameterError
from .video import VideoWriter

COLUMNS = ("frame", "x", "y", "heading", "speed", "phase", "cx", "cy", "vx", "vy",
           "amplitude", "bend")
#: Sub-samples per pixel side for the anti-aliased alpha (4 × 4 per pixel).
SUPERSAMPLE = 4
#: Body length as a fraction of the smaller canvas side.
LENGTH_FRACTION = 0.2

_BODY = np.array([205, 105, 45], np.float32) / 255      # orange flank
_BAR = np.array([80, 45, 30], np.float32) / 255         # dark cross bars
_HEAD = np.array([225, 170, 60], np.float32) / 255      # yellow head: shows orientation
_FIN = np.array([150, 60, 35], np.float32) / 255        # dark red tail fin
_EYE = np.array([20, 20, 30], np.float32) / 255


# ---------------------------------------------------------------- motion

def _smooth_unit(rng: np.random.Generator, frames: int, periods: tuple[float, float]) -> np.ndarray:
    """(frames,) float64 smooth random series rescaled to exactly [0, 1]: a sum of
    four sinusoids with random periods in ``periods`` (frames) and phases."""
    t = np.arange(frames, dtype=np.float64)
    per = rng.uniform(*periods, size=4)
    ph = rng.uniform(0, 2 * np.pi, size=4)
    g = np.sin(2 * np.pi * t[:, None] / per + ph).sum(axis=1)
    span = np.ptp(g)
    return (g - g.min()) / span if span > 0 else np.zeros(frames)


def _waypoint(rng: np.random.Generator, box: np.ndarray, pos: np.ndarray,
              visits: np.ndarray) -> np.ndarray:
    """Next target: of 16 random points of ``box`` (x0, y0, x1, y1) at least a
    third of its diagonal away from ``pos``, the one whose bearing falls in the
    least visited of 8 heading sectors (``visits``), so headings cover the circle."""
    diag = np.hypot(box[2] - box[0], box[3] - box[1])
    cand = rng.uniform(box[:2], box[2:], size=(16, 2))
    d = cand - pos
    far = np.hypot(d[:, 0], d[:, 1]) > diag / 3
    sector = _sector(np.arctan2(d[:, 1], d[:, 0]))
    score = np.where(far, visits[sector], np.inf)
    return cand[int(np.argmin(score))]


def _sector(angle):
    """Index 0..7 of the 45° heading sector of ``angle`` (rad)."""
    return (np.floor((angle + np.pi) / (np.pi / 4)).astype(np.int64)) % 8


def _wrap(a):
    """Angles wrapped to (-π, π]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def _wall_push(pos: np.ndarray, size: tuple[int, int], margin: float) -> np.ndarray:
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
    speed = 0.3 + (0.06 * length - 0.3) * _smooth_unit(rng, frames, (70.0, 220.0))
    box = waypoint_box(size, length, "fish")
    pos = rng.uniform(box[:2], box[2:])
    heading, turn = rng.uniform(-np.pi, np.pi), 0.0
    visits = np.zeros(8)
    target = _waypoint(rng, box, pos, visits)
    out = np.empty((frames, 5))
    for k in range(frames):
        out[k] = (*pos, heading, speed[k], turn)
        visits[_sector(heading)] += 1
        if np.hypot(*(target - pos)) < 0.6 * length:
            target = _waypoint(rng, box, pos, visits)
        aim = (target - pos) / max(np.hypot(*(target - pos)), 1e-9) + _wall_push(pos, size, 2.0 * length)
        err = _wrap(np.arctan2(aim[1], aim[0]) - heading)
        turn += 0.3 * (float(np.clip(0.6 * err, -0.14, 0.14)) - turn)
        heading = _wrap(heading + turn)
        pos = pos + speed[k] * np.array([np.cos(heading), np.sin(heading)])
    return dict(zip(("x", "y", "heading", "speed", "turn"), out.T))


def _pose(frames: int, size: tuple[int, int], seed: int) -> tuple[dict, float]:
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

def _axis(u: np.ndarray, length: float) -> np.ndarray:
    """Tail-to-head coordinate t = u/L + 0.5 (t = 1 at the snout, 0 at the tail base)."""
    return u / length + 0.5


def _centreline(u: np.ndarray, length: float, phase: float, amplitude: float, bend: float) -> np.ndarray:
    """Lateral offset (px) of the body's centre line at axial position ``u`` (px):
    a travelling wave whose amplitude grows towards the tail, plus a circular bend."""
    t = _axis(u, length)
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
    v -= _centreline(u, length, pose["phase"], pose["amplitude"], pose["bend"])
    t = _axis(u, length)
    eyes = _eyes(u, v, length)
    inside = (np.abs(v) < _half_width(t, length)) | eyes
    col = np.zeros((*inside.shape, 3), np.float32)
    col[inside] = _colour(t[inside], v[inside], _half_width(t[inside], length))
    col[eyes] = _EYE
    h, w = y1 - y0, x1 - x0
    alpha = inside.reshape(h, s, w, s).mean(axis=(1, 3), dtype=np.float32)
    premult = col.reshape(h, s, w, s, 3).mean(axis=(1, 3), dtype=np.float32)
    return (x0, y0), premult, alpha


def _centroid(origin: tuple[int, int], alpha: np.ndarray) -> tuple[float, float]:
    """Alpha-weighted centroid (x, y) of a box whose top-left pixel is ``origin``."""
    total = alpha.sum(dtype=np.float64)
    ys, xs = np.indices(alpha.shape)
    return (origin[0] + float((xs * alpha).sum(dtype=np.float64) / total),
            origin[1] + float((ys * alpha).sum(dtype=np.float64) / total))


# ---------------------------------------------------------------- background

def background(size: tuple[int, int], seed: int) -> np.ndarray:
    """(H, W, 3) uint8 textured static floor: seeded smooth noise at two scales
    plus fine sand grain, sandy colour, moderate contrast to the fish."""
    w, h = size
    rng = np.random.default_rng([seed, 1])
    n = sum(a * _unit_noise(rng, (h, w), s) for a, s in ((1.0, 18.0), (0.5, 5.0)))
    grain = rng.normal(0.0, 4.0, (h, w, 1))
    base = np.array([176, 166, 136], np.float64)
    img = base + n[..., None] * np.array([16.0, 15.0, 12.0]) + grain
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _unit_noise(rng: np.random.Generator, shape: tuple[int, int], sigma: float) -> np.ndarray:
    """Gaussian-filtered white noise rescaled to unit standard deviation."""
    n = ndimage.gaussian_filter(rng.standard_normal(shape), sigma, mode="wrap")
    return n / max(float(n.std()), 1e-12)


# ---------------------------------------------------------------- API

def _check(frames: int, size: tuple[int, int], fps: float) -> None:
    if int(frames) < 2:
        raise ParameterError(f"frames must be at least 2, got {frames}")
    if len(size) != 2 or min(size) < 64:
        raise ParameterError(f"size must be W×H with both at least 64 pixels, got {size}")
    if not (np.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps must be a positive number, got {fps}")


def _frame_pose(pose: dict, k: int) -> dict:
    return {name: float(arr[k]) for name, arr in pose.items()}


#: ``vsprite synth --creature``: the creatures and their modules.
CREATURES = ("fish", "legged")


def _creature(name: str):
    """(pose function, renderer) of creature ``name`` (:data:`CREATURES`)."""
    if name == "fish":
        return _pose, render_fish
    if name == "legged":
        from . import synth_legged

        return synth_legged.pose, synth_legged.render_legged
    raise ParameterError(f"--creature must be one of {', '.join(CREATURES)}, got {name!r}")


def _with_tail(render, tail: bool):
    """The first creature's renderer, with the thin faint tail of
    :mod:`.synth_scene` under it when ``tail``."""
    if not tail:
        return render
    from . import synth_scene

    def both(pose: dict, length: float, size: tuple[int, int]):
        return synth_scene.over(render(pose, length, size), synth_scene.tail(pose, length, size, SUPERSAMPLE))
    return both


def _second_base(plate: np.ndarray, second: dict | None, k: int, length: float, size: tuple[int, int],
                 render) -> np.ndarray:
    """The plate with the second creature of :mod:`.synth_scene` drawn on it
    (float (H, W, 3) in [0, 1]), or the plate itself without one."""
    if second is None:
        return plate
    from . import synth_scene

    origin, premult, alpha = render(_frame_pose(second, k), synth_scene.SECOND_SCALE * length, size)
    tinted = (1 - synth_scene.SECOND_TINT) * premult + synth_scene.SECOND_TINT * alpha[..., None] * synth_scene.SECOND_COLOUR
    return _composite(plate, origin, tinted, alpha)


def synthesize(video_path: str | os.PathLike, *, frames: int = 600, size: tuple[int, int] = (320, 240),
               fps: float = 30.0, seed: int = 0, quiet: bool = True, creature: str = "fish",
               second: bool = False, tail: bool = False, drift: float = 0.0) -> Path:
    """Write the synthetic creature's video and its ground-truth pose CSV.

    Parameters
    ----------
    video_path : output video; its extension picks the format (see
        :class:`~videosprites.video.VideoWriter`; ``.mp4`` is written at CRF 10).
    frames : number of frames N (≥ 2).
    size : canvas (W, H) in pixels, each ≥ 64.
    fps : frame rate.
    seed : seed of ``np.random.default_rng``; same seed, same video and CSV.
    creature : ``"fish"`` (this module) or ``"legged"`` (:mod:`.synth_legged`).
    second : draw a second, smaller grey-blue creature under the first that
        crosses and touches it (its pose: ``<stem>.second.pose.csv``).
    tail : give the first creature a thin faint tail (part of its true alpha).
    drift : lighting drift: the gain falls from 1 to 1 − ``drift`` over the
        video, with an offset flicker (:func:`.synth_scene.light`).

    Returns
    -------
    Path of ``<stem>.pose.csv`` beside the video (columns: module docstring).

    Examples
    --------
    >>> csv = synthesize("fish.mp4", frames=60)  # doctest: +SKIP
    >>> load_pose(csv)["heading"].shape  # doctest: +SKIP
    (60,)
    """
    size = (int(size[0]), int(size[1]))
    _check(frames, size, fps)
    if not (np.isfinite(drift) and 0 <= drift < 1):
        raise ParameterError(f"--drift must be a number from 0 to 1 (the gain lost by the end), got {drift}")
    make_pose, render = _creature(creature)
    pose, length = make_pose(int(frames), size, seed)
    first = _with_tail(render, tail)
    other = None
    if second:
        from .synth_scene import second_pose

        other = second_pose(pose, length)
    plate = background(size, seed).astype(np.float32) / 255
    cx, cy = np.empty(frames), np.empty(frames)
    with VideoWriter(video_path, fps=fps, width=size[0], height=size[1], crf=10) as out:
        for k in bar(range(frames), desc="synth", unit="frame", quiet=quiet):
            origin, premult, alpha = first(_frame_pose(pose, k), length, size)
            cx[k], cy[k] = _centroid(origin, alpha)
            base = _second_base(plate, other, k, length, size, render)
            out.write(_lit(_composite(base, origin, premult, alpha), drift, frames, k))
    pose.update(cx=cx, cy=cy, vx=np.gradient(cx), vy=np.gradient(cy), frame=np.arange(frames))
    meta = {"size": list(size), "fps": float(fps), "seed": int(seed), "length": length,
            "frames": int(frames), "video": Path(video_path).name, "creature": creature,
            "second": bool(second), "tail": bool(tail), "drift": float(drift)}
    if other is not None:
        _write_second(video_path, other, length, size, render, meta)
    return _write_csv(pose_path(video_path), pose, meta)


def _write_second(video_path, other: dict, length: float, size: tuple[int, int], render, meta: dict) -> None:
    """``<stem>.second.pose.csv``: the second creature's pose with its true centroids."""
    from .synth_scene import SECOND_SCALE

    n = len(other["x"])
    cen = np.array([_centroid(*render(_frame_pose(other, k), SECOND_SCALE * length, size)[::2]) for k in range(n)])
    other = dict(other, cx=cen[:, 0], cy=cen[:, 1], vx=np.gradient(cen[:, 0]), vy=np.gradient(cen[:, 1]),
                 frame=np.arange(n))
    _write_csv(pose_path(video_path, "second"), other, dict(meta, length=SECOND_SCALE * length))


def _lit(image: np.ndarray, drift: float, frames: int, k: int) -> np.ndarray:
    """(H, W, 3) uint8 of the float image under frame ``k``'s light (:func:`.synth_scene.light`)."""
    if drift:
        from .synth_scene import light

        g, o = light(drift, frames, k)
        image = image * g + o / 255
    return np.clip(np.rint(image * 255), 0, 255).astype(np.uint8)


def _composite(plate: np.ndarray, origin: tuple[int, int], premult: np.ndarray,
               alpha: np.ndarray) -> np.ndarray:
    """(H, W, 3) float: the creature composited over the float plate (premultiplied over)."""
    x0, y0 = origin
    h, w = alpha.shape
    img = plate.copy()
    img[y0:y0 + h, x0:x0 + w] = premult + img[y0:y0 + h, x0:x0 + w] * (1.0 - alpha[..., None])
    return img


def pose_path(video_path: str | os.PathLike, which: str = "") -> Path:
    """Where :func:`synthesize` writes the pose CSV of ``video_path``
    (``which="second"``: the second creature's)."""
    p = Path(video_path)
    return p.with_name(p.stem + (f".{which}" if which else "") + ".pose.csv")


def _write_csv(path: Path, pose: dict, meta: dict) -> Path:
    table = np.column_stack([pose[c] for c in COLUMNS])
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write(f"# synth {json.dumps(meta)}\n{','.join(COLUMNS)}\n")
            np.savetxt(f, table, delimiter=",", fmt=["%d"] + ["%.17g"] * (len(COLUMNS) - 1))
    return path


def _read_meta(csv_path: Path) -> dict:
    try:
        with open(csv_path, encoding="utf-8") as f:
            first = f.readline(4096)
    except ValueError:  # not UTF-8 text
        first = ""
    if not first.startswith("# synth "):
        raise InputError(f"{csv_path} is not a pose CSV written by `vsprite synth`")
    try:
        return json.loads(first[len("# synth "):])
    except ValueError:
        raise InputError(f"{csv_path} has a damaged header line; rerun `vsprite synth`") from None


def load_pose(csv_path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a pose CSV: column name → (N,) float64 array (``frame`` is int64).

    Raises
    ------
    InputError
        The file is missing or was not written by :func:`synthesize`.
    """
    csv_path = Path(csv_path)
    if not csv_path.is_file():
        raise InputError(f"{csv_path} is missing: run `vsprite synth -o VIDEO` (it writes <stem>.pose.csv)")
    _read_meta(csv_path)
    try:
        table = np.loadtxt(csv_path, delimiter=",", skiprows=2, ndmin=2)
    except ValueError as exc:
        raise InputError(f"{csv_path} has unreadable rows ({str(exc)[:60]}); rerun `vsprite synth`") from None
    if table.shape[1] != len(COLUMNS):
        raise InputError(f"{csv_path} has {table.shape[1]} columns, expected {len(COLUMNS)}; "
                         "rerun `vsprite synth`")
    pose = dict(zip(COLUMNS, table.T))
    pose["frame"] = pose["frame"].astype(np.int64)
    return pose


@functools.lru_cache(maxsize=4)
def _pose_and_meta(csv_path: str, mtime_ns: int) -> tuple[dict, dict]:
    """Pose table and header of a CSV, cached per (path, modification time)."""
    return load_pose(csv_path), _read_meta(Path(csv_path))


def true_alpha(csv_path: str | os.PathLike, k: int) -> np.ndarray:
    """(H, W) float32 exact alpha of frame ``k``, re-rendered from the pose CSV
    (deterministic: the same pixels :func:`synthesize` composited)."""
    csv_path = Path(csv_path)
    pose, meta = _pose_and_meta(str(csv_path), csv_path.stat().st_mtime_ns if csv_path.is_file() else 0)
    size = tuple(meta["size"])
    if not 0 <= k < len(pose["frame"]):
        raise ParameterError(f"frame {k} is out of range 0..{len(pose['frame']) - 1}")
    render = _with_tail(_creature(meta.get("creature", "fish"))[1], meta.get("tail", False))
    origin, _, alpha = render(_frame_pose(pose, k), meta["length"], size)
    full = np.zeros(size[::-1], np.float32)
    full[origin[1]:origin[1] + alpha.shape[0], origin[0]:origin[0] + alpha.shape[1]] = alpha
    return full
