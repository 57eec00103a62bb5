"""The scripting stages over a project folder: ``vsprite path``
(:func:`script_path`, §3 of the paper) and ``vsprite animate`` (:func:`animate`,
SCA 2002), and :func:`load_scripting_project`, the trained project that they and
the control stages start from. The searches they run (``motion.beam``,
``motion.replace``, ``motion.several``) take arrays."""
from __future__ import annotations

import pathlib
import time

import numpy as np

from .. import _store
from ..errors import InputError, ParameterError
from ..library import SpriteLibrary
from ..motion.animate import START_BEAM, animate_several, load_scripts, sequence_doc
from ..motion.beam import MERGE_PX, Result, beam_search, default_max_steps, default_weights
from ..motion.path import Path
from ..motion.path_files import load_path
from ..motion.quality import body_length, naturalness_warnings, path_measures, revisit_window
from ..motion.replace import objective_beam, optimise
from ..motion.revisit import PATH_REVISIT_COST_TAU
from ..motion.turns import body_headings, library_graph
from ..plots import path_figure
from ..render.compose import source_size
from ..similarity.graph import TransitionGraph, synthesis_graph

#: Warn when the trajectory strays farther than this from the path (the paper's maze).
WARN_DEVIATION_BL = 0.5


def load_scripting_project(folder: str | pathlib.Path, *, stack: bool = True):
    """(SpriteLibrary, TransitionGraph as trained) of a project folder, the
    analysis stack only with ``stack``; raises when transitions.h5 is missing,
    stale (its sprites, features or labels changed since ``vsprite train``) or
    of another library."""
    folder = pathlib.Path(folder)
    tpath = _store.require(folder / "transitions.h5")
    graph = TransitionGraph.load(tpath)
    with _store.open_checked(tpath, kind="transitions", format_version=1, datasets=()) as f:
        _store.check_fresh(tpath, _store.inputs_of(f), folder)
    lib = SpriteLibrary.load(folder / "sprites.h5", stack=stack)
    if lib.n != graph.n:
        raise InputError(f"{tpath} has {graph.n} samples but sprites.h5 has {lib.n}: "
                         f"rerun `vsprite train {folder}`")
    return lib, graph


def sequence_json(lib, path: Path, result: Result, measures: dict, params: dict) -> dict:
    """The Sequence JSON document (docs/file-formats.md) of a path-following result."""
    fr = result.frames
    frames = [{"sample": int(s), "x": round(float(x), 4), "y": round(float(y), 4),
               "segment": int(g), "T": round(float(t), 6), "angle": round(float(a), 6),
               "distance": round(float(d), 4), "cost": round(float(c), 6)}
              for s, x, y, g, t, a, d, c in zip(result.samples, fr["x"], fr["y"], fr["segment"],
                                                 fr["T"], fr["angle"], fr["distance"], fr["cost"])]
    search = {"cost": result.cost, "finished": result.finished, "stopped": result.stopped,
              "steps": result.steps}
    return {"canvas": list(path.canvas), "fps": float(lib.fps), "frames": frames,
            "path": path.to_json(), "measures": measures, "params": params, "search": search,
            "warnings": path_warnings(result, measures)}


def path_warnings(result: Result, measures: dict) -> list[str]:
    """Sentences telling the user the path was followed poorly or the motion
    does not look alive (empty when fine)."""
    out = []
    if not result.finished:
        out.append(f"the path was not completed within the step limit ({result.steps} steps): the "
                   f"best partial sequence covers {100 * measures['progress']:.0f} % of it — raise "
                   "--max-steps or check the path")
    if measures["max_deviation_bl"] > WARN_DEVIATION_BL:
        out.append(f"the path is followed poorly: max deviation {measures['max_deviation_bl']:.2f} "
                   f"body lengths (> {WARN_DEVIATION_BL}); the library may lack samples moving in "
                   "some of its directions, or try a larger --w2")
    return out + naturalness_warnings(measures)


