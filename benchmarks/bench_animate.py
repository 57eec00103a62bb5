"""The SCA 2002 optimiser (issue 15, item 2) on the mouse library (``--ignore
0,0,640,45``, shared with bench_beam) with a script beam search handles badly
(SCA 2002 Example 2: the target location changes 4 s in): beam search on the
same objective at growing widths (the reference: the widest, its cost for the
time it takes) against beam 10,000 + subsequence replacement given the same
total time;
the cost over time is plotted in docs/figures/animate.png. And two mice
crossing paths (issue 15, item 3): ``vsprite animate`` on a two-sprite script,
each sprite's deviation from its path, distance from its end, the frames whose
alpha overlap, replays and natural runs.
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
#: Two mice crossing paths at the centre, B setting off 2 s after A (9 s; each
#: path takes about 5.5 s at the median speed, then the mouse stays at its
#: end). Setting off together, B's start beam goes round A the wrong way and
#: never gets back (0 overlap frames but B 2.9 body lengths short of its end).
CROSSING = {"sprites": [
    {"frames": 270, "start": [130, 130], "terms": [{"type": "path", "points": [[130, 130], [510, 370]]},
                                                  {"type": "arrive"}]},
    {"frames": 270, "start": [510, 130], "terms": [{"type": "location", "at": [510, 130], "to": 60},
                                                  {"type": "path", "points": [[510, 130], [130, 370]], "from": 60},
                                                  {"type": "arrive"}]}]}
#: Replacement seconds and start beam of the crossing (beam 10,000 takes
#: minutes per sprite on 2 shared cores; the moves repair a narrow start).
CROSSING_SECONDS, CROSSING_BEAM = 40.0, 2000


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


def path_deviation(xy: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(L,) float64 distance (px) of each position (L, 2) to the polyline ``points`` (M, 2)."""
    a, b = points[:-1], points[1:]
    ab = b - a
    t = np.clip(np.einsum("lmi,mi->lm", xy[:, None] - a, ab) / np.maximum((ab ** 2).sum(1), 1e-12), 0, 1)
    return np.linalg.norm(xy[:, None] - (a + t[..., None] * ab), axis=-1).min(1)


def crossing(folder, out_json) -> tuple[dict, float]:
    """``vsprite animate`` of :data:`CROSSING` on ``folder`` into ``out_json``:
    (the Sequence JSON, seconds)."""
    from videosprites.project.script import animate

    spec = out_json.with_name("crossing.script.json")
    spec.write_text(__import__("json").dumps(CROSSING))
    t0 = time.perf_counter()
    doc = animate(folder, spec, out_json, seconds=CROSSING_SECONDS, beam=CROSSING_BEAM)
    return doc, time.perf_counter() - t0


def crossing_row(folder, body: float) -> dict:
    """The bench row of :func:`crossing` (body: body length, px)."""
    doc, secs = crossing(folder, folder.parent / "crossing.out.json")
    parts = []
    for n, (sp, script) in enumerate(zip(doc["sprites"], CROSSING["sprites"])):
        xy = np.array([[f["x"], f["y"]] for f in sp["frames"]])
        pts = next(np.array(t["points"], np.float64) for t in script["terms"] if t["type"] == "path")
        dev = path_deviation(xy, pts) / body
        end = np.linalg.norm(xy[-1] - pts[-1]) / body
        m = sp["measures"]
        parts.append(f"{'AB'[n]}: path deviation mean {dev.mean():.2f} max {dev.max():.2f} bl, end "
                     f"{end:.2f} bl off (at {xy[-1, 0]:.0f},{xy[-1, 1]:.0f}), replayed {100 * m['revisit_share']:.0f} %, "
                     f"natural run {m['mean_natural_run']:.1f}")
    return row("animate", f"two mice crossing paths, {CROSSING['sprites'][0]['frames']} frames (vsprite animate, "
               f"--beam {CROSSING_BEAM} --time {CROSSING_SECONDS:g})", f"{doc['overlap']['frames']} overlap frames",
               "target 0 overlap, both paths followed to their end", f"{secs:.0f} s",
               notes="; ".join(parts) + "; positions of the Sequence JSON, body length "
                     f"{body:.1f} px, deviation from the polyline")


def _natural(lib, samples) -> dict:
    """The naturalness measures of ``samples`` with the share of visible jumps
    (as :func:`~benchmarks.bench_beam.naturalness_text` reads them)."""
    from videosprites.motion.quality import jump_visibility, naturalness

    return {**naturalness(lib, samples), "jump_visibility": jump_visibility(lib, samples)["share"]}


def run(quick: bool) -> list[dict]:
    from videosprites.motion.animate import load_scripts
    from videosprites.project.script import load_scripting_project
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
    example2 = row("animate", f"mouse, target location changes 4 s in (SCA 2002 Ex. 2), 300 frames; "
                   f"beam {START} + replacement vs beam {ref_width}, same time ({ref_s:.1f} s)",
                f"cost {out.cost:.0f}", f"beam {ref_width}: cost {ref_cost:.0f}", f"{ref_cost / out.cost:.2f}×",
                notes=f"beam widths {', '.join(f'{w}: {c:.0f} in {t:.1f} s' for w, t, c, _ in beams)}; "
                      f"replacement from {out.history[0][1]:.0f}: {out.accepted}/{out.moves} moves kept, "
                      f"{per_s:.0f} cost/s on average (first move {gain[0] if gain else 0:.0f}/s); ours "
                      f"{naturalness_text(_natural(lib, out.samples))}; beam {ref_width} "
                      f"{naturalness_text(_natural(lib, ref_seq))}; figure docs/figures/animate.png")
    return [example2, crossing_row(folder, obj.scale.body)]
