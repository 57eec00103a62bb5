"""The ``vsprite`` subcommands that render and script a project: ``render``,
``path``, ``animate``."""
from __future__ import annotations

import argparse
from pathlib import Path

from .. import _outputs
from .._options import FPS, MAX_FRAMES, MAX_SIDE, SEED, parse_size, real, whole
from .registry import command, say as _say, warn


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
    p.add_argument("--blend", type=whole(0, 60), help="cross-fade N frames after each jump (default 1 for "
                   "a --sequence, 0 for --original)")
    p.add_argument("--ease", type=whole(0, 60), help="turn the sprite round over N frames after a jump that "
                   "turns the body (default 4 for a --sequence; 0 for side views, where a turn is a mirror image)")


@command("render", "composite sprites on a background to a video, GIF or PNG folder", _render_args)
def _render(args) -> int:
    from ..project.render import render_project

    _outputs.check_video(args.output, inputs=(args.sequence,))
    from ..render.blend import DEFAULT_BLEND
    from ..render.ease import DEFAULT_EASE

    size = parse_size(args.size) if args.size else None
    blend = args.blend if args.blend is not None else (DEFAULT_BLEND if args.sequence else 0)
    ease = args.ease if args.ease is not None else (DEFAULT_EASE if args.sequence else 0)
    out = render_project(args.folder, args.output, sequence=args.sequence, background=args.background,
                         size=size, fps=args.fps, overlay=args.overlay, blend=blend, ease=ease, quiet=args.quiet)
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
    p.add_argument("--jump-cost", type=real(0, 1e6), help="cost of each jump between "
                   "non-consecutive frames, in τ (default 8; higher: longer runs of footage)")
    p.add_argument("--revisit-cost", type=real(0, 1e6), default=3.0, help="cost of each frame that "
                   "shows a sample already shown in the last 5 s, in τ (default 3; 0 = off: cycles "
                   "of footage may repeat)")


@command("path", "follow a path of line segments by beam search (eq. 1, §3)", _path_args)
def _path(args) -> int:
    from ..project.script import script_path
    from ..motion.quality import naturalness_line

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
    warn("path", doc["warnings"])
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
    from ..project.script import animate
    from ..motion.quality import naturalness_line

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
    warn("animate", doc["warnings"])
    return 0
