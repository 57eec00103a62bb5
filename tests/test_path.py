"""Paths: readers (JSON, SVG, inline) and their errors, vectorised geometry, the
eq. (1) replay, and ``vsprite path`` end to end on a hand-built project."""
from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import assert_clean_error, run_cli
from test_quality import toy_library

from videosprites import cli
from videosprites.errors import InputError, ParameterError
from videosprites.similarity.graph import TransitionGraph
from videosprites.motion.path import (NEUTRAL_ANGLE, heading_error, line_distance, make_path,
                                      polyline_distance, project_t, segment_angle, segment_distance)
from videosprites.motion.path_files import load_path, svg_path_points
from videosprites.video import iter_frames

CANVAS = (640, 480)


def write(tmp_path, name, text):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_inline_and_json(tmp_path):
    p = load_path("100,100 500,100 500,100 500,400", canvas=CANVAS)
    assert p.points.tolist() == [[100, 100], [500, 100], [500, 400]]  # zero-length segment dropped
    assert p.canvas == CANVAS and p.n_segments == 2 and p.length == 700
    f = write(tmp_path, "p.json", json.dumps({"canvas": [320, 240], "points": [[1, 2], [30, 2]]}))
    q = load_path(f, canvas=CANVAS)
    assert q.canvas == (320, 240) and q.points.tolist() == [[1, 2], [30, 2]]


def test_svg_shapes_and_relative_commands(tmp_path):
    assert svg_path_points("M10,10 L50,10 V40 h-20 z").tolist() == [
        [10, 10], [50, 10], [50, 40], [30, 40], [10, 10]]
    assert svg_path_points("m 5 5 10 0 0 10 l -5 0").tolist() == [[5, 5], [15, 5], [15, 15], [10, 15]]
    assert svg_path_points("M1e1,2.5H-3.5").tolist() == [[10, 2.5], [-3.5, 2.5]]
    ns = 'xmlns="http://www.w3.org/2000/svg"'
    f = write(tmp_path, "a.svg", f'<svg {ns} viewBox="10 20 300 200"><g><polyline points="10,20 '
              '110,20 110,120"/></g></svg>')
    p = load_path(f, canvas=CANVAS)
    assert p.canvas == (300, 200) and p.points.tolist() == [[0, 0], [100, 0], [100, 100]]
    g = write(tmp_path, "b.svg", f'<svg {ns} width="400px" height="300"><polygon points="0,0 50,0 '
              '50,50"/></svg>')
    q = load_path(g, canvas=CANVAS)
    assert q.canvas == (400, 300) and q.points.tolist()[-1] == [0, 0]  # polygon closed


@pytest.mark.parametrize("d, words", [
    ("M0,0 C10,10 20,20 30,30", ["'C'", "curve"]), ("M0,0 q1,1 2,2", ["'q'", "curve"]),
    ("M0,0 A5,5 0 0 1 10,10", ["'A'"]), ("M0,0 L10,0 M20,20 L30,30", ["subpath"]),
    ("M0,0 X5,5", ["'X'", "not known"]), ("M0,0 L10", ["malformed"]), ("M0,0 L1,1 #", ["unreadable"]),
])
def test_svg_path_errors(d, words):
    with pytest.raises(InputError) as err:
        svg_path_points(d)
    for w in words:
        assert w in str(err.value)


@pytest.mark.parametrize("spec, words", [
    ("100,100", ["two distinct"]), ("5,5 5,5", ["two distinct"]), ("nan,1 2,3", ["non-finite"]),
    ("0,0 5000,0", ["far outside"]), ("1,2,3 4,5", ["--path"]), ("hello", ["--path"]),
])
def test_bad_inline_paths(spec, words):
    with pytest.raises(ParameterError) as err:
        load_path(spec, canvas=CANVAS)
    for w in words:
        assert w in str(err.value)


def test_bad_files(tmp_path):
    cases = [("x.json", "{not json", "not a path JSON"), ("y.json", '{"points": [1, 2, 3]}', "points"),
             ("a.svg", "<svg", "not a readable SVG"),
             ("b.svg", "<svg><path d='M0,0 L5,5'/><path d='M0,0 L1,1'/></svg>", "exactly one"),
             ("c.svg", "<svg><g transform='scale(2)'><path d='M0,0 L5,5'/></g></svg>", "transform"),
             ("d.txt", "1,1 2,2", "must end in .json or .svg")]
    for name, text, words in cases:
        with pytest.raises(InputError, match=words):
            load_path(write(tmp_path, name, text), canvas=CANVAS)
    with pytest.raises(InputError, match="does not exist"):
        load_path(tmp_path / "missing.svg", canvas=CANVAS)


