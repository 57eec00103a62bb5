"""The bad-input corpus (issue 10): every case must end in exit code 2 with one
line on stderr, no traceback, within a few seconds, and change nothing: not the
project it reads, not the folder it was pointed at (no temp file left either).

Cases run in-process through ``cli.main`` (the exit code and stderr of the
real command); :func:`test_damaged_files_in_a_real_process` repeats a sample
in a subprocess, where a segfault would show as a negative exit code.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import h5py
import numpy as np
import pytest

import hostile
from conftest import assert_clean_error, run_cli
from waits import wait_until
from videosprites import _store
from videosprites.cli import build_parser

#: Seconds a refused case may take (the issue asks < 2 s on an idle machine;
#: this one is shared, so the test allows slack and the docs report medians).
LIMIT_S = 10.0


@dataclass
class Case:
    """One hostile command line. ``argv`` may name {P} (the shared project, read
    only), {D} (a damaged copy made by ``setup``), {T} (the case's own folder)
    and {V} (the project's video)."""

    id: str
    argv: tuple[str, ...]
    setup: Callable[[Path], None] | None = None

    def __str__(self) -> str:
        return self.id


BASE = {"synth": ("-o", "{T}/x.mp4"), "extract": ("{V}", "-o", "{T}/E"), "features": ("{P}",),
        "label": ("{P}", "--estimate"), "train": ("{P}",), "render": ("{P}", "--original", "-o", "{T}/r.mp4"),
        "path": ("{P}", "--path", "10,10 100,10", "-o", "{T}/s.json"), "control": ("{P}",),
        "steer": ("{P}", "--commands", "E:5", "-o", "{T}/s.mp4"), "export": ("{P}", "-o", "{T}/b"),
        "play": ("{P}", "--no-browser"), "make": ("{V}", "-o", "{T}/M"), "demo": ("-o", "{T}/demo"),
        "animate": ("{P}", "--script", "{T}/script.json", "-o", "{T}/a.json")}


# ---------------------------------------------------------------- 1. option values

def bad_values(bounds: tuple) -> list[str]:
    """Values outside an option's range (from ``cli.whole``/``cli.real``), and garbage."""
    kind, lo, hi, low_open, high_open = bounds
    junk = ["abc", "", "nan", "inf", "-inf", "1e400", "9" * 30]
    if kind == "whole":
        return [str(lo - 1), str(hi + 1), "1.5", "0x10", *junk]
    below = f"{lo:g}" if low_open else f"{lo - 1:g}"
    above = f"{hi:g}" if high_open else f"{hi * 10 + 1:g}"
    return [below, above, "1,5", *junk]


def _option_cases() -> list[Case]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    cases = []
    for name, parser in sub.choices.items():
        for action in parser._actions:
            bounds = getattr(action.type, "bounds", None)
            if bounds is None:
                continue
            opt = action.option_strings[-1]
            cases += [Case(f"{name} {opt} {bad!r}", (name, *BASE[name], opt, bad)) for bad in bad_values(bounds)]
    return cases


STRING_OPTIONS = [
    *[(cmd, "--size", v) for cmd in ("synth", "render")
      for v in ("0x0", "100000x100", "axb", "-5x5", "1x1", "10", "1e9x2", "nanxnan")],
    *[(cmd, opt, v) for cmd in ("extract", "make") for opt, vals in
      (("--pick", ("nan,1", "1", "a,b", "1e400,1", "1e9,1e9,1")), ("--ignore", ("inf,inf,1,1", "1,2,3", "x")),
       ("--key", ("purple", "#12", "#gggggg")), ("--background", ("{T}/missing.png",)),
       ("--symmetry", ("rotate", "", "TOPDOWN"))) for v in vals],
    *[("steer", "--commands", v) for v in ("E:99999999999999999999", "E:0", "E:100001", "Q:5", "", " ",
                                          "E:5;N:3", "E:50000,N:50001", "E", ":5", "E:-5", "E:5,,N:2")],
    *[("render", "--background", v) for v in ("#zzzzzz", "{T}/missing.png", "#12345")],
    ("control", "--directions", "6"), ("steer", "--sampling", "best"), ("train", "--k-best", "x"),
]


def _string_cases() -> list[Case]:
    return [Case(f"{cmd} {opt} {v!r}", (cmd, *BASE[cmd], opt, v)) for cmd, opt, v in STRING_OPTIONS]


# ---------------------------------------------------------------- 2. output paths

def _notes(folder: str):
    def make(t: Path) -> None:
        (t / folder).mkdir()
        (t / folder / "notes.txt").write_text("keep me")
    return make


def _file(name: str, text: str = "x"):
    return lambda t: (t / name).write_text(text)


def _bundle_plus_notes(t: Path) -> None:
    (t / "b").mkdir()
    (t / "b" / "vsprite-data.js").write_text("window.VSPRITE_DATA = {};")
    (t / "b" / "notes.txt").write_text("mine")


def _frames_without_marker(t: Path) -> None:
    (t / "f").mkdir()
    (t / "f" / "frame_00000.png").write_bytes(b"not a vsprite frame")


def _player_nested(t: Path) -> None:
    (t / "b" / "sub").mkdir(parents=True)
    (t / "b" / "vsprite-data.js").write_text("x")


OUTPUT_TARGETS = {  # name → (-o value, setup)
    "folder with a file": ("{T}/v", _notes("v")), "file without extension": ("{T}/v", _file("v")),
    "the project": ("{P}", None), "current folder": (".", _file("mine.txt")),
    "bundle plus a file": ("{T}/b", _bundle_plus_notes), "frames without marker": ("{T}/f", _frames_without_marker),
    "folder holding a folder": ("{T}/b", _player_nested), "device": ("/dev/null", None),
    "a folder named like a video": ("{T}/v.mp4", _notes("v.mp4")),
}
OUTPUT_COMMANDS = {
    "render": ("render", "{P}", "--original", "-q", "-o"), "synth": ("synth", "--frames", "5", "-q", "-o"),
    "steer": ("steer", "{P}", "--commands", "E:5", "-q", "-o"), "export": ("export", "{P}", "-o"),
}
FILE_TARGETS = {  # for the commands whose output is a JSON file
    "folder with a file": ("{T}/v", _notes("v")), "a project file": ("{P}/labels.jsonl", None),
    "metric.json": ("{P}/metric.json", None), "device": ("/dev/null", None),
    "its own --path": ("{T}/route.json", None),
    "the project": ("{P}", None),
}


ROUTE = '{"points": [[10, 10], [100, 10]]}'


def _with_route(setup):
    """Write the --path file route.json, then the target's own setup."""
    def both(t: Path) -> None:
        (t / "route.json").write_text(ROUTE)
        if setup is not None:
            setup(t)
    return both


def _with_script(setup):
    """Write a good --script file script.json, then the target's own setup."""
    def both(t: Path) -> None:
        (t / "script.json").write_text('{"frames": 10, "terms": [{"type": "speed", "speed": 1}]}')
        if setup is not None:
            setup(t)
    return both


def _output_cases() -> list[Case]:
    cases = [Case(f"{cmd} -o {target}", (*argv, out), setup)
             for cmd, argv in OUTPUT_COMMANDS.items() for target, (out, setup) in OUTPUT_TARGETS.items()
             if not (cmd == "export" and target == "a folder named like a video")]
    cases += [Case(f"path -o {target}", ("path", "{P}", "--path", "{T}/route.json", "-o", out),
                   _with_route(setup)) for target, (out, setup) in FILE_TARGETS.items()]
    cases += [Case(f"steer -o {target} (its .json)", ("steer", "{P}", "--commands", "E:5", "-o", "{T}/s.mp4"),
                   setup) for target, setup in (("folder", lambda t: (t / "s.json").mkdir()),
                                                ("measures folder", lambda t: (t / "s.measures.json").mkdir()))]
    cases.append(Case("synth pose csv is a folder", ("synth", "--frames", "5", "-o", "{T}/x.mp4"),
                      lambda t: (t / "x.pose.csv").mkdir()))
    return cases


# ---------------------------------------------------------------- 3. damaged stage files

def _copy_project(t: Path) -> Path:
    return hostile.project_copy(t / "D")


def _overwrite_tail(path: Path, fraction: float, seed: int = 0) -> None:
    data = bytearray(path.read_bytes())
    k = int(len(data) * (1 - fraction))
    data[k:] = np.random.default_rng(seed).integers(0, 256, len(data) - k, dtype=np.uint8).tobytes()
    path.write_bytes(bytes(data))


def _storage(ds: h5py.Dataset) -> tuple[int, int]:
    """(bytes, file offset) of a dataset's values (its first chunk when chunked)."""
    if ds.chunks is None:
        return ds.id.get_storage_size(), ds.id.get_offset()
    info = ds.id.get_chunk_info(0)
    return info.size, info.byte_offset


def _overwrite_dataset(path: Path) -> None:
    """Random bytes over the stored values of the file's largest dataset (what
    a bad sector does), leaving HDF5's metadata intact."""
    with h5py.File(path, "r") as f:
        spots = [_storage(f[k]) for k in f if isinstance(f[k], h5py.Dataset) and f[k].id.get_storage_size()]
    size, offset = max(spots)
    with open(path, "r+b") as out:
        out.seek(offset)
        out.write(np.random.default_rng(5).bytes(max(1, min(size, 4096))))


GENERIC_DAMAGE = {
    "truncated to half": lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]),
    "empty": lambda p: p.write_bytes(b""),
    "random tail": lambda p: _overwrite_tail(p, 0.3),
    "a dataset's bytes overwritten": lambda p: _overwrite_dataset(p),
    "all random": lambda p: _overwrite_tail(p, 1.0, seed=2),
    "text": lambda p: p.write_text("hello\n"),
    "another kind": lambda p: shutil.copy(p.parent / ("control.h5" if p.name != "control.h5" else "transitions.h5"), p),
}


