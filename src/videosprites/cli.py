"""The ``vsprite`` command: one subcommand per pipeline stage. Each subcommand
parses, calls the library, and reports; errors from the library become one line on
stderr and exit code 2."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable

from . import _outputs, _store
from ._options import FPS, MAX_FRAMES, MAX_SIDE, PORT, SEED, numbers, parse_size, real, whole
from .errors import DiskFullError, VideoSpritesError

_COMMANDS: list[tuple[str, str, Callable, Callable]] = []


def command(name: str, help: str, arguments: Callable[[argparse.ArgumentParser], None]):
    """Register ``fn(args) -> int`` as subcommand ``name``; ``arguments(parser)`` adds its options."""
    def register(fn):
        _COMMANDS.append((name, help, arguments, fn))
        return fn
    return register


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def _say(args, message: str) -> None:
    if not getattr(args, "quiet", False):
        print(message)


# ---------------------------------------------------------------- subcommands

# Each stage adds its subcommand here: an ``_x_args(p)`` function and a
# ``@command``-decorated ``_x(args) -> int`` of at most ~30 lines. Keep them in
# pipeline order.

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
    from .synth import pose_path, synthesize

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
    _extract_options(p)


def _extract_options(p: argparse.ArgumentParser) -> None:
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
    from .extraction.extract import extract, summary

    lib = extract(args.video, args.output, quiet=args.quiet, **_extract_kwargs(args))
    _say(args, f"{summary(lib)}; wrote {Path(args.output) / 'sprites.h5'} and "
         f"{Path(args.output) / 'out' / 'extract.png'}")
    return 0


def _extract_kwargs(args) -> dict:
    """extract()'s options from the parsed ``_extract_options``."""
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
    from .project.learn import features_stage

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
        from .project.learn import label_folder

        r = label_folder(args.folder, truth=args.truth, n_pairs=args.pairs, seed=args.seed)
        _say(args, f"wrote {r['written']} {r['source']} labels to {Path(args.folder) / 'labels.jsonl'}")
        _say_counts(args, r["labels"], r["skipped"])
        return 0
    from .web.labeller import LabelServer  # the web app: a person labels in the browser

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
    from .project.learn import train

    r = train(args.folder, C=args.C, threshold=args.threshold, fp_target=args.fp_target,
              coverage=args.coverage or None, fp_max=args.fp_max, k_best=args.k_best, seed=args.seed,
              quiet=args.quiet)
    _say_counts(args, r["labels"], r["skipped_lines"])
    from .similarity.operating import report_lines

    for line in report_lines(r, args.folder):
        _say(args, line)
    _say(args, f"wrote {Path(args.folder) / 'metric.json'}, transitions.h5, out/roc.png")
    return 0





def _render_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", help="project folder holding sprites.h5")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--sequence", help="Sequence JSON from `vsprite path` or `vsprite steer`")
    which.add_argument("--original", action="store_true", help="replay the samples at their recorded positions")
    p.add_argument("-o", "--output", required=True, help=".mp4, .webm (alpha), .mkv (FFV1, lossless), .gif, "
                   "or a folder of PNGs")
    p.add_argument("--background", default="plate", help="plate (default), none, #rrggbb or an image file")
    p.add_argument("--size", help="canvas WxH (default: the sequence's canvas or the source size)")
    p.add_argument("--overlay", action="store_true", help="draw the path and the achieved trajectory")
    p.add_argument("--fps", type=FPS, help="frame rate (default: the sequence's or the source's)")
    p.add_argument("--blend", type=whole(0, 60), help="cross-fade N frames after each jump (default 3 for "
                   "a --sequence, 0 for --original)")


@command("render", "composite sprites on a background to a video, GIF or PNG folder", _render_args)
def _render(args) -> int:
    from .project.render import render_project

    _outputs.check_video(args.output, inputs=(args.sequence,))
    from .render.blend import DEFAULT_BLEND

    size = parse_size(args.size) if args.size else None
    blend = args.blend if args.blend is not None else (DEFAULT_BLEND if args.sequence else 0)
    out = render_project(args.folder, args.output, sequence=args.sequence, background=args.background,
                         size=size, fps=args.fps, overlay=args.overlay, blend=blend, quiet=args.quiet)
    _say(args, f"wrote {out}")
    return 0


