"""The labelling web app (``vsprite label DIR``): helpers, the JSON API over HTTP,
bad requests, crash safety (kill -9) and the page in headless chromium."""
from __future__ import annotations

import http.client
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import av
import numpy as np
import pytest

from conftest import assert_clean_error, run_cli
from videosprites.errors import ParameterError
from videosprites.extraction.extract import extract
from videosprites.similarity.features import compute_features, load_features
from videosprites.similarity.graph import TransitionGraph
from videosprites.project.learn import label_folder
from videosprites.similarity.active import rough_scores
from videosprites.similarity.candidate_graph import SparseSource
from videosprites.similarity.labels import LabelStore, RoughEstimator, candidate_pairs, pair_values
from videosprites.library import SpriteLibrary
from videosprites.project.learn import features_stage
from videosprites.similarity.candidates import load_candidates
from videosprites.synth import synthesize
from videosprites.web import label_session, labeller, preview
from videosprites.web.labeller import TOKEN_HEADER, LabelServer, RequestError

ESTIMATES = 200  # rough-estimator labels the project starts with


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    """The real pipeline on a short synthetic clip: synth → extract → features →
    rough-estimator labels (as `vsprite label DIR --estimate` writes them)."""
    root = tmp_path_factory.mktemp("toy")
    synthesize(root / "fish.mp4", frames=60, size=(160, 120), seed=3)
    # keep_flagged: this tiny clip gets false merged/partial flags (issue 13 follow-up),
    # and these tests are about the labeller, which needs every sample's natural successor
    extract(root / "fish.mp4", root / "project", keep_flagged=True)
    compute_features(root / "project")
    assert label_folder(root / "project", n_pairs=ESTIMATES)["written"] == ESTIMATES
    return root / "project"


@pytest.fixture
def folder(project, tmp_path) -> Path:
    """A fresh copy of the project (labels are written into it)."""
    copy = tmp_path / "project"
    shutil.copytree(project, copy)
    return copy


# ----------------------------------------------------------------- helpers

def test_preview_samples_stop_at_run_ends():
    has_next = np.ones(20, bool)
    has_next[[9, 19]] = False  # runs 0..9 and 10..19
    assert preview.preview_samples(has_next, 2, 15, context=4) == [0, 1, 2, 15, 16, 17, 18, 19]
    assert preview.preview_samples(has_next, 12, 3, context=2) == [10, 11, 12, 3, 4, 5]


def test_preview_track_continues_the_motion_across_the_jump():
    position = np.array([[10.0, 5.0], [11.0, 5.0], [50.0, 50.0], [52.0, 50.0]])
    velocity = np.array([[1.0, 0.0], [1.0, 0.0], [2.0, 1.0], [2.0, 1.0]])
    track = preview.preview_track(position, velocity, [0, 1, 2, 3])
    np.testing.assert_allclose(track, [[10, 5], [11, 5], [13, 6], [15, 7]])


def test_view_box_holds_every_sprite_inside_the_plate():
    tops = np.array([[30.0, 40.0], [60.0, 45.0]])
    sizes = np.array([[20, 10], [20, 10]])
    x, y, w, h = preview.view_box(tops, sizes, (160, 120), margin=0.5, minimum=10)
    assert (x, y) <= (20, 30) and x + w >= 90 and y + h >= 65
    assert preview.view_box(tops, sizes, (160, 120), minimum=500) == [0, 0, 160, 120]


