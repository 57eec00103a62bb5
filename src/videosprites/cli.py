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