def _edit(name: str, change: Callable[[h5py.File], None]):
    """Rewrite datasets/attributes of a stage file and seal it again, so the
    checksums pass and the consistency check has to catch it."""
    def damage(path: Path) -> None:
        with h5py.File(path, "r+") as f:
            change(f)
            _store.seal(f)
    damage.__name__ = name
    return damage


def _replace(f: h5py.File, name: str, value) -> None:
    del f[name]
    f.create_dataset(name, data=value)


SEMANTIC_DAMAGE = {
    "transitions.h5": {
        "indptr decreasing": _edit("x", lambda f: _replace(f, "indptr", f["indptr"][()][::-1].copy())),
        "index out of range": _edit("x", lambda f: _replace(f, "indices", f["indices"][()] + f["alive"].shape[0])),
        "negative index": _edit("x", lambda f: _replace(f, "indices", -1 - f["indices"][()])),
        "alive too short": _edit("x", lambda f: _replace(f, "alive", f["alive"][()][:-3])),
        "NaN cost": _edit("x", lambda f: _replace(f, "cost", np.full(f["cost"].shape, np.nan, np.float32))),
        "indptr end wrong": _edit("x", lambda f: _replace(f, "indptr", f["indptr"][()] * 2)),
        "alive not bool": _edit("x", lambda f: _replace(f, "alive", f["alive"][()].astype(np.float64))),
    },
    "control.h5": {
        "NaN value": _edit("x", lambda f: _replace(f, "value", np.full(f["value"].shape, np.nan))),
        "free too short": _edit("x", lambda f: _replace(f, "free", f["free"][()][:-1])),
        "unit infinite": _edit("x", lambda f: _replace(f, "unit", np.full(f["unit"].shape, np.inf))),
        "directions garbage": _edit("x", lambda f: f.attrs.__setitem__("directions", "{not json")),
        "angle wrong shape": _edit("x", lambda f: _replace(f, "angle", f["angle"][()].T.copy())),
    },
    "sprites.h5": {
        "offsets wrong": _edit("x", lambda f: _replace(f, "crop_offsets", f["crop_offsets"][()] * 2)),
        "NaN position": _edit("x", lambda f: _replace(f, "position", np.full(f["position"].shape, np.nan))),
        "velocity too short": _edit("x", lambda f: _replace(f, "velocity", f["velocity"][()][:-2])),
        "fps NaN": _edit("x", lambda f: f.attrs.__setitem__("fps", float("nan"))),
        "stack_scale missing": _edit("x", lambda f: f.attrs.__delitem__("stack_scale")),
        "crop shapes zero": _edit("x", lambda f: _replace(f, "crop_shapes", np.zeros_like(f["crop_shapes"][()]))),
        "background 1 px": _edit("x", lambda f: _replace(f, "background", np.zeros((1, 1, 3), np.uint8))),
    },
    "features.h5": {},
}
READERS = {  # stage file → the commands that read it, with their other arguments
    "sprites.h5": [("features", "{D}", "--dense", "-q"), ("render", "{D}", "--original", "-o", "{T}/r.mp4", "-q"),
                   ("path", "{D}", "--path", "20,20 120,20", "-o", "{T}/s.json", "-q")],
    "transitions.h5": [("path", "{D}", "--path", "20,20 120,20", "-o", "{T}/s.json", "-q"), ("control", "{D}", "-q"),
                       ("export", "{D}", "-o", "{T}/b")],
    "control.h5": [("steer", "{D}", "--commands", "E:5", "-o", "{T}/s.mp4", "-q"), ("export", "{D}", "-o", "{T}/b")],
    "features.h5": [("train", "{D}", "-q"), ("label", "{D}", "--estimate", "--pairs", "50", "-q")],
}


