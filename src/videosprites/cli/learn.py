"""The ``vsprite`` subcommands that make and learn a project: ``synth``,
``extract``, ``features``, ``label``, ``train``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import _outputs
from .._options import FPS, MAX_FRAMES, PORT, SEED, numbers, parse_size, real, whole
from .registry import command, say as _say


def _synth_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", required=True, help="video to write (.mp4, .webm, .gif or folder)")
    p.add_argument("--frames", type=whole(1, MAX_FRAMES), default=600, help="number of frames (default 600)")
    p.add_argument("--size", default="320x240", help="WxH in pixels (default 320x240)")
    p.add_argument("--fps", type=FPS, default=30.0, help="frame rate (default 30)")
    p.add_argument("--seed", type=SEED, default=0, help="random seed (default 0)")
    p.add_argument("--creature", choices=("fish", "legged"), default="fish",
                   help="fish (default) or legged: a six-legged beetle that walks, stops and turns")
    p.add_argument("--second", action="store_true",
                   help="add a smaller grey-blue creature that crosses and touches the first")
    p.add_argument("--tail", action="store_true", help="give the creature a thin faint tail")
    p.add_argument("--drift", type=real(0, 1), default=0.0,
                   help="lighting drift: gain lost by the last frame, 0 to 1 (default 0)")


@command("synth", "write the synthetic fish video and its ground-truth pose CSV", _synth_args)
def _synth(args) -> int:
    from ..synth import pose_path, synthesize

    _outputs.check_video(args.output)
    _outputs.check_file(pose_path(args.output))
    csv = synthesize(args.output, frames=args.frames, size=parse_size(args.size), fps=args.fps,
                     seed=args.seed, quiet=args.quiet, creature=args.creature, second=args.second,
                     tail=args.tail, drift=args.drift)
    _say(args, f"wrote {args.output} and {csv}")
    return 0

# -- extract

def _extract_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("video", help="video file (anything FFmpeg reads)")
    p.add_argument("-o", "--output", required=True, help="project folder to write sprites.h5 into")
    extract_options(p)


def extract_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--background", help="'median' (default: temporal median) or a plate image file")
    p.add_argument("--key", help="chroma key instead of a plate: blue, green or #rrggbb")
    p.add_argument("--threshold", type=real(0, 255, low_open=True), help="foreground difference in grey levels "
                   "(default: from the noise and the object's contrast)")
    p.add_argument("--pick", help="X,Y: follow the object nearest this point instead of the largest")
    p.add_argument("--ignore", help="x0,y0,x1,y1: region never taken as foreground")
    p.add_argument("--canvas", type=whole(8, 512), default=64, help="analysis canvas side in px (default 64)")
    p.add_argument("--keep-flagged", action="store_true", help="let flagged samples (merged, partial, "
                   "at the border, odd area or shape) into features and the graph")
    p.add_argument("--symmetry", choices=("none", "mirror", "topdown"), default="none",
                   help="add symmetric variants of every sample: mirror (flipped, for side views) or "
                   "topdown (the 8 rotations and flips, for footage filmed from above); default none")


@command("extract", "cut the moving object out of a video into sprites.h5 (soft alpha, "
         "position, velocity)", _extract_args)
def _extract(args) -> int:
    from ..extraction.extract import extract, summary

    lib = extract(args.video, args.output, quiet=args.quiet, **extract_kwargs(args))
    _say(args, f"{summary(lib)}; wrote {Path(args.output) / 'sprites.h5'} and "
         f"{Path(args.output) / 'out' / 'extract.png'}")
    return 0


def extract_kwargs(args) -> dict:
    """extract()'s options from the parsed ``extract_options``."""
    return dict(background=args.background, key=args.key, threshold=args.threshold,
                pick=numbers(args.pick, name="--pick", count=2, form="X,Y"),
                ignore=numbers(args.ignore, name="--ignore", count=4, form="x0,y0,x1,y1"),
                canvas=args.canvas, keep_flagged=args.keep_flagged, symmetry=args.symmetry)

# (other stages' subcommands go between synth and render, in pipeline order)

# -- features

def _features_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", help="project folder holding sprites.h5")
    p.add_argument("--block", type=whole(1, 1 << 20), help="samples per resumable block (default 256 dense, "
                   "2048 candidates, 512 with --dask)")
    p.add_argument("--l2-filter", type=whole(0, 100), default=0, metavar="M", help="dynamics filter "
                   "half-width of the L2 baseline, binomial weights (default 0: none)")
    how = p.add_mutually_exclusive_group()  # issue 6: candidate pruning for large libraries
    how.add_argument("--candidates", type=whole(1, 100_000), metavar="K", help="exact features of the K most "
                     "promising transitions per sample only, into candidates.h5 (default above "
                     "4000 samples; K = N/16 within 50…300)")
    how.add_argument("--dense", action="store_true", help="all N² pairs into features.h5 whatever N")
    p.add_argument("--dask", metavar="ADDRESS", help="compute candidate blocks on a Dask cluster: "
                   "tcp://HOST:PORT or local:N (needs pip install videosprites[dask])")