# -- path

def _path_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", help="project folder with sprites.h5 and transitions.h5")
    p.add_argument("--path", required=True, help='a .json ({"canvas": [W, H], "points": [[x, y], '
                   '...]}) or .svg file, or inline points "100,100 500,100 500,400" '
                   "(screen px, y down)")
    p.add_argument("-o", "--output", required=True, help="Sequence JSON to write (its figure "
                   "goes beside it, X.json → X.png)")
    p.add_argument("--beam", type=whole(1, 1_000_000), default=50_000, help="partial sequences kept per step "
                   "(default 50000, as in the paper)")
    p.add_argument("--w1", type=real(0, 1e6), help="cost per radian of heading error (default 2τ, τ = "
                   "the median positive transition cost T)")
    p.add_argument("--w2", type=real(0, 1e6), help="cost per px² of squared distance to the path "
                   "(default 64·τ / body length²: half a body length off costs 16τ a frame)")
    p.add_argument("--max-steps", type=whole(1, MAX_FRAMES), help="step limit (default 4 × path length / "
                   "median speed + 100)")
    p.add_argument("--merge", type=real(0, MAX_SIDE), default=2.0, help="merge partial sequences showing the "
                   "same sample within this many px (default 2; 0 = the paper's plain beam)")
    p.add_argument("--jump-cost", type=float, default=2.0, help="cost of each jump between "
                   "non-consecutive frames, in τ (default 2; higher: longer runs of footage)")
    p.add_argument("--revisit-cost", type=real(0, 1e6), default=6.0, help="cost of each frame that "
                   "shows a sample already shown in the last 2 s, in τ (default 6; 0 = off: cycles "
                   "of footage may repeat)")


@command("path", "follow a path of line segments by beam search (eq. 1, §3)", _path_args)
def _path(args) -> int:
    from .project.script import script_path
    from .motion.quality import naturalness_line

    _outputs.check_file(args.output, inputs=(args.path,))
    doc = script_path(args.folder, args.path, args.output, beam=args.beam, w1=args.w1, w2=args.w2,
                      max_steps=args.max_steps, merge=args.merge, jump_cost=args.jump_cost,
                      revisit_cost=args.revisit_cost, quiet=args.quiet)
    m = doc["measures"]
    _say(args, f"wrote {args.output}: {m['frames']} frames, cost {doc['search']['cost']:.3f}; "
               f"{Path(args.output).with_suffix('.png')}")
    _say(args, f"  deviation from the path: max {m['max_deviation_bl']:.3f}, mean "
               f"{m['mean_deviation_bl']:.3f} body lengths (body {m['body_length_px']:.1f} px)")
    _say(args, f"  heading error {m['heading_error_deg']:.1f}°; {m['non_natural']} non-natural "
               f"transitions, {100 * m['jump_visibility']:.0f} % of them visible; "
               f"{100 * m['progress']:.0f} % of the path covered")
    _say(args, naturalness_line(m))
    for warning in doc["warnings"]:
        print(f"vsprite path: warning: {warning}", file=sys.stderr)
    return 0


# -- animate (issue 15: the SCA 2002 optimiser)

def _animate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", help="project folder with sprites.h5 and transitions.h5")
    p.add_argument("--script", required=True, help="script JSON: {\"frames\": L, \"start\": [x, y], "
                   "\"terms\": [{\"type\": \"location\", \"at\": [x, y], \"from\": 0, \"to\": 120}, ...]}; "
                   "types path, location, direction, speed, avoid (docs/file-formats.md)")
    p.add_argument("-o", "--output", required=True, help="Sequence JSON to write (render it with "
                   "`vsprite render DIR --sequence OUT.json`)")
    p.add_argument("--time", type=real(0, 86_400), default=10.0, help="seconds of subsequence replacement "
                   "after the beam search (default 10)")
    p.add_argument("--beam", type=whole(1, 1_000_000), default=10_000, help="beam width of the start "
                   "(default 10000)")
    p.add_argument("--seed", type=SEED, default=0, help="random seed of the replacement moves")