def _damage_setup(name: str, damage: Callable[[Path], None]):
    def setup(t: Path) -> None:
        damage(_copy_project(t) / name)
    return setup


def _damage_cases() -> list[Case]:
    cases = []
    for name, readers in READERS.items():
        damages = {**GENERIC_DAMAGE, **SEMANTIC_DAMAGE[name]}
        for what, damage in damages.items():
            for argv in readers:
                cases.append(Case(f"{argv[0]} with {name} {what}", argv, _damage_setup(name, damage)))
    return cases


# ---------------------------------------------------------------- 4. other hostile inputs

def _deep_json(t: Path, name: str, depth: int = 100_000) -> None:
    (t / name).write_text("[" * depth + "]" * depth)


def _many_points(t: Path) -> None:
    pts = np.random.default_rng(0).uniform(10, 100, (20_001, 2)).tolist()
    (t / "many.json").write_text(json.dumps({"points": pts}))


def _sequence(t: Path, frames) -> None:
    (t / "seq.json").write_text(json.dumps({"canvas": [160, 120], "fps": 30.0, "frames": frames}))


def _stale_sprites(t: Path) -> None:
    """sprites.h5 made again with the same sample count (one position moved)."""
    from videosprites.library import SpriteLibrary

    d = _copy_project(t)
    lib = SpriteLibrary.load(d / "sprites.h5")
    lib.position[0] += 0.5
    lib.save(d / "sprites.h5")


