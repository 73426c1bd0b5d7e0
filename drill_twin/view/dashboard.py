"""The dashboard's HTTP server: the self-contained page and its live stream (no rclpy).

``GET /`` the page (``assets/index.html``, with ``app.js`` and ``style.css`` beside it:
every asset ships in the package, nothing is fetched from elsewhere); ``GET /events``
a Server-Sent-Events stream of :meth:`TwinView.snapshot` deltas, ``rate_hz`` a second
while anything changes, once a second while nothing does (``?ns=/rig1`` picks a twin); ``GET /state.json`` one full snapshot; ``GET /healthz``.
``HEAD`` answers as ``GET`` without the body. Read-only: every other method is refused (405).

Hardening: every answer carries ``X-Content-Type-Options: nosniff``,
``Content-Security-Policy: default-src 'self'; frame-ancestors 'none'`` and
``Referrer-Policy: no-referrer``; a request whose ``Host`` header names neither the bound
address nor (for a loopback or wildcard bind) ``localhost`` / this machine is refused with
403 (a DNS-rebinding page cannot read the stream); a client that goes away mid-answer ends
its request quietly (no traceback).
"""

from __future__ import annotations

import json
import socket
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import parse_qs, urlparse

from .state import TwinView

__all__ = ["DashboardServer", "ASSETS", "SECURITY_HEADERS"]

SECURITY_HEADERS = (("X-Content-Type-Options", "nosniff"),
                    ("Content-Security-Policy", "default-src 'self'; frame-ancestors 'none'"),
                    ("Referrer-Policy", "no-referrer"))
_GONE = (BrokenPipeError, ConnectionResetError, ConnectionAbortedError, TimeoutError)

ASSETS = {"/": ("index.html", "text/html; charset=utf-8"),
          "/index.html": ("index.html", "text/html; charset=utf-8"),
          "/app.js": ("app.js", "text/javascript; charset=utf-8"),
          "/style.css": ("style.css", "text/css; charset=utf-8"),
          "/favicon.svg": ("favicon.svg", "image/svg+xml")}


