"""Interactive control (§4): value tables on the mouse library (``--ignore
0,0,640,45``) against a plain dense-numpy value iteration; the 8 compass
commands for 45 frames each, measured from the rendered positions after a
fixed 15-frame delay with every naturalness measure, against the trained graph
as it is (self-transitions and small jumps offered) and over the band of small
jumps removed; and a 10,000-frame random command script with and without the
response delay.

The mouse project is shared with the path benchmark (``bench_beam.mouse_project``)."""
from __future__ import annotations

import time

import numpy as np

from ._harness import in_child, median_time, row
from .bench_beam import mouse_project, naturalness_text

#: The issue's session: each of the 8 directions for 45 frames.
COMPASS_SCRIPT = [(d, 45) for d in range(8)]
#: Bands of the trade-off rows (frames either side of the natural successor removed).
BANDS = (0, 1, 2, 3, 4)


def dense_tables(graph, velocity, names, *, w1, alpha, lead_steps, tol, min_speed):
    """Reference: the unconstrained table and those of ``names`` (with lead-ins)
    by value iteration on a dense (N, N) matrix."""
    from videosprites.control import angle_cost, unit_vector

    T = np.full((graph.n, graph.n), np.inf)
    T[np.repeat(np.arange(graph.n), np.diff(graph.indptr)), graph.indices] = graph.cost

    def solve(bias):
        v = np.zeros(graph.n)
        while True:
            new = (T + (bias + alpha * v)[None, :]).min(1)
            ok = np.isfinite(new)
            done = np.abs(new[ok] - v[ok]).max() / max(np.abs(new[ok]).max(), 1e-12) < tol
            v = new
            if done:
                return v

    out = [solve(np.zeros(graph.n))]
    for name in names:
        vs = [solve(w1 * angle_cost(velocity, unit_vector(name), min_speed=min_speed))]
        for _ in range(lead_steps):
            vs.append((T + alpha * vs[-1][None, :]).min(1))
        out.append(np.stack(vs))
    return out


def _tables_job(folder: str) -> float:
    from videosprites.control import build_tables
    from videosprites.session import load_project

    lib, graph = load_project(folder)
    t0 = time.perf_counter()
    build_tables(graph, lib.velocity)
    return time.perf_counter() - t0


def _steering(lib, trained, graph, script, lead_steps: int = 5) -> dict:
    """Measures (rendered positions, T as ``trained``) of ``script`` steered on ``graph``."""
    from videosprites.control import Controller, build_tables
    from videosprites.session import run_commands
    from videosprites.steer_quality import steering_measures

    tables = build_tables(graph, lib.velocity, lead_steps=lead_steps)
    ctl = Controller(lib, graph, tables)
    s = run_commands(ctl, script)
    return steering_measures(lib, trained, s.sample, s.position, s.command, tables.unit,
                             canvas=ctl.canvas, names=tables.directions)


def _steer_text(m: dict) -> str:
    return (f"cos {m['mean_cosine']:.3f} after {m['fixed_delay']} frames, segment progress min "
            f"{m['segment_progress_min']:.2f}, {m['segments_stalled']}/{m['segments']} stalled")


def compass_rows(lib, trained) -> list[dict]:
    """The 8 × 45-frame session on the trained graph as it is and over the band."""
    from videosprites.graph import synthesis_graph

    out = []
    old = _steering(lib, trained, trained, COMPASS_SCRIPT)
    for band in BANDS:
        m = _steering(lib, trained, synthesis_graph(trained, lib.has_next(), band=band), COMPASS_SCRIPT)
        out.append(row("control", f"steer 8 directions × 45 frames, synthesis graph, band {band}"
                       + (" (default)" if band == 4 else ""), _steer_text(m),
                       f"trained graph as it is: {_steer_text(old)}; {naturalness_text(old)}",
                       notes=f"{naturalness_text(m)}; per segment {m['segment_progress']}; targets cos ≥ 0.8, "
                             "loops ≤ 2 %, back-steps ≤ 1 %, natural run ≥ 8"))
    return out


def run(quick: bool) -> list[dict]:
    from videosprites.beam import load_scripting_project
    from videosprites.control import build_tables
    from videosprites.session import load_project, random_commands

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
    t0 = time.perf_counter()  # dense is ~0.08 s a sweep: time 2 of the 9 tables and scale
    dense = dense_tables(graph, lib.velocity, ("E",), w1=p["w1"], alpha=p["alpha"],
                         lead_steps=p["lead_in"], tol=p["tol"], min_speed=p["min_speed"])
    ref = (time.perf_counter() - t0) * 9 / 2
    ok = np.isfinite(tables.free)
    diff = max(np.abs(dense[0][ok] - tables.free[ok]).max(), np.abs(dense[1][:, ok] - tables.value[0][:, ok]).max())
    rows = [row("control", f"mouse {lib.n} samples, {graph.n_edges} edges: 8 dirs × (1+5) vectors + free",
                f"{ours:.3f} s", f"{ref:.0f} s dense numpy (2 of 9 tables timed, ×4.5)", f"{ref / ours:.0f}×", peak,
                f"target ≤ 5 s; {max(tables.info['sweeps'].values())} sweeps, α={p['alpha']}, "
                f"w1={p['w1']:.2f} (auto); max |ours − dense| {diff:.1e} (free, E)")]
    rows += compass_rows(lib, trained)
    frames = 2000 if quick else 10_000
    for k in (5, 0):
        m = _steering(lib, trained, graph, random_commands(frames, 8, seed=0), k)
        rows.append(row("control", f"steer {frames} random frames, K={k}", _steer_text(m),
                        notes=f"dead ends {m['dead_ends']}, {naturalness_text(m)}, visible jumps "
                              f"{m['jump_visibility']:.2f}, mean T {m['mean_T']:.2f} "
                              f"({m['mean_T_after_change']:.2f} in the 10 frames after a change), "
                              f"delay median {m['response_delay_median']:.0f}; target cos ≥ 0.8"))
    return rows
