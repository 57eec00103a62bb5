"""Scripted control sessions and the project-level entry points of
``vsprite control`` and ``vsprite steer`` (§4 of the paper).

A command script is ``"E:90,N:60,SW:120"``: DIRECTION:FRAMES, comma-separated;
``-`` (or ``none``/``free``) for frames without a command (the unconstrained
table). Positions are screen coordinates (x, y), y down, wrapped onto the canvas
(see :mod:`videosprites.motion.control`).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _store
from .control import FORMAT_VERSION, ControlTables, Controller, build_tables
from ..errors import ParameterError
from .turns import library_graph
from .revisit import REVISIT_COST_TAU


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


def load_project(folder: str | Path, *, stack: bool = False):
    """(SpriteLibrary, :func:`~videosprites.similarity.graph.synthesis_graph`) of a project
    folder, with clear errors (the analysis stack only with ``stack=True``); see
    :func:`videosprites.motion.beam.load_scripting_project`."""
    from .beam import load_scripting_project

    lib, graph = load_scripting_project(folder, stack=stack)
    return lib, library_graph(graph, lib)


def control_inputs(folder: Path) -> dict[str, str]:
    return {name: _store.sha256_file(folder / name) for name in ("sprites.h5", "transitions.h5")}


def load_tables(folder: str | Path) -> ControlTables:
    """Read ``DIR/control.h5``, checking it is newer than its inputs."""
    folder = Path(folder)
    path = folder / "control.h5"
    with _store.open_checked(path, kind="control", format_version=FORMAT_VERSION, datasets=()) as f:
        recorded = _store.inputs_of(f)
    _store.check_fresh(path, recorded, folder)
    return ControlTables.load(path)


# ---------------------------------------------------------------- project-level entry points

def make_tables(folder: str | Path, *, quiet: bool = True, **options) -> ControlTables:
    """Build the tables of a project (``build_tables`` options) and write ``DIR/control.h5``."""
    folder = Path(folder)
    lib, graph = load_project(folder)
    tables = build_tables(graph, lib.velocity, quiet=quiet, **options)
    tables.save(folder / "control.h5", inputs=control_inputs(folder))
    return tables


def steer(folder: str | Path, commands: str, *, sampling: str = "greedy", temperature: float = 1.0,
          seed: int | None = 0, start: int | None = None,
          revisit_cost: float = REVISIT_COST_TAU) -> tuple[dict, dict]:
    """Run a scripted session on a project: returns (sequence JSON with a
    ``"measures"`` entry, measures). Nothing is written. ``revisit_cost``: ρ in
    units of τ (:class:`~videosprites.motion.control.Controller`)."""
    from .beam import load_scripting_project
    from .quality import naturalness_warnings, revisit_window
    from .steer_quality import steering_measures, steering_warnings

    tables = load_tables(folder)
    script = parse_commands(commands, tables)
    lib, trained = load_scripting_project(folder, stack=True)  # jump visibility compares aligned sprites
    graph = library_graph(trained, lib)
    ctl = Controller(lib, graph, tables, start=start, sampling=sampling, temperature=temperature,
                     seed=seed, revisit=revisit_cost * graph.tau, window=revisit_window(lib))
    session = run_commands(ctl, script)
    measures = steering_measures(lib, trained, session.sample, session.position, session.command,
                                 tables.unit, canvas=ctl.canvas, names=tables.directions)  # T as trained
    seq = sequence_json(session, tables, canvas=ctl.canvas, fps=lib.fps)
    seq.update(commands=commands, start=ctl.start, measures=measures,
               warnings=naturalness_warnings(measures) + steering_warnings(measures))
    return seq, measures


def render_session(folder: str | Path, seq: dict, out: str | Path, *, blend: int | None = None,
                   quiet: bool = True) -> Path:
    """Render a session's sequence JSON over the plate with :mod:`render`, jumps
    cross-faded over ``blend`` frames (default :data:`videosprites.render.blend.DEFAULT_BLEND`)."""
    from ..render.blend import DEFAULT_BLEND
    from ..library import SpriteLibrary
    from ..render.compose import render_sequence

    lib = SpriteLibrary.load(Path(folder) / "sprites.h5", stack=False)
    samples = np.array([f["sample"] for f in seq["frames"]], np.int64)
    positions = np.array([[f["x"], f["y"]] for f in seq["frames"]], np.float64)
    render_sequence(lib, samples, positions, out, blend=DEFAULT_BLEND if blend is None else blend,
                    quiet=quiet)
    return Path(out)
