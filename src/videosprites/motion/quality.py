"""Measures of generated sequences: how well a path is followed (§3 of the
paper), whether the motion looks alive (:func:`naturalness`: no frozen frames,
no short loops, long runs of original footage), how visible the jumps between
samples are, and the sprite's body length that makes distances comparable
across videos.

Shared helpers for every stage that makes sequences: :func:`body_length`,
:func:`naturalness`, :func:`aligned_l2`,
:func:`jump_visibility`; on synthetic clips :func:`pose_jumps` (ground truth).
The steering measures (§4) are in :mod:`videosprites.motion.steer_quality`.
"""
from __future__ import annotations

import numpy as np

from ..library import SpriteLibrary
from .path import STILL_SPEED, Path
from .steps import natural_steps, run_ids

#: Rows of the analysis stack processed at once (bounds float32 scratch memory).
_CHUNK = 256
#: Percentile of natural consecutive-frame L2 above which a jump counts as visible.
VISIBLE_PERCENTILE = 95.0
#: A short loop: a window of LOOP_WINDOW output frames showing ≤ LOOP_DISTINCT samples.
LOOP_WINDOW = 12
LOOP_DISTINCT = 3
#: A back-step: the next sample is 1…BACK_STEP_MAX frames earlier in the same run.
BACK_STEP_MAX = 3
#: A revisit: an output frame whose sample was already shown within the last
#: REVISIT_SECONDS (a replayed cycle, however long, as a viewer sees it).
REVISIT_SECONDS = 5.0
#: Limits a viewer agrees with (issue 11): past one, :func:`naturalness_warnings` warns.
#: ``mean_natural_run`` is a lower limit, the others upper limits.
LIMITS = {"repeated_share": 0.01, "longest_frozen": 2, "loop_frame_share": 0.02,
          "back_step_share": 0.01, "mean_natural_run": 8.0, "revisit_share": 0.05}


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


def frozen_lengths(samples: np.ndarray) -> np.ndarray:
    """(R,) int64 lengths of the maximal stretches of output frames that show one sample."""
    samples = np.asarray(samples, np.int64)
    change = np.flatnonzero(np.r_[True, samples[1:] != samples[:-1], True])
    return np.diff(change)


def loop_frames(samples: np.ndarray, *, window: int = LOOP_WINDOW,
                distinct: int = LOOP_DISTINCT) -> np.ndarray:
    """(L,) bool: output frame k lies in some window of ``window`` consecutive
    frames that shows ``distinct`` or fewer different samples (a flip-book stuck
    on a few pages: i → i+1 → i+2 → i …, or one frame held). A sequence shorter
    than ``window`` is one window."""
    samples = np.asarray(samples, np.int64)
    w = min(window, samples.shape[0])
    if w == 0:
        return np.zeros(0, bool)
    win = np.sort(np.lib.stride_tricks.sliding_window_view(samples, w), axis=1)
    bad = 1 + np.count_nonzero(np.diff(win, axis=1), axis=1) <= distinct
    cover = np.convolve(bad.astype(np.int64), np.ones(w, np.int64))  # frame k: windows k−w+1 … k
    return cover[:samples.shape[0]] > 0


def revisits(samples: np.ndarray, window: int) -> np.ndarray:
    """(L,) bool: output frame k shows a sample that was already shown at one of
    the ``window`` frames before it (k − window … k − 1): a cycle of any length
    up to ``window`` replayed, which the short-loop window cannot see.

    samples : (L,) int sample per output frame; window : frames (≥ 1) looked back.
    """
    samples = np.asarray(samples, np.int64)
    order = np.lexsort((np.arange(samples.shape[0]), samples))  # by sample, then frame
    same = samples[order[1:]] == samples[order[:-1]]
    out = np.zeros(samples.shape[0], bool)
    out[order[1:]] = same & (order[1:] - order[:-1] <= window)
    return out