@command("animate", "optimise a script of cost terms (path, location, direction, speed, avoid) by "
         "beam search then subsequence replacement (SCA 2002)", _animate_args)
def _animate(args) -> int:
    from .project.script import animate
    from .motion.quality import naturalness_line

    _outputs.check_file(args.output, inputs=(args.script,))
    doc = animate(args.folder, args.script, args.output, seconds=args.time, beam=args.beam, seed=args.seed,
                  quiet=args.quiet)
    s = doc["search"]
    if "sprites" in doc:
        _say(args, f"wrote {args.output}: {len(doc['sprites'])} sprites × {len(doc['frames'])} frames, cost "
                   f"{s['cost']:.2f}, alpha overlap in {doc['overlap']['frames']} frames")
    else:
        _say(args, f"wrote {args.output}: {len(doc['frames'])} frames, cost {s['beam_cost']:.2f} after the beam "
                   f"({s['beam_seconds']:.1f} s) → {s['cost']:.2f} after {s['accepted']} of {s['moves']} moves")
    _say(args, naturalness_line(doc["measures"]))
    for warning in doc["warnings"]:
        print(f"vsprite animate: warning: {warning}", file=sys.stderr)
    return 0


def _control_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("project", help="project folder with sprites.h5 and transitions.h5")
    p.add_argument("--directions", type=int, default=8, choices=(4, 8, 16),
                   help="compass directions (default 8)")
    p.add_argument("--w1", type=real(0, 1e6), help="weight of the angle cost per radian (default: 1.5 × the "
                   "median non-zero transition cost)")
    p.add_argument("--alpha", type=real(0, 1, low_open=True, high_open=True), default=0.97, help="discount α in (0, 1) (default 0.97)")
    p.add_argument("--lead-in", type=whole(0, 300), default=5,
                   help="response delay K: free transitions after a change of direction (default 5)")
    p.add_argument("--tol", type=real(0, 1, low_open=True), default=1e-9, help="relative change that ends value iteration")
    p.add_argument("--max-sweeps", type=whole(1, 1_000_000), default=10_000, help="sweep limit (default 10000)")


@command("control", "value tables for steering: compass directions with response delay (eq. 2, §4.1)",
         _control_args)
def _control(args) -> int:
    from .project.control import make_tables

    tables = make_tables(args.project, directions=args.directions, w1=args.w1, alpha=args.alpha,
                         lead_steps=args.lead_in, tol=args.tol, max_sweeps=args.max_sweeps,
                         quiet=args.quiet)
    sweeps = tables.info["sweeps"].values()
    _say(args, f"wrote {Path(args.project) / 'control.h5'}: {len(tables.directions)} directions × "
               f"{tables.lead_in + 1} vectors + the unconstrained table; value iteration converged "
               f"in {min(sweeps)}–{max(sweeps)} sweeps")
    return 0


def _steer_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("project", help="project folder with control.h5")
    p.add_argument("--commands", required=True,
                   help="script DIRECTION:FRAMES,… e.g. 'E:90,N:60,SW:120' ('-:30' = no command)")
    p.add_argument("-o", "--output", help="video to render (default DIR/out/steer.mp4); the sequence "
                   "JSON and measures go beside it as .json and .measures.json")
    p.add_argument("--sampling", choices=("greedy", "softmax"), default="greedy",
                   help="greedy: the cheapest next frame (default); softmax: draw the next frame "
                   "with probability ∝ exp(−cost / temperature)")
    p.add_argument("--temperature", type=real(0, 1e6, low_open=True), default=1.0, help="softmax temperature")
    p.add_argument("--seed", type=SEED, default=0, help="random seed for softmax sampling")
    p.add_argument("--start", type=whole(0, 2 ** 31 - 1), help="first sample (default: the cheapest)")
    p.add_argument("--revisit-cost", type=real(0, 1e6), default=6.0, help="cost of choosing a frame "
                   "shown in the last 2 s, in τ (default 6; 0 = off: the tables' policy may cycle)")