@command("features", "compute the six pair features and the L2 baseline into features.h5, or of "
         "candidate transitions into candidates.h5 (resumes an interrupted run)", _features_args)
def _features(args) -> int:
    from ..project.learn import features_stage

    path = features_stage(args.folder, candidates=args.candidates, dense=args.dense, dask=args.dask,
                          block=args.block, l2_filter=args.l2_filter, quiet=args.quiet)
    _say(args, f"wrote {path}")
    return 0

# -- label (machine labels: --truth / --estimate; the web app's server mode is added below)

def _label_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", help="project folder holding sprites.h5 (and features.h5)")
    how = p.add_mutually_exclusive_group()
    how.add_argument("--truth", metavar="POSE.csv", help="label from the ground-truth pose CSV "
                     "of `vsprite synth` instead of a person")
    how.add_argument("--estimate", action="store_true", help="label with the rough estimator "
                     "(thresholds on L2 and velocity angle) instead of a person")
    p.add_argument("--pairs", type=whole(1, 10_000_000), default=6000, help="labels to write with --truth or "
                   "--estimate, up to half acceptable (default 6000)")
    p.add_argument("--seed", type=SEED, default=0, help="random seed for choosing pairs (default 0)")
    p.add_argument("--port", type=PORT, default=8765, help="web app port on 127.0.0.1 "
                   "(default 8765; 0 = any free port)")
    p.add_argument("--no-browser", action="store_true", help="do not open the web app in a browser")


def _say_counts(args, counts: dict, skipped: int) -> None:
    for source, c in counts.items():
        _say(args, f"  {source}: {c['1']} acceptable, {c['0']} unacceptable")
    if skipped:
        _say(args, f"  {skipped} bad line(s) in labels.jsonl skipped")


@command("label", "label candidate transitions (web app, or --truth / --estimate)", _label_args)
def _label(args) -> int:
    if args.truth or args.estimate:
        from ..project.learn import label_folder

        r = label_folder(args.folder, truth=args.truth, n_pairs=args.pairs, seed=args.seed)
        _say(args, f"wrote {r['written']} {r['source']} labels to {Path(args.folder) / 'labels.jsonl'}")
        _say_counts(args, r["labels"], r["skipped"])
        return 0
    from ..web.labeller import LabelServer  # the web app: a person labels in the browser

    with LabelServer(args.folder, port=args.port, seed=args.seed) as server:
        _say(args, f"labelling {args.folder} at {server.url} (keys y/n/u/s; Ctrl-C to stop)")
        sys.stdout.flush()
        if not args.no_browser:
            import webbrowser

            webbrowser.open(server.url)
        server.serve_forever()
    return 0


# -- train

def _train_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", help="project folder holding sprites.h5, features.h5, labels.jsonl")
    p.add_argument("--k-best", type=whole(1, 1_000_000), help="keep at most K cheapest transitions per sample "
                   "(plus its natural successor; default: all accepted)")
    p.add_argument("--threshold", type=real(-1000, 1000), default=0.0, help="lowest decision threshold of the "
                   "operating point (default 0; higher accepts fewer transitions)")
    p.add_argument("--fp-target", type=real(0, 1), default=0.01, help="raise the threshold until at most "
                   "this share of the bad training transitions is accepted (default 0.01)")
    p.add_argument("--coverage", type=real(0, 1), default=0.9, help="then lower the threshold until the graph "
                   "keeps this share of the samples alive, 0 to switch off (default 0.9)")
    p.add_argument("--fp-max", type=real(0, 1), default=0.25, help="but never accept more than this share of "
                   "the bad training transitions (default 0.25)")
    p.add_argument("--C", type=real(0, 1e6, low_open=True), default=1.0, help="inverse regularisation (default 1)")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the held-out split (default 0)")


@command("train", "fit the transition classifier and write metric.json, transitions.h5", _train_args)
def _train(args) -> int:
    from ..project.learn import train

    r = train(args.folder, C=args.C, threshold=args.threshold, fp_target=args.fp_target,
              coverage=args.coverage or None, fp_max=args.fp_max, k_best=args.k_best, seed=args.seed,
              quiet=args.quiet)
    _say_counts(args, r["labels"], r["skipped_lines"])
    from ..similarity.operating import report_lines

    for line in report_lines(r, args.folder):
        _say(args, line)
    _say(args, f"wrote {Path(args.folder) / 'metric.json'}, transitions.h5, out/roc.png")
    return 0