def turning_jump_share(lib: SpriteLibrary, samples: np.ndarray, heads: np.ndarray | None = None) -> float:
    """Share of the jumps of ``samples`` that turn the body axis by more than
    ``turns.BLEND_MAX_TURN`` (:func:`videosprites.motion.turns.jump_turns`; 0 without jumps);
    ``heads`` : (N,) body headings when the caller has them (else computed for these jumps' runs)."""
    from .turns import BLEND_MAX_TURN, jump_turns

    turns = jump_turns(lib, samples, heads)
    return float((turns > BLEND_MAX_TURN).mean()) if turns.size else 0.0


def revisit_window(lib: SpriteLibrary) -> int:
    """Frames in :data:`REVISIT_SECONDS` at the library's frame rate (at least 1)."""
    return max(int(round(REVISIT_SECONDS * float(lib.fps))), 1)


def back_steps(lib: SpriteLibrary, samples: np.ndarray, *, most: int = BACK_STEP_MAX) -> np.ndarray:
    """(L − 1,) bool: step k → k+1 goes 1…``most`` frames back within the run of
    ``samples[k]`` (footage played backwards or replayed at once; a repeat is
    not a back-step, see :func:`frozen_lengths`)."""
    samples = np.asarray(samples, np.int64)
    run = run_ids(lib.has_next())
    a, b = samples[:-1], samples[1:]
    return (run[a] == run[b]) & (a - b >= 1) & (a - b <= most)


def naturalness(lib: SpriteLibrary, samples: np.ndarray, *, pose: dict | None = None,
                heads: np.ndarray | None = None) -> dict:
    """Whether a sequence looks like the animal rather than a flip-book stuck on
    a few pages (issue 11; one definition for the code, the benchmarks and the docs).

    Parameters
    ----------
    lib : the library (``has_next``).
    samples : (L,) int sample shown at each output frame.
    heads : (N,) float64 body headings (:func:`videosprites.motion.turns.body_headings`) or None.

    Returns
    -------
    dict: ``repeated_share`` (steps that show the previous sample again, of L − 1),
    ``longest_frozen`` (most consecutive frames on one sample), ``loop_frame_share``
    (frames in :func:`loop_frames`, of L), ``back_step_share`` (:func:`back_steps`,
    of L − 1), ``mean_natural_run`` (L / (jumps + 1): output frames of original
    footage between two non-natural transitions), ``revisit_share`` (frames in
    :func:`revisits` within :func:`revisit_window`, of L), ``turning_jump_share``
    (:func:`turning_jump_share`), ``jumps``, ``distinct_samples``;
    with the ground-truth ``pose`` (:func:`source_pose`) also ``pose_jump_share``
    (:func:`pose_jumps`, of L − 1).
    """
    samples = np.asarray(samples, np.int64)
    steps = max(samples.shape[0] - 1, 1)
    jumps = int(np.count_nonzero(~natural_steps(lib, samples)))
    return {"repeated_share": round(float(np.count_nonzero(samples[1:] == samples[:-1])) / steps, 4),
            "longest_frozen": int(frozen_lengths(samples).max(initial=0)),
            "loop_frame_share": round(float(loop_frames(samples).mean()) if samples.size else 0.0, 4),
            "back_step_share": round(float(np.count_nonzero(back_steps(lib, samples))) / steps, 4),
            "mean_natural_run": round(samples.shape[0] / (jumps + 1), 3), "jumps": jumps,
            "revisit_share": round(float(revisits(samples, revisit_window(lib)).mean()) if samples.size else 0.0, 4),
            "turning_jump_share": round(turning_jump_share(lib, samples, heads), 4),
            "distinct_samples": int(np.unique(samples).size),
            **({} if pose is None else
               {"pose_jump_share": round(float(np.count_nonzero(pose_jumps(lib, pose, samples))) / steps, 4)})}