@command("steer", "render a scripted steering session and print its measures", _steer_args)
def _steer(args) -> int:
    import json

    from .motion.quality import naturalness_line
    from .project.control import render_session, steer

    out = Path(args.output) if args.output else Path(args.project) / "out" / "steer.mp4"
    _outputs.check_video(out)
    for side in (out.with_suffix(".json"), out.with_suffix(".measures.json")):
        _outputs.check_file(side)
    seq, measures = steer(args.project, args.commands, sampling=args.sampling,
                          temperature=args.temperature, seed=args.seed, start=args.start,
                          revisit_cost=args.revisit_cost)
    render_session(args.project, seq, out, quiet=args.quiet)
    _store.write_json(out.with_suffix(".json"), seq)
    _store.write_json(out.with_suffix(".measures.json"), measures)
    _say(args, f"wrote {out}, {out.with_suffix('.json')}\n{json.dumps(measures, indent=2)}")
    cos = measures["mean_cosine"]
    _say(args, f"  mean cosine {'n/a' if cos is None else f'{cos:.2f}'} from {measures['fixed_delay']} "
               f"frames after each change\n{naturalness_line(measures)}")
    for warning in seq["warnings"]:
        print(f"vsprite steer: warning: {warning}", file=sys.stderr)
    return 0


def _export_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("project", help="project folder with control.h5")
    p.add_argument("-o", "--output", help="bundle folder (default DIR/out/player)")


@command("export", "write the self-contained web player (open its index.html)", _export_args)
def _export(args) -> int:
    from .project.control import export_project

    index = export_project(args.project, args.output)
    _say(args, f"wrote {index.parent}/: open {index.resolve().as_uri()} in a browser "
               "(arrow keys / WASD steer, P follows the pointer)")
    return 0


def _play_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("project", help="project folder with control.h5")
    p.add_argument("--port", type=PORT, default=0, help="port on 127.0.0.1 (default: any free one)")
    p.add_argument("--no-browser", action="store_true", help="only print the URL")


@command("play", "export the web player to DIR/out/player and serve it on 127.0.0.1", _play_args)
def _play(args) -> int:
    import time
    import webbrowser

    from .project.control import export_project
    from .web.player import serve

    server = serve(Path(args.project) / "out" / "player", port=args.port)  # a busy port fails first
    try:
        index = export_project(args.project, None)
        url = f"http://127.0.0.1:{server.server_address[1]}/index.html"
        print(f"serving {index.parent} at {url} (Ctrl-C stops)", flush=True)
        if not args.no_browser:
            webbrowser.open(url)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        server.shutdown()
        server.server_close()
    return 0


# -- make (every stage with defaults on a user's video)

def _make_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("video", help="input video (anything FFmpeg reads)")
    p.add_argument("-o", "--output", required=True, help="project folder to make")
    _extract_options(p)


@command("make", "run the stages on a video: extract (with the extract options), then "
         "features, labels (rough estimator unless labels exist), train and control with defaults",
         _make_args)
def _make(args) -> int:
    from .project.pipeline import make

    from .motion.quality import naturalness_line
    from .motion.session import COMPASS_CHECK
    from .project.control import steer

    outputs = make(args.video, args.output, quiet=args.quiet, say=lambda line: _say(args, line),
                   **_extract_kwargs(args))
    made = ", ".join(str(p) for name, p in outputs.items() if name != "video")
    _say(args, f"made {made}")
    seq, m = steer(args.output, COMPASS_CHECK)
    _say(args, f"check, steering {COMPASS_CHECK}: mean cosine {m['mean_cosine']:.2f}\n{naturalness_line(m)}")
    for warning in seq["warnings"]:
        print(f"vsprite make: warning: {warning}", file=sys.stderr)
    return 0


