"""The operating point of the learned metric chosen with the transition graph in
view (issue 12): the decision threshold that accepts as few bad transitions as the
labels allow while the graph T_ij = ½·D_i,j−1 + ½·D_i+1,j (Schödl & Essa 2000,
§2) still keeps most samples alive.

A threshold θ accepts transition i→j when both of its pairs score at least θ, i.e.
when its *margin* m_ij = min(decision(x_i,j−1), decision(x_i+1,j)) ≥ θ. Lowering θ
only adds transitions, so the share of samples the graph keeps (the largest
strongly connected part, :func:`graph.remove_dead_ends`, counting only samples
with at least ``min_successors`` successors in it) never shrinks: the highest θ
that keeps ``coverage`` of the *usable* samples (:func:`usable_count`: those with
a natural successor; flagged samples and run ends can have no transition) is
found by bisection over the sorted margins. The paper fixes neither the threshold nor what "enough transitions"
means; docs/how-it-works.md gives the choice.
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .graph import TransitionGraph, remove_dead_ends

#: Share of the samples the graph should keep alive.
COVERAGE = 0.9
#: Below this share ``vsprite train`` and ``make`` warn.
WARN_COVERAGE = 0.8
#: Successors (natural one included) a kept sample needs to count as alive.
MIN_SUCCESSORS = 2
#: Most false positives (share of the unacceptable training labels accepted) the
#: coverage may cost; past it the threshold stays here and a warning says so.
FP_MAX = 0.25
#: Best transitions per sample (by margin) that the coverage search looks at.
TOP_K = 48


def top_margins(m: np.ndarray, valid: np.ndarray, k: int = TOP_K) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row the ``k`` transitions of highest margin.

    Parameters
    ----------
    m : (R, N) float ndarray
        Margin of transition r→c (anything where ``valid`` is False).
    valid : (R, N) bool ndarray
    k : int

    Returns
    -------
    rows, cols : (E,) int64 ndarrays; margin : (E,) float64 ndarray.
    """
    m = np.where(valid, m, -np.inf)
    k = min(k, m.shape[1])
    top = np.argpartition(-m, k - 1, axis=1)[:, :k] if k < m.shape[1] else np.broadcast_to(
        np.arange(m.shape[1]), m.shape)
    rows = np.repeat(np.arange(m.shape[0]), top.shape[1])
    cols = top.ravel()
    val = m[rows, cols]
    ok = np.isfinite(val)
    return rows[ok].astype(np.int64), cols[ok].astype(np.int64), val[ok].astype(np.float64)


def dense_margins(score: np.ndarray, has_next: np.ndarray, *, k: int = TOP_K, block: int = 512):
    """Margins of the best ``k`` transitions per sample from the (N, N) pair
    decisions ``score``: m_ij = min(score[i, j−1], score[i+1, j]) over candidate
    transitions (i has a successor, j a predecessor, j ≠ i+1). Row blocks keep
    memory O(block·N).

    Returns
    -------
    rows, cols : (E,) int64; margin : (E,) float64 (see :func:`top_margins`).
    """
    n = has_next.size
    parts = []
    for r0 in range(0, n - 1, block):
        i = np.arange(r0, min(r0 + block, n - 1))
        m = np.full((i.size, n), -np.inf, np.float32)
        m[:, 1:] = np.minimum(score[i, :-1], score[i + 1, 1:])
        valid = has_next[i, None] & np.r_[False, has_next[:-1]][None, :]
        valid[np.arange(i.size), i + 1] = False
        r, c, v = top_margins(m, valid, k)
        parts.append((r + r0, c, v))
    return tuple(np.concatenate(p) for p in zip(*parts)) if parts else (
        np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))


def usable_count(has_next: np.ndarray) -> int:
    """Samples that can be alive at all: those with a natural successor ((N,) bool
    ``has_next``). A flagged sample (``SpriteLibrary.has_next``), its predecessor
    and the last sample of a run have no transition out, so no threshold can keep
    them; the coverage target counts only the others."""
    return int(np.count_nonzero(has_next))


def alive(has_next: np.ndarray, rows: np.ndarray, cols: np.ndarray, *,
          min_successors: int = MIN_SUCCESSORS) -> np.ndarray:
    """(N,) bool: samples of the graph of transitions (rows → cols) plus every
    natural successor that stay after dead-end removal and have at least
    ``min_successors`` successors among the kept samples."""
    n = has_next.size
    nat = np.flatnonzero(has_next[:-1])
    graph = remove_dead_ends(TransitionGraph.from_edges(np.r_[rows, nat], np.r_[cols, nat + 1],
                                                        np.zeros(rows.size + nat.size), n=n))
    deg = np.diff(graph.indptr)  # dead-end removal dropped edges into removed samples
    return graph.alive & (deg >= min_successors)


def coverage_threshold(has_next: np.ndarray, rows: np.ndarray, cols: np.ndarray, margin: np.ndarray, *,
                       coverage: float = COVERAGE, min_successors: int = MIN_SUCCESSORS) -> float:
    """The highest threshold θ at which the transitions with margin ≥ θ keep at
    least ``coverage`` of the usable samples (:func:`usable_count`) :func:`alive`;
    −inf when even all of them do not."""
    if not 0 < coverage <= 1:
        raise ParameterError(f"coverage must be in (0, 1], got {coverage!r}")
    order = np.argsort(-margin, kind="stable")
    rows, cols, margin = rows[order], cols[order], margin[order]
    need = coverage * usable_count(has_next)

    def enough(count: int) -> bool:
        return alive(has_next, rows[:count], cols[:count], min_successors=min_successors).sum() >= need

    if not enough(margin.size):
        return -np.inf
    lo, hi = 0, margin.size          # enough(hi) holds; find the shortest prefix that is enough
    while lo < hi:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if enough(mid) else (mid + 1, hi)
    return float(margin[hi - 1]) if hi else np.inf


