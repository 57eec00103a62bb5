"""The tail on the shadow (extraction.thin.ridge), the specks beside it
(extraction.pieces.without_specks) and a synthetic shadowed tail that must stay
joined to its body."""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from test_extract import random_objects
from videosprites.extraction import preload
from videosprites.extraction import morph, thin
from videosprites.extraction.pieces import SPECK, detached, without_specks


def test_ridge_matches_the_scipy_line_openings_on_random_data():
    """thin.ridge (flat doubling passes on the padded box of ``grown``, a breadth-first hysteresis) against
    ndimage.grey_opening by the four line footprints on the whole array."""
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(200):
        h, w = rng.integers(1, 60, 2)
        d = ndimage.uniform_filter(rng.random((h, w)) * 255, int(rng.integers(1, 4))).astype(np.uint8)
        grown = rng.random((h, w)) < rng.uniform(0, 1)
        if rng.random() < 0.3:  # a small grown part: the box is smaller than the array
            grown[:] = False
            grown[rng.integers(h), rng.integers(w)] = True
        r, margin = int(rng.integers(1, 9)), float(rng.uniform(0, 60))
        got = thin.ridge(d, grown, r, margin)
        assert np.array_equal(got, thin.ridge_reference(d, grown, r, margin))
        found += int(got.sum() > 0)
    assert found > 50


def test_a_line_on_a_ramp_is_a_ridge_and_the_ramp_is_not():
    """A 3-px line 25 levels above a shadow's ramp (a body of d 120, then 120 → 0
    over 45 px, cut by the array's edges) is a ridge on the ramp and on the
    floor; the ramp, however strong, is not, nor is the body."""
    yy, xx = np.mgrid[:80, :120]
    d = np.clip(120 - 120 * (xx - 40) / 45, 0, 120)
    line = (np.abs(yy - 40) <= 1) & (xx >= 40) & (xx < 100)
    d = np.rint(d + 25 * line).astype(np.uint8)
    got = thin.ridge(d, np.ones(d.shape, bool), thin.RIDGE, 20)
    assert got[line].all() and not got[~line].any()


def test_keep_with_a_ridge_matches_numpy_and_keeps_the_ridge():
    """keep_and_shadow's ridge (more thin parts) against the numpy twin on
    random masks: ridge pixels are never dropped as a shadow."""
    rng = np.random.default_rng(11)
    dropped = saved = 0
    for d, labels, ids, _ in random_objects(rng, 600, 8):
        core = labels == int(rng.choice(ids))
        strong = core & (d >= max(70.0, 0.5 * float(np.median(d[core]))))
        grown = (d >= rng.uniform(20, 60)) | core
        ridge = thin.ridge(d, grown, int(rng.integers(1, 4)), float(rng.uniform(20, 80)))
        e, b = int(rng.integers(1, 4)), int(rng.integers(1, 4))
        got = morph.keep_edges_and_thin_parts(grown, strong, core, e, b, ridge)
        assert np.array_equal(got, morph.keep_edges_and_thin_parts_reference(grown, strong, core, e, b, ridge))
        plain = morph.keep_edges_and_thin_parts(grown, strong, core, e, b)
        assert not (ridge & plain & ~got).any()
        dropped += int((grown & ~got).any())
        saved += int((got & ~plain).any())
    assert dropped > 20 and saved > 5


def test_without_specks_against_a_plain_labelling():
    """Random alphas: the components other than the largest under SPECK px go
    to 0, nothing else changes; the flag says whether any went."""
    rng = np.random.default_rng(3)
    changed = 0
    for _ in range(200):
        h, w = rng.integers(1, 40, 2)
        alpha = ndimage.uniform_filter(rng.random((h, w)), int(rng.integers(1, 4)))
        alpha = np.where(alpha > rng.uniform(0.4, 0.7), alpha, 0.0)
        labels, n = ndimage.label(alpha > 0, np.ones((3, 3)))
        want = alpha.copy()
        if n > 1:
            sizes = np.bincount(labels.ravel())[1:]
            body = 1 + int(np.argmax(sizes))
            for k in range(1, n + 1):
                if k != body and sizes[k - 1] < SPECK:
                    want[labels == k] = 0.0
        got, dropped = without_specks(alpha)
        assert np.array_equal(got, want) and dropped == (not np.array_equal(want, alpha))
        changed += dropped
    assert changed > 30


