"""Reading a Sequence JSON file (docs/file-formats.md "Sequence JSON"), the
input of ``vsprite render --sequence``: one sprite's frames, or several
sprites' (``vsprite animate`` with ``"sprites"``).

Positions are screen coordinates (x, y) with y down, in source-video pixels.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import FormatError


def read_sequence(path: str | os.PathLike) -> dict:
    """Read a Sequence JSON file (RULES.md "Sequence JSON").

    Returns
    -------
    dict with ``samples`` (K,) int64, ``positions`` (K, 2) float64 (x, y, screen
    px, y down), ``canvas`` (W, H) or None, ``fps`` float or None, ``path``
    (M, 2) float64 or None, ``sprites`` [(samples, positions), …] of a
    several-sprite sequence (``vsprite animate``; empty otherwise).
    """
    try:
        doc = json.loads(Path(path).read_text())
        frames = doc["frames"]
        samples, positions = _frames(frames)
        canvas = tuple(int(v) for v in doc["canvas"]) if "canvas" in doc else None
        fps = float(doc["fps"]) if "fps" in doc else None
        track = np.asarray(doc["path"], np.float64).reshape(-1, 2) if "path" in doc else None
        sprites = [_frames(s["frames"]) for s in doc.get("sprites", [])]
    except (KeyError, TypeError, ValueError, RecursionError) as exc:  # ValueError: also bad UTF-8
        raise FormatError(f"{path} is not a sequence file ({type(exc).__name__}: {str(exc)[:80]}); "
                          "make one with `vsprite path` or `vsprite steer`") from None
    if not frames or (canvas is not None and (len(canvas) != 2 or not all(2 <= v <= 8192 for v in canvas))) \
            or (fps is not None and not 0 < fps <= 1000) or (track is not None and not np.isfinite(track).all()):
        raise FormatError(f"{path} has no frames, a canvas outside 2..8192 px, a bad fps or a "
                          "non-finite path; make it with `vsprite path`")
    if any(len(s) != len(samples) for s, _ in sprites):
        raise FormatError(f"{path}: every sprite needs as many frames as the first")
    return {"samples": samples, "positions": positions, "canvas": canvas, "fps": fps, "path": track,
            "sprites": sprites, "edges": doc.get("edges")}


def _frames(frames: list) -> tuple[np.ndarray, np.ndarray]:
    """(K,) int64 samples and (K, 2) float64 positions of a Sequence JSON ``frames`` list."""
    samples = np.array([int(f["sample"]) for f in frames], np.int64)
    return samples, np.array([[float(f["x"]), float(f["y"])] for f in frames], np.float64).reshape(-1, 2)
