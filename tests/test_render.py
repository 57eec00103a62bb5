"""Rendering: premultiplied "over" against a float64 full-frame reference, sub-pixel
placement of the centroid, overlays, every output format read back, and the
error cases of ``vsprite render``."""
from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import assert_clean_error, run_cli

from videosprites.render import compose as render
from videosprites.library import SpriteLibrary
from videosprites.video import read_video_rgba

W, H = 48, 40


def reference_over(background: np.ndarray, crop: np.ndarray, x: float, y: float) -> np.ndarray:
    """float64 full-frame oracle: every canvas pixel samples the premultiplied
    crop bilinearly at (X − x, Y − y) (zero outside), then src over dst."""
    p = crop.astype(np.float64) / 255
    p[..., :3] *= p[..., 3:]
    p = np.pad(p, ((1, 1), (1, 1), (0, 0)))
    ys, xs = np.mgrid[0:background.shape[0], 0:background.shape[1]].astype(np.float64)
    u, v = xs - x + 1, ys - y + 1
    u0, v0 = np.floor(u), np.floor(v)
    fu, fv = (u - u0)[..., None], (v - v0)[..., None]

    def at(yy, xx):
        ok = (yy >= 0) & (yy < p.shape[0]) & (xx >= 0) & (xx < p.shape[1])
        out = np.zeros((*yy.shape, 4))
        out[ok] = p[yy[ok].astype(int), xx[ok].astype(int)]
        return out

    src = ((1 - fu) * (1 - fv) * at(v0, u0) + fu * (1 - fv) * at(v0, u0 + 1)
           + (1 - fu) * fv * at(v0 + 1, u0) + fu * fv * at(v0 + 1, u0 + 1))
    return src + background * (1 - src[..., 3:])


def toy_library(n: int = 6, seed: int = 0) -> SpriteLibrary:
    """Random soft blobs with random colours at random places on a random plate."""
    rng = np.random.default_rng(seed)
    crops, shapes, origin, position = [], [], [], []
    for _ in range(n):
        h, w = rng.integers(5, 12, size=2)
        yy, xx = np.mgrid[0:h, 0:w]
        r = np.hypot((yy - (h - 1) / 2) / (h / 2), (xx - (w - 1) / 2) / (w / 2))
        alpha = np.clip((1.0 - r) * 3, 0, 1)
        rgba = np.concatenate([rng.integers(0, 256, (h, w, 3)), np.rint(alpha * 255)[..., None]], -1)
        rgba = rgba.astype(np.uint8)
        o = rng.integers(0, [W - w, H - h])
        a = rgba[..., 3].astype(np.float64)
        c = np.array([(xx * a).sum(), (yy * a).sum()]) / a.sum()
        crops.append(rgba.ravel()); shapes.append((h, w)); origin.append(o); position.append(o + c)
    offsets = np.concatenate([[0], np.cumsum([c.size for c in crops])])
    return SpriteLibrary(
        crops=np.concatenate(crops), crop_offsets=offsets.astype(np.int64),
        crop_shapes=np.array(shapes, np.int32), crop_origin=np.array(origin, np.int32),
        frame=np.arange(n, dtype=np.int32), position=np.array(position, np.float64),
        velocity=np.zeros((n, 2)), area=np.ones(n), run=np.zeros(n, np.int32),
        background=rng.integers(0, 256, (H, W, 3)).astype(np.uint8),
        stack=np.zeros((n, 8, 8, 4), np.uint8), stack_scale=1.0, fps=25.0,
        source={"width": W, "height": H})


@pytest.fixture
def project(tmp_path):
    lib = toy_library()
    lib.save(tmp_path / "sprites.h5")
    return tmp_path, lib


# ---------------------------------------------------------------- compositing

def test_over_known_answers():
    canvas = np.zeros((2, 3, 4), np.float32)
    canvas[..., 2:] = 1.0  # opaque blue
    half_red = np.array([[[255, 0, 0, 128]]], np.uint8)
    assert render.composite(canvas, half_red, 1, 0) == (1, 0, 2, 1)
    np.testing.assert_allclose(canvas[0, 1], [128 / 255, 0, 1 - 128 / 255, 1], atol=1e-6)
    np.testing.assert_array_equal(canvas[1, 1], [0, 0, 1, 1])
    # a half-pixel shift splits the sprite evenly over two pixels
    empty = np.zeros((1, 3, 4), np.float32)
    render.composite(empty, np.array([[[255, 255, 255, 255]]], np.uint8), 0.5, 0)
    np.testing.assert_allclose(empty[0, :, 3], [0.5, 0.5, 0], atol=1e-6)
    assert render.composite(empty, half_red, 5, 0) is None  # off canvas


