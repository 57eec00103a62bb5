"""Beam search (§3, eq. (1)) on the mouse library (``--ignore 0,0,640,45``):
beam 50,000 along a maze with 4 turns, the numba kernels (pilot-bounded
scoring, threshold-select, revisit test on runs) against the same search with
their numpy references (all candidates kept, ``np.argpartition``, a ring of W
samples per sequence), each in a fresh process (peak memory), with every naturalness measure (issue 11); the trade-off of the jump,
turn and revisit costs (deviation against naturalness, beam 10,000) against the
trained graph as it is (self-transitions and small jumps offered, the old
behaviour); and the cross-fade of jumps (``--blend N``) against no fade.

The mouse project is built once with ``vsprite make --ignore 0,0,640,45`` into
``/tmp/vsprites-bench/mouse-ignore`` and reused (bench_control shares it);
``VSPRITES_BENCH_MOUSE=DIR`` names another project folder instead.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from videosprites.similarity.graph import JUMP_COST_TAU

from ._harness import DATA, fmt_mem, in_child, median_time, row

#: The project, or the folder named by $VSPRITES_BENCH_MOUSE (a project made by
#: the current code, when the shared cache was built by an older one).
CACHE = Path(os.environ.get("VSPRITES_BENCH_MOUSE", "/tmp/vsprites-bench/mouse-ignore"))
IGNORE = "0,0,640,45"
#: 5 segments, 4 turns, 980 px (5.7 body lengths of 173 px).
MAZE = "120,120 420,120 420,220 220,220 220,340 480,340"
QUICK_MAZE = "120,120 420,120 420,220"
REPEAT = 3  # timed searches per selection; the median is reported
#: (jump cost, turn cost per radian, revisit cost), in τ, of the trade-off rows;
#: a jump cost of None: the trained graph as it is. (JUMP_COST_TAU, 4, 6) is the default.
TRADE_OFF = ((None, 0.0, 0.0), (0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (4.0, 0.0, 0.0), (2.0, 0.0, 6.0),
             (2.0, 4.0, 3.0), (2.0, 4.0, 6.0), (4.0, 4.0, 6.0), (8.0, 4.0, 6.0), (2.0, 8.0, 6.0))
BLENDS = (0, 1, 2, 3, 4, 6, 8)
NATURAL = ("repeated_share", "longest_frozen", "loop_frame_share", "back_step_share",
           "mean_natural_run", "distinct_samples", "progress", "revisit_share", "turning_jump_share",
           "jump_visibility")


def mouse_project() -> Path | None:
    """The cached mouse project folder, built by ``vsprite make`` when missing;
    None without the video or when the build fails."""
    video = DATA / "mouse_openfield_dlc.mp4"
    if (CACHE / "control.h5").is_file():
        return CACHE
    if not video.is_file():
        return None
    proc = subprocess.run([sys.executable, "-m", "videosprites", "make", str(video), "-o", str(CACHE),
                           "--ignore", IGNORE, "-q"], capture_output=True, text=True)
    return CACHE if proc.returncode == 0 and (CACHE / "control.h5").is_file() else None


def naturalness_text(m: dict) -> str:
    """The naturalness measures of a path or steering measures dict, for a notes cell."""
    return (f"repeated {100 * m['repeated_share']:.1f} %, longest frozen {m['longest_frozen']}, "
            f"short loops {100 * m['loop_frame_share']:.1f} %, back-steps {100 * m['back_step_share']:.1f} %, "
            f"mean natural run {m['mean_natural_run']:.1f}, {m['distinct_samples']} distinct samples, "
            f"replayed within 5 s {100 * m['revisit_share']:.1f} %, jumps turning > 30° "
            f"{100 * m['turning_jump_share']:.0f} %, visible jumps {100 * m['jump_visibility']:.0f} %")


def search(folder: str, maze: str, beam: int, selection: str, jump_cost: float | None = JUMP_COST_TAU,
           turn_cost: float = 4.0, revisit: float = 6.0, repeat: int = REPEAT,
           threads: int | None = 1) -> dict:
    """``repeat`` searches (run in a child process, on ``threads`` numba threads,
    None: numba's default, what a user gets) on the synthesis graph with
    ``jump_cost`` and ``turn_cost`` (None: the trained graph) and the revisit
    cost ``revisit`` (all in τ): median compute seconds and the outcome."""
    import time

    import numba
    import numpy as np

    if threads is not None:
        numba.set_num_threads(threads)

    from videosprites.motion.beam import beam_search, default_weights
    from videosprites.project.script import load_scripting_project
    from videosprites.motion.path_files import load_path
    from videosprites.motion.quality import body_length, path_measures, revisit_window
    from videosprites.motion.turns import library_graph
    from videosprites.render.compose import source_size

    lib, trained = load_scripting_project(folder)
    graph = trained if jump_cost is None else library_graph(trained, lib, jump_cost=jump_cost,
                                                               turn_cost=turn_cost)
    opts = dict(revisit=revisit * graph.tau, window=revisit_window(lib))
    path = load_path(maze, canvas=source_size(lib))
    body = body_length(lib)
    w1, w2 = default_weights(graph, body)
    small = load_path(maze.split()[0] + " " + maze.split()[1], canvas=source_size(lib))
    beam_search(graph, lib.velocity, small, w1=w1, w2=w2, beam=100, max_steps=3,
                selection=selection)  # compile / load the numba cache
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = beam_search(graph, lib.velocity, path, w1=w1, w2=w2, beam=beam, selection=selection, **opts)
        runs.append(time.perf_counter() - t0)
    m = path_measures(lib, path, dict(r.frames, sample=r.samples), finished=r.finished, body=body)
    return {"seconds": float(np.median(runs)), "threads": numba.get_num_threads(), "frames": int(r.samples.size),
            "finished": r.finished, "max_dev": m["max_deviation_bl"], "mean_dev": m["mean_deviation_bl"], "cost": r.cost,
            "edges": graph.n_edges, "alive": int(np.count_nonzero(graph.alive)),
            "candidates": int(beam * np.diff(graph.indptr)[graph.alive].mean()),
            "samples": r.samples.tolist(), **{k: m[k] for k in NATURAL}}


def path_process(folder: Path, maze: str, beam: int, revisit: float = 6.0) -> tuple[float, float]:
    """Wall seconds of ``vsprite path`` on ``maze`` as a fresh process (numba's
    default threads, the warm cache of this checkout; revisit cost as the
    search rows), and the load average at its start."""
    import tempfile
    import time

    with tempfile.TemporaryDirectory(prefix="bench-beam-") as tmp:
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "videosprites", "path", str(folder), "--path", maze, "--beam",
                        str(beam), "--revisit-cost", str(revisit), "-o", str(Path(tmp) / "maze.json"), "-q"],
                       check=True, capture_output=True)
        return time.perf_counter() - t0, load


def selection_row(n: int, k: int) -> dict:
    """Selection alone: k smallest of n candidate costs (a step of the search),
    on one thread as the search runs steps below ``beam.PARALLEL_MIN`` candidates."""
    import numba
    import numpy as np

    from videosprites.motion.beam import select_argpartition, select_threshold

    cost = np.random.default_rng(0).gamma(4.0, 10.0, n)
    cost[::50] = np.inf  # candidates that finished
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        ours, _ = median_time(lambda: select_threshold(cost, k), repeat=9, warmup=1)
        ref, _ = median_time(lambda: select_argpartition(cost, k), repeat=9, warmup=1)
    finally:
        numba.set_num_threads(threads)
    return row("beam", f"select the {k:,} cheapest of {n:,} candidate costs (one search step)",
               f"{1e3 * ours:.2f} ms (numba threshold-select)", f"{1e3 * ref:.2f} ms (np.argpartition)",
               f"{ref / ours:.2f}×", notes="1 thread; identical indices (ties by lower index; the reference needs 2 extra "
               "passes for that)")


def trade_off_rows(folder: Path, maze: str, beam: int) -> list[dict]:
    """Deviation against naturalness over the jump, turn and revisit costs (one search each)."""
    out = []
    for cost, turn, revisit in TRADE_OFF:
        r, _, _ = in_child("benchmarks.bench_beam:search", folder=str(folder), maze=maze, beam=beam,
                           selection="threshold", jump_cost=cost, turn_cost=turn, revisit=revisit, repeat=1)
        name = "trained graph as it is (i→i and small jumps offered)" if cost is None else \
            f"synthesis graph, jump cost {cost:g}τ, turn cost {turn:g}τ/rad"
        name += f", revisit cost {revisit:g}τ" + (" (default)" if (cost, turn, revisit) == (JUMP_COST_TAU, 4.0, 6.0) else "")
        out.append(row("beam", f"trade-off, beam {beam:,}: {name}",
                       f"max deviation {r['max_dev']:.2f} (mean {r['mean_dev']:.2f}) body lengths, "
                       f"finished {r['finished']}, progress {100 * r['progress']:.0f} %",
                       notes=f"{r['frames']} frames; {naturalness_text(r)}"))
    return out


def blend_row(folder: Path, samples: list) -> dict:
    """Share of jumps still visible after an N-frame cross-fade (the largest
    step of the jump and its fade above the 95th percentile of natural steps)."""
    import numpy as np

    from videosprites.project.script import load_scripting_project
    from videosprites.render.blend import DEFAULT_BLEND, blend_plan, fade_steps
    from videosprites.motion.quality import natural_l2_threshold
    from videosprites.motion.steps import natural_steps

    lib, _ = load_scripting_project(folder)
    s = np.asarray(samples)
    thr = natural_l2_threshold(lib)
    jumps = np.flatnonzero(~natural_steps(lib, s))
    cells, medians, visible = [], [], []
    for n in BLENDS:
        ghost, w = blend_plan(lib, s, n)
        d = fade_steps(lib.stack, s, ghost, w)
        worst = np.array([d[k:k + n + 1].max() for k in jumps]) if jumps.size else np.zeros(1)
        medians.append(float(np.median(worst)))
        visible.append(float((worst > thr).mean()))
        cells.append(f"N={n}: {100 * visible[-1]:.0f} % visible, median largest step "
                     f"{medians[-1]:.4f}, {100 * (ghost >= 0).mean():.0f} % frames mixed")
    return row("beam", f"--blend N on the maze sequence ({jumps.size} jumps)", cells[BLENDS.index(DEFAULT_BLEND)],
               cells[0], notes="; ".join(cells) + f"; natural 95th percentile step {thr:.4f}; smallest "
               f"median largest step at N={BLENDS[int(np.argmin(medians))]}, fewest visible jumps at "
               f"N={BLENDS[int(np.argmin(visible))]}; default N={DEFAULT_BLEND}")


def maze_setup(bench: str, quick: bool) -> tuple[Path, str, int] | None:
    """(mouse project folder, maze, beam width) for ``bench``'s runs on the maze
    (the short maze at beam 5,000 when ``quick``), or None, said on stdout, when
    the project cannot be made."""
    folder = mouse_project()
    if folder is None:
        print(f"{bench}: ../shared/data/mouse_openfield_dlc.mp4 is missing or `vsprite make` failed; skipped")
        return None
    return (folder, QUICK_MAZE, 5_000) if quick else (folder, MAZE, 50_000)


def run(quick: bool) -> list[dict]:
    if (setup := maze_setup("bench_beam", quick)) is None:
        return []
    folder, maze, beam = setup
    load = os.getloadavg()[0]
    ours, _, mem = in_child("benchmarks.bench_beam:search", folder=str(folder), maze=maze, beam=beam,
                            selection="threshold")
    end_load = os.getloadavg()[0]
    ref, _, ref_mem = in_child("benchmarks.bench_beam:search", folder=str(folder), maze=maze,
                               beam=beam, selection="argpartition")
    default, _, _ = in_child("benchmarks.bench_beam:search", folder=str(folder), maze=maze, beam=beam,
                             selection="threshold", threads=None)
    process, process_load = path_process(folder, maze, beam)
    fps = 30.0
    out_s = ours["frames"] / fps
    same = "same sequence cost" if abs(ours["cost"] - ref["cost"]) < 1e-6 * max(1, ours["cost"]) else "DIFFERENT cost"
    return [row("beam", f"mouse --ignore {IGNORE} ({ours['alive']} alive samples, {ours['edges']} "
                f"transitions), beam {beam:,}, maze with 4 turns → {ours['frames']} frames "
                f"({out_s:.1f} s at 30 fps)",
                f"{ours['seconds']:.2f} s = {ours['frames'] / ours['seconds']:.0f} frames/s "
                f"({out_s / ours['seconds']:.2f}× real time, 1 thread, load average {load:.1f} → "
                f"{end_load:.1f})",
                f"numpy references (argpartition, revisit ring) {ref['seconds']:.2f} s = "
                f"{ref['frames'] / ref['seconds']:.0f} "
                f"frames/s, peak {fmt_mem(ref_mem)}",
                f"{ref['seconds'] / ours['seconds']:.2f}×", mem,
                f"{default['threads']} numba threads (the default): {default['seconds']:.2f} s "
                f"({out_s / default['seconds']:.2f}× real time); `vsprite path` as a fresh process (warm cache, "
                f"default threads, --revisit-cost 6: load, search, measures, JSON and figure) {process:.1f} s "
                f"at load {process_load:.1f}; cost {ours['cost']!r}; "
                f"max deviation {ours['max_dev']:.2f} body lengths, finished {ours['finished']}, "
                f"progress {100 * ours['progress']:.0f} %; {naturalness_text(ours)}; {same}; "
                "targets: compute < output duration, deviation ≤ 0.25, repeated ≤ 1 %, frozen ≤ 2, "
                "loops ≤ 2 %, back-steps ≤ 1 %, natural run ≥ 8"),
            selection_row(ours["candidates"], 2 * beam),
            *trade_off_rows(folder, maze, 5_000 if quick else 10_000),
            blend_row(folder, ours["samples"])]
