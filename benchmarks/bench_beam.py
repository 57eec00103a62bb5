"""Beam search (§3, eq. (1)) on the mouse library: beam 50,000 along a maze of
about 10 s of output at 30 fps, numba threshold-select against the same search
with numpy argpartition selection, each in a fresh process (peak memory).

The mouse project is built once with the stages' defaults into
``/tmp/vsprites-bench/mouse`` (as ``vsprite make`` does) and reused.
"""
from __future__ import annotations

from pathlib import Path

from ._harness import DATA, fmt_mem, in_child, median_time, row

CACHE = Path("/tmp/vsprites-bench/mouse")
#: 3 horizontal/vertical segments, 480 px: ≈ 10 s of output for the mouse.
MAZE = "160,160 400,160 400,260 260,260"
QUICK_MAZE = "160,160 460,160"
REPEAT = 3  # timed searches per selection; the median is reported


def mouse_project() -> Path | None:
    """The cached mouse project folder, built on first use; None without the video."""
    video = DATA / "mouse_openfield_dlc.mp4"
    if (CACHE / "transitions.h5").is_file():
        return CACHE
    if not video.is_file():
        return None
    from videosprites.extract import extract
    from videosprites.features import compute_features
    from videosprites.labels import label_folder
    from videosprites.metric import train

    extract(video, CACHE)
    compute_features(CACHE)
    label_folder(CACHE)
    train(CACHE)
    return CACHE


def search(folder: str, maze: str, beam: int, selection: str) -> dict:
    """``REPEAT`` searches (run in a child process): median compute seconds and the outcome."""
    import time

    import numpy as np

    from videosprites.beam import beam_search, default_weights, load_scripting_project
    from videosprites.path import load_path
    from videosprites.quality import body_length, path_measures
    from videosprites.render import source_size

    lib, graph = load_scripting_project(folder)
    path = load_path(maze, canvas=source_size(lib))
    body = body_length(lib)
    w1, w2 = default_weights(graph, body)
    small = load_path(maze.split()[0] + " " + maze.split()[1], canvas=source_size(lib))
    beam_search(graph, lib.velocity, small, w1=w1, w2=w2, beam=100, max_steps=3,
                selection=selection)  # compile / load the numba cache
    runs = []
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        r = beam_search(graph, lib.velocity, path, w1=w1, w2=w2, beam=beam, selection=selection)
        runs.append(time.perf_counter() - t0)
    seconds = float(np.median(runs))
    m = path_measures(lib, path, dict(r.frames, sample=r.samples), finished=r.finished, body=body)
    return {"seconds": seconds, "frames": int(r.samples.size), "finished": r.finished,
            "max_dev": m["max_deviation_bl"], "cost": r.cost, "edges": graph.n_edges,
            "non_natural": m["non_natural"], "short_loops": m["short_loop_share"],
            "alive": int(np.count_nonzero(graph.alive)),
            "candidates": int(beam * np.diff(graph.indptr)[graph.alive].mean())}


def selection_row(n: int, k: int) -> dict:
    """Selection alone: k smallest of n candidate costs (a step of the search),
    on one thread as the search runs steps below ``beam.PARALLEL_MIN`` candidates."""
    import numba
    import numpy as np

    from videosprites.beam import select_argpartition, select_threshold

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


def run(quick: bool) -> list[dict]:
    folder = mouse_project()
    if folder is None:
        print("bench_beam: ../shared/data/mouse_openfield_dlc.mp4 is missing; skipped")
        return []
    maze, beam = (QUICK_MAZE, 5_000) if quick else (MAZE, 50_000)
    ours, _, mem = in_child("benchmarks.bench_beam:search", folder=str(folder), maze=maze, beam=beam,
                            selection="threshold")
    ref, _, ref_mem = in_child("benchmarks.bench_beam:search", folder=str(folder), maze=maze,
                               beam=beam, selection="argpartition")
    fps = 30.0
    out_s = ours["frames"] / fps
    same = "same sequence cost" if abs(ours["cost"] - ref["cost"]) < 1e-6 * max(1, ours["cost"]) else "DIFFERENT cost"
    return [row("beam", f"mouse ({ours['alive']} alive samples, {ours['edges']} transitions), "
                f"beam {beam:,}, maze → {ours['frames']} frames ({out_s:.1f} s at 30 fps)",
                f"{ours['seconds']:.2f} s = {ours['frames'] / ours['seconds']:.0f} frames/s "
                f"({out_s / ours['seconds']:.1f}× real time)",
                f"argpartition selection {ref['seconds']:.2f} s = {ref['frames'] / ref['seconds']:.0f} "
                f"frames/s, peak {fmt_mem(ref_mem)}",
                f"{ref['seconds'] / ours['seconds']:.2f}×", mem,
                f"max deviation {ours['max_dev']:.2f} body lengths, finished {ours['finished']}; "
                f"jumps {ours['non_natural']} of {ours['frames']} frames, short loops (a frame repeated "
                f"or a step back) {100 * ours['short_loops']:.0f} %; "
                f"{same}; target: compute < output duration, peak < 2 GB"),
            selection_row(ours["candidates"], 2 * beam)]