MISC = [
    *[Case(f"extract {what}", ("extract", "{T}/in", "-o", "{T}/E", "-q"), setup) for what, setup in (
        ("text file", _file("in", "hello")), ("empty file", _file("in", "")),
        ("random bytes", lambda t: (t / "in").write_bytes(np.random.default_rng(3).bytes(50_000))),
        ("a folder", lambda t: (t / "in").mkdir()), ("missing file", None),
        ("truncated video", lambda t: (t / "in").write_bytes(hostile.video().read_bytes()[:3000])))],
    *[Case(f"path --path {what}", ("path", "{P}", "--path", spec, "-o", "{T}/s.json", "-q"), setup)
      for what, spec, setup in (
          ("NaN point", "nan,1 20,30", None), ("inf point", "10,10 inf,10", None), ("one point", "10,10", None),
          ("garbage", "hello world", None), ("far outside", "10,10 1e9,10", None),
          ("deep JSON", "{T}/deep.json", lambda t: _deep_json(t, "deep.json")),
          ("huge canvas", "{T}/c.json", _file("c.json", '{"canvas": [1e9, 1e9], "points": [[1, 1], [9e8, 1]]}')),
          ("NaN canvas", "{T}/c.json", _file("c.json", '{"canvas": [NaN, 5], "points": [[1, 1], [3, 1]]}')),
          ("20001 points", "{T}/many.json", _many_points),
          ("binary JSON", "{T}/b.json", lambda t: (t / "b.json").write_bytes(b"\xff\xfe\x00" * 100)),
          ("JSON list", "{T}/l.json", _file("l.json", "[1, 2, 3]")),
          ("points not pairs", "{T}/p.json", _file("p.json", '{"points": [[1, 2, 3]]}')),
          ("SVG garbage", "{T}/g.svg", _file("g.svg", "<svg><path d='M 0 0 C 1 1 2 2 3 3'/></svg>")),
          ("SVG not XML", "{T}/g.svg", _file("g.svg", "<<<")), ("missing JSON", "{T}/none.json", None),
          ("a .txt file", "{T}/p.txt", _file("p.txt", "10,10 20,20")))],
    *[Case(f"render --sequence {what}", ("render", "{P}", "--sequence", "{T}/seq.json", "-o", "{T}/r.mp4", "-q"),
           setup) for what, setup in (
        ("deep JSON", lambda t: _deep_json(t, "seq.json")), ("garbage", _file("seq.json", "{")),
        ("NaN positions", lambda t: _sequence(t, [{"sample": 0, "x": float("nan"), "y": 1.0}])),
        ("sample out of range", lambda t: _sequence(t, [{"sample": 10 ** 9, "x": 1.0, "y": 1.0}])),
        ("negative sample", lambda t: _sequence(t, [{"sample": -1, "x": 1.0, "y": 1.0}])),
        ("no frames", lambda t: _sequence(t, [])), ("missing", None),
        ("binary", lambda t: (t / "seq.json").write_bytes(b"\x00\xff" * 64)))],
    Case("render --overlay NaN path", ("render", "{P}", "--sequence", "{T}/seq.json", "--overlay", "-o",
                                       "{T}/r.mp4", "-q"),
         lambda t: (t / "seq.json").write_text(json.dumps({"canvas": [160, 120], "fps": 30.0, "frames": [
             {"sample": 0, "x": 5.0, "y": 5.0}], "path": [[float("nan"), 1.0], [2.0, 2.0]]}))),
    *[Case(f"label --truth {what}", ("label", "{P}", "--truth", "{T}/pose.csv", "-q"), setup)
      for what, setup in (("binary", lambda t: (t / "pose.csv").write_bytes(np.random.default_rng(4).bytes(4096))),
                          ("garbage text", _file("pose.csv", "a,b\n1,2\n")),
                          ("bad header JSON", _file("pose.csv", "# synth {nope\nframe\n1\n")),
                          ("bad rows", _file("pose.csv", '# synth {}\nframe,x\n1,abc\n')), ("missing", None))],
    *[Case(f"{cmd} after sprites.h5 was made again", argv, _stale_sprites) for cmd, argv in (
        ("path", ("path", "{D}", "--path", "20,20 120,20", "-o", "{T}/s.json", "-q")),
        ("control", ("control", "{D}", "-q")),
        ("steer", ("steer", "{D}", "--commands", "E:5", "-o", "{T}/s.mp4", "-q")),
        ("export", ("export", "{D}", "-o", "{T}/b")))],
    *[Case(f"{cmd} on an empty folder", (cmd, "{T}", *rest)) for cmd, rest in (
        ("features", ()), ("train", ()), ("control", ()), ("label", ("--estimate",)),
        ("path", ("--path", "1,1 9,9", "-o", "{T}/s.json")), ("steer", ("--commands", "E:3")), ("export", ()),
        ("render", ("--original", "-o", "{T}/r.mp4")))],
    *[Case(f"animate --script {what}", ("animate", "{P}", "--script", "{T}/script.json", "-o", "{T}/a.json", "-q"),
           setup) for what, setup in (
        ("missing", None), ("garbage", _file("script.json", "{")), ("deep JSON", lambda t: _deep_json(t, "script.json")),
        ("a list", _file("script.json", "[1, 2]")),
        ("binary", lambda t: (t / "script.json").write_bytes(b"\xff\xfe\x00" * 100)),
        ("no terms", _file("script.json", '{"frames": 10, "terms": []}')),
        ("NaN location", _file("script.json", '{"frames": 10, "terms": [{"type": "location", "at": [NaN, 1]}]}')),
        ("1e12 frames", _file("script.json", '{"frames": 1e12, "terms": [{"type": "speed", "speed": 1}]}')),
        ("unknown type", _file("script.json", '{"frames": 10, "terms": [{"type": "jump"}]}')),
        ("inverted window", _file("script.json", '{"frames": 10, "terms": [{"type": "speed", "speed": 1, '
                                                 '"from": 8, "to": 2}]}')))],
    *[Case(f"animate -o {target}", ("animate", "{P}", "--script", "{T}/script.json", "-o", out, "-q"),
           _with_script(setup)) for target, (out, setup) in FILE_TARGETS.items() if target != "its own --path"],
    Case("play --port in use", ("play", "{P}", "--no-browser", "--port", "{BUSY}")),
    Case("features --dask at a port where no scheduler listens", ("features", "{P}", "--dask", "tcp://127.0.0.1:{BUSY}")),
    Case("features --dask at an HTTP server", ("features", "{P}", "--dask", "tcp://127.0.0.1:{HTTP}")),
    *[Case(f"features --dask {a!r}", ("features", "{P}", "--dask", a)) for a in
      ("udp://1.2.3.4:5", "tcp://", "tcp://127.0.0.1:99999", "local:0", "local:x", "tcp://[::1")],
]