def source_pose(lib: SpriteLibrary) -> dict | None:
    """The ground truth of a ``vsprite synth`` clip: the pose CSV beside the video
    the library was extracted from (``synth.pose_path``), when it is there and
    covers the library's frames; None otherwise."""
    from ..errors import VideoSpritesError
    from ..similarity.labels import _pose_rows
    from ..synth import load_pose, pose_path

    video = lib.source.get("path")
    if not video or not pose_path(video).is_file():
        return None
    try:
        pose = load_pose(pose_path(video))
        _pose_rows(lib.frame, pose["frame"])
    except VideoSpritesError:
        return None
    return pose


def naturalness_warnings(measures: dict) -> list[str]:
    """Sentences for the measures of :func:`naturalness` past their :data:`LIMITS`."""
    out = []
    m, lim = measures, LIMITS
    if m["repeated_share"] > lim["repeated_share"] or m["longest_frozen"] > lim["longest_frozen"]:
        out.append(f"the sprite freezes: {100 * m['repeated_share']:.0f} % of the frames repeat the one "
                   f"before, up to {m['longest_frozen']} in a row (limits {100 * lim['repeated_share']:.0f} %, "
                   f"{lim['longest_frozen']})")
    if m["loop_frame_share"] > lim["loop_frame_share"] or m["back_step_share"] > lim["back_step_share"]:
        out.append(f"the sprite loops on a few frames: {100 * m['loop_frame_share']:.0f} % of the frames "
                   f"in short loops, {100 * m['back_step_share']:.0f} % of the steps 1–{BACK_STEP_MAX} "
                   f"frames back (limits {100 * lim['loop_frame_share']:.0f} %, "
                   f"{100 * lim['back_step_share']:.0f} %)")
    if m["revisit_share"] > lim["revisit_share"]:
        out.append(f"the sprite replays what it just showed: {100 * m['revisit_share']:.0f} % of the frames "
                   f"show a sample already shown in the last {REVISIT_SECONDS:g} s (limit "
                   f"{100 * lim['revisit_share']:.0f} %)")
    if m["mean_natural_run"] < lim["mean_natural_run"]:
        out.append(f"the sprite jumps every {m['mean_natural_run']:.1f} frames on average (limit: "
                   f"runs of ≥ {lim['mean_natural_run']:.0f} frames of footage); the library may be "
                   "too small for this motion, or raise the jump cost")
    return out


def naturalness_line(m: dict) -> str:
    """One line of the :func:`naturalness` measures, as ``path``, ``steer`` and ``make`` print it."""
    return (f"  naturalness: {100 * m['repeated_share']:.1f} % repeated frames (longest frozen "
            f"{m['longest_frozen']}), {100 * m['loop_frame_share']:.1f} % in short loops, "
            f"{100 * m['back_step_share']:.1f} % back-steps, mean natural run {m['mean_natural_run']:.1f} "
            f"frames, {100 * m['revisit_share']:.1f} % replayed within {REVISIT_SECONDS:g} s, "
            f"{100 * m['turning_jump_share']:.0f} % of jumps turn the body > 30°, "
            f"{m['distinct_samples']} distinct samples"
            + (f", {100 * m['pose_jump_share']:.1f} % true-pose jumps" if "pose_jump_share" in m else ""))


def pose_jumps(lib: SpriteLibrary, pose: dict, samples: np.ndarray, *, tol=None) -> np.ndarray:
    """(L − 1,) bool: ground truth on a ``vsprite synth`` clip — step k → k+1
    shows a true pose (heading, body phase, speed) that does not follow from the
    one before (each sample's pose under its symmetric variant,
    :func:`videosprites.similarity.labels.sample_pose`), by the definition of the truth labels
    (:func:`videosprites.similarity.labels.pose_close`): a non-natural step a → b is
    acceptable when pose(a) ≈ pose(b − 1) and pose(a + 1) ≈ pose(b), with a
    sample itself standing in for a neighbour outside its run. Natural steps
    never jump.

    Parameters
    ----------
    lib : the library extracted from the synthetic video (``frame``, ``has_next``).
    pose : ``synth.load_pose(csv)``, (F,) arrays ``frame, heading, speed, phase``.
    samples : (L,) int sample per output frame.
    tol : ``labels.PoseTolerance`` (default: the truth labels' tolerance).
    """
    from ..similarity.labels import PoseTolerance, pose_close, sample_pose

    tol = PoseTolerance() if tol is None else tol
    samples = np.asarray(samples, np.int64)
    truth, nxt = sample_pose(lib, pose), lib.has_next()
    a, b = samples[:-1], samples[1:]
    a1 = np.where(nxt[a], a + 1, a)
    b0 = np.where((b > 0) & nxt[np.maximum(b - 1, 0)], b - 1, b)
    ok = pose_close(truth, a, b0, tol) & pose_close(truth, a1, b, tol)
    return ~(natural_steps(lib, samples) | ok)


