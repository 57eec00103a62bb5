"""Extraction against the truth of harder synthetic scenes (``vsprite synth
--second --tail --drift``, ``--creature legged``): one identity through
crossings, flagged merges, the thin faint tail in the alpha, lighting drift
measured, holes between legs left transparent; flagged samples out of the graph."""
from __future__ import annotations

import h5py
import numpy as np
import pytest
from scipy import ndimage

from videosprites import synth
from videosprites.extraction.extract import extract
from videosprites.library import SpriteLibrary
from videosprites.extraction.track import FLAG_MERGED, FLAG_PARTIAL


def _ours(lib: SpriteLibrary, i: int, shape) -> np.ndarray:
    out = np.zeros(shape, np.float32)
    crop, (x0, y0) = lib.crop(i), lib.crop_origin[i]
    out[y0:y0 + crop.shape[0], x0:x0 + crop.shape[1]] = crop[..., 3] / 255.0
    return out


def _iou(lib, csv, every=5):
    ious = []
    for i in np.flatnonzero(lib.flags == 0)[::every]:
        true = synth.true_alpha(csv, int(lib.frame[i]))
        t, o = true > 0.5, _ours(lib, i, true.shape) > 0.5
        ious.append((t & o).sum() / (t | o).sum())
    return np.array(ious)


@pytest.fixture(scope="module")
def crossing(tmp_path_factory):
    d = tmp_path_factory.mktemp("crossing")
    csv = synth.synthesize(d / "s.mp4", frames=300, size=(240, 180), seed=0, second=True, tail=True, drift=0.3)
    return extract(d / "s.mp4", d / "p"), csv, synth.pose_path(d / "s.mp4", "second")


@pytest.mark.slow
def test_one_identity_through_crossings(crossing):
    lib, csv, second = crossing
    first, other = synth.load_pose(csv), synth.load_pose(second)
    f, good = lib.frame, lib.flags == 0
    err = np.hypot(*(lib.position - np.stack([first["cx"][f], first["cy"][f]], 1)).T)
    d12 = np.hypot(first["cx"] - other["cx"], first["cy"] - other["cy"])
    assert good.sum() >= 0.6 * 300
    assert err[good].max() < 4.0  # every unflagged sample is the first creature: 0 identity switches
    alone = np.hypot(*(lib.position - np.stack([other["cx"][f], other["cy"][f]], 1)).T)
    # nor does a flagged one follow the second creature alone (after a merge the nearest part was
    # as often the other one, then followed flagged partial for 80 frames)
    assert not ((alone < 2) & (err > 10)).any()
    touching = f[(lib.flags & (FLAG_MERGED | FLAG_PARTIAL)) != 0]
    assert len(touching) and np.median(d12[touching]) < 25  # flags only where they touch
    assert any(e == "merge" for _, e in lib.events)
    assert len(np.unique(lib.run)) > 4  # each merge ends the run
    assert not (lib.has_next() & ~good).any()  # flagged samples are out of the graph


@pytest.mark.slow
def test_no_unflagged_sample_carries_the_touching_creature(crossing):
    """A merge lasts until the area is back within 1.1× (was 1.2×): unflagged samples keep at
    most 30 px of α > ½ outside the true silhouette dilated by 1 px (89 with 1.2×: frames 60–65
    and 219 kept the second creature's faint edge attached)."""
    lib, csv, _ = crossing
    extra = []
    for i in np.flatnonzero(lib.flags == 0):
        true = synth.true_alpha(csv, int(lib.frame[i]))
        extra.append(int(((_ours(lib, i, true.shape) > 0.5) & ~ndimage.binary_dilation(true > 0.5)).sum()))
    assert max(extra) <= 30


