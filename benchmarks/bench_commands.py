"""The commands as a user runs them: each ``vsprite`` command as a fresh process,
first with an empty numba cache (``NUMBA_CACHE_DIR`` pointed at a new folder: the
first run after an install without ``vsprite warmup``), then again with what that
run put there (every later run). Then what ``make``'s install gives: the warm-up
timed into an empty cache, and the 800-frame ``make`` + ``steer`` run first after
it and again (the cold-start target: first ≤ 2× later). Beside them the in-process figure of the other benchmarks
(``cli.main`` called twice in one process: the second call has every kernel
loaded, so it is the library's own time; the first adds the cache loads).

Workloads: the demo (600-frame synthetic fish); an 800-frame synthetic fish
(``synth --frames 800``, 320×240) through ``make`` then ``steer``; the mouse clip
(2330 frames, 640×480, top 45 rows ignored) through ``make``, ``features``,
``path`` (maze, beam 20,000) and ``steer``. ``--quick`` runs the 800-frame fish
only.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterator

from ._harness import DATA, in_child, row, save_rows

VIDEO = DATA / "mouse_openfield_dlc.mp4"
STEER = "E:90,N:60,SW:120,-:30,W:90"
MAZE = "80,80 560,80 560,400 80,400 80,240 320,240"


def vsprite_command() -> list[str]:
    """The console script next to this interpreter (what a user types), else ``-m``."""
    script = Path(sys.executable).with_name("vsprite")
    return [str(script)] if script.exists() else [sys.executable, "-m", "videosprites"]


def run_process(argv: list[str], cache: Path) -> float:
    """Wall seconds of ``vsprite ARGV`` as a fresh process with numba's cache in ``cache``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    t0 = time.perf_counter()
    proc = subprocess.run([*vsprite_command(), *argv], env=env, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    if proc.returncode:
        raise RuntimeError(f"vsprite {' '.join(argv)} failed: {proc.stderr.strip()[-400:]}")
    return elapsed


def twice_in_process(argv: list[str], remove: list[str]) -> tuple[float, float]:
    """(first, second) wall seconds of ``cli.main(argv)`` in this process, the
    outputs in ``remove`` deleted before each call (runs in a spawned child)."""
    from videosprites import cli

    times = []
    for _ in range(2):
        clean(remove)
        t0 = time.perf_counter()
        if cli.main(argv):
            raise RuntimeError(f"vsprite {' '.join(argv)} failed in process")
        times.append(time.perf_counter() - t0)
    return times[0], times[1]


def clean(paths: list[str]) -> None:
    for p in map(Path, paths):
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()


def measure(name: str, argv: list[str], remove: list[str], cache: Path) -> tuple[list[dict], float, float]:
    """Rows for one command (a process with the empty cache ``cache`` vs a second
    process with what the first put there; that process vs in-process), and its
    cold and warm process seconds."""
    clean(remove)
    cold = run_process(argv, cache)
    clean(remove)
    warm = run_process(argv, cache)
    os.environ["NUMBA_CACHE_DIR"] = str(cache)   # the spawned child inherits it
    (first, second), _, peak = in_child("benchmarks.bench_commands:twice_in_process", argv=argv,
                                        remove=remove)
    del os.environ["NUMBA_CACHE_DIR"]
    command = f"`vsprite {argv[0]}` {name}"
    return [row("commands", f"{command}: process, empty numba cache vs warm cache", f"{cold:.1f} s",
                f"{warm:.1f} s", f"{cold / warm:.2f}x", notes="empty = the first run after an install "
                "without `vsprite warmup`; warm = every run after make's install (the warm-up compiles "
                "what the commands use)"),
            row("commands", f"{command}: process (warm cache) vs in-process", f"{warm:.1f} s",
                f"{second:.1f} s", f"{warm / second:.2f}x", peak,
                notes=f"in-process 1st call {first:.1f} s (cache loads); the gap is start-up, "
                "imports and cache loads")], cold, warm


def cases(tmp: Path, quick: bool) -> Iterator[tuple[str, list[str], list[str]]]:
    """(name, argv, outputs to delete before a run), most wanted first; the mouse
    project is made (warm cache, untimed) only when its commands are reached."""
    fish, p800, mouse = tmp / "fish800.mp4", tmp / "p800", tmp / "mouse"
    subprocess.run([*vsprite_command(), "synth", "-o", str(fish), "--frames", "800", "-q"], check=True)
    yield "800-frame synthetic fish", ["make", str(fish), "-o", str(p800), "-q"], [str(p800)]
    yield "800-frame synthetic fish", ["steer", str(p800), "--commands", STEER, "-q"], [
        str(p800 / "out" / "steer.mp4")]
    if quick:
        return
    yield "600-frame demo fish", ["demo", "-q", "-o", str(tmp / "demo")], [str(tmp / "demo")]
    if not VIDEO.exists():
        return
    make_mouse = ["make", str(VIDEO), "-o", str(mouse), "--ignore", "0,0,640,45", "-q"]
    subprocess.run([*vsprite_command(), *make_mouse], check=True)
    yield "mouse, 2330 frames", ["features", str(mouse), "-q"], [str(mouse / "features.h5")]
    yield "mouse, maze, beam 20000", ["path", str(mouse), "--path", MAZE, "--beam", "20000", "-o",
                                      str(mouse / "out" / "maze.json"), "-q"], [str(mouse / "out" / "maze.json")]
    yield "mouse", ["steer", str(mouse), "--commands", STEER, "-q"], [str(mouse / "out" / "steer.mp4")]
    yield "mouse, 2330 frames", make_mouse, [str(mouse)]


def after_install(fish: Path, project: Path, cache: Path) -> list[dict]:
    """Rows for what a user meets after ``make``'s install: ``vsprite warmup``
    into the empty cache ``cache`` (timed), then ``make`` + ``steer`` on the clip
    as fresh processes twice: the first run is the first after the install (every
    kernel compiled by the warm-up, none yet loaded for this clip's data); the
    second is every later run."""
    took = run_process(["warmup", "-q"], cache)
    pair = (["make", str(fish), "-o", str(project), "-q"], ["steer", str(project), "--commands", STEER, "-q"])
    runs = []
    for _ in range(2):
        clean([str(project)])
        runs.append(sum(run_process(argv, cache) for argv in pair))
    first, later = runs
    return [row("commands", "`vsprite warmup` (make's install step): process, empty numba cache",
                f"{took:.1f} s", notes="runs every command on tiny synthetic clips"),
            row("commands", "`vsprite make` + `vsprite steer`, 800-frame synthetic fish: processes, first run "
                "after make's install vs a later run", f"{first:.1f} s", f"{later:.1f} s", f"{first / later:.2f}x",
                notes="target: cold ≤ 2× warm; the install's `vsprite warmup` filled the cache")]


def run(quick: bool = False) -> list[dict]:
    """All rows; each finished command's rows are saved at once (``results/commands.json``)."""
    rows, pair = [], []
    with tempfile.TemporaryDirectory(prefix="bench_commands_") as tmp:
        tmp = Path(tmp)
        for k, (name, argv, remove) in enumerate(cases(tmp, quick)):
            more, cold, warm = measure(name, argv, remove, tmp / f"numba_cache_{k}")
            rows += more
            print("   ", *(r["workload"] + ": " + r["ours"] + " vs " + r["reference"] for r in more),
                  sep="\n    ", flush=True)
            if name.startswith("800"):
                pair.append((cold, warm))
            if len(pair) == 2:
                cold, warm = (sum(t) for t in zip(*pair))
                rows.append(row("commands", "`vsprite make` + `vsprite steer`, 800-frame synthetic fish: "
                                "processes, empty vs warm numba cache", f"{cold:.1f} s", f"{warm:.1f} s",
                                f"{cold / warm:.2f}x", notes="no warm-up at all (an install by pip alone); "
                                "the install by `make` is the next row pair"))
                pair.append(None)
            if not quick:
                save_rows("commands", rows)
        rows += after_install(tmp / "fish800.mp4", tmp / "p800_installed", tmp / "numba_cache_installed")
        if not quick:
            save_rows("commands", rows)
    return rows