def progress(path: Path, xy: np.ndarray, segment: np.ndarray, *, finished: bool) -> float:
    """Share of the path reached: arc length of the last frame's projection onto
    its segment (screen px), over the path length; 1 when ``finished``.

    xy : (L, 2) float64 positions (x, y, y down); segment : (L,) int current segment.
    """
    if finished or len(xy) == 0:
        return 1.0 if finished else 0.0
    k = int(segment[-1])
    start, end = path.starts[k], path.ends[k]
    d = end - start
    t = float(np.clip((np.asarray(xy[-1]) - start) @ d / max(float(d @ d), 1e-12), 0.0, 1.0))
    lengths = np.hypot(*(path.ends - path.starts).T)
    return float((lengths[:k].sum() + t * lengths[k]) / max(path.length, 1e-12))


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
                  body: float | None = None, heads: np.ndarray | None = None) -> dict:
    """Measures of a path-following sequence (§3; the paper's maze: deviation
    within half a body length).

    Parameters
    ----------
    lib : the library (``stack`` loaded).
    path : the path followed.
    frames : per-frame arrays from :func:`videosprites.motion.beam.evaluate`
        (``distance`` to the current segment in px, ``angle`` in radians, ``T``, ...)
        plus ``sample``.
    finished : whether the sequence reached the path's end.
    body : body length in px (default :func:`body_length`).
    heads : (N,) body headings, or None (:func:`naturalness`).

    Returns
    -------
    dict: ``body_length_px``, ``max_deviation_bl`` / ``mean_deviation_bl`` (distance
    to the current segment in body lengths), ``heading_error_deg`` (mean |angle|
    over frames faster than ``STILL_SPEED``), ``progress`` (:func:`progress`),
    ``non_natural`` (count) and ``non_natural_T`` (their T), ``jump_visibility``
    (share) and its counts, the :func:`naturalness` measures, ``frames``,
    ``finished``, ``path_length_px``.
    """
    samples = np.asarray(frames["sample"], np.int64)
    body = body_length(lib) if body is None else float(body)
    dev = np.asarray(frames["distance"]) / body
    moving = np.hypot(*lib.velocity[samples].T) >= STILL_SPEED
    heading = np.degrees(np.asarray(frames["angle"])[moving]).mean() if moving.any() else 0.0
    jumps = np.flatnonzero(~natural_steps(lib, samples)) + 1
    vis = jump_visibility(lib, samples)
    reached = progress(path, np.c_[frames["x"], frames["y"]], frames["segment"], finished=finished)
    return {"frames": int(samples.size), "finished": bool(finished), "progress": round(reached, 4),
            **naturalness(lib, samples, pose=source_pose(lib), heads=heads),
            "path_length_px": round(path.length, 3), "body_length_px": round(body, 3),
            "max_deviation_bl": round(float(dev.max()), 4), "mean_deviation_bl": round(float(dev.mean()), 4),
            "heading_error_deg": round(float(heading), 3), "non_natural": int(jumps.size),
            "non_natural_T": [round(float(t), 5) for t in np.asarray(frames["T"])[jumps]],
            "jump_visibility": round(vis["share"], 4), "visible_jumps": vis["visible"],
            "jump_l2_threshold": round(vis["threshold"], 5)}