@pytest.mark.slow
def test_tail_and_drift_in_the_alpha_and_light(crossing):
    lib, csv, _ = crossing
    ious = _iou(lib, csv)
    # 0.916 / 0.794 (p5) before the edge was un-mixed against the nearest interior colour and
    # merges were judged by the matte's area: a creature half under the first went unflagged
    assert np.median(ious) >= 0.925 and np.percentile(ious, 10) >= 0.86
    from videosprites.synth.scene import light

    truth = np.array([light(0.3, 300, int(k))[0] for k in lib.frame])
    # the gain is against the median plate (itself lit at the median gain), so it
    # follows the truth up to one factor; the truth's ±6-level offset flicker on a
    # ~150-level floor is ±4 % of a gain
    ratio = lib.light / truth
    assert np.std(ratio) / np.mean(ratio) < 0.04 and np.ptp(truth) > 0.25
    tail_px = []  # the thin tail's true pixels are kept
    for i in np.flatnonzero(lib.flags == 0)[::10]:
        from videosprites.synth.body import SUPERSAMPLE
        from videosprites.synth.scene import tail as tail_layer

        pose = {k: float(v[int(lib.frame[i])]) for k, v in synth.load_pose(csv).items()}
        layer = tail_layer(pose, 0.2 * 180, (240, 180), SUPERSAMPLE)
        (x0, y0), _, a = layer
        ours = _ours(lib, i, (180, 240))[y0:y0 + a.shape[0], x0:x0 + a.shape[1]]
        tail_px.append((ours[a > 0.5] > 0.25).mean())
    assert np.median(tail_px) >= 0.7


@pytest.mark.slow
def test_holes_between_legs_stay_transparent(tmp_path):
    csv = synth.synthesize(tmp_path / "b.mp4", frames=200, size=(240, 180), seed=1, creature="legged")
    lib = extract(tmp_path / "b.mp4", tmp_path / "p")
    false_fg, ious = [], []
    for i in range(0, lib.n, 4):
        true = synth.true_alpha(csv, int(lib.frame[i]))
        hole = ndimage.binary_fill_holes(true > 0.02) & (true < 0.02)  # floor enclosed by legs
        ours = _ours(lib, i, true.shape) > 0.5
        false_fg.append(int((hole & ours).sum()))
        if lib.flags[i] == 0:
            ious.append(((true > 0.5) & ours).sum() / ((true > 0.5) | ours).sum())
    assert np.percentile(false_fg, 95) <= 5
    # the legs the opening cuts off the body are grown into (without: median 0.892, p5 0.843)
    assert np.median(ious) >= 0.895 and np.percentile(ious, 5) >= 0.855


def test_flagged_samples_leave_the_graph_and_old_files_read(tmp_path):
    lib = SpriteLibrary(crops=np.zeros(16, np.uint8), crop_offsets=np.arange(5) * 4,
                        crop_shapes=np.ones((4, 2), np.int32), crop_origin=np.zeros((4, 2), np.int32),
                        frame=np.arange(4, dtype=np.int32), position=np.zeros((4, 2)), velocity=np.zeros((4, 2)),
                        area=np.ones(4), run=np.zeros(4, np.int32), background=np.zeros((2, 2, 3), np.uint8),
                        stack=np.zeros((4, 8, 8, 4), np.uint8), stack_scale=1.0, fps=30.0,
                        flags=np.array([0, 0, FLAG_MERGED, 0], np.uint8))
    assert lib.has_next().tolist() == [True, False, False, False]
    lib.params["keep_flagged"] = True
    assert lib.has_next().tolist() == [True, True, True, False]
    lib.params.clear()
    lib.save(tmp_path / "sprites.h5")
    back = SpriteLibrary.load(tmp_path / "sprites.h5")
    assert back.flags.tolist() == lib.flags.tolist() and back.has_next().tolist() == [True, False, False, False]
    with h5py.File(tmp_path / "sprites.h5", "a") as f:  # a format_version 1 file: no flags, no light
        del f["flags"], f["light"], f.attrs["checksums"]   # (nor dataset checksums)
        f.attrs["format_version"] = 1
    old = SpriteLibrary.load(tmp_path / "sprites.h5")
    assert old.flags.tolist() == [0, 0, 0, 0] and old.light.tolist() == [1, 1, 1, 1]


def test_mode_plate_removes_the_ghost_of_a_resting_animal():
    from videosprites.extraction.plate import mode_plate

    rng = np.random.default_rng(0)
    k, h, w = 21, 96, 128
    gain = np.linspace(1.0, 0.8, k)  # a lighting drift is not an object
    frames = 150 * gain[:, None, None] + rng.normal(0, 2, (k, h, w))
    rest = np.zeros((h, w), bool)
    rest[30:50, 40:70] = True
    # the animal lies there in 12 of 21 frames, bending: its grey changes frame to frame
    frames[:12, rest] = rng.uniform(30, 110, (12, 1))
    samples = np.clip(np.rint(frames), 0, 255).astype(np.uint8)[..., None]
    median = np.median(samples, axis=0).round().astype(np.uint8)
    plate = mode_plate(samples, median)[..., 0].astype(float)
    background = 150 * np.median(gain)  # the floor under the median frame's light
    assert np.abs(median[..., 0][rest] - background).min() > 20  # the median holds the ghost
    assert np.abs(plate[rest] - background).max() < 6  # the mode: the floor, each sample's light undone
    assert np.array_equal(plate[~rest], median[..., 0][~rest])  # elsewhere the median stays


