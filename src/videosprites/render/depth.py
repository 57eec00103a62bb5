"""Several sprites in one video, composited in depth order: at each frame the
sprite whose centroid is higher on screen (smaller y, farther from a camera
looking down at a slant) is drawn first, the lower one over it.

Positions are screen coordinates (x, y) with y down, in source-video pixels.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._progress import bar
from ..library import SpriteLibrary
from ..video import VideoWriter
from .compose import MP4_CRF, _check_samples, check_output, composite, make_background, source_size, to_rgba8


def depth_order(positions: list[np.ndarray], k: int) -> list[int]:
    """Sprite indices at frame ``k`` in drawing order (smallest y first; ties by index)."""
    return sorted(range(len(positions)), key=lambda s: (positions[s][k, 1], s))


def render_sprites(lib: SpriteLibrary, samples: list[np.ndarray], positions: list[np.ndarray],
                   out_path: str | os.PathLike, *, background: str = "plate", size=None, fps=None,
                   quiet: bool = True) -> Path:
    """Render S sprite sequences of ``lib`` over one background.

    Parameters
    ----------
    samples : S arrays (L,) int, the sample each sprite shows per frame.
    positions : S arrays (L, 2) float64, where each sprite's centroid is drawn.
    out_path, background, size, fps : as :func:`videosprites.render.compose.render_sequence`.
    """
    out_path = check_output(out_path)
    samples, positions = zip(*(_check_samples(lib, s, p) for s, p in zip(samples, positions)))
    size = tuple(size) if size is not None else source_size(lib)
    base = make_background(background, lib, size)
    with VideoWriter(out_path, fps=fps or lib.fps, width=size[0], height=size[1], crf=MP4_CRF) as out:
        for k in bar(range(len(samples[0])), desc="render", unit="frame", quiet=quiet):
            canvas = base.copy()
            for s in depth_order(positions, k):
                i = int(samples[s][k])
                x, y = positions[s][k] - lib.centroid_in_crop(i)
                composite(canvas, lib.crop(i), x, y)
            out.write(to_rgba8(canvas))
    return out_path
