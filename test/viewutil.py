"""Helpers for the live-view tests and benchmark: the view process, a headless Chromium
driven over the DevTools protocol, and a Foxglove WebSocket client.

Chromium is Debian's ``chromium`` (the Makefile's set-up installs it with apt-get). It is
kept on loopback: every name resolves to nothing except 127.0.0.1, every non-loopback
request goes to a dead local proxy, and Chrome's background services are off.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import signal
import struct
import subprocess
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any, Callable

from rosutil import NodeProcess

__all__ = ["start_view", "view_urls", "Browser", "chromium_path", "FoxgloveClient", "SUBPROTOCOL"]

SUBPROTOCOL = "foxglove.sdk.v1"


def start_view(*args: str, **kw: Any) -> NodeProcess:
    """view_node in a process on free ports (override with ``--foxglove-port`` / ``--http-port``)."""
    a = list(args)
    if "--foxglove-port" not in a:
        a += ["--foxglove-port", "0"]
    if "--http-port" not in a:
        a += ["--http-port", "0"]
    return NodeProcess("drill_twin.ros.view_node", args=a, name="view", **kw)


def view_urls(view: NodeProcess, timeout: float = 60.0) -> dict[str, str]:
    """The ``ws://`` and ``http://`` URLs the view printed (waits for both lines)."""
    deadline = time.monotonic() + timeout
    while True:
        out = view.output()
        ws = re.search(r"Foxglove WebSocket (ws://\S+)", out)
        http = re.search(r"dashboard (http://\S+)", out)
        if (ws or "--no-foxglove" in view.cmd) and (http or "--no-dashboard" in view.cmd) and "read-only" in out:
            return {"ws": ws.group(1) if ws else "", "http": http.group(1) if http else ""}
        if not view.alive():
            raise AssertionError(f"the view exited ({view.proc.returncode}):\n{out}")
        if time.monotonic() > deadline:
            raise AssertionError(f"the view printed no URLs within {timeout:g} s:\n{out}")
        time.sleep(0.05)


def chromium_path() -> str:
    """Debian's chromium; AssertionError (never a skip) when it is missing."""
    for name in ("chromium", "chromium-browser"):
        p = shutil.which(name)
        if p:
            return p
    raise AssertionError("chromium is not installed: run `make browser` (apt-get install chromium) - "
                         "the dashboard's browser test needs a real browser and does not skip")


