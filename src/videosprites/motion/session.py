"""Scripted control sessions (§4 of the paper): command scripts, running them
on a :class:`~videosprites.motion.control.Controller`, and their Sequence JSON
(the folder-level ``vsprite control``/``steer`` are in :mod:`videosprites.project.control`).

A command script is ``"E:90,N:60,SW:120"``: DIRECTION:FRAMES, comma-separated;
``-`` (or ``none``/``free``) for frames without a command (the unconstrained
table). Positions are screen coordinates (x, y), y down, wrapped onto the canvas
(see :mod:`videosprites.motion.control`).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .control import ControlTables, Controller
from ..errors import ParameterError


# ---------------------------------------------------------------- scripted sessions

_COMMAND = re.compile(r"^\s*([A-Za-z-]+)\s*:\s*(\d{1,9})\s*$")
#: Most frames one scripted session may have.
MAX_FRAMES = 100_000
#: The session ``vsprite make`` checks a new project with (and the benchmarks
#: measure): each of the 8 compass directions for 45 frames.
COMPASS_CHECK = "E:45,NE:45,N:45,NW:45,W:45,SW:45,S:45,SE:45"


def parse_commands(text: str, tables: ControlTables) -> list[tuple[int, int]]:
    """Parse ``"E:90,N:60,SW:120"`` into [(direction index or −1, frames), …]."""
    if not text or not text.strip():
        raise ParameterError("the command script is empty: give e.g. --commands 'E:90,N:60'")
    out = []
    for part in text.split(","):
        m = _COMMAND.match(part)
        if not m or int(m.group(2)) < 1:
            raise ParameterError(f"bad command {part.strip()!r}: write DIRECTION:FRAMES with "
                                 "FRAMES ≥ 1, e.g. 'E:90,N:60' ('-:30' for no command)")
        out.append((tables.index(m.group(1)), int(m.group(2))))
    if sum(count for _, count in out) > MAX_FRAMES:
        raise ParameterError(f"the command script asks for more than {MAX_FRAMES} frames; "
                             "steer in shorter sessions")
    return out


@dataclass
class Session:
    """A scripted control session: per output frame the sample, where it is drawn
    (x, y, y down, wrapped onto the canvas) and the command (−1 = none)."""

    sample: np.ndarray
    position: np.ndarray
    command: np.ndarray


def run_commands(controller: Controller, commands: list[tuple[int, int]]) -> Session:
    """Step ``controller`` through a parsed command script."""
    frames = [(controller.step(d), d) for d, count in commands for _ in range(count)]
    return Session(np.array([f[0][0] for f in frames], np.int64),
                   np.array([f[0][1] for f in frames], np.float64).reshape(-1, 2),
                   np.array([f[1] for f in frames], np.int64))


def random_commands(frames: int, directions: int, *, seed: int, hold: tuple[int, int] = (30, 120)):
    """A random command script of ``frames`` frames: segments of a uniform length in
    ``hold`` frames, each a direction different from the one before."""
    rng = np.random.default_rng(seed)
    out, total, last = [], 0, -1
    while total < frames:
        d = int(rng.integers(directions - 1))
        d = d + (d >= last) if last >= 0 else int(rng.integers(directions))
        count = min(int(rng.integers(hold[0], hold[1] + 1)), frames - total)
        out.append((d, count))
        total, last = total + count, d
    return out


def sequence_json(session: Session, tables: ControlTables, *, canvas, fps: float) -> dict:
    """The agreed sequence JSON (RULES.md) of a session, with the command per frame."""
    names = tables.directions
    frames = [{"sample": int(s), "x": float(p[0]), "y": float(p[1]),
               "command": names[c] if c >= 0 else None}
              for s, p, c in zip(session.sample, session.position, session.command)]
    return {"canvas": [int(canvas[0]), int(canvas[1])], "fps": float(fps), "frames": frames,
            "edges": "wrap"}
