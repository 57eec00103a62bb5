"""Eased turns (render.ease): the plan of turns after a jump that turns the
body, the turned crop against a plain bilinear reference, and rendered frames
whose sprite turns round over N frames instead of in one."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from test_quality import S, ellipse, toy_library
from videosprites.errors import ParameterError
from videosprites.motion.turns import axis_moments, heading_change
from videosprites.render.compose import premultiply, render_sequence, to_rgba8, turned
from videosprites.render.ease import ease_plan
from videosprites.video import read_video_rgba


def _east_then_south():
    """Run 0…4 points east, run 5…9 south, run 10…14 east again; each sample's
    position is its alpha centroid, as extraction records it."""
    ang = np.r_[np.zeros(5), np.full(5, np.pi / 2), np.zeros(5)]
    lib = toy_library(np.stack([np.cos(ang), np.sin(ang)], 1), [0] * 5 + [1] * 5 + [2] * 5)
    a = lib.stack[..., 3].astype(float)
    yy, xx = np.mgrid[:a.shape[1], :a.shape[2]]
    inside = np.stack([(a * xx).sum((1, 2)), (a * yy).sum((1, 2))], 1) / a.sum((1, 2))[:, None]
    return dataclasses.replace(lib, position=lib.crop_origin + inside)


def test_a_turning_jump_unwinds_over_n_frames():
    lib = _east_then_south()
    spin = ease_plan(lib, [0, 1, 6, 7, 8, 9], 3)  # 1→6 turns +90° (x toward y)
    np.testing.assert_allclose(np.degrees(spin), [0, 0, -67.5, -45, -22.5, 0], atol=1e-9)
    shown = np.r_[0, 0, 90, 90, 90, 90] + np.degrees(spin)  # the heading on screen turns 22.5° a frame
    np.testing.assert_allclose(np.diff(shown), [0, 22.5, 22.5, 22.5, 22.5], atol=1e-9)
    assert (ease_plan(lib, [0, 1, 6, 7], 0) == 0).all()
    assert (ease_plan(lib, [0, 1, 3, 4, 2, 3], 3) == 0).all()  # jumps that keep the heading


def test_a_second_turn_while_unwinding_starts_from_the_offset_shown():
    lib = _east_then_south()
    spin = ease_plan(lib, [0, 1, 6, 12, 13, 14], 3)  # +90° at 1→6, then −90° at 6→12 (the footage turns back)
    assert spin[2] == pytest.approx(-np.pi / 2 * 0.75)
    full = spin[2] + np.pi / 2  # E = R − Δ with R = spin[2], Δ = −90°
    np.testing.assert_allclose(spin[3:], full * (1 - np.arange(1, 4) / 4), atol=1e-12)
    shown = np.array([0, 0, 90, 0, 0, 0]) + np.degrees(spin)
    assert np.abs(np.diff(shown)).max() <= 22.5 + 1e-9  # never a snap
    for bad in (-1, 1.5, True):
        with pytest.raises(ParameterError, match="--ease"):
            ease_plan(lib, [0, 1], bad)


def test_signed_heading_change_wraps():
    np.testing.assert_allclose(heading_change([0.1, 6.2, 1.0], [6.2, 0.1, 1.0 + np.pi / 2]),
                               [-(0.1 + 2 * np.pi - 6.2), 0.1 + 2 * np.pi - 6.2, np.pi / 2])


def _turned_reference(crop, anchor, angle, side):
    """Plain loop: output pixel p samples the premultiplied crop bilinearly at
    anchor + R(−angle)·(p − centre), 0 outside."""
    src = premultiply(crop).astype(np.float64)
    h, w = crop.shape[:2]
    mid = (side - 1) / 2
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((side, side, 4))
    for row in range(side):
        for col in range(side):
            dx, dy = col - mid, row - mid
            x, y = anchor[0] + c * dx + s * dy, anchor[1] - s * dx + c * dy
            x0, y0 = int(np.floor(x)), int(np.floor(y))
            for yy, wy in ((y0, 1 - (y - y0)), (y0 + 1, y - y0)):
                for xx, wx in ((x0, 1 - (x - x0)), (x0 + 1, x - x0)):
                    if 0 <= yy < h and 0 <= xx < w:
                        out[row, col] += wy * wx * src[yy, xx]
    return to_rgba8(out.astype(np.float32))


def test_turned_crop_matches_a_plain_bilinear_reference():
    rng = np.random.default_rng(3)
    crop = rng.integers(0, 256, (7, 11, 4), dtype=np.uint8)
    anchor = np.array([4.3, 2.6])
    for angle in (0.4, -2.1):
        got, at = turned(crop, anchor, angle)
        ref = _turned_reference(crop, anchor, angle, got.shape[0])
        assert np.abs(got.astype(int) - ref.astype(int)).max() <= 1
        np.testing.assert_array_equal(at, [(got.shape[1] - 1) / 2] * 2)
    same, at = turned(crop, anchor, 0.0)
    assert same is crop and (at == anchor).all()


def test_rendered_sprite_turns_round_over_the_ease_frames(tmp_path):
    """The 90° jump drawn with ease 3: the sprite's axis on screen turns by
    about 22.5° a frame (without ease: 90° at once), about its centroid."""
    lib = _east_then_south()
    samples, pos = [0, 1, 6, 7, 8, 9], np.tile([100.0, 100.0], (6, 1))

    def axes(ease):
        frames = list(read_video_rgba(render_sequence(lib, samples, pos, tmp_path / f"e{ease}",
                                                      background="none", ease=ease)))
        out, at = [], []
        for f in frames:
            a = f[..., 3].astype(float)
            yy, xx = np.mgrid[:a.shape[0], :a.shape[1]]
            at.append(((a * xx).sum() / a.sum(), (a * yy).sum() / a.sum()))
            out.append(axis_moments(a)[0])
        assert np.abs(np.array(at) - at[0]).max() < 0.3  # turned on the spot
        return np.degrees(np.unwrap(np.array(out) * 2) / 2)

    eased, plain = axes(3), axes(0)
    np.testing.assert_allclose(np.diff(eased), [0, 22.5, 22.5, 22.5, 22.5], atol=1.5)
    np.testing.assert_allclose(np.diff(plain), [0, 90, 0, 0, 0], atol=1.5)


def _flips_reference(stack, heads, would, to):
    """Plain numpy: the premultiplied L2 of a + 1 against b and against b turned by π,
    both images first turned to +x by scipy's rotate (the oracle of align's kernel)."""
    from scipy import ndimage

    def pm(img):
        f = img.astype(np.float64) / 255
        f[..., :3] *= f[..., 3:]
        return f

    def to_x(k):
        r = ndimage.rotate(stack[k], np.degrees(heads[k]), axes=(1, 0), reshape=False, order=1)
        return pm(r)

    out = []
    for a, b in zip(would, to):
        A, B = to_x(a), to_x(b)
        out.append(((A - B[::-1, ::-1]) ** 2).sum() < ((A - B) ** 2).sum())
    return np.array(out)


def test_flipped_jumps_match_a_plain_reference_on_random_images():
    from videosprites.render.ease import flipped_jumps

    rng = np.random.default_rng(5)
    stack = rng.integers(0, 256, (12, 16, 16, 4), dtype=np.uint8)
    stack[..., :8, 3] //= 4  # one half fainter: the two ways round differ
    heads = rng.uniform(0, 2 * np.pi, 12)
    would, to = rng.integers(0, 12, 40), rng.integers(0, 12, 40)
    got = flipped_jumps(stack, heads, would, to)
    np.testing.assert_array_equal(got, _flips_reference(stack, heads, would, to))
    assert 0 < got.sum() < got.size
    assert flipped_jumps(stack, heads, would[:0], to[:0]).shape == (0,)


def _tadpole(angle: float) -> np.ndarray:
    """An ellipse with a round blue head at its ``angle`` end: which end leads is visible."""
    img = ellipse(angle)
    yy, xx = np.mgrid[0:S, 0:S] - (S - 1) / 2
    img[np.hypot(xx - 6 * np.cos(angle), yy - 6 * np.sin(angle)) <= 4] = (40, 40, 200, 255)
    return img


def test_a_heading_on_the_wrong_end_is_eased_the_way_the_images_turn():
    """Run 5…9 faces south but its heading says north (the tail end): the
    jump from east reads −90°; the images show +90°, and the sprite is eased
    as with the true headings (from east through south-east, not north-east)."""
    lib = _east_then_south()
    true = np.r_[np.zeros(5), np.full(5, np.pi / 2), np.zeros(5)]
    for i, angle in enumerate(true):
        lib.stack[i] = _tadpole(angle)
    wrong = np.where(true > 0, 3 * np.pi / 2, 0.0)
    for heads in (true, wrong):
        spin = ease_plan(lib, [0, 1, 6, 7], 3, heads=heads)
        np.testing.assert_allclose(np.degrees(spin), [0, 0, -67.5, -45], atol=1e-9)


def test_seen_turns_recover_a_known_turn_of_an_asymmetric_sprite():
    from videosprites.render.ease import seen_turns

    stack = np.stack([_tadpole(0.3), _tadpole(0.3 + 1.2), _tadpole(0.3 - 2.5)])
    got = seen_turns(stack, np.array([0, 0, 1]), np.zeros(3), np.array([1, 2, 0]), np.array([0.0, 0.0, 0.4]))
    np.testing.assert_allclose(np.degrees(got), np.degrees([1.2, -2.5, -1.2 + 0.4]), atol=2.5)
    same = seen_turns(stack, np.array([1]), np.array([-1.2]), np.array([0]), np.zeros(1))
    assert abs(np.degrees(same[0])) <= 2.5  # b drawn turned back: no turn seen
