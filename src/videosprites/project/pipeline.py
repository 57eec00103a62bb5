"""Whole-pipeline runs: ``make`` (every stage with defaults on a user's video) and
``demo`` (the same on the built-in synthetic creature)."""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Callable

# ---------------------------------------------------------------- demo
# ``demo`` runs DEMO_STEPS in order. Each step takes (folder, outputs so far,
# quiet=...) and returns the paths it made as {name: Path}; a later stage adds its
# step as one function and one entry in the list.

Outputs = dict[str, Path]
#: Receives one summary line per stage (``make``'s ``say``); the default drops it.
Say = Callable[[str], None]


def _silent(line: str) -> None:
    """The default ``say``: the library prints nothing itself."""

#: Frames of the demo's synthetic clip.
DEMO_FRAMES = 600


def _demo_synth(folder: Path, done: Outputs, *, quiet: bool) -> Outputs:
    from ..synth import synthesize

    video = folder / "fish.mp4"
    return {"video": video, "pose": synthesize(video, frames=DEMO_FRAMES, quiet=quiet)}


def _demo_extract(folder: Path, done: Outputs, *, quiet: bool, say: Say = _silent, **options) -> Outputs:
    from ..extraction.extract import extract

    lib = extract(done["video"], folder, quiet=quiet, **options)
    say(f"extract: {lib.n} samples from {lib.source['frames']} frames in {len(set(lib.run.tolist()))} run(s)")
    return {"sprites": folder / "sprites.h5", "extract figure": folder / "out" / "extract.png"}


def _demo_original(folder: Path, done: Outputs, *, quiet: bool) -> Outputs:
    from .render import render_project

    return {"replay": render_project(folder, folder / "out" / "original.mp4", quiet=quiet)}


def _step_features(folder: Path, done: Outputs, *, quiet: bool, say: Say = _silent) -> Outputs:
    from .learn import features_stage  # dense features.h5, or candidates.h5 above 4000 samples

    path = features_stage(folder, quiet=quiet)
    say(f"features: {path.name} ({'all pairs' if path.name == 'features.h5' else 'candidate pairs only'})")
    return {"features": path}


def _demo_truth(folder: Path, done: Outputs, *, quiet: bool) -> Outputs:
    """Labels from the synthetic fish's true pose instead of a person."""
    from .learn import label_folder

    label_folder(folder, truth=done["pose"])
    return {"labels": folder / "labels.jsonl"}


def _make_estimate(folder: Path, done: Outputs, *, quiet: bool, say: Say = _silent) -> Outputs:
    """Rough-estimator labels, unless the folder has labels (a person's) already."""
    from ..similarity.labels import LabelStore
    from .learn import label_folder

    path = folder / "labels.jsonl"
    if path.exists():
        counts = LabelStore(path).read().counts()
        verb = "kept the existing"
    else:
        counts = label_folder(folder)["labels"]
        verb = "made"
    say(f"labels: {verb} " + "; ".join(f"{c['1']} acceptable + {c['0']} unacceptable by {source}"
                                      for source, c in counts.items()))
    return {"labels": path}


def _step_train(folder: Path, done: Outputs, *, quiet: bool, say: Say = _silent) -> Outputs:
    from .learn import train
    from ..similarity.operating import coverage_warning, summary_line

    report = train(folder, quiet=quiet)
    say("train: " + summary_line(report))
    warning = coverage_warning(report, folder)
    if warning:
        say(warning)
    return {"metric": folder / "metric.json", "transitions": folder / "transitions.h5",
            "ROC figure": folder / "out" / "roc.png"}


#: Beam width of the demo's path (the paper's 50,000 takes minutes on 2 cores).
DEMO_BEAM = 20_000


def _demo_path(folder: Path, done: Outputs, *, quiet: bool) -> Outputs:
    """A figure-eight path followed by beam search (§3), rendered with its overlay."""
    from .._store import write_json
    from .script import script_path
    from ..library import SpriteLibrary
    from ..motion.path import figure_eight
    from ..render.compose import source_size
    from ..render.ease import DEFAULT_EASE
    from .render import render_project

    canvas = source_size(SpriteLibrary.load(folder / "sprites.h5", stack=False))
    spec, seq = folder / "out" / "figure8.json", folder / "out" / "path.json"
    write_json(spec, {"canvas": list(canvas), "points": figure_eight(canvas).tolist()})
    script_path(folder, spec, seq, beam=DEMO_BEAM, quiet=quiet)
    video = render_project(folder, folder / "out" / "path.mp4", sequence=seq, overlay=True, ease=DEFAULT_EASE,
                           quiet=quiet)
    return {"path (figure-eight)": spec, "path sequence": seq, "path figure": folder / "out" / "path.png",
            "path video": video}


def _step_control(folder: Path, done: Outputs, *, quiet: bool, say: Say = _silent) -> Outputs:
    from .control import make_tables

    sweeps = make_tables(folder, quiet=quiet).info["sweeps"].values()
    say(f"control: value tables converged in {min(sweeps)}–{max(sweeps)} sweeps")
    return {"control tables": folder / "control.h5"}


def _demo_player(folder: Path, done: Outputs, *, quiet: bool) -> Outputs:
    """The web player: open its index.html from disk, or run ``vsprite play DIR``."""
    from .control import export_project

    return {"web player (open in a browser, or `vsprite play DIR`)": export_project(folder)}


DEMO_STEPS: list[Callable[..., Outputs]] = [
    _demo_synth,
    _demo_extract,
    _demo_original,
    _step_features,
    _demo_truth,
    _step_train,
    _demo_path,
    _step_control,
    _demo_player,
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


# ---------------------------------------------------------------- make

MAKE_STEPS: list[Callable[..., Outputs]] = [_step_features, _make_estimate, _step_train, _step_control]


def make(video: str | os.PathLike, out_dir: str | os.PathLike, *, quiet: bool = True,
         say: Say = _silent, **extract_options) -> Outputs:
    """Run every stage on a user's video into ``out_dir``: extract (with
    ``extract_options``, e.g. ``ignore=(0, 0, 640, 45)``; see
    :func:`videosprites.extraction.extract.extract`) → features → rough-estimator labels
    (unless ``labels.jsonl`` exists) → train → control tables, each with defaults.
    ``say`` receives each stage's one-line summary (samples, labels, held-out
    AUC and against which labels, samples the graph keeps, table sweeps), then
    ``stages: extract 20.1 s, features 3.2 s, estimate ..., train ..., control ...``:
    each stage's wall time, and ``stages CPU: ...``: each stage's CPU time (user +
    system, all threads of the process), the steadier measure on a shared machine.

    Returns
    -------
    {name: Path} of every output, in the order made.
    """
    folder = Path(out_dir)
    done: Outputs = {"video": Path(video)}
    seconds, cpu = {}, {}   # by the last word of each step's name: extract, features, estimate, train, control
    for step in [_demo_extract, *MAKE_STEPS]:
        start, start_cpu = time.perf_counter(), time.process_time()
        options = extract_options if step is _demo_extract else {}
        done.update(step(folder, done, quiet=quiet, say=say, **options))
        name = step.__name__.split("_")[-1]
        seconds[name], cpu[name] = time.perf_counter() - start, time.process_time() - start_cpu
    for title, took in (("stages", seconds), ("stages CPU", cpu)):
        say(f"{title}: " + ", ".join(f"{name} {t:.1f} s" for name, t in took.items()))
    return done
