"""Synthetic clips with exact ground truth: a procedurally animated creature
(:mod:`.fish`, :mod:`.legged`) seen from above on a textured static background,
with the harder scenes of :mod:`.scene`.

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

from .._progress import bar
from .._store import atomic_path
from ..errors import InputError, ParameterError
from ..video import VideoWriter
from . import fish, legged, scene
from .body import SUPERSAMPLE, centroid, frame_pose

COLUMNS = ("frame", "x", "y", "heading", "speed", "phase", "cx", "cy", "vx", "vy",
           "amplitude", "bend")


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


#: ``vsprite synth --creature``: the creatures and their modules.
CREATURES = ("fish", "legged")


def _creature(name: str):
    """(pose function, renderer) of creature ``name`` (:data:`CREATURES`)."""
    if name == "fish":
        return fish.pose, fish.render_fish
    if name == "legged":
        return legged.pose, legged.render_legged
    raise ParameterError(f"--creature must be one of {', '.join(CREATURES)}, got {name!r}")


def _with_tail(render, tail: bool):
    """The first creature's renderer, with the thin faint tail of
    :mod:`.scene` under it when ``tail``."""
    if not tail:
        return render
    def both(pose: dict, length: float, size: tuple[int, int]):
        return scene.over(render(pose, length, size), scene.tail(pose, length, size, SUPERSAMPLE))
    return both


def _second_base(plate: np.ndarray, second: dict | None, k: int, length: float, size: tuple[int, int],
                 render) -> np.ndarray:
    """The plate with the second creature of :mod:`.scene` drawn on it
    (float (H, W, 3) in [0, 1]), or the plate itself without one."""
    if second is None:
        return plate
    origin, premult, alpha = render(frame_pose(second, k), scene.SECOND_SCALE * length, size)
    tinted = (1 - scene.SECOND_TINT) * premult + scene.SECOND_TINT * alpha[..., None] * scene.SECOND_COLOUR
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
    creature : ``"fish"`` (:mod:`.fish`) or ``"legged"`` (:mod:`.legged`).
    second : draw a second, smaller grey-blue creature under the first that
        crosses and touches it (its pose: ``<stem>.second.pose.csv``).
    tail : give the first creature a thin faint tail (part of its true alpha).
    drift : lighting drift: the gain falls from 1 to 1 − ``drift`` over the
        video, with an offset flicker (:func:`.scene.light`).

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
        other = scene.second_pose(pose, length)
    plate = background(size, seed).astype(np.float32) / 255
    cx, cy = np.empty(frames), np.empty(frames)
    with VideoWriter(video_path, fps=fps, width=size[0], height=size[1], crf=10) as out:
        for k in bar(range(frames), desc="synth", unit="frame", quiet=quiet):
            origin, premult, alpha = first(frame_pose(pose, k), length, size)
            cx[k], cy[k] = centroid(origin, alpha)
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
    n = len(other["x"])
    cen = np.array([centroid(*render(frame_pose(other, k), scene.SECOND_SCALE * length, size)[::2]) for k in range(n)])
    other = dict(other, cx=cen[:, 0], cy=cen[:, 1], vx=np.gradient(cen[:, 0]), vy=np.gradient(cen[:, 1]),
                 frame=np.arange(n))
    _write_csv(pose_path(video_path, "second"), other, dict(meta, length=scene.SECOND_SCALE * length))


def _lit(image: np.ndarray, drift: float, frames: int, k: int) -> np.ndarray:
    """(H, W, 3) uint8 of the float image under frame ``k``'s light (:func:`.scene.light`)."""
    if drift:
        g, o = scene.light(drift, frames, k)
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
    origin, _, alpha = render(frame_pose(pose, k), meta["length"], size)
    full = np.zeros(size[::-1], np.float32)
    full[origin[1]:origin[1] + alpha.shape[0], origin[0]:origin[0] + alpha.shape[1]] = alpha
    return full
