"""The learning stages over a project folder: ``vsprite features``
(:func:`features_stage`), ``vsprite label --truth/--estimate`` (:func:`label_folder`)
and ``vsprite train`` (:func:`train`). They read and write the project files; the
algorithms they call (``similarity.features``, ``.candidates``, ``.labels``,
``.metric``, ``.operating``, ``.source``) take and return arrays."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import _store
from ..errors import ParameterError
from ..library import FORMAT_VERSION as SPRITES_VERSION, SpriteLibrary
from ..similarity import candidates as sparse
from ..similarity.features import BLOCK, compute_features
from ..similarity.graph import TransitionGraph
from ..similarity.labels import N_PAIRS, LabelStore, truth_labels
from ..similarity.metric import (TransitionClassifier, check_label_counts, held_out_report, source_of,
                                 usable_labels)
from ..similarity.operating import COVERAGE, FP_MAX, choose_threshold, usable_count
from ..similarity.source import feature_source


# ---------------------------------------------------------------- vsprite features

def use_sparse(n: int, *, candidates: int | None = None, dense: bool = False) -> bool:
    """Whether ``vsprite features`` takes the candidate path: ``--candidates K``
    forces it, ``--dense`` forbids it, else above
    :data:`~videosprites.similarity.candidates.SPARSE_ABOVE` samples."""
    if dense and candidates is not None:
        raise ParameterError("--dense and --candidates exclude each other; pass one of them")
    return candidates is not None or (not dense and n > sparse.SPARSE_ABOVE)


def features_stage(folder: str | os.PathLike, *, candidates: int | None = None, dense: bool = False,
                   dask: str | None = None, block: int | None = None, l2_filter: int = 0,
                   quiet: bool = True) -> Path:
    """``vsprite features DIR``: the dense ``features.h5`` for small libraries
    (:func:`~videosprites.similarity.features.compute_features`), the candidate
    path (``candidates.h5``, :func:`~videosprites.similarity.candidates.compute_candidates`)
    above :func:`use_sparse`'s threshold, with ``candidates`` (K) or with ``dask``
    (which farms out candidate blocks); ``dense`` forces ``features.h5``."""
    with _store.open_checked(Path(folder) / "sprites.h5", kind="sprites", format_version=SPRITES_VERSION,
                             datasets=("frame",)) as f:
        n = int(f["frame"].shape[0])
    if dense and dask:
        raise ParameterError("--dask runs the candidate path; drop --dense (or --dask)")
    if dask or use_sparse(n, candidates=candidates, dense=dense):
        if l2_filter:
            raise ParameterError(f"--l2-filter works on the dense features only, and {n} samples take the "
                                 "candidate path; add --dense or drop --l2-filter")
        return sparse.compute_candidates(folder, k=candidates, dask=dask, quiet=quiet,
                                         block=block or (sparse.DASK_BLOCK if dask else sparse.ROW_BLOCK))
    return compute_features(folder, block=block or BLOCK, l2_filter=l2_filter, quiet=quiet)


# ---------------------------------------------------------------- vsprite label --truth / --estimate

def label_folder(folder: str | os.PathLike, *, truth: str | os.PathLike | None = None,
                 n_pairs: int = N_PAIRS, seed: int = 0) -> dict:
    """Append machine-made labels to ``DIR/labels.jsonl`` without a person:
    ground truth from a synthetic pose CSV (``truth``), else the rough
    estimator (needs ``features.h5`` or ``candidates.h5``). Pairs that already have a label are left
    alone. Returns ``{"source", "written", "labels": counts, "skipped"}``."""
    folder = Path(folder)
    if not (isinstance(n_pairs, int) and n_pairs >= 2):
        raise ParameterError(f"--pairs must be a whole number ≥ 2, got {n_pairs!r}")
    lib = SpriteLibrary.load(_store.require(folder / "sprites.h5"), stack=False)
    if truth is not None:
        from ..synth import load_pose

        new = truth_labels(lib, load_pose(truth), n_pairs=n_pairs, seed=seed)
    else:
        new = feature_source(folder, lib).rough_labels(n_pairs, seed)
    store = LabelStore(folder / "labels.jsonl", n=lib.n)
    written = store.extend(new)
    now = store.read()
    return {"source": "truth" if truth is not None else "estimate", "written": written,
            "labels": now.counts(), "skipped": now.skipped}


# ---------------------------------------------------------------- vsprite train

def train(folder, *, C: float = 1.0, threshold: float = 0.0, fp_target: float | None = 0.01,
          coverage: float | None = COVERAGE, fp_max: float = FP_MAX, k_best: int | None = None,
          test_size: float = 0.25, seed: int = 0, quiet: bool = True) -> dict:
    """``vsprite train DIR``: fit the transition classifier on ``labels.jsonl`` and
    write ``metric.json``, ``transitions.h5`` and ``out/roc.png``.

    Reads ``sprites.h5``, ``labels.jsonl`` and the features (:func:`feature_source`:
    ``features.h5``, or ``candidates.h5`` of ``vsprite features --candidates``). The held-out
    report (FP and FN rates, ROC AUC, the same for L2 alone, and which labels
    they are measured against) comes from a stratified split with
    ``test_size``, at the false-positive share of the final operating point;
    the saved classifier is fit on all labels. The operating point
    (:func:`operating.choose_threshold`) is ``threshold``, raised where needed so
    that at most ``fp_target`` of the unacceptable training labels are
    accepted, then lowered where the graph would keep fewer than ``coverage``
    of the samples alive (at most ``fp_max`` accepted); ``k_best`` caps
    transitions per sample.

    Returns
    -------
    dict
        The training report also stored in ``metric.json``.
    """
    from .. import _checks, plots
    from .._progress import bar

    folder = Path(folder)
    paths = {name: _store.require(folder / name) for name in ("sprites.h5", "labels.jsonl")}
    with bar(total=4, desc="train", quiet=quiet) as progress:
        lib = SpriteLibrary.load(paths["sprites.h5"], stack=False)
        source = feature_source(folder, lib)
        paths[source.name] = folder / source.name
        labels = LabelStore(paths["labels.jsonl"], n=lib.n).read()
        i, j, y = usable_labels(lib, labels)
        check_label_counts(y, folder=folder)
        X, X_l2 = source.transition_features(i, j), source.l2_transition(i, j)
        progress.update()
        clf = TransitionClassifier(C=C).fit(X, y)
        op = choose_threshold(clf.decision_function(X[y == 0]), lib.has_next(), *source.margins(clf),
                              threshold=threshold, fp_target=fp_target, coverage=coverage, fp_max=fp_max)
        clf.threshold = op["threshold"]
        held = held_out_report(X, X_l2, y, C=C, threshold=-np.inf,
                               fp_target=float(np.clip(op["fp_rate_train"], 1e-9, 0.999)),
                               test_size=test_size, seed=seed, source=source_of(labels, lib, i, j))
        progress.update()
        graph, accepted = source.graph(clf, k_best)
        progress.update()
        _checks.usable_graph(graph, folder, op["threshold"])
        report = _report(labels, y, held, graph, accepted, op, usable_count(lib.has_next()))
        inputs = {name: _store.sha256_file(paths[name]) for name in (source.name, "labels.jsonl")}
        params = {"C": C, "threshold": threshold, "fp_target": fp_target, "coverage": coverage,
                  "fp_max": fp_max, "k_best": k_best, "test_size": test_size, "seed": seed}
        graph.save(folder / "transitions.h5", params=params, inputs=inputs)  # metric.json names it
        _store.write_json(folder / "metric.json", {**clf.to_json(), "params": params, "inputs": {
            **inputs, "transitions.h5": _store.sha256_file(folder / "transitions.h5")}, "report": report})
        (folder / "transitions.h5.partial").unlink(missing_ok=True)   # sparse T's finished blocks
        plots.roc_figure({"learned metric": held["learned"], "L2 alone": held["l2"]},
                         folder / "out" / "roc.png")
        progress.update()
    return report


def _report(labels, y: np.ndarray, held: dict, graph: TransitionGraph, accepted: float, op: dict,
            usable: int) -> dict:
    """The training report of ``metric.json`` (ROC curves left out); ``usable``:
    ``operating.usable_count`` of the library."""
    strip = {name: {k: v for k, v in held[name].items() if k not in ("fpr", "tpr")}
             for name in ("learned", "l2")}
    deg = np.diff(graph.indptr)
    return {"labels": labels.counts(), "skipped_lines": labels.skipped,
            "used": {"0": int(np.sum(y == 0)), "1": int(np.sum(y == 1))},
            "unusable": int(len(labels) - y.size),
            "held_out": {k: v for k, v in held.items() if k not in ("learned", "l2")} | strip,
            "operating_point": op, "accepted_pair_fraction": accepted,
            "graph": {"samples": graph.n, "samples_usable": usable, "samples_kept": int(graph.alive.sum()),
                      "samples_alive": int(np.sum(graph.alive & (deg >= op["min_successors"]))),
                      "dead_ends_removed": graph.info["dead_ends_removed"], "edges": graph.n_edges}}