def test_geometry_vectorised_against_loops():
    rng = np.random.default_rng(2)
    p, a, b = rng.normal(0, 10, (3, 50, 2))
    t = project_t(p, a, b)
    seg, line = segment_distance(p, a, b), line_distance(p, a, b)
    for k in range(50):
        d = b[k] - a[k]
        tk = np.dot(p[k] - a[k], d) / np.dot(d, d)
        assert t[k] == pytest.approx(tk)
        near = a[k] + np.clip(tk, 0, 1) * d
        assert seg[k] == pytest.approx(np.linalg.norm(p[k] - near))
        assert line[k] == pytest.approx(np.linalg.norm(p[k] - (a[k] + tk * d)))
        assert seg[k] >= line[k] - 1e-9
    assert segment_angle(np.zeros(2), np.array([0.0, 1.0])) == pytest.approx(np.pi / 2)  # y down
    err = heading_error(np.array([[1.0, 0], [-1.0, 0], [0, 1.0], [0.0, 0.01]]), 0.0)
    np.testing.assert_allclose(err, [0, np.pi, np.pi / 2, NEUTRAL_ANGLE])
    path = make_path([[0, 0], [10, 0], [10, 10]], (64, 64))
    np.testing.assert_allclose(polyline_distance(np.array([[5.0, 3], [12, 5], [20, 0]]), path),
                               [3, 2, 10])


# ---------------------------------------------------------------- the command

def compass_project(folder):
    """Eight 4-frame runs, one per compass direction at 4 px/frame; any jump
    between runs costs 1, natural successors 0."""
    ang = np.repeat(np.arange(8) * np.pi / 4, 4)
    lib = toy_library(4 * np.stack([np.cos(ang), np.sin(ang)], 1), np.repeat(np.arange(8), 4))
    cost = np.ones((32, 32))
    np.fill_diagonal(cost, np.inf)
    nat = np.flatnonzero(lib.has_next())
    cost[nat, nat + 1] = 0.0
    folder.mkdir()
    lib.save(folder / "sprites.h5")
    TransitionGraph.from_dense(cost).save(folder / "transitions.h5")
    return lib


MAZE = "20,20 180,20 180,60 40,60 40,120 160,120 160,180"


def test_vsprite_path_and_render(tmp_path):
    compass_project(tmp_path / "p")
    out = tmp_path / "seq.json"
    assert cli.main(["path", str(tmp_path / "p"), "--path", MAZE, "-o", str(out), "--beam", "2000",
                     "-q"]) == 0
    doc = json.loads(out.read_text())
    assert doc["canvas"] == [200, 200] and doc["fps"] == 30.0
    assert doc["path"] == [[float(v) for v in xy.split(",")] for xy in MAZE.split()]
    f0 = doc["frames"][0]
    assert set(f0) == {"sample", "x", "y", "segment", "T", "angle", "distance", "cost"}
    assert (f0["x"], f0["y"]) == (20, 20)
    m = doc["measures"]
    assert doc["search"]["finished"] and m["max_deviation_bl"] <= 0.5
    assert m["repeated_share"] == 0 and m["back_step_share"] == 0 and m["progress"] == 1.0
    # runs of 4 frames cannot give runs of footage ≥ 8, and a few dozen samples
    # cannot fill this 880-px maze without replaying them within 5 s: the warnings say so
    assert len(doc["warnings"]) == 2 and "replays" in doc["warnings"][0] and "jumps every" in doc["warnings"][1]
    assert [f["segment"] for f in doc["frames"]][-1] == 5
    assert (tmp_path / "seq.png").stat().st_size > 10_000  # the figure is named after -o
    assert not (tmp_path / "p" / "out" / "path.png").exists()
    video = tmp_path / "path.mp4"
    proc = run_cli("render", tmp_path / "p", "--sequence", out, "-o", video, "--overlay", "-q")
    assert proc.returncode == 0, proc.stderr
    assert sum(1 for _ in iter_frames(video)) == len(doc["frames"])


def test_poorly_followed_path_warns(tmp_path, capsys):
    compass_project(tmp_path / "p")
    out = tmp_path / "seq.json"
    # w1 = 0, w2 = 0: nothing pulls the sprite towards the path; 40 steps cannot finish it
    assert cli.main(["path", str(tmp_path / "p"), "--path", MAZE, "-o", str(out), "--beam", "50",
                     "--w1", "0", "--w2", "0", "--max-steps", "40"]) == 0
    err = capsys.readouterr().err
    assert "warning: the path was not completed" in err
    assert not json.loads(out.read_text())["search"]["finished"]


