"""Serve an exported player bundle (:mod:`videosprites.render.player_bundle`)
on 127.0.0.1 for ``vsprite play``."""
from __future__ import annotations

import functools
import http.server
import threading
from http import HTTPStatus
from pathlib import Path

from ..errors import ParameterError
from ._http import HOST, IDLE_TIMEOUT_S, LocalServer, host_problem


def serve(folder: str | Path, *, port: int = 0) -> LocalServer:
    """Serve ``folder`` on 127.0.0.1 (``port`` 0 picks a free one) in a daemon
    thread, answering only requests whose Host (and Origin, if any) is
    127.0.0.1 or localhost at that port; the caller reads
    ``server.server_address`` and calls ``shutdown()``."""
    handler = functools.partial(_QuietHandler, directory=str(folder))
    try:
        server = LocalServer((HOST, port), handler)
    except OSError as exc:
        raise ParameterError(f"cannot listen on {HOST}:{port} ({exc.strerror}); pick another "
                             "--port or 0 for any free one") from None
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    timeout = IDLE_TIMEOUT_S

    def parse_request(self) -> bool:
        """The request line and headers, refused with 403 unless Host is ours (a
        DNS-rebinding page must not read the user's sprites and plate)."""
        if not super().parse_request():
            return False
        problem = host_problem(self.headers, self.server.server_address[1])
        if problem:
            self.send_error(HTTPStatus.FORBIDDEN, problem)
            return False
        return True

    def send_head(self):
        """The file's headers, or 404 for a path the OS refuses (a NUL byte)."""
        try:
            return super().send_head()
        except ValueError:
            self.send_error(HTTPStatus.NOT_FOUND, "no such file")
            return None

    def log_message(self, format, *args):  # the CLI prints the URL; no request log
        pass
