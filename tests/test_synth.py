"""The synthetic fish: seeded, smooth, all directions, inside the frame, and its
ground truth (pose CSV, true alpha, centroid) agrees with the pixels written."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_clean_error, run_cli

from videosprites import synth
from videosprites.synth import body, fish
from videosprites.errors import InputError
from videosprites.video import iter_frames, read_video_rgba

SIZE = (160, 120)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 40-frame lossless (PNG folder) clip and its pose CSV."""
    out = tmp_path_factory.mktemp("synth") / "fish"
    return out, synth.synthesize(out, frames=40, size=SIZE, seed=3)


@pytest.mark.parametrize("seed", range(4))
def test_motion_covers_all_headings_turns_and_speeds(seed):
    pose, length = fish.pose(600, (320, 240), seed)
    sectors = np.bincount(body.sector(pose["heading"]), minlength=8)
    assert sectors.min() >= 10, sectors
    turn = body.wrap(np.diff(pose["heading"]))
    assert (turn > 0.03).sum() > 30 and (turn < -0.03).sum() > 30
    assert pose["speed"].min() == pytest.approx(0.3) and pose["speed"].max() == pytest.approx(0.06 * length)


@pytest.mark.parametrize("size, seed", [((320, 240), s) for s in range(6)]
                         + [(size, s) for size in ((640, 480), (96, 80), (400, 100), (100, 400)) for s in (0, 1)])
def test_fish_never_touches_the_frame_border(size, seed):
    pose, length = fish.pose(600, size, seed)
    for k in range(0, 600, 3):
        x0, y0, x1, y1 = fish._box(body.frame_pose(pose, k), length, (10**6, 10**6))
        assert x0 > 0 and y0 > 0 and x1 < size[0] and y1 < size[1], (k, x0, y0, x1, y1)


def test_pose_is_smooth_and_follows_its_own_kinematics():
    pose, _ = fish.pose(300, (320, 240), 1)
    step = np.stack([np.diff(pose["x"]), np.diff(pose["y"])], 1)
    heading_next = pose["heading"][1:]
    expect = pose["speed"][:-1, None] * np.stack([np.cos(heading_next), np.sin(heading_next)], 1)
    np.testing.assert_allclose(step, expect, atol=1e-9)
    assert np.abs(body.wrap(np.diff(pose["heading"]))).max() <= 0.14 + 1e-12
    assert np.abs(np.diff(pose["speed"])).max() < 0.2


def test_same_seed_same_ground_truth(tmp_path):
    a = synth.synthesize(tmp_path / "a.gif", frames=12, size=SIZE, seed=5)
    b = synth.synthesize(tmp_path / "b.gif", frames=12, size=SIZE, seed=5)
    c = synth.synthesize(tmp_path / "c.gif", frames=12, size=SIZE, seed=6)
    body = lambda p: p.read_text().splitlines()[1:]  # noqa: E731 - first line names the video
    assert body(a) == body(b) and body(a) != body(c)


def test_csv_columns_and_central_difference_velocity(clip):
    _, csv = clip
    pose = synth.load_pose(csv)
    assert list(pose) == list(synth.COLUMNS)
    np.testing.assert_array_equal(pose["frame"], np.arange(40))
    np.testing.assert_allclose(pose["vx"][1:-1], (pose["cx"][2:] - pose["cx"][:-2]) / 2)
    np.testing.assert_allclose(pose["vy"][1:-1], (pose["cy"][2:] - pose["cy"][:-2]) / 2)
    assert np.all((pose["phase"] >= 0) & (pose["phase"] < 2 * np.pi))
    assert np.all(np.abs(pose["heading"]) <= np.pi)


def test_true_alpha_matches_the_written_pixels(clip):
    """Lossless output: outside the alpha the frame is the plate exactly; where
    alpha is 1 it is the fish; the CSV centroid is the true alpha's centroid."""
    out, csv = clip
    plate = synth.background(SIZE, 3)
    pose = synth.load_pose(csv)
    for k, frame in enumerate(read_video_rgba(out)):
        if k % 13:
            continue
        alpha = synth.true_alpha(csv, k)
        assert alpha.shape == SIZE[::-1] and alpha.dtype == np.float32
        soft = (alpha > 0) & (alpha < 1)
        assert soft.sum() > 20  # anti-aliased edge
        np.testing.assert_array_equal(frame[alpha == 0][:, :3], plate[alpha == 0])
        assert np.abs(frame[alpha == 1][:, :3].astype(int) - plate[alpha == 1]).sum(1).mean() > 60
        ys, xs = np.indices(alpha.shape)
        assert (xs * alpha).sum() / alpha.sum() == pytest.approx(pose["cx"][k], abs=1e-6)
        assert (ys * alpha).sum() / alpha.sum() == pytest.approx(pose["cy"][k], abs=1e-6)


def test_mkv_is_lossless_and_mp4_close(tmp_path, clip):
    out, _ = clip
    synth.synthesize(tmp_path / "fish.mp4", frames=40, size=SIZE, seed=3)
    synth.synthesize(tmp_path / "fish.mkv", frames=40, size=SIZE, seed=3)
    png = [f[..., :3] for f in read_video_rgba(out)]
    mkv = [f for _, f in iter_frames(tmp_path / "fish.mkv")]
    assert len(mkv) == 40 and all((a == b).all() for a, b in zip(png, mkv))
    mp4 = [f for _, f in iter_frames(tmp_path / "fish.mp4")]
    assert len(mp4) == 40
    err = np.mean([(a.astype(float) - b) ** 2 for a, b in zip(png, mp4)])
    assert 10 * np.log10(255**2 / err) > 38


def test_cli_synth(tmp_path):
    proc = run_cli("synth", "-o", tmp_path / "f.mp4", "--frames", "8", "--size", "96x80", "-q")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "f.mp4").is_file() and (tmp_path / "f.pose.csv").is_file()


def test_cli_synth_bad_options(tmp_path, cli):
    for bad in (["--size", "96"], ["--size", "30x30"], ["--frames", "1"], ["--fps", "0"], ["--seed", "x"]):
        proc = cli("synth", "-o", tmp_path / "bad.mp4", *bad)
        assert_clean_error(proc)
        assert not list(tmp_path.glob("bad*"))


def test_missing_or_foreign_pose_csv(tmp_path):
    with pytest.raises(InputError, match="vsprite synth"):
        synth.load_pose(tmp_path / "none.pose.csv")
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="vsprite synth"):
        synth.load_pose(tmp_path / "x.csv")
