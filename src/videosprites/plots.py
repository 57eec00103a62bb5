"""Matplotlib figures that let a user check each stage at a glance.

Every function takes the data first and an output path, writes a PNG and returns
nothing. Figures are made with ``matplotlib.figure.Figure`` (no pyplot, no
display, no global state).
"""
from __future__ import annotations

import os

import numpy as np
from matplotlib.figure import Figure


def checkerboard(height: int, width: int, *, cell: int = 4) -> np.ndarray:
    """(height, width, 3) float64 light/dark grey checkerboard for showing alpha."""
    yy, xx = np.mgrid[0:height, 0:width]
    light = ((yy // cell + xx // cell) % 2).astype(np.float64)
    return np.repeat((0.6 + 0.25 * light)[..., None], 3, axis=2)


def contact_sheet(stack: np.ndarray, *, columns: int = 8, rows: int = 4) -> np.ndarray:
    """Up to ``columns × rows`` evenly spaced sprites of an (N, S, S, 4) uint8
    straight-alpha stack composited over a checkerboard, as one
    (rows·S, columns·S, 3) float64 image in [0, 1]."""
    n, s = stack.shape[0], stack.shape[1]
    pick = np.unique(np.linspace(0, n - 1, min(n, columns * rows)).round().astype(int))
    sheet = checkerboard(rows * s, columns * s)
    for k, i in enumerate(pick):
        r, c = divmod(k, columns)
        a = stack[i, ..., 3:] / 255.0
        cell = sheet[r * s:(r + 1) * s, c * s:(c + 1) * s]
        cell[:] = a * stack[i, ..., :3] / 255.0 + (1 - a) * cell
    return sheet


def extract_figure(lib, path: str | os.PathLike) -> None:
    """The extraction check picture: background plate, contact sheet of sprites
    on a checkerboard, and the centroid trajectory coloured by frame (y down)
    with flagged samples (red ×) and identity events (merge □, split △, lost ▽;
    a lost object is marked where it is found again).

    Parameters
    ----------
    lib : SpriteLibrary
    path : output PNG path (written as PNG whatever its suffix).
    """
    fig = Figure(figsize=(15, 4.6))
    axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1, 1.6, 1]})
    axes[0].imshow(lib.background)
    axes[0].set_title("background plate")
    axes[1].imshow(contact_sheet(lib.stack))
    axes[1].set_title(f"{lib.n} sprites (sample every ~{max(1, lib.n // 32)}), "
                      f"canvas {lib.stack.shape[1]} px, scale {lib.stack_scale:.2f}")
    ax = axes[2]
    ax.imshow(lib.background, alpha=0.35)
    for r in np.unique(lib.run):
        sel = lib.run == r
        ax.plot(lib.position[sel, 0], lib.position[sel, 1], lw=0.8, color="0.3")
    sc = ax.scatter(lib.position[:, 0], lib.position[:, 1], c=lib.frame, s=4, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="frame", fraction=0.046)
    bad = lib.flags != 0
    if bad.any():
        ax.scatter(lib.position[bad, 0], lib.position[bad, 1], marker="x", s=14, color="red", lw=0.8,
                   label=f"flagged ({int(bad.sum())})")
    kinds = [e for _, e in lib.events]
    for kind, mark in (("merge", "s"), ("split", "^"), ("lost", "v")):
        frames = np.array([f for f, e in lib.events if e == kind], np.int64)
        pts = lib.position[np.minimum(np.searchsorted(lib.frame, frames), lib.n - 1)]
        if len(frames):
            ax.scatter(*(np.array(pts).reshape(-1, 2).T), marker=mark, s=30, facecolor="none",
                       edgecolor="k", label=f"{kind} ({kinds.count(kind)})")
    if bad.any() or kinds:
        ax.legend(loc="best", fontsize=7)
    ax.set_title(f"{len(np.unique(lib.run))} runs, {kinds.count('merge')} merges, "
                 f"{kinds.count('split') + kinds.count('lost')} identity breaks")
    for a in axes:
        a.set_xticks([]) if a is axes[1] else a.set_xlabel("x (px)")
        a.set_yticks([]) if a is axes[1] else a.set_ylabel("y (px, down)")
    fig.subplots_adjust(left=0.045, right=0.945, bottom=0.1, top=0.93, wspace=0.2)  # fixed: one draw, not three
    fig.savefig(path, format="png", dpi=100, pil_kwargs={"compress_level": 1})


