"""The samples' runs, velocities and quality flags after :mod:`videosprites.extraction.extract`
has streamed a video, and the summary it gives the user.

Positions are screen coordinates (x, y) with y down, in source-video pixels.
"""
from __future__ import annotations

import numpy as np

from .track import FLAG_NAMES
from ..library import SpriteLibrary

VELOCITY_HALF = 2      # half-width of the derivative window, frames
AREA_FAR = 1.5         # area over (or under) its run's median beyond which a sample is flagged
SHAPE_FAR = 1.8        # the same for the alpha-mass radius (a sprite's extent)


def velocity(position: np.ndarray, run: np.ndarray, half: int = VELOCITY_HALF) -> np.ndarray:
    """Smoothed centroid velocity within each run, px/frame.

    The least-squares slope over a centred window of ±h frames,
    v_i = Σ_{k=1..h} k (p_{i+k} − p_{i−k}) / Σ_{k=1..h} 2k², where h = ``half``
    shrinks near a run's ends; the first and last sample of a run take a
    one-sided difference, a one-frame run has velocity 0.

    Parameters
    ----------
    position : (N, 2) float64 ndarray, (x, y) per sample, consecutive frames within a run.
    run : (N,) int ndarray, run id per sample (each run contiguous).

    Returns
    -------
    (N, 2) float64 ndarray.
    """
    n = len(position)
    idx = np.arange(n)
    starts = np.r_[0, np.flatnonzero(np.diff(run)) + 1] if n else np.zeros(0, int)
    lengths = np.diff(np.r_[starts, n])
    start, stop = np.repeat(starts, lengths), np.repeat(starts + lengths, lengths)
    h = np.minimum(half, np.minimum(idx - start, stop - 1 - idx))
    num, den = np.zeros((n, 2)), np.zeros(n)
    for k in range(1, half + 1):
        use = h >= k
        num += (use * k)[:, None] * (position[np.where(use, idx + k, idx)] - position[np.where(use, idx - k, idx)])
        den += use * 2.0 * k * k
    first, last = (h == 0) & (idx + 1 < stop), (h == 0) & (idx > start)
    num[first] = position[idx[first] + 1] - position[first]
    num[last] = position[last] - position[idx[last] - 1]
    den[first | last] = 1.0
    return num / np.maximum(den, 1.0)[:, None]


def runs(frames: np.ndarray, new_run: np.ndarray | None = None) -> np.ndarray:
    """Run id per sample: a new run starts wherever the frame indices skip
    (the object was missing there) or the tracker ended the run (``new_run``:
    a merge, a split, a flagged stretch began or ended).

    frames : (N,) int ndarray, increasing; new_run : (N,) bool or None → (N,) int32 ndarray.
    """
    cut = np.diff(frames) != 1
    if new_run is not None and len(frames):
        cut |= np.asarray(new_run, bool)[1:]
    return np.r_[0, np.cumsum(cut)].astype(np.int32)[: len(frames)]


def far_from_run(value: np.ndarray, run: np.ndarray, usable: np.ndarray, factor: float) -> np.ndarray:
    """(N,) bool: ``value`` is more than ``factor`` × (or less than 1/``factor`` ×)
    the median of its run's ``usable`` samples (all its samples when none is).

    value : (N,) float; run : (N,) int, contiguous runs; usable : (N,) bool.
    """
    out = np.zeros(len(value), bool)
    starts = np.r_[0, np.flatnonzero(np.diff(run)) + 1] if len(run) else np.zeros(0, int)
    for a, b in zip(starts, np.r_[starts[1:], len(run)]):
        v, ok = value[a:b], usable[a:b]
        med = np.median(v[ok] if ok.any() else v)
        out[a:b] = np.abs(np.log(np.maximum(v, 1e-9) / max(med, 1e-9))) > np.log(factor)
    return out


def _ranges(frames: np.ndarray, limit: int = 6) -> str:
    """'3–7, 12, 40–41' for sorted frame indices (the first ``limit`` ranges, then '…')."""
    if len(frames) == 0:
        return ""
    cut = np.flatnonzero(np.diff(frames) != 1) + 1
    parts = [f"{a[0]}–{a[-1]}" if len(a) > 1 else f"{a[0]}" for a in np.split(frames, cut)]
    return ", ".join(parts[:limit]) + (", …" if len(parts) > limit else "")


def summary(lib: SpriteLibrary) -> str:
    """One paragraph for the user: samples, runs, identity events and the
    flagged samples by kind with their frames."""
    events = [e for _, e in lib.events]
    text = (f"{lib.n} sprites from {lib.source.get('frames', lib.n)} frames in {len(np.unique(lib.run))} run(s); "
            f"{events.count('merge')} suspected merge(s), {events.count('split') + events.count('lost')} "
            f"identity break(s) ({events.count('split')} split, {events.count('lost')} lost)")
    variants = len(np.unique(lib.variant))
    if variants > 1:
        text += f"; each sample in {variants} symmetric variants ({lib.params.get('symmetry')})"
    flagged = lib.flags != 0
    if not flagged.any():
        return text + "; no sample flagged"
    kinds = [f"{name} {int(np.count_nonzero(lib.flags & bit))} (frames {_ranges(lib.frame[(lib.flags & bit) != 0])})"
             for bit, name in FLAG_NAMES.items() if np.any(lib.flags & bit)]
    where = ("kept and used (--keep-flagged)" if lib.params.get("keep_flagged") else
             "kept in sprites.h5 but left out of the graph")
    return text + f"; {int(flagged.sum())} flagged, {where}: " + "; ".join(kinds)
