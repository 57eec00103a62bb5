"""Rendering throughput: frames per second of compositing a sprite sequence (at
sub-pixel positions) on the plate, alone and with H.264 encoding, against a naive
reference that composites every frame full-size in float64 (a full-frame sprite
layer, then "over" on the whole canvas).

The library is extracted once from a synthetic fish clip into
``/tmp/vsprites-bench/render``."""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from videosprites.extraction.extract import extract
from videosprites.library import SpriteLibrary
from videosprites.render.compose import MP4_CRF, _Stage, make_background, render_sequence
from videosprites.synth import synthesize
from videosprites.video import VideoWriter

from ._harness import in_child, median_time, row

CACHE = Path("/tmp/vsprites-bench/render")


def fish_library(frames: int):
    """The cached synthetic-fish project (320×240), extracted when missing."""
    folder = CACHE / str(frames)
    if not (folder / "sprites.h5").is_file():
        synthesize(folder / "fish.mp4", frames=frames, seed=1)
        extract(folder / "fish.mp4", folder)
    return SpriteLibrary.load(folder / "sprites.h5", stack=False)


def naive_frame(plate: np.ndarray, crop: np.ndarray, x: float, y: float) -> np.ndarray:
    """Reference: (H, W, 3) float64 plate, crop at top-left (x, y) → (H, W, 3) uint8,
    composited on full-frame float64 layers."""
    h, w = crop.shape[:2]
    p = crop.astype(np.float64) / 255
    p[..., :3] *= p[..., 3:]
    layer = np.zeros((plate.shape[0] + h + 2, plate.shape[1] + w + 2, 4))
    ix, iy = math.floor(x), math.floor(y)
    fx, fy = x - ix, y - iy
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            layer[iy + dy + h:iy + dy + 2 * h, ix + dx + w:ix + dx + 2 * w] += wy * wx * p
    layer = layer[h:h + plate.shape[0], w:w + plate.shape[1]]
    out = layer[..., :3] + plate * (1 - layer[..., 3:])
    return np.rint(out * 255).astype(np.uint8)


def _sequence(lib, size):
    """Every sample in order, centred on the canvas's share of its path, offset
    by a third of a pixel so that every frame takes the sub-pixel path."""
    shift = (np.asarray(size) - [lib.background.shape[1], lib.background.shape[0]]) / 2
    return np.arange(lib.n), lib.position + shift + 1 / 3


def ours_frames(lib, size) -> int:
    samples, positions = _sequence(lib, size)
    stage = _Stage(make_background("plate", lib, size), None)
    corner = positions - (lib.position - lib.crop_origin)
    for i in samples:
        stage.frame(lib.crop(int(i)), *corner[i])
    return len(samples)


def naive_frames(lib, size) -> int:
    samples, positions = _sequence(lib, size)
    plate = make_background("plate", lib, size)[..., :3].astype(np.float64)
    corner = positions - (lib.position - lib.crop_origin)
    for i in samples:
        naive_frame(plate, lib.crop(int(i)), *corner[i])
    return len(samples)


def _ours_video(lib, size, out: Path) -> None:
    render_sequence(lib, *_sequence(lib, size), out, size=size)


def _naive_video(lib, size, out: Path) -> None:
    samples, positions = _sequence(lib, size)
    plate = make_background("plate", lib, size)[..., :3].astype(np.float64)
    corner = positions - (lib.position - lib.crop_origin)
    with VideoWriter(out, fps=lib.fps, width=size[0], height=size[1], crf=MP4_CRF) as video:
        for i in samples:
            video.write(naive_frame(plate, lib.crop(int(i)), *corner[i]))


def video_seconds(frames: int, size: tuple[int, int], which: str, repeat: int) -> float:
    """Median seconds of ``repeat`` renders to MP4 by ``which`` ("ours" or
    "naive"), the library loaded beforehand (run in a fresh process)."""
    lib = fish_library(frames)
    job = {"ours": _ours_video, "naive": _naive_video}[which]
    with tempfile.TemporaryDirectory() as tmp:
        return median_time(lambda: job(lib, size, Path(tmp) / "out.mp4"), repeat=repeat)[0]


def _rate(n: int, seconds: float) -> str:
    return f"{n / seconds:,.0f} frames/s"


def run(quick: bool) -> list[dict]:
    frames = 60 if quick else 300
    repeat = 1 if quick else 3
    lib = fish_library(frames)
    rows = []
    for size in ((320, 240), (640, 480)):
        label = f"{frames}-frame synthetic fish, {size[0]}×{size[1]}"
        t_ours, _ = median_time(lambda: ours_frames(lib, size), repeat=repeat, warmup=1)
        t_ref, _ = median_time(lambda: naive_frames(lib, size), repeat=repeat)
        rows.append(row("render", f"composite only, {label}", _rate(lib.n, t_ours),
                        _rate(lib.n, t_ref), f"{t_ref / t_ours:.1f}×",
                        notes="sub-pixel positions; reference: full-frame float64 layers"))
        t_vid, _, peak = in_child("benchmarks.bench_render:video_seconds", frames=frames, size=size,
                                  which="ours", repeat=repeat)
        t_nvid, _, _ = in_child("benchmarks.bench_render:video_seconds", frames=frames, size=size,
                                which="naive", repeat=repeat)
        rows.append(row("render", f"composite + H.264 (CRF 10) to .mp4, {label}", _rate(lib.n, t_vid),
                        _rate(lib.n, t_nvid), f"{t_nvid / t_vid:.1f}×", peak_mem=peak,
                        notes="median of repeats in a fresh process each; peak RSS includes the loaded library"))
    return rows