@pytest.mark.parametrize("body, words", [
    ({"i": 1}, "missing field(s) j, label"),
    ({"i": 1, "j": 5, "label": 2}, "label must be 0"),
    ({"i": 1, "j": 5, "label": True}, "integers"),
    ({"i": 1.0, "j": 5, "label": 1}, "integers"),
    ({"i": 1, "j": 20, "label": 1}, "j=20 is out of range"),
    ({"i": -1, "j": 5, "label": 0}, "i=-1 is out of range"),
    ({"i": 1, "j": 2, "label": 0}, "1→2 is not a candidate"),  # the natural successor
    ({"i": 9, "j": 5, "label": 0}, "9→5 is not a candidate"),  # 9 ends a run
    ({"i": 1, "j": 10, "label": 0}, "1→10 is not a candidate"),  # 10 starts one
])
def test_parse_label_refuses_bad_fields_and_non_candidates(body, words):
    has_next = np.ones(20, bool)
    has_next[[9, 19]] = False
    with pytest.raises(RequestError, match=re.escape(words)):
        labeller.parse_label(body, has_next)
    assert labeller.parse_label({"i": 0, "j": 19, "label": 0}, has_next) == (0, 19, 0)


def test_metric_report_is_shown_only_for_the_graph_it_describes(tmp_path, caplog):
    from videosprites import _store
    from videosprites.similarity.metric import TransitionClassifier
    from videosprites.web.label_session import _load_metric

    rng = np.random.default_rng(0)
    X = rng.normal(size=(60, 6))
    clf = TransitionClassifier().fit(X, (X[:, 0] < 0).astype(np.int64))  # small = acceptable
    (tmp_path / "transitions.h5").write_bytes(b"the graph of this training")
    doc = {**clf.to_json(), "report": {"auc": 0.9},
           "inputs": {"transitions.h5": _store.sha256_file(tmp_path / "transitions.h5")}}
    (tmp_path / "metric.json").write_text(json.dumps(doc))
    got, report = _load_metric(tmp_path / "metric.json")
    assert report == {"auc": 0.9}
    np.testing.assert_allclose(got.decision_function(X), clf.decision_function(X))
    (tmp_path / "transitions.h5").write_bytes(b"the graph of a later training")
    got, report = _load_metric(tmp_path / "metric.json")
    assert got is not None and report is None
    assert "does not describe the transitions.h5" in caplog.text


def test_png_bytes_round_trips_rgba(tmp_path):
    img = np.random.default_rng(1).integers(0, 256, (7, 5, 4), dtype=np.uint8)
    (tmp_path / "x.png").write_bytes(preview.png_bytes(img))
    with av.open(str(tmp_path / "x.png")) as c:
        back = next(c.decode(video=0)).to_ndarray(format="rgba")
    np.testing.assert_array_equal(back, img)


# ----------------------------------------------------------------- the JSON API

class Serving:
    """A LabelServer on a free port in a thread, with a tiny HTTP client."""

    def __init__(self, folder: Path):
        self.server = LabelServer(folder, port=0)
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever, args=(0.05,), daemon=True)
        self.thread.start()

    def request(self, method: str, path: str, body=None, headers=None) -> tuple[int, str, bytes]:
        """(status, content type, body bytes); ``path`` goes out exactly as given."""
        data = body if isinstance(body, bytes) or body is None else json.dumps(body).encode()
        if headers is None:
            headers = {"Content-Type": "application/json", TOKEN_HEADER: self.server.token} \
                if method == "POST" else {}
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=30)
        try:
            conn.request(method, path, body=data, headers=headers)
            reply = conn.getresponse()
            return reply.status, reply.getheader("Content-Type"), reply.read()
        finally:
            conn.close()

    def json(self, method: str, path: str, body=None) -> dict:
        status, ctype, data = self.request(method, path, body)
        assert status == 200 and ctype == "application/json", (status, data)
        return json.loads(data)

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        self.thread.join(5)


@pytest.fixture
def serving(folder):
    s = Serving(folder)
    yield s
    s.close()


@pytest.fixture(scope="module")
def unlabelled(project, tmp_path_factory):
    """One server for the tests that must not change any label."""
    copy = tmp_path_factory.mktemp("shared") / "project"
    shutil.copytree(project, copy)
    s = Serving(copy)
    yield s
    s.close()


def _is_candidate(lib: SpriteLibrary, i: int, j: int) -> bool:
    has_next = lib.has_next()
    return bool(has_next[i] and j > 0 and has_next[j - 1] and j != i + 1)


