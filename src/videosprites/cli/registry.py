"""How a ``vsprite`` subcommand is declared: :func:`command` registers an
``_x_args(p)`` options function and an ``_x(args) -> int`` body; the modules of
:mod:`videosprites.cli` declare them in pipeline order."""
from __future__ import annotations

import argparse
import sys
from typing import Callable

COMMANDS: list[tuple[str, str, Callable, Callable]] = []


def command(name: str, help: str, arguments: Callable[[argparse.ArgumentParser], None]):
    """Register ``fn(args) -> int`` as subcommand ``name``; ``arguments(parser)`` adds its options."""
    def register(fn):
        COMMANDS.append((name, help, arguments, fn))
        return fn
    return register


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def say(args, message: str) -> None:
    """Print ``message`` unless the command runs with ``--quiet``."""
    if not getattr(args, "quiet", False):
        print(message)


def announce(message: str) -> None:
    """Print ``message`` on stdout now, even with ``--quiet`` (a server's URL,
    which a pipe must see before the command ends)."""
    print(message, flush=True)


def report(command: str, kind: str, message: str, file=None) -> None:
    """One stderr line ``vsprite COMMAND: KIND: MESSAGE`` (kind: error, warning,
    interrupted…); every warning and error of the CLI goes through here."""
    print(f"vsprite {command}: {kind}: {message}" if message else f"vsprite {command}: {kind}",
          file=file or sys.stderr)


def warn(command: str, warnings: list[str]) -> None:
    """The warnings of a Sequence JSON (``doc["warnings"]``), one line each."""
    for warning in warnings:
        report(command, "warning", warning)
