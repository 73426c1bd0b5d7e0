"""The dashboard server's hardening: security headers on every answer, a Host check against
DNS rebinding, HEAD, and a client that goes away early is not an error (no traceback)."""

from __future__ import annotations

import http.client
import io
from collections.abc import Iterator

import pytest

from drill_twin.view.dashboard import SECURITY_HEADERS, DashboardServer, _Handler
from drill_twin.view.state import TwinView


@pytest.fixture
def server() -> Iterator[DashboardServer]:
    srv = DashboardServer(TwinView(), "127.0.0.1", 0).start()
    try:
        yield srv
    finally:
        srv.stop()


def _request(srv: DashboardServer, method: str, path: str, host: str | None = None) -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=10)
    conn.putrequest(method, path, skip_host=host is not None)
    if host is not None:
        conn.putheader("Host", host)
    conn.endheaders()
    resp = conn.getresponse()
    resp.body = resp.read()  # type: ignore[attr-defined]
    conn.close()
    return resp


@pytest.mark.parametrize("path", ["/", "/app.js", "/state.json", "/healthz", "/nope"])
def test_every_answer_carries_the_security_headers(server: DashboardServer, path: str) -> None:
    r = _request(server, "GET", path)
    for k, v in SECURITY_HEADERS:
        assert r.getheader(k) == v, (path, k)
    assert dict(SECURITY_HEADERS)["Content-Security-Policy"] == "default-src 'self'; frame-ancestors 'none'"


@pytest.mark.parametrize("path", ["/", "/app.js", "/healthz"])
def test_head_answers_like_get_without_a_body(server: DashboardServer, path: str) -> None:
    g, h = _request(server, "GET", path), _request(server, "HEAD", path)
    assert h.status == g.status == 200
    assert h.body == b"" and int(h.getheader("Content-Length")) == len(g.body) > 0  # type: ignore[attr-defined]
    assert h.getheader("Content-Type") == g.getheader("Content-Type")


def test_head_of_the_event_stream_ends(server: DashboardServer) -> None:
    h = _request(server, "HEAD", "/events")
    assert h.status == 200 and h.getheader("Content-Type") == "text/event-stream" and h.body == b""  # type: ignore


def test_host_header_must_name_this_server(server: DashboardServer) -> None:
    p = server.port
    for ok in (f"127.0.0.1:{p}", f"localhost:{p}", "localhost", f"LOCALHOST:{p}"):
        assert _request(server, "GET", "/healthz", ok).status == 200, ok
    for bad in (f"evil.example:{p}", "evil.example", f"127.0.0.1:{p + 1}", f"rebind.attacker.test:{p}", ""):
        r = _request(server, "GET", "/state.json", bad)
        assert r.status == 403 and b"Host" in r.body, bad  # type: ignore[attr-defined]


@pytest.mark.parametrize(("bound", "host", "ok"), [
    ("127.0.0.1", "localhost:8080", True),
    ("127.0.0.1", "[::1]:8080", True),
    ("127.0.0.1", "example.com:8080", False),
    ("0.0.0.0", "192.168.1.20:8080", True),
    ("0.0.0.0", "[fe80::1]:8080", True),
    ("0.0.0.0", "rebind.example:8080", False),
    ("192.168.1.20", "192.168.1.20:8080", True),
    ("192.168.1.20", "localhost:8080", False),
    ("192.168.1.20", "rebind.example:8080", False),
    ("192.168.1.20", "HOSTNAME:8080", True),
    ("0.0.0.0", "HOSTNAME", True),
])
def test_host_allowed_by_bind(bound: str, host: str, ok: bool) -> None:
    import socket

    host = host.replace("HOSTNAME", socket.gethostname())
    assert DashboardServer(TwinView(), bound, 8080).host_allowed(host) is ok


class _Gone(io.RawIOBase):
    def write(self, b: object) -> int:
        raise BrokenPipeError(32, "Broken pipe")


def test_a_client_gone_before_the_answer_is_not_an_error() -> None:
    """_send to a closed socket (the hostile run printed 500 BrokenPipeError tracebacks there)."""
    h = _Handler.__new__(_Handler)
    h.wfile = _Gone()
    h.request_version, h.command, h.requestline, h.close_connection = "HTTP/1.1", "GET", "GET / HTTP/1.1", False
    h.client_address = ("127.0.0.1", 1)
    h._send(200, b"x" * 100_000, "text/plain")  # must not raise
    assert h.close_connection is True


def test_the_server_does_not_print_a_client_reset(capsys: pytest.CaptureFixture[str]) -> None:
    from drill_twin.view.dashboard import _Server

    srv = _Server.__new__(_Server)
    for err, printed in ((ConnectionResetError(104, "reset"), False), (BrokenPipeError(32, "pipe"), False),
                         (RuntimeError("a real bug"), True)):
        try:
            raise err
        except Exception:  # noqa: BLE001 - handle_error reads sys.exc_info() like socketserver does
            srv.handle_error(None, ("127.0.0.1", 1))
        assert ("Traceback" in capsys.readouterr().err) is printed, err