def test_label_undo_skip_round_trip(serving, folder):
    lib = SpriteLibrary.load(folder / "sprites.h5", stack=False)
    first = serving.json("GET", "/api/next")["pair"]
    assert _is_candidate(lib, first["i"], first["j"])
    assert serving.json("GET", "/api/state")["pair"]["i"] == first["i"]
    reply = serving.json("POST", "/api/label", {"i": first["i"], "j": first["j"], "label": 1})
    on_disk = LabelStore(folder / "labels.jsonl").read()  # already there when the reply came
    human = on_disk.source == "human"
    assert list(zip(on_disk.i[human], on_disk.j[human], on_disk.label[human])) == [(first["i"], first["j"], 1)]
    assert reply["counts"]["human"] == {"0": 0, "1": 1} and reply["can_undo"]
    est = reply["counts"]["estimate"]
    replaced = first["guess"]["estimate"] is not None   # a person's label replaces the estimator's
    assert reply["by_class"] == {"0": est["0"], "1": est["1"] + 1}
    assert est["0"] + est["1"] == ESTIMATES - replaced
    second = reply["pair"]
    assert (second["i"], second["j"]) != (first["i"], first["j"])
    reply = serving.json("POST", "/api/undo")
    assert (reply["pair"]["i"], reply["pair"]["j"]) == (first["i"], first["j"])
    assert reply["counts"]["human"] == {"0": 0, "1": 0} and not reply["can_undo"]
    skipped = serving.json("POST", "/api/skip")["pair"]
    assert (skipped["i"], skipped["j"]) == (second["i"], second["j"])
    after = serving.json("POST", "/api/skip")["pair"]
    assert {(after["i"], after["j"])}.isdisjoint({(first["i"], first["j"]), (second["i"], second["j"])})


def test_estimator_labels_are_proposed_for_correction_most_uncertain_first(folder):
    """Pairs only the rough estimator labelled are proposed again, nearest its
    boundary first, with its stored label shown; a person's label replaces it
    and is never proposed again."""
    session = label_session.LabelSession(folder)
    labels = LabelStore(folder / "labels.jsonl").read()
    stored = dict(zip(zip(labels.i.tolist(), labels.j.tolist()), labels.label.tolist()))
    shown = []
    for _ in range(25):
        pair = session.next_pair()["pair"]
        shown.append(pair)
        session.skip()
    ii, jj = np.array([p["i"] for p in shown]), np.array([p["j"] for p in shown])
    margin = np.abs(np.log(rough_scores(session.pairs, ii, jj)))
    assert np.all(np.diff(margin) >= -1e-12)                      # most uncertain first
    again = [p for p in shown if (p["i"], p["j"]) in stored]
    assert again, "no estimator-labelled pair was proposed"
    for p in again:
        assert p["guess"]["estimate"] == stored[(p["i"], p["j"])]
    fresh = label_session.LabelSession(folder)
    p = again[0]
    fresh.label(p["i"], p["j"], 1 - stored[(p["i"], p["j"])])
    now = LabelStore(folder / "labels.jsonl").read()
    k = np.flatnonzero((now.i == p["i"]) & (now.j == p["j"]))
    assert k.size == 1 and now.source[k[0]] == "human" and now.label[k[0]] == 1 - stored[(p["i"], p["j"])]
    for _ in range(40):
        nxt = fresh.next_pair()["pair"]
        assert (nxt["i"], nxt["j"]) != (p["i"], p["j"])
        fresh.skip()


