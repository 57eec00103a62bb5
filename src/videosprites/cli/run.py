"""The ``vsprite`` subcommands that run several stages: ``make``, ``warmup``, ``demo``."""
from __future__ import annotations

import argparse
import sys

from .learn import extract_kwargs, extract_options
from .registry import command, say as _say, warn


# -- make (every stage with defaults on a user's video)

def _make_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("video", help="input video (anything FFmpeg reads)")
    p.add_argument("-o", "--output", required=True, help="project folder to make")
    extract_options(p)


@command("make", "run the stages on a video: extract (with the extract options), then "
         "features, labels (rough estimator unless labels exist), train and control with defaults",
         _make_args)
def _make(args) -> int:
    from ..project.pipeline import make

    from ..motion.quality import naturalness_line
    from ..motion.session import COMPASS_CHECK
    from ..project.control import steer

    outputs = make(args.video, args.output, quiet=args.quiet, say=lambda line: _say(args, line),
                   **extract_kwargs(args))
    made = ", ".join(str(p) for name, p in outputs.items() if name != "video")
    _say(args, f"made {made}")
    seq, m = steer(args.output, COMPASS_CHECK)
    _say(args, f"check, steering {COMPASS_CHECK}: mean cosine {m['mean_cosine']:.2f}\n{naturalness_line(m)}")
    warn("make", seq["warnings"])
    return 0


# -- warmup (make runs it after pip install)

@command("warmup", "compile the numba kernels into their cache once (make runs it after the "
         "install), so that no later command compiles", lambda p: None)
def _warmup(args) -> int:
    from ..warmup import warm_up
    from .entry import main

    _say(args, "compiling the numba kernels into their cache (once per install) ...")
    sys.stdout.flush()
    _say(args, f"done in {warm_up(main):.0f} s")
    return 0


# -- demo (last: it runs the stages above on the synthetic fish)

def _demo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", default="demo", help="project folder to make (default ./demo)")


@command("demo", "run the whole pipeline on the built-in synthetic fish", _demo_args)
def _demo(args) -> int:
    from ..project.pipeline import demo

    outputs = demo(args.output, quiet=args.quiet)
    _say(args, f"demo outputs in {args.output}:")
    for name, path in outputs.items():
        _say(args, f"  {name:>16}: {path}")
    return 0
