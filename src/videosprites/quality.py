"""Measures of generated sequences: how well a path is followed (§3 of the
paper), how visible the jumps between samples are, and the sprite's body length
that makes distances comparable across videos.

Shared helpers for every stage that makes sequences: :func:`body_length`,
:func:`natural_steps`, :func:`aligned_l2`, :func:`jump_visibility`.
"""
from __future__ import annotations

import numpy as np

from .library import SpriteLibrary
from .path import STILL_SPEED, Path

#: Rows of the analysis stack processed at once (bounds float32 scratch memory).
_CHUNK = 256
#: Percentile of natural consecutive-frame L2 above which a jump counts as visible.
VISIBLE_PERCENTILE = 95.0
#: A step back into its own run that replays fewer frames than this is jitter.
SHORT_LOOP = 3


def major_axis_lengths(stack: np.ndarray, scale: float) -> np.ndarray:
    """Full major-axis length of each sprite's equivalent ellipse, from alpha moments.

    Parameters
    ----------
    stack : (N, S, S, 4) uint8 straight-alpha RGBA (alpha in channel 3).
    scale : analysis-canvas pixels per source pixel.

    Returns
    -------
    (N,) float64 lengths in source px: 4·sqrt(λ_max) of the alpha second-moment
    matrix (an ellipse with semi-axis a has variance a²/4 along it); 0 for an
    empty alpha.
    """
    s = stack.shape[1]
    yy, xx = np.mgrid[0:s, 0:s].astype(np.float64)
    out = np.zeros(stack.shape[0])
    for lo in range(0, stack.shape[0], _CHUNK):
        a = stack[lo:lo + _CHUNK, ..., 3].astype(np.float64)
        m0 = np.maximum(a.sum(axis=(1, 2)), 1e-12)
        mx, my = (np.einsum("nij,ij->n", a, g) / m0 for g in (xx, yy))
        sxx = np.einsum("nij,ij->n", a, xx * xx) / m0 - mx ** 2
        syy = np.einsum("nij,ij->n", a, yy * yy) / m0 - my ** 2
        sxy = np.einsum("nij,ij->n", a, xx * yy) / m0 - mx * my
        lam = (sxx + syy) / 2 + np.sqrt(((sxx - syy) / 2) ** 2 + sxy ** 2)
        out[lo:lo + _CHUNK] = 4 * np.sqrt(np.maximum(lam, 0.0)) / scale
    return out


def body_length(lib: SpriteLibrary) -> float:
    """The sprite's body length in source px: median over samples of
    :func:`major_axis_lengths` of ``lib.stack`` (samples with empty alpha skipped)."""
    lengths = major_axis_lengths(lib.stack, lib.stack_scale)
    lengths = lengths[lengths > 0]
    return float(np.median(lengths)) if lengths.size else 1.0


def natural_steps(lib: SpriteLibrary, samples: np.ndarray) -> np.ndarray:
    """(L − 1,) bool: step k → k+1 of a sequence is the natural successor
    (``samples[k+1] == samples[k] + 1`` and ``lib.has_next()[samples[k]]``)."""
    samples = np.asarray(samples, np.int64)
    return (samples[1:] == samples[:-1] + 1) & lib.has_next()[samples[:-1]]


def short_loops(lib: SpriteLibrary, samples: np.ndarray, *, min_loop: int = SHORT_LOOP) -> np.ndarray:
    """(L − 1,) bool: step k → k+1 of a sequence goes back into the run of
    ``samples[k]`` and replays a loop of fewer than ``min_loop`` frames
    (``samples[k+1]`` in ``(samples[k] − min_loop + 1, samples[k]]``): with the
    default 3, a frame shown twice or a step backwards — jitter that T, which
    compares frames two apart, does not see."""
    samples = np.asarray(samples, np.int64)
    run = np.r_[0, np.cumsum(~lib.has_next()[:-1])]
    a, b = samples[:-1], samples[1:]
    return (run[a] == run[b]) & (b <= a) & (a - b + 1 < min_loop)