class Browser:
    """Headless Chromium on ``url`` with a DevTools connection (``evaluate``, ``screenshot``)."""

    def __init__(self, url: str, width: int = 1600, height: int = 1000) -> None:
        from websockets.sync.client import connect

        self._profile = tempfile.mkdtemp(prefix="drill_twin_chromium_")
        cmd = [chromium_path(), "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
               "--no-default-browser-check", "--disable-background-networking", "--disable-component-update",
               "--disable-sync", "--disable-default-apps", "--disable-extensions", "--disable-domain-reliability",
               "--disable-client-side-phishing-detection", "--metrics-recording-only", "--no-pings",
               "--disable-features=Translate,OptimizationHints,MediaRouter,AutofillServerCommunication",
               "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1",
               "--proxy-server=http://127.0.0.1:9", "--remote-debugging-address=127.0.0.1",
               "--remote-debugging-port=0", f"--user-data-dir={self._profile}", f"--window-size={width},{height}",
               "--hide-scrollbars", url]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True)
        port = None
        lines: list[str] = []
        deadline = time.monotonic() + 60.0
        assert self.proc.stderr is not None
        while port is None:
            line = self.proc.stderr.readline()
            if not line:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError("chromium did not start:\n" + "".join(lines[-30:]))
                continue
            lines.append(line)
            m = re.search(r"DevTools listening on ws://127\.0\.0\.1:(\d+)/", line)
            if m:
                port = int(m.group(1))
        threading.Thread(target=self._drain, daemon=True).start()  # keep its stderr pipe from filling
        page = None
        while page is None:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
                targets = json.load(r)
            page = next((t for t in targets if t.get("type") == "page"), None)
            if page is None:
                if time.monotonic() > deadline:
                    raise AssertionError("chromium opened no page")
                time.sleep(0.1)
        self.ws = connect(page["webSocketDebuggerUrl"], max_size=64 * 2**20, open_timeout=30).__enter__()
        self._id = 0

    def _drain(self) -> None:
        assert self.proc.stderr is not None
        for _ in self.proc.stderr:
            pass

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=60))
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise AssertionError(f"{method}: {msg['error']}")
                return msg["result"]

    def evaluate(self, expression: str) -> Any:
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return r["result"].get("value")

    def wait_for(self, expression: str, timeout: float, what: str) -> Any:
        """Poll ``expression`` until it is truthy (never a blind sleep); its value."""
        deadline = time.monotonic() + timeout
        while True:
            v = self.evaluate(expression)
            if v:
                return v
            if time.monotonic() > deadline:
                state = self.evaluate("JSON.stringify(document.getElementById('probe').dataset)")
                raise AssertionError(f"timed out after {timeout:g} s waiting for {what} (page: {state})")
            time.sleep(0.1)

    def screenshot(self, path: Path) -> Path:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path.write_bytes(base64.b64decode(data))
        return path

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:
            pass
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> "Browser":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class FoxgloveClient:
    """A Foxglove WebSocket client (the ``websockets`` library) in a background thread.

    Records ``server_info``, the advertised ``channels`` (by topic), and, for each topic
    passed to :meth:`subscribe`, every messageData as (log_time_ns, payload bytes).
    """

    def __init__(self, url: str, subprotocols: tuple[str, ...] = (SUBPROTOCOL,)) -> None:
        from websockets.sync.client import connect

        self.ws = connect(url, subprotocols=list(subprotocols), max_size=64 * 2**20, open_timeout=30).__enter__()
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[str, dict[str, Any]] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = {}
        self._subs: dict[int, str] = {}
        self._want: set[str] = set()
        self._all = False
        self._next = 1
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._closed.is_set():
                try:
                    m = self.ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                if isinstance(m, str):
                    d = json.loads(m)
                    if d.get("op") == "serverInfo":
                        self.server_info = d
                    elif d.get("op") == "advertise":
                        with self._lock:
                            for ch in d["channels"]:
                                self.channels[ch["topic"]] = ch
                            self._subscribe_wanted()
                elif m and m[0] == 0x01:  # messageData: op, uint32 subscription id, uint64 log time, payload
                    sub, t = struct.unpack_from("<IQ", m, 1)
                    topic = self._subs.get(sub)
                    if topic is not None:
                        self.messages.setdefault(topic, []).append((t, bytes(m[13:])))
        except Exception as err:  # noqa: BLE001 - reported by the test
            if not self._closed.is_set():
                self.error = err

    def _subscribe_wanted(self) -> None:
        subs = []
        for topic in sorted(set(self.channels) if self._all else self._want):
            ch = self.channels.get(topic)
            if ch is not None and topic not in self._subs.values():
                sid = self._next
                self._next += 1
                self._subs[sid] = topic
                subs.append({"id": sid, "channelId": ch["id"]})
        if subs:
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def subscribe(self, *topics: str) -> None:
        with self._lock:
            self._want.update(topics)
            self._subscribe_wanted()

    def subscribe_all(self) -> None:
        """Subscribe to every channel advertised, now and later (the heaviest client)."""
        with self._lock:
            self._all = True
            self._subscribe_wanted()

    def wait_for(self, cond: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not cond():
            if self.error is not None:
                raise AssertionError(f"the WebSocket client failed: {self.error!r}")
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
            time.sleep(0.02)

    def close(self) -> None:
        self._closed.set()
        self._thread.join(timeout=5)
        try:
            self.ws.close()
        except Exception:
            pass

    def __enter__(self) -> "FoxgloveClient":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
