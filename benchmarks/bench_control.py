"""Interactive control (§4): value tables on the mouse library (≈2330 samples)
against the same sparse value iteration with numpy sweeps, and steering over a 10,000-frame
random command script with and without the response delay.

The mouse project is built once with ``vsprite make`` into
``/tmp/vsprites-bench/mouse`` (shared with the path benchmark)."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ._harness import DATA, in_child, median_time, row

CACHE = Path("/tmp/vsprites-bench/mouse")
VIDEO = DATA / "mouse_openfield_dlc.mp4"


def mouse_project() -> Path | None:
    """The cached mouse project folder, built by ``vsprite make`` when missing."""
    if (CACHE / "transitions.h5").is_file():
        return CACHE
    if not VIDEO.is_file():
        return None
    proc = subprocess.run([sys.executable, "-m", "videosprites", "make", str(VIDEO), "-o", str(CACHE), "-q"],
                          capture_output=True, text=True)
    return CACHE if proc.returncode == 0 and (CACHE / "transitions.h5").is_file() else None


def numpy_tables(graph, velocity):
    """Reference: the same tables by the same sparse value iteration with each
    Bellman sweep done by numpy (``control.sweep_numpy``, ``np.minimum.reduceat``
    over the CSR rows) instead of the numba kernel: the best simple alternative."""
    from unittest import mock

    from videosprites import control

    with mock.patch.object(control, "sweep", control.sweep_numpy):
        return control.build_tables(graph, velocity)


def _tables_job(folder: str) -> float:
    from videosprites.control import build_tables
    from videosprites.beam import load_scripting_project
    from videosprites.session import load_project

    lib, graph = load_project(folder)
    t0 = time.perf_counter()
    build_tables(graph, lib.velocity)
    return time.perf_counter() - t0


def _steering(lib, trained, graph, frames: int, lead_steps: int) -> dict:
    """Measures (with T as ``trained``) of a random session steered on ``graph``."""
    from videosprites.control import Controller, build_tables
    from videosprites.session import random_commands, run_commands
    from videosprites.quality import steering_measures

    tables = build_tables(graph, lib.velocity, lead_steps=lead_steps)
    session = run_commands(Controller(lib, graph, tables), random_commands(frames, 8, seed=0))
    return steering_measures(lib, trained, session.sample, session.command, tables.unit,
                             names=tables.directions)


def run(quick: bool) -> list[dict]:
    from videosprites.beam import load_scripting_project
    from videosprites.control import build_tables
    from videosprites.session import load_project

    folder = mouse_project()
    if folder is None:
        print("bench_control: skipped, the mouse project could not be built (`vsprite make` missing "
              "or failed, or ../shared/data absent)")
        return []
    lib, graph = load_project(folder, stack=True)
    trained = load_scripting_project(folder)[1]
    tables = build_tables(graph, lib.velocity)  # also compiles the numba kernel
    ours, _ = median_time(lambda: build_tables(graph, lib.velocity), repeat=1 if quick else 3)
    _, _, peak = in_child("benchmarks.bench_control:_tables_job", folder=str(folder))
    p = tables.params
    ref, _ = median_time(lambda: numpy_tables(graph, lib.velocity), repeat=1 if quick else 3)
    reference = numpy_tables(graph, lib.velocity)
    ok = np.isfinite(tables.free)
    diff = max(np.abs(reference.free[ok] - tables.free[ok]).max(),
               np.abs(reference.value[:, :, ok] - tables.value[:, :, ok]).max())
    rows = [row("control", f"mouse {lib.n} samples, {graph.n_edges} edges: 8 dirs × (1+5) vectors + free",
                f"{ours:.3f} s", f"{ref:.3f} s, same sparse value iteration, numpy sweeps "
                "(np.minimum.reduceat)", f"{ref / ours:.1f}×", peak,
                f"target ≤ 5 s; {max(tables.info['sweeps'].values())} sweeps, α={p['alpha']}, "
                f"w1={p['w1']:.2f} (auto); max |ours − numpy| {diff:.1e} (all tables)")]
    frames = 2000 if quick else 10_000
    for k in (5, 0):
        m = _steering(lib, trained, graph, frames, k)
        rows.append(row("control", f"steer {frames} random frames, K={k}",
                        f"cos {m['mean_cosine_after_delay']:.3f}, delay median {m['response_delay_median']:.0f}",
                        notes=f"dead ends {m['dead_ends']}, non-natural {m['non_natural_share']:.2f}, "
                              f"short loops (a frame repeated or a step back) {m['short_loop_share']:.2f}, "
                              f"visible jumps {m['jump_visibility']:.2f}, mean T {m['mean_T']:.2f} "
                              f"({m['mean_T_after_change']:.2f} in the 10 frames after a change), "
                              f"never responding {m['segments_never_responding']}/{m['segments']}; "
                              "target cos ≥ 0.8, delay ≤ 15"))
    return rows