@pytest.mark.parametrize("seed", range(25))
def test_composite_matches_float64_reference(seed):
    rng = np.random.default_rng(seed)
    bg = rng.random((9, 11, 4))
    bg[..., :3] *= bg[..., 3:]  # premultiplied, partly transparent
    crop = rng.integers(0, 256, (int(rng.integers(1, 6)), int(rng.integers(1, 6)), 4)).astype(np.uint8)
    x, y = rng.uniform(-4, 12), rng.uniform(-4, 10)
    if seed % 3 == 0:
        x, y = round(x), round(y)
    canvas = bg.astype(np.float32)
    render.composite(canvas, crop, x, y)
    np.testing.assert_allclose(canvas, reference_over(bg, crop, x, y), atol=2e-6)


def test_paste_box_is_what_composite_touches():
    rng = np.random.default_rng(1)
    for _ in range(50):
        crop = rng.integers(1, 256, (4, 3, 4)).astype(np.uint8)
        x, y = rng.uniform(-5, 12, size=2)
        canvas = np.zeros((8, 9, 4), np.float32)
        assert render.composite(canvas, crop, x, y) == render.paste_box((4, 3), x, y, (9, 8))


def test_to_rgba8_round_trips_straight_colour():
    rgba = np.random.default_rng(2).integers(0, 256, (50, 4)).astype(np.uint8)
    rgba[rgba[:, 3] == 0, :3] = 0
    back = render.to_rgba8(render.premultiply(rgba[None])[0])
    assert np.abs(back.astype(int) - rgba)[rgba[:, 3] > 40].max() <= 1
    np.testing.assert_array_equal(back[:, 3], rgba[:, 3])


def test_lines_are_antialiased_known_answer():
    cov = np.zeros((11, 16), np.float32)
    assert render.draw_lines(cov, np.array([[2.0, 5.0], [12.0, 5.0]]), width=1.5) is not None
    np.testing.assert_allclose(cov[5, 2:13], 1.0)
    np.testing.assert_allclose(cov[4, 2:13], 0.25)
    np.testing.assert_allclose(cov[6, 2:13], 0.25)
    assert cov[3].max() == 0 and cov[:, 15].max() == 0
    assert 0 < cov[5, 1] < 1  # rounded cap
    assert render.draw_lines(cov, np.array([[100.0, 100.0], [120.0, 100.0]])) is None


# ---------------------------------------------------------------- rendering

def alpha_centroid(frame: np.ndarray) -> np.ndarray:
    a = frame[..., 3].astype(np.float64)
    ys, xs = np.indices(a.shape)
    return np.array([(xs * a).sum(), (ys * a).sum()]) / a.sum()


def test_centroid_lands_on_the_position_with_subpixel_accuracy(tmp_path):
    lib = toy_library()
    rng = np.random.default_rng(3)
    samples = rng.integers(0, lib.n, 12)
    positions = rng.uniform([12, 12], [W - 12, H - 12], size=(12, 2))
    out = render.render_sequence(lib, samples, positions, tmp_path / "frames", background="none")
    frames = list(read_video_rgba(out))
    assert len(frames) == 12
    for frame, p in zip(frames, positions):
        np.testing.assert_allclose(alpha_centroid(frame), p, atol=0.03)


def test_original_places_crops_exactly_at_their_origin(tmp_path):
    lib = toy_library()
    out = render.render_sequence(lib, np.arange(lib.n), lib.position, tmp_path / "orig")
    for i, frame in enumerate(read_video_rgba(out)):
        crop = lib.crop(i)
        (x, y), (h, w) = lib.crop_origin[i], crop.shape[:2]
        expect = np.zeros((H, W, 4), np.float64)
        expect[..., :3], expect[..., 3] = lib.background / 255, 1
        expect = reference_over(expect, crop, x, y)
        np.testing.assert_allclose(frame / 255, expect, atol=0.6 / 255)
        assert (frame[..., 3] == 255).all()


