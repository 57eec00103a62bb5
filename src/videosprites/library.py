"""The sprite library: alpha-matted samples of one object with position and
velocity, and its HDF5 file ``sprites.h5`` (DESIGN.md, "The stage contract").

Positions are screen coordinates (x, y) with y down, in source-video pixels.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import h5py
import numpy as np

from . import _checks, _store

FORMAT_VERSION = 3  # 2: per-sample ``flags`` and ``light``, ``events`` attribute (1 reads as unflagged);
                    # 3: per-sample ``variant`` (symmetric variants; 1 and 2 read as variant 0)
CROP_CHUNK = 1 << 20  # bytes per HDF5 chunk of ``crops``
_PER_SAMPLE = ("crop_offsets", "crop_shapes", "crop_origin", "frame", "position",
               "velocity", "area", "run")
_ADDED = ("flags", "light", "variant")  # per-sample, since format_version 2 (variant: 3)


@dataclass
class SpriteLibrary:
    """Samples of one object extracted from a video.

    Attributes
    ----------
    crops : (P,) uint8 ndarray
        All RGBA crops (straight alpha), flattened and concatenated.
    crop_offsets : (N + 1,) int64 ndarray
        Sample i's crop is ``crops[crop_offsets[i]:crop_offsets[i + 1]]``.
    crop_shapes : (N, 2) int32 ndarray
        (height, width) of each crop.
    crop_origin : (N, 2) int32 ndarray
        (x, y) of each crop's top-left pixel in the source frame (y down).
    frame : (N,) int32 ndarray
        Source frame index of each sample.
    position : (N, 2) float64 ndarray
        Alpha-weighted centroid (x, y) in source pixels, y down.
    velocity : (N, 2) float64 ndarray
        Smoothed centroid displacement in px/frame.
    area : (N,) float64 ndarray
        Sum of alpha (in [0, 1] units) of each crop, px.
    run : (N,) int32 ndarray
        Run id; a run is a stretch of consecutive frames with the object found,
        followed as one identity, all flagged or all unflagged.
    flags : (N,) uint8 ndarray
        Quality bits (``videosprites.extraction.track.FLAG_*``): 1 area or 2 shape far
        from the run's median, 4 touches the frame border, 8 merged with
        another object, 16 partial (split or partly hidden). Flagged samples are
        kept but left out of the graph unless extraction kept them (:meth:`usable`).
    light : (N,) float32 ndarray
        The frame's light against the plate: the gain g with I ≈ g·B.
    variant : (N,) uint8 ndarray
        Symmetric variant of the sample (``videosprites.extraction.symmetry.VARIANTS``):
        0 the footage as filmed; a variant's crop, stack and velocity are stored
        transformed and its runs have their own ids.
    background : (H, W, 3) uint8 ndarray
        Background plate.
    stack : (N, S, S, 4) uint8 ndarray
        Every sprite aligned with its centroid at the canvas centre, scaled by
        ``stack_scale`` (same for all samples), straight-alpha RGBA.
    stack_scale : float
        Analysis-canvas pixels per source pixel.
    fps : float
        Source frame rate.
    source : dict
        ``{"path", "sha256", "width", "height", "frames"}``.
    params : dict
        Extraction parameters.
    events : list
        ``[frame, kind]`` where the identity was broken: "merge", "split", "lost".
    """

    crops: np.ndarray
    crop_offsets: np.ndarray
    crop_shapes: np.ndarray
    crop_origin: np.ndarray
    frame: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    area: np.ndarray
    run: np.ndarray
    background: np.ndarray
    stack: np.ndarray
    stack_scale: float
    fps: float
    source: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    flags: np.ndarray | None = None
    light: np.ndarray | None = None
    variant: np.ndarray | None = None
    events: list = field(default_factory=list)

    def __post_init__(self):
        n = self.frame.shape[0]
        if self.flags is None:
            self.flags = np.zeros(n, np.uint8)
        if self.light is None:
            self.light = np.ones(n, np.float32)
        if self.variant is None:
            self.variant = np.zeros(n, np.uint8)

    @property
    def n(self) -> int:
        """Number of samples N."""
        return int(self.frame.shape[0])

    def crop(self, i: int) -> np.ndarray:
        """Sample ``i``'s RGBA crop, (h, w, 4) uint8."""
        h, w = (int(v) for v in self.crop_shapes[i])
        return self.crops[self.crop_offsets[i]:self.crop_offsets[i + 1]].reshape(h, w, 4)

    def has_next(self) -> np.ndarray:
        """(N,) bool: sample i's natural successor i+1 exists (same run, next
        frame) and both are :meth:`usable`. Every stage builds its transitions
        from this (T_ij needs has_next[i] and has_next[j − 1]), so a sample that
        is not usable has no transition in or out: it is left out of the
        candidates, the labels and the graph."""
        return usable_successors(self.run, self.frame, self.usable())

    def usable(self) -> np.ndarray:
        """(N,) bool: the samples features and the graph use: the unflagged
        ones, or all when extraction was asked to keep them (``params["keep_flagged"]``)."""
        return np.ones(self.n, bool) if self.params.get("keep_flagged") else self.flags == 0

    def centroid_in_crop(self, i: int) -> np.ndarray:
        """(2,) float64: sample i's centroid (x, y) relative to its crop's top-left."""
        return self.position[i] - self.crop_origin[i]

    def save(self, path: str | Path) -> None:
        """Write ``sprites.h5`` atomically (temp file, fsync, rename)."""
        with _store.h5_output(path) as f:
            SpritesWriter(f).finish(self)

    @classmethod
    def load(cls, path: str | Path, *, stack: bool = True) -> "SpriteLibrary":
        """Read ``sprites.h5``. With ``stack=False`` the analysis stack is left out
        (an empty (0, S, S, 4) array) to save memory."""
        required = ("crops", "background", "stack") + _PER_SAMPLE
        with _store.open_checked(path, kind="sprites", format_version=FORMAT_VERSION,
                                 datasets=required) as f:
            arrays = {name: f[name][()] for name in ("crops", "background") + _PER_SAMPLE + _ADDED if name in f}
            ds = f["stack"]
            arrays["stack"] = ds[()] if stack else np.zeros((0, *ds.shape[1:]), np.uint8)
            fps, scale = float(f.attrs["fps"]), float(f.attrs["stack_scale"])
            _checks.sprites(Path(path), arrays, fps, scale)
            return cls(**arrays, stack_scale=scale, fps=fps,
                       source=json.loads(f.attrs.get("source", "{}")), params=_store.params_of(f),
                       events=json.loads(f.attrs.get("events", "[]")))