def roc_figure(curves: dict, path: str | os.PathLike) -> None:
    """ROC curves of transition classifiers on held-out labels, each with its
    operating point (§2 of the paper: the learned metric against L2 alone).

    Parameters
    ----------
    curves : dict
        name → ``{"fpr": list, "tpr": list, "auc": float, "fp_rate": float,
        "fn_rate": float}`` (``metric.evaluate``'s output).
    path : output PNG path, written atomically.
    """
    from ._store import atomic_path

    fig = Figure(figsize=(5, 5))
    ax = fig.subplots()
    for name, c in curves.items():
        line, = ax.plot(c["fpr"], c["tpr"], lw=1.5, label=f"{name} (AUC {c['auc']:.3f})")
        ax.plot([c["fp_rate"]], [1 - c["fn_rate"]], "o", color=line.get_color(),
                label=f"{name}: FP {100 * c['fp_rate']:.1f} %, FN {100 * c['fn_rate']:.1f} %")
    ax.plot([0, 1], [0, 1], ":", color="0.6", lw=1)
    ax.set(xlim=(0, 1), ylim=(0, 1.01), xlabel="false-positive rate (bad transitions accepted)",
           ylabel="true-positive rate (good transitions accepted)", title="held-out transitions")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)


def path_figure(points: np.ndarray, canvas: tuple[int, int], frames: dict, path: str | os.PathLike, *,
                w1: float, w2: float) -> None:
    """Path scripting check picture (§3 of the paper): the path and the achieved
    trajectory on the canvas, and the cost of eq. (1) per output frame split into
    its terms T, w1·|angle| and w2·d².

    Parameters
    ----------
    points : (M, 2) float path vertices (x, y), screen px, y down.
    canvas : (W, H) px.
    frames : ``beam.evaluate`` output: (L,) arrays ``x``, ``y``, ``T``, ``angle``, ``distance``.
    path : output PNG path, written atomically.
    w1, w2 : the weights the sequence was found with.
    """
    from ._store import atomic_path

    fig = Figure(figsize=(11, 4.5))
    ax, bx = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.2]})
    ax.plot(points[:, 0], points[:, 1], "-", color="0.6", lw=4, alpha=0.6, label="path")
    sc = ax.scatter(frames["x"], frames["y"], c=np.arange(len(frames["x"])), s=6, cmap="viridis",
                    label="trajectory")
    ax.plot(*points[0], "o", color="k", ms=6, label="start")
    ax.set(xlim=(0, canvas[0]), ylim=(canvas[1], 0), aspect="equal", xlabel="x (px)",
           ylabel="y (px, down)", title="path vs trajectory")
    fig.colorbar(sc, ax=ax, label="frame", fraction=0.046)
    ax.legend(loc="best", fontsize=8)
    k = np.arange(len(frames["x"]))
    terms = {"T": frames["T"], "w1·|angle|": w1 * np.asarray(frames["angle"]),
             "w2·d²": w2 * np.asarray(frames["distance"]) ** 2}
    bx.stackplot(k, *terms.values(), labels=list(terms), alpha=0.8)
    bx.set(xlabel="output frame k", ylabel="C(k)", xlim=(0, max(len(k) - 1, 1)),
           title=f"cost per frame (total {sum(np.sum(v) for v in terms.values()):.2f})")
    bx.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