def test_growth_drops_a_broad_shadow_and_keeps_the_tail_and_an_enclosed_patch():
    from videosprites.extraction import morph

    d = np.zeros((60, 80), np.uint8)
    yy, xx = np.mgrid[:60, :80]
    body = (yy - 30) ** 2 / 12 ** 2 + (xx - 30) ** 2 / 16 ** 2 <= 1
    shadow = ((yy - 30) ** 2 / 22 ** 2 + (xx - 30) ** 2 / 26 ** 2 <= 1) & ~body & (xx < 30)  # 10 px band
    tail = (np.abs(yy - 30) <= 1) & (xx > 44) & (xx < 75)   # 3 px wide, as faint as the shadow
    patch = (np.abs(yy - 30) <= 4) & (np.abs(xx - 30) <= 4)  # a low-contrast mark inside the body
    d[shadow], d[body], d[tail], d[patch] = 50, 150, 50, 50
    labels, ids, sizes, _ = morph.segment(d, 40, 10)
    core = labels == ids[np.argmax(sizes)]
    grown = morph.grow(d, labels, ids[np.argmax(sizes)], 16)
    strong = core & (d >= 75)
    kept = morph.keep_edges_and_thin_parts(grown, strong, core, 3, 3)
    edge = morph.square_filter(strong, 3, dilate=True)
    assert not (kept & shadow & ~edge).any() and (kept & shadow).sum() < 0.4 * shadow.sum()
    assert kept[tail].all() and kept[patch].all() and kept[body].all()


def test_a_short_clip_with_a_resting_fish_is_one_clean_run(tmp_path):
    """The 60-frame 160×120 clip (seed 3) whose fish rests for its second half:
    with a median plate 41 of 60 samples were flagged merged/partial (its ghost)."""
    csv = synth.synthesize(tmp_path / "f.mp4", frames=60, size=(160, 120), seed=3)
    lib = extract(tmp_path / "f.mp4", tmp_path / "p")
    truth = synth.load_pose(csv)
    err = np.hypot(lib.position[:, 0] - truth["cx"][lib.frame], lib.position[:, 1] - truth["cy"][lib.frame])
    assert lib.n == 60 and not lib.flags.any() and len(np.unique(lib.run)) == 1 and not lib.events
    assert np.median(err) < 1.0 and err.max() < 3.0


def test_a_dark_body_s_soft_shadow_is_not_a_grey_rim_and_its_tail_stays():
    """The mouse's case: a dark body (I 30 on a floor of 180) with a soft
    shadow ramping from I 110 beside it to the floor over 14 px, and a faint
    3-px tail. The sprite's α above 0.2 reaches at most 1 px past the body;
    the shadow beyond is transparent, the tail opaque (before: a 5–8 px grey
    rim at α 0.6–1)."""
    from videosprites.extraction.track import Tracker

    yy, xx = np.mgrid[:240, :320].astype(float)  # the body under a tenth of the frame
    r = np.hypot((yy - 60) / 20, (xx - 60) / 30)   # body: r ≤ 1
    out = (r - 1) * 24                              # ≈ px outside the body
    frame = np.full((240, 320), 180.0)
    shadow = (out > 0) & (out < 14)
    frame[shadow] = 110 + 70 * out[shadow] / 14
    frame[r <= 1] = 30
    tail = (np.abs(yy - 60) <= 1) & (xx > 95) & (xx < 150)
    frame[tail] = 120
    tr = Tracker(np.full((240, 320), 180, np.uint8), threshold=40, noise=1.5, feather=3)
    for _ in range(12):  # a shadow is taken for one after SHADOWED frames with it
        step = tr.step(np.rint(frame).astype(np.uint8))
    a = np.zeros((240, 320))
    c, (x0, y0) = step.cut.rgba, step.cut.origin
    a[y0:y0 + c.shape[0], x0:x0 + c.shape[1]] = c[..., 3] / 255
    assert a[r <= 0.95].min() == 1.0
    assert not (a[(out > 1.5) & ~np.any([np.abs(yy - 60) <= 3], 0)] > 0.2).any()
    assert a[tail & (xx > 100)].min() > 0.9 and tr.shadowed
