"""Symmetric variants of a sprite library: every sample again, flipped or
rotated by a symmetry of the square (Schödl & Essa, "Controlled Animation of
Video Sprites", SCA 2002, §5: the hamster library was doubled by mirroring).

A variant is an exact pixel operation (flips and transposes of the crop and of
the analysis stack, no resampling) together with the same 2×2 matrix M applied
to the velocity, v' = M v. Variant k of sample i is sample k·N + i: each variant
is one block of N samples whose runs are the original runs under new ids, so
the natural successor of a sample (same run, next frame) stays inside its
variant and every later stage (features, labels, classifier, graph) treats the
variants as more footage: transitions between variants come from the same
features and classifier as any other.

Positions are screen coordinates (x, y) with y down, in source-video pixels.
A variant keeps its sample's place in the frame: its crop origin is the integer
corner that puts the transformed centroid nearest the original centroid, and
its ``position`` is that corner plus the transformed centroid (within half a
pixel of the original), so the renderer places its crop exactly. Scripting
integrates velocities only, so the position matters just for a start and for
``render --original``.
"""
from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np
from numba import njit, prange

from ..errors import ParameterError
from ..library import SpriteLibrary

#: Variant id → (transpose, flip x, flip y), applied in that order; id 0 is the
#: identity, id 1 the horizontal mirror. The 8 ids are the square's symmetry group D4.
VARIANTS = ((0, 0, 0), (0, 1, 0), (0, 0, 1), (0, 1, 1), (1, 0, 0), (1, 1, 0), (1, 0, 1), (1, 1, 1))
#: ``--symmetry`` name → the variant ids it adds (besides the identity, always first).
SYMMETRIES = {"none": (0,), "mirror": (0, 1), "topdown": tuple(range(8))}


def check_symmetry(symmetry: str) -> tuple[int, ...]:
    """The variant ids of ``symmetry`` (a key of :data:`SYMMETRIES`), or ParameterError."""
    if symmetry not in SYMMETRIES:
        raise ParameterError(f"--symmetry must be one of {', '.join(SYMMETRIES)}, got {symmetry!r}")
    return SYMMETRIES[symmetry]


def matrix(variant: int) -> np.ndarray:
    """(2, 2) float64 M of ``variant`` acting on column vectors (x, y), y down:
    M = F_y · F_x · P with P the transpose (swap x and y) when asked."""
    t, fx, fy = VARIANTS[variant]
    swap = np.array([[0.0, 1.0], [1.0, 0.0]]) if t else np.eye(2)
    return np.diag([-1.0 if fx else 1.0, -1.0 if fy else 1.0]) @ swap


