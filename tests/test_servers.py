"""Hostile requests to both local servers (issue 10): the labeller and the
player of ``vsprite play``. Foreign Host or Origin, a missing token, crafted
paths and bodies, clients that hang up, floods of connections: each gets a
refusal (or is dropped) without a traceback, without a thread per idle socket,
and without losing or adding a label."""
from __future__ import annotations

import http.client
import json
import logging
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

import hostile
from waits import wait_until
from videosprites.web import _http
from videosprites.web.labeller import TOKEN_HEADER, LabelServer
from videosprites.project.control import export_project
from videosprites.web.player import serve


@pytest.fixture(scope="module")
def labeller(tmp_path_factory):
    folder = hostile.project_copy(tmp_path_factory.mktemp("srv") / "P")
    server = LabelServer(folder, port=0)
    thread = threading.Thread(target=server.serve_forever, args=(0.05,), daemon=True)
    thread.start()
    yield server
    server.shutdown()
    server.server_close()


@pytest.fixture(scope="module")
def player(tmp_path_factory):
    folder = hostile.project_copy(tmp_path_factory.mktemp("play") / "P")
    index = export_project(folder)
    server = serve(index.parent, port=0)
    yield server
    server.shutdown()
    server.server_close()


def request(server, method, path, body=None, headers=None) -> tuple[int, bytes]:
    port = server.server_address[1]
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    try:
        conn.request(method, path, body=body, headers=headers or {})
        reply = conn.getresponse()
        return reply.status, reply.read()
    finally:
        conn.close()


def good_post(server) -> dict:
    """The headers our own page sends with a POST."""
    return {"Content-Type": "application/json", TOKEN_HEADER: server.token}


def human_labels(server) -> int:
    counts = json.loads(request(server, "GET", "/api/state")[1])["counts"]["human"]
    return counts["0"] + counts["1"]


def test_the_page_carries_a_fresh_token(labeller, tmp_path):
    status, page = request(labeller, "GET", "/")
    assert status == 200 and f'content="{labeller.token}"'.encode() in page
    assert len(labeller.token) >= 24
    other = LabelServer(labeller.session.folder, port=0)
    try:
        assert other.token != labeller.token  # made at each launch
    finally:
        other.server_close()


REFUSED_POSTS = {  # name → (headers, expected status)
    "no token": ({"Content-Type": "application/json"}, 403),
    "wrong token": ({"Content-Type": "application/json", TOKEN_HEADER: "guess"}, 403),
    "empty token": ({"Content-Type": "application/json", TOKEN_HEADER: ""}, 403),
    "foreign origin": ({"Origin": "http://evil.example"}, 403),
    "null origin": ({"Origin": "null"}, 403),
    "origin on another port": ({"Origin": "http://127.0.0.1:1"}, 403),
    "https origin": ({"Origin": "https://127.0.0.1"}, 403),
    "foreign host": ({"Host": "evil.example"}, 403),
    "rebinding host with our port": ({"Host": "attacker.test:{port}"}, 403),
    "no host": ({"Host": ""}, 403),
    "form post": ({"Content-Type": "application/x-www-form-urlencoded"}, 415),
    "text post": ({"Content-Type": "text/plain"}, 415),
}


@pytest.mark.parametrize("name", REFUSED_POSTS, ids=str)
@pytest.mark.parametrize("path", ["/api/label", "/api/train", "/api/undo"], ids=str)
def test_posts_without_our_token_host_or_origin_are_refused(labeller, name, path):
    headers, status = REFUSED_POSTS[name]
    port = labeller.server_address[1]
    sent = {**good_post(labeller), **{k: v.replace("{port}", str(port)) for k, v in headers.items()}}
    if name == "no token":
        del sent[TOKEN_HEADER]
    before = human_labels(labeller)
    got, body = request(labeller, "POST", path, b'{"i": 3, "j": 40, "label": 1}', sent)
    assert got == status, (got, body)
    assert json.loads(body)["error"]
    assert human_labels(labeller) == before


CRAFTED_GETS = ["/sprite/%C2%B2.png", "/sprite/%D9%A3.png", "/sprite/" + "9" * 5000 + ".png",
                "/sprite/-1.png", "/sprite/1e3.png", "/sprite/%00.png", "/../../etc/passwd",
                "/static/../labels.jsonl", "/%2e%2e/labels.jsonl", "/api/state?x=" + "a" * 8000,
                "/sprite/" + "%" * 50 + ".png", "/out/../sprites.h5", "//etc/passwd", "/sprite/.png"]


@pytest.mark.parametrize("path", CRAFTED_GETS, ids=lambda p: p[:40])
def test_crafted_paths_get_a_json_refusal(labeller, path, caplog):
    caplog.set_level(logging.DEBUG)
    status, body = request(labeller, "GET", path)
    if path.startswith("/api/state"):
        assert status == 200  # a query string is ignored
        return
    assert status == 404, (status, body)
    assert json.loads(body)["error"]