@pytest.mark.parametrize("name", ["v.mp4", "v.webm", "v.gif", "v.mkv", "pngs"])
def test_every_format_has_the_expected_frame_count(tmp_path, name):
    lib = toy_library()
    samples = np.arange(7) % lib.n
    positions = np.column_stack([np.linspace(10, 38, 7), np.full(7, 20.0)])
    out = render.render_sequence(lib, samples, positions, tmp_path / name, background="#204060")
    frames = list(read_video_rgba(out))
    assert len(frames) == 7 and frames[0].shape == (H, W, 4)
    corner = frames[0][0, 0, :3].astype(int)
    assert np.abs(corner - [0x20, 0x40, 0x60]).max() <= (40 if name.endswith("gif") else 6)


def test_webm_alpha_is_the_sprites_on_no_background(tmp_path):
    lib = toy_library()
    positions = np.tile([[24.0, 20.0]], (4, 1))
    opaque = list(read_video_rgba(render.render_sequence(lib, [0, 1, 2, 3], positions, tmp_path / "a.webm")))
    clear = list(read_video_rgba(render.render_sequence(lib, [0, 1, 2, 3], positions, tmp_path / "b.webm",
                                                        background="none")))
    assert min(f[..., 3].min() for f in opaque) >= 250  # VP9 alpha is lossy
    f = clear[0]
    assert f[0, 0, 3] == 0 and f[20, 24, 3] > 200


def test_overlay_draws_path_and_trajectory(tmp_path, project):
    folder, lib = project
    seq = {"canvas": [W, H], "fps": 10.0, "path": [[2, 35], [45, 35]],
           "frames": [{"sample": i % lib.n, "x": 8.0 + 4 * i, "y": 12.0} for i in range(8)]}
    (folder / "seq.json").write_text(json.dumps(seq))
    from videosprites.project.render import render_project

    out = render_project(folder, folder / "ov", sequence=folder / "seq.json",
                                background="#000000", overlay=True)
    last = list(read_video_rgba(out))[-1]
    np.testing.assert_allclose(last[35, 5:40, :3] / 255, np.tile(render.PATH_COLOUR, (35, 1)), atol=0.01)
    assert (last[12, 9:30, 0] > 200).mean() > 0.3  # red trajectory, partly under the sprites
    assert last[25, 20, :3].max() == 0


def test_background_image_is_cropped_or_padded_not_scaled(tmp_path):
    from videosprites.video import VideoWriter

    lib = toy_library()
    bg = render.make_background("plate", lib, (W + 5, H - 3))
    assert bg.shape == (H - 3, W + 5, 4)
    np.testing.assert_allclose(bg[:, :W, :3] * 255, lib.background[:H - 3], atol=1e-3)
    np.testing.assert_allclose(bg[:, W:, :3], bg[:, W - 1:W - 6:-1, :3])
    image = np.random.default_rng(4).integers(0, 256, (30, 20, 3)).astype(np.uint8)
    with VideoWriter(tmp_path / "img", fps=1, width=20, height=30) as out:
        out.write(image)
    bg = render.make_background(str(tmp_path / "img" / "frame_00000.png"), lib, (16, 34))
    np.testing.assert_allclose(bg[:30, :, :3] * 255, image[:, :16], atol=1e-3)
    np.testing.assert_array_equal(bg[..., 3], 1)
    with pytest.raises(render.ParameterError, match="#rrggbb"):
        render.make_background(str(tmp_path / "no.png"), lib, (16, 34))


# ---------------------------------------------------------------- CLI and errors

def test_cli_render_original_and_sequence(project):
    folder, lib = project
    proc = run_cli("render", folder, "--original", "-o", folder / "out" / "o.mp4", "-q")
    assert proc.returncode == 0, proc.stderr
    assert len(list(read_video_rgba(folder / "out" / "o.mp4"))) == lib.n


@pytest.mark.parametrize("case", ["bad_json", "no_frames", "out_of_range", "extension", "no_library",
                                  "missing_sequence", "bad_colour", "bad_size"])
