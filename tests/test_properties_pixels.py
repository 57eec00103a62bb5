"""Property tests (hypothesis) for the per-pixel kernels of extraction and for
the motion measures: each numba pass against its scipy or numpy twin on drawn
masks and crops (empty, full, one pixel wide, single rows and columns: the
shapes hypothesis shrinks failures to), and the naturalness measures of
:mod:`videosprites.motion.quality` against their definitions, including the
degenerate sequences (one frame held, a 2–3-frame cycle) they exist to catch."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import ndimage

from videosprites.extraction import canvas, matte, morph
from videosprites.motion import quality

PROPERTY = settings(max_examples=40, deadline=None)
SIDES = st.integers(1, 24)


@st.composite
def masks(draw, max_side: int = 24):
    """(h, w) bool mask of a drawn density, from all-background to all-foreground."""
    h, w = draw(st.integers(1, max_side)), draw(st.integers(1, max_side))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    return rng.random((h, w)) < draw(st.sampled_from([0.0, 0.2, 0.5, 0.8, 1.0]))


@st.composite
def crops(draw):
    """(h, w, 4) uint8 straight-alpha crop with some transparent pixels, and a
    centroid (x, y) inside it."""
    h, w = draw(SIDES), draw(SIDES)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    crop = rng.integers(0, 256, (h, w, 4), dtype=np.uint8)
    crop[..., 3][rng.random((h, w)) < draw(st.sampled_from([0.0, 0.5, 0.9]))] = 0
    centre = np.array([rng.uniform(0, w - 1), rng.uniform(0, h - 1)]) if h * w > 1 else np.zeros(2)
    return crop, centre


def partition(labels: np.ndarray) -> set[frozenset]:
    """The foreground pixels of a label image as a set of pixel sets (label values ignored)."""
    flat = labels.ravel()
    return {frozenset(np.flatnonzero(flat == v).tolist()) for v in np.unique(flat[flat > 0])}


# ---------------------------------------------------------------- morphology

@PROPERTY
@given(masks(), st.integers(1, 3))
def test_square_filter_is_scipys_binary_dilation_and_erosion(mask, radius):
    square = np.ones((2 * radius + 1,) * 2, bool)
    assert np.array_equal(morph.square_filter(mask, radius, dilate=True), ndimage.binary_dilation(mask, square))
    assert np.array_equal(morph.square_filter(mask, radius, dilate=False), ndimage.binary_erosion(mask, square))


@PROPERTY
@given(masks())
def test_clean_equals_its_scipy_twin(mask):
    cleaned = morph.clean(mask)
    assert np.array_equal(cleaned, morph.clean_reference(mask))
    assert cleaned.shape == mask.shape and cleaned.dtype == bool


@PROPERTY
@given(masks(), st.integers(1, 6))
def test_components_are_scipys_8_connected_labels_above_the_area(mask, min_area):
    labels, ids, sizes, boxes = morph.components(mask, min_area)
    ref, n = ndimage.label(mask, np.ones((3, 3), bool))
    ref_sizes = np.bincount(ref.ravel(), minlength=n + 1)
    kept_ref = partition(np.where(np.isin(ref, np.flatnonzero(ref_sizes >= min_area)) & (ref > 0), ref, 0))
    kept = partition(np.where(np.isin(labels, ids), labels, 0))
    assert kept == kept_ref
    for i, size, box in zip(ids, sizes, boxes):
        assert size == np.count_nonzero(labels == i) >= min_area
        assert np.count_nonzero(labels[box] == i) == size  # the box holds the whole component


@PROPERTY
@given(st.integers(2, 24), st.integers(2, 24), st.integers(0, 2**32 - 1), st.floats(10, 80))
def test_grow_equals_its_twin_and_never_enters_another_component(h, w, seed, low):
    rng = np.random.default_rng(seed)
    d = ndimage.uniform_filter(rng.integers(0, 120, (h, w)), 2).astype(np.uint8)
    labels, ids, _, _ = morph.components(d >= 70, 1)
    if not len(ids):
        return
    pick = int(rng.choice(ids))
    got = morph.grow(d, labels, pick, low)
    assert np.array_equal(got, morph.grow_reference(d, labels, pick, low))
    assert got[labels == pick].all()  # the seed component is kept whole
    assert not (got & (labels > 0) & (labels != pick)).any()


# ---------------------------------------------------------------- canvas and difference

@PROPERTY
@given(crops(), st.sampled_from([0.5, 0.9, 0.95, 1.0]))
def test_mass_radius_equals_its_numpy_twin(case, fraction):
    crop, centre = case
    h, w = crop.shape[:2]
    got = canvas.mass_radius(crop.ravel(), np.array([0, crop.size]), np.array([[h, w]]), centre[None],
                             np.array([0]), fraction=fraction)
    assert got[0] == canvas.mass_radius_reference(crop, centre, fraction)


@PROPERTY
@given(crops(), st.sampled_from([0.5, 1.0, 1.7]), st.integers(1, 20))
def test_resample_equals_its_numpy_twin_within_one_level(case, scale, size):
    crop, centre = case
    h, w = crop.shape[:2]
    got = canvas.resample_stack(crop.ravel(), np.array([0, crop.size]), np.array([[h, w]]), centre[None],
                                scale, size)[0]
    ref = canvas.resample_reference(crop, centre, scale, size)
    assert got.shape == ref.shape == (size, size, 4)
    assert np.abs(got[..., 3].astype(int) - ref[..., 3]).max() <= 1  # float32 kernel vs float64 twin
    seen = (got[..., 3] > 2) & (ref[..., 3] > 2)  # colour is only defined where alpha is
    assert np.abs(got[seen, :3].astype(int) - ref[seen, :3]).max(initial=0) <= 2


@PROPERTY
@given(SIDES, SIDES, st.integers(0, 2**32 - 1), st.booleans(), st.booleans())
def test_difference_equals_its_numpy_twin(h, w, seed, gray, with_keep):
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    plate = rng.integers(0, 256, (h, w, 3)).astype(np.int16)  # the plate's dtype by contract
    if gray:
        image, plate = image[..., 0], plate[..., 0]
    keep = rng.random((h, w)) < 0.7 if with_keep else None
    got = matte.difference(image, plate, keep)
    assert got.dtype == np.uint8 and got.shape == (h, w)
    assert np.array_equal(got, matte.difference_reference(image, plate, keep))


# ---------------------------------------------------------------- naturalness measures

SEQUENCES = hnp.arrays(np.int64, st.integers(1, 80), elements=st.integers(0, 30))


@PROPERTY
@given(SEQUENCES)
def test_frozen_stretches_tile_the_sequence(samples):
    runs = quality.frozen_lengths(samples)
    assert runs.sum() == len(samples) and (runs >= 1).all()
    assert len(runs) == 1 + np.count_nonzero(samples[1:] != samples[:-1])


@PROPERTY
@given(SEQUENCES, st.integers(1, 40))
def test_revisits_match_their_definition(samples, window):
    got = quality.revisits(samples, window)
    want = [samples[k] in samples[max(0, k - window):k] for k in range(len(samples))]
    assert got.tolist() == want


@PROPERTY
@given(SEQUENCES)
def test_loop_frames_match_their_definition(samples):
    w, d = quality.LOOP_WINDOW, quality.LOOP_DISTINCT
    got = quality.loop_frames(samples)
    w = min(w, len(samples))
    bad = [len(set(samples[s:s + w].tolist())) <= d for s in range(len(samples) - w + 1)]
    want = [any(bad[s] for s in range(max(0, k - w + 1), min(k, len(bad) - 1) + 1)) for k in range(len(samples))]
    assert got.tolist() == want


@PROPERTY
@given(st.integers(1, 3), st.integers(quality.LOOP_WINDOW, 90), st.integers(0, 1000))
def test_a_cycle_of_three_or_fewer_frames_is_all_loop_and_all_revisit(period, length, start):
    samples = start + np.arange(length) % period  # one frame held, or i → i+1 → i+2 → i …
    assert quality.loop_frames(samples).all()
    assert quality.revisits(samples, period)[period:].all()
    assert quality.frozen_lengths(samples).max() == (length if period == 1 else 1)


@PROPERTY
@given(st.integers(1, 90), st.integers(0, 1000))
def test_original_footage_is_never_a_loop_nor_a_revisit(length, start):
    samples = start + np.arange(length)
    assert not quality.loop_frames(samples).any() or length <= quality.LOOP_DISTINCT
    assert not quality.revisits(samples, 1000).any()
    assert (quality.frozen_lengths(samples) == 1).all()
