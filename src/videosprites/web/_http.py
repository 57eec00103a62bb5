"""What both local servers (the labeller and ``vsprite play``) share: bound to
127.0.0.1, a bounded number of connection threads and a deep listen queue, idle
connections closed, a Host check against DNS rebinding, an Origin check, and
no traceback on the console for crafted requests or clients that hang up."""
from __future__ import annotations

import logging
import threading
from http.server import ThreadingHTTPServer

HOST = "127.0.0.1"
#: Connections served at once; later ones wait in the listen queue.
MAX_CONNECTIONS = 32
#: Pending connections the kernel keeps for us (socketserver's default is 5).
BACKLOG = 512
#: Seconds a connection may stay silent before it is closed.
IDLE_TIMEOUT_S = 10.0
#: Seconds a new connection waits for a free thread before it is dropped.
SLOT_WAIT_S = 30.0
_log = logging.getLogger(__name__)


def allowed_hosts(port: int) -> tuple[str, ...]:
    """The Host (and Origin host) values a page served on ``port`` may send."""
    return (f"{HOST}:{port}", f"localhost:{port}")


def origin_ok(origin: str | None, port: int) -> bool:
    """No Origin (a same-origin GET, curl) or one of our own."""
    return origin is None or origin in tuple(f"http://{h}" for h in allowed_hosts(port))


def host_problem(headers, port: int) -> str | None:
    """Why a request's Host/Origin headers are refused, or None when they are ours."""
    if headers.get("Host") not in allowed_hosts(port):
        return f"Host must be {HOST}:{port} or localhost:{port}"
    if not origin_ok(headers.get("Origin"), port):
        return f"requests from origin {headers.get('Origin')!r} are refused"
    return None


class LocalServer(ThreadingHTTPServer):
    """A ThreadingHTTPServer on 127.0.0.1 with at most :data:`MAX_CONNECTIONS`
    handler threads, a :data:`BACKLOG`-deep listen queue and quiet errors."""

    daemon_threads = True
    request_queue_size = BACKLOG

    def __init__(self, address, handler):
        self._slots = threading.BoundedSemaphore(MAX_CONNECTIONS)
        self._count_lock = threading.Lock()
        self._handling = self._served = 0
        super().__init__(address, handler)

    @property
    def handling(self) -> int:
        """Connections being served now (handler threads alive), 0 … :data:`MAX_CONNECTIONS`."""
        return self._handling

    @property
    def served(self) -> int:
        """Connections served to their end since the server started."""
        return self._served

    def _count(self, step: int) -> None:
        """A connection starts (+1) or ends (−1)."""
        with self._count_lock:
            self._handling += step
            if step < 0:
                self._served += 1

    def process_request(self, request, client_address):
        if not self._slots.acquire(timeout=SLOT_WAIT_S):
            self.shutdown_request(request)
            return
        self._count(1)
        try:
            super().process_request(request, client_address)
        except Exception:  # the thread did not start: give its slot back
            self._count(-1)
            self._slots.release()
            raise

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._count(-1)
            self._slots.release()

    def handle_error(self, request, client_address) -> None:
        """A client that hung up or sent garbage: logged at debug level, not printed."""
        _log.debug("request from %s failed", client_address, exc_info=True)
