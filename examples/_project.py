"""Shared by the examples: build a small project folder from the built-in
synthetic fish, the same stages as ``vsprite demo`` with smaller settings.

    synth → extract → features → ground-truth labels → train

The ground-truth labels stand in for a person clicking in ``vsprite label``; on
your own footage use the labeller or the rough estimator
(``vsprite label DIR --estimate``) instead.
"""
from __future__ import annotations

import sys
from pathlib import Path

import videosprites as vs

#: Frames of the synthetic clip: enough samples to follow a path and steer,
#: few enough that the whole build takes seconds.
FRAMES = 500


def build(folder: str | Path, *, seed: int = 0) -> vs.SpriteLibrary:
    """Make ``folder/sprites.h5``, ``features.h5``, ``labels.jsonl``,
    ``metric.json`` and ``transitions.h5``; returns the sprite library."""
    folder = Path(folder)
    video = folder / "fish.mp4"
    pose_csv = vs.synthesize(video, frames=FRAMES, seed=seed)          # video + true pose
    lib = vs.extract(video, folder)                                     # sprites.h5, out/extract.png
    vs.compute_features(folder)                                         # features.h5: (6, N, N) + L2
    labels = vs.truth_labels(lib, vs.load_pose(pose_csv), seed=seed)    # label 1 = acceptable i→j
    vs.LabelStore(folder / "labels.jsonl", n=lib.n).extend(labels)      # appended, fsynced
    report = vs.train(folder)                                           # metric.json, transitions.h5
    held, graph = report["held_out"]["learned"], report["graph"]
    print(f"{lib.n} sprites; held-out ROC AUC {held['auc']:.3f}, false positives "
          f"{100 * held['fp_rate']:.1f} %; graph {graph['samples_kept']} samples, {graph['edges']} transitions")
    return lib


def ensure(folder: str | Path) -> Path:
    """``folder`` with a trained project in it: an existing one (``transitions.h5``),
    else a new one built here; a folder with other sprites but no
    ``transitions.h5`` is left alone (exit with a message)."""
    folder = Path(folder)
    if (folder / "transitions.h5").is_file():
        return folder
    if (folder / "sprites.h5").is_file():
        sys.exit(f"{folder} has sprites.h5 but no transitions.h5: run `vsprite train {folder}` "
                 "first, or give an empty folder")
    build(folder)
    return folder


def folder_argument(default: str) -> Path:
    """The project folder: the first command-line argument, else ``default``."""
    return Path(sys.argv[1] if len(sys.argv) > 1 else default)
