"""The labelling web app behind ``vsprite label DIR`` (§2 of the paper: a person
corrects the transitions a rough estimator, later the classifier, is least sure of).

A stdlib :class:`http.server.ThreadingHTTPServer` bound to 127.0.0.1 only serves
the page in ``static/`` and a small JSON API:

========================  ==============================================================
``GET  /api/state``       label counts by class and source, current pair, ``can_undo``
``GET  /api/next``        the pair to label now (chosen by active learning)
``POST /api/label``       ``{"i", "j", "label"}``: appended and fsynced before the reply
``POST /api/undo``        undo the last human label; its pair is shown again
``POST /api/skip``        leave the current pair unlabelled for this session
``POST /api/train``       retrain the classifier (``project.learn.train``); the state gains its report
``GET  /sprite/<i>.png``  sample i's RGBA crop
``GET  /plate.png``       the background plate
``GET  /out/roc.png``     the ROC curve written by training
========================  ==============================================================

Every POST replies with the new state (as ``/api/state``, with the next pair).
Refusals are JSON ``{"error": message}``: 400 malformed request, 404 unknown path
(static files come from a whitelist only), 403 a Host other than 127.0.0.1 or
localhost (DNS rebinding), a foreign Origin, or a POST without the token this
launch embedded in the page (``X-Vsprite-Token``; no other local process or
page can label or train), 415 a POST not sent as JSON (cross-site forms), 405
other methods, 409 training refused (too few labels), 500 a label that could not
be written. Connections are bounded and quiet (:mod:`._http`). State lives in ``labels.jsonl``, so restarting the app resumes where
it stopped. Features come from the file ``vsprite train`` reads
(``similarity.source.feature_source``): ``features.h5``, or in a large library
``candidates.h5``, whose candidate transitions are then the ones proposed.
Positions are screen coordinates (x, y), y down, in source pixels.
"""
from __future__ import annotations

import functools
import json
import logging
import secrets
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler
from pathlib import Path
from urllib.parse import unquote, urlsplit

import numpy as np

from .. import _store
from ..errors import ParameterError, VideoSpritesError
from ..project.learn import train
from ..similarity.active import classifier_scores, propose_from, rough_scores
from ..similarity.labels import SOURCES, LabelStore
from ..similarity.metric import TransitionClassifier
from ..similarity.source import feature_source
from ..library import SpriteLibrary
from ._http import HOST, IDLE_TIMEOUT_S, LocalServer, host_problem
from .preview import png_bytes, preview_loop

STATIC = Path(__file__).resolve().parent / "static"
#: The only files served from ``static/``, with their content types.
STATIC_FILES = {"label.html": "text/html; charset=utf-8", "label.js": "text/javascript; charset=utf-8",
                "label.css": "text/css; charset=utf-8"}
MAX_BODY = 1 << 16
#: Header carrying the per-launch token on every POST (the page has it in a <meta>).
TOKEN_HEADER = "X-Vsprite-Token"
#: Pairs proposed per round of active learning.
PROPOSALS = 10
_log = logging.getLogger(__name__)


class RequestError(Exception):
    """A request the server refuses; becomes ``status`` with ``{"error": message}``."""

    def __init__(self, message: str, status: HTTPStatus = HTTPStatus.BAD_REQUEST):
        super().__init__(message)
        self.status = status