def choose_threshold(neg_scores: np.ndarray, has_next: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                     margin: np.ndarray, *, threshold: float = 0.0, fp_target: float | None = 0.01,
                     coverage: float | None = COVERAGE, fp_max: float = FP_MAX,
                     min_successors: int = MIN_SUCCESSORS) -> dict:
    """The operating point: the threshold of the FP target (at most ``fp_target``
    of the unacceptable training transitions accepted, never below ``threshold``),
    lowered where the graph would keep fewer than ``coverage`` of the samples,
    but never so far that more than ``fp_max`` of them are accepted.

    Parameters
    ----------
    neg_scores : (M0,) float decisions of the unacceptable training transitions.
    has_next : (N,) bool; rows, cols, margin : (E,) candidate transitions and
        margins (:func:`dense_margins`, ``candidate_graph.candidate_margins``).
    threshold, fp_target, coverage, fp_max, min_successors : see above
        (``coverage`` None: the FP target alone).

    Returns
    -------
    dict: ``threshold``, ``chosen_by`` ("fp_target", "coverage" or "fp_max"),
    ``fp_rate_train`` (share of ``neg_scores`` ≥ threshold), ``coverage_target``.
    """
    neg = np.sort(np.asarray(neg_scores, np.float64))[::-1]
    if fp_target is not None and not 0 < fp_target < 1:
        raise ParameterError(f"fp_target must be in (0, 1) or None, got {fp_target!r}")
    if not 0 < fp_max < 1:
        raise ParameterError(f"fp_max must be in (0, 1), got {fp_max!r}")

    def at_fp(share: float) -> float:   # accept only the negatives scoring above neg[k]
        return float(np.nextafter(neg[min(int(share * neg.size), neg.size - 1)], np.inf))

    theta, by = (max(float(threshold), at_fp(fp_target)), "fp_target") if fp_target is not None else (
        float(threshold), "threshold")
    if coverage is not None:
        cov = coverage_threshold(has_next, rows, cols, margin, coverage=coverage,
                                 min_successors=min_successors)
        if cov < theta:
            floor = at_fp(fp_max)
            theta, by = (cov, "coverage") if cov >= floor else (min(theta, floor), "fp_max")
    return {"threshold": theta, "chosen_by": by, "fp_rate_train": float(np.mean(neg >= theta)),
            "coverage_target": coverage, "min_successors": min_successors}


def usable_of(graph: dict) -> int:
    """Usable samples of a training report's ``graph`` (reports before
    ``samples_usable`` existed: all samples)."""
    return int(graph.get("samples_usable", graph["samples"]))


def coverage_line(graph: dict) -> str:
    """'graph keeps N of M samples (X %)' of a training report's ``graph``, and
    the share of the usable samples with a choice of successor."""
    n, usable = max(graph["samples"], 1), usable_of(graph)
    left_out = "" if usable == graph["samples"] else (
        f"; {graph['samples'] - usable} flagged or run ends can have no transition")
    return (f"graph keeps {graph['samples_kept']} of {graph['samples']} samples "
            f"({100 * graph['samples_kept'] / n:.0f} %), {graph['samples_alive']} "
            f"({100 * graph['samples_alive'] / max(usable, 1):.0f} % of the {usable} usable) "
            f"with a choice of successor{left_out}")


def coverage_warning(report: dict, folder="DIR") -> str | None:
    """One line with the remedy when the graph keeps fewer than WARN_COVERAGE
    of the usable samples alive, else None."""
    g, op = report["graph"], report["operating_point"]
    if g["samples_alive"] >= WARN_COVERAGE * usable_of(g):
        return None
    why = (f"even accepting {100 * op['fp_rate_train']:.0f} % of the bad training transitions"
           if op["chosen_by"] == "fp_max" else "at this operating point")
    return (f"warning: {coverage_line(g)} {why}: label more pairs with `vsprite label {folder}` "
            "(it proposes the uncertain ones first, including the rough estimator's guesses), "
            "or accept more with `vsprite train --fp-max`")


def report_lines(r: dict, folder="DIR") -> list[str]:
    """What ``vsprite train`` (and ``make``) say about a training report: held-out
    scores and the labels they are measured against, the graph's coverage and
    the operating point, and the :func:`coverage_warning`."""
    held, g, op = r["held_out"], r["graph"], r["operating_point"]
    out = [f"  {name:>7}: ROC AUC {held[name]['auc']:.3f}, FP {100 * held[name]['fp_rate']:.1f} %, "
           f"FN {100 * held[name]['fn_rate']:.1f} % (held out: {held['n']['1']} + {held['n']['0']})"
           for name in ("learned", "l2")]
    out.append(f"  measured against {held['against']}")
    out.append(f"{coverage_line(g)}, {g['edges']} transitions; threshold {op['threshold']:.3g} "
               f"(by {op['chosen_by'].replace('_', ' ')}, accepts {100 * op['fp_rate_train']:.1f} % of the "
               "bad training transitions)")
    warning = coverage_warning(r, folder)
    return out + ([warning] if warning else [])


def summary_line(r: dict) -> str:
    """``make``'s one line about a training report (:func:`report_lines` in full)."""
    held = r["held_out"]
    return (f"held-out ROC AUC {held['learned']['auc']:.3f} (L2 alone {held['l2']['auc']:.3f}) against "
            f"{held['against']}; {coverage_line(r['graph'])}")