def _asset(name: str) -> bytes:
    return resources.files("drill_twin.view").joinpath("assets", name).read_bytes()


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True
    dashboard: "DashboardServer"

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A client gone while its request is read (reset, timeout) is no error to print."""
        if isinstance(sys.exc_info()[1], _GONE):
            return
        super().handle_error(request, client_address)


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    protocol_version = "HTTP/1.1"

    def log_message(self, fmt: str, *args: Any) -> None:  # quiet: no line per request
        pass

    def _head(self, code: int, ctype: str, length: int | None) -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        if length is not None:
            self.send_header("Content-Length", str(length))
        self.send_header("Cache-Control", "no-store")
        for k, v in SECURITY_HEADERS:
            self.send_header(k, v)

    def _send(self, code: int, body: bytes, ctype: str) -> None:
        try:
            self._head(code, ctype, len(body))
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(body)
        except _GONE:  # the client closed early: nothing to answer
            self.close_connection = True

    def _host_ok(self) -> bool:
        host = self.headers.get("Host")
        if host is None:
            return False
        return self.server.dashboard.host_allowed(host)

    def do_HEAD(self) -> None:  # noqa: N802
        self.do_GET()

    def do_GET(self) -> None:  # noqa: N802
        if not self._host_ok():
            self._send(403, b"forbidden: the Host header names another server\n", "text/plain")
            return
        url = urlparse(self.path)
        q = parse_qs(url.query)
        ns = q.get("ns", [None])[0]
        dash = self.server.dashboard
        if url.path in ASSETS:
            name, ctype = ASSETS[url.path]
            self._send(200, dash.assets[name], ctype)
        elif url.path == "/state.json":
            snap = dash.view.snapshot(ns, wall_s=time.monotonic())
            self._send(200, json.dumps(snap, default=_nan_none).encode(), "application/json")
        elif url.path == "/healthz":
            self._send(200, b"ok\n", "text/plain")
        elif url.path == "/events":
            self._events(ns)
        else:
            self._send(404, b"not found\n", "text/plain")

    def do_POST(self) -> None:  # noqa: N802
        self._send(405, b"read-only\n", "text/plain")

    do_PUT = do_DELETE = do_PATCH = do_POST

    def _events(self, ns: str | None) -> None:
        dash = self.server.dashboard
        try:
            self._head(200, "text/event-stream", None)
            self.send_header("Connection", "keep-alive")
            self.end_headers()
            if self.command == "HEAD":
                self.close_connection = True
                return
        except _GONE:
            self.close_connection = True
            return
        seq, epoch = 0, -1
        period = 1.0 / dash.rate_hz
        last_state, last_sent = "", 0.0
        with dash._clients_lock:
            dash.clients += 1
        try:
            self.wfile.write(b"retry: 1000\n\n")
            while not dash.stopping.is_set():
                t0 = time.monotonic()
                snap = dash.view.snapshot(ns, since_seq=seq, epoch=epoch, wall_s=t0)
                seq, epoch = snap["seq"], snap["epoch"]
                # nothing new (a stopped twin): one event a second is enough, and spares the browser
                state = json.dumps({k: v for k, v in snap.items() if k not in ("seq", "rows", "severity", "estimate")},
                                   separators=(",", ":"), default=_nan_none)
                if snap["rows"] or snap["severity"] or snap["estimate"] or state != last_state or t0 - last_sent >= 1.0:
                    data = json.dumps(snap, separators=(",", ":"), default=_nan_none)
                    self.wfile.write(f"data: {data}\n\n".encode())
                    self.wfile.flush()
                    last_state, last_sent = state, t0
                dash.stopping.wait(max(0.0, period - (time.monotonic() - t0)))
        except _GONE:
            pass
        finally:
            with dash._clients_lock:
                dash.clients -= 1
        self.close_connection = True


def _nan_none(o: Any) -> Any:
    return None


class DashboardServer:
    """Serves the page for ``view`` on ``host:port`` (port 0: any free one) in background threads.

    ``start()`` binds (OSError when the port is taken), ``stop()`` ends it; ``port`` is
    the bound port. A ticker thread calls ``view.tick`` at ``rate_hz``.
    """

    def __init__(self, view: TwinView, host: str = "127.0.0.1", port: int = 8080, rate_hz: float = 12.5) -> None:
        if not 1.0 <= rate_hz <= 100.0:
            raise ValueError(f"rate_hz must be in [1, 100] Hz, got {rate_hz}")
        self.view, self.host, self.rate_hz = view, host, float(rate_hz)
        self._want_port = int(port)
        self.assets = {name: _asset(name) for name, _ in ASSETS.values()}
        self.stopping = threading.Event()
        self.clients = 0
        self._clients_lock = threading.Lock()
        self._httpd: _Server | None = None
        self._threads: list[threading.Thread] = []

    @property
    def port(self) -> int:
        return self._httpd.server_address[1] if self._httpd is not None else self._want_port

    def host_allowed(self, host_header: str) -> bool:
        """Whether a request's ``Host`` names this server: the bound address and port; for a
        loopback bind also ``localhost``; for a wildcard bind (0.0.0.0, ::) any IP literal,
        ``localhost`` or this machine's name; for one interface also this machine's name.
        Anything else is a page of another origin reaching us through DNS rebinding."""
        h = host_header.strip().lower()
        if h.startswith("["):
            name, _, rest = h[1:].partition("]")
            port = rest[1:] if rest.startswith(":") else ""
        else:
            name, _, port = h.rpartition(":") if h.count(":") == 1 else (h, "", "")
        if port and port != str(self.port):
            return False
        bound = self.host.lower()
        if name == bound:
            return True
        loop = {"localhost", "127.0.0.1", "::1"}
        if bound in loop or bound.startswith("127."):
            return name in loop or name.startswith("127.")
        me = {socket.gethostname().lower(), socket.getfqdn().lower()} - {"localhost", ""}
        if bound in ("0.0.0.0", "::", ""):
            try:
                socket.inet_pton(socket.AF_INET6 if ":" in name else socket.AF_INET, name)
                return True
            except OSError:
                return name == "localhost" or name in me
        return name in me  # bound to one interface: its address, or this machine's name

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self) -> "DashboardServer":
        if ":" in self.host:
            import socket

            class _V6(_Server):
                address_family = socket.AF_INET6

            self._httpd = _V6((self.host, self._want_port), _Handler)
        else:
            self._httpd = _Server((self.host, self._want_port), _Handler)
        self._httpd.dashboard = self
        for target, name in ((self._httpd.serve_forever, "dashboard-http"), (self._tick, "dashboard-tick")):
            th = threading.Thread(target=target, name=name, daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def _tick(self) -> None:
        period = 1.0 / self.rate_hz
        while not self.stopping.wait(period):
            self.view.tick(time.monotonic())

    def stop(self) -> None:
        self.stopping.set()
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
        for th in self._threads:
            th.join(timeout=2.0)
