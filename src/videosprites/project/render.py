"""``vsprite render`` over a project folder (:func:`render_project`): the
algorithms it calls (``render.compose``, ``render.depth``) take arrays."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import _store
from ..errors import InputError
from ..library import SpriteLibrary
from ..render.compose import check_output, render_sequence
from ..render.depth import render_sprites
from ..render.placing import FEATHER_PX
from ..render.sequence_file import read_sequence


def render_project(folder: str | os.PathLike, out_path: str | os.PathLike, *, sequence=None,
                   background: str = "plate", size=None, fps=None, overlay: bool = False,
                   blend: int = 0, ease: int = 0, quiet: bool = True) -> Path:
    """``vsprite render``: a Sequence JSON file, or with ``sequence=None`` the
    original samples in video order at their recorded positions, from
    ``folder/sprites.h5`` (see :func:`.render.compose.render_sequence` for the options)."""
    check_output(out_path)
    lib = SpriteLibrary.load(_store.require(Path(folder) / "sprites.h5"), stack=sequence is not None)
    if sequence is None:
        seq = {"samples": np.arange(lib.n), "positions": lib.position, "canvas": None,
               "fps": None, "path": None}
    else:
        if not Path(sequence).is_file():
            raise InputError(f"{sequence} does not exist: make a sequence with `vsprite path`")
        seq = read_sequence(sequence)
        if seq["sprites"]:  # several sprites (vsprite animate): composited in depth order
            return render_sprites(lib, *zip(*seq["sprites"]), out_path, background=background,
                                  size=size or seq["canvas"], fps=fps or seq["fps"], quiet=quiet)
    track = None
    if overlay:  # the path when the sequence has one; the trajectory always
        track = seq["path"] if seq["path"] is not None else np.empty((0, 2))
    return render_sequence(lib, seq["samples"], seq["positions"], out_path, background=background,
                           size=size or seq["canvas"], fps=fps or seq["fps"], overlay_path=track,
                           blend=blend, ease=ease, wrap=seq.get("edges") == "wrap",
                           feather=0 if sequence is None else FEATHER_PX, quiet=quiet)