@pytest.mark.parametrize("extra, words", [
    (["--beam", "0"], ["--beam", "1..1000000"]), (["--w1", "-1"], ["--w1", "[0,"]), (["--w2", "nan"], ["--w2"]),
    (["--max-steps", "0"], ["--max-steps"]), (["--path", "7,7"], ["two distinct"]),
    (["--path", "M0,0 C1,1 2,2 3,3.svg"], ["does not exist"]),
])
def test_bad_options_exit_2(tmp_path, capsys, extra, words):
    compass_project(tmp_path / "p")
    args = ["path", str(tmp_path / "p"), "--path", MAZE, "-o", str(tmp_path / "s.json"), *extra]
    try:
        rc = cli.main(args)
    except SystemExit as exc:  # option values are checked by argparse
        rc = exc.code
    assert rc == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and all(w in err[0] for w in words), err
    assert not (tmp_path / "s.json").exists()


def test_missing_project_clean_error(tmp_path):
    (tmp_path / "empty").mkdir()
    proc = run_cli("path", tmp_path / "empty", "--path", MAZE, "-o", tmp_path / "s.json")
    assert_clean_error(proc, "transitions.h5", "vsprite train")


# ---------------------------------------------------------------- real projects (slow)

def build_project(folder, video, *, truth=None):
    """sprites.h5 → features.h5 → labels.jsonl → transitions.h5 with the stages'
    defaults, as `vsprite make` does (rough-estimator labels unless ``truth``)."""
    from videosprites.extraction.extract import extract
    from videosprites.similarity.features import compute_features
    from videosprites.project.learn import label_folder
    from videosprites.project.learn import train

    if not (folder / "sprites.h5").exists():    # a copy of the shared synthetic fish has it
        extract(video, folder)
    compute_features(folder)
    label_folder(folder, truth=truth)
    train(folder)
    return folder


@pytest.fixture(scope="module")
def fish_project(tmp_path_factory, synthetic_fish):
    from conftest import project_copy

    folder = project_copy(synthetic_fish(600), tmp_path_factory.mktemp("fish") / "p")
    return build_project(folder, folder / "fish.mp4")


@pytest.fixture(scope="module")
def mouse_project(tmp_path_factory):
    from conftest import data_file

    return build_project(tmp_path_factory.mktemp("mouse"), data_file("mouse_openfield_dlc.mp4"))


def follow_maze(folder, maze, tmp_path, *, beam):
    from videosprites.project.script import script_path
    from videosprites.motion.quality import naturalness_line

    seq = tmp_path / "maze.json"
    doc = script_path(folder, maze, seq, beam=beam)
    m = doc["measures"]
    print(f"{folder.name}: max deviation {m['max_deviation_bl']:.3f} body lengths "
          f"(body {m['body_length_px']:.0f} px), mean {m['mean_deviation_bl']:.3f}, "
          f"{m['frames']} frames, {m['non_natural']} jumps, {100 * m['jump_visibility']:.0f} % visible, "
          f"progress {m['progress']:.2f}, finished {m['finished']}; {naturalness_line(m)}")
    segments = [f["segment"] for f in doc["frames"]]
    assert doc["search"]["finished"] and segments[-1] == 5 and np.all(np.diff(segments) >= 0)
    return doc, seq


@pytest.mark.slow
def test_synthetic_creature_follows_maze(fish_project, tmp_path):
    from videosprites.project.render import render_project

    # 6 segments, horizontal and vertical, on the 320×240 canvas (body ≈ 62 px)
    doc, seq = follow_maze(fish_project, "40,40 280,40 280,200 60,200 60,100 220,100 220,170",
                           tmp_path, beam=5000)
    m = doc["measures"]
    assert m["max_deviation_bl"] <= 0.5  # measured 0.06 (beam 5000)
    # the motion looks alive (issue 11): nothing frozen, no loops or back-steps, and the
    # ground truth beside the clip says few jumps join poses that do not follow
    print({k: m.get(k) for k in ("mean_natural_run", "loop_frame_share", "pose_jump_share")})
    assert m["repeated_share"] == 0 and m["back_step_share"] == 0 and m["loop_frame_share"] <= 0.02
    assert m["mean_natural_run"] >= 4 and m["pose_jump_share"] <= 0.1
    video = render_project(fish_project, tmp_path / "maze.mp4", sequence=seq, overlay=True)
    assert sum(1 for _ in iter_frames(video)) == len(doc["frames"])


@pytest.mark.slow
def test_mouse_follows_maze(mouse_project, tmp_path):
    # 6 segments, horizontal and vertical, on the 640×480 canvas (body ≈ 186 px with the tail)
    doc, _ = follow_maze(mouse_project, "120,120 520,120 520,220 120,220 120,330 520,330 520,420",
                         tmp_path, beam=20_000)
    assert doc["measures"]["max_deviation_bl"] <= 0.5  # measured 0.23 (beam 20,000)