def test_pair_view_places_the_preview_on_the_plate(serving, folder):
    lib = SpriteLibrary.load(folder / "sprites.h5", stack=False)
    pair = serving.json("GET", "/api/next")["pair"]
    i, j = pair["i"], pair["j"]
    assert [[t["sample"] for t in row] for row in pair["tiles"]] == [[i, j - 1], [i + 1, j]]
    frames = pair["preview"]["frames"]
    samples = [f["sample"] for f in frames]
    k = pair["preview"]["jump"]
    assert samples[k - 1] == i and samples[k] == j and pair["preview"]["fps"] == lib.fps
    first = frames[0]
    np.testing.assert_allclose([first["x"], first["y"]], lib.position[samples[0]])
    np.testing.assert_allclose([first["left"], first["top"]], lib.crop_origin[samples[0]], atol=1e-9)
    step = np.array([frames[k]["x"] - frames[k - 1]["x"], frames[k]["y"] - frames[k - 1]["y"]])
    np.testing.assert_allclose(step, lib.velocity[j])  # p_k = p_{k-1} + v(j) across the jump
    x, y, w, h = pair["preview"]["view"]
    assert 0 <= x and 0 <= y and x + w <= 160 and y + h <= 120
    features, l2 = load_features(folder)
    score = RoughEstimator.fit(lib.has_next(), features).score(features, np.array([i]), np.array([j]))[0]
    want = 1 if score <= 1 else 0 if score >= 3 else None
    assert pair["guess"]["by"] == "rough estimator" and pair["guess"]["label"] == want


def test_sprite_and_plate_are_served_as_png(serving, folder, tmp_path):
    lib = SpriteLibrary.load(folder / "sprites.h5", stack=False)
    for path, want in (("/sprite/5.png", lib.crop(5)), ("/plate.png", lib.background)):
        status, ctype, data = serving.request("GET", path)
        assert (status, ctype) == (200, "image/png")
        (tmp_path / "x.png").write_bytes(data)
        with av.open(str(tmp_path / "x.png")) as c:
            got = next(c.decode(video=0)).to_ndarray(format="rgba" if want.shape[2] == 4 else "rgb24")
        np.testing.assert_array_equal(got, want)
    status, ctype, data = serving.request("GET", "/")
    assert status == 200 and ctype.startswith("text/html") and b"label.js" in data


BAD_BODIES = [b"{not json", b"[1, 2]", b'"text"', b"\xff\xfe", b'{"i": 0}', b'{"i": 0, "j": 3, "label": 2}',
              b'{"i": 0, "j": 3, "label": "1"}', b'{"i": 0, "j": 3, "label": true}',
              b'{"i": 1000000, "j": 3, "label": 1}', b'{"i": 0, "j": -3, "label": 0}',
              b'{"i": 0.5, "j": 3, "label": 0}', b'{"i": 3, "j": 0, "label": 0}', b""]


@pytest.mark.parametrize("body", BAD_BODIES)
def test_malformed_label_requests_get_400_json(unlabelled, body):
    status, ctype, data = unlabelled.request("POST", "/api/label", body)
    assert (status, ctype) == (400, "application/json")
    assert json.loads(data)["error"]
    assert unlabelled.json("GET", "/api/state")["counts"]["human"] == {"0": 0, "1": 0}


def test_bad_lengths_get_400_and_unknown_paths_404(unlabelled):
    serving = unlabelled
    for headers in ({"Content-Length": "abc"}, {"Content-Length": str(10 ** 9)}, {"Content-Length": "-1"}):
        conn = http.client.HTTPConnection("127.0.0.1", serving.port, timeout=10)
        conn.putrequest("POST", "/api/undo")
        for k, v in {**headers, "Content-Type": "application/json", TOKEN_HEADER: serving.server.token}.items():
            conn.putheader(k, v)
        conn.endheaders()
        reply = conn.getresponse()
        assert reply.status == 400 and json.loads(reply.read())["error"]
        conn.close()
    for method, path in (("GET", "/api/nope"), ("POST", "/api/state"), ("GET", "/sprite/60.png"),
                         ("GET", "/sprite/x.png"), ("GET", "/out/roc.png"), ("GET", "/labels.jsonl")):
        status, ctype, data = serving.request(method, path, b"" if method == "POST" else None)
        assert (status, ctype) == (404, "application/json"), (method, path)
        assert json.loads(data)["error"]