def parse_label(body: dict, has_next: np.ndarray) -> tuple[int, int, int]:
    """Validate a label request ``{"i", "j", "label"}``; RequestError on any fault.

    Parameters
    ----------
    body : the request's JSON object.
    has_next : (N,) bool ndarray
        ``SpriteLibrary.has_next()``; i→j must be a candidate transition (i has a
        natural successor, j a natural predecessor, j ≠ i+1).
    """
    names = ("i", "j", "label")
    missing = [k for k in names if k not in body]
    if missing:
        raise RequestError(f"missing field(s) {', '.join(missing)}: send JSON {{\"i\", \"j\", \"label\"}}")
    i, j, label = (body[k] for k in names)
    if any(type(v) is not int for v in (i, j, label)):
        raise RequestError(f"i, j and label must be integers, got {body!r}")
    n = has_next.size
    for name, v in (("i", i), ("j", j)):
        if not 0 <= v < n:
            raise RequestError(f"{name}={v} is out of range: samples are 0..{n - 1}")
    if label not in (0, 1):
        raise RequestError(f"label must be 0 (unacceptable) or 1 (acceptable), got {label}")
    if not (has_next[i] and j > 0 and has_next[j - 1] and j != i + 1):
        raise RequestError(f"{i}→{j} is not a candidate transition: i needs a natural successor, "
                           "j a natural predecessor, and j ≠ i+1")
    return i, j, label


class _Handler(BaseHTTPRequestHandler):
    """Routes requests to the :class:`LabelSession` held by the server."""

    protocol_version = "HTTP/1.1"
    server_version = "vsprite-label"
    disable_nagle_algorithm = True  # headers and body go out at once, not 40 ms apart
    timeout = IDLE_TIMEOUT_S  # an idle connection is closed, freeing its thread
    server: "LabelServer"

    def _handle(self) -> None:
        self._reply(*self._outcome(self.command))

    do_GET = do_POST = do_PUT = do_DELETE = do_PATCH = _handle

    def _outcome(self, method: str) -> tuple[HTTPStatus, str, bytes]:
        """(status, content type, body) of this request; every refusal is JSON."""
        try:
            self._check_request(method)
            return self._route(method, unquote(urlsplit(self.path).path))
        except RequestError as exc:
            return _error(exc.status, str(exc))
        except VideoSpritesError as exc:  # e.g. too few labels to train: the user can fix it
            return _error(HTTPStatus.CONFLICT, str(exc))
        except OSError as exc:  # the label was NOT stored
            _log.warning("request %s failed: %s", self.path, exc)
            return _error(HTTPStatus.INTERNAL_SERVER_ERROR, f"{exc.strerror or exc}: nothing was stored")
        except Exception as exc:  # a bug must not print a traceback on the user's console
            _log.debug("request %s failed", self.path, exc_info=True)
            return _error(HTTPStatus.INTERNAL_SERVER_ERROR, f"internal error ({type(exc).__name__})")

    def _check_request(self, method: str) -> None:
        """Refuse other methods, other Host names (a DNS-rebinding guard), other
        Origins, POSTs without this launch's token (so no other local process or
        page can label or train) and non-JSON POSTs."""
        if method not in ("GET", "POST"):
            raise RequestError(f"method {method} is not allowed: use GET or POST",
                               HTTPStatus.METHOD_NOT_ALLOWED)
        problem = host_problem(self.headers, self.server.server_address[1])
        if problem:
            raise RequestError(problem, HTTPStatus.FORBIDDEN)
        if method == "POST" and not secrets.compare_digest(
                (self.headers.get(TOKEN_HEADER) or "").encode(), self.server.token.encode()):
            raise RequestError(f"POSTs need the {TOKEN_HEADER} header of the page served at launch",
                               HTTPStatus.FORBIDDEN)
        ctype = (self.headers.get("Content-Type") or "").split(";")[0].strip()
        if method == "POST" and ctype != "application/json":
            raise RequestError("POST bodies must be sent as Content-Type: application/json",
                               HTTPStatus.UNSUPPORTED_MEDIA_TYPE)

    def _reply(self, status: HTTPStatus, ctype: str, body: bytes) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        if status >= 400:  # a refused request's body may be unread: do not reuse the connection
            self.send_header("Connection", "close")
            self.close_connection = True
        self.end_headers()
        self.wfile.write(body)

    def _route(self, method: str, path: str) -> tuple[HTTPStatus, str, bytes]:
        session = self.server.session
        if method == "POST":
            return _ok_json(self._post(session, path))
        if path.startswith("/api/"):
            gets = {"/api/state": session.state, "/api/next": session.next_pair}
            if path not in gets:
                raise self._unknown(path)
            return _ok_json(gets[path]())
        return HTTPStatus.OK, *self._file(session, path)

    def _post(self, session: "LabelSession", path: str) -> dict:
        actions = {"/api/label": lambda b: session.label(*parse_label(b, session.has_next)),
                   "/api/undo": lambda b: session.undo(), "/api/skip": lambda b: session.skip(),
                   "/api/train": lambda b: session.train()}
        if path not in actions:
            raise self._unknown(path)
        return actions[path](self._body())

    def _file(self, session: "LabelSession", path: str) -> tuple[str, bytes]:
        name = "label.html" if path in ("/", "/index.html") else path.removeprefix("/static/")
        if name == "label.html":
            return STATIC_FILES[name], self.server.page
        if name in STATIC_FILES:
            return STATIC_FILES[name], (STATIC / name).read_bytes()
        if path == "/plate.png":
            return "image/png", session.plate_png
        if path == "/out/roc.png" and session.roc_path.is_file():
            return "image/png", session.roc_path.read_bytes()
        index = path.removeprefix("/sprite/").removesuffix(".png")
        if path.startswith("/sprite/") and path.endswith(".png") and index.isascii() \
                and index.isdigit() and len(index) < 10 and int(index) < session.n:
            return "image/png", session.sprite_png(int(index))
        raise self._unknown(path)

    def _unknown(self, path: str) -> RequestError:
        return RequestError(f"no such resource {path!r}", HTTPStatus.NOT_FOUND)

    def _body(self) -> dict:
        """The request's JSON object ({} for an empty body)."""
        try:
            length = int(self.headers.get("Content-Length") or 0)
        except ValueError:
            raise RequestError("Content-Length is not a number") from None
        if not 0 <= length <= MAX_BODY:
            raise RequestError(f"request body must be 0..{MAX_BODY} bytes, got {length}")
        raw = self.rfile.read(length)
        if not raw.strip():
            return {}
        try:
            body = json.loads(raw)
        except (ValueError, RecursionError) as exc:  # bad JSON or UTF-8, a huge integer, deep nesting
            raise RequestError(f"request body is not valid JSON ({str(exc)[:80]})") from None
        if not isinstance(body, dict):
            raise RequestError("request body must be a JSON object")
        return body

    def log_message(self, format: str, *args) -> None:  # the library never prints
        _log.debug("%s " + format, self.address_string(), *args)


