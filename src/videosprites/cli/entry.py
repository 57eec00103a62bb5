"""Parsing and running a ``vsprite`` command line: :func:`main` builds the parser
from the registered subcommands (:mod:`.registry`) and turns the library's errors
into one line on stderr and exit code 2."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import _disk
from ..errors import DiskFullError, VideoSpritesError
from .registry import COMMANDS, Parser, report


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="vsprite", description="Video sprites: extract, learn, script and "
                     "control an animated character from a video (Schödl & Essa, NIPS 2000).")
    from .. import __version__
    parser.add_argument("--version", action="version", version=f"videosprites {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name, help_, arguments, fn in COMMANDS:
        p = sub.add_parser(name, help=help_, description=help_)
        arguments(p)
        p.add_argument("-q", "--quiet", action="store_true", help="no progress bars or messages")
        p.set_defaults(func=fn)
    return parser


def _failure(exc: BaseException) -> str | None:
    """The one-line message of an error the user can act on, else None."""
    if isinstance(exc, VideoSpritesError):
        return str(exc)
    if isinstance(exc, OSError) and _disk.is_disk_full(exc):
        return _disk.disk_full_message(Path(exc.filename or "."))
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
        if not _disk.is_disk_full(u.exc_value):
            hook(u)

    def excepthook(kind, value, tb, hook=sys.__excepthook__):
        if not _disk.is_disk_full(value):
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
        report(command, "warning", str(message), file)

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
        report(args.command, "interrupted", "")
        return 130
    except (VideoSpritesError, OSError, MemoryError) as exc:
        report(args.command, "error", _failure(exc))
        if argv is None and (isinstance(exc, DiskFullError) or _disk.is_disk_full(exc)):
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