def test_foreign_hosts_forms_and_methods_are_refused(unlabelled):
    port = unlabelled.port
    for method, path, body, headers, status in [
            ("GET", "/api/state", None, {"Host": f"evil.example:{port}"}, 403),  # DNS rebinding
            ("POST", "/api/label", b"i=1&j=5&label=1", {"Content-Type": "application/x-www-form-urlencoded",
                                                         TOKEN_HEADER: unlabelled.server.token}, 415),
            ("POST", "/api/undo", b"{}", {"Content-Type": "text/plain",  # a cross-site simple request
                                          TOKEN_HEADER: unlabelled.server.token}, 415),
            ("POST", "/api/undo", b"{}", {"Content-Type": "application/json"}, 403),  # no token
            ("PUT", "/api/label", b"{}", {"Content-Type": "application/json"}, 405),
            ("DELETE", "/api/state", None, {}, 405)]:
        got, ctype, data = unlabelled.request(method, path, body, headers)
        assert (got, ctype) == (status, "application/json"), (method, path, data)
        assert json.loads(data)["error"]
        if status == 405:
            assert method in json.loads(data)["error"]
    assert unlabelled.json("GET", "/api/state")["counts"]["human"] == {"0": 0, "1": 0}


def test_training_with_too_few_labels_is_refused_with_409(folder):
    (folder / "labels.jsonl").unlink()  # only the person's labels, no estimates
    s = Serving(folder)
    try:
        for y in (1, 0, 1):
            pair = s.json("GET", "/api/next")["pair"]
            s.json("POST", "/api/label", {"i": pair["i"], "j": pair["j"], "label": y})
        status, ctype, data = s.request("POST", "/api/train", {})
        assert (status, ctype) == (409, "application/json")
        assert "at least 10 acceptable" in json.loads(data)["error"]
        assert not (folder / "metric.json").exists()
        assert s.json("GET", "/api/state")["counts"]["human"] == {"0": 1, "1": 2}
    finally:
        s.close()


TRAVERSALS = ["/static/../../etc/passwd", "/static/%2e%2e/%2e%2e/etc/passwd", "/static/..%2f..%2fetc%2fpasswd",
              "/static/%2e%2e%2f%2e%2e%2f%2e%2e%2fetc%2fpasswd", "/static/....//....//etc/passwd",
              "/static//etc/passwd", "/../../../../etc/passwd", "/static/%252e%252e/etc/passwd",
              "/static/label.js/../../labeller.py", "/sprite/../../sprites.h5", "/static/..\\..\\labeller.py",
              "/static/../labeller.py", "/static/%2E%2E/labeller.py", "/out/../sprites.h5"]


@pytest.mark.parametrize("path", TRAVERSALS)
def test_path_traversal_is_refused(unlabelled, path):
    status, ctype, data = unlabelled.request("GET", path)
    assert (status, ctype) == (404, "application/json")
    assert b"root:" not in data and b"import" not in data