def transform_pose(heading: np.ndarray, phase: np.ndarray, variant: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ground-truth pose of variant samples (``vsprite synth`` clips).

    Parameters
    ----------
    heading : (N,) float64 ndarray, rad, screen angle (0 = +x, increasing towards +y).
    phase : (N,) float64 ndarray, body-wave (fish) or gait (legged) phase, rad.
    variant : (N,) int ndarray, variant id of each sample.

    Returns
    -------
    heading' : (N,) float64, the angle of M (cos h, sin h).
    phase' : (N,) float64 in [0, 2π): phase + π where det M < 0. A reflection
        mirrors the body across its axis, which puts the fish's lateral wave
        (and its bend, −bend) and the legged creature's tripods on the other side.
    """
    m = np.stack([matrix(k) for k in range(len(VARIANTS))])[np.asarray(variant, np.int64)]
    d = np.einsum("nab,nb->na", m, np.c_[np.cos(heading), np.sin(heading)])
    flip = np.linalg.det(m) < 0
    return np.arctan2(d[:, 1], d[:, 0]), np.mod(np.asarray(phase, np.float64) + np.pi * flip, 2 * np.pi)


def transform_image(image: np.ndarray, variant: int) -> np.ndarray:
    """``image`` ((..., H, W, C) ndarray, rows are y) under ``variant``: pixel
    (x, y) moves to M (x − c) + c' about the image centres c, c' (exact: a
    transpose and flips). Returns a C-contiguous copy."""
    t, fx, fy = VARIANTS[variant]
    out = np.swapaxes(image, -3, -2) if t else image
    if fx:
        out = out[..., :, ::-1, :]
    if fy:
        out = out[..., ::-1, :, :]
    return np.ascontiguousarray(out)


def transform_centre(centre: np.ndarray, shape: np.ndarray, variant: int) -> tuple[np.ndarray, np.ndarray]:
    """Centroids and crop sizes under ``variant``.

    Parameters
    ----------
    centre : (N, 2) float64 ndarray, centroid (x, y) relative to each crop's top-left.
    shape : (N, 2) int ndarray, (height, width) of each crop.

    Returns
    -------
    centre' : (N, 2) float64, shape' : (N, 2) int32.
    """
    t, fx, fy = VARIANTS[variant]
    c, hw = np.array(centre, np.float64), np.array(shape, np.int32)
    if t:
        c, hw = c[:, ::-1].copy(), hw[:, ::-1].copy()
    if fx:
        c[:, 0] = hw[:, 1] - 1 - c[:, 0]
    if fy:
        c[:, 1] = hw[:, 0] - 1 - c[:, 1]
    return c, hw


@njit(parallel=True, cache=True)
def _transform_crops(pixels, offsets, shapes, t, fx, fy, out):
    for s in prange(shapes.shape[0]):
        h, w, base = shapes[s, 0], shapes[s, 1], offsets[s] // 4
        oh, ow = (w, h) if t else (h, w)
        for y in range(oh):
            yy = oh - 1 - y if fy else y
            row = base + y * ow
            for x in range(ow):
                xx = ow - 1 - x if fx else x
                out[row + x] = pixels[base + ((xx * w + yy) if t else (yy * w + xx))]


def transform_crops(crops: np.ndarray, offsets: np.ndarray, shapes: np.ndarray, variant: int,
                    out: np.ndarray | None = None) -> np.ndarray:
    """Every crop of a concatenated crop buffer under ``variant``, in one pass.

    Parameters
    ----------
    crops : (P,) uint8 ndarray, the (h, w, 4) crops concatenated (``SpriteLibrary.crops``).
    offsets : (N + 1,) int64 ndarray, start of each crop in ``crops``.
    shapes : (N, 2) int ndarray, (h, w) of each crop.
    variant : id in :data:`VARIANTS`.
    out : (P,) uint8 ndarray to write into (e.g. a variant's block of a larger
        buffer), or None for a new one.

    Returns
    -------
    (P,) uint8 ndarray: crop s at ``offsets[s]`` equals
    ``transform_image(crop_s, variant).ravel()`` (same size; a transpose swaps h and w).
    """
    t, fx, fy = VARIANTS[variant]
    out = np.empty_like(crops) if out is None else out
    _transform_crops(crops.view(np.uint32), np.asarray(offsets, np.int64), np.asarray(shapes, np.int64),
                     bool(t), bool(fx), bool(fy), out.view(np.uint32))   # one RGBA pixel per uint32
    return out


def add_variants(lib: SpriteLibrary, symmetry: str, *,
                 fill_stack: Callable[[], np.ndarray] | None = None
                 ) -> tuple[SpriteLibrary, Callable[[], np.ndarray]]:
    """``lib`` with its symmetric variants appended (see the module notes).

    Parameters
    ----------
    lib : SpriteLibrary with N samples (variant 0 only).
    symmetry : "none", "mirror" (+ the horizontal mirror) or "topdown" (all 8
        rotations and flips: footage filmed from above).
    fill_stack : fills ``lib.stack`` in place when it is not final yet (extraction
        writes the crops meanwhile); None when it is.

    Returns
    -------
    SpriteLibrary with V·N samples (variant k of sample i at k·N + i), ``variant``
    (V·N,) uint8 and ``params["symmetry"]``; and the function that fills its
    (V·N, S, S, 4) stack from ``lib.stack`` (call it before reading the stack).
    """
    ids = check_symmetry(symmetry)
    if np.any(lib.variant != 0):
        raise ParameterError("the library has symmetric variants already; extract again without --symmetry")
    fill = fill_stack or (lambda: lib.stack)
    if len(ids) == 1:
        return dataclasses.replace(lib, params={**lib.params, "symmetry": symmetry}), fill
    n, centre = lib.n, lib.position - lib.crop_origin
    parts = [_variant_arrays(lib, centre, k) for k in ids]
    joined = {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}
    size = lib.crops.size
    crops = np.empty(len(ids) * size, np.uint8)
    for k, v in enumerate(ids):
        transform_crops(lib.crops, lib.crop_offsets, lib.crop_shapes, v, out=crops[k * size:(k + 1) * size])
    sizes = np.concatenate([[0]] + [np.diff(lib.crop_offsets)] * len(ids))
    step = int(lib.run.max()) + 1
    stack = np.zeros((len(ids) * n, *lib.stack.shape[1:]), np.uint8)
    out = dataclasses.replace(
        lib, **joined, crops=crops, crop_offsets=np.cumsum(sizes).astype(np.int64),
        run=np.concatenate([lib.run + k * step for k in range(len(ids))]).astype(np.int32),
        frame=np.tile(lib.frame, len(ids)), area=np.tile(lib.area, len(ids)),
        flags=np.tile(lib.flags, len(ids)), light=np.tile(lib.light, len(ids)),
        variant=np.repeat(np.array(ids, np.uint8), n), stack=stack,
        params={**lib.params, "symmetry": symmetry})

    def fill_all() -> np.ndarray:
        base = fill()
        for k, v in enumerate(ids):
            stack[k * n:(k + 1) * n] = transform_image(base, v)
        return stack
    return out, fill_all


def _variant_arrays(lib: SpriteLibrary, centre: np.ndarray, variant: int) -> dict:
    """crop_shapes, crop_origin, position and velocity of ``variant``."""
    c, hw = transform_centre(centre, lib.crop_shapes, variant)
    origin = np.round(lib.position - c).astype(np.int32)
    return {"crop_shapes": hw, "crop_origin": origin,
            "position": origin + c, "velocity": lib.velocity @ matrix(variant).T}
