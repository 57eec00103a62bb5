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

import json
import logging
import secrets
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler
from pathlib import Path
from urllib.parse import unquote, urlsplit

import numpy as np

from ..errors import ParameterError, VideoSpritesError
from ._http import HOST, IDLE_TIMEOUT_S, LocalServer, host_problem
from .label_session import LabelSession

STATIC = Path(__file__).resolve().parent / "static"
#: The only files served from ``static/``, with their content types.
STATIC_FILES = {"label.html": "text/html; charset=utf-8", "label.js": "text/javascript; charset=utf-8",
                "label.css": "text/css; charset=utf-8"}
MAX_BODY = 1 << 16
#: Header carrying the per-launch token on every POST (the page has it in a <meta>).
TOKEN_HEADER = "X-Vsprite-Token"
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