CASES = [*_option_cases(), *_string_cases(), *_output_cases(), *_damage_cases(), *MISC]


def test_the_corpus_has_at_least_400_cases():
    assert len(CASES) >= 400, len(CASES)
    assert len({c.id for c in CASES}) == len(CASES), "case ids must be unique"


@pytest.fixture(scope="module")
def project():
    return hostile.project_copy(Path(hostile.tempfile.mkdtemp()) / "P")


@pytest.fixture(scope="module")
def busy_port():
    """A port where something listens but never speaks (and an HTTP server's port, see _argv)."""
    import http.server
    import socket
    import threading

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    web = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
    threading.Thread(target=web.serve_forever, daemon=True).start()
    _HTTP_PORT[0] = web.server_address[1]
    yield s.getsockname()[1]
    web.shutdown()
    s.close()


_HTTP_PORT = [0]


def _argv(case: Case, project: Path, t: Path, busy: int) -> list[str]:
    names = {"{P}": str(project), "{D}": str(t / "D"), "{T}": str(t), "{V}": str(hostile.video()),
             "{BUSY}": str(busy), "{HTTP}": str(_HTTP_PORT[0])}
    out = []
    for a in case.argv:
        for k, v in names.items():
            a = a.replace(k, v)
        out.append(a)
    return out