def _outside_address() -> str | None:
    """This machine's address on a non-loopback interface, if it has one."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("10.254.254.254", 1))  # UDP connect sends nothing; it picks the route
            address = s.getsockname()[0]
        except OSError:
            return None
    return None if address.startswith("127.") else address


def test_server_listens_only_on_loopback(serving):
    assert serving.server.server_address[0] == "127.0.0.1"
    assert serving.server.url == f"http://127.0.0.1:{serving.port}/"
    address = _outside_address()
    if address is None:
        pytest.skip("no non-loopback interface to try")
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection((address, serving.port), timeout=5).close()


# ----------------------------------------------------------------- the page in chromium

HUMAN_TOTAL = ("+document.getElementById('count-human-0').textContent"
               " + +document.getElementById('count-human-1').textContent")


def _wait_ready(page, total: int) -> str:
    """Wait until the page shows ``total`` human labels and a pair; return "i,j"."""
    page.wait_for_function(f"window.labeller && !window.labeller.busy && document.body.dataset.pair"
                           f" && ({HUMAN_TOTAL}) === {total}")
    return page.evaluate("document.body.dataset.pair")


@pytest.mark.browser
def test_page_labels_by_keyboard_undoes_resumes_after_restart_and_trains(page, folder):
    requests: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    s = Serving(folder)
    try:
        page.goto(s.server.url)
        shown = [_wait_ready(page, 0)]
        assert page.text_content("#guess").startswith("The rough estimator says: ")
        for k in range(10):
            page.keyboard.press("yn"[k % 2])
            shown.append(_wait_ready(page, k + 1))
        assert len(set(shown)) == 11  # a new pair after every label
        _check_preview(page, SpriteLibrary.load(folder / "sprites.h5", stack=False))
        page.keyboard.press("u")
        assert _wait_ready(page, 9) == shown[9]  # the undone pair is back on screen
        human = _human(folder)
        assert human == [(*map(int, p.split(",")), 1 - k % 2) for k, p in enumerate(shown[:9])]
    finally:
        s.close()
    s = Serving(folder)  # restart: the state comes from labels.jsonl
    try:
        page.goto(s.server.url)
        _wait_ready(page, 9)
        page.click("#btn-train")
        page.wait_for_function("!document.getElementById('roc').hidden"
                               " && document.getElementById('roc').naturalWidth > 0")
        report = page.text_content("#report")
        assert "FP rate" in report and "ROC AUC" in report
        assert "measured against" in report and "The graph keeps" in report
        assert "?v=" in page.get_attribute("#roc", "src")
        assert (folder / "metric.json").is_file() and (folder / "out" / "roc.png").is_file()
        page.keyboard.press("y")
        _wait_ready(page, 10)  # labelling goes on with proposals from the new classifier
        assert page.text_content("#guess").startswith("The classifier says: ")
    finally:
        s.close()
    assert all(u.startswith("http://127.0.0.1:") for u in requests), requests


def _human(folder: Path) -> list[tuple[int, int, int]]:
    labels = LabelStore(folder / "labels.jsonl").read()
    h = labels.source == "human"
    return list(zip(labels.i[h].tolist(), labels.j[h].tolist(), labels.label[h].tolist()))


def _check_preview(page, lib: SpriteLibrary) -> None:
    """The loop runs; the tiles loaded; preview frames 0 and the jump show their
    sprite's crop at (left, top) on the plate (known answer at an opaque pixel)."""
    page.wait_for_function("window.labeller.drawn > 5 && window.labeller.pair.preview.frames.every("
                           "f => window.labeller.sprites.get(f.sample).naturalWidth > 0)")
    assert page.evaluate("[...document.querySelectorAll('.tiles img')].every(i => i.naturalWidth > 0)")
    pv = page.evaluate("window.labeller.pair.preview")
    vx, vy, vw, vh = pv["view"]
    scale = min(400 / vw, 300 / vh)
    offset = np.array([(400 - vw * scale) / 2 - vx * scale, (300 - vh * scale) / 2 - vy * scale])
    for k in (0, pv["jump"]):
        f = pv["frames"][k]
        crop = lib.crop(f["sample"]).astype(float)
        top_left = np.array([f["left"], f["top"]])
        cy, cx = _opaque_pixel(crop[..., 3], lib.centroid_in_crop(f["sample"]))
        px, py = np.floor((top_left + (cx + 0.5, cy + 0.5)) * scale + offset).astype(int)
        got = page.evaluate(f"window.labeller.drawFrame({k}), Array.from(document.getElementById('preview')"
                            f".getContext('2d').getImageData({px}, {py}, 1, 1).data)")
        x, y = (np.array([px, py]) + 0.5 - offset) / scale  # plate point under that canvas pixel
        cx, cy = int(x - f["left"]), int(y - f["top"])
        alpha = crop[cy, cx, 3] / 255
        want = alpha * crop[cy, cx, :3] + (1 - alpha) * lib.background[int(y), int(x)]
        assert alpha > 0.5 and np.abs(np.array(got[:3]) - want).max() < 48, (k, got, want, alpha)


