"""The legged synthetic creature: walks in all directions, stops, turns on the
spot, stays inside the frame, and its ground truth (pose CSV, true alpha) agrees
with the pixels written."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_clean_error

from videosprites import synth
from videosprites.synth import body
from videosprites.synth import legged as synth_legged
from videosprites.video import read_video_rgba

SIZE = (160, 120)


@pytest.mark.parametrize("seed", range(4))
def test_walk_covers_headings_with_stops_and_turns_on_the_spot(seed):
    pose, length = synth_legged.pose(600, (320, 240), seed)
    assert np.bincount(body.sector(pose["heading"]), minlength=8).min() >= 5
    still = pose["speed"] == 0
    assert 0.1 < still.mean() < 0.5
    turn = body.wrap(np.diff(pose["heading"]))
    assert np.abs(turn[still[:-1]]).max() > 0.05  # turns while standing
    dphi = np.mod(np.diff(pose["phase"]), 2 * np.pi)  # legs step with distance walked and turned
    expect = synth_legged.PHASE_PER_PX * pose["speed"] + synth_legged.PHASE_PER_RAD * np.abs(pose["bend"] * length / 2)
    np.testing.assert_allclose(dphi, np.mod(expect[:-1], 2 * np.pi), atol=1e-9)
    assert (turn > 0.03).sum() > 5 and (turn < -0.03).sum() > 5
    assert pose["speed"].max() <= 0.05 * length + 1e-9


@pytest.mark.parametrize("size, seed", [((320, 240), s) for s in range(4)] + [((96, 80), 0), ((400, 100), 1)])
def test_creature_never_touches_the_frame_border(size, seed):
    pose, length = synth_legged.pose(600, size, seed)
    r = 0.62 * length
    assert (pose["x"] - r).min() > 0 and (pose["x"] + r).max() < size[0]
    assert (pose["y"] - r).min() > 0 and (pose["y"] + r).max() < size[1]


def test_pose_follows_its_own_kinematics():
    pose, _ = synth_legged.pose(300, (320, 240), 1)
    step = np.stack([np.diff(pose["x"]), np.diff(pose["y"])], 1)
    h = pose["heading"][1:]
    np.testing.assert_allclose(step, pose["speed"][:-1, None] * np.stack([np.cos(h), np.sin(h)], 1), atol=1e-9)
    assert np.abs(body.wrap(np.diff(pose["heading"]))).max() <= synth_legged.SPOT_TURN + 1e-12


def test_legs_move_with_the_gait_phase():
    """Half a gait cycle apart the legs are elsewhere; the body (mask without legs) is not."""
    p = dict(x=60.0, y=60.0, heading=0.3, phase=np.pi / 2, amplitude=0.3, bend=0.0)
    _, _, a = synth_legged.render_legged(p, 48.0, (120, 120))
    _, _, b = synth_legged.render_legged(dict(p, phase=1.5 * np.pi), 48.0, (120, 120))
    changed = np.abs(a - b) > 0.5
    assert changed.sum() > 40
    assert a.sum() == pytest.approx(b.sum(), rel=0.15)


def test_true_alpha_matches_the_written_pixels(tmp_path):
    out = tmp_path / "bug"
    csv = synth.synthesize(out, frames=30, size=SIZE, seed=2, creature="legged")
    plate = synth.background(SIZE, 2)
    pose = synth.load_pose(csv)
    for k, frame in enumerate(read_video_rgba(out)):
        if k % 7:
            continue
        alpha = synth.true_alpha(csv, k)
        np.testing.assert_array_equal(frame[alpha == 0][:, :3], plate[alpha == 0])
        assert np.abs(frame[alpha == 1][:, :3].astype(int) - plate[alpha == 1]).sum(1).mean() > 60
        ys, xs = np.indices(alpha.shape)
        assert (xs * alpha).sum() / alpha.sum() == pytest.approx(pose["cx"][k], abs=1e-6)


def test_cli_creature_option(tmp_path, cli):
    proc = cli("synth", "-o", tmp_path / "b.gif", "--frames", "4", "--size", "96x80", "--creature", "legged", "-q")
    assert proc.returncode == 0, proc.stderr
    assert '"creature": "legged"' in (tmp_path / "b.pose.csv").read_text().splitlines()[0]
    assert_clean_error(cli("synth", "-o", tmp_path / "c.gif", "--creature", "snake"), "creature")
    assert not list(tmp_path.glob("c*"))