def aligned_l2(stack: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """RMS difference of centroid-aligned sprites a[k] and b[k] on the analysis
    stack: premultiplied RGBA in [0, 1], root of the mean over pixels and channels.

    stack : (N, S, S, 4) uint8; a, b : (P,) int sample ids. Returns (P,) float64.
    """
    a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
    out = np.zeros(a.shape[0])
    for lo in range(0, a.shape[0], _CHUNK):
        pa, pb = (_premultiplied(stack[ids[lo:lo + _CHUNK]]) for ids in (a, b))
        out[lo:lo + _CHUNK] = np.sqrt(((pa - pb) ** 2).mean(axis=(1, 2, 3)))
    return out


def _premultiplied(rgba: np.ndarray) -> np.ndarray:
    """(n, S, S, 4) uint8 straight → float32 premultiplied in [0, 1]."""
    f = rgba.astype(np.float32) / 255.0
    f[..., :3] *= f[..., 3:]
    return f


def natural_l2_threshold(lib: SpriteLibrary, *, percentile: float = VISIBLE_PERCENTILE) -> float:
    """The ``percentile`` of :func:`aligned_l2` over all natural consecutive-frame
    pairs (i, i+1) of the library; 0 when it has none."""
    i = np.flatnonzero(lib.has_next())
    return float(np.percentile(aligned_l2(lib.stack, i, i + 1), percentile)) if i.size else 0.0


def jump_visibility(lib: SpriteLibrary, samples: np.ndarray, *, threshold: float | None = None) -> dict:
    """How visible the non-natural transitions of a sequence are.

    A jump is a step that is not the natural successor; it is visible when its
    :func:`aligned_l2` exceeds the 95th percentile of natural consecutive-frame L2
    (``threshold``, computed by :func:`natural_l2_threshold` when None).

    Returns
    -------
    dict with ``jumps`` (count), ``visible`` (count), ``share`` (visible / jumps,
    0 with no jumps), ``threshold`` and ``l2`` (list, one per jump).
    """
    samples = np.asarray(samples, np.int64)
    thr = natural_l2_threshold(lib) if threshold is None else float(threshold)
    k = np.flatnonzero(~natural_steps(lib, samples))
    l2 = aligned_l2(lib.stack, samples[k], samples[k + 1])
    visible = int(np.count_nonzero(l2 > thr))
    return {"jumps": int(k.size), "visible": visible, "share": visible / k.size if k.size else 0.0,
            "threshold": thr, "l2": [round(float(v), 5) for v in l2]}


def path_measures(lib: SpriteLibrary, path: Path, frames: dict, *, finished: bool,
                  body: float | None = None) -> dict:
    """Measures of a path-following sequence (§3; the paper's maze: deviation
    within half a body length).

    Parameters
    ----------
    lib : the library (``stack`` loaded).
    path : the path followed.
    frames : per-frame arrays from :func:`videosprites.beam.evaluate`
        (``distance`` to the current segment in px, ``angle`` in radians, ``T``, ...)
        plus ``sample``.
    finished : whether the sequence reached the path's end.
    body : body length in px (default :func:`body_length`).

    Returns
    -------
    dict: ``body_length_px``, ``max_deviation_bl`` / ``mean_deviation_bl`` (distance
    to the current segment in body lengths), ``heading_error_deg`` (mean |angle|
    over frames faster than ``STILL_SPEED``), ``non_natural`` (count) and
    ``non_natural_T`` (their T), ``jump_visibility`` (share) and its counts,
    ``short_loop_share`` (:func:`short_loops`), ``frames``, ``finished``, ``path_length_px``.
    """
    samples = np.asarray(frames["sample"], np.int64)
    body = body_length(lib) if body is None else float(body)
    dev = np.asarray(frames["distance"]) / body
    moving = np.hypot(*lib.velocity[samples].T) >= STILL_SPEED
    heading = np.degrees(np.asarray(frames["angle"])[moving]).mean() if moving.any() else 0.0
    jumps = np.flatnonzero(~natural_steps(lib, samples)) + 1
    vis = jump_visibility(lib, samples)
    loops = short_loops(lib, samples)
    return {"frames": int(samples.size), "finished": bool(finished),
            "short_loop_share": round(float(loops.mean()) if loops.size else 0.0, 4),
            "path_length_px": round(path.length, 3), "body_length_px": round(body, 3),
            "max_deviation_bl": round(float(dev.max()), 4), "mean_deviation_bl": round(float(dev.mean()), 4),
            "heading_error_deg": round(float(heading), 3), "non_natural": int(jumps.size),
            "non_natural_T": [round(float(t), 5) for t in np.asarray(frames["T"])[jumps]],
            "jump_visibility": round(vis["share"], 4), "visible_jumps": vis["visible"],
            "jump_l2_threshold": round(vis["threshold"], 5)}


# ---------------------------------------------------------------- steering measures (§4)

#: A heading within this angle of the command counts as responding.
RESPONSE_CONE = np.pi / 4
#: Frames after a change of command over which the switching cost is averaged.
SWITCH_WINDOW = 10


def transition_costs(graph, samples: np.ndarray) -> np.ndarray:
    """(F − 1,) float64 T of each step samples[k] → samples[k+1]; ``nan`` where
    the graph does not offer it. CSR rows are sorted, so edge keys i·N + j are too."""
    samples = np.asarray(samples, np.int64)
    rows = np.repeat(np.arange(graph.n, dtype=np.int64), np.diff(graph.indptr))
    keys = rows * graph.n + graph.indices
    want = samples[:-1] * graph.n + samples[1:]
    if keys.size == 0:
        return np.full(want.shape, np.nan)
    at = np.minimum(np.searchsorted(keys, want), keys.size - 1)
    return np.where(keys[at] == want, graph.cost[at], np.nan).astype(np.float64)


def frame_cosine(velocity: np.ndarray, command: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """Cosine between each frame's displacement and its commanded direction.

    Parameters
    ----------
    velocity : (F, 2) float64 ndarray, displacement of each output frame (px, y down).
    command : (F,) int ndarray, direction index per frame, −1 for no command.
    unit : (D, 2) float64 ndarray, unit vectors of the directions.

    Returns
    -------
    (F,) float64 ndarray in [−1, 1]; 0 where there is no command or no motion.
    """
    v = np.asarray(velocity, np.float64)
    speed = np.hypot(v[:, 0], v[:, 1])
    cos = np.einsum("ij,ij->i", v, unit[np.maximum(command, 0)]) / np.maximum(speed, 1e-300)
    return np.where((command >= 0) & (speed > 0), cos, 0.0)


def command_segments(command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends), (S,) int64 each: maximal runs of one command, commanded runs only."""
    command = np.asarray(command)
    starts = np.flatnonzero(np.r_[True, command[1:] != command[:-1]])
    ends = np.r_[starts[1:], command.shape[0]]
    keep = command[starts] >= 0
    return starts[keep], ends[keep]


def response_delays(cos: np.ndarray, starts: np.ndarray, ends: np.ndarray, *,
                    cone: float = RESPONSE_CONE) -> tuple[np.ndarray, np.ndarray]:
    """Frames after each change of command until the heading is within ``cone``.

    Returns
    -------
    delay : (S,) int64 ndarray; a segment that never responds gets its length.
    reached : (S,) bool ndarray.
    """
    hit = np.asarray(cos) >= np.cos(cone)
    first = [np.flatnonzero(hit[s:e]) for s, e in zip(starts, ends)]
    reached = np.array([f.size > 0 for f in first], bool)
    delay = np.array([f[0] if f.size else e - s for f, s, e in zip(first, starts, ends)], np.int64)
    return delay, reached


def steering_measures(lib, graph, samples: np.ndarray, command: np.ndarray, unit: np.ndarray, *,
                      names=None, cone: float = RESPONSE_CONE) -> dict:
    """Measures of a steering session (§4 of the paper), JSON-ready.

    Parameters
    ----------
    lib : SpriteLibrary (velocities, natural successors).
    graph : TransitionGraph the session ran on.
    samples : (F,) int sample shown at each output frame.
    command : (F,) int direction index per frame (−1 = no command).
    unit : (D, 2) float64 unit vectors (x, y), y down.
    names : D direction names for the per-direction heading errors.

    Returns
    -------
    dict: response delay (median, mean, max frames; segments that never turned
    within ``cone``), mean cosine after the delay (frames from the response to
    the end of each segment; a segment that never responds counts whole),
    per-direction angle (degrees) of the mean displacement after the delay,
    dead ends (frames on a sample without successors: must be 0), share of
    non-natural transitions, of :func:`short_loops` (jitter: a frame repeated
    or a step back), :func:`jump_visibility` (share of visible jumps),
    mean T per frame overall and in the SWITCH_WINDOW frames after each change.
    ``lib`` needs its analysis stack.
    """
    samples, command = np.asarray(samples, np.int64), np.asarray(command, np.int64)
    v = lib.velocity[samples]
    cos = frame_cosine(v, command, unit)
    starts, ends = command_segments(command)
    delay, reached = response_delays(cos, starts, ends, cone=cone)
    after = np.zeros(samples.shape[0], bool)
    for s, e, d, ok in zip(starts, ends, delay, reached):
        after[s + d * ok:e] = True
    natural = natural_steps(lib, samples)
    vis = jump_visibility(lib, samples)
    cost = np.r_[0.0, transition_costs(graph, samples)]
    switching = np.zeros(samples.shape[0], bool)
    for s in np.flatnonzero(np.r_[False, command[1:] != command[:-1]]):
        switching[s:s + SWITCH_WINDOW] = True
    out = {"frames": int(samples.shape[0]), "segments": int(starts.shape[0]),
           "response_delay_median": float(np.median(delay)) if delay.size else None,
           "response_delay_mean": float(delay.mean()) if delay.size else None,
           "response_delay_max": int(delay.max()) if delay.size else None,
           "segments_never_responding": int((~reached).sum()),
           "mean_cosine_after_delay": float(cos[after].mean()) if after.any() else None,
           "heading_error_deg": _heading_errors(v, command, after, unit, names),
           "dead_ends": int((np.diff(graph.indptr)[samples] == 0).sum()),
           "non_natural_share": float(1.0 - natural.mean()) if natural.size else 0.0,
           "short_loop_share": float(short_loops(lib, samples).mean()) if natural.size else 0.0,
           "jump_visibility": vis["share"], "visible_jumps": vis["visible"],
           "mean_T": float(np.nanmean(cost)),
           "mean_T_after_change": float(np.nanmean(cost[switching])) if switching.any() else None}
    return out


def _heading_errors(v, command, after, unit, names) -> dict:
    """Angle (degrees) between the mean displacement after the delay and each command."""
    out = {}
    for d in np.unique(command[after & (command >= 0)]):
        mean = v[after & (command == d)].mean(0)
        cos = float(mean @ unit[d]) / max(float(np.hypot(*mean)), 1e-300)
        out[names[d] if names else str(d)] = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return out
