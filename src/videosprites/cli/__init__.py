"""The ``vsprite`` command: one subcommand per pipeline stage. Each subcommand
parses, calls the library, and reports; errors from the library become one line on
stderr and exit code 2 (:mod:`.entry`). The subcommands are declared in pipeline
order by :mod:`.learn`, :mod:`.script`, :mod:`.control` and :mod:`.run`; importing
this package registers them, and ``videosprites.cli:main`` is the entry point."""
from . import learn, script, control, run  # noqa: F401  (registers the subcommands, in this order)
from .entry import build_parser, main

__all__ = ["build_parser", "main"]
