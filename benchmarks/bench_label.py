"""The labelling web app (issue 3, §2 of the paper) on the mouse clip (N = 2330)
with 2000 rough-estimator labels in ``labels.jsonl``: how fast it answers a
person.

Ours: HTTP round trips to :class:`videosprites.web.labeller.LabelServer` (a
key press: POST /api/label → append + fsync → next proposed pair and its
preview; a sprite tile: GET /sprite/<i>.png encoded with PyAV; "Train now").
References: the floor under each — ``LabelStore.append`` alone (write +
fsync), matplotlib's ``imsave`` of the same crop to memory, ``project.learn.train``
called directly.
"""
from __future__ import annotations

import http.client
import io
import json
import tempfile
import threading
import time
from pathlib import Path

from ._harness import median_time, row
from .bench_train import prepare

STAGE = "label"


class _Client:
    """Requests to a LabelServer running in a thread of this process."""

    def __init__(self, folder: str):
        from videosprites.web.labeller import LabelServer

        t0 = time.perf_counter()
        self.server = LabelServer(folder, port=0)
        self.startup = time.perf_counter() - t0
        threading.Thread(target=self.server.serve_forever, args=(0.05,), daemon=True).start()
        self.conn = http.client.HTTPConnection("127.0.0.1", self.server.server_address[1], timeout=600)

    def call(self, method: str, path: str, body: dict | None = None):
        self.conn.request(method, path, body=None if body is None else json.dumps(body),
                          headers={"Content-Type": "application/json"})
        reply = self.conn.getresponse()
        data = reply.read()
        assert reply.status == 200, data
        return json.loads(data) if reply.getheader("Content-Type") == "application/json" else data

    def close(self) -> None:
        self.conn.close()
        self.server.shutdown()
        self.server.server_close()


def _label_round_trips(client: _Client, count: int) -> list[float]:
    pair, times = client.call("GET", "/api/next")["pair"], []
    for k in range(count):
        t0 = time.perf_counter()
        pair = client.call("POST", "/api/label", {"i": pair["i"], "j": pair["j"], "label": k % 2})["pair"]
        times.append(time.perf_counter() - t0)
    return times


def _first_sprite_requests(client: _Client, samples: range) -> list[float]:
    """Wall time of GET /sprite/<i>.png for samples not requested before (uncached)."""
    times = []
    for i in samples:
        t0 = time.perf_counter()
        client.call("GET", f"/sprite/{i}.png")
        times.append(time.perf_counter() - t0)
    return times


def _median(values: list[float]) -> float:
    return sorted(values)[len(values) // 2]


def _imsave_png(image) -> bytes:
    import matplotlib.image

    buf = io.BytesIO()
    matplotlib.image.imsave(buf, image, format="png")
    return buf.getvalue()


def run(quick: bool) -> list[dict]:
    from videosprites.similarity.labels import LabelStore
    from videosprites.project.learn import train
    from videosprites.web.preview import png_bytes

    with tempfile.TemporaryDirectory() as folder:
        prepare(folder, quick)
        client = _Client(folder)
        try:
            lib = client.server.session.lib
            t_label = _median(_label_round_trips(client, 30))
            t_sprite = _median(_first_sprite_requests(client, range(lib.n - 30, lib.n)))
            # interleaved, so the shared machine's load drifts over both alike
            pairs = [(median_time(lambda: client.call("POST", "/api/train", {}), repeat=1)[0],
                      median_time(lambda: train(folder, quiet=True), repeat=1)[0]) for _ in range(3)]
            t_train, t_direct = (_median(list(t)) for t in zip(*pairs))
        finally:
            client.close()
        scratch = LabelStore(Path(folder) / "scratch.jsonl", n=lib.n)
        t_append, _ = median_time(lambda: scratch.append(1, 3, 1), repeat=30)
        crop = lib.crop(lib.n // 2)
        t_encode, _ = median_time(lambda: png_bytes(crop), repeat=30)
        t_imsave, _ = median_time(lambda: _imsave_png(crop), repeat=30)
        lines = sum(1 for _ in open(Path(folder) / "labels.jsonl"))
    what = f"N={lib.n} ({'synthetic fish' if quick else 'mouse'}), {lines} lines in labels.jsonl"
    return [
        row(STAGE, f"key press: POST /api/label → fsync → next pair + preview; {what}",
            f"{1e3 * t_label:.1f} ms", f"{1e3 * t_append:.1f} ms (LabelStore.append: write + fsync)",
            f"{t_label / t_append:.1f}× the floor", notes=f"median of 30; startup {client.startup:.2f} s "
            "(library, features.h5, plate PNG)"),
        row(STAGE, f"sprite tile PNG encode (PyAV), {crop.shape[1]}×{crop.shape[0]} RGBA crop; {what}",
            f"{1e3 * t_encode:.2f} ms", f"{1e3 * t_imsave:.2f} ms (matplotlib imsave to memory)",
            f"{t_imsave / t_encode:.1f}×", notes=f"median of 30; a first GET /sprite/<i>.png round trip "
            f"(encode + HTTP) takes {1e3 * t_sprite:.2f} ms, median of 30 distinct samples"),
        row(STAGE, f"Train now: POST /api/train; {what}", f"{t_train:.2f} s",
            f"{t_direct:.2f} s (project.learn.train called directly)", f"{t_train / t_direct:.2f}× the direct call",
            notes="median of 3, interleaved with the direct calls; the app trains on the library and "
                  "features it holds, the direct call reads them from disk first"),
    ]

