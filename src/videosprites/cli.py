"""The ``vsprite`` command: one subcommand per pipeline stage. Each subcommand
parses, calls the library, and reports; errors from the library become one line on
stderr and exit code 2."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable

from .errors import ParameterError, VideoSpritesError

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


def parse_pair(text: str, *, name: str, kind=float) -> tuple:
    """'X,Y' → (X, Y); raises ParameterError naming the option."""
    try:
        x, y = (kind(v) for v in text.split(","))
    except ValueError:
        raise ParameterError(f"{name} must be X,Y (two numbers), got {text!r}") from None
    return x, y


def _say(args, message: str) -> None:
    if not getattr(args, "quiet", False):
        print(message)


# ---------------------------------------------------------------- subcommands

# Each stage adds its subcommand here: an ``_x_args(p)`` function and a
# ``@command``-decorated ``_x(args) -> int`` of at most ~30 lines. Keep them in
# pipeline order.

def parse_size(text: str, *, name: str = "--size") -> tuple[int, int]:
    """'WxH' → (W, H); raises ParameterError naming the option."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ParameterError(f"{name} must be WxH (two whole numbers), got {text!r}") from None
    return w, h


def _synth_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", required=True, help="video to write (.mp4, .webm, .gif or folder)")
    p.add_argument("--frames", type=int, default=600, help="number of frames (default 600)")
    p.add_argument("--size", default="320x240", help="WxH in pixels (default 320x240)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate (default 30)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")


@command("synth", "write the synthetic fish video and its ground-truth pose CSV", _synth_args)
def _synth(args) -> int:
    from .synth import synthesize

    csv = synthesize(args.output, frames=args.frames, size=parse_size(args.size), fps=args.fps,
                     seed=args.seed, quiet=args.quiet)
    _say(args, f"wrote {args.output} and {csv}")
    return 0

# (other stages' subcommands go between synth and render, in pipeline order)


def _render_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", help="project folder holding sprites.h5")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--sequence", help="Sequence JSON from `vsprite path` or `vsprite steer`")
    which.add_argument("--original", action="store_true", help="replay the samples at their recorded positions")
    p.add_argument("-o", "--output", required=True, help=".mp4, .webm (alpha), .gif, or a folder of PNGs")
    p.add_argument("--background", default="plate", help="plate (default), none, #rrggbb or an image file")
    p.add_argument("--size", help="canvas WxH (default: the sequence's canvas or the source size)")
    p.add_argument("--overlay", action="store_true", help="draw the path and the achieved trajectory")
    p.add_argument("--fps", type=float, help="frame rate (default: the sequence's or the source's)")


@command("render", "composite sprites on a background to a video, GIF or PNG folder", _render_args)
def _render(args) -> int:
    from .render import render_project

    if args.fps is not None and not args.fps > 0:
        raise ParameterError(f"--fps must be a positive number, got {args.fps}")
    size = parse_size(args.size) if args.size else None
    out = render_project(args.folder, args.output, sequence=args.sequence, background=args.background,
                         size=size, fps=args.fps, overlay=args.overlay, quiet=args.quiet)
    _say(args, f"wrote {out}")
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


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except VideoSpritesError as exc:
        print(f"vsprite {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"vsprite {args.command}: error: {exc.strerror or exc} ({exc.filename or ''})",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vsprite {args.command}: interrupted", file=sys.stderr)
        return 130