def script_path(folder: str | pathlib.Path, spec: str | pathlib.Path, out: str | pathlib.Path, *,
                beam: int = 50_000, w1: float | None = None, w2: float | None = None,
                max_steps: int | None = None, merge: float = MERGE_PX, jump_cost: float | None = None,
                revisit_cost: float = PATH_REVISIT_COST_TAU, quiet: bool = True) -> dict:
    """``vsprite path``: follow a path with the project's sprites (§3 of the paper).

    Parameters
    ----------
    folder : project folder with ``sprites.h5`` and ``transitions.h5``.
    spec : path file (.json / .svg) or inline points ``"x,y x,y ..."`` (screen px,
        y down; canvas: the source video's size unless the file gives one).
    out : Sequence JSON to write (atomically).
    beam, max_steps, merge : see :func:`~videosprites.motion.beam.beam_search`.
    w1 : cost per radian; w2 : cost per px² (defaults: :func:`~videosprites.motion.beam.default_weights`).
    jump_cost : cost per non-natural transition in units of τ
        (:func:`~videosprites.similarity.graph.synthesis_graph`, which the search runs on;
        None: ``graph.JUMP_COST_TAU``).
    revisit_cost : ρ in units of τ, the cost of each frame that shows a sample
        already shown in the last ``quality.REVISIT_SECONDS`` (:mod:`videosprites.motion.revisit`).

    Returns
    -------
    The Sequence JSON document written to ``out``; its figure is written beside it
    (``out`` with the suffix ``.png``).
    """
    folder = pathlib.Path(folder)
    lib, trained = load_scripting_project(folder)
    heads = body_headings(lib)  # once, for the turn costs and the measures
    graph = library_graph(trained, lib, jump_cost=jump_cost, heads=heads)
    path = load_path(spec, canvas=source_size(lib))
    body = body_length(lib)
    d1, d2 = default_weights(graph, body)
    w1, w2 = (d1 if w1 is None else w1), (d2 if w2 is None else w2)
    if not (np.isfinite(revisit_cost) and revisit_cost >= 0):
        raise ParameterError(f"--revisit-cost must be a number ≥ 0, got {revisit_cost!r}")
    rho, window = revisit_cost * graph.tau, revisit_window(lib)
    result = beam_search(graph, lib.velocity, path, w1=w1, w2=w2, beam=beam, max_steps=max_steps,
                         merge=merge, revisit=rho, window=window, quiet=quiet)
    measures = path_measures(lib, path, dict(result.frames, sample=result.samples),
                             finished=result.finished, body=body, heads=heads)
    params = {"beam": beam, "merge_px": merge, "w1": w1, "w2": w2, "w2_body_length2": w2 * body ** 2,
              "jump_cost": graph.info["jump_cost"], "band": graph.info["band"],
              "turn_cost": graph.info["turn_cost"], "revisit_cost": rho, "revisit_window": window,
              "max_steps": max_steps or default_max_steps(lib.velocity, graph.alive, path)}
    doc = sequence_json(lib, path, result, measures, params)
    _store.write_json(out, doc)
    path_figure(path.points, path.canvas, result.frames, pathlib.Path(out).with_suffix(".png"),
                w1=w1, w2=w2)
    return doc


# ---------------------------------------------------------------- vsprite animate

def animate(folder: str | pathlib.Path, script: str | pathlib.Path, out: str | pathlib.Path, *,
            seconds: float = 10.0, beam: int = START_BEAM, seed: int = 0, quiet: bool = True) -> dict:
    """``vsprite animate``: optimise a script on a project's sprites and write
    the Sequence JSON ``out`` (atomically).

    Parameters
    ----------
    folder : project folder with ``sprites.h5`` and ``transitions.h5``.
    script : script JSON (see :mod:`videosprites.motion.objective`).
    out : Sequence JSON to write.
    seconds : time budget of the replacement moves after the beam search.
    beam : beam width of the start; seed : random seed of the moves.

    Returns
    -------
    The document written; ``search`` holds the beam's cost, the final cost and
    the history [(seconds, cost), …].
    """
    lib, trained = load_scripting_project(folder)
    graph = synthesis_graph(trained, lib.has_next())
    objs = load_scripts(script, lib, graph)
    if len(objs) > 1:
        doc = animate_several(lib, graph, objs, seconds=seconds, beam=beam, seed=seed, quiet=quiet)
        _store.write_json(out, doc)
        return doc
    obj = objs[0]
    t0 = time.perf_counter()
    start = objective_beam(graph, lib.velocity, obj, beam=beam)
    beam_s = time.perf_counter() - t0
    result = optimise(graph, lib.velocity, obj, start, seconds=seconds, seed=seed, quiet=quiet)
    costs = obj.costs(graph, lib.velocity, result.samples)
    search = {"beam_cost": result.history[0][1], "beam_seconds": round(beam_s, 3), "cost": result.cost,
              "moves": result.moves, "accepted": result.accepted,
              "history": [[round(t, 3), round(c, 4)] for t, c in result.history]}
    params = {"beam": beam, "seconds": seconds, "seed": seed, "tau": obj.scale.tau,
              "body_length": obj.scale.body, "median_speed": obj.scale.speed}
    doc = sequence_doc(lib, obj, result.samples, costs, search, params)
    _store.write_json(out, doc)
    return doc