class SpritesWriter:
    """``sprites.h5`` being written into the open, empty file ``f``: crops may be
    appended while they are still being made (:meth:`append`), then
    :meth:`finish` writes the rest of the library.

    ``crops`` is chunked (:data:`CROP_CHUNK` bytes, uncompressed), so that it
    can grow and a partial read touches only the chunks it needs.
    """

    def __init__(self, f: h5py.File):
        self.f = f
        self.crops = f.create_dataset("crops", shape=(0,), maxshape=(None,), dtype=np.uint8,
                                      chunks=(CROP_CHUNK,))

    @property
    def written(self) -> int:
        """Bytes of crops written so far."""
        return int(self.crops.shape[0])

    def append(self, data: np.ndarray) -> None:
        """Write (k,) uint8 ``data`` after the crops written so far (h5py
        releases the GIL while it writes)."""
        start = self.written
        self.crops.resize((start + data.size,))
        self.crops[start:] = data

    def finish(self, lib: SpriteLibrary, *, stack_ready: Callable[[], None] | None = None) -> None:
        """Write the crops not appended yet (``lib.crops`` must begin with those
        that were), the per-sample arrays, the plate, the stack and the attributes.

        ``stack_ready``, when given, is called before the stack is written and
        must return once ``lib.stack`` holds its final values: the analysis
        stack may be filled on another thread meanwhile."""
        if self.written < lib.crops.size:
            self.append(lib.crops[self.written:])
        f = self.f
        _store.stamp(f, kind="sprites", format_version=FORMAT_VERSION, params=lib.params,
                     inputs={"video": lib.source.get("sha256", "")})
        for name in _PER_SAMPLE + _ADDED:
            f.create_dataset(name, data=getattr(lib, name))
        f.attrs["events"] = json.dumps(lib.events)
        f.create_dataset("background", data=lib.background)
        if stack_ready is not None:
            stack_ready()
        f.create_dataset("stack", data=lib.stack, chunks=(min(max(lib.n, 1), 64), *lib.stack.shape[1:]))
        f.attrs["stack_scale"] = float(lib.stack_scale)
        f.attrs["fps"] = float(lib.fps)
        f.attrs["source"] = json.dumps(lib.source)
        _store.seal(f, {name: getattr(lib, name) for name in ("crops", "background", "stack", *_PER_SAMPLE, *_ADDED)})


def natural_successors(run: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """(N,) bool from (N,) run ids and source frames: i+1 is i's natural successor
    (same run, next frame); see :meth:`SpriteLibrary.has_next`."""
    nxt = np.zeros(frame.shape[0], dtype=bool)
    nxt[:-1] = (run[1:] == run[:-1]) & (frame[1:] == frame[:-1] + 1)
    return nxt



def usable_successors(run: np.ndarray, frame: np.ndarray, usable: np.ndarray) -> np.ndarray:
    """(N,) bool: :func:`natural_successors` where sample i and i+1 are both
    ``usable`` ((N,) bool), see :meth:`SpriteLibrary.has_next`."""
    nxt = natural_successors(run, frame)
    nxt[:-1] &= usable[:-1] & usable[1:]
    return nxt & usable


def successors_in(f: h5py.File) -> np.ndarray:
    """:meth:`SpriteLibrary.has_next` of the open ``sprites.h5`` ``f``, read
    without its crops (flags missing before format_version 2: all usable)."""
    run, frame = f["run"][()], f["frame"][()]
    flags = f["flags"][()] if "flags" in f else np.zeros(frame.shape[0], np.uint8)
    keep = _store.params_of(f).get("keep_flagged", False)
    return usable_successors(run, frame, np.ones(frame.shape[0], bool) if keep else flags == 0)
