"""``python -m benchmarks.figure_blend``: docs/figures/blend.png, the frames
around the most visible jump of the mouse maze rendered without a cross-fade
and with ``--blend`` (:data:`videosprites.render.blend.DEFAULT_BLEND`), side by side."""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ._harness import ROOT
from .bench_beam import MAZE, mouse_project, search

BEFORE, AFTER = 2, 5  # frames shown before and after the jump


def strip(lib, samples, positions, blend: int, box) -> list[np.ndarray]:
    """Rendered RGB frames of ``samples`` cropped to ``box`` (x0, y0, x1, y1)."""
    from videosprites.render.compose import render_sequence
    from videosprites.video import read_image_rgba

    with tempfile.TemporaryDirectory() as tmp:
        out = render_sequence(lib, samples, positions, Path(tmp) / "f", blend=blend)
        x0, y0, x1, y1 = box
        return [read_image_rgba(p)[y0:y1, x0:x1, :3] for p in sorted(out.glob("*.png"))]


def main() -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from videosprites.project.script import load_scripting_project
    from videosprites.render.blend import DEFAULT_BLEND
    from videosprites.motion.path import evaluate
    from videosprites.motion.path_files import load_path
    from videosprites.motion.quality import aligned_l2
    from videosprites.motion.steps import natural_steps
    from videosprites.render.compose import source_size

    folder = mouse_project()
    lib, trained = load_scripting_project(folder)
    samples = np.array(search(str(folder), MAZE, 5_000, "threshold", repeat=1)["samples"])
    jumps = np.flatnonzero(~natural_steps(lib, samples))
    k = int(jumps[np.argmax(aligned_l2(lib.stack, samples[jumps], samples[jumps + 1]))])
    path = load_path(MAZE, canvas=source_size(lib))
    fr = evaluate(trained, lib.velocity, path, samples, w1=0.0, w2=0.0)
    pos = np.c_[fr["x"], fr["y"]]
    sel = slice(k - BEFORE + 1, k + AFTER + 1)
    cx, cy = pos[sel].mean(0).astype(int)
    half = 110
    box = (max(cx - half, 0), max(cy - half, 0), cx + half, cy + half)
    rows = [strip(lib, samples[sel], pos[sel], n, box) for n in (0, DEFAULT_BLEND)]
    fig, axes = plt.subplots(2, len(rows[0]), figsize=(1.6 * len(rows[0]), 3.6))
    for r, (frames, label) in enumerate(zip(rows, ("--blend 0", f"--blend {DEFAULT_BLEND}"))):
        for c, img in enumerate(frames):
            ax = axes[r, c]
            ax.imshow(img)
            ax.set_xticks([]), ax.set_yticks([])
            if r == 0:
                ax.set_title("jump" if c == BEFORE else f"{c - BEFORE:+d}", fontsize=8)
        axes[r, 0].set_ylabel(label, fontsize=8)
    fig.suptitle(f"mouse maze, output frames around the jump {samples[k]} → {samples[k + 1]}", fontsize=9)
    out = ROOT / "docs" / "figures" / "blend.png"
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    return out


if __name__ == "__main__":
    print(f"wrote {main()}")
