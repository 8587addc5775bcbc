"""The live viewer's web server: one page and its frames, on 127.0.0.1 only.

Routes: ``/`` the page (``page.html``), ``/info`` the lens and the starting settings (JSON),
``/frame.png?tx=..&ty=..&fstop=..&blades=..&coating=..&exposure=..`` a frame
(:mod:`.frames`), with its times and exposure in ``X-Flaregen-*`` headers. Every request has
its own thread (standard library ``ThreadingHTTPServer``), so a slow frame holds up no
other request; frames render one at a time. A refused parameter answers 400 with the
one-line reason (the page shows it), a failure 500; a browser that goes away mid-frame is
logged in one line; the server keeps serving through all of them until Ctrl-C.
"""

from __future__ import annotations

import errno
import json
import math
import sys
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import urlsplit

from ..errors import FlaregenError, OptionError
from .frames import FrameMaker, parse_query

__all__ = ["HOST", "ViewerServer", "bind"]

HOST = "127.0.0.1"


def _page() -> bytes:
    return resources.files("flaregen.viewer").joinpath("page.html").read_bytes()


class ViewerServer(ThreadingHTTPServer):
    """The HTTP server of one viewer: its page, and once :meth:`ready`, its frame maker and
    start-up info (before that, requests other than the page answer 503)."""

    daemon_threads = True

    def __init__(self, port: int, log=None):
        self.maker: FrameMaker | None = None
        self.info: dict | None = None
        self.page = _page()
        self.log = log or (lambda text: print(f"flaregen view: {text}", file=sys.stderr))
        super().__init__((HOST, port), _Handler)

    def ready(self, maker: FrameMaker, info: dict) -> None:
        self.maker, self.info = maker, info

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.server_address[1]}/"


def bind(port: int, log=None) -> ViewerServer:
    """A server listening on 127.0.0.1:``port`` (0: any free port); OptionError if the port
    is taken or cannot be used."""
    if not (isinstance(port, int) and 0 <= port <= 65535):
        raise OptionError(f"--port must be 0..65535, got {port!r}")
    try:
        return ViewerServer(port, log)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise OptionError(f"port {port} on {HOST} is in use (another viewer or server?); "
                              "give another with --port, or --port 0 for any free one") from None
        raise OptionError(f"cannot serve on {HOST}:{port}: {exc.strerror or exc}") from None


class _Handler(BaseHTTPRequestHandler):
    server: ViewerServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format, *args):
        pass  # one line per frame would drown the messages that matter

    def do_GET(self):
        url = urlsplit(self.path)
        try:
            if url.path in ("/", "/index.html"):
                self._send(200, "text/html; charset=utf-8", self.server.page)
            elif url.path in ("/info", "/frame.png") and self.server.maker is None:
                self._send(503, "text/plain; charset=utf-8", b"the viewer is preparing its "
                           b"first frame; try again in a moment\n")
            elif url.path == "/info":
                self._send(200, "application/json", json.dumps(self.server.info).encode())
            elif url.path == "/frame.png":
                self._frame(url.query)
            else:
                self._send(404, "text/plain; charset=utf-8", b"no such page\n")
        except (BrokenPipeError, ConnectionResetError):
            self.server.log(f"the browser closed the connection before {url.path} was sent; "
                            "still serving")

    def _frame(self, query: str) -> None:
        try:
            frame = self.server.maker.render(parse_query(query))
        except FlaregenError as exc:
            self.server.log(f"refused a frame: {exc}")
            self._send(400, "text/plain; charset=utf-8", f"{exc}\n".encode())
            return
        except Exception as exc:  # a bug must not take the server down: say it, go on
            self.server.log(f"a frame failed: {type(exc).__name__}: {exc}")
            self._send(500, "text/plain; charset=utf-8",
                       f"the frame failed: {type(exc).__name__}: {exc}\n".encode())
            return
        headers = {"X-Flaregen-Render-Ms": f"{frame.render_ms:.1f}",
                   "X-Flaregen-Native-Ms": f"{frame.native_ms:.1f}",
                   "X-Flaregen-Total-Ms": f"{frame.total_ms:.1f}",
                   "X-Flaregen-Exposure": f"{frame.exposure:.4f}"
                   if math.isfinite(frame.exposure) else "0"}
        self._send(200, "image/png", frame.png, headers)

    def _send(self, status: int, kind: str, body: bytes, headers: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for key, value in (headers or {}).items():
            self.send_header(key, value)
        self.end_headers()
        self.wfile.write(body)
