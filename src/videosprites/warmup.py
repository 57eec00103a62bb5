"""Fill numba's cache once, at install time, so that no command compiles.

The kernels are compiled on their first call with ``cache=True`` and the machine
code is kept in ``__pycache__`` beside the sources (or in ``NUMBA_CACHE_DIR``).
Without this step the first ``vsprite demo`` after an install spends about
two thirds of its time compiling. :func:`warm_up` runs every command on tiny
synthetic clips in a temporary folder: a colour clip through ``make`` (extract,
dense features, estimator labels, train, control), ``render``, ``path`` and
``steer``, a gray clip (the gray matting kernels) through ``make``, a gray
clip :data:`ROW_WIDTH` px wide with an ignored band through ``extract``, and the
candidate path (``features --candidates``, then label, train and control), so
each kernel is compiled with the argument types the commands pass it. (The
decoder pads each row of a frame to a multiple of 128 bytes and extraction
reads the luma plane in place: a frame is a C-contiguous array when its width
is such a multiple (the mouse's 640 px) and a strided one otherwise (the
160 px clips), which numba compiles separately; the second clip also has a
thin faint tail and drifting light. With the 160 px clips alone, the first
``extract`` of the mouse after the warm-up compiled 9 specialisations:
32.7 s against 13 s warm on a quiet machine.) No synthetic clip casts a
shadow, so the kernels only a shadow-casting object reaches (the tail ridge,
the square filters of its rim, the speck drop) are compiled by stepping a
tracker over a shadow-casting object
(:func:`videosprites.extraction.preload.step_shadowed`), and the eased
turns' image check, which the tiny clips' paths seldom reach, by
:func:`turn_check`. (Checked: a fresh cache, the warm-up, then the mouse's
extract, path, render, steer and export compile nothing.)

``make`` runs ``vsprite warmup`` after ``pip install``; a second run only loads
the cache.
"""
from __future__ import annotations

import contextlib
import io
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

#: Frames and size of the warm-up clips: enough samples for every stage's checks.
FRAMES, SIZE = 120, "160x120"
#: Width and height of the second gray clip: rows without decoder padding.
ROW_WIDTH, ROW_HEIGHT = 128, 96
#: Lighting drift of the second gray clip (the relit plate is a new array, not a view).
DRIFT = 0.3
#: A path inside the 160×120 canvas.
PATH = "30,30 130,30 130,90 30,90"


def gray_copy(video: Path, out: Path) -> Path:
    """``out``: the frames of ``video`` as gray (equal RGB channels) H.264, the
    kind of clip the gray matting kernels are used for."""
    import numpy as np

    from .video import VideoWriter, iter_frames, probe

    info = probe(video)
    with VideoWriter(out, fps=info.fps, width=info.width, height=info.height) as writer:
        for _, gray in iter_frames(video, gray=True):
            writer.write(np.dstack([gray, gray, gray, np.full_like(gray, 255)]))
    return out


def turn_check() -> None:
    """Run the eased turns' image check once (:func:`videosprites.render.ease.flipped_jumps`)
    with the types rendering and the player export pass it: the warm-up's tiny
    clips seldom make a jump that turns the body more than 30°, so no command
    reaches it (a fresh cache, the warm-up and the mouse's path, render, steer
    and export compiled it, and nothing else)."""
    import numpy as np

    from .render.ease import flipped_jumps

    stack = np.random.default_rng(0).integers(0, 256, (4, 8, 8, 4), dtype=np.uint8)
    flipped_jumps(stack, np.zeros(4), np.array([0, 1]), np.array([2, 3]))


def commands(work: Path) -> list[list[str]]:
    """The ``vsprite`` command lines of the warm-up, in order, inside ``work``."""
    colour, gray, cand = work / "colour", work / "gray", work / "candidates"
    return [
        ["make", str(work / "fish.mp4"), "-o", str(colour)],
        ["render", str(colour), "--original", "-o", str(colour / "out" / "original.mp4")],
        ["path", str(colour), "--path", PATH, "--beam", "500", "-o", str(colour / "out" / "path.json")],
        ["steer", str(colour), "--commands", "E:20,N:20,-:5"],
        ["make", str(work / "gray.mp4"), "-o", str(gray)],
        ["extract", str(work / "rows.mp4"), "--ignore", f"0,0,{ROW_WIDTH},8", "-o", str(work / "rows")],
        ["features", str(cand), "--candidates", "40"],
        ["label", str(cand), "--estimate"],
        ["train", str(cand)],
        ["control", str(cand)],
    ]


def warm_up(run: Callable[[list[str]], int]) -> float:
    """Run every command once on tiny clips in a temporary folder (removed after).

    Parameters
    ----------
    run : the command-line entry point (``cli.main``): takes an argv list, returns
        the exit code. Passed in, so that this module stays below the CLI.

    Returns
    -------
    float, wall seconds taken.
    """
    from .errors import VideoSpritesError
    from .synth import synthesize

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="vsprite-warmup-") as tmp:
        work = Path(tmp)
        synthesize(work / "fish.mp4", frames=FRAMES, size=tuple(map(int, SIZE.split("x"))), seed=1)
        gray_copy(work / "fish.mp4", work / "gray.mp4")
        synthesize(work / "rows-colour.mp4", frames=FRAMES, size=(ROW_WIDTH, ROW_HEIGHT), seed=2, tail=True,
                   drift=DRIFT)
        gray_copy(work / "rows-colour.mp4", work / "rows.mp4")
        for argv in commands(work):
            if argv[0] == "features":  # the candidate project starts from the colour sprites
                (work / "candidates").mkdir()
                shutil.copy(work / "colour" / "sprites.h5", work / "candidates" / "sprites.h5")
            err = io.StringIO()  # the tiny clip's path warnings are not the user's concern
            with contextlib.redirect_stderr(err):
                rc = run([*argv, "-q"])
            if rc:
                raise VideoSpritesError(f"warm-up: vsprite {' '.join(argv)} failed: {err.getvalue()}")
    from .extraction.preload import step_shadowed

    step_shadowed()
    turn_check()
    return time.perf_counter() - t0