def _opaque_pixel(alpha: np.ndarray, centroid: np.ndarray) -> tuple[int, int]:
    """(row, col) of the pixel nearest the centroid among those whose 3×3
    neighbourhood is fully opaque (so canvas resampling cannot blur it)."""
    from scipy.ndimage import minimum_filter

    floor = minimum_filter(alpha, size=3, mode="constant")
    rows, cols = np.nonzero(floor >= min(250.0, floor.max()))  # a thin sprite: its most opaque core
    k = np.argmin(np.hypot(cols + 0.5 - centroid[0], rows + 0.5 - centroid[1]))
    return int(rows[k]), int(cols[k])


# ----------------------------------------------------------------- the command and kill -9

def _start_cli(folder: Path) -> tuple[subprocess.Popen, int]:
    """``vsprite label DIR --port 0 --no-browser`` in a subprocess; (process, port)."""
    proc = subprocess.Popen([sys.executable, "-m", "videosprites", "label", str(folder), "--port", "0",
                             "--no-browser"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    line = proc.stdout.readline()
    match = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
    if not match:
        proc.kill()
        pytest.fail(f"no URL printed: {line!r} {proc.stderr.read()!r}")
    return proc, int(match.group(1))


def page_token(conn: http.client.HTTPConnection) -> str:
    """The per-launch token the server embeds in its page."""
    conn.request("GET", "/")
    return re.search(rb'name="vsprite-token" content="([^"]+)"', conn.getresponse().read())[1].decode()


def _post(conn: http.client.HTTPConnection, path: str, body: dict, token: str) -> dict:
    conn.request("POST", path, body=json.dumps(body), headers={"Content-Type": "application/json",
                                                              TOKEN_HEADER: token})
    reply = conn.getresponse()
    data = json.loads(reply.read())
    assert reply.status == 200, data
    return data


def test_kill_9_right_after_acknowledged_labels_loses_none(folder):
    proc, port = _start_cli(folder)
    acked: list[tuple[int, int, int]] = []
    stop, enough = threading.Event(), threading.Event()

    def label_fast() -> None:  # a person pressing keys as fast as the server answers
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
        token = page_token(conn)
        conn.request("GET", "/api/next")
        pair = json.loads(conn.getresponse().read())["pair"]
        while pair and not stop.is_set():
            y = len(acked) % 2
            try:
                reply = _post(conn, "/api/label", {"i": pair["i"], "j": pair["j"], "label": y}, token)
            except (OSError, http.client.HTTPException):
                return  # the server died under us: this label was never acknowledged
            acked.append((pair["i"], pair["j"], y))
            if len(acked) == 25:
                enough.set()
            pair = reply["pair"]

    worker = threading.Thread(target=label_fast, daemon=True)
    worker.start()
    try:
        enough.wait(60)
        os.kill(proc.pid, signal.SIGKILL)  # right after the 25th acknowledgement, mid-stream
    finally:
        stop.set()
        proc.wait(10)
        worker.join(10)
    assert proc.returncode == -signal.SIGKILL and len(acked) >= 25
    stored = set(_human(folder))
    assert set(acked) <= stored, set(acked) - stored
    proc, port = _start_cli(folder)  # and the app resumes from the file
    try:
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
        conn.request("GET", "/api/state")
        counts = json.loads(conn.getresponse().read())["counts"]["human"]
        assert counts["0"] + counts["1"] == len(stored)
    finally:
        proc.kill()
        proc.wait(10)


def test_cli_refuses_a_folder_without_sprites_and_a_busy_port(tmp_path, unlabelled):
    assert_clean_error(run_cli("label", tmp_path, "--no-browser"), "sprites.h5", "vsprite extract")
    proc = run_cli("label", unlabelled.server.session.folder, "--port", unlabelled.port, "--no-browser")
    assert_clean_error(proc, f"127.0.0.1:{unlabelled.port}", "--port")
    with pytest.raises(ParameterError, match="--port must be 0..65535"):
        LabelServer(tmp_path, port=70000)


# ----------------------------------------------------------------- a candidates-only project (issue 6)

@pytest.fixture(scope="module")
def pruned(project, tmp_path_factory) -> Path:
    """The project with only pruned ``candidates.h5`` (K = 20, as `vsprite features
    DIR --candidates 20` writes it) and the sparse rough estimator's labels."""
    copy = tmp_path_factory.mktemp("pruned") / "project"
    shutil.copytree(project, copy)
    for name in ("features.h5", "labels.jsonl"):
        (copy / name).unlink()
    features_stage(copy, candidates=20)
    assert label_folder(copy, n_pairs=ESTIMATES)["written"] > 0
    return copy


def test_candidate_project_features_equal_candidates_h5_and_dense(pruned, project):
    session = label_session.LabelSession(pruned)
    assert isinstance(session.pairs, SparseSource)
    cand = load_candidates(pruned)
    pos = np.random.default_rng(0).choice(cand.indices.size, 30, replace=False)
    ci, cj = cand.rows()[pos], cand.indices[pos].astype(np.int64)
    np.testing.assert_array_equal(session.pairs.pair_features(ci, cj), cand.features[:, :, pos])
    ni, nj = candidate_pairs(session.has_next, rng=np.random.default_rng(1))
    other = ~np.isin(ni * session.n + nj, cand.rows() * session.n + cand.indices)
    ni, nj = ni[other][:30], nj[other][:30]
    assert ni.size == 30
    features, l2 = load_features(project)
    i, j = np.r_[ci, ni], np.r_[cj, nj]
    np.testing.assert_allclose(session.pairs.pair_features(i, j), pair_values(features, i, j), rtol=1e-5,
                               atol=1e-5)
    np.testing.assert_allclose(session.pairs.pair_l2(i, j), pair_values(l2[None], i, j)[:, 0], rtol=1e-5)
    dense = RoughEstimator.fit(session.has_next, features)
    np.testing.assert_allclose(session.pairs.rough.scale, dense.scale, rtol=1e-5)
    proposed = session.next_pair()["pair"]
    keys = cand.rows() * session.n + cand.indices
    assert proposed["i"] * session.n + proposed["j"] in keys  # proposals come from the candidates
    score = dense.score(features, np.array([proposed["i"]]), np.array([proposed["j"]]))[0]
    assert proposed["guess"]["label"] == (1 if score <= 1 else 0 if score >= 3 else None)


def test_project_without_features_is_told_to_run_vsprite_features(pruned, tmp_path):
    (tmp_path / "p").mkdir()
    shutil.copy(pruned / "sprites.h5", tmp_path / "p" / "sprites.h5")
    assert_clean_error(run_cli("label", tmp_path / "p", "--no-browser", "--port", "0"),
                       "features.h5 is missing", "vsprite features")


@pytest.mark.browser
def test_page_labels_and_trains_a_candidates_only_project(page, pruned, tmp_path):
    folder = tmp_path / "project"
    shutil.copytree(pruned, folder)
    cand = load_candidates(folder, features=False)
    n = cand.indptr.size - 1
    keys = set((cand.rows() * n + cand.indices).tolist())
    s = Serving(folder)
    try:
        page.goto(s.server.url)
        shown = [_wait_ready(page, 0)]
        for k in range(4):
            page.keyboard.press("yn"[k % 2])
            shown.append(_wait_ready(page, k + 1))
        pairs = [tuple(map(int, p.split(","))) for p in shown]
        assert len(set(pairs)) == 5 and {i * n + j for i, j in pairs} <= keys
        assert _human(folder) == [(*p, 1 - k % 2) for k, p in enumerate(pairs[:4])]
        page.click("#btn-train")
        page.wait_for_function("!document.getElementById('roc').hidden")
        assert "candidates.h5" in json.loads((folder / "metric.json").read_text())["inputs"]
        assert TransitionGraph.load(folder / "transitions.h5").info["candidates"] == cand.indices.size
        page.keyboard.press("y")
        _wait_ready(page, 5)
        assert page.text_content("#guess").startswith("The classifier says: ")
    finally:
        s.close()