def test_cli_render_errors(project, cli, case):
    folder, lib = project
    seq = folder / "seq.json"
    good = {"canvas": [W, H], "fps": 10, "frames": [{"sample": 0, "x": 10, "y": 10}]}
    seq.write_text({"bad_json": "{oops", "no_frames": json.dumps({**good, "frames": []}),
                    "out_of_range": json.dumps({**good, "frames": [{"sample": lib.n, "x": 1, "y": 2}]}),
                    }.get(case, json.dumps(good)))
    out = folder / ("v.avi" if case == "extension" else "v.mp4")
    args = {"no_library": [folder / "nothing", "--sequence", seq],
            "missing_sequence": [folder, "--sequence", folder / "absent.json"],
            "bad_colour": [folder, "--sequence", seq, "--background", "#12"],
            "bad_size": [folder, "--sequence", seq, "--size", "big"]}.get(case, [folder, "--sequence", seq])
    proc = cli("render", *args, "-o", out)
    words = {"no_library": ["vsprite extract"], "out_of_range": ["out of range"],
             "extension": [".avi"], "bad_json": ["vsprite path"]}.get(case, [])
    assert_clean_error(proc, *words)
    assert not out.exists() and not list(folder.glob(".v.*"))


# ---------------------------------------------------------------- on the synthetic fish

@pytest.fixture(scope="module")
def fish(tmp_path_factory):
    """A 90-frame synthetic clip, its extracted library and the pose CSV."""
    from videosprites.extraction.extract import extract
    from videosprites.synth import synthesize

    folder = tmp_path_factory.mktemp("fish")
    csv = synthesize(folder / "fish.mp4", frames=90, seed=2)
    return folder, extract(folder / "fish.mp4", folder), csv


def object_psnr(out, lib, video, csv) -> tuple[float, float]:
    """Pooled and 10th-percentile per-frame PSNR (dB) of rendered frames against
    the source frames they replay, over the true object region (alpha > 0)."""
    from videosprites.synth import true_alpha
    from videosprites.video import iter_frames

    source = dict(iter_frames(video))
    errors, per_frame = [], []
    for k, frame in enumerate(read_video_rgba(out)):
        mask = true_alpha(csv, int(lib.frame[k])) > 0
        err = (frame[..., :3][mask].astype(np.float64) - source[int(lib.frame[k])][mask]) ** 2
        errors.append(err)
        per_frame.append(10 * np.log10(255**2 / err.mean()))
    assert len(per_frame) == lib.n
    return 10 * np.log10(255**2 / np.concatenate(errors).mean()), float(np.percentile(per_frame, 10))


@pytest.mark.parametrize("name, pooled, low", [("original.mp4", 30, 28), ("original", 36, 33)])
def test_original_replay_matches_the_source_in_the_object_region(fish, cli, name, pooled, low):
    folder, lib, csv = fish
    proc = cli("render", folder, "--original", "-o", folder / "out" / name, "-q")
    assert proc.returncode == 0, proc.stderr
    got = object_psnr(folder / "out" / name, lib, folder / "fish.mp4", csv)
    assert got[0] >= pooled and got[1] >= low, got


def test_demo_makes_every_output(tmp_path, monkeypatch):
    from videosprites.project import pipeline

    # A short clip whose transition graph keeps a cycle without self-transitions or
    # back-steps (graph.synthesis_graph); at 120 frames only one sample and its i→i were left.
    monkeypatch.setattr(pipeline, "DEMO_FRAMES", 240)
    # The demo's 20,000 beams are three quarters of this test's time; what the beam
    # width buys is measured in test_beam and bench_beam, here every output must exist.
    monkeypatch.setattr(pipeline, "DEMO_BEAM", 2000)
    outputs = pipeline.demo(tmp_path / "demo")
    assert {"video", "pose", "sprites", "extract figure", "replay", "features", "labels", "metric",
            "transitions", "ROC figure", "path sequence", "path figure", "path video",
            "control tables"} <= set(outputs), sorted(outputs)
    assert any(k.startswith("web player") for k in outputs)
    assert all(p.exists() for p in outputs.values())
    assert len(list(read_video_rgba(outputs["replay"]))) == SpriteLibrary.load(outputs["sprites"]).n