@pytest.mark.parametrize("case", CASES, ids=str)
def test_bad_input_is_refused_cleanly(case, project, busy_port, tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)  # `-o .` must be refused here, not tried on the repository
    if case.setup:
        case.setup(tmp_path)
    before_project, before_here = hostile.snapshot(project), hostile.snapshot(tmp_path)
    t0 = time.perf_counter()
    proc = cli(*_argv(case, project, tmp_path, busy_port))
    took = time.perf_counter() - t0
    assert_clean_error(proc)
    assert hostile.snapshot(project) == before_project, "the project changed"
    assert hostile.snapshot(tmp_path) == before_here, "the folder pointed at changed (or a temp file stayed)"
    assert took < LIMIT_S, took


SUBPROCESS_SAMPLE = [c for c in CASES if c.id in (
    "path with transitions.h5 index out of range", "path with transitions.h5 indptr decreasing",
    "path with transitions.h5 alive too short", "steer with control.h5 NaN value",
    "path --path deep JSON", "render -o the project", "train --threshold 'nan'")]


@pytest.mark.parametrize("case", SUBPROCESS_SAMPLE, ids=str)
def test_damaged_files_in_a_real_process(case, project, busy_port, tmp_path):
    """No segfault (a negative exit code) where a numba kernel would read a bad index."""
    if case.setup:
        case.setup(tmp_path)
    before = hostile.snapshot(tmp_path)
    proc = run_cli(*_argv(case, project, tmp_path, busy_port), cwd=tmp_path, timeout=120)
    assert_clean_error(proc)
    assert hostile.snapshot(tmp_path) == before


def test_a_good_png_folder_is_replaced_and_a_killed_write_leaves_no_orphan(project, tmp_path, cli):
    """The positive side of the output rule: what vsprite made may be replaced,
    and the temp file of a killed write is removed by the next write."""
    out = tmp_path / "frames"
    assert cli("render", project, "--original", "-o", out, "-q").returncode == 0
    assert (out / ".vsprite-frames").is_file()
    orphan = tmp_path / ".frames.999999999-0123abcd.tmp"  # a pid that cannot be alive
    orphan.mkdir()
    (orphan / "frame_00000.png").write_bytes(b"half")
    assert cli("render", project, "--original", "-o", out, "-q").returncode == 0
    assert not orphan.exists() and len(list(out.glob("frame_*.png"))) > 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames"]
    assert os.listdir(out).count(".vsprite-frames") == 1


def test_orphans_of_dead_writers_are_removed_and_live_ones_kept(tmp_path):
    dead = tmp_path / ".seq.json.999999999-0123abcd.tmp"
    live = tmp_path / f".seq.json.{os.getppid()}-0123abcd.tmp"  # the parent of pytest runs
    other = tmp_path / ".notes.json.999999999-0123abcd.tmp"   # another file's: not ours to touch
    for p in (dead, live, other):
        p.write_text("half")
    _store.write_json(tmp_path / "seq.json", {"frames": []})
    assert not dead.exists() and live.exists() and other.exists()


@pytest.mark.slow
def test_sigterm_leaves_no_temp_file(tmp_path):
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "videosprites", "synth", "-o", str(tmp_path / "long.mkv"),
                             "--frames", "20000", "-q"], stderr=subprocess.PIPE, text=True)
    try:
        wait_until(lambda: bool(list(tmp_path.glob(".long.mkv.*.tmp"))), 120, "the writer to start")
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(60) == 128 + signal.SIGTERM
    finally:  # a failed wait must not leave a 20,000-frame writer running
        proc.kill()
        proc.wait()
    assert list(tmp_path.iterdir()) == []
