"""The SCA 2002 optimiser (issue 15, item 2) on the mouse library (``--ignore
0,0,640,45``, shared with bench_beam) with a script beam search handles badly
(SCA 2002 Example 2: the target location changes 4 s in): beam search on the
same objective at growing widths (the reference: the widest, its cost for the
time it takes) against beam 10,000 + subsequence replacement given the same
total time;
the cost over time is plotted in docs/figures/animate.png.
"""
from __future__ import annotations

import time

import numpy as np

from ._harness import ROOT, row
from .bench_beam import mouse_project, naturalness_text

#: 10 s at 30 fps: go to A for the first 4 s, then to B.
SCRIPT = {"frames": 300, "start": [320, 260], "terms": [
    {"type": "location", "at": [140, 380], "from": 0, "to": 120},
    {"type": "location", "at": [520, 120], "from": 120, "to": 300}]}
WIDTHS = (2000, 10_000, 30_000)
#: The optimiser starts from this width's sequence (its time counts).
START = 10_000
FIGURE = ROOT / "docs" / "figures" / "animate.png"


def _timed_beam(graph, velocity, obj, width):
    from videosprites.motion.replace import objective_beam

    t0 = time.perf_counter()
    s = objective_beam(graph, velocity, obj, beam=width)
    return s, time.perf_counter() - t0


def figure(beams: list, start_s: float, history: list, budget: float, out) -> None:
    """Total cost against seconds: beam search at each width (points) and
    beam START + replacement (line, from the end of its beam)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=120)
    t, c = np.array([*history, (budget, history[-1][1])]).T
    ax.step(start_s + t, c, where="post", label=f"beam {START} + subsequence replacement")
    ax.set_yscale("log")
    for width, secs, cost in beams:
        ax.plot(secs, cost, "o", color="C1")
        ax.annotate(f"beam {width}", (secs, cost), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set(xlabel="seconds (2 shared cores)", ylabel="total cost C (log)", title="SCA 2002 Example 2 on the mouse: "
           "target changes 4 s in")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)


def run(quick: bool) -> list[dict]:
    from videosprites.motion.animate import load_scripts
    from videosprites.project.script import load_scripting_project
    from videosprites.motion.quality import naturalness
    from videosprites.motion.replace import optimise
    from videosprites.similarity.graph import synthesis_graph

    folder = mouse_project()
    if folder is None:
        print("bench_animate: skipped, the mouse project could not be built (../shared/data absent?)")
        return []
    lib, trained = load_scripting_project(folder)
    graph = synthesis_graph(trained, lib.has_next())
    spec = folder.parent / "example2.json"
    spec.write_text(__import__("json").dumps(SCRIPT))
    obj = load_scripts(spec, lib, graph)[0]
    _timed_beam(graph, lib.velocity, obj, 100)  # warm-up
    beams = []
    for width in WIDTHS[:2] if quick else WIDTHS:  # quick: START is the reference
        s, secs = _timed_beam(graph, lib.velocity, obj, width)
        beams.append((width, secs, float(obj.costs(graph, lib.velocity, s).sum()), s))
    ref_width, ref_s, ref_cost, ref_seq = beams[-1]
    _, start_s, _, start = next(b for b in beams if b[0] == START)
    budget = max(ref_s - start_s, 1.0)
    out = optimise(graph, lib.velocity, obj, start, seconds=budget, seed=0)
    figure([b[:3] for b in beams], start_s, out.history, budget, FIGURE)
    gain = [(c0 - c1) / max(t1 - t0, 1e-9) for (t0, c0), (t1, c1) in zip(out.history, out.history[1:])]
    per_s = (out.history[0][1] - out.cost) / max(out.history[-1][0], 1e-9)
    return [row("animate", f"mouse, target location changes 4 s in (SCA 2002 Ex. 2), 300 frames; "
                f"beam {START} + replacement vs beam {ref_width}, same time ({ref_s:.1f} s)",
                f"cost {out.cost:.0f}", f"beam {ref_width}: cost {ref_cost:.0f}", f"{ref_cost / out.cost:.2f}×",
                notes=f"beam widths {', '.join(f'{w}: {c:.0f} in {t:.1f} s' for w, t, c, _ in beams)}; "
                      f"replacement from {out.history[0][1]:.0f}: {out.accepted}/{out.moves} moves kept, "
                      f"{per_s:.0f} cost/s on average (first move {gain[0] if gain else 0:.0f}/s); ours "
                      f"{naturalness_text(naturalness(lib, out.samples))}; beam {ref_width} "
                      f"{naturalness_text(naturalness(lib, ref_seq))}; figure docs/figures/animate.png")]
