"""Several sprites with an anti-collision term, optimised in turns (Schödl &
Essa, "Controlled Animation of Video Sprites", SCA 2002: two hamsters).

Each sprite has its own script (:mod:`videosprites.motion.objective`) on the
same library. Every sample's alpha is covered by :data:`DISCS` discs along its
body axis (:func:`sprite_discs`: a mouse's body and its tail). Sprite s adds
an ``apart`` term: at frame k it pays 1 + depth / L whenever one of the discs
of the sample it shows overlaps one of the discs of the sample sprite t shows
there, by ``depth`` px at most. Discs that do not meet cannot overlap, so a
sequence whose apart terms are all zero has no alpha overlap; one disc about
the centroid would be as safe but, for a mouse whose tail reaches 160 px from
its centroid, would keep the two 320 px apart: more than half the canvas.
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
APART_WEIGHT = 1024.0
#: Turns of replacement per sprite.
ROUNDS = 2
#: Discs per sample of the apart term (:func:`sprite_discs`).
DISCS = 4


def sprite_discs(lib, count: int = DISCS) -> tuple[np.ndarray, np.ndarray]:
    """Discs that cover each sample's alpha: its pixels with alpha > 0 split
    into ``count`` bins of equal size along their major axis, each bin's disc
    centred at its mean with radius its farthest pixel plus one pixel (the
    rounding of both sprites' placement).

    Returns
    -------
    offset : (N, count, 2) float64 disc centres (x, y) relative to the centroid, px.
    radius : (N, count) float64 px (0 for a sample without alpha).
    """
    offset, radius = np.zeros((lib.n, count, 2)), np.zeros((lib.n, count))
    for i in range(lib.n):
        y, x = np.nonzero(lib.crop(i)[..., 3])
        if x.size == 0:
            continue
        xy = np.stack([x, y], axis=1) - lib.centroid_in_crop(i)
        axis = np.linalg.eigh(np.cov(xy.T) if x.size > 1 else np.eye(2))[1][:, -1]
        for q, part in enumerate(np.array_split(np.argsort(xy @ axis, kind="stable"), count)):
            if part.size:
                offset[i, q] = xy[part].mean(0)
                radius[i, q] = np.linalg.norm(xy[part] - offset[i, q], axis=1).max() + 1.0
            else:   # fewer pixels than discs: repeat the first
                offset[i, q], radius[i, q] = offset[i, 0], radius[i, 0]
    return offset, radius


def with_apart(obj: Objective, others: list[tuple[np.ndarray, np.ndarray]], discs: tuple[np.ndarray, np.ndarray],
               weight: float = APART_WEIGHT) -> Objective:
    """``obj`` plus the apart term against ``others``: [(positions (L, 2),
    samples (L,)), …], with ``discs`` = :func:`sprite_discs`."""
    if not others:
        return obj
    offset, radius = discs
    centres = np.stack([p[:, None] + offset[q] for p, q in others])
    radii = np.stack([radius[q] for _, q in others])
    term = Term("apart", weight, 0, obj.frames, {"centres": centres, "radii": radii, "offset": offset,
                                                  "radius": radius})
    return dataclasses.replace(obj, terms=[*obj.terms, term])


def optimise_several(graph, velocity: np.ndarray, discs: tuple[np.ndarray, np.ndarray], objectives: list[Objective],
                     *, seconds: float, beam: int, seed: int = 0, rounds: int = ROUNDS,
                     quiet: bool = True, clock=None) -> list[np.ndarray]:
    """(L,) int64 sequences, one per objective, optimised in turns (module notes).

    discs : :func:`sprite_discs`; seconds : total replacement time; clock : as
    :func:`~videosprites.motion.replace.optimise` (None: wall time).
    """
    timing = {} if clock is None else {"clock": clock}
    seqs: list[np.ndarray] = []
    for obj in objectives:
        placed = [(o.positions(velocity, s), s) for o, s in zip(objectives, seqs)]
        seqs.append(objective_beam(graph, velocity, with_apart(obj, placed, discs), beam=beam))
    share = seconds / max(rounds * len(objectives), 1)
    for r in range(rounds):
        for s, obj in enumerate(objectives):
            placed = [(o.positions(velocity, q), q) for t, (o, q) in enumerate(zip(objectives, seqs)) if t != s]
            seqs[s] = optimise(graph, velocity, with_apart(obj, placed, discs), seqs[s], seconds=share,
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