CRAFTED_BODIES = {
    "5000-digit integer": b'{"i": ' + b"9" * 5000 + b', "j": 3, "label": 1}',
    "nested arrays 60 KB": b"[" * 30_000 + b"]" * 30_000,
    "nested objects": b'{"a":' * 10_000 + b"1" + b"}" * 10_000,
    "invalid UTF-8": b'{"i": "\xff\xfe"}',
    "NaN": b'{"i": NaN, "j": 3, "label": 1}',
    "huge float": b'{"i": 1e400, "j": 3, "label": 1}',
    "array": b"[1, 2, 3]",
    "string": b'"hello"',
    "bool label": b'{"i": 3, "j": 40, "label": true}',
    "float label": b'{"i": 3, "j": 40, "label": 1.0}',
    "truncated": b'{"i": 3, "j": 4',
}


@pytest.mark.parametrize("name", CRAFTED_BODIES, ids=str)
def test_crafted_bodies_get_400_and_store_nothing(labeller, name):
    before = human_labels(labeller)
    status, body = request(labeller, "POST", "/api/label", CRAFTED_BODIES[name], good_post(labeller))
    assert status == 400, (status, body)
    assert json.loads(body)["error"]
    assert human_labels(labeller) == before


def test_client_disconnects_print_nothing(labeller, capfd):
    port, served = labeller.server_address[1], labeller.served
    for payload in (b"POST /api/label HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nContent-Length: 500\r\n"
                    b"Content-Type: application/json\r\n\r\n{\"i\": 1" % port,
                    b"GET /plate.png HTTP/1.1\r\nHost: 127.0.0.1:%d\r\n\r\n" % port, b"GARBAGE\r\n\r\n",
                    b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03" + b"\0" * 40):  # a TLS hello
        s = socket.create_connection(("127.0.0.1", port))
        s.sendall(payload)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\0\0\0\0\0\0\0")  # reset on close
        s.close()
    wait_until(lambda: labeller.served >= served + 4, 20, "the server to finish the 4 hung-up connections")
    assert request(labeller, "GET", "/api/state")[0] == 200  # still serving
    out, err = capfd.readouterr()
    assert "Traceback" not in err and "Traceback" not in out, err


def test_200_concurrent_posts_are_all_answered(labeller):
    def post(_):
        try:
            return request(labeller, "POST", "/api/skip", b"{}", good_post(labeller))[0]
        except OSError as exc:
            return type(exc).__name__
    with ThreadPoolExecutor(200) as pool:
        got = list(pool.map(post, range(200)))
    assert got.count(200) == 200, {g: got.count(g) for g in set(got)}


def test_idle_sockets_do_not_each_get_a_thread(labeller):
    base = threading.active_count()
    port = labeller.server_address[1]
    socks = [socket.create_connection(("127.0.0.1", port)) for _ in range(300)]
    try:  # the server takes connections until every slot is held, then they wait in the queue
        wait_until(lambda: labeller.handling >= _http.MAX_CONNECTIONS, 20, "every connection slot to be taken")
        assert labeller.handling == _http.MAX_CONNECTIONS
        assert threading.active_count() - base <= _http.MAX_CONNECTIONS + 2
    finally:
        for s in socks:
            s.close()
    wait_until(lambda: labeller.handling == 0, 30, "the closed connections to be let go")
    assert request(labeller, "GET", "/api/state")[0] == 200


PLAYER_REFUSED = {"foreign host": {"Host": "evil.example"}, "rebinding host": {"Host": "attacker.test:{port}"},
                  "no host": {"Host": ""}, "foreign origin": {"Origin": "http://evil.example"}}


@pytest.mark.parametrize("name", PLAYER_REFUSED, ids=str)
@pytest.mark.parametrize("path", ["/index.html", "/vsprite-data.js", "/plate.png", "/atlas.png"], ids=str)
def test_the_player_answers_only_its_own_host(player, name, path):
    port = player.server_address[1]
    headers = {k: v.replace("{port}", str(port)) for k, v in PLAYER_REFUSED[name].items()}
    status, body = request(player, "GET", path, headers=headers)
    assert status == 403 and b"VSPRITE_DATA" not in body and b"PNG" not in body[:8]
    assert request(player, "GET", path)[0] == 200  # http.client sends Host 127.0.0.1:port


def test_the_player_survives_crafted_requests(player, capfd):
    for path in ("/%C2%B2", "/../../etc/passwd", "/" + "a" * 9000, "/%00"):
        status, _ = request(player, "GET", path)
        assert status in (400, 403, 404, 414)
    assert request(player, "GET", "/index.html")[0] == 200
    assert "Traceback" not in capfd.readouterr().err
