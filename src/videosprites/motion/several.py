"""Several sprites with an anti-collision term, optimised in turns (Schödl &
Essa, "Controlled Animation of Video Sprites", SCA 2002: two hamsters).

Each sprite has its own script (:mod:`videosprites.motion.objective`) on the
same library. Sprite s adds an ``apart`` term: at frame k it pays
1 + (reach − d) / L whenever its centroid is closer than reach = r_s + r_t(k)
to sprite t's centroid, with r_t(k) the radius of the disc about the centroid
that holds every pixel of the sample t shows (:func:`sprite_radius`) and r_s
the largest such radius of the library. Discs that do not meet cannot
overlap, so a sequence whose apart terms are all zero has no alpha overlap.
The sprites start from beam searches in turn (each seeing those before it),
then take turns of subsequence replacement (:func:`videosprites.motion.replace.optimise`)
against the others' current positions.

Positions are screen coordinates (x, y) with y down, in source-video pixels.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .objective import Objective, Term
from .replace import objective_beam, optimise

#: Weight of the apart term (units of τ per frame, see objective).
APART_WEIGHT = 64.0
#: Turns of replacement per sprite.
ROUNDS = 2


def sprite_radius(lib) -> np.ndarray:
    """(N,) float64: distance from each sample's centroid to its farthest pixel
    with alpha > 0, plus one pixel (px)."""
    out = np.zeros(lib.n)
    for i in range(lib.n):
        y, x = np.nonzero(lib.crop(i)[..., 3])
        c = lib.centroid_in_crop(i)
        out[i] = np.sqrt(((x - c[0]) ** 2 + (y - c[1]) ** 2).max(initial=0.0)) + 1.0
    return out


def with_apart(obj: Objective, others: list[tuple[np.ndarray, np.ndarray]], own_radius: float,
               weight: float = APART_WEIGHT) -> Objective:
    """``obj`` plus the apart term against ``others``: [(positions (L, 2), radius (L,)), …]."""
    if not others:
        return obj
    pos = np.stack([p for p, _ in others])
    reach = np.stack([r for _, r in others]) + own_radius
    term = Term("apart", weight, 0, obj.frames, {"others": pos, "reach": reach})
    return dataclasses.replace(obj, terms=[*obj.terms, term])


def optimise_several(graph, velocity: np.ndarray, radius: np.ndarray, objectives: list[Objective], *,
                     seconds: float, beam: int, seed: int = 0, rounds: int = ROUNDS,
                     quiet: bool = True, clock=None) -> list[np.ndarray]:
    """(L,) int64 sequences, one per objective, optimised in turns (module notes).

    radius : (N,) float64 :func:`sprite_radius`; seconds : total replacement
    time; clock : as :func:`~videosprites.motion.replace.optimise` (None: wall time).
    """
    timing = {} if clock is None else {"clock": clock}
    own = float(radius[graph.alive].max()) if graph.alive.any() else float(radius.max())
    seqs: list[np.ndarray] = []
    for obj in objectives:
        placed = [(o.positions(velocity, s), radius[s]) for o, s in zip(objectives, seqs)]
        seqs.append(objective_beam(graph, velocity, with_apart(obj, placed, own), beam=beam))
    share = seconds / max(rounds * len(objectives), 1)
    for r in range(rounds):
        for s, obj in enumerate(objectives):
            placed = [(o.positions(velocity, q), radius[q]) for t, (o, q) in enumerate(zip(objectives, seqs))
                      if t != s]
            seqs[s] = optimise(graph, velocity, with_apart(obj, placed, own), seqs[s], seconds=share,
                               seed=seed + r * len(objectives) + s, quiet=quiet, **timing).samples
    return seqs


def alpha_overlap(lib, samples: list[np.ndarray], positions: list[np.ndarray]) -> np.ndarray:
    """(L,) int64 pixels per frame where two sprites' alpha are both > 0, each
    crop placed with its top-left at the rounded position − centroid-in-crop
    (the truth the apart term must meet; a disc test would only bound it)."""
    L = samples[0].shape[0]
    out = np.zeros(L, np.int64)
    for k in range(L):
        boxes = []
        for s, p in zip(samples, positions):
            i = int(s[k])
            x0, y0 = np.round(p[k] - lib.centroid_in_crop(i)).astype(int)
            boxes.append((x0, y0, lib.crop(i)[..., 3] > 0))
        for a in range(len(boxes)):
            for b in range(a + 1, len(boxes)):
                out[k] += _overlap(boxes[a], boxes[b])
    return out


def _overlap(a, b) -> int:
    """Pixels set in both masks ((x0, y0, (h, w) bool) each, in frame px)."""
    (ax, ay, am), (bx, by, bm) = a, b
    x0, y0 = max(ax, bx), max(ay, by)
    x1, y1 = min(ax + am.shape[1], bx + bm.shape[1]), min(ay + am.shape[0], by + bm.shape[0])
    if x1 <= x0 or y1 <= y0:
        return 0
    return int(np.count_nonzero(am[y0 - ay:y1 - ay, x0 - ax:x1 - ax] & bm[y0 - by:y1 - by, x0 - bx:x1 - bx]))
