"""Eased turns (``vsprite render --ease N``, :mod:`videosprites.render.ease`)
on the mouse maze: the sequence from ``vsprite path`` (bench_beam's project and
maze, beam 50,000), and at each jump that turns the body more than 30° the
turn a viewer sees (:func:`~videosprites.render.ease.seen_turns`: the rotation
that best registers consecutive drawn sprites on the analysis images, blind to
the headings), at the jump and over the N frames after it, for N against
N = 0 (the sprite drawn as filmed); the footage's own frame-to-frame turns by
the same measure as the reference; and ``vsprite render`` of the sequence as a
fresh process with and without easing, alternating."""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ._harness import row
from .bench_beam import maze_setup

EASES = (0, 2, 3, 4, 6)
NATURAL_SAMPLE = 300  # natural steps measured for the reference
REPEAT = 3


def turn_measures(folder: Path, sequence: Path) -> dict:
    """Per N of :data:`EASES`: the largest seen turn (degrees) from each turning
    jump through the N frames after it (median and max over the jumps), and the
    seen turn at the jump itself (median); and the footage's seen turns over
    :data:`NATURAL_SAMPLE` random natural steps (95th, 99th percentile, max)."""
    from videosprites.library import SpriteLibrary
    from videosprites.motion.steps import natural_steps
    from videosprites.motion.turns import BLEND_MAX_TURN, body_headings, heading_difference, jump_samples
    from videosprites.render.ease import ease_plan, seen_turns
    from videosprites.render.sequence_file import read_sequence

    lib = SpriteLibrary.load(folder / "sprites.h5")
    s = np.asarray(read_sequence(sequence)["samples"], np.int64)
    heads = body_headings(lib)
    k = np.flatnonzero(~natural_steps(lib, s))
    would, to = jump_samples(lib, s)
    turning = k[heading_difference(heads[would], heads[to]) > BLEND_MAX_TURN]
    out = {"frames": int(s.size), "jumps": int(k.size), "turning": int(turning.size)}
    for n in EASES:
        spin = ease_plan(lib, s, n, heads=heads)
        largest, at_jump = [], []
        for j in turning:
            f = np.arange(j, min(j + n + 1, s.size - 1))
            seen = np.degrees(np.abs(seen_turns(lib.stack, s[f], spin[f], s[f + 1], spin[f + 1])))
            largest.append(seen.max())
            at_jump.append(seen[0])
        out[n] = {"median_largest": float(np.median(largest)), "max_largest": float(np.max(largest)),
                  "median_at_jump": float(np.median(at_jump))}
    steps = np.flatnonzero(lib.has_next())
    pick = np.random.default_rng(0).choice(steps, min(NATURAL_SAMPLE, steps.size), replace=False)
    zero = np.zeros(pick.size)
    seen = np.degrees(np.abs(seen_turns(lib.stack, pick, zero, pick + 1, zero)))
    out["natural"] = {"p95": float(np.percentile(seen, 95)), "p99": float(np.percentile(seen, 99)),
                      "max": float(seen.max())}
    return out


def _timed(cmd: list[str]) -> float:
    import time

    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def run(quick: bool) -> list[dict]:
    from videosprites.render.ease import DEFAULT_EASE

    if (setup := maze_setup("bench_ease", quick)) is None:
        return []
    folder, maze, beam = setup
    vsprite = [sys.executable, "-m", "videosprites"]
    with tempfile.TemporaryDirectory(prefix="bench-ease-") as tmp:
        seq = Path(tmp) / "maze.json"
        subprocess.run([*vsprite, "path", str(folder), "--path", maze, "--beam", str(beam), "--revisit-cost", "6",
                        "-o", str(seq), "-q"], check=True, capture_output=True)
        m = turn_measures(folder, seq)
        load = os.getloadavg()[0]
        times = {0: [], DEFAULT_EASE: []}
        for _ in range(REPEAT):
            for n in times:
                times[n].append(_timed([*vsprite, "render", str(folder), "--sequence", str(seq), "--ease", str(n),
                                        "-o", str(Path(tmp) / f"e{n}.mp4"), "-q"]))
        end_load = os.getloadavg()[0]
    cell = lambda n: (f"largest seen turn from a turning jump through its {n} frames: median "
                      f"{m[n]['median_largest']:.0f}°, max {m[n]['max_largest']:.0f}°; at the jump "
                      f"{m[n]['median_at_jump']:.0f}° (median)")
    nat = m["natural"]
    ours, plain = np.median(times[DEFAULT_EASE]), np.median(times[0])
    return [row("ease", f"mouse maze sequence, beam {beam:,}: {m['frames']} frames, {m['jumps']} jumps, "
                f"{m['turning']} turning > 30°; --ease {DEFAULT_EASE} (default)", cell(DEFAULT_EASE),
                f"--ease 0 (as filmed): {cell(0)}", "",
                notes="; ".join(f"N={n}: {cell(n)}" for n in EASES) + f"; the footage's own frame-to-frame "
                f"turns ({NATURAL_SAMPLE} natural steps, same measure): p95 {nat['p95']:.0f}°, p99 "
                f"{nat['p99']:.0f}°, max {nat['max']:.0f}°; seen turn = the rotation (2° grid) that best "
                "registers consecutive drawn sprites on the analysis images"),
            row("ease", f"`vsprite render` of that sequence ({m['frames']} frames, 640×480 .mp4) as a fresh "
                "process", f"--ease {DEFAULT_EASE}: {ours:.2f} s (median of {REPEAT})",
                f"--ease 0: {plain:.2f} s", f"{ours / plain:.2f}×",
                notes=f"alternating runs, load average {load:.1f} → {end_load:.1f}")]
