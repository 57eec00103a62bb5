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
    touching = f[(lib.flags & (FLAG_MERGED | FLAG_PARTIAL)) != 0]
    assert len(touching) and np.median(d12[touching]) < 25  # flags only where they touch
    assert any(e == "merge" for _, e in lib.events)
    assert len(np.unique(lib.run)) > 4  # each merge ends the run
    assert not (lib.has_next() & ~good).any()  # flagged samples are out of the graph


@pytest.mark.slow
def test_tail_and_drift_in_the_alpha_and_light(crossing):
    lib, csv, _ = crossing
    ious = _iou(lib, csv)
    assert np.median(ious) >= 0.9 and np.percentile(ious, 10) >= 0.8
    from videosprites.synth.scene import light

    truth = np.array([light(0.3, 300, int(k))[0] for k in lib.frame])
    # the gain is against the median plate (itself lit at the median gain), so it
    # follows the truth up to one factor; the truth's ±6-level offset flicker on a
    # ~150-level floor is ±4 % of a gain
    ratio = lib.light / truth
    assert np.std(ratio) / np.mean(ratio) < 0.04 and np.ptp(truth) > 0.25
    tail_px = []  # the thin tail's true pixels are kept
    for i in np.flatnonzero(lib.flags == 0)[::10]:
        from videosprites.synth.scene import tail as tail_layer

        pose = {k: float(v[int(lib.frame[i])]) for k, v in synth.load_pose(csv).items()}
        layer = tail_layer(pose, 0.2 * 180, (240, 180), synth.SUPERSAMPLE)
        (x0, y0), _, a = layer
        ours = _ours(lib, i, (180, 240))[y0:y0 + a.shape[0], x0:x0 + a.shape[1]]
        tail_px.append((ours[a > 0.5] > 0.25).mean())
    assert np.median(tail_px) >= 0.7


@pytest.mark.slow
def test_holes_between_legs_stay_transparent(tmp_path):
    csv = synth.synthesize(tmp_path / "b.mp4", frames=200, size=(240, 180), seed=1, creature="legged")
    lib = extract(tmp_path / "b.mp4", tmp_path / "p")
    false_fg = []
    for i in range(0, lib.n, 4):
        true = synth.true_alpha(csv, int(lib.frame[i]))
        hole = ndimage.binary_fill_holes(true > 0.02) & (true < 0.02)  # floor enclosed by legs
        false_fg.append(int((hole & (_ours(lib, i, true.shape) > 0.5)).sum()))
    assert np.percentile(false_fg, 95) <= 5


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
