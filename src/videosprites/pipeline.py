"""Whole-pipeline runs: ``make`` (every stage with defaults on a user's video) and
``demo`` (the same on the built-in synthetic creature)."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

# ---------------------------------------------------------------- demo
# ``demo`` runs DEMO_STEPS in order. Each step takes (folder, outputs so far,
# quiet=...) and returns the paths it made as {name: Path}; a later stage adds its
# step as one function and one entry in the list.

Outputs = dict[str, Path]

#: Frames of the demo's synthetic clip.
DEMO_FRAMES = 600


def _demo_synth(folder: Path, done: Outputs, *, quiet: bool) -> Outputs:
    from .synth import synthesize

    video = folder / "fish.mp4"
    return {"video": video, "pose": synthesize(video, frames=DEMO_FRAMES, quiet=quiet)}


def _demo_extract(folder: Path, done: Outputs, *, quiet: bool) -> Outputs:
    from .extract import extract

    extract(done["video"], folder, quiet=quiet)
    return {"sprites": folder / "sprites.h5", "extract figure": folder / "out" / "extract.png"}


def _demo_original(folder: Path, done: Outputs, *, quiet: bool) -> Outputs:
    from .render import render_project

    return {"replay": render_project(folder, folder / "out" / "original.mp4", quiet=quiet)}


DEMO_STEPS: list[Callable[..., Outputs]] = [
    _demo_synth,
    _demo_extract,
    _demo_original,
]


def demo(out_dir: str | os.PathLike = "demo", *, quiet: bool = True) -> Outputs:
    """Run the pipeline on the built-in synthetic fish in ``out_dir``: synth →
    extract → render the original replay (→ the later stages in ``DEMO_STEPS``).

    Returns
    -------
    {name: Path} of every output, in the order made.
    """
    folder = Path(out_dir)
    done: Outputs = {}
    for step in DEMO_STEPS:
        done.update(step(folder, done, quiet=quiet))
    return done