def _json_bytes(obj) -> bytes:
    return json.dumps(obj).encode()


def _ok_json(obj) -> tuple[HTTPStatus, str, bytes]:
    return HTTPStatus.OK, "application/json", _json_bytes(obj)


def _error(status: HTTPStatus, message: str) -> tuple[HTTPStatus, str, bytes]:
    return status, "application/json", _json_bytes({"error": message})


class LabelServer(LocalServer):
    """The labelling server for one project folder, on 127.0.0.1 only
    (:class:`._http.LocalServer`); ``token`` is made at each launch and embedded
    in the page, which sends it with every POST.

    Examples
    --------
    >>> server = LabelServer("demo", port=0)  # doctest: +SKIP
    >>> server.url, server.serve_forever()  # doctest: +SKIP
    """

    def __init__(self, folder: str | Path, *, port: int = 8765, seed: int = 0):
        if not 0 <= port <= 65535:
            raise ParameterError(f"--port must be 0..65535 (0 = any free port), got {port}")
        self.session = LabelSession(folder, seed=seed)
        self.token = secrets.token_urlsafe(24)
        self.page = (STATIC / "label.html").read_bytes().replace(
            b'<meta charset="utf-8">', b'<meta charset="utf-8">\n<meta name="vsprite-token" content="'
            + self.token.encode() + b'">', 1)
        try:
            super().__init__((HOST, port), _Handler)
        except OSError as exc:
            raise ParameterError(f"cannot listen on {HOST}:{port} ({exc.strerror}); "
                                 "pick another --port or 0 for any free one") from None

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.server_address[1]}/"


