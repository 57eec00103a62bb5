"""Symmetric variants (issue 15, item 1): exact pixel flips and rotations of the
crops and the stack, velocities under the same matrix, natural successors
inside a variant, the sprites.h5 format, against the synthetic creature's truth."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from videosprites.errors import ParameterError
from videosprites.extraction.canvas import resample_stack
from videosprites.extraction.symmetry import (VARIANTS, add_variants, matrix, transform_crops, transform_image,
                                              transform_pose)
from videosprites.library import SpriteLibrary
from videosprites.similarity.labels import sample_pose
from videosprites.synth import load_pose
from videosprites.synth.fish import render_fish


@pytest.fixture(scope="module")
def clip(synthetic_fish):
    folder = synthetic_fish(300)
    return folder, SpriteLibrary.load(folder / "sprites.h5")


@pytest.fixture(scope="module")
def topdown(clip):
    lib, fill = add_variants(clip[1], "topdown")
    fill()
    return lib


def _alpha_centroid(crop: np.ndarray) -> np.ndarray:
    """(x, y) of the alpha-weighted centroid of an (h, w, 4) crop, from its pixels."""
    a = crop[..., 3].astype(np.float64)
    y, x = np.mgrid[:a.shape[0], :a.shape[1]]
    return np.array([(a * x).sum(), (a * y).sum()]) / a.sum()


def test_the_matrices_are_the_square_group_and_match_the_pixel_operation():
    rng = np.random.default_rng(0)
    mats = [matrix(k) for k in range(8)]
    assert len({tuple(m.ravel()) for m in mats}) == 8
    for m in mats:
        assert any(np.array_equal(m @ m2, mats[0]) for m2 in mats)  # closed under inverse
    img = np.zeros((5, 7, 1))
    img[1, 5, 0] = 1.0  # pixel (x, y) = (5, 1); centre (3, 2)
    for k in range(8):
        out = transform_image(img, k)
        y, x = np.argwhere(out[..., 0])[0]
        centre_out = (np.array(out.shape[1::-1]) - 1) / 2
        np.testing.assert_allclose([x, y], mats[k] @ (np.array([5, 1]) - [3, 2]) + centre_out)
    stack = rng.integers(0, 255, (3, 6, 6, 4), dtype=np.uint8)
    assert all(np.array_equal(transform_image(stack, k)[1], transform_image(stack[1], k)) for k in range(8))


def test_transform_crops_equals_transform_image_of_each_crop_on_random_shapes():
    rng = np.random.default_rng(3)
    shapes = rng.integers(1, 9, (30, 2))
    crops = [rng.integers(0, 256, (h, w, 4), dtype=np.uint8) for h, w in shapes]
    offsets = np.r_[0, np.cumsum([c.size for c in crops])]
    flat = np.concatenate([c.ravel() for c in crops])
    for k in range(8):
        want = np.concatenate([transform_image(c, k).ravel() for c in crops])
        assert np.array_equal(transform_crops(flat, offsets, shapes, k), want)
    block = np.zeros(2 * flat.size, np.uint8)
    transform_crops(flat, offsets, shapes, 5, out=block[flat.size:])
    assert not block[:flat.size].any() and np.array_equal(block[flat.size:], transform_crops(flat, offsets, shapes, 5))


def test_variant_velocities_are_the_transformed_truth(clip, topdown):
    folder, lib = clip
    pose = load_pose(folder / "fish.pose.csv")
    truth = np.c_[pose["vx"], pose["vy"]][np.searchsorted(pose["frame"], lib.frame)]
    base_error = np.linalg.norm(lib.velocity - truth, axis=1)
    n = lib.n
    for k in range(8):
        block = slice(k * n, (k + 1) * n)
        assert (topdown.variant[block] == k).all()
        np.testing.assert_allclose(np.linalg.norm(topdown.velocity[block] - truth @ matrix(k).T, axis=1),
                                   base_error, atol=1e-9)
    assert np.median(base_error) < 0.2 * np.median(np.hypot(*truth.T))  # the truth is met at all


def test_crops_are_placed_at_their_centroid_and_the_stack_is_the_resampled_crop(clip, topdown):
    lib = clip[1]
    n, rng = lib.n, np.random.default_rng(1)
    picks = rng.choice(topdown.n, 40, replace=False)
    for i in picks:
        crop = topdown.crop(i)
        np.testing.assert_allclose(_alpha_centroid(crop) + topdown.crop_origin[i], topdown.position[i], atol=0.02)
        assert np.abs(topdown.position[i] - lib.position[i % n]).max() <= 0.5 + 1e-9
        assert np.array_equal(crop, transform_image(lib.crop(i % n), int(topdown.variant[i])))
    centres = topdown.position[picks] - topdown.crop_origin[picks]
    offsets = np.r_[0, np.cumsum([topdown.crop(i).size for i in picks])]
    crops = np.concatenate([topdown.crop(i).ravel() for i in picks])
    again = resample_stack(crops, offsets, topdown.crop_shapes[picks], centres, lib.stack_scale, lib.stack.shape[1])
    diff = np.abs(again.astype(int) - topdown.stack[picks].astype(int))
    assert diff.max() <= 2 and (diff == 0).mean() > 0.99


def test_natural_successors_stay_inside_a_variant(clip):
    lib = clip[1]
    mirror, _ = add_variants(lib, "mirror")
    nxt = mirror.has_next()
    assert nxt.sum() == 2 * lib.has_next().sum()
    i = np.flatnonzero(nxt)
    assert (mirror.variant[i] == mirror.variant[i + 1]).all()
    assert not nxt[lib.n - 1]
    assert mirror.params["symmetry"] == "mirror" and len(np.unique(mirror.run)) == 2 * len(np.unique(lib.run))


def test_sprites_h5_keeps_the_variant_and_reads_old_files_as_variant_0(clip, tmp_path):
    lib = clip[1]
    mirror, fill = add_variants(lib, "mirror")
    fill()
    mirror.save(tmp_path / "sprites.h5")
    back = SpriteLibrary.load(tmp_path / "sprites.h5")
    assert np.array_equal(back.variant, mirror.variant) and np.array_equal(back.stack, mirror.stack)
    assert np.array_equal(back.crops, mirror.crops)
    with h5py.File(tmp_path / "sprites.h5", "a") as f:  # a format_version 2 file: no variant
        del f["variant"], f.attrs["checksums"]
        f.attrs["format_version"] = 2
    assert (SpriteLibrary.load(tmp_path / "sprites.h5", stack=False).variant == 0).all()
    with pytest.raises(ParameterError, match="variants already"):
        add_variants(back, "mirror")
    with pytest.raises(ParameterError, match="--symmetry"):
        add_variants(lib, "sideways")
    assert len(VARIANTS) == 8


def _fish_alpha(heading: float, phase: float, bend: float, size: int = 81) -> np.ndarray:
    """(size, size) alpha of the synthetic fish centred on a square canvas."""
    c = (size - 1) / 2
    pose = {"x": c, "y": c, "heading": heading, "phase": phase, "amplitude": 3.0, "bend": bend}
    (x0, y0), _, alpha = render_fish(pose, 40.0, (size, size))
    out = np.zeros((size, size), np.float32)
    out[y0:y0 + alpha.shape[0], x0:x0 + alpha.shape[1]] = alpha
    return out


def test_transform_pose_is_the_pose_of_the_transformed_fish():
    heading, phase, bend = 0.4, 1.0, 0.004
    base = _fish_alpha(heading, phase, bend)
    for k in range(8):
        h, p = transform_pose(np.array([heading]), np.array([phase]), np.array([k]))
        flip = np.linalg.det(matrix(k)) < 0
        seen = transform_image(base[..., None], k)[..., 0]
        err = np.abs(seen - _fish_alpha(h[0], p[0], -bend if flip else bend)).mean()
        wrong = np.abs(seen - _fish_alpha(h[0], phase, bend)).mean()   # heading only
        assert err < 1e-4 and (not flip or wrong > 0.01), (k, err, wrong)


def test_sample_pose_heading_follows_the_measured_velocity_in_every_variant(clip, topdown):
    folder, lib = clip
    truth = sample_pose(topdown, load_pose(folder / "fish.pose.csv"))
    moving = np.hypot(*topdown.velocity.T) > 1.0
    off = np.abs(np.angle(np.exp(1j * (truth["heading"] - np.arctan2(topdown.velocity[:, 1], topdown.velocity[:, 0])))))
    base = np.median(off[:lib.n][moving[:lib.n]])
    assert base < 0.35
    for k in range(1, 8):
        block = slice(k * lib.n, (k + 1) * lib.n)
        assert abs(np.median(off[block][moving[block]]) - base) < 1e-9
        np.testing.assert_array_equal(truth["speed"][block], truth["speed"][:lib.n])
