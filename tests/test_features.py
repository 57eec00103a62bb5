"""The six pair features, the L2 baseline and features.h5 (issue 3, item 1)."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from videosprites.similarity import kernels as _kernels, features, l2, pair_kernels as _pair_kernels
from videosprites.errors import ParameterError, StaleError
from videosprites.similarity.align import ALIGN_SPEED, heading_aligned
from videosprites.similarity.features import compute_features, load_features, pair_features, pair_features_block
from videosprites.similarity.l2 import l2_distance
from videosprites.library import SpriteLibrary

from conftest import assert_clean_error, run_cli


def random_stack(rng, n: int, size: int = 12) -> np.ndarray:
    """(n, size, size, 4) uint8 RGBA with about a third of the alphas 0."""
    stack = rng.integers(0, 256, (n, size, size, 4), dtype=np.uint8)
    stack[..., 3][rng.random((n, size, size)) < 0.3] = 0
    return stack


def blob_stack(rng, n: int, size: int = 32) -> np.ndarray:
    """(n, size, size, 4) uint8 RGBA sprites: soft discs of random radius and
    offset (alpha 0 outside), so tiles overlap on a small part of the canvas."""
    stack = rng.integers(0, 256, (n, size, size, 4), dtype=np.uint8)
    yy, xx = np.mgrid[:size, :size]
    centre = size / 2 + rng.normal(scale=size / 10, size=(n, 2))
    radius = rng.uniform(1, size / 6, n)
    dist = np.hypot(xx - centre[:, 0, None, None], yy - centre[:, 1, None, None])
    stack[..., 3] = np.clip((radius[:, None, None] - dist) * 128, 0, 255).astype(np.uint8)
    return stack


def make_library(n: int, *, size: int = 12, seed: int = 0, runs: int = 3) -> SpriteLibrary:
    """A small library of random sprites in ``runs`` runs of consecutive frames."""
    rng = np.random.default_rng(seed)
    stack = random_stack(rng, n, size)
    run = np.sort(rng.integers(0, runs, n)).astype(np.int32)
    return SpriteLibrary(
        crops=stack.reshape(-1), crop_offsets=np.arange(n + 1, dtype=np.int64) * size * size * 4,
        crop_shapes=np.full((n, 2), size, np.int32), crop_origin=np.zeros((n, 2), np.int32),
        frame=(np.arange(n) + 5 * run).astype(np.int32), position=rng.random((n, 2)) * 100,
        velocity=rng.normal(size=(n, 2)) * 3, area=stack[..., 3].sum(axis=(1, 2)) / 255.0, run=run,
        background=np.zeros((8, 8, 3), np.uint8), stack=stack, stack_scale=1.0, fps=30.0)


def oracle(stack, velocity, area, *, min_speed=features.MIN_SPEED) -> np.ndarray:
    """(6, N, N) float64 features from the plain-numpy twins."""
    side = (np.asarray(velocity, float), _pair_kernels.mean_colour_numpy(stack), np.asarray(area, float))
    cheap = _pair_kernels.sample_terms_numpy(side, side, min_speed=min_speed, neutral=np.pi / 2)
    pixels = _kernels.pixel_terms_numpy(features.planes(stack), features.planes(stack))
    return np.stack([cheap[0], cheap[1], pixels[0], pixels[1], cheap[2], cheap[3]])


def max_rel_err(got, ref) -> float:
    """Max |got − ref| / |ref| over entries with ref ≠ 0; entries with ref = 0 must be 0."""
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    zero = ref == 0
    assert np.all(np.abs(got[zero]) < 1e-6), np.abs(got[zero]).max()
    return float((np.abs(got - ref)[~zero] / np.abs(ref[~zero])).max(initial=0.0))


# ---------------------------------------------------------------- kernels vs numpy oracles

SHAPES = [(1, 1), (2, 2), (7, 7), (8, 8), (9, 9), (23, 23), (5, 19)]


@pytest.mark.parametrize("rows,cols,upper", [(r, c, u) for r, c in SHAPES for u in (False, True)]
                         + [(17, 3, False)])
def test_pixel_kernel_matches_numpy_oracle(rows, cols, upper):
    rng = np.random.default_rng(rows * 100 + cols)
    y = features.planes(random_stack(rng, cols, size=9))
    x = y[:rows] if upper else features.planes(random_stack(rng, rows, size=9))
    got = _kernels.pixel_terms(x, y, upper=upper, tile=4)
    assert got.shape == (2, rows, cols) and got.dtype == np.float32
    assert max_rel_err(got, _kernels.pixel_terms_numpy(x, y)) <= 1e-5


@pytest.mark.parametrize("rows,cols,upper", [(40, 40, True), (13, 40, True), (21, 30, False)])
def test_pixel_kernel_on_sparse_blobs_matches_numpy_oracle(rows, cols, upper):
    rng = np.random.default_rng(rows + cols)
    y = features.planes(blob_stack(rng, cols))
    x = y[:rows] if upper else features.planes(blob_stack(rng, rows))
    spans = _kernels.tile_spans(_kernels.alpha_spans(x[:, 3]), 8)
    assert (spans[:, 1] - spans[:, 0]).clip(0).sum(axis=1).max() < 0.5 * 32 * 32   # gathered
    got = _kernels.pixel_terms(x, y, upper=upper, tile=8)
    assert max_rel_err(got, _kernels.pixel_terms_numpy(x, y)) <= 1e-5
    if rows == cols:
        assert np.array_equal(got, got.transpose(0, 2, 1))


def test_disjoint_supports_share_nothing():
    stack = np.zeros((2, 16, 16, 4), np.uint8)
    stack[0, :4, :4] = (255, 0, 0, 255)
    stack[1, 10:, 10:] = (0, 0, 255, 100)
    got = _kernels.pixel_terms(features.planes(stack), features.planes(stack), upper=True)
    assert got[0, 0, 1] == 0
    assert got[1, 0, 1] == pytest.approx((16 * 255 + 36 * 100) / 255, rel=1e-7)


@pytest.mark.parametrize("n", [1, 2, 9, 31])
def test_pair_features_match_numpy_oracle(n):
    rng = np.random.default_rng(n)
    stack = random_stack(rng, n, size=16)
    velocity = rng.normal(size=(n, 2))
    velocity[::4] *= 0.01                       # some below min_speed: neutral angles
    area = rng.random(n) * 500
    got = pair_features(stack, velocity, area)
    assert got.shape == (6, n, n) and got.dtype == np.float32
    ref = oracle(stack, velocity, area)
    for k in range(6):
        assert max_rel_err(got[k], ref[k]) <= 1e-5, features.FEATURE_NAMES[k]


def test_prepare_stack_equals_numpy_planes_and_mean_colour_and_handles_no_alpha():
    stack = random_stack(np.random.default_rng(3), 10)
    stack[4, ..., 3] = 0
    stack[6, 2:5, :, 3] = 0                      # empty canvas rows: span (S, 0)
    planes, mean = _pair_kernels.prepare_stack(stack)
    ref = _kernels.prepare(features.planes(stack))
    assert np.array_equal(planes.data, ref.data) and np.array_equal(planes.sums, ref.sums)
    assert np.array_equal(planes.spans, ref.spans)
    np.testing.assert_allclose(mean, _pair_kernels.mean_colour_numpy(stack), rtol=1e-12)
    assert np.all(mean[4] == 0)


@pytest.mark.parametrize("make", [random_stack, blob_stack])
def test_per_pair_kernel_matches_numpy_oracle(make):
    rng = np.random.default_rng(21)
    stack = make(rng, 30)
    stack[3, ..., 3] = 0
    samples = (rng.normal(size=(30, 2)), _pair_kernels.mean_colour_numpy(stack), rng.random(30) * 100)
    samples[0][::5] *= 0.01                      # below min_speed: neutral angles
    a, b = rng.integers(0, 30, 200), rng.integers(0, 30, 200)
    a[:4] = b[:4] = 3                            # an empty sprite with itself
    planes, _ = _pair_kernels.prepare_stack(stack)
    got = _pair_kernels.pair_terms(planes, samples, a, b, min_speed=0.1, neutral=np.pi / 2)
    ref = _pair_kernels.pair_terms_numpy(planes.data, samples, a, b, min_speed=0.1, neutral=np.pi / 2)
    assert got.shape == (6, 200) and got.dtype == np.float32
    for k in range(6):
        assert max_rel_err(got[k], ref[k]) <= 1e-5, features.FEATURE_NAMES[k]


def test_features_are_symmetric_with_zero_diagonal():
    lib = make_library(37, seed=4)
    f = pair_features(lib.stack, lib.velocity, lib.area)
    assert np.array_equal(f, f.transpose(0, 2, 1))
    assert np.all(f[:, np.arange(37), np.arange(37)] == 0)
    assert np.isfinite(f).all() and (f >= 0).all() and (f[1] <= np.pi).all()


def test_block_equals_the_dense_slice():
    lib = make_library(30, seed=5)
    dense = pair_features(lib.stack, lib.velocity, lib.area)
    r, c = np.arange(3, 14), np.arange(10, 30)
    block = pair_features_block(lib.stack[r], lib.stack[c], lib.velocity[r], lib.velocity[c],
                                lib.area[r], lib.area[c])
    np.testing.assert_allclose(block, dense[:, r][:, :, c], rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------- known answers

def solid(rgb, alpha, size=8) -> np.ndarray:
    s = np.empty((size, size, 4), np.uint8)
    s[..., :3], s[..., 3] = rgb, alpha
    return s


def test_identical_sprites_give_zero():
    s = random_stack(np.random.default_rng(6), 1)[0]
    f = pair_features(np.stack([s, s]), np.array([[1.0, 2.0], [1.0, 2.0]]), np.array([40.0, 40.0]))
    assert np.all(f == 0)


def test_copy_with_half_alpha():
    rng = np.random.default_rng(7)
    s = rng.integers(0, 256, (8, 8, 4), dtype=np.uint8)
    s[..., 3] = rng.integers(0, 128, (8, 8)) * 2
    half = s.copy()
    half[..., 3] //= 2
    area = np.array([s[..., 3].sum(), half[..., 3].sum()]) / 255.0
    f = pair_features(np.stack([s, half]), np.ones((2, 2)), area)[:, 0, 1]
    assert f[2] == 0 and f[4] == pytest.approx(0, abs=1e-12)          # same colours
    assert f[3] == pytest.approx(s[..., 3].sum() / 2 / 255, rel=1e-6)  # Σ |α − α/2|
    assert f[5] == pytest.approx(area[0] / 2, rel=1e-6)


def test_colour_terms_of_solid_sprites():
    stack = np.stack([solid((255, 0, 0), 255), solid((0, 255, 0), 51)])    # alpha 1 and 0.2
    f = pair_features(stack, np.ones((2, 2)), np.zeros(2))[:, 0, 1]
    assert f[2] == pytest.approx(64 * 0.2 * np.sqrt(2), rel=1e-6)   # P · min α · ‖(1,−1,0)‖
    assert f[3] == pytest.approx(64 * 0.8, rel=1e-6)
    assert f[4] == pytest.approx(np.sqrt(2), rel=1e-6)


@pytest.mark.parametrize("v, speed, angle", [
    ([[2, 0], [0, 3]], 1, np.pi / 2),            # perpendicular
    ([[1, 1], [-2, -2]], np.sqrt(2), np.pi),     # opposite
    ([[0, -1], [0, -4]], 3, 0),                  # same direction
    ([[0.01, 0], [0, 3]], 2.99, np.pi / 2),      # one below min_speed: neutral (not weighted)
    ([[0, 0], [0.05, 0]], 0.05, 0),              # both resting
    ([[0.25, 0], [0, 3]], 2.75, np.pi / 2 * 0.5),   # slower one at half the full-weight speed 0.5
    ([[0.3, 0], [-1, 0]], 0.7, np.pi * 0.6),     # opposite, weight 0.3 / 0.5
    ([[0.5, 0], [0, -0.5]], 0, np.pi / 2),       # both at the full-weight speed
])
def test_velocity_features(v, speed, angle):
    stack = np.stack([solid((9, 9, 9), 200)] * 2)
    f = pair_features(stack, np.array(v, float), np.zeros(2))
    assert f[0, 0, 1] == pytest.approx(speed, rel=1e-6)
    assert f[1, 0, 1] == pytest.approx(angle, abs=1e-6) and f[1, 1, 0] == f[1, 0, 1]


def test_bad_arrays_are_refused_with_the_parameter_named():
    stack = random_stack(np.random.default_rng(8), 3)
    with pytest.raises(ParameterError, match="stack_rows"):
        pair_features(stack.astype(np.float32), np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ParameterError, match="velocity_rows"):
        pair_features(stack, np.zeros((2, 2)), np.zeros(3))


# ---------------------------------------------------------------- L2 baseline

def l2_reference(stack, has_next, m) -> np.ndarray:
    """Brute force: premultiplied RGBA L2, then the dynamics filter pair by pair."""
    x = stack.reshape(len(stack), -1, 4).astype(float) / 255
    x[..., :3] *= x[..., 3:]
    x = x.reshape(len(stack), -1)
    d = np.sqrt(((x[:, None] - x[None]) ** 2).sum(axis=2))
    if m == 0:
        return d
    w = l2.binomial_weights(m)

    def exists(i, k):   # i+k reached from i through natural successors
        lo, hi = min(i, i + k), max(i, i + k)
        return 0 <= lo and hi < len(stack) and bool(np.all(has_next[lo:hi]))

    out = np.empty_like(d)
    for i in range(len(d)):
        for j in range(len(d)):
            ks = [k for k in range(-m, m) if exists(i, k) and exists(j, k)]
            ws = np.array([w[k + m] for k in ks])
            out[i, j] = ws @ np.array([d[i + k, j + k] for k in ks]) / ws.sum()
    return out


@pytest.mark.parametrize("m", [0, 1, 2])
def test_l2_baseline_matches_brute_force(m):
    lib = make_library(21, seed=9, runs=3)
    got = l2_distance(lib.stack, has_next=lib.has_next(), m=m)
    ref = l2_reference(lib.stack, lib.has_next(), m)
    np.fill_diagonal(ref, 0)
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-3 * np.sqrt(ref.max()))
    assert np.array_equal(got, got.T)


def test_l2_ignores_colour_under_zero_alpha():
    a, b = solid((255, 0, 0), 0), solid((0, 0, 255), 0)
    assert l2_distance(np.stack([a, b]))[0, 1] == pytest.approx(0, abs=1e-6)


def test_binomial_weights_and_chain_extent():
    np.testing.assert_allclose(l2.binomial_weights(2), [1 / 8, 3 / 8, 3 / 8, 1 / 8])
    back, ahead = l2.chain_extent(np.array([1, 1, 0, 0, 1, 0], bool))
    assert back.tolist() == [0, 1, 2, 0, 0, 1] and ahead.tolist() == [2, 1, 0, 0, 1, 0]


# ---------------------------------------------------------------- features.h5

@pytest.fixture
def project(tmp_path):
    lib = make_library(23, seed=10)
    lib.save(tmp_path / "sprites.h5")
    return tmp_path, lib


def test_compute_and_load_round_trip(project):
    folder, lib = project
    path = compute_features(folder, block=5, l2_filter=1)
    f, l2 = load_features(folder)
    np.testing.assert_array_equal(f, pair_features(heading_aligned(lib.stack, lib.velocity),
                                                   lib.velocity, lib.area))
    np.testing.assert_allclose(l2, l2_distance(lib.stack, has_next=lib.has_next(), m=1), atol=1e-5)
    with h5py.File(path) as h5:
        assert h5.attrs["kind"] == "features" and "done" not in h5
        assert h5["features"].chunks == (1, 5, 5)
    assert not (folder / "features.h5.partial").exists()


def test_resume_after_interruption_gives_identical_output(project, tmp_path_factory, monkeypatch):
    folder, lib = project
    clean = tmp_path_factory.mktemp("clean")
    lib.save(clean / "sprites.h5")
    compute_features(clean, block=4)
    real_block, calls = features._block, []

    def interrupted(*args, **kwargs):   # Ctrl-C during the third block of the first run
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real_block(*args, **kwargs)

    monkeypatch.setattr(features, "_block", interrupted)
    with pytest.raises(KeyboardInterrupt):
        compute_features(folder, block=4)
    assert (folder / "features.h5.partial").exists() and not (folder / "features.h5").exists()
    calls[:] = [1] * 3
    compute_features(folder, block=4)
    del calls[:3]
    assert len(calls) == 6 - 2                     # 6 blocks of 4 rows, 2 were finished
    for a, b in zip(load_features(folder), load_features(clean)):
        np.testing.assert_array_equal(a, b)


def test_partial_with_other_parameters_is_started_afresh(project, monkeypatch):
    folder, lib = project
    monkeypatch.setattr(features, "l2_rows", lambda *a: (_ for _ in ()).throw(KeyboardInterrupt))
    with pytest.raises(KeyboardInterrupt):
        compute_features(folder, block=4)
    monkeypatch.undo()
    compute_features(folder, block=6)
    np.testing.assert_array_equal(load_features(folder)[0], pair_features(
        heading_aligned(lib.stack, lib.velocity), lib.velocity, lib.area))


def test_changed_sprites_make_features_stale(project):
    folder, lib = project
    compute_features(folder)
    lib.velocity = lib.velocity + 1
    lib.save(folder / "sprites.h5")
    with pytest.raises(StaleError, match="vsprite features"):
        load_features(folder)


def test_cli_writes_features(project):
    folder, _ = project
    proc = run_cli("features", folder, "--block", "7", "--l2-filter", "2")
    assert proc.returncode == 0, proc.stderr
    assert "features.h5" in proc.stdout
    assert load_features(folder)[0].shape == (6, 23, 23)


def test_l2_filter_on_the_candidate_path_is_a_clean_error(project):
    folder, _ = project
    before = sorted(p.name for p in folder.iterdir())
    assert_clean_error(run_cli("features", folder, "--candidates", "5", "--l2-filter", "2"),
                       "--l2-filter", "--dense")
    assert sorted(p.name for p in folder.iterdir()) == before


def test_cli_without_sprites_names_extract(tmp_path):
    assert_clean_error(run_cli("features", tmp_path), "sprites.h5", "vsprite extract")


def test_bad_options_are_clean_errors_and_write_nothing(project):
    folder, _ = project
    for bad in ({"block": 0}, {"l2_filter": -1}, {"min_speed": float("nan")}):
        with pytest.raises(ParameterError):
            compute_features(folder, **bad)
    assert_clean_error(run_cli("features", folder, "--block", "-3", "--dense"), "block")
    assert not (folder / "features.h5").exists() and not (folder / "features.h5.partial").exists()


def test_pair_list_equals_the_dense_entries():
    lib = make_library(45, seed=11)
    lib.stack = blob_stack(np.random.default_rng(11), 45)
    dense = pair_features(lib.stack, lib.velocity, lib.area)
    rng = np.random.default_rng(12)
    i, j = rng.integers(0, 45, 300), rng.integers(0, 45, 300)
    i[:5], j[:5] = j[5:10], i[5:10]            # both orders of some pairs
    got = features.pair_features_pairs(lib.stack, lib.velocity, lib.area, i, j)
    assert got.shape == (6, 300)
    np.testing.assert_allclose(got, dense[:, i, j], rtol=1e-6, atol=1e-6)
    with pytest.raises(ParameterError, match="sample indices"):
        features.pair_features_pairs(lib.stack, lib.velocity, lib.area, [0, 45], [1, 2])


def test_heading_alignment_kernel_matches_scipy_rotate():
    # Oracle: scipy.ndimage.rotate, bilinear, same canvas, per image.
    from scipy import ndimage

    rng = np.random.default_rng(11)
    stack = rng.integers(0, 256, (24, 33, 33, 4), dtype=np.uint8)
    velocity = rng.normal(size=(24, 2)) * 2
    velocity[:4] *= 0.01                                  # slow: left as they are
    got = heading_aligned(stack, velocity)
    ref = stack.copy()
    for k in np.flatnonzero(np.hypot(*velocity.T) >= ALIGN_SPEED):
        ndimage.rotate(stack[k], np.degrees(np.arctan2(velocity[k, 1], velocity[k, 0])), axes=(1, 0),
                       reshape=False, order=1, output=ref[k])
    diff = np.abs(got.astype(int) - ref.astype(int))
    assert diff.max() <= 1 and np.mean(diff > 0) < 1e-3      # rounding at exact halves only
    np.testing.assert_array_equal(got[:4], stack[:4])


@pytest.mark.parametrize("vx, vy", [(1.0, 0.0), (0.0, 2.0), (-1.5, 1.5), (-0.3, -1.0)])
def test_heading_alignment_turns_the_velocity_to_plus_x(vx, vy):
    # A bar from the centre along the velocity (image coordinates, y down) ends
    # along +x; a slow sample (speed below ALIGN_SPEED) is left as it was.
    size, c = 41, 20
    bar = np.zeros((size, size, 4), np.uint8)
    d = np.array([vx, vy]) / np.hypot(vx, vy)
    for r in np.linspace(0, 15, 60):
        x, y = np.rint(c + r * d).astype(int)
        bar[y, x] = (200, 100, 50, 255)
    stack = np.stack([bar, bar])
    out = heading_aligned(stack, np.array([[vx, vy], [0.9 * ALIGN_SPEED, 0.0]]))
    ys, xs = np.nonzero(out[0, ..., 3] > 100)
    assert np.all(np.abs(ys - c) <= 1) and xs.min() >= c - 1 and xs.max() >= c + 13
    np.testing.assert_array_equal(out[1], bar)
    assert out.dtype == np.uint8 and out.shape == stack.shape