class LabelSession:
    """What the labelling app knows: the library, the label file, the queue of
    proposed pairs and the pair on screen. Every method holds one lock, so the
    threaded server sees a consistent state; every label is on disk (fsynced)
    before the method returns."""

    def __init__(self, folder: str | Path, *, seed: int = 0):
        self.folder = Path(folder)
        self.lib = SpriteLibrary.load(self.folder / "sprites.h5", stack=False)
        self.pairs = feature_source(self.folder, self.lib)   # features.h5 or candidates.h5, as train
        self.store = LabelStore(self.folder / "labels.jsonl", n=self.lib.n)
        self.roc_path = self.folder / "out" / "roc.png"
        self.plate_png = png_bytes(self.lib.background)
        self.sprite_png = functools.lru_cache(maxsize=4096)(lambda i: png_bytes(self.lib.crop(i)))
        self.has_next = self.lib.has_next()
        self._rng = np.random.default_rng(seed)
        self._lock = threading.RLock()
        self._queue: list[tuple[int, int]] = []
        self._skipped: set[tuple[int, int]] = set()
        self._current: tuple[int, int] | None = None
        self._labels_key: tuple[int, int] | None = None
        self._clf, self._report = _load_metric(self.folder / "metric.json")

    @property
    def n(self) -> int:
        return self.lib.n

    def state(self) -> dict:
        """Label counts ``{source: {"0", "1"}}`` and ``by_class``, the pair on screen,
        ``can_undo`` and the last training report."""
        with self._lock:
            labels = self._labels()
            counts = {s: {"0": 0, "1": 0} for s in SOURCES} | labels.counts()
            by_class = {str(c): int(np.sum(labels.label == c)) for c in (0, 1)}
            return {"n": self.n, "fps": self.lib.fps, "counts": counts, "by_class": by_class,
                    "pair": None if self._current is None else self.pair_view(*self._current),
                    "can_undo": bool(np.any(labels.source == "human")), "report": self._report}

    def next_pair(self) -> dict:
        """The state with a pair to label chosen when none is on screen."""
        with self._lock:
            if self._current is None:
                self._current = self._pick()
            return self.state()

    def label(self, i: int, j: int, label: int) -> dict:
        """Store a human label (fsynced before returning), then move on."""
        with self._lock:
            self.store.append(i, j, label, "human")
            if self._current == (i, j):
                self._current = None
            return self.next_pair()

    def undo(self) -> dict:
        """Withdraw the last human label and show its pair again."""
        with self._lock:
            pair = self.store.undo()
            if pair is not None:
                if self._current is not None:
                    self._queue.insert(0, self._current)
                self._current = pair
            return self.next_pair()

    def skip(self) -> dict:
        """Leave the pair on screen unlabelled (until the app restarts)."""
        with self._lock:
            if self._current is not None:
                self._skipped.add(self._current)
                self._current = None
            return self.next_pair()

    def train(self) -> dict:
        """Retrain the classifier on all labels; new proposals come from it."""
        with self._lock:
            train(self.folder, quiet=True)
            self._clf, self._report = _load_metric(self.folder / "metric.json")
            self._queue.clear()
            return self.next_pair()

    def pair_view(self, i: int, j: int) -> dict:
        """What the page draws for transition i→j: the tiles (i, j−1) over (i+1, j),
        the machine's guess and the preview loop (:func:`preview.preview_loop`)."""
        tiles = [[self._tile(name, s) for name, s in row] for row in
                 ((("i", i), ("j−1", j - 1)), (("i+1", i + 1), ("j", j)))]
        return {"i": i, "j": j, "tiles": tiles, "guess": self.guess(i, j),
                "preview": preview_loop(self.lib, self.has_next, i, j)}

    def _tile(self, name: str, sample: int) -> dict:
        h, w = (int(v) for v in self.lib.crop_shapes[sample])
        return {"name": name, "sample": sample, "frame": int(self.lib.frame[sample]), "w": w, "h": h}

    def guess(self, i: int, j: int) -> dict:
        """What the machine thinks of transition i→j, for the person to correct:
        ``{"by", "label", "estimate"}`` with label 1, 0 or None (the rough
        estimator unsure) and ``estimate`` the label the rough estimator stored
        for the pair (None where it stored none); a person's label overrides it."""
        ii, jj = np.array([i]), np.array([j])
        labels = self._labels()
        mine = (labels.i == i) & (labels.j == j) & (labels.source == "estimate")
        stored = int(labels.label[mine][-1]) if mine.any() else None
        if self._clf is not None:
            score = classifier_scores(self.pairs, self._clf, ii, jj)[0]
            return {"by": "classifier", "label": int(score >= self._clf.threshold), "estimate": stored}
        s = rough_scores(self.pairs, ii, jj)[0]
        return {"by": "rough estimator", "estimate": stored,
                "label": 1 if s <= 1 else 0 if s >= self.pairs.rough.reject else None}

    def _labels(self):
        """``store.read()``, parsed again only when the file changed (size or mtime)."""
        try:
            st = self.store.path.stat()
            key = (st.st_size, st.st_mtime_ns)
        except FileNotFoundError:
            key = None
        if key is None or key != self._labels_key:
            self._labels_key, self._labels_cache = key, self.store.read()
        return self._labels_cache

    def _pick(self) -> tuple[int, int] | None:
        """The next proposed pair no person (or ground truth) labelled and nobody
        skipped — pairs only the rough estimator labelled stay open, so a person
        can correct it; refills the queue once."""
        labels = self._labels()
        settled = labels.source != "estimate"
        done = set(zip(labels.i[settled].tolist(), labels.j[settled].tolist())) | self._skipped
        for refill in (False, True):
            if refill:
                self._queue = self._propose(labels)
            while self._queue:
                pair = self._queue.pop(0)
                if pair not in done:
                    return pair
        return None

    def _propose(self, labels) -> list[tuple[int, int]]:
        """Active learning (§2): the candidates (in a candidates-only project, those
        of ``candidates.h5``) the classifier (before any, the rough estimator) is
        least sure of, skipped ones left out."""
        pairs = propose_from(self.pairs, labels, self._clf, k=PROPOSALS + len(self._skipped), rng=self._rng)
        return [p for p in map(tuple, pairs.tolist()) if p not in self._skipped]


def _load_metric(path: Path) -> tuple[object | None, dict | None]:
    """(classifier, training report) from ``metric.json``, or (None, None) before
    training. A damaged file only means no classifier: labelling goes on and the
    next training rewrites it. The report (coverage of the graph) is given only
    while the SHA-256 of ``transitions.h5`` recorded in it matches the file beside it."""
    if not path.is_file():
        return None, None
    try:
        doc = _store.read_json(path)
        clf = TransitionClassifier.from_json(doc)
    except (VideoSpritesError, AttributeError):
        _log.warning("%s is unreadable; proposing from the rough estimator until retrained", path)
        return None, None
    graph = path.parent / "transitions.h5"
    recorded = (doc.get("inputs") or {}).get("transitions.h5") if isinstance(doc, dict) else None
    if not graph.is_file() or recorded != _store.sha256_file(graph):
        _log.warning("%s does not describe the transitions.h5 beside it (a train was interrupted, or "
                     "the file was replaced); its report is not shown until retrained", path)
        return clf, None
    return clf, doc.get("report")