# -- warmup (make runs it after pip install)

@command("warmup", "compile the numba kernels into their cache once (make runs it after the "
         "install), so that no later command compiles", lambda p: None)
def _warmup(args) -> int:
    from .warmup import warm_up

    _say(args, "compiling the numba kernels into their cache (once per install) ...")
    sys.stdout.flush()
    _say(args, f"done in {warm_up(main):.0f} s")
    return 0


# -- demo (last: it runs the stages above on the synthetic fish)

def _demo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", default="demo", help="project folder to make (default ./demo)")


@command("demo", "run the whole pipeline on the built-in synthetic fish", _demo_args)
def _demo(args) -> int:
    from .project.pipeline import demo

    outputs = demo(args.output, quiet=args.quiet)
    _say(args, f"demo outputs in {args.output}:")
    for name, path in outputs.items():
        _say(args, f"  {name:>16}: {path}")
    return 0


# ---------------------------------------------------------------- end of subcommands

def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vsprite", description="Video sprites: extract, learn, script and "
                     "control an animated character from a video (Schödl & Essa, NIPS 2000).")
    from . import __version__
    parser.add_argument("--version", action="version", version=f"videosprites {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, help_, arguments, fn in _COMMANDS:
        p = sub.add_parser(name, help=help_, description=help_)
        arguments(p)
        p.add_argument("-q", "--quiet", action="store_true", help="no progress bars or messages")
        p.set_defaults(func=fn)
    return parser


def _failure(exc: BaseException) -> str | None:
    """The one-line message of an error the user can act on, else None."""
    if isinstance(exc, VideoSpritesError):
        return str(exc)
    if isinstance(exc, OSError) and _store.is_disk_full(exc):
        return _store.disk_full_message(Path(exc.filename or "."))
    if isinstance(exc, OSError):
        return f"{exc.strerror or exc} ({exc.filename or ''})"
    if isinstance(exc, MemoryError):
        return "not enough memory for this input; try smaller options (nothing was changed)"
    return None


def _quiet_hdf5_disk_full() -> None:
    """Drop the disk-full errors HDF5 objects raise again while being freed
    after a failed write (Cython prints them through ``sys.excepthook`` and
    ``sys.unraisablehook``); the command reports the full disk in one line."""
    def unraisable(u, hook=sys.__unraisablehook__):
        if not _store.is_disk_full(u.exc_value):
            hook(u)

    def excepthook(kind, value, tb, hook=sys.__excepthook__):
        if not _store.is_disk_full(value):
            hook(kind, value, tb)
    sys.unraisablehook, sys.excepthook = unraisable, excepthook


def _terminate_cleanly(signum, frame) -> None:
    """SIGTERM unwinds like an error: every temp file being written is deleted."""
    raise SystemExit(128 + signum)


def _one_line_warnings(command: str) -> None:
    """Python warnings (a skipped torn label line, a library's deprecation) print
    as one line in the CLI's own form, not as file:line plus the source line."""
    import warnings

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"vsprite {command}: warning: {message}", file=file or sys.stderr)

    warnings.showwarning = show


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _quiet_hdf5_disk_full()
    _one_line_warnings(args.command)
    if argv is None:  # the `vsprite` command itself, not a caller's process
        import signal

        signal.signal(signal.SIGTERM, _terminate_cleanly)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"vsprite {args.command}: interrupted", file=sys.stderr)
        return 130
    except (VideoSpritesError, OSError, MemoryError) as exc:
        print(f"vsprite {args.command}: error: {_failure(exc)}", file=sys.stderr)
        if argv is None and (isinstance(exc, DiskFullError) or _store.is_disk_full(exc)):
            _exit_now(2)
        return 2


def _exit_now(code: int) -> None:
    """Leave without Python's shutdown: after a write failed inside HDF5 on a
    full disk, HDF5's own clean-up at exit would crash the interpreter (the
    message is printed and every temp file is already gone)."""
    import os

    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
