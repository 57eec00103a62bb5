"""The colour-video edge alpha of :mod:`videosprites.extraction.alpha`: un-mixing
in luma (Y'CbCr 4:2:0 chroma smears a coloured edge, Y does not) and against the
one nearby interior colour that explains the pixel (sampling, background known);
the numba kernel against its numpy twin; the legged synthetic creature against
its true alpha."""
from __future__ import annotations

import numpy as np
import pytest

from videosprites import synth
from videosprites.extraction import alpha as _alpha, matte as _matte, morph as _morph
from videosprites.extraction.extract import extract


def _kernel(image, plate, d, core, lo, hi, feather):
    """The fused kernel's α on the whole array."""
    alpha, _, _ = _alpha.soft_alpha_moments(image, plate, d, np.ascontiguousarray(core),
                                            np.ascontiguousarray(core), lo, hi, feather)
    return alpha


def test_sampled_alpha_matches_a_loop_over_the_window():
    """sampled_alpha (shifted arrays) against a per-pixel loop of its definition."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        h, w = rng.integers(4, 12, 2)
        image = rng.integers(0, 256, (h, w, 3)).astype(np.uint8)
        plate = rng.integers(0, 256, (h, w, 3)).astype(np.int16)
        interior = rng.random((h, w)) < 0.5
        least, radius = float(rng.uniform(10, 3000)), int(rng.integers(1, 3))
        got = _alpha.sampled_alpha(image, plate, interior, radius, least)
        img, b = image.astype(float), plate.astype(float)
        for y in range(h):
            for x in range(w):
                best_e, best_f, want = np.inf, 0.0, np.nan
                for yy in range(max(0, y - radius), min(h, y + radius + 1)):
                    for xx in range(max(0, x - radius), min(w, x + radius + 1)):
                        if (yy, xx) == (y, x) or not interior[yy, xx]:
                            continue
                        fb, ib = img[yy, xx] - b[y, x], img[y, x] - b[y, x]
                        if fb @ fb < least:
                            continue
                        a = np.clip(ib @ fb / (fb @ fb), 0, 1)
                        e = ((ib - a * fb) ** 2).sum()
                        if e < best_e:
                            fy = _alpha.luma(img[yy, xx]) - _alpha.luma(b[y, x])
                            iy = _alpha.luma(img[y, x]) - _alpha.luma(b[y, x])
                            best_e, best_f = e, fb @ fb
                            want = np.clip(iy * fy / fy ** 2, 0, 1) if fy ** 2 >= least else a
                ib, strong = img[y, x] - b[y, x], _alpha.STRONG ** 2 * least
                if best_e < np.inf and best_e > _alpha.UNEXPLAINED * (ib @ ib) and min(ib @ ib, best_f) >= strong:
                    want = 1.0  # a strong colour the strong best candidate leaves unexplained: its own F
                assert np.isnan(got[y, x]) == np.isnan(want) and (np.isnan(want) or np.isclose(got[y, x], want))


def test_a_smeared_chroma_edge_is_unmixed_in_luma():
    """A grey body (100) on a grey floor (200), its half-covered edge column at
    150 in luma but with ±60 of chroma smeared into R and B (what 4:2:0 does to
    a coloured edge): in luma the edge is ½, whatever R and B say; kernel and twin agree."""
    image = np.full((12, 14, 3), 200, np.uint8)
    image[3:9, 3:8] = 100
    yy = 150.0
    r, b = yy + 60, yy - 60 * 0.299 / 0.114  # R and B moved, Y kept: 0.299 ΔR + 0.114 ΔB = 0
    image[3:9, 8] = np.clip(np.rint([r, yy, b]), 0, 255)
    plate = np.full((12, 14, 3), 200, np.int16)
    d = _matte.difference(image, plate)
    core = _morph.clean(d >= 40)
    twin = _alpha.soft_alpha(image, plate, d, core, 20, 40, 2)
    assert np.allclose(twin[4:8, 8], 0.5, atol=0.02)
    assert np.allclose(_kernel(image, plate, d, core, 20, 40, 2), twin)


def test_an_edge_is_unmixed_against_the_interior_colour_that_explains_it():
    """A red part above a yellow one (darker and brighter than the sand floor)
    beside a dark body, the parts' outer column half covered: at the red edge
    pixel next to the yellow, the window's mean interior colour mixes the two
    (α 0.63); the sampled red neighbour gives ½."""
    floor, red, yellow = np.array([176, 166, 136]), np.array([200, 50, 40]), np.array([230, 200, 60])
    image = np.broadcast_to(floor, (14, 16, 3)).copy()
    image[3:11, 3:9] = (35, 60, 75)
    image[3:7, 9:11], image[7:11, 9:12] = red, yellow
    image[3:7, 11], image[7:11, 12] = np.rint((red + floor) / 2), np.rint((yellow + floor) / 2)
    image = image.astype(np.uint8)
    plate = np.broadcast_to(floor, (14, 16, 3)).astype(np.int16)
    d = _matte.difference(image, plate)
    core = _morph.clean(d >= 40)
    twin = _alpha.soft_alpha(image, plate, d, core, 20, 40, 2)
    assert np.allclose(twin[4:7, 11], 0.5, atol=0.02)
    interior = _morph.square_filter(core, 1, dilate=False)  # soft_alpha's, the seed being the core
    assert abs(_alpha.projected_alpha(image, plate, interior, 1, 400.0)[6, 11] - 0.5) > 0.1
    assert np.allclose(_kernel(image, plate, d, core, 20, 40, 2), twin)


def test_a_strong_colour_no_interior_pixel_explains_is_opaque():
    """A white eye column at the edge of a red head on the sand floor (white is
    brighter than the floor, red darker: un-mixed against the red interior its α
    was 0) is opaque; the same column at a weak difference from the floor keeps
    the un-mixed α; kernel and twin agree."""
    floor, red = np.array([176, 166, 136]), np.array([200, 50, 40])
    image = np.broadcast_to(floor, (12, 14, 3)).copy()
    image[3:9, 3:8] = red
    image[3:6, 8], image[6:9, 8] = (240, 240, 230), (190, 178, 150)  # strong white, faint pale
    image = image.astype(np.uint8)
    plate = np.broadcast_to(floor, (12, 14, 3)).astype(np.int16)
    d = _matte.difference(image, plate)
    core = _morph.clean(d >= 10)
    twin = _alpha.soft_alpha(image, plate, d, core, 10, 20, 2)  # |I − B|: white 136, pale 23 (< 4·10)
    assert np.all(twin[4:6, 8] == 1.0)
    assert np.all(twin[6:8, 8] < 0.5)
    assert np.allclose(_kernel(image, plate, d, core, 10, 20, 2), twin)


@pytest.mark.slow
def test_legged_creature_alpha_against_the_truth(tmp_path):
    """bench_extract's legged clip (300 frames, 240×180, seed 0): IoU (α > ½)
    median 0.888 (p5 0.861); 0.880 (0.849) with the window-mean colour in RGB."""
    csv = synth.synthesize(tmp_path / "b.mp4", frames=300, size=(240, 180), seed=0, creature="legged")
    lib = extract(tmp_path / "b.mp4", tmp_path / "p")
    ious = []
    for i in np.flatnonzero(lib.flags == 0)[::3]:
        true = synth.true_alpha(csv, int(lib.frame[i])) > 0.5
        ours = np.zeros(true.shape, bool)
        c, (x0, y0) = lib.crop(i), lib.crop_origin[i]
        ours[y0:y0 + c.shape[0], x0:x0 + c.shape[1]] = c[..., 3] > 127
        ious.append((true & ours).sum() / (true | ours).sum())
    assert np.median(ious) >= 0.885 and np.percentile(ious, 5) >= 0.855


def test_floor_between_converging_legs_is_not_opaque():
    """Two legs 3 px wide with the floor in a 1-px gap between them: the
    growth's 3×3 mean bridges the gap, so the grown mask is solid and its
    erosion by two covers the gap; only pixels with d ≥ lo may be opaque
    there (the old rule made the floor opaque: α = 1)."""
    plate = np.full((15, 15), 200, np.int16)
    image = np.full((15, 15), 200, np.uint8)
    image[2:13, 4:7] = image[2:13, 8:11] = 60          # the legs; column 7 is floor
    d = np.abs(image.astype(np.int16) - plate).astype(np.uint8)
    core = np.zeros((15, 15), bool)
    core[1:14, 3:12] = True                             # grown: legs + the bridged gap + their edge
    seed = d >= 70
    for alpha in (_alpha.soft_alpha(image, plate, d, core, 35.0, 70.0, 3, seed=seed),
                  _alpha.soft_alpha_moments(image, plate, d, core, seed, 35.0, 70.0, 3)[0]):
        assert np.all(alpha[3:12, 7] == 0.0)             # the floor in the gap
        assert np.all(alpha[3:12, 5] == 1.0) and np.all(alpha[3:12, 9] == 1.0)  # the legs' middles