def test_a_tail_crossing_its_body_s_shadow_stays_joined():
    """The mouse's case in a 240×320 frame: a dark body (I 20 on a floor of
    180) lit 0.55 beside it, the light ramping back to 1 over 16 px (a soft
    shadow), and a pale 5-px tail (d 60 on the open floor, under half the
    body's contrast) 25 levels darker than the shadowed floor it crosses.
    Where tail and shadow together pass the threshold the base is broad and,
    5–8 px out, under half the body's contrast: the shadow un-mixing took it
    (the tail a detached bar). The sprite's α > 0 is one piece, the tail
    opaque beyond the shadow, the shadow away from the tail transparent."""
    from videosprites.extraction.track import Tracker

    yy, xx = np.mgrid[:240, :320].astype(float)
    r = np.hypot((yy - 100) / 22, (xx - 100) / 34)   # body: r ≤ 1
    out = (r - 1) * 28                                # ≈ px outside the body
    tail = (np.abs(yy - 100) <= 2) & (xx > 125) & (xx < 200)
    frame = preload.shadowed_frame()  # the warm-up's shadow path steps a tracker over it too
    tr = Tracker(np.full((240, 320), 180, np.uint8), threshold=40, noise=1.5, feather=3)
    for _ in range(12):  # a shadow is taken for one after SHADOWED frames with it
        step = tr.step(frame)
    assert tr.shadowed
    a = np.zeros((240, 320))
    c, (x0, y0) = step.cut.rgba, step.cut.origin
    a[y0:y0 + c.shape[0], x0:x0 + c.shape[1]] = c[..., 3] / 255
    assert detached(a, 1) == (0, 0)
    assert a[tail & (xx > 160) & (np.abs(yy - 100) <= 1)].min() > 0.9
    away = (out > 2) & (np.abs(yy - 100) > 6)
    assert not (a[away] > 0.2).any() and a[r <= 0.95].min() == 1.0


def test_thin_pixels_against_scipy_on_random_masks():
    """thin.thin_pixels (flat loops around the square filters) against its
    definition: core pixels with no interior pixel (seed & core eroded by 1 px,
    or core eroded by 2 px) within feather + 1 px (scipy, outside 0)."""
    rng = np.random.default_rng(11)
    for _ in range(100):
        h, w = rng.integers(1, 50, 2)
        core = ndimage.uniform_filter(rng.random((h, w)), 3) < rng.uniform(0.3, 0.8)
        seed = rng.random((h, w)) < 0.8
        feather = int(rng.integers(0, 5))
        sq = lambda r: np.ones((2 * r + 1,) * 2, bool)
        interior = ndimage.binary_erosion(seed & core, sq(1)) | ndimage.binary_erosion(core, sq(2))
        want = core & ~ndimage.binary_dilation(interior, sq(feather + 1))
        assert np.array_equal(thin.thin_pixels(core, seed, feather), want)


def test_needed_against_numpy_on_random_masks():
    """thin.needed (one numba pass) against its definition in numpy: at least
    MIN_THIN thin pixels whose median difference is below SNR × the noise,
    near both edges of the count and of the median (even and odd counts)."""
    rng = np.random.default_rng(12)
    seen = set()
    for _ in range(300):
        h, w = rng.integers(1, 30, 2)
        d = rng.integers(0, 256, (h, w)).astype(np.uint8)
        mask = rng.random((h, w)) < rng.uniform(0, 0.2)
        noise = float(rng.choice([0.0, rng.uniform(1, 70)]))
        if mask.sum() >= thin.MIN_THIN and rng.random() < 0.5:  # the median exactly at the bound
            noise = float(np.median(d[mask])) / thin.SNR
        want = noise > 0 and mask.sum() >= thin.MIN_THIN and np.median(d[mask]) < thin.SNR * noise
        assert thin.needed(d, mask, noise) == want
        seen.add(bool(want))
    assert seen == {True, False}


def test_faint_part_is_the_thin_pixels_when_needed():
    """thin.faint_part (which skips making the thin pixels when too few core
    pixels are faint) against thin_pixels and needed, on random objects with
    a faint rim and a noise chosen around the faint core pixels' count."""
    rng = np.random.default_rng(13)
    seen = set()
    for _ in range(200):
        h, w = rng.integers(3, 40, 2)
        core = ndimage.uniform_filter(rng.random((h, w)), 3) < rng.uniform(0.2, 0.6)
        lines = np.zeros((h, w), bool)  # thin parts: 1-px rows and columns
        lines[rng.integers(0, h, 2), :] = lines[:, rng.integers(0, w, 2)] = True
        lines &= rng.random((h, w)) < 0.9
        core |= lines
        seed = core & (rng.random((h, w)) < 0.8)
        d = np.where(core, rng.integers(20, 256, (h, w)), rng.integers(0, 20, (h, w))).astype(np.uint8)
        faint = core & (lines | (rng.random((h, w)) < 0.1)) & (rng.random((h, w)) < rng.uniform(0, 1))
        d[faint] = rng.integers(0, 30, faint.sum())
        noise = float(rng.uniform(0.5, 8))
        feather = int(rng.integers(0, 4))
        thin_px = thin.thin_pixels(core, seed, feather)
        got = thin.faint_part(d, core, seed, feather, noise)
        if thin.needed(d, thin_px, noise):
            assert got is not None and np.array_equal(got, thin_px)
        else:
            assert got is None
        seen.add((got is not None, int((core & (d < thin.SNR * noise)).sum()) >= 5))
    assert seen == {(True, True), (False, True), (False, False)}
